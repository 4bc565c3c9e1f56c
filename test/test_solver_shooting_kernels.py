"""The compiled pieces of the lock phase (model/shooting_kernels.py) against numpy.

The two-arc end map: its residual is recomposed here from the integrator's runs and the projection condition written
out with the reference mass matrix (dynamics.mass_matrix, Table 6.1), and its Jacobian (internal
numerical differentiation on the integrator's batch) is compared with central differences of the
residual.  The return depth: against the run's cubic Hermite as Flow.sample evaluates it."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from wheelchair_ros.model.bvp import SEARCH_RTOL, TIGHT_RTOL
from wheelchair_ros.model.dynamics import mass_matrix
from wheelchair_ros.model.integrate import kernel_array, run_buffers
from wheelchair_ros.model.shooting_kernels import limit_excursion, two_arc
from wheelchair_ros.model.stroke import build_systems, load_stroke_parameters, solve_stroke

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _problem():
    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml", {"lock_time_s": 0.12})
    S = build_systems(params)
    r1 = solve_stroke(params, systems=S).phases["release1"]
    B = np.ascontiguousarray(S.limit.basis, dtype=float).reshape(2, -1)
    s = np.linalg.lstsq(B, r1.events[0].v_after, rcond=None)[0]
    x = np.concatenate([r1.v0, s]) + np.array([0.3, -0.2, 0.1])   # off the solution: a non-zero residual
    return S, r1, B, x


def _end_map(system, t0, t1, y, cols, rtol, jac=True):
    """The numpy reference of the compiled shooting maps: the end state of the run from y and (jac)
    its derivative with respect to y[cols], from one batch run of y and its copies perturbed by
    h = 1e-7 max(1, |y_c|) in column c (Integrate's rows share the nominal run's steps)."""
    cols = list(cols) if jac else []
    h = 1e-7 * np.maximum(1.0, np.abs(y[cols]))
    Y = np.repeat(y[None, :], len(cols) + 1, axis=0)
    for k, c in enumerate(cols):
        Y[k + 1, c] += h[k]
    fl = system.flow(t0, t1, Y, rtol=rtol, atol=rtol * 0.1)
    if not fl.success or abs(fl.t_end - t1) > 1e-12:
        return np.full(len(y), np.nan), np.full((len(y), len(cols)), np.nan)
    end = fl.y_end[0]
    return end, ((fl.y_end[1:] - end[None, :]).T / h[None, :] if jac else None)


def _staged_newton(problem, x0, tol):
    """The numpy reference of the compiled polished solves: bvp.newton at LOOSE_RTOL to
    max(tol, 1e-8), then at most 5 chord iterations at TIGHT_RTOL with the pseudo-inverse (rcond
    1e-13) of its Jacobian, then bvp.newton at TIGHT_RTOL if they stall."""
    from dataclasses import replace

    from wheelchair_ros.model.bvp import LOOSE_RTOL, TIGHT_RTOL, newton

    out = newton(lambda y: problem(y, LOOSE_RTOL, True), x0, tol=max(tol, 1e-8), max_iter=40, max_step=20.0)
    if not out.success:
        return out
    x, pinv = out.x, np.linalg.pinv(out.jacobian, rcond=1e-13)
    for k in range(1, 6):
        r, _ = problem(x, TIGHT_RTOL, False)
        if np.max(np.abs(r)) <= tol:
            return replace(out, x=x, residual=float(np.max(np.abs(r))), iterations=out.iterations + k)
        x = x - pinv @ r
    full = newton(lambda y: problem(y, TIGHT_RTOL, True), x, tol=tol, max_iter=40, max_step=20.0)
    return replace(full, iterations=out.iterations + 5 + full.iterations)


def _two_arc(S, r1, B, x, rtol, jac):
    scratch = run_buffers(4)
    # the arrays in the types bvp.shoot_locked passes (kernel_array: writable), so the test runs the
    # overload the solver runs instead of compiling another (a read-only array is another type)
    return two_arc(S.arm_c.rhs, S.arm_c.params, S.locked_c.rhs, S.locked_c.params, S.locked_c.n_aux, r1.q0, x, B,
                   kernel_array(S.limit.mass_coupling), S.limit.a.astype(float), float(S.limit.b),
                   float(r1.events[0].time), float(r1.duration), np.array([0]), r1.qf, rtol, jac, *scratch)


@pytest.mark.timeout(120)
def test_residual_equals_the_numpy_composition():
    S, r1, B, x = _problem()
    t_lock, T = r1.events[0].time, r1.duration
    ok, r, _, arc1, arc2 = _two_arc(S, r1, B, x, TIGHT_RTOL, False)
    assert ok
    f1 = S.arm_c.flow(0.0, t_lock, np.concatenate([r1.q0, x[:2]]), rtol=TIGHT_RTOL, atol=TIGHT_RTOL * 0.1)
    qc, vc = f1.y_end[0, :2], f1.y_end[0, 2:]
    vp = B @ x[2:]
    f2 = S.locked_c.flow(t_lock, T, np.concatenate([qc, vp]), rtol=TIGHT_RTOL, atol=TIGHT_RTOL * 0.1)
    ref = np.concatenate([[S.limit.a @ qc - S.limit.b], B.T @ mass_matrix(S.arm, qc) @ (vp - vc),
                          [f2.y_end[0, 0] - r1.qf[0]]])
    # the same runs, so the same steps: equal up to the products' rounding (0 seen; bound 1e-13 rad)
    assert np.max(np.abs(r - ref)) <= 1e-13, (r, ref)
    assert np.array_equal(arc1[3], f1.t) and np.array_equal(arc2[4], f2.y)


@pytest.mark.timeout(120)
def test_jacobian_equals_central_differences():
    S, r1, B, x = _problem()
    ok, _, J, _, _ = _two_arc(S, r1, B, x, TIGHT_RTOL, True)
    assert ok
    rtol, eps = 1e-13, 1e-5
    fd = np.empty_like(J)
    for k in range(len(x)):
        dx = np.zeros(len(x))
        dx[k] = eps
        up = _two_arc(S, r1, B, x + dx, rtol, False)[1]
        down = _two_arc(S, r1, B, x - dx, rtol, False)[1]
        fd[:, k] = (up - down) / (2 * eps)
    # forward differences of step 1e-7 (J) against central ones of step 1e-5: both carry O(step)
    # and step-control noise; they agree to 1.9e-7 of the largest entry (bound 1e-5: a margin of ~50)
    scale = np.max(np.abs(fd))
    assert np.max(np.abs(J - fd)) <= 1e-5 * scale, (J, fd)


@pytest.mark.timeout(120)
def test_limit_excursion_equals_the_sampled_hermite():
    """limit_excursion = max(0, max -g) over 16 points a step of Flow.sample's cubic Hermite and the
    run's end, for free-arm runs that come back inside the elbow limit by different depths."""
    S, r1, _, _ = _problem()
    a, b = S.limit.a.astype(float), float(S.limit.b)
    depths = []
    for dv in (np.zeros(2), np.array([2.0, -1.0]), np.array([-3.0, 3.0])):
        fl = S.arm_c.flow(0.0, r1.duration, np.concatenate([r1.q0, r1.v0 + dv]), rtol=TIGHT_RTOL)
        frac = np.arange(16) / 16.0
        t = np.append((fl.t[:-1, None] + np.diff(fl.t)[:, None] * frac[None, :]).ravel(), fl.t[-1])
        ref = max(0.0, float(np.max(b - fl.sample(t)[:, :2] @ a)))
        got = limit_excursion(fl.t, fl.y, fl.f, a, b, 16)
        # the same cubic, summed in another order: equal up to rounding (0 seen; bound 1e-13 rad)
        assert abs(got - ref) <= 1e-13, (got, ref)
        depths.append(got)
    assert len(set(np.round(depths, 6))) == 3 and max(depths) > 0.0, depths


