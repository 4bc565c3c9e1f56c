"""Compiled pieces of the phase BVPs: the residual and Jacobian of the lock phase's two-arc
shooting problem (:func:`.bvp.shoot_locked`) and Newton's loop on it, a whole member of the
lock-time search with the runs that judge it (:func:`.bvp.search_locked`) or polished
(:func:`.bvp.shoot_locked`), single shooting (:func:`.bvp.shoot_free`), the depth of a run's
return inside the limit (the admissible rule's margin, :func:`.stroke._return_depth`), and the
residual and Jacobian of multiple shooting (:func:`.bvp._multiple_shooting`).

A Newton iteration of the lock phase (thesis 8.2-8.3: free motion, an impact onto the joint limit
at a prescribed time, motion on the limit) needs both arcs integrated with their perturbed copies
and a few small products with the mass matrix.  Done in numpy, the glue around the two
integrations cost as much as the integrations; here it is one compiled call.

Unknowns x = [v0 (n), s (m)]: the initial velocities and the post-impact tangent speeds
(v+ = B s, B a basis of the limit's tangent space).  Residual r = [g(q(t_lock)), B^T M(q_c)
(v+ - v-) (the projection condition, Eq. 8.16), q(T)[aims] - qf[aims]].  The Jacobian comes from
the perturbed rows of each batch (internal numerical differentiation, :mod:`.integrate`): rows
1..n of the free arc perturb v0 by h, the last m rows of the locked arc perturb s by hs, both
1e-7 max(1, |x|).  M(q)_ij = C_ij cos(q_i - q_j) (Table 6.1).
"""

from __future__ import annotations

import warnings

import numba as nb
import numpy as np
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.typed import List

from wheelchair_ros.model._jit import CACHED
from wheelchair_ros.model.integrate import STATUS_LIMIT, STATUS_RELEASE, integrate_batch, rhs_many

warnings.filterwarnings("ignore", message="First-class function type feature is experimental",
                        category=NumbaExperimentalFeatureWarning)
"""The kernels take the right-hand sides as first-class functions (:mod:`.integrate`'s design);
lock_members passes them on from several branches, and numba then flags that use, once, when it
compiles, which tells a user running a command nothing."""


@nb.njit(**CACHED)
def _fd_step(x):
    return 1e-7 * max(1.0, abs(x))


@nb.njit(**CACHED)
def _projection(B, C, q, dv, out, row):
    """out[row + j] = (B^T M(q) dv)_j."""
    n, m = B.shape
    for j in range(m):
        acc = 0.0
        for i in range(n):
            mv = 0.0
            for k in range(n):
                mv += C[i, k] * np.cos(q[i] - q[k]) * dv[k]
            acc += B[i, j] * mv
        out[row + j] = acc


@nb.njit(**CACHED)
def two_arc(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, x, B, C, a, b, t_lock, duration,
            aims, qf, rtol, jac, T_out, Y_out, F_out):
    """Residual and (``jac``) Jacobian of the two-arc problem at x (see module docstring).

    Returns (ok, r, J, arc1, arc2), each arc (code, t_end, Y_end, t, y, f) of the integrator's
    nominal run; ok is False (r and J NaN) when an arc fails or the locked arc stops early.
    ``T_out``, ``Y_out``, ``F_out`` are the integrator's scratch for a nominal run (their length
    is the step limit + 2)."""
    n = q0.shape[0]
    m = B.shape[1]
    d = 2 * n
    k_aims = aims.shape[0]
    size = 1 + m + k_aims
    r = np.full(size, np.nan)
    J = np.full((size, n + m), np.nan)
    atol = rtol * 0.1
    vp = np.zeros(n)
    for i in range(n):
        for j in range(m):
            vp[i] += B[i, j] * x[n + j]
    rows = n + 1 if jac else 1
    Y1 = np.empty((rows, d))
    h = np.empty(n)
    for k in range(rows):
        for i in range(n):
            Y1[k, i] = q0[i]
            Y1[k, n + i] = x[i]
    for i in range(n):
        h[i] = _fd_step(x[i])
        if jac:
            Y1[1 + i, n + i] += h[i]
    max_steps = T_out.shape[0] - 2
    no_A, no_b, no_armed = np.zeros((0, d)), np.zeros(0), np.zeros(0, dtype=np.bool_)
    # np.int64(0), not 0: numba compiles a callee once per literal argument, so a literal 0 would
    # compile a second integrate_batch besides the one Python calls (the same holds for jac below)
    code1, n1, t1, Y1e, _ = integrate_batch(rhs_free, 0.0, t_lock, Y1, p_free, rtol, atol, 1e300, max_steps,
                                            no_A, no_b, no_armed, np.int64(0), np.zeros(0, dtype=np.bool_), T_out,
                                            Y_out, F_out)
    arc1 = (code1, t1, Y1e, T_out[:n1].copy(), Y_out[:n1].copy(), F_out[:n1].copy())
    empty = (np.int64(-99), np.nan, np.zeros((0, d)), np.zeros(0), np.zeros((0, d)), np.zeros((0, d)))
    if code1 < 0:
        return False, r, J, arc1, empty
    extra = m if jac else 0
    Y2 = np.empty((rows + extra, d))
    hs = np.empty(m)
    for k in range(rows + extra):
        for i in range(n):
            Y2[k, i] = Y1e[k, i] if k < rows else Y1e[0, i]
            Y2[k, n + i] = vp[i]
    for j in range(m):
        hs[j] = _fd_step(x[n + j])
        if jac:
            for i in range(n):
                Y2[rows + j, n + i] += B[i, j] * hs[j]
    code2, n2, t2, Y2e, _ = integrate_batch(rhs_locked, t_lock, duration, Y2, p_locked, rtol, atol, 1e300,
                                            max_steps, no_A, no_b, no_armed, n_aux_locked,
                                            np.zeros(n_aux_locked, dtype=np.bool_), T_out, Y_out, F_out)
    arc2 = (code2, t2, Y2e, T_out[:n2].copy(), Y_out[:n2].copy(), F_out[:n2].copy())
    if code2 < 0 or abs(t2 - duration) > 1e-12:
        return False, r, J, arc1, arc2
    g = np.empty(rows)
    for k in range(rows):
        acc = 0.0
        for i in range(n):
            acc += Y1e[k, i] * a[i]
        g[k] = acc - b
    dv = np.empty(n)
    for i in range(n):
        dv[i] = vp[i] - Y1e[0, n + i]
    r[0] = g[0]
    _projection(B, C, Y1e[0, :n], dv, r, 1)
    for c in range(k_aims):
        r[1 + m + c] = Y2e[0, aims[c]] - qf[aims[c]]
    if not jac:
        return True, r, J, arc1, arc2
    J[:, :] = 0.0
    proj = np.empty(m)
    for i in range(n):
        J[0, i] = (g[1 + i] - g[0]) / h[i]
        for k in range(n):
            dv[k] = vp[k] - Y1e[1 + i, n + k]
        _projection(B, C, Y1e[1 + i, :n], dv, proj, 0)
        for j in range(m):
            J[1 + j, i] = (proj[j] - r[1 + j]) / h[i]
        for c in range(k_aims):
            J[1 + m + c, i] = (Y2e[1 + i, aims[c]] - Y2e[0, aims[c]]) / h[i]
    col = np.empty(n)
    for jj in range(m):
        # column jj of B^T M(q_c) B: the projection condition is linear in s
        for i in range(n):
            col[i] = B[i, jj]
        _projection(B, C, Y1e[0, :n], col, proj, 0)
        for j in range(m):
            J[1 + j, n + jj] = proj[j]
    for j in range(m):
        for c in range(k_aims):
            J[1 + m + c, n + j] = (Y2e[rows + j, aims[c]] - Y2e[0, aims[c]]) / hs[j]
    return True, r, J, arc1, arc2


