"""The numba fast path equals the reference matrix form to 1e-12 relative."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from model_fixtures import config, relative_error
from wheelchair_ros.model import (Constraint, FixedHub, JointLimit, build_system,
                                  constrained_acceleration, kinetic_energy, state_derivative)
from wheelchair_ros.model import fast
from wheelchair_ros.model.errors import FastPathUnsupportedError
from wheelchair_ros.model.impact import tangent_basis

TOL = 1e-12


def _viscous(name):
    raw = config(name)
    segs = tuple(type(s)(**{**s.__dict__, "joint_viscosity": 0.05 * (i + 1)})
                 for i, s in enumerate(raw.segments))
    return type(raw)(**{**raw.__dict__, "segments": segs})


def _cases():
    rng = np.random.default_rng(20)
    for name, wheel, constrained, viscous in [
            ("athlete_piston", "none", None, False), ("athlete_trunk", "none", None, True),
            ("athlete_piston", "free", None, False), ("athlete_trunk", "free", None, True),
            ("athlete_piston", "none", "lock", False), ("athlete_trunk", "attached", "lock", True),
            ("athlete_piston", "attached", "hub", False),
            ("athlete_trunk", "attached", "hub", True),
            ("athlete_trunk", "attached", "hub+lock", False)]:
        system = build_system(_viscous(name) if viscous else config(name), wheel)
        count = 0
        while count < 20:
            theta = rng.uniform(-math.pi, math.pi, system.n)
            omega = rng.uniform(-15, 15, system.n)
            cons = []
            if constrained and "hub" in constrained:
                cons.append(FixedHub.at_configuration(system, theta))
            if constrained and "lock" in constrained:
                lock = JointLimit(system, "upper_arm", "forearm", 0.0)
                cons.append(JointLimit(system, "upper_arm", "forearm", lock.angle(theta)))
            if cons:
                jac = np.column_stack([c.jacobian(theta) for c in cons])
                sv = np.linalg.svd(jac / np.linalg.norm(jac, axis=0), compute_uv=False)
                if sv[-1] < 0.05:
                    continue
                a = tangent_basis(jac)
                omega = a @ (a.T @ omega)
            count += 1
            yield f"{name}-{wheel}-{constrained}-{viscous}", system, cons, theta, omega


CASES = list(_cases())


@pytest.mark.timeout(120)
@pytest.mark.parametrize("unrolled", [True, False])
def test_accelerations_and_multipliers_equal_reference(unrolled):
    for label, system, cons, theta, omega in CASES:
        p = fast.pack(system, cons)
        assert p[4] >= 0                      # every case here has an unrolled kernel
        if not unrolled:
            p[4] = -1.0                       # force the generic loops
        out = np.empty(fast.output_size(p))
        fast.accelerations(p, theta, omega, out)
        ref = constrained_acceleration(system, cons, theta, omega)
        assert relative_error(out[:system.n], ref.acceleration) <= TOL, label
        if cons:
            assert relative_error(out[system.n:], ref.multipliers) <= TOL, label
        work = np.empty(fast.work_size(p))
        again = np.empty_like(out)
        fast.accelerations_work(p, theta, omega, again, work)
        assert np.array_equal(again, out)
        res = np.empty(len(out) - system.n)
        fast.residual(p, theta, res)
        ref_res = np.concatenate([c.residual(theta) for c in cons]) if cons else np.zeros(0)
        assert res == pytest.approx(ref_res, abs=1e-14)
        for c in cons:                        # a lock off by 0.3 rad, across the seam too
            if isinstance(c, JointLimit):
                shifted = theta.copy()
                shifted[c.distal] += 0.3 + 2 * math.pi
                fast.residual(p, shifted, res)
                ref_res = np.concatenate([cc.residual(shifted) for cc in cons])
                assert res == pytest.approx(ref_res, abs=1e-12)
        assert fast.kinetic_energy(p, theta, omega) == pytest.approx(
            kinetic_energy(system, theta, omega), rel=TOL)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("unrolled", [True, False])
def test_integrator_rhs_equals_derivative_row_by_row(unrolled):
    """The integrator's right-hand side (fast.model_rhs: the unrolled ``rows`` kernels, or the
    generic loops row by row) gives, for a batch of states, every row's derivative equal to
    fast.derivative on that row alone, and row 0's multipliers in aux: to rounding (the same
    expressions; the compiler may contract a*b+c into one FMA differently in the two forms; the
    worst seen is 5.5e-16, so the bound leaves a factor of about 20)."""
    from wheelchair_ros.model.stroke import compiled_system

    rng = np.random.default_rng(7)
    rhs = fast.model_rhs()
    for label, system, cons, theta, omega in CASES:
        sys_c = compiled_system(label, system, cons)
        params = sys_c.params.copy()
        if not unrolled:
            params[1 + 4] = -1.0              # packed p[4]: force the generic loops
        packed = params[1:1 + int(params[0])]
        Y = np.vstack([np.concatenate([theta, omega]),
                       np.concatenate([theta, omega]) + rng.normal(0.0, 0.2, (4, 2 * system.n))])
        out = np.empty_like(Y)
        aux = np.full(sys_c.n_aux, np.nan)
        _call_rhs(rhs, Y, params, out, aux)
        for r in range(len(Y)):
            dy, work = np.empty(2 * system.n), np.empty(fast.work_size(packed))
            fast.derivative(packed, Y[r], dy, work)
            assert relative_error(out[r], dy) <= 1e-14, (label, r, relative_error(out[r], dy))
            if r == 0 and sys_c.n_aux:
                assert relative_error(aux, work[:sys_c.n_aux]) <= 1e-14, label


@njit(cache=False)
def _call_rhs(rhs, Y, p, out, aux):
    rhs(0.0, Y, p, out, aux)


@pytest.mark.timeout(120)
def test_system_rhs_equals_model_rhs_bit_for_bit():
    """fast.system_rhs (the cfunc of one structure's ``rows`` kernel, what compiled_system gives
    the integrator) against fast.model_rhs (which chooses that kernel at every call) on batches of
    states of every case: the same derivatives and multipliers bit for bit (the same kernel); a
    structure outside fastgen.STRUCTURES gets model_rhs itself."""
    from wheelchair_ros.model.stroke import compiled_system

    rng = np.random.default_rng(11)
    for label, system, cons, theta, omega in CASES:
        sys_c = compiled_system(label, system, cons)
        Y = np.concatenate([theta, omega]) + rng.normal(0.0, 0.2, (5, 2 * system.n))
        (out_a, aux_a), (out_b, aux_b) = [(np.empty_like(Y), np.full(sys_c.n_aux, np.nan)) for _ in range(2)]
        _call_rhs(fast.system_rhs(sys_c.params), Y, sys_c.params, out_a, aux_a)
        _call_rhs(fast.model_rhs(), Y, sys_c.params, out_b, aux_b)
        assert np.array_equal(out_a, out_b) and np.array_equal(aux_a, aux_b, equal_nan=True), label
        assert (fast.system_rhs(sys_c.params) is fast.model_rhs()) == (sys_c.params[1 + 4] < 0), label
    generic = compiled_system(*CASES[0][:3]).params.copy()
    generic[1 + 4] = -1.0
    assert fast.system_rhs(generic) is fast.model_rhs()


@njit(cache=False)  # a cached caller would keep stale copies of the kernels after edits
def _euler(p, y0, dt, steps):
    """A compiled integrator loop calling the fast path (what the solver does)."""
    y = y0.copy()
    dy = np.empty_like(y)
    work = np.empty(fast.work_size(p))
    for _ in range(steps):
        fast.derivative(p, y, dy, work)
        for i in range(y.shape[0]):
            y[i] += dt * dy[i]
    return y


@pytest.mark.timeout(120)
def test_callable_inside_njit_loop():
    system = build_system(config("athlete_piston"), "attached", rolling_resistance=True)
    theta = np.radians([-43.575, -85.825, 37.711])
    hub = FixedHub.at_configuration(system, theta)
    a = tangent_basis(hub.jacobian(theta))[:, 0]
    y0 = np.concatenate((theta, a * (16.0 / a[2])))
    dt, steps = 1e-4, 50
    compiled = _euler(fast.pack(system, [hub]), y0, dt, steps)
    y = y0.copy()
    for _ in range(steps):
        y = y + dt * state_derivative(system, y, [hub])
    assert relative_error(compiled, y) <= 1e-11


def test_unsupported_constraint_is_reported():
    class Custom(Constraint):
        size = 1
        units = ("m",)
        tolerance = (1e-3,)
        reaction_units = ("N",)
        name = "custom"

        def residual(self, theta):
            return np.zeros(1)

        def jacobian(self, theta):
            return np.ones((self.system.n, 1))

        def hessian_term(self, theta, omega):
            return np.zeros(1)

        def reactions(self, theta, multipliers):
            return {"f": float(multipliers[0])}

    system = build_system(config("athlete_piston"), "none")
    with pytest.raises(FastPathUnsupportedError) as info:
        fast.pack(system, [Custom(system)])
    assert info.value.constraint == "custom"
    # the generic interface still works in the reference dynamics
    res = constrained_acceleration(system, [Custom(system)], np.zeros(2), np.zeros(2))
    assert res.acceleration @ np.ones(2) == pytest.approx(0.0, abs=1e-12)


def test_generated_kernels_are_current():
    from wheelchair_ros.model import fastgen
    assert fastgen.OUTPUT.read_text(encoding="utf-8") == fastgen.generate_module()
    assert fastgen.HEADER == fast.HEADER


def test_uncommon_structure_uses_generic_loops():
    system = build_system(config("athlete_trunk"), "attached")
    theta = np.radians([50.0, -43.575, -85.825, 37.711])
    cons = [JointLimit(system, "upper_arm", "forearm", math.pi - (theta[1] - theta[2])),
            FixedHub.at_configuration(system, theta)]      # lock first: not in STRUCTURES
    p = fast.pack(system, cons)
    assert p[4] == -1
    a = tangent_basis(np.column_stack([c.jacobian(theta) for c in cons]))
    omega = a @ (a.T @ np.array([1.0, -2.0, 3.0, 15.0]))
    out = np.empty(fast.output_size(p))
    fast.accelerations(p, theta, omega, out)
    ref = constrained_acceleration(system, cons, theta, omega)
    assert relative_error(out[:4], ref.acceleration) <= TOL
    assert relative_error(out[4:], ref.multipliers) <= TOL