def _newton_two_arc(S, r1, B, x0, rtol, tol, max_iter, lean=False):
    from wheelchair_ros.model.shooting_kernels import newton_two_arc

    scratch = run_buffers(4)
    return newton_two_arc(S.arm_c.rhs, S.arm_c.params, S.locked_c.rhs, S.locked_c.params, S.locked_c.n_aux, r1.q0,
                          x0, B, kernel_array(S.limit.mass_coupling), S.limit.a.astype(float),
                          float(S.limit.b), float(r1.events[0].time), float(r1.duration), np.array([0]), r1.qf, rtol,
                          *scratch, tol, max_iter, 20.0, np.bool_(lean))


@pytest.mark.timeout(120)
@pytest.mark.parametrize("max_iter", [40, 2])
def test_compiled_newton_takes_the_python_newtons_steps(max_iter):
    """newton_two_arc against bvp.newton on the same end map: the same iterate, residual and
    iteration count, converged (40 iterations) or not (2)."""
    from wheelchair_ros.model.bvp import newton
    from wheelchair_ros.model.shooting_kernels import NEWTON_CONVERGED, NEWTON_MAX_ITER

    S, r1, B, x0 = _problem()

    def fun(x):
        ok, r, J, _, _ = _two_arc(S, r1, B, x, SEARCH_RTOL, True)
        return r, J

    ref = newton(fun, x0, tol=1e-7, max_iter=max_iter, max_step=20.0)
    code, x, norm, iterations, J, arc1, _ = _newton_two_arc(S, r1, B, x0, SEARCH_RTOL, 1e-7, max_iter)
    assert code == (NEWTON_CONVERGED if ref.success else NEWTON_MAX_ITER)
    assert ref.success == (max_iter == 40)
    # the same steps on the same numbers: equal here bit for bit; the bounds allow numpy's and
    # SciPy's LAPACK builds (numba solves through SciPy's) to round differently on another CPU
    assert np.max(np.abs(x - ref.x)) <= 1e-12 and abs(norm - ref.residual) <= 1e-12
    assert iterations == ref.iterations and np.max(np.abs(J - ref.jacobian)) <= 1e-12 * np.max(np.abs(J))
    assert arc1[4][0, 2:] == pytest.approx(x[:2], abs=0)            # the arcs are x's runs