@nb.njit(**CACHED)
def limit_excursion(t, y, f, a, b, per_step):
    """The largest -g(q) = b - a . q over a run (the deepest return inside a linear limit), with q
    from the cubic Hermite of the run's steps (t, y, f: its times, states and derivatives, as
    :meth:`.integrate.Flow.sample` interpolates) at ``per_step`` equally spaced points a step and at
    the run's end; at least 0."""
    n = a.shape[0]
    deepest = 0.0
    for i in range(t.shape[0] - 1):
        h = t[i + 1] - t[i]
        for k in range(per_step):
            s = (t[i] + h * (k / per_step)) - t[i]
            s2 = s * s
            aq = 0.0
            for j in range(n):
                m = (y[i + 1, j] - y[i, j]) / h
                kk = (f[i, j] + f[i + 1, j] - 2.0 * m) / h
                c3, c2 = kk / h, (m - f[i, j]) / h - kk
                aq += a[j] * (y[i, j] + f[i, j] * s + c2 * s2 + c3 * (s2 * s))
            deepest = max(deepest, b - aq)
    aq = 0.0
    for j in range(n):
        aq += a[j] * y[t.shape[0] - 1, j]
    return max(deepest, b - aq)


NEWTON_CONVERGED, NEWTON_MAX_ITER, NEWTON_NO_START, NEWTON_SINGULAR, NEWTON_LINE_SEARCH, NEWTON_STALLED = range(6)
"""Outcomes of :func:`newton_two_arc` and :func:`newton_multiple_shooting`, the cases of :func:`.bvp.newton`."""


@nb.njit(**CACHED)
def _inf_norm(r):
    """max |r_i| (NaN if any entry is NaN; 0 for an empty r), as :func:`.bvp._norm`."""
    out = 0.0
    for v in r:
        if v != v:
            return np.nan
        out = max(out, abs(v))
    return out


@nb.njit(**CACHED)
def _newton_step(J, r):
    """The Newton step J^-1 r: LU for a square finite Jacobian, least squares (rcond 1e-13) when
    it is singular or not square (as :func:`.bvp._step_solve`)."""
    if J.shape[0] == J.shape[1] and np.all(np.isfinite(J)):
        try:
            return np.linalg.solve(J, r)
        except Exception:   # noqa: BLE001 -- numba raises LinAlgError for a singular matrix
            pass
    return np.linalg.lstsq(J, r, 1e-13)[0]


@nb.njit(**CACHED)
def _damped_step(J, r, max_step):
    """The Newton loops' step: -J^-1 r (:func:`_newton_step`) capped at ``max_step`` in inf-norm,
    and its inf-norm before the cap (not finite: a singular Jacobian)."""
    dx = -_newton_step(J, r)
    big = _inf_norm(dx)
    if np.isfinite(big) and big > max_step:
        dx *= max_step / big
    return dx, big


@nb.njit(**CACHED)
def _expects_convergence(norm, norm_prev, tol):
    """A lean Newton loop's guess that the next full step converges: the last two residuals
    ``norm_prev``, ``norm`` extrapolated quadratically (norm^3 / norm_prev^2) reach a tenth of ``tol``."""
    return norm_prev < np.inf and norm * norm * norm <= 0.1 * tol * norm_prev * norm_prev


@nb.njit(**CACHED)
def newton_two_arc(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, x0, B, C, a, b, t_lock, duration,
                   aims, qf, rtol, T_out, Y_out, F_out, tol, max_iter, max_step, lean):
    """:func:`.bvp.newton` (damped Gauss-Newton: the step capped at ``max_step``, halved until the
    residual's inf-norm decreases by the Armijo factor) on :func:`two_arc` at integrator tolerance
    ``rtol``, in one compiled loop.  Returns (outcome, x, residual norm, iterations, J, arc1, arc2):
    outcome one of the NEWTON_* codes, J the Jacobian at x, the arcs of x's runs.

    ``lean``: the caller has no use for the Jacobian at the converged x (J is then NaN when Newton
    converged), so a full step that is expected to converge is tried without the perturbed rows:
    expected when the last two residuals ``norm_prev``, ``norm`` extrapolate quadratically
    (``norm^3 / norm_prev^2``) to at most a tenth of ``tol``.  When the step is taken but does not
    converge, the Jacobian is computed there after all.  The nominal row's run does not depend on
    the perturbed rows (the step size follows row 0 alone, :mod:`.integrate`), so x, the residuals
    and the arcs are the same bit for bit either way; only the work differs."""
    x = x0.copy()
    ok, r, J, arc1, arc2 = two_arc(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, x, B, C, a, b, t_lock,
                                   duration, aims, qf, rtol, np.bool_(True), T_out, Y_out, F_out)   # not a literal
    norm = _inf_norm(r)
    if not np.isfinite(norm):
        return NEWTON_NO_START, x, norm, 0, J, arc1, arc2
    norm_prev = np.inf
    for it in range(1, max_iter + 1):
        if norm <= tol:
            return NEWTON_CONVERGED, x, norm, it - 1, J, arc1, arc2
        expect = lean and _expects_convergence(norm, norm_prev, tol)
        dx, big = _damped_step(J, r, max_step)
        if not np.isfinite(big):
            return NEWTON_SINGULAR, x, norm, it, J, arc1, arc2
        alpha = 1.0
        found = False
        jac = np.bool_(True)
        for _ in range(30):
            x_try = x + alpha * dx
            jac = np.bool_(not (expect and alpha == 1.0))
            ok, r_try, J_try, a1, a2 = two_arc(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, x_try, B, C,
                                               a, b, t_lock, duration, aims, qf, rtol, jac, T_out, Y_out, F_out)
            n_try = _inf_norm(r_try)
            if np.isfinite(n_try) and (n_try < (1.0 - 1e-4 * alpha) * norm or n_try <= tol):
                found = True
                break
            alpha *= 0.5
        if not found:
            return NEWTON_LINE_SEARCH, x, norm, it, J, arc1, arc2
        if not jac and n_try > tol:   # expected to converge, but did not: the Jacobian there after all
            ok, r_try, J_try, a1, a2 = two_arc(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, x_try, B, C,
                                               a, b, t_lock, duration, aims, qf, rtol, np.bool_(True), T_out, Y_out,
                                               F_out)
        norm_prev = norm
        x, r, J, norm, arc1, arc2 = x_try, r_try, J_try, n_try, a1, a2
        if alpha * big < 1e-15 * max(1.0, _inf_norm(x)):
            break
    return (NEWTON_CONVERGED if norm <= tol else NEWTON_MAX_ITER), x, norm, max_iter, J, arc1, arc2


