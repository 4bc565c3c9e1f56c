"""Reference equations of motion in the thesis's matrix form (Table 6.1, Eq. 6.14-6.31).

Readable numpy, used as the oracle for the compiled fast path (:mod:`wheelchair_ros.model.fast`).
State: ``theta`` (rad) and ``omega`` (rad/s), each of shape (s,), in ``system.coordinates``
order; the ODE state vector is ``y = [theta, omega]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from wheelchair_ros.model.body import System
from wheelchair_ros.model.constraints import (Constraint, check_independent, check_satisfied,
                                              stack)


def mass_matrix(system: System, theta: np.ndarray) -> np.ndarray:
    """Generalized mass cosine matrix M, elements c_ij cos(theta_i - theta_j) (Table 6.1)."""
    theta, _ = system.check_state(theta)
    d = theta[:, None] - theta[None, :]
    return system.mass_coupling * np.cos(d)


def sine_matrix(system: System, theta: np.ndarray) -> np.ndarray:
    """Generalized mass sine matrix S, elements c_ij sin(theta_i - theta_j) (Table 6.1)."""
    theta, _ = system.check_state(theta)
    d = theta[:, None] - theta[None, :]
    return system.mass_coupling * np.sin(d)


def kinetic_energy(system: System, theta: np.ndarray, omega: np.ndarray) -> float:
    """T = 1/2 Theta-dot^T M Theta-dot (Eq. 6.15), J."""
    theta, omega = system.check_state(theta, omega)
    return quadratic_energy(mass_matrix(system, theta), omega)


def quadratic_energy(mass: np.ndarray, omega: np.ndarray) -> float:
    """T = 1/2 Theta-dot^T M Theta-dot (Eq. 6.15), J, with the mass matrix M already evaluated (one
    configuration, many velocities: the lock-time search)."""
    return 0.5 * float(omega @ mass @ omega)


class QuadraticForm:
    """T = 1/2 Theta-dot^T M Theta-dot (Eq. 6.15) for one configuration's mass matrix M and many
    velocities, in Python floats: the lock-time search books two jumps a member with M fixed at the
    phase's ends, and numpy's small-array calls cost ten times the arithmetic.  The sums run as
    :func:`quadratic_energy`'s do (u = omega @ M column by column, then u @ omega, in index order;
    equal to it bit for bit where numpy does not contract them into FMAs, as on the machines we
    test: test_model_dynamics)."""

    def __init__(self, mass: np.ndarray) -> None:
        self._columns = tuple(tuple(float(x) for x in col) for col in np.asarray(mass, dtype=float).T)

    def __call__(self, *omega: float) -> float:
        u = [0.0] * len(omega)
        for j, col in enumerate(self._columns):
            acc = omega[0] * col[0]
            for i in range(1, len(omega)):
                acc = acc + omega[i] * col[i]
            u[j] = acc
        total = u[0] * omega[0]
        for j in range(1, len(omega)):
            total = total + u[j] * omega[j]
        return 0.5 * total


def potential_energy(system: System, theta: np.ndarray) -> float:
    """V = g (sin theta)^T R^T M ones_tilde (Eq. 6.14) plus the fixed pivots' heights, J."""
    theta, _ = system.check_state(theta)
    pivots = system.gravity * float(system.point_masses * system.ones_tilde
                                    @ system.point_origin[:, 1])
    return float(np.sin(theta) @ system.gamma) + pivots