@pytest.mark.timeout(120)
def test_lean_newton_takes_the_same_steps_without_the_last_jacobian():
    """newton_two_arc with ``lean`` (a search member: no Jacobian wanted at the converged x) against
    the full one from first guesses of several distances (1 to 4 iterations): the same outcome,
    iterate, residual, iteration count and nominal runs, bit for bit (the nominal row's run does not
    depend on the perturbed rows); the Jacobian is NaN at a converged x only when the last step was
    expected to converge, and equal otherwise."""
    S, r1, B, x0 = _problem()
    x_sol = _newton_two_arc(S, r1, B, x0, SEARCH_RTOL, 1e-7, 40)[1]
    skipped, counts = 0, set()
    for scale in (1e-4, 1e-3, 1e-2, 3e-2, 1e-1, 1.0):
        start = x_sol + scale * (x0 - x_sol)
        full = _newton_two_arc(S, r1, B, start, SEARCH_RTOL, 1e-7, 40)
        lean = _newton_two_arc(S, r1, B, start, SEARCH_RTOL, 1e-7, 40, lean=True)
        assert full[0] == lean[0] == 0 and full[3] == lean[3], (scale, full[0], lean[0], full[3], lean[3])
        assert np.array_equal(full[1], lean[1]) and full[2] == lean[2]
        for arc_full, arc_lean in zip(full[5:], lean[5:]):   # (code, t_end, end states of the batch, t, y, f)
            assert arc_full[0] == arc_lean[0] and arc_full[1] == arc_lean[1]
            assert np.array_equal(arc_full[2][0], arc_lean[2][0])     # the nominal row (a lean run has no other)
            assert all(np.array_equal(u, v) for u, v in zip(arc_full[3:], arc_lean[3:]))
        if np.isnan(lean[4]).all():
            skipped += 1
        else:
            assert np.array_equal(full[4], lean[4])
        counts.add(full[3])
    assert skipped >= 1 and len(counts) >= 3, (skipped, counts)