@nb.njit(**CACHED)
def _first_guess(rhs_free, p_free, q0, v_guess, B, t_lock, rtol, T_out, Y_out, F_out):
    """x0 = [v_guess, s] for the two-arc Newton: s the least-squares tangent speeds (on the basis B)
    of the free run's velocity at the lock, from (q0, v_guess) at ``rtol``; s = 0 if that run fails."""
    n = q0.shape[0]
    m = B.shape[1]
    d = 2 * n
    Y0 = np.empty((1, d))
    for i in range(n):
        Y0[0, i] = q0[i]
        Y0[0, n + i] = v_guess[i]
    code, _, _, Ye, _ = integrate_batch(rhs_free, 0.0, t_lock, Y0, p_free, rtol, rtol * 0.1, 1e300,
                                        T_out.shape[0] - 2, np.zeros((0, d)), np.zeros(0), np.zeros(0, dtype=np.bool_),
                                        np.int64(0), np.zeros(0, dtype=np.bool_), T_out, Y_out, F_out)
    x0 = np.zeros(n + m)
    for i in range(n):
        x0[i] = v_guess[i]
    if code >= 0:
        s = np.linalg.lstsq(B, Ye[0, n:].copy())[0]
        for j in range(m):
            x0[n + j] = s[j]
    return x0


@nb.njit(**CACHED)
def lock_member(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, v_guess, B, C, a, b, t_lock, duration,
                aims, qf, guess_rtol, rtol, polish_rtol, T_out, Y_out, F_out, tol, polish_tol, max_iter, max_step,
                early_end):
    """A lock-phase member in one compiled call: the first guess (:func:`_first_guess` at
    ``guess_rtol``) and :func:`newton_two_arc` at ``rtol`` to ``tol``, then one of two endings.  (One
    kernel for both: each compiled kernel is a library of about 1 MB that every command loads at
    start-up, some 40 ms.)

    * ``polish_rtol`` > 0, the polished solve of :func:`.bvp.shoot_locked` (the stages of
      :func:`.bvp._shoot`): at most 5 chord iterations at ``polish_rtol`` with the pseudo-inverse
      (rcond 1e-13) of Newton's last Jacobian until the residual's inf-norm is at most
      ``polish_tol``, then, if they do not get there, Newton at ``polish_rtol`` to ``polish_tol``
      from where they stopped.  The arcs returned are Newton's runs (the caller re-integrates).
    * else a member of a lock-time search (:func:`.bvp.search_locked`; Newton ``lean``, as its
      Jacobian is not used after convergence): when ``early_end`` > 0,
      Newton converged and the elbow reaches the limit from inside (approach speed a . v- > 0), the
      judgement's two runs (:func:`.stroke._lock_member`): the free run from the solution to
      ``early_end`` with the limit as an event (an earlier arrival from inside stops it), and the
      lock multiplier (aux[0] of the locked system) at the locked arc's steps.

    Returns (outcome, x, norm, iterations, arc1, arc2, judged, early_code, early_t, lam): judged
    False when the judgement's runs were not made (early_code -99, early_t NaN, lam empty)."""
    n = q0.shape[0]
    d = 2 * n
    x0 = _first_guess(rhs_free, p_free, q0, v_guess, B, t_lock, guess_rtol, T_out, Y_out, F_out)
    outcome, x, norm, iterations, J, arc1, arc2 = newton_two_arc(
        rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, x0, B, C, a, b, t_lock, duration, aims, qf, rtol,
        T_out, Y_out, F_out, tol, max_iter, max_step, np.bool_(polish_rtol <= 0.0))
    early_code, early_t, lam = np.int64(-99), np.nan, np.zeros(0)
    if polish_rtol > 0.0:
        if outcome != NEWTON_CONVERGED:
            return outcome, x, norm, iterations, arc1, arc2, False, early_code, early_t, lam
        P = np.linalg.pinv(J, 1e-13)
        for k in range(1, 6):
            _, r, _, _, _ = two_arc(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, x, B, C, a, b, t_lock,
                                    duration, aims, qf, polish_rtol, np.bool_(False), T_out, Y_out, F_out)
            norm = _inf_norm(r)
            if norm <= polish_tol:
                return NEWTON_CONVERGED, x, norm, iterations + k, arc1, arc2, False, early_code, early_t, lam
            x = x - P @ r
        outcome, x, norm, full, _, arc1, arc2 = newton_two_arc(
            rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, x, B, C, a, b, t_lock, duration, aims, qf,
            polish_rtol, T_out, Y_out, F_out, polish_tol, max_iter, max_step, np.bool_(False))
        return outcome, x, norm, iterations + 5 + full, arc1, arc2, False, early_code, early_t, lam
    approach = 0.0
    if outcome == NEWTON_CONVERGED and arc1[2].shape[0] > 0:
        for i in range(n):
            approach += a[i] * arc1[2][0, n + i]
    judged = early_end > 0.0 and outcome == NEWTON_CONVERGED and approach > 0.0
    if judged:
        Y0 = np.empty((1, d))
        A = np.zeros((1, d))
        for i in range(n):
            Y0[0, i] = q0[i]
            Y0[0, n + i] = x[i]
            A[0, i] = a[i]
        early_code, _, early_t, _, _ = integrate_batch(rhs_free, 0.0, early_end, Y0, p_free, rtol, rtol * 0.1, 1e300,
                                                       T_out.shape[0] - 2, A, np.full(1, b),
                                                       np.zeros(1, dtype=np.bool_), np.int64(0),
                                                       np.zeros(0, dtype=np.bool_), T_out, Y_out, F_out)
        _, aux = rhs_many(rhs_locked, arc2[3], arc2[4], p_locked, n_aux_locked)
        lam = aux[:, 0].copy()
    return outcome, x, norm, iterations, arc1, arc2, judged, early_code, early_t, lam


