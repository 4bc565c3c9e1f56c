"""Compiled Dormand-Prince 5(4) integration of a batch of states (the inner loop of every phase BVP).

The phase BVPs of thesis chapter 7 need the end state of a ballistic phase, and its derivative with
respect to the unknown initial velocities, thousands of times.  This module integrates, in one numba
loop, a *batch* of states that share one step-size sequence: row 0 is the nominal trajectory (the
step size is controlled on it alone), the other rows are perturbed copies.  Because every row sees
the same steps, the difference quotient of rows k and 0 is the exact derivative of one smooth
discrete map ("internal numerical differentiation"), so the shooting Jacobian is free of the step
control noise that spoils finite differences over an adaptive solver (the thesis-style baseline of
7.2).

Right-hand sides are numba ``cfunc`` objects of :data:`RHS_SIGNATURE`, ``rhs(t, Y, p, out, aux)``
(a first-class function type, so the integrator is compiled and cached once for every system),
called once per stage for the whole batch: every row of ``Y`` is a state (angles then angular
velocities), ``p`` a float64 parameter array, row r of ``out`` receives dy/dt of row r and ``aux``
receives by-products of row 0 that the loop can watch (Lagrange multipliers of active
constraints, Eq. 6.31); ``aux`` may have length 0.  (One call per stage rather than per row: for
the project's small systems the call through a function pointer costs as much as the
right-hand side itself.)

Two kinds of events stop a run (on the nominal row):

* a *linear* event ``g_j(y) = A[j] . y - b[j]`` crossing from negative (inside the admissible
  range) to non-negative (a joint reaching its limit, 6.5.1).  A row of A is armed only while the
  state is inside (``g < 0``): a start state on or past a limit arms it the first time the joint
  comes back inside (docs/modelling-choices.md#limit-policy).  The crossing is located to round-off by a Newton
  iteration on the length of the last step.
* a sign change of a watched ``aux`` entry (a joint-lock torque changing direction: the
  constraint releases, 6.5.1), located the same way by secant iteration.

Public entry point: :func:`integrate`, a thin Python wrapper returning a :class:`Flow`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numba import types

from wheelchair_ros.model._jit import CACHED
from wheelchair_ros.results import Status

RHS_SIGNATURE = types.void(types.float64, types.float64[:, ::1], types.float64[::1], types.float64[:, ::1],
                           types.float64[::1])
"""Signature of a compiled right-hand side: rhs(t, Y, p, out, aux) -> None, Y and out (m, d)."""

# Dormand & Prince (1980) RK5(4)7FM coefficients (Hairer, Norsett & Wanner, Table II.5.2).
_C2, _C3, _C4, _C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63, _A64, _A65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
_E1, _E3, _E4, _E5, _E6, _E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0,
                                22.0 / 525.0, -1.0 / 40.0)

STATUS_DONE = 0
STATUS_LIMIT = 1
STATUS_RELEASE = 2
STATUS_MAX_STEPS = -1
STATUS_STEP_TOO_SMALL = -2
STATUS_NOT_FINITE = -3

MAX_STEPS = 20000
"""Default step limit of one run (accepted and rejected steps)."""

STATUS_TEXT = {
    STATUS_DONE: "reached the end time",
    STATUS_LIMIT: "a joint reached its limit",
    STATUS_RELEASE: "a constraint multiplier changed sign",
    STATUS_MAX_STEPS: "step limit reached",
    STATUS_STEP_TOO_SMALL: "step size underflow",
    STATUS_NOT_FINITE: "state became non-finite",
}


@nb.njit(**CACHED)
def _step(rhs, t, Y, F0, h, p, K, Ynew, Fnew, aux, err_row0):
    """One Dormand-Prince step of size h for every row; returns the scaled error norm of row 0
    (``err_row0`` holds rtol, atol on entry).  ``K`` (6, m, d) is scratch: the stage states, then
    the stage derivatives.  aux ends describing row 0 at the step's end."""
    m, d = Y.shape
    S, K0, K1, K2, K3, K4 = K[0], K[1], K[2], K[3], K[4], K[5]
    for r in range(m):
        for i in range(d):
            S[r, i] = Y[r, i] + h * _A21 * F0[r, i]
    rhs(t + _C2 * h, S, p, K0, aux)
    for r in range(m):
        for i in range(d):
            S[r, i] = Y[r, i] + h * (_A31 * F0[r, i] + _A32 * K0[r, i])
    rhs(t + _C3 * h, S, p, K1, aux)
    for r in range(m):
        for i in range(d):
            S[r, i] = Y[r, i] + h * (_A41 * F0[r, i] + _A42 * K0[r, i] + _A43 * K1[r, i])
    rhs(t + _C4 * h, S, p, K2, aux)
    for r in range(m):
        for i in range(d):
            S[r, i] = Y[r, i] + h * (_A51 * F0[r, i] + _A52 * K0[r, i] + _A53 * K1[r, i] + _A54 * K2[r, i])
    rhs(t + _C5 * h, S, p, K3, aux)
    for r in range(m):
        for i in range(d):
            S[r, i] = Y[r, i] + h * (_A61 * F0[r, i] + _A62 * K0[r, i] + _A63 * K1[r, i] + _A64 * K2[r, i]
                                     + _A65 * K3[r, i])
    rhs(t + h, S, p, K4, aux)
    for r in range(m):
        for i in range(d):
            Ynew[r, i] = Y[r, i] + h * (_B1 * F0[r, i] + _B3 * K1[r, i] + _B4 * K2[r, i] + _B5 * K3[r, i]
                                        + _B6 * K4[r, i])
    rhs(t + h, Ynew, p, Fnew, aux)
    rtol = err_row0[0]
    atol = err_row0[1]
    acc = 0.0
    for i in range(d):
        e = h * (_E1 * F0[0, i] + _E3 * K1[0, i] + _E4 * K2[0, i] + _E5 * K3[0, i]
                 + _E6 * K4[0, i] + _E7 * Fnew[0, i])
        sc = atol + rtol * max(abs(Y[0, i]), abs(Ynew[0, i]))
        acc += (e / sc) ** 2
    return np.sqrt(acc / d)