@pytest.mark.timeout(120)
def test_multiple_shooting_map_equals_the_segment_by_segment_composition():
    """multiple_shooting_map against the same residual and Jacobian assembled in numpy from
    _end_map per segment (each segment's end state minus the next node; the last one's end
    configuration minus qf; identity blocks for the nodes)."""
    from wheelchair_ros.model.bvp import LOOSE_RTOL
    from wheelchair_ros.model.shooting_kernels import multiple_shooting_map

    S, r1, _, _ = _problem()
    system, q0, qf, T, K = S.arm_c, r1.q0, r1.qf, r1.duration, 3
    n, d = 2, 4
    times = np.linspace(0.0, T, K + 1)
    rng = np.random.default_rng(3)
    z = np.concatenate([r1.v0] + [np.concatenate([q0 + (qf - q0) * t / T, (qf - q0) / T]) for t in times[1:-1]])
    z = z + rng.normal(0.0, 0.05, z.shape)
    states = [np.concatenate([q0, z[:n]])] + [z[n + k * d: n + (k + 1) * d] for k in range(K - 1)]
    r_ref, J_ref = np.empty(d * (K - 1) + n), np.zeros((d * (K - 1) + n, len(z)))
    for k in range(K):
        cols = range(n, d) if k == 0 else range(d)
        end, D = _end_map(system, times[k], times[k + 1], states[k], cols, LOOSE_RTOL)
        rows = d if k < K - 1 else n
        r_ref[k * d:k * d + rows] = end[:rows] - (states[k + 1] if k < K - 1 else qf)
        col0 = 0 if k == 0 else n + (k - 1) * d
        J_ref[k * d:k * d + rows, col0:col0 + len(cols)] = D[:rows]
        if k < K - 1:
            J_ref[k * d:k * d + rows, n + k * d:n + (k + 1) * d] -= np.eye(d)
    scratch = run_buffers(d)
    r, J = multiple_shooting_map(system.rhs, system.params, system.n_aux, q0, qf, times, z, LOOSE_RTOL, np.bool_(True),
                                 *scratch)
    # the same runs and differences: equal up to rounding (0 seen; bounds 1e-13 rad and 1e-10 of J's scale)
    assert np.max(np.abs(r - r_ref)) <= 1e-13
    assert np.max(np.abs(J - J_ref)) <= 1e-10 * np.max(np.abs(J_ref))
    # without the Jacobian: the nominal runs alone, the same residual bit for bit, J NaN
    r_lean, J_lean = multiple_shooting_map(system.rhs, system.params, system.n_aux, q0, qf, times, z, LOOSE_RTOL,
                                           np.bool_(False), *scratch)
    assert np.array_equal(r_lean, r) and np.isnan(J_lean).all()


@pytest.mark.timeout(120)
@pytest.mark.parametrize("segments, max_iter, outcome", [(8, 20, "converged"), (16, 20, "converged"),
                                                         (8, 2, "max_iter"), (3, 20, "stalled")])
def test_compiled_multiple_shooting_takes_the_python_newtons_steps(segments, max_iter, outcome):
    """newton_multiple_shooting (lean, one compiled call) against bvp.newton with the stall rule on
    multiple_shooting_map with its Jacobian at every iterate, on Release 2 from the straight line:
    the same outcome, iterate, residual and iteration count, converged (8 and 16 segments, as
    solve_free_phase takes them), out of iterations (2) or stalled (3 segments: a plateau); equal
    here bit for bit, the bounds allow numpy's and SciPy's LAPACK builds to round differently."""
    from wheelchair_ros.model.bvp import (LOOSE_RTOL, MULTIPLE_SHOOTING_STALL, newton)
    from wheelchair_ros.model.shooting_kernels import (NEWTON_CONVERGED, NEWTON_MAX_ITER, NEWTON_STALLED,
                                                       multiple_shooting_map, newton_multiple_shooting)

    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    S = build_systems(params)
    r2 = solve_stroke(params, systems=S).phases["release2"]        # a free phase: the straight line to start
    system, q0, qf, T = S.arm_c, r2.q0, r2.qf, r2.duration
    times = np.linspace(0.0, T, segments + 1)
    v_line = (qf - q0) / T
    z0 = np.concatenate([v_line] + [np.concatenate([q0 + (qf - q0) * (t / T), v_line]) for t in times[1:-1]])
    scratch = run_buffers(4)

    def fun(z):
        return multiple_shooting_map(system.rhs, system.params, system.n_aux, q0, qf, times, z, LOOSE_RTOL,
                                     np.bool_(True), *scratch)

    ref = newton(fun, z0, tol=1e-8, max_iter=max_iter, max_step=20.0, stall=MULTIPLE_SHOOTING_STALL)
    code, z, norm, iterations = newton_multiple_shooting(system.rhs, system.params, system.n_aux, q0, qf, times, z0,
                                                         LOOSE_RTOL, *scratch, 1e-8, max_iter, 20.0,
                                                         MULTIPLE_SHOOTING_STALL)
    expected = {"converged": NEWTON_CONVERGED, "max_iter": NEWTON_MAX_ITER, "stalled": NEWTON_STALLED}[outcome]
    assert ref.message.startswith({"converged": "converged", "max_iter": "no convergence", "stalled": "stalled"}[outcome])
    assert code == expected and iterations == ref.iterations and iterations >= 2, (code, iterations, ref.message)
    assert np.max(np.abs(z - ref.x)) <= 1e-12 and abs(norm - ref.residual) <= 1e-12