@nb.njit(**CACHED)
def shooting_map(rhs, p, n_aux, q0, qf, duration, basis, aims, u, rtol, jac, T_out, Y_out, F_out):
    """Residual and (``jac``) Jacobian of single shooting for a phase q(0) = q0 with
    v0 = basis @ u: r = q(T)[aims] - qf[aims] (:func:`.bvp.shoot_free`: basis I, every coordinate
    aimed; :func:`.bvp.shoot_constrained`: a basis of the constraints' tangent space, one aimed
    coordinate per degree of freedom).  The Jacobian is D[aims] @ basis, D the derivative of the end
    state with respect to v0 from the batch of runs with v0 perturbed by 1e-7 max(1, |v0_j|)
    (internal numerical differentiation, :mod:`.integrate`).  NaN when the run fails or stops early.
    Returns (r, J, run), ``run`` the nominal row's (code, t_end, end state (1, 2n), t, y, f)."""
    n = q0.shape[0]
    d = 2 * n
    k = u.shape[0]
    rows = n + 1 if jac else 1
    Y = np.empty((rows, d))
    for i in range(n):
        acc = 0.0
        for j in range(k):
            acc += basis[i, j] * u[j]
        for row in range(rows):
            Y[row, i] = q0[i]
            Y[row, n + i] = acc
    h = np.empty(n)
    if jac:
        for j in range(n):
            h[j] = _fd_step(Y[0, n + j])
            Y[1 + j, n + j] += h[j]
    code, n_run, t_end, Ye, _ = integrate_batch(rhs, 0.0, duration, Y, p, rtol, rtol * 0.1, 1e300,
                                                T_out.shape[0] - 2, np.zeros((0, d)), np.zeros(0),
                                                np.zeros(0, dtype=np.bool_), n_aux, np.zeros(n_aux, dtype=np.bool_),
                                                T_out, Y_out, F_out)
    run = (code, t_end, Ye[:1].copy(), T_out[:n_run].copy(), Y_out[:n_run].copy(), F_out[:n_run].copy())
    m = aims.shape[0]
    r = np.full(m, np.nan)
    J = np.full((m, k), np.nan)
    if code < 0 or abs(t_end - duration) > 1e-12:
        return r, J, run
    for c in range(m):
        r[c] = Ye[0, aims[c]] - qf[aims[c]]
    if jac:
        for c in range(m):
            for kk in range(k):
                acc = 0.0
                for j in range(n):
                    acc += (Ye[1 + j, aims[c]] - Ye[0, aims[c]]) / h[j] * basis[j, kk]
                J[c, kk] = acc
    return r, J, run


@nb.njit(**CACHED)
def _newton_shooting(rhs, p, n_aux, q0, qf, duration, basis, aims, u0, rtol, T_out, Y_out, F_out, tol, max_iter,
                     max_step):
    """:func:`.bvp.newton` on :func:`shooting_map` (the loop of :func:`newton_two_arc`).  Returns
    (outcome, u, residual norm, iterations, J, the nominal run from u)."""
    u = u0.copy()
    r, J, run = shooting_map(rhs, p, n_aux, q0, qf, duration, basis, aims, u, rtol, np.bool_(True), T_out, Y_out,
                             F_out)
    norm = _inf_norm(r)
    if not np.isfinite(norm):
        return NEWTON_NO_START, u, norm, 0, J, run
    for it in range(1, max_iter + 1):
        if norm <= tol:
            return NEWTON_CONVERGED, u, norm, it - 1, J, run
        du, big = _damped_step(J, r, max_step)
        if not np.isfinite(big):
            return NEWTON_SINGULAR, u, norm, it, J, run
        alpha = 1.0
        found = False
        for _ in range(30):
            u_try = u + alpha * du
            r_try, J_try, run_try = shooting_map(rhs, p, n_aux, q0, qf, duration, basis, aims, u_try, rtol,
                                                 np.bool_(True), T_out, Y_out, F_out)
            n_try = _inf_norm(r_try)
            if np.isfinite(n_try) and (n_try < (1.0 - 1e-4 * alpha) * norm or n_try <= tol):
                found = True
                break
            alpha *= 0.5
        if not found:
            return NEWTON_LINE_SEARCH, u, norm, it, J, run
        u, r, J, norm, run = u_try, r_try, J_try, n_try, run_try
        if alpha * big < 1e-15 * max(1.0, _inf_norm(u)):
            break
    return (NEWTON_CONVERGED if norm <= tol else NEWTON_MAX_ITER), u, norm, max_iter, J, run


@nb.njit(**CACHED)
def polish_shooting(rhs, p, n_aux, q0, qf, duration, basis, aims, u0, loose_rtol, tight_rtol, T_out, Y_out, F_out,
                    tol, max_iter, max_step):
    """Single shooting's solve in one call (:func:`.bvp.shoot_free`, :func:`.bvp.shoot_constrained`), in
    the polished stages of :func:`lock_member`: Newton on :func:`shooting_map` at ``loose_rtol`` to max(tol, 1e-8), at
    most 5 chord iterations at ``tight_rtol`` with the pseudo-inverse (rcond 1e-13) of its last
    Jacobian, Newton at ``tight_rtol`` if they stall.  Returns (outcome, u, norm, iterations, run):
    ``run`` the nominal run from u at ``tight_rtol`` (what :func:`.bvp.shoot_free` reports) when it
    converged, else a run with code -99."""
    outcome, u, norm, iterations, J, run = _newton_shooting(rhs, p, n_aux, q0, qf, duration, basis, aims, u0,
                                                            loose_rtol, T_out, Y_out, F_out, max(tol, 1e-8), max_iter,
                                                            max_step)
    none = (np.int64(-99), np.nan, run[2][:0], run[3][:0], run[4][:0], run[5][:0])
    if outcome != NEWTON_CONVERGED:
        return outcome, u, norm, iterations, none
    P = np.linalg.pinv(J, 1e-13)
    for k in range(1, 6):
        r, _, run = shooting_map(rhs, p, n_aux, q0, qf, duration, basis, aims, u, tight_rtol, np.bool_(False), T_out,
                                 Y_out, F_out)
        norm = _inf_norm(r)
        if norm <= tol:
            return NEWTON_CONVERGED, u, norm, iterations + k, run
        u = u - P @ r
    outcome, u, norm, full, _, run = _newton_shooting(rhs, p, n_aux, q0, qf, duration, basis, aims, u, tight_rtol,
                                                      T_out, Y_out, F_out, tol, max_iter, max_step)
    return outcome, u, norm, iterations + 5 + full, (run if outcome == NEWTON_CONVERGED else none)


