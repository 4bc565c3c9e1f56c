"""Shared helpers for the model tests: an independent sympy Lagrangian of the systems.

Nothing here uses the model's relation or mass matrices: positions are written from the
geometry (segment by segment), the disk's spin energy from its moment of inertia, and the
equations come from sympy's differentiation of L = T - V (plus a Rayleigh dissipation function
for joint viscosity and a constant wheel torque).
"""

from __future__ import annotations

import functools
import pathlib

import numpy as np
import sympy as sp

from wheelchair_ros.model.config import BodyConfig, load_config

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


def config(name: str) -> BodyConfig:
    return load_config(CONFIG / f"{name}.yaml")


class SympyModel:
    """Lambdified M(q), bias(q, qd) = dL/dq - (d^2L/dqd dq) qd + Q, hub(q), Jhub(q), Jdot qd."""

    def __init__(self, cfg: BodyConfig, wheel: str, *, resistance: bool = False) -> None:
        segs = cfg.segments
        n = len(segs) + (wheel != "none")
        q = sp.symbols(f"q0:{n}")
        qd = sp.symbols(f"qd0:{n}")
        u = [sp.Matrix([sp.cos(a), sp.sin(a)]) for a in q]
        g = cfg.gravity
        far, points, visc = {}, [], []
        for i, s in enumerate(segs):
            start = sp.zeros(2, 1) if s.parent is None else far[s.parent]
            sign = 1 if s.origin_end == "proximal" else -1
            base = start if sign > 0 else start - s.length * u[i]
            points.append((s.mass, base + s.com * u[i]))
            far[s.name] = start + sign * s.length * u[i]
            rel = qd[i] - (0 if s.parent is None else qd[[x.name for x in segs].index(s.parent)])
            visc.append(s.joint_viscosity * rel ** 2 / 2)
        kinetic = 0
        potential = 0
        self.hub = None
        forces = [0] * n
        if wheel != "none":
            w = cfg.wheel
            k = n - 1
            if wheel == "attached":
                hub = far[w.attached_to] + w.pushrim_radius * u[k]
                points.append((w.hub_mass, hub))
                self.hub = hub
            else:
                potential += g * w.hub_mass * w.hub_distance * sp.sin(w.hub_angle)
            kinetic += sp.Rational(1, 2) * (w.mass * w.radius ** 2 / 2) * qd[k] ** 2
            if resistance:
                forces[k] = -(w.mass * w.radius ** 2 / 2) * w.free_deceleration * sp.sign(qd[k])
        for m, p in points:
            v = p.jacobian(q) * sp.Matrix(qd)
            kinetic += sp.Rational(1, 2) * m * (v.T * v)[0]
            potential += g * m * p[1]
        lag = kinetic - potential
        qdv = sp.Matrix(qd)
        mass = sp.hessian(kinetic, qd)
        dl_dqd = sp.Matrix([lag.diff(x) for x in qd])
        rayleigh = sum(visc)
        bias = (sp.Matrix([lag.diff(x) for x in q]) - dl_dqd.jacobian(q) * qdv
                - sp.Matrix([rayleigh.diff(x) for x in qd]) + sp.Matrix(forces))
        self.n = n
        self._mass = sp.lambdify([q], mass, "numpy")
        self._bias = sp.lambdify([q, qd], bias, "numpy")
        self.kinetic = sp.lambdify([q, qd], kinetic, "numpy")
        self.potential = sp.lambdify([q], potential, "numpy")
        if self.hub is not None:
            jac = self.hub.jacobian(q)
            self._hub = sp.lambdify([q], self.hub, "numpy")
            self._jac = sp.lambdify([q], jac, "numpy")
            self._jdot = sp.lambdify([q, qd], (jac * qdv).jacobian(q) * qdv, "numpy")

    def mass(self, q):
        return np.array(self._mass(q), dtype=float)

    def bias(self, q, qd):
        return np.array(self._bias(q, qd), dtype=float).ravel()

    def hub_position(self, q):
        return np.array(self._hub(q), dtype=float).ravel()

    def hub_jacobian(self, q):
        return np.array(self._jac(q), dtype=float)

    def free_acceleration(self, q, qd):
        return np.linalg.solve(self.mass(q), self.bias(q, qd))

    def hub_acceleration(self, q, qd):
        """Accelerations and the axle's force F on the hub: M a = bias + J^T F, J a = -Jdot qd."""
        m, j = self.mass(q), self.hub_jacobian(q)
        kkt = np.block([[m, -j.T], [j, np.zeros((2, 2))]])
        rhs = np.concatenate([self.bias(q, qd), -np.array(self._jdot(q, qd), dtype=float).ravel()])
        sol = np.linalg.solve(kkt, rhs)
        return sol[:self.n], sol[self.n:]


@functools.lru_cache(maxsize=None)
def sympy_model(name: str, wheel: str, resistance: bool = False) -> SympyModel:
    return SympyModel(config(name), wheel, resistance=resistance)


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))