@pytest.mark.timeout(120)
@pytest.mark.parametrize("lock_time", [0.12, 0.01])
def test_search_member_equals_its_numpy_composition(lock_time):
    """bvp.search_locked (one compiled call: the first guess, Newton, the judgement's two runs)
    against the same steps made one by one: the first guess from Integrate's free run and numpy's
    lstsq, newton_two_arc on it, and the judgement as stroke._lock_member made it in numpy (the
    free run with the limit's event, the lock multiplier from CompiledSystem.derivatives): the same
    solution and arcs, the same early-arrival verdict, the same lock torques, to 1e-12 (equal here
    bit for bit; numba's lstsq goes through SciPy's LAPACK).  At 0.01 s (before the family's edge,
    0.0172 s) the elbow enters its range at the lock (approach speed -2.7 rad/s): no judgement."""
    from wheelchair_ros.model.bvp import LOOSE_RTOL, SEARCH_RTOL, search_locked

    S, r1, B, _ = _problem()
    q0, qf, T = r1.q0, r1.qf, r1.duration
    v_line = (qf - q0) / T
    guess = S.arm_c.flow(0.0, lock_time, np.concatenate([q0, v_line]), rtol=LOOSE_RTOL, atol=LOOSE_RTOL * 0.1)
    x0 = np.concatenate([v_line, np.linalg.lstsq(B, guess.y_end[0, 2:], rcond=None)[0]])
    at = _replace_lock(r1, lock_time)
    code, x, _, iterations, _, arc1, arc2 = _newton_two_arc(S, at, B, x0, SEARCH_RTOL, 1e-7, 40)
    sol, judged = search_locked(S.arm_c, S.locked_c, S.limit, q0, qf, T, lock_time, v_line,
                                judge_until=lock_time * (1.0 - 1e-6))
    assert code == 0 and sol.success and sol.iterations == iterations
    assert np.max(np.abs(sol.v0 - x[:2])) <= 1e-12
    for arc, ref in zip(sol.arcs, (arc1, arc2)):
        assert arc.flow.y.shape == ref[4].shape and np.max(np.abs(arc.flow.y - ref[4])) <= 1e-12
    assert np.max(np.abs(sol.events[0].v_after - B @ x[2:])) <= 1e-12
    approach = float(S.limit.a @ arc1[2][0, 2:])
    assert (judged is not None) == (approach > 0.0) and (approach > 0.0) == (lock_time == 0.12)
    if judged is None:
        return
    early = S.arm_c.flow(0.0, lock_time * (1.0 - 1e-6), np.concatenate([q0, x[:2]]), rtol=SEARCH_RTOL,
                         atol=SEARCH_RTOL * 0.1, events=S.limit.events(2))
    assert judged.early_code == early.code and judged.early_t == pytest.approx(early.t_end, abs=1e-12)
    lam = S.locked_c.derivatives(arc2[3], arc2[4])[1][:, 0]
    assert np.max(np.abs(judged.lock_multiplier - lam)) <= 1e-12 * np.max(np.abs(lam))


def _replace_lock(r1, lock_time):
    """r1 with its lock at ``lock_time`` (what _newton_two_arc reads of it: the lock's time)."""
    from dataclasses import replace
    return replace(r1, events=[replace(r1.events[0], time=lock_time)])