@nb.njit(**CACHED)
def multiple_shooting_map(rhs, p, n_aux, q0, qf, times, z, rtol, jac, T_out, Y_out, F_out):
    """Residual and (``jac``) Jacobian of multiple shooting over the segments ``times`` (K + 1 node
    times) for a free phase q(0) = q0, q(T) = qf (:func:`.bvp._multiple_shooting`): z = [v0 (n), the
    K - 1 interior node states (2n each)]; rows per segment: its end state minus the next node
    (the last segment: its end configuration minus qf).  Each segment's block of the Jacobian comes
    from its batch of perturbed runs, steps 1e-7 max(1, |y|); a segment that fails gives NaN rows.
    Without ``jac`` only the nominal runs are made and J is NaN."""
    n = q0.shape[0]
    d = 2 * n
    K = times.shape[0] - 1
    m_rows = d * (K - 1) + n
    r = np.empty(m_rows)
    J = np.zeros((m_rows, z.shape[0]))
    max_steps = T_out.shape[0] - 2
    no_A, no_b, no_armed = np.zeros((0, d)), np.zeros(0), np.zeros(0, dtype=np.bool_)
    watch = np.zeros(n_aux, dtype=np.bool_)
    y = np.empty(d)
    for k in range(K):
        if k == 0:
            for i in range(n):
                y[i] = q0[i]
                y[n + i] = z[i]
        else:
            for i in range(d):
                y[i] = z[n + (k - 1) * d + i]
        c0 = n if k == 0 else 0        # the perturbed columns: v0 on the first segment, the node state after
        nc = d - c0 if jac else 0
        Y = np.empty((nc + 1, d))
        h = np.empty(nc)
        for row in range(nc + 1):
            for i in range(d):
                Y[row, i] = y[i]
        for j in range(nc):
            h[j] = _fd_step(y[c0 + j])
            Y[1 + j, c0 + j] += h[j]
        code, _, t_end, Ye, _ = integrate_batch(rhs, times[k], times[k + 1], Y, p, rtol, rtol * 0.1, 1e300,
                                                max_steps, no_A, no_b, no_armed, n_aux, watch, T_out, Y_out, F_out)
        ok = code >= 0 and abs(t_end - times[k + 1]) <= 1e-12
        rows = d if k < K - 1 else n
        col0 = 0 if k == 0 else n + (k - 1) * d
        for i in range(rows):
            target = z[n + k * d + i] if k < K - 1 else qf[i]
            r[k * d + i] = Ye[0, i] - target if ok else np.nan
            for j in range(nc):
                J[k * d + i, col0 + j] = (Ye[1 + j, i] - Ye[0, i]) / h[j] if ok else np.nan
            if k < K - 1:
                J[k * d + i, n + k * d + i] -= 1.0
    if not jac:
        J[:, :] = np.nan
    return r, J


@nb.njit(**CACHED)
def newton_multiple_shooting(rhs, p, n_aux, q0, qf, times, z0, rtol, T_out, Y_out, F_out, tol, max_iter, max_step,
                             stall):
    """:func:`.bvp.newton` with its ``stall`` rule (``stall`` > 0) on :func:`multiple_shooting_map`, in one
    compiled loop, lean as :func:`newton_two_arc` (the caller uses the converged z only, not its
    Jacobian).  Returns (outcome, z, residual norm, iterations), outcome one of the NEWTON_* codes."""
    z = z0.copy()
    r, J = multiple_shooting_map(rhs, p, n_aux, q0, qf, times, z, rtol, np.bool_(True), T_out, Y_out, F_out)
    norm = _inf_norm(r)
    if not np.isfinite(norm):
        return NEWTON_NO_START, z, norm, 0
    norms = np.empty(max_iter + 1)
    norms[0] = norm
    count = 1
    norm_prev = np.inf
    for it in range(1, max_iter + 1):
        if norm <= tol:
            return NEWTON_CONVERGED, z, norm, it - 1
        expect = _expects_convergence(norm, norm_prev, tol)
        dz, big = _damped_step(J, r, max_step)
        if not np.isfinite(big):
            return NEWTON_SINGULAR, z, norm, it
        alpha = 1.0
        found = False
        jac = np.bool_(True)
        for _ in range(30):
            z_try = z + alpha * dz
            jac = np.bool_(not (expect and alpha == 1.0))
            r_try, J_try = multiple_shooting_map(rhs, p, n_aux, q0, qf, times, z_try, rtol, jac, T_out, Y_out, F_out)
            n_try = _inf_norm(r_try)
            if np.isfinite(n_try) and (n_try < (1.0 - 1e-4 * alpha) * norm or n_try <= tol):
                found = True
                break
            alpha *= 0.5
        if not found:
            return NEWTON_LINE_SEARCH, z, norm, it
        if not jac and n_try > tol:   # expected to converge, but did not: the Jacobian there after all
            r_try, J_try = multiple_shooting_map(rhs, p, n_aux, q0, qf, times, z_try, rtol, np.bool_(True), T_out,
                                                 Y_out, F_out)
        norm_prev = norm
        z, r, J, norm = z_try, r_try, J_try, n_try
        norms[count] = norm
        count += 1
        if stall > 0 and norm > tol and count > stall and norm > 0.5 * norms[count - 1 - stall]:
            return NEWTON_STALLED, z, norm, it
        if alpha * big < 1e-15 * max(1.0, _inf_norm(z)):
            break
    return (NEWTON_CONVERGED if norm <= tol else NEWTON_MAX_ITER), z, norm, max_iter




@nb.njit(**CACHED)
def free_phase(multiple, rhs, p, n_aux, q0, qf, duration, times, basis, aims, u0, loose_rtol, tight_rtol, T_out, Y_out,
               F_out, tol, max_iter, max_step, stall):
    """A free (or constrained, in free coordinates) phase's shooting, from Python in one compiled
    call: :func:`newton_multiple_shooting` on the segments ``times`` at ``loose_rtol`` when
    ``multiple`` (z0 = ``u0``), else :func:`polish_shooting` (``duration``, ``basis``, ``aims``).  One
    entry point for both, as :func:`lock_members` is for the lock phase.  Returns (outcome, u,
    residual norm, iterations, run): ``run`` polish_shooting's (multiple shooting: code -99)."""
    if multiple:
        outcome, z, norm, iterations = newton_multiple_shooting(rhs, p, n_aux, q0, qf, times, u0, loose_rtol, T_out,
                                                                Y_out, F_out, tol, max_iter, max_step, stall)
        d = 2 * q0.shape[0]
        return outcome, z, norm, iterations, (np.int64(-99), np.nan, np.zeros((0, d)), np.zeros(0), np.zeros((0, d)),
                                              np.zeros((0, d)))
    return polish_shooting(rhs, p, n_aux, q0, qf, duration, basis, aims, u0, loose_rtol, tight_rtol, T_out, Y_out,
                           F_out, tol, max_iter, max_step)

