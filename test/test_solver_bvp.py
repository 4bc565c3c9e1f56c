"""Phase-BVP machinery on a simple pendulum: closed form (linearised), solve_bvp, events."""

import math

import numba as nb
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wheelchair_ros.model.bvp import CompiledSystem, newton, relax_free, shoot_free
from wheelchair_ros.model.integrate import RHS_SIGNATURE, STATUS_LIMIT, integrate

G_OVER_L = 9.81 / 0.5


@nb.cfunc(RHS_SIGNATURE, cache=True)
def _pendulum(t, Y, p, out, aux):
    for r in range(Y.shape[0]):
        out[r, 0] = Y[r, 1]
        out[r, 1] = -p[0] * math.sin(Y[r, 0])


@nb.cfunc(RHS_SIGNATURE, cache=True)
def _oscillator(t, Y, p, out, aux):
    for r in range(Y.shape[0]):
        out[r, 0] = Y[r, 1]
        out[r, 1] = -p[0] * Y[r, 0]


PEND = CompiledSystem("pendulum", _pendulum, np.array([G_OVER_L]), 1)
OSC = CompiledSystem("oscillator", _oscillator, np.array([G_OVER_L]), 1)


@pytest.mark.timeout(120)
def test_integrator_matches_closed_form_and_solve_ivp():
    w = math.sqrt(G_OVER_L)
    fl = integrate(_oscillator, 0.0, 1.3, np.array([0.3, -0.2]), OSC.params)
    exact = 0.3 * math.cos(w * 1.3) - 0.2 / w * math.sin(w * 1.3)
    assert fl.success and abs(fl.y_end[0, 0] - exact) < 1e-9
    fl = integrate(_pendulum, 0.0, 1.3, np.array([2.5, 0.0]), PEND.params)
    ref = solve_ivp(lambda t, y: [y[1], -G_OVER_L * math.sin(y[0])], (0, 1.3), [2.5, 0.0],
                    method="DOP853", rtol=1e-12, atol=1e-12)
    assert abs(fl.y_end[0, 0] - ref.y[0, -1]) < 1e-8
    energy = 0.5 * fl.y[:, 1] ** 2 - G_OVER_L * np.cos(fl.y[:, 0])
    assert np.ptp(energy) < 1e-9 * G_OVER_L


@pytest.mark.timeout(120)
def test_flow_sample_is_scipys_cubic_hermite_spline():
    from scipy.interpolate import CubicHermiteSpline

    fl = integrate(_pendulum, 0.0, 1.3, np.array([2.5, 0.0]), PEND.params)
    ref = CubicHermiteSpline(fl.t, fl.y, fl.f, axis=0)
    inside = np.random.default_rng(1).uniform(0.0, 1.3, 500)
    times = np.concatenate([fl.t, inside, [-0.01, 1.31]])      # the steps, between them, and beyond the run
    assert fl.sample(times).shape == (len(times), 2)
    np.testing.assert_allclose(fl.sample(times), ref(times), rtol=1e-14, atol=1e-14)
    assert fl.sample(np.array(0.7)).shape == (2,)              # a scalar time gives one state, as scipy's
    np.testing.assert_allclose(fl.sample(inside.reshape(50, 10)), ref(inside.reshape(50, 10)), rtol=1e-14, atol=1e-14)


@pytest.mark.timeout(120)
def test_linear_event_arms_from_inside_and_is_located():
    # start past the "limit" theta = 0.2; it may only fire once the pendulum came back inside
    fl = integrate(_pendulum, 0.0, 3.0, np.array([0.5, 0.0]), PEND.params,
                   events=(np.array([[1.0, 0.0]]), np.array([0.2])))
    assert fl.code == STATUS_LIMIT
    assert abs(fl.y_end[0, 0] - 0.2) < 1e-13 and fl.y_end[0, 1] > 0
    ref = solve_ivp(lambda t, y: [y[1], -G_OVER_L * math.sin(y[0])], (0, 3), [0.5, 0.0],
                    rtol=1e-12, atol=1e-12, dense_output=True)
    ts = np.linspace(0.5, fl.t_end + 0.01, 20001)
    th = ref.sol(ts)[0]
    crossing = ts[np.argmax((th[:-1] < 0.2) & (th[1:] >= 0.2))]
    assert abs(crossing - fl.t_end) < 1e-4