@pytest.mark.timeout(120)
def test_polished_two_arc_takes_bvp_solves_stages():
    """shooting_kernels.lock_member polishing (bvp.shoot_locked's solve) against the stages it compiles
    made in numpy (_staged_newton: Newton at LOOSE_RTOL, chord iterations at TIGHT_RTOL) on the
    two-arc end map from the same first guess: the same iterate, residual and iteration count, to
    1e-12."""
    from wheelchair_ros.model.bvp import LOOSE_RTOL, TIGHT_RTOL, _two_arc_args
    from wheelchair_ros.model.integrate import entry_point
    from wheelchair_ros.model.shooting_kernels import lock_member

    S, r1, B, x0 = _problem()
    q0, qf, T, t_lock = r1.q0, r1.qf, r1.duration, r1.events[0].time
    v_guess = x0[:2]
    guess = S.arm_c.flow(0.0, t_lock, np.concatenate([q0, v_guess]), rtol=LOOSE_RTOL, atol=LOOSE_RTOL * 0.1)
    start = np.concatenate([v_guess, np.linalg.lstsq(B, guess.y_end[0, 2:], rcond=None)[0]])

    def problem(x, rtol, jac):
        ok, r, J, _, _ = _two_arc(S, r1, B, x, rtol, jac)
        return r, (J if jac else None)

    ref = _staged_newton(problem, start, 1e-10)
    code, x, norm, iterations, *_ = entry_point(lock_member)(
        *_two_arc_args(S.arm_c, S.locked_c, S.limit, q0, v_guess, qf, T, t_lock, 0), LOOSE_RTOL, LOOSE_RTOL, TIGHT_RTOL,
        *run_buffers(4), 1e-8, 1e-10, 40, 20.0, 0.0)
    assert ref.success and code == 0 and iterations == ref.iterations
    assert np.max(np.abs(x - ref.x)) <= 1e-12 and abs(norm - ref.residual) <= 1e-12


@pytest.mark.timeout(120)
@pytest.mark.parametrize("phase", ["release2", "push"])
def test_polished_shooting_takes_the_numpy_stages(phase):
    """shooting_kernels.polish_shooting (bvp.shoot_free for Release 2: basis I, both coordinates
    aimed; bvp.shoot_constrained for Push: the hub's one-column tangent basis, the wheel aimed)
    against _staged_newton on the numpy end map (_end_map, D[aims] @ basis), from a first guess off
    the solution: the same iterate, residual and iteration count, to 1e-12 (equal here bit for bit);
    and the run it returns is the reported trajectory's (bvp._free_solution takes it)."""
    from wheelchair_ros.model.bvp import LOOSE_RTOL
    from wheelchair_ros.model.impact import tangent_basis
    from wheelchair_ros.model.integrate import entry_point
    from wheelchair_ros.model.shooting_kernels import polish_shooting

    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    S = build_systems(params)
    stroke = solve_stroke(params, systems=S)
    ph = stroke.phases[phase]
    q0, qf, T = ph.q0, ph.qf, ph.duration
    if phase == "release2":
        system, basis, aims = S.arm_c, np.eye(2), [0, 1]
        u0 = ph.v0 * 1.05
    else:
        system, aims = S.push_c, [2]
        basis = tangent_basis(S.hub.jacobian(q0))
        basis = -basis if basis[2, 0] < 0 else basis
        u0 = basis.T @ ph.v0 * 1.05
    n = system.n

    def problem(u, rtol, jac):
        end, D = _end_map(system, 0.0, T, np.concatenate([q0, basis @ u]), range(n, 2 * n), rtol, jac)
        return end[aims] - qf[aims], (D[aims] @ basis if jac else None)

    ref = _staged_newton(problem, u0, 1e-10)
    code, u, norm, iterations, run = entry_point(polish_shooting)(
        system.rhs, kernel_array(system.params), int(system.n_aux), kernel_array(q0), kernel_array(qf), float(T),
        kernel_array(basis), kernel_array(aims, np.int64), kernel_array(u0), LOOSE_RTOL, TIGHT_RTOL, *run_buffers(2 * n),
        1e-10, 40, 20.0)
    assert ref.success and code == 0 and iterations == ref.iterations and iterations > 1
    assert np.max(np.abs(u - ref.x)) <= 1e-12 and abs(norm - ref.residual) <= 1e-12
    # the run it hands back is the one a fresh integration from u at TIGHT_RTOL makes, bit for bit
    fl = system.flow(0.0, T, np.concatenate([q0, basis @ u]), rtol=TIGHT_RTOL, atol=TIGHT_RTOL * 0.1)
    assert run[0] == fl.code and run[1] == fl.t_end and np.array_equal(run[2], fl.y_end)
    assert all(np.array_equal(a, b) for a, b in zip(run[3:], (fl.t, fl.y, fl.f)))