ROOT_CONVERGED, ROOT_NAN, ROOT_SIGN, ROOT_NOT_CONVERGED = 0, 1, 2, 3
"""Outcomes of :func:`lock_members`' root finds: scipy.optimize.brentq's converged root, its
ValueError for a NaN function value and for f(a), f(b) of one sign, its RuntimeError after
``maxiter`` iterations."""
MEMBER, ROOT_APPROACH, ROOT_DEPTH, SCAN, SIMULATE = 0, 1, 2, 3, 4
"""What :func:`lock_members` does: solve one member (:func:`lock_member`), or find the lock time
where the approach speed a . v- into the limit at the lock vanishes (members not judged: the
family's edge), or where the inside excursion before the lock equals ``margin`` (judged members:
the admissible rule's boundary), or solve judged members at given lock times in turn (a scan), or
simulate forward with the limit's events (:func:`simulate_limit`)."""


@nb.njit(**CACHED)
def _family_seed(pool_t, pool_ok, pool_v0, count, t, fallback):
    """stroke.solve_lock_phase's seed_for: the secant through the two successful members nearest to
    ``t`` (the pool's order breaks ties, as a stable sort does), the nearest one's v0 when it is
    alone, ``fallback`` when there is none."""
    i1, i2 = -1, -1
    d1, d2 = np.inf, np.inf
    for i in range(count):
        if pool_ok[i]:
            d = abs(pool_t[i] - t)
            if i1 < 0 or d < d1:
                i2, d2 = i1, d1
                i1, d1 = i, d
            elif i2 < 0 or d < d2:
                i2, d2 = i, d
    if i2 >= 0:
        ta, tb = pool_t[i1], pool_t[i2]
        return pool_v0[i1] + (pool_v0[i2] - pool_v0[i1]) * (t - ta) / (tb - ta)
    if i1 >= 0:
        return pool_v0[i1].copy()
    return fallback.copy()


@nb.njit(**CACHED)
def _family_pool(pool_t, pool_ok, pool_v0, pool_probe, extra):
    """A copy of the search's pool (lock times, converged, v0, is a probe) with room for ``extra``
    new members, as :func:`_family_insert` grows it."""
    n_pool, n = pool_t.shape[0], pool_v0.shape[1]
    cap = n_pool + extra
    pt, pok, pv, pprobe = np.empty(cap), np.zeros(cap, dtype=np.bool_), np.zeros((cap, n)), np.zeros(cap, dtype=np.bool_)
    pt[:n_pool], pok[:n_pool], pv[:n_pool], pprobe[:n_pool] = pool_t, pool_ok, pool_v0, pool_probe
    return pt, pok, pv, pprobe


@nb.njit(**CACHED)
def _family_insert(pt, pok, pv, pprobe, count, t, ok, v0, probe):
    """A new member at lock time t in the pool of :func:`_family_root`, where Python's dicts put
    it in {**probes, **family}: a probe after the last probe; a family member in place of the probe
    at the same time, else at the end.  Returns the pool's new size."""
    if probe:
        k = 0
        while k < count and pprobe[k]:
            k += 1
        for i in range(count, k, -1):
            pt[i], pok[i], pv[i], pprobe[i] = pt[i - 1], pok[i - 1], pv[i - 1], pprobe[i - 1]
        pt[k], pok[k], pv[k], pprobe[k] = t, ok, v0, True
        return count + 1
    for i in range(count):
        if pprobe[i] and pt[i] == t:
            pok[i], pv[i] = ok, v0
            return count
    pt[count], pok[count], pv[count], pprobe[count] = t, ok, v0, False
    return count + 1