@nb.njit(**CACHED)
def _event_values(A, b, y):
    g = np.empty(A.shape[0])
    for j in range(A.shape[0]):
        s = -b[j]
        for i in range(A.shape[1]):
            s += A[j, i] * y[i]
        g[j] = s
    return g


@nb.njit(**CACHED)
def integrate_batch(rhs, t0, t1, Y0, p, rtol, atol, hmax, max_steps, A, b, armed_in,
                    n_aux, watch_aux, T_out, Y_out, F_out):
    """Integrate every row of Y0 from t0 to t1 (see module docstring).

    Returns (status, n_stored, t_end, Y_end, event_index); the nominal trajectory is written to
    T_out[:n], Y_out[:n] (states) and F_out[:n] (derivatives, for Hermite dense output)."""
    m, d = Y0.shape
    Y = Y0.copy()
    F = np.empty((m, d))
    Ynew = np.empty((m, d))
    Fnew = np.empty((m, d))
    K = np.empty((6, m, d))
    aux = np.zeros(n_aux)
    aux_old = np.zeros(n_aux)
    tol = np.array([rtol, atol])
    rhs(t0, Y, p, F, aux)
    aux_old[:] = aux
    armed = armed_in.copy()
    g_old = _event_values(A, b, Y[0])
    for j in range(A.shape[0]):
        if g_old[j] < 0.0:
            armed[j] = True
    t = t0
    span = t1 - t0
    # initial step from the derivative scale (Hairer's heuristic, simplified)
    fn = 0.0
    yn = 0.0
    for i in range(d):
        sc = atol + rtol * abs(Y[0, i])
        fn += (F[0, i] / sc) ** 2
        yn += (Y[0, i] / sc) ** 2
    fn = np.sqrt(fn / d)
    yn = np.sqrt(yn / d)
    h = 0.01 * yn / fn if (fn > 1e-10 and yn > 1e-10) else 1e-6 * max(span, 1e-3)
    h = min(h, hmax, span)
    n = 0
    T_out[0] = t
    Y_out[0] = Y[0]
    F_out[0] = F[0]
    n = 1
    event = -1
    status = STATUS_DONE
    steps = 0
    while t < t1:
        if steps >= max_steps:
            status = STATUS_MAX_STEPS
            break
        if h < 1e-14 * max(1.0, abs(t)):
            status = STATUS_STEP_TOO_SMALL
            break
        last = False
        if t + h >= t1 - 1e-14 * max(1.0, abs(t1)):
            h = t1 - t
            last = True
        err = _step(rhs, t, Y, F, h, p, K, Ynew, Fnew, aux, tol)
        if not np.isfinite(err):
            h *= 0.25
            steps += 1
            if steps >= max_steps:
                status = STATUS_NOT_FINITE
                break
            continue
        if err > 1.0:
            h *= max(0.2, 0.9 * err ** -0.2)
            steps += 1
            continue
        # accepted: check events on the nominal row
        g_new = _event_values(A, b, Ynew[0])
        hit = -1
        for j in range(A.shape[0]):
            if armed[j] and g_new[j] >= 0.0:
                hit = j
                break
        rel = -1
        for j in range(n_aux):
            if watch_aux[j] and aux_old[j] * aux[j] < 0.0:
                rel = j
                break
        if hit >= 0:
            # Newton on the step length so that g_hit(step(h_e)) = 0
            he = h * (-g_old[hit]) / (g_new[hit] - g_old[hit])
            for it in range(30):
                _step(rhs, t, Y, F, he, p, K, Ynew, Fnew, aux, tol)
                gv = _event_values(A, b, Ynew[0])[hit]
                dg = 0.0
                for i in range(d):
                    dg += A[hit, i] * Fnew[0, i]
                if abs(gv) < 1e-15 or dg == 0.0:
                    break
                he_new = he - gv / dg
                if he_new <= 0.0:
                    he_new = 0.5 * he
                if he_new > h:
                    he_new = h
                if abs(he_new - he) < 1e-16 * max(1.0, abs(t)):
                    he = he_new
                    break
                he = he_new
            _step(rhs, t, Y, F, he, p, K, Ynew, Fnew, aux, tol)
            t = t + he
            Y[:, :] = Ynew
            F[:, :] = Fnew
            T_out[n] = t
            Y_out[n] = Y[0]
            F_out[n] = F[0]
            n += 1
            status = STATUS_LIMIT
            event = hit
            break
        if rel >= 0:
            # secant on the step length so that aux_rel(step(h_r)) = 0
            a_lo, h_lo = aux_old[rel], 0.0
            a_hi, h_hi = aux[rel], h
            hr = h
            for it in range(40):
                hr = h_lo - a_lo * (h_hi - h_lo) / (a_hi - a_lo)
                _step(rhs, t, Y, F, hr, p, K, Ynew, Fnew, aux, tol)
                av = aux[rel]
                if abs(av) < 1e-12 or abs(h_hi - h_lo) < 1e-15:
                    break
                if av * a_lo < 0.0:
                    h_hi, a_hi = hr, av
                else:
                    h_lo, a_lo = hr, av
            t = t + hr
            Y[:, :] = Ynew
            F[:, :] = Fnew
            T_out[n] = t
            Y_out[n] = Y[0]
            F_out[n] = F[0]
            n += 1
            status = STATUS_RELEASE
            event = rel
            break
        for j in range(A.shape[0]):
            if g_new[j] < 0.0:
                armed[j] = True
        g_old = g_new
        aux_old[:] = aux
        t = t1 if last else t + h
        Y[:, :] = Ynew
        F[:, :] = Fnew
        if n < T_out.shape[0]:
            T_out[n] = t
            Y_out[n] = Y[0]
            F_out[n] = F[0]
            n += 1
        steps += 1
        h = min(hmax, h * min(5.0, 0.9 * max(err, 1e-10) ** -0.2))
    return status, n, t, Y, event


