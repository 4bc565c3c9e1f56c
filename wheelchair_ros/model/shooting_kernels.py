"""Compiled pieces of the lock phase: the residual and Jacobian of its two-arc shooting problem
(:func:`.bvp.shoot_locked`), and the depth of a run's return inside the limit (the admissible
rule's margin, :func:`.stroke._return_depth`).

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

import numba as nb
import numpy as np

from wheelchair_ros.model._jit import CACHED
from wheelchair_ros.model.integrate import integrate_batch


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
    code1, n1, t1, Y1e, _ = integrate_batch(rhs_free, 0.0, t_lock, Y1, p_free, rtol, atol, 1e300, max_steps,
                                            no_A, no_b, no_armed, 0, np.zeros(0, dtype=np.bool_), T_out, Y_out, F_out)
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