@pytest.mark.timeout(120)
def test_shooting_on_linear_pendulum_matches_closed_form():
    w = math.sqrt(G_OVER_L)
    a, b, T = 0.2, -0.1, 0.4
    sol = shoot_free(OSC, np.array([a]), np.array([b]), T)
    exact = (b - a * math.cos(w * T)) * w / math.sin(w * T)
    assert sol.success and sol.residual < 1e-8
    assert abs(sol.v0[0] - exact) < 1e-7


@pytest.mark.timeout(120)
def test_shooting_multiple_shooting_and_relaxation_agree_on_large_swing():
    q0, qf, T = np.array([-1.2]), np.array([1.0]), 0.5
    single = shoot_free(PEND, q0, qf, T)
    multi = shoot_free(PEND, q0, qf, T, segments=4)
    relaxed, raw = relax_free(PEND, q0, qf, T)
    assert single.success and multi.success and relaxed.success
    assert abs(single.v0[0] - multi.v0[0]) < 1e-8
    ts = np.linspace(0, T, 41)
    assert np.max(np.abs(single.sample(ts)[:, 0] - raw.sol(ts / T)[0])) < 1e-6


def test_newton_reports_failure_without_hanging():
    out = newton(lambda x: (np.array([x[0] ** 2 + 1.0]), np.array([[2 * x[0]]])), np.array([1.0]),
                 max_iter=15)
    assert not out.success and out.iterations <= 15 and out.message


@nb.cfunc(RHS_SIGNATURE, cache=True)
def _oscillator_watched(t, Y, p, out, aux):
    for r in range(Y.shape[0]):
        out[r, 0] = Y[r, 1]
        out[r, 1] = -p[0] * Y[r, 0]
    aux[0] = Y[0, 0]


@pytest.mark.timeout(120)
def test_multiplier_sign_change_stops_the_run_at_the_zero():
    from wheelchair_ros.model.integrate import STATUS_RELEASE

    w = math.sqrt(G_OVER_L)
    fl = integrate(_oscillator_watched, 0.0, 2.0, np.array([0.3, 0.0]), OSC.params, n_aux=1,
                   watch_aux=np.array([True]))
    assert fl.code == STATUS_RELEASE
    assert abs(fl.t_end - math.pi / (2 * w)) < 1e-9


def test_multiple_shooting_gives_up_on_a_plateau():
    """bvp.MULTIPLE_SHOOTING_STALL: from straight lines at the 160-180 deg volume's elbow-180 chunk
    start (upper arm -51 deg, Release 2 0.41 s) 8-segment multiple shooting sits at a residual of
    about 2 rad; it stops after 7 iterations (was 20, the cap, then 40) saying it stalled, and the
    solvable Piston Cycle 1 Release 2 still converges in 5, as before the rule."""
    import pathlib

    from wheelchair_ros.model.bvp import MULTIPLE_SHOOTING_STALL, _multiple_shooting
    from wheelchair_ros.model.stroke import build_systems, load_stroke_parameters, systems_and_boundaries

    params = load_stroke_parameters(pathlib.Path(__file__).resolve().parents[1] / "config" / "piston_cycle_1.yaml")
    params, S, bc = systems_and_boundaries(params, systems=build_systems(params))
    q0, qf, T = np.array([-0.89011792, -1.0064732]), bc.contact[:2], 0.41
    v, iterations, message = _multiple_shooting(S.arm_c, q0, qf, T, (qf - q0) / T, 8, 40, 20.0)
    assert v is None and "stalled" in message and MULTIPLE_SHOOTING_STALL < iterations <= 8
    q0, T = bc.release1_end, bc.release2_time
    v, iterations, message = _multiple_shooting(S.arm_c, q0, qf, T, (qf - q0) / T, 8, 40, 20.0)
    assert v is not None and iterations == 5 and message == "converged"