@nb.njit(**CACHED)
def lock_members(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, B, C, a, b, duration, aims, qf,
                 guess_rtol, rtol, polish_rtol, T_out, Y_out, F_out, tol, polish_tol, max_iter, max_step, early_end,
                 pool_t, pool_ok, pool_v0, pool_probe, known_t, known_f, fallback, times, kind, margin, xa, xb, xtol,
                 rtol_root, maxiter):
    """The lock phase's members, from Python in one compiled call: ``kind`` MEMBER solves one,
    :func:`lock_member` at lock time ``xa`` from the first guess ``fallback`` (its other arguments
    ``guess_rtol`` to ``early_end``); ROOT_APPROACH and ROOT_DEPTH find a root over search members,
    :func:`_family_root` (the ``pool_*``, ``known_*``, ``margin``, ``xb``, ``xtol``, ``rtol_root``,
    ``maxiter`` arguments are its); SCAN solves judged members at ``times`` in turn, each from the
    seed over the pool as it grows (as a family member of ROOT_DEPTH).  One entry point for all: each compiled entry is a library of
    about 1 MB that a command loads when it first calls it (some 60 ms).  The members are packed
    into arrays (a list of them would need numba's typed-list helpers, compiled afresh by every
    process that reads one): returns (outcome, root, ints, floats, x, runs, lam, sim); member k's
    lock_member result is rebuilt by :func:`.bvp.unpack_members`; ``sim`` is SIMULATE's result
    (:func:`simulate_limit` from (q0, ``fallback``) over ``duration`` at ``rtol``, at most
    ``maxiter`` events), empty for the other kinds."""
    d = 2 * q0.shape[0]
    if kind == SIMULATE:
        sim = simulate_limit(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, fallback, B, C, a, b, duration,
                             rtol, maxiter, T_out, Y_out, F_out)
    else:
        sim = ((np.int64(0), 0.0), (np.zeros((0, 4), dtype=np.int64), np.zeros(0), np.zeros((0, d)), np.zeros(0),
                                    np.zeros((0, d)), np.zeros((0, d))),
               (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, d // 2)), np.zeros((0, d // 2)),
                np.zeros((0, d // 2))))
    if kind == MEMBER:
        members = List()
        members.append((xa, lock_member(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, fallback, B, C, a, b,
                                        xa, duration, aims, qf, guess_rtol, rtol, polish_rtol, T_out, Y_out, F_out,
                                        tol, polish_tol, max_iter, max_step, early_end), np.nan))
        outcome, root = ROOT_CONVERGED, xa
    elif kind == SCAN or kind == SIMULATE:
        members = List()
        n = q0.shape[0]
        pt, pok, pv, pprobe = _family_pool(pool_t, pool_ok, pool_v0, pool_probe, times.shape[0])
        count = pool_t.shape[0]
        for x in times if kind == SCAN else times[:0]:
            seed = _family_seed(pt, pok, pv, count, x, fallback)
            out = lock_member(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, seed, B, C, a, b, x, duration,
                              aims, qf, guess_rtol, rtol, 0.0, T_out, Y_out, F_out, tol, tol, max_iter, max_step,
                              x * (1.0 - 1e-6))
            members.append((x, out, np.nan))
            count = _family_insert(pt, pok, pv, pprobe, count, x, out[0] == NEWTON_CONVERGED, out[1][:n].copy(), False)
        outcome, root = ROOT_CONVERGED, np.nan
    else:
        outcome, root, members = _family_root(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, B, C, a, b,
                                              duration, aims, qf, guess_rtol, rtol, T_out, Y_out, F_out, tol, max_iter,
                                              max_step, pool_t, pool_ok, pool_v0, pool_probe, known_t, known_f,
                                              fallback, kind, margin, xa, xb, xtol, rtol_root, maxiter)
    M = len(members)
    ints = np.zeros((M, 11), dtype=np.int64)    # outcome, iterations, judged, early code, per run: code, steps, rows
    floats = np.zeros((M, 7))                    # t, norm, early t, depth, per run: t_end; lam's length (as float)
    xs = np.zeros((M, B.shape[0] + B.shape[1]))
    steps, rows, n_lam = 0, 0, 0
    for k in range(M):
        t, out, depth = members[k]
        steps += out[4][3].shape[0] + out[5][3].shape[0]
        rows += out[4][2].shape[0] + out[5][2].shape[0]
        n_lam += out[9].shape[0]
    run_t, states, slopes, ends, lam = np.empty(steps), np.empty((steps, d)), np.empty((steps, d)), \
        np.empty((rows, d)), np.empty(n_lam)
    i_step, i_row, i_lam = 0, 0, 0
    for k in range(M):
        t, out, depth = members[k]
        ints[k, 0], ints[k, 1], ints[k, 2], ints[k, 3] = out[0], out[3], out[6], out[7]
        floats[k, 0], floats[k, 1], floats[k, 2], floats[k, 3] = t, out[2], out[8], depth
        xs[k] = out[1]
        for j in range(2):
            run = out[4] if j == 0 else out[5]
            ns, nr = run[3].shape[0], run[2].shape[0]
            ints[k, 4 + 3 * j], ints[k, 5 + 3 * j], ints[k, 6 + 3 * j] = run[0], ns, nr
            floats[k, 4 + j] = run[1]
            run_t[i_step:i_step + ns], states[i_step:i_step + ns], slopes[i_step:i_step + ns] = run[3], run[4], run[5]
            ends[i_row:i_row + nr] = run[2]
            i_step += ns
            i_row += nr
        nl = out[9].shape[0]
        floats[k, 6] = nl
        lam[i_lam:i_lam + nl] = out[9]
        i_lam += nl
    return outcome, root, ints, floats, xs, run_t, states, slopes, ends, lam, sim


@nb.njit(**CACHED)
def _family_root(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, B, C, a, b, duration, aims, qf,
                 guess_rtol, rtol, T_out, Y_out, F_out, tol, max_iter, max_step, pool_t, pool_ok, pool_v0,
                 pool_probe, known_t, known_f, fallback, kind, margin, xa, xb, xtol, rtol_root, maxiter):
    """scipy.optimize.brentq (its C code, Zeros/brentq.c, step for step, with its wrapper's NaN
    check) on a function of the lock time whose values come from lock-time search members solved
    as :func:`lock_member` solves them (search tolerance), in one compiled call.  ``kind``:
    ROOT_APPROACH, the approach speed of a member not judged (stroke.solve_lock_phase's
    ``approach``), or ROOT_DEPTH, the inside excursion of a judged member minus ``margin`` (the
    admissible rule's ``depth``).

    A lock time already solved takes its value from ``known_t`` / ``known_f``; a new one is solved
    from the seed :func:`_family_seed` gives over the search's pool (``pool_*``: its members in the
    order of {**probes, **family}, ``pool_probe`` marking the probes' keys), which grows as Python's
    dicts would (:func:`_family_insert`).  Returns (outcome, root, members): ``members`` the new ones
    in order, each (t, lock_member's result, depth: NaN unless ROOT_DEPTH and converged)."""
    n = q0.shape[0]
    n_pool, n_known = pool_t.shape[0], known_t.shape[0]
    pt, pok, pv, pprobe = _family_pool(pool_t, pool_ok, pool_v0, pool_probe, maxiter + 2)
    kt, kf = np.empty(n_known + maxiter + 2), np.empty(n_known + maxiter + 2)
    kt[:n_known], kf[:n_known] = known_t, known_f
    count = n_pool
    members = List()
    xpre, xcur = xa, xb
    xblk, fblk, spre, scur = 0.0, 0.0, 0.0, 0.0
    fpre, fcur = 0.0, 0.0
    for step in range(maxiter + 2):
        # the function value at x: the first two calls at xa, xb; then the loop's new estimate
        x = xa if step == 0 else (xb if step == 1 else xcur)
        f = np.nan
        found = False
        for i in range(n_known):
            if kt[i] == x:
                f, found = kf[i], True
                break
        if not found:
            seed = _family_seed(pt, pok, pv, count, x, fallback)
            judge_until = x * (1.0 - 1e-6) if kind == ROOT_DEPTH else 0.0
            out = lock_member(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, seed, B, C, a, b, x, duration,
                              aims, qf, guess_rtol, rtol, 0.0, T_out, Y_out, F_out, tol, tol, max_iter, max_step,
                              judge_until)
            ok = out[0] == NEWTON_CONVERGED
            depth = np.nan
            if ok:
                arc1 = out[4]
                if kind == ROOT_APPROACH:
                    f = 0.0
                    for i in range(n):
                        f += a[i] * arc1[2][0, n + i]
                else:
                    depth = limit_excursion(arc1[3], arc1[4], arc1[5], a, b, 16)
                    f = depth - margin
            members.append((x, out, depth))
            kt[n_known], kf[n_known] = x, f
            n_known += 1
            count = _family_insert(pt, pok, pv, pprobe, count, x, ok, out[1][:n].copy(), kind == ROOT_APPROACH)
        if f != f:
            return ROOT_NAN, x, members
        if step == 0:
            fpre = f
            continue
        fcur = f
        if step == 1:
            if fpre * fcur > 0:
                return ROOT_SIGN, 0.0, members
            if fpre == 0:
                return ROOT_CONVERGED, xpre, members
            if fcur == 0:
                return ROOT_CONVERGED, xcur, members
        if step == maxiter + 1:
            break
        # one iteration of brentq.c's loop, ending with the next estimate xcur
        if fpre != 0 and fcur != 0 and (np.signbit(fpre) != np.signbit(fcur)):
            xblk = xpre
            fblk = fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre = xcur
            xcur = xblk
            xblk = xpre
            fpre = fcur
            fcur = fblk
            fblk = fpre
        delta = (xtol + rtol_root * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return ROOT_CONVERGED, xcur, members
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)    # interpolate
            else:                                               # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            bound = 3 * abs(sbis) - delta
            if 2 * abs(stry) < (abs(spre) if abs(spre) < bound else bound):   # brentq.c's MIN(a, b)
                spre = scur       # good short step
                scur = stry
            else:
                spre = sbis       # bisect
                scur = sbis
        else:
            spre = sbis           # bisect
            scur = sbis
        xpre = xcur
        fpre = fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
    return ROOT_NOT_CONVERGED, xcur, members


SIM_FREE, SIM_LOCKED = 0, 1
"""The systems of :func:`simulate_limit`'s arcs (its events: 0 a lock, 1 a release)."""


@nb.njit(**CACHED)
def _project_on_limit(B, C, q, v):
    """impact.project_velocity's steps (8.5) onto the limit's tangent basis B, the free system's mass
    M(q)_ij = C_ij cos(q_i - q_j) before and after: W = chol(M) upper, Q R = W B, R^T z = B^T M v,
    R y = z, v+ = B y (the model's projection, LinearLimit.project, in compiled code)."""
    n, m = B.shape
    M = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            M[i, j] = C[i, j] * np.cos(q[i] - q[j])
    W = np.ascontiguousarray(np.linalg.cholesky(M).T)
    _, R = np.linalg.qr(W @ B)
    rhs = B.T @ (M @ v)
    z = np.empty(m)
    for i in range(m):                     # R^T z = rhs (forward substitution)
        done = 0.0
        for k in range(i):
            done += R[k, i] * z[k]
        z[i] = (rhs[i] - done) / R[i, i]
    y = np.empty(m)
    for i in range(m - 1, -1, -1):         # R y = z (back substitution)
        done = 0.0
        for k in range(i + 1, m):
            done += R[i, k] * y[k]
        y[i] = (z[i] - done) / R[i, i]
    return B @ y


@nb.njit(**CACHED)
def simulate_limit(rhs_free, p_free, rhs_locked, p_locked, n_aux_locked, q0, v0, B, C, a, b, duration, rtol,
                   max_events, T_out, Y_out, F_out):
    """:func:`.bvp.simulate_with_limit` in one compiled call: from (q0, v0) free until the armed limit
    a . q = b is reached (armed from inside: a start on or past it arms it when the joint first comes
    back inside), projection (:func:`_project_on_limit`), locked until the lock multiplier (aux[0])
    changes sign, release, and so on, at most ``max_events`` events.  Returns (failed, arcs, events):
    ``failed`` the (code, time) of a run that failed (code >= 0: none), ``arcs`` packed as (system,
    code, steps, event index; t_end; end state; t, y, f of all arcs in turn), ``events`` as (kind,
    time, q, velocities before, after)."""
    n = q0.shape[0]
    d = 2 * n
    max_steps = T_out.shape[0] - 2
    A = np.zeros((1, d))
    for i in range(n):
        A[0, i] = a[i]
    bb = np.full(1, b)
    no_A, no_b, no_armed = np.zeros((0, d)), np.zeros(0), np.zeros(0, dtype=np.bool_)
    watch = np.ones(n_aux_locked, dtype=np.bool_)
    arc_ints = np.zeros((max_events + 1, 4), dtype=np.int64)
    arc_ends = np.zeros(max_events + 1)
    arc_states = np.zeros((max_events + 1, d))
    runs = List()
    ev_kind = np.zeros(max_events + 1, dtype=np.int64)
    ev_t = np.zeros(max_events + 1)
    ev_q, ev_vb, ev_va = np.zeros((max_events + 1, n)), np.zeros((max_events + 1, n)), np.zeros((max_events + 1, n))
    n_arcs, n_ev = 0, 0
    failed_code, failed_t = np.int64(0), 0.0
    t = 0.0
    y = np.empty((1, d))
    y[0, :n] = q0
    y[0, n:] = v0
    on_limit = False
    for _ in range(max_events + 1):
        if not on_limit:
            code, steps, t_end, Ye, event = integrate_batch(rhs_free, t, duration, y, p_free, rtol, rtol * 0.1, 1e300,
                                                            max_steps, A, bb, np.zeros(1, dtype=np.bool_),
                                                            np.int64(0), np.zeros(0, dtype=np.bool_), T_out, Y_out,
                                                            F_out)
            system = SIM_FREE
        else:
            code, steps, t_end, Ye, event = integrate_batch(rhs_locked, t, duration, y, p_locked, rtol, rtol * 0.1,
                                                            1e300, max_steps, no_A, no_b, no_armed, n_aux_locked,
                                                            watch, T_out, Y_out, F_out)
            system = SIM_LOCKED
        arc_ints[n_arcs, 0], arc_ints[n_arcs, 1], arc_ints[n_arcs, 2], arc_ints[n_arcs, 3] = system, code, steps, event
        arc_ends[n_arcs] = t_end
        arc_states[n_arcs] = Ye[0]
        runs.append((T_out[:steps].copy(), Y_out[:steps].copy(), F_out[:steps].copy()))
        n_arcs += 1
        if system == SIM_FREE and code == STATUS_LIMIT and t_end < duration - 1e-12:
            qc, vc = Ye[0, :n].copy(), Ye[0, n:].copy()
            vp = _project_on_limit(B, C, qc, vc)
            ev_kind[n_ev], ev_t[n_ev], ev_q[n_ev], ev_vb[n_ev], ev_va[n_ev] = 0, t_end, qc, vc, vp
            n_ev += 1
            t, on_limit = t_end, True
            y[0, :n], y[0, n:] = qc, vp
            continue
        if system == SIM_LOCKED and code == STATUS_RELEASE and t_end < duration - 1e-12:
            ev_kind[n_ev], ev_t[n_ev], ev_q[n_ev], ev_vb[n_ev], ev_va[n_ev] = 1, t_end, Ye[0, :n], Ye[0, n:], Ye[0, n:]
            n_ev += 1
            t, on_limit = t_end, False
            y[0] = Ye[0]
            continue
        if code < 0:
            failed_code, failed_t = code, t_end
        break
    total = 0
    for k in range(n_arcs):
        total += runs[k][0].shape[0]
    times, states, slopes = np.empty(total), np.empty((total, d)), np.empty((total, d))
    i = 0
    for k in range(n_arcs):
        s = runs[k][0].shape[0]
        times[i:i + s], states[i:i + s], slopes[i:i + s] = runs[k][0], runs[k][1], runs[k][2]
        i += s
    return ((failed_code, failed_t), (arc_ints[:n_arcs].copy(), arc_ends[:n_arcs].copy(), arc_states[:n_arcs].copy(),
                                      times, states, slopes),
            (ev_kind[:n_ev].copy(), ev_t[:n_ev].copy(), ev_q[:n_ev].copy(), ev_vb[:n_ev].copy(), ev_va[:n_ev].copy()))