@pytest.mark.timeout(120)
@pytest.mark.parametrize("kind", ["approach", "depth"])
def test_family_root_is_scipys_brentq_over_the_same_members(kind):
    """bvp.LockShooting.family_root (shooting_kernels.lock_members: brentq.c's steps compiled,
    members solved inside) against scipy.optimize.brentq calling Python for every value, each a
    member solved by LockShooting.search from stroke.solve_lock_phase's seed (the secant through the
    two nearest converged members of the pool): the same root and the same members in the same
    order, bit for bit.  Release 1 of Piston Cycle 1, bracketing the family's edge (the approach
    speed changes sign near 0.0172 s) and the admissible rule's margin boundary (the inside
    excursion reaches 0.5 deg near 0.0268 s)."""
    import math

    from scipy.optimize import brentq

    from wheelchair_ros.model.bvp import LockShooting
    from wheelchair_ros.model.shooting_kernels import ROOT_APPROACH, ROOT_CONVERGED, ROOT_DEPTH, limit_excursion

    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    S = build_systems(params)
    r1 = solve_stroke(params, systems=S).phases["release1"]
    P = LockShooting(S.arm_c, S.locked_c, S.limit, r1.q0, r1.qf, r1.duration, name="release1")
    T, v_line = r1.duration, (r1.qf - r1.q0) / r1.duration
    depth_kind = kind == "depth"
    margin = math.radians(0.5) if depth_kind else 0.0
    pool: dict[float, object] = {}

    def seed(t):
        done = sorted((u for u in pool if pool[u].success), key=lambda u: abs(u - t))
        if len(done) >= 2:
            (ta, tb), (va, vb) = done[:2], (pool[done[0]].v0, pool[done[1]].v0)
            return va + (vb - va) * (t - ta) / (tb - ta)
        return pool[done[0]].v0 if done else v_line

    def value(t):
        if t not in pool:
            pool[t] = P.search(t, seed(t), judge_until=t * (1.0 - 1e-6) if depth_kind else 0.0)[0]
        run = pool[t]
        if not run.success:
            return math.nan
        if depth_kind:
            return limit_excursion(*run.free_run, S.limit.a.astype(float), float(S.limit.b), 16) - margin
        return float(S.limit.a @ run.v_before)

    a, b = (0.0175, 0.06) if depth_kind else (0.06 * T, 0.5 * T)
    for t in (a, b):
        value(t)
    start = dict(pool)
    known = {t: value(t) for t in start}
    assert known[a] < 0.0 < known[b], known
    ref = brentq(value, a, b, xtol=1e-5 * T)
    solved = [t for t in pool if t not in start]
    outcome, got, new = P.family_root(ROOT_DEPTH if depth_kind else ROOT_APPROACH, a, b, 1e-5 * T,
                                      [(t, m.success, m.v0, not depth_kind) for t, m in start.items()], known, v_line,
                                      margin=margin)
    assert outcome == ROOT_CONVERGED and got == ref and len(solved) >= 4, (outcome, got, ref, solved)
    assert [t for t, *_ in new] == solved
    for t, run, judged, depth in new:
        assert np.array_equal(run.v0, pool[t].v0) and np.array_equal(run.y_end, pool[t].y_end)
        assert (judged is not None) == depth_kind
        if depth_kind:
            assert depth - margin == value(t)


@pytest.mark.timeout(120)
def test_scan_is_search_at_each_time_in_turn():
    """bvp.LockShooting.scan (lock_members, SCAN: judged members at given lock times, each seeded
    from the pool grown by the ones before it) against LockShooting.search called in turn from
    stroke.solve_lock_phase's seed over the same growing pool: the same members (start velocities,
    end states, judgements) bit for bit; Release 1 of Piston Cycle 1 on the 16-point scan."""
    from wheelchair_ros.model.bvp import LockShooting

    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    S = build_systems(params)
    r1 = solve_stroke(params, systems=S).phases["release1"]
    P = LockShooting(S.arm_c, S.locked_c, S.limit, r1.q0, r1.qf, r1.duration, name="release1")
    T, v_line = r1.duration, (r1.qf - r1.q0) / r1.duration
    times = [float(t) for t in np.linspace(0.01 * T, T * (1.0 - 1e-4), 16)]
    pool: dict[float, object] = {}

    def seed(t):
        done = sorted((u for u in pool if pool[u][0].success), key=lambda u: abs(u - t))
        if len(done) >= 2:
            (ta, tb), (va, vb) = done[:2], (pool[done[0]][0].v0, pool[done[1]][0].v0)
            return va + (vb - va) * (t - ta) / (tb - ta)
        return pool[done[0]][0].v0 if done else v_line

    for t in times:
        pool[t] = P.search(t, seed(t), judge_until=t * (1.0 - 1e-6))
    got = P.scan(times, [], v_line)
    assert [t for t, *_ in got] == times and sum(run.success for run, _ in pool.values()) >= 12
    for t, run, judged in got:
        ref, ref_judged = pool[t]
        assert run.success == ref.success and np.array_equal(run.v0, ref.v0), t
        if run.success:
            assert np.array_equal(run.y_end, ref.y_end) and (judged is None) == (ref_judged is None), t
            if judged is not None:
                assert judged.early_code == ref_judged.early_code
                assert np.array_equal(judged.lock_multiplier, ref_judged.lock_multiplier)