@nb.njit(**CACHED)
def rhs_many(rhs, t, Y, p, n_aux):
    """dy/dt (rows of Y, at times t) and the aux by-products per row, in one compiled loop."""
    out = np.empty_like(Y)
    aux = np.zeros((Y.shape[0], n_aux))
    y = np.empty((1, Y.shape[1]))
    f = np.empty((1, Y.shape[1]))
    a = np.zeros(n_aux)
    for i in range(Y.shape[0]):
        y[0] = Y[i]
        a[:] = 0.0
        rhs(t[i], y, p, f, a)
        out[i] = f[0]
        aux[i] = a
    return out, aux


@dataclass(frozen=True)
class Flow:
    """Result of :func:`integrate`: the end states of every batch row and the nominal trajectory.

    ``t``, ``y``, ``f`` are the accepted steps of row 0 (time, state, derivative); ``code`` is one
    of the integrator's STATUS_* codes (>= 0: the run ended normally, at t1 or at an event),
    ``event`` the index of the event row or watched aux entry that stopped the run (-1 if none).
    ``success``, ``status`` (:class:`~wheelchair_ros.results.Status`) and ``message`` follow from
    ``code``: the result shape of :mod:`wheelchair_ros.results`."""

    code: int
    t_end: float
    y_end: np.ndarray
    t: np.ndarray
    y: np.ndarray
    f: np.ndarray
    event: int

    @property
    def success(self) -> bool:
        return self.code >= 0

    @property
    def status(self) -> Status:
        return Status.SUCCESS if self.code >= 0 else Status.INTEGRATION_FAILED

    @property
    def message(self) -> str:
        return STATUS_TEXT[self.code]

    def sample(self, times: np.ndarray) -> np.ndarray:
        """Cubic Hermite interpolation of the nominal state at ``times`` (inside the run).

        On the step [t_i, t_i+1] holding t (the last step at its end, the end steps' cubics beyond
        the run), with s = t - t_i, h = t_i+1 - t_i, the state y_i, y_i+1 and its derivative f_i,
        f_i+1 at the ends: y(t) = y_i + f_i s + c2 s^2 + c3 s^3, the cubic with those four values
        (the Hermite basis in powers of s), c3 = (f_i + f_i+1 - 2 m) / h^2, c2 = (m - f_i) / h - c3 h,
        m = (y_i+1 - y_i) / h.  The coefficients and the sum are scipy.interpolate.CubicHermiteSpline's
        (tested equal to it to rounding), built only on the steps that hold a sample."""
        if len(self.t) < 2:
            return np.repeat(self.y[:1], len(np.atleast_1d(times)), axis=0)
        t = np.asarray(times, dtype=float)
        i = np.clip(np.searchsorted(self.t, t.ravel(), side="right") - 1, 0, len(self.t) - 2)
        h = (self.t[i + 1] - self.t[i])[:, None]
        if np.any(h <= 0.0):
            raise ValueError("Flow.sample: the step times must be strictly increasing")
        y0, y1, f0, f1 = self.y[i], self.y[i + 1], self.f[i], self.f[i + 1]
        m = (y1 - y0) / h
        k = (f0 + f1 - 2.0 * m) / h
        c3, c2 = k / h, (m - f0) / h - k
        s = (t.ravel() - self.t[i])[:, None]
        s2 = s * s
        return (y0 + f0 * s + c2 * s2 + c3 * (s2 * s)).reshape(t.shape + self.y.shape[1:])