def applied_forces(system: System, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Right-hand side of Eq. 6.24: -S Theta-dot^2 - cos(Theta) Gamma + Q_nc, N m.

    Q_nc holds the joint viscous torques -B Theta-dot (Eq. 6.20, sec. 6.6) and the wheel's
    constant rolling-resistance torque, opposing the wheel's spin (Eq. 3.1 for the free wheel).
    """
    theta, omega = system.check_state(theta, omega)
    f = -sine_matrix(system, theta) @ (omega * omega) - np.cos(theta) * system.gamma
    f -= system.viscosity @ omega
    if system.wheel_index >= 0:
        f[system.wheel_index] -= system.rolling_torque * np.sign(omega[system.wheel_index])
    return f


def unconstrained_acceleration(system: System, theta: np.ndarray,
                               omega: np.ndarray) -> np.ndarray:
    """Theta-ddot from M Theta-ddot = -S Theta-dot^2 - cos(Theta) Gamma + Q (Eq. 6.24), rad/s^2.

    Solved as a linear system (LU); no inverse is formed.
    """
    return np.linalg.solve(mass_matrix(system, theta), applied_forces(system, theta, omega))


@dataclass(frozen=True)
class ConstrainedAcceleration:
    """Result of :func:`constrained_acceleration` (Eq. 6.30-6.31).

    Attributes:
        acceleration: Theta-ddot, rad/s^2.
        multipliers: Lambda, stacked in constraint order (constraint force Q^c = dG/dTheta Lambda).
        generalized_constraint_force: Q^c, N m per coordinate.
        reactions: the multipliers as physical quantities, one dict per constraint, e.g.
            ``{"hub_x": ..., "hub_y": ...}`` (N, force of the axle on the hub) or
            ``{"lock_torque": ...}`` (N m, on the distal segment).
        residual: G at this configuration (units per constraint).
    """

    acceleration: np.ndarray
    multipliers: np.ndarray
    generalized_constraint_force: np.ndarray
    reactions: tuple[dict[str, float], ...]
    residual: np.ndarray


def constrained_acceleration(system: System, constraints: Sequence[Constraint],
                             theta: np.ndarray, omega: np.ndarray, *,
                             check: bool = True) -> ConstrainedAcceleration:
    """Accelerations and Lagrange multipliers with active constraints (Eq. 6.29-6.31).

    Solves the saddle-point system of Eq. 6.30, [[M, J], [J^T, 0]] [Theta-ddot; -Lambda] =
    [f; -H] with J = dG/dTheta (s x k), by LU factorization (Eq. 6.31's inverse is never
    formed). With ``check`` the configuration must satisfy every constraint within its tolerance
    (ConstraintViolationError) and the rows must be independent; dependent rows always raise
    SingularConstraintError.
    """
    theta, omega = system.check_state(theta, omega)
    f = applied_forces(system, theta, omega)
    m = mass_matrix(system, theta)
    if not constraints:
        acc = np.linalg.solve(m, f)
        return ConstrainedAcceleration(acc, np.zeros(0), np.zeros(system.n), (), np.zeros(0))
    residual = (check_satisfied(constraints, theta) if check
                else np.concatenate([c.residual(theta) for c in constraints]))
    jac, h = stack(constraints, theta, omega, check_rank=check)
    k = jac.shape[1]
    kkt = np.block([[m, jac], [jac.T, np.zeros((k, k))]])
    try:
        sol = np.linalg.solve(kkt, np.concatenate((f, -h)))
    except np.linalg.LinAlgError:
        check_independent(constraints, jac)
        raise
    acc, lam = sol[:system.n], -sol[system.n:]
    reactions = []
    start = 0
    for c in constraints:
        reactions.append(c.reactions(theta, lam[start:start + c.size]))
        start += c.size
    return ConstrainedAcceleration(acc, lam, jac @ lam, tuple(reactions), residual)


def state_derivative(system: System, y: np.ndarray,
                     constraints: Sequence[Constraint] = ()) -> np.ndarray:
    """dy/dt for y = [theta, omega] (for scipy.integrate.solve_ivp), constraints optional."""
    y = np.asarray(y, dtype=float)
    theta, omega = y[:system.n], y[system.n:]
    if constraints:
        acc = constrained_acceleration(system, constraints, theta, omega, check=False).acceleration
    else:
        acc = unconstrained_acceleration(system, theta, omega)
    return np.concatenate((omega, acc))