def _simulate_in_python(free, locked, limit, q0, v0, duration, rtol, max_events=10):
    """bvp.simulate_with_limit's loop made of Python calls: CompiledSystem.flow for each arc (the
    limit as an event on the free arm, the lock multiplier watched on the locked one) and
    LinearLimit.project (impact.project_velocity in numpy) at each lock."""
    from wheelchair_ros.model.bvp import Arc, PhaseEvent
    from wheelchair_ros.model.integrate import STATUS_LIMIT, STATUS_RELEASE

    n = free.n
    A, b = limit.events(n)
    arcs, events = [], []
    t, y, on_limit = 0.0, np.concatenate([q0, v0]), False
    for _ in range(max_events + 1):
        if not on_limit:
            fl = free.flow(t, duration, y, rtol=rtol, atol=rtol * 0.1, events=(A, b))
            arcs.append(Arc(free.name, fl))
            if fl.code == STATUS_LIMIT and fl.t_end < duration - 1e-12:
                qc, vc = fl.y_end[0, :n], fl.y_end[0, n:]
                vp = limit.project(qc, vc)
                events.append(PhaseEvent("lock", fl.t_end, qc.copy(), vc.copy(), vp.copy()))
                t, y, on_limit = fl.t_end, np.concatenate([qc, vp]), True
                continue
        else:
            fl = locked.flow(t, duration, y, rtol=rtol, atol=rtol * 0.1, watch_aux=np.ones(locked.n_aux, dtype=bool))
            arcs.append(Arc(locked.name, fl))
            if fl.code == STATUS_RELEASE and fl.t_end < duration - 1e-12:
                yc = fl.y_end[0]
                events.append(PhaseEvent("release", fl.t_end, yc[:n].copy(), yc[n:].copy(), yc[n:].copy()))
                t, y, on_limit = fl.t_end, yc.copy(), False
                continue
        break
    return arcs, events


@pytest.mark.timeout(120)
def test_compiled_forward_simulation_is_the_python_loop():
    """bvp.simulate_with_limit (shooting_kernels.simulate_limit: the event loop and the projection
    onto the limit compiled) against the same loop made of Python calls (_simulate_in_python) from
    Release 1's start with its own and 40 perturbed start velocities, over Release 1 and over 0.4 s
    (locks, a lock then a release, no event): the same events and arcs; equal here bit for bit (the
    bound, 1e-12, allows numba's and numpy's LAPACK builds to round the projection differently)."""
    from wheelchair_ros.model.bvp import TIGHT_RTOL, simulate_with_limit

    params = load_stroke_parameters(ROOT / "config" / "piston_cycle_1.yaml")
    S = build_systems(params)
    r1 = solve_stroke(params, systems=S).phases["release1"]
    rng = np.random.default_rng(1)
    starts = [r1.v0] + [r1.v0 + rng.normal(size=2) * 4.0 for _ in range(40)]
    seen = set()
    for duration in (r1.duration, 0.4):
        for v0 in starts:
            try:
                ref = _simulate_in_python(S.arm_c, S.locked_c, S.limit, r1.q0, v0, duration, TIGHT_RTOL)
            except RuntimeError:
                continue
            arcs, events = simulate_with_limit(S.arm_c, S.locked_c, S.limit, r1.q0, v0, duration)
            kinds = tuple(e.kind for e in events)
            assert kinds == tuple(e.kind for e in ref[1]) and len(arcs) == len(ref[0]), (kinds, v0)
            seen.add(kinds)
            for got, want in zip(events, ref[1]):
                assert abs(got.time - want.time) <= 1e-12 and np.max(np.abs(got.v_after - want.v_after)) <= 1e-12
            for got, want in zip(arcs, ref[0]):
                assert got.system == want.system and got.flow.code == want.flow.code
                assert np.max(np.abs(got.flow.y[-1] - want.flow.y[-1])) <= 1e-12
    assert {(), ("lock",), ("lock", "release")} <= seen, seen