_ENTRIES: dict = {}


def kernel_array(x, dtype=float) -> np.ndarray:
    """``x`` as the compiled entry points take arrays: C-contiguous, writable, of ``dtype`` (a copy
    only when it is not one already).  numba types a read-only array differently, so one would
    compile a second signature that :func:`entry_point` does not use.  (An array that already is one
    is returned at once: a search passes hundreds of them a stroke, and np.require costs 0.8 us.)"""
    if type(x) is np.ndarray and x.dtype == dtype:
        flags = x.flags
        if flags.c_contiguous and flags.writeable:
            return x
    return np.require(x, dtype=dtype, requirements="CW")


def run_buffers(d: int, max_steps: int = MAX_STEPS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arrays a compiled run writes its nominal trajectory into (times, states, derivatives;
    one row per accepted step, the start and an event's end included): T_out, Y_out, F_out of
    :func:`integrate_batch` for a state of size d; a run may reuse them."""
    cap = max_steps + 2
    return np.empty(cap), np.empty((cap, d)), np.empty((cap, d))


def entry_point(dispatcher):
    """A numba ``dispatcher`` called without its per-call argument typing, for a function whose
    every call from Python uses the same argument types (its callers convert them, see
    :func:`kernel_array`): typing a cfunc argument builds a new function type each call, which
    costs more than a short integration.  The first call goes through the dispatcher (which
    compiles, or loads from the cache, the overload for exactly those types) and fixes that
    overload; later calls go straight to it.  (Not "the dispatcher's first overload": compiling a
    caller also compiles its callees with literal argument types, which would be the wrong one.)"""
    entry = _ENTRIES.get(dispatcher)
    if entry is None:
        entry = _ENTRIES[dispatcher] = _Entry(dispatcher)
    return entry


class _Entry:
    def __init__(self, dispatcher) -> None:
        self.dispatcher = dispatcher
        self.call = self._first

    def __call__(self, *args):
        return self.call(*args)

    def _first(self, *args):
        result = self.dispatcher(*args)
        signature = tuple(self.dispatcher.typeof_pyval(a) for a in args)
        self.call = self.dispatcher.overloads[signature].entry_point
        return result


_NO_EVENTS: dict = {}


def _no_events(d: int, n_aux: int) -> tuple:
    """Shared empty event/watch arrays for a state of size d (the compiled loop only reads them;
    they stay writeable so that numba sees the one array type it was compiled for)."""
    key = (d, n_aux)
    if key not in _NO_EVENTS:
        _NO_EVENTS[key] = (np.zeros((0, d)), np.zeros(0), np.zeros(0, dtype=np.bool_),
                           np.zeros(n_aux, dtype=np.bool_))
    return _NO_EVENTS[key]


def integrate(rhs, t0: float, t1: float, y0: np.ndarray, p: np.ndarray, *, rtol: float = 1e-11,
              atol: float = 1e-12, hmax: float = np.inf, max_steps: int = MAX_STEPS,
              events: tuple[np.ndarray, np.ndarray] | None = None, armed: np.ndarray | None = None,
              n_aux: int = 0, watch_aux: np.ndarray | None = None) -> Flow:
    """Integrate ``rhs`` (compiled, see module docstring) from t0 to t1.

    ``y0`` is one state (shape (d,)) or a batch (m, d) sharing row 0's steps.  ``events`` is
    (A, b) for linear event functions A y - b (stop when one crosses to >= 0 from inside);
    ``armed`` marks rows already armed at the start (default: armed iff inside at t0).
    ``watch_aux`` flags the aux entries whose sign change stops the run."""
    Y0 = kernel_array(np.atleast_2d(y0))
    d = Y0.shape[1]
    A, b, arm, watch = _no_events(d, n_aux)
    if events is not None:
        A = kernel_array(np.atleast_2d(events[0]))
        b = kernel_array(np.ravel(events[1]))
        arm = np.zeros(A.shape[0], dtype=np.bool_)
    if armed is not None:
        arm = kernel_array(armed, np.bool_)
    if watch_aux is not None:
        watch = kernel_array(watch_aux, np.bool_)
    p = kernel_array(p)
    T_out, Y_out, F_out = run_buffers(d, max_steps)
    status, n, t_end, Y_end, event = entry_point(integrate_batch)(
        rhs, float(t0), float(t1), Y0, p, float(rtol), float(atol), float(min(hmax, 1e300)), int(max_steps),
        A, b, arm, int(n_aux), watch, T_out, Y_out, F_out)
    return Flow(int(status), float(t_end), Y_end, T_out[:n].copy(), Y_out[:n].copy(), F_out[:n].copy(),
                int(event))
