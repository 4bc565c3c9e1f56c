"""Phase boundary-value problems (thesis chapter 7): shooting, multiple shooting, relaxation, events.

A phase is ballistic (7.1): a system, its active constraints, an initial and a final
configuration and a duration; the unknowns are the initial velocities.  This module solves

* free phases (:func:`shoot_free`): Newton on the initial velocities, with the Jacobian from a
  batch of perturbed trajectories sharing one step sequence (:mod:`.integrate`), a backtracking
  line search and a step cap (damping), and *multiple shooting* (``segments`` > 1: node states in
  the middle of the phase become unknowns, which tames the far-from-linear end map of a long arm
  phase, docs/modelling-choices.md#first-guesses); the converged multiple-shooting solution is polished by single
  shooting so that one trajectory from the reported initial velocities hits the end configuration;
* constrained phases in their free coordinates (:func:`shoot_constrained`): the initial velocity
  is ``basis @ y`` for a tangent-space basis of the constraints at the start, and the aim is the
  subset ``aim`` of the end coordinates (Push: one speed, aimed at the wheel angle; docs/modelling-choices.md#push-shooting);
* phases with a joint lock at a prescribed time (:func:`shoot_locked`): free motion until
  ``t_lock``, where the joint must be at its limit, the impact projection (8.18), then the locked
  system to the end; the lock time is the member index of the one-parameter family (docs/modelling-choices.md#lock-rule);
* the same three problems by relaxation with :func:`scipy.integrate.solve_bvp` (``relax_*``), the
  fallback when shooting fails and an independent check of it;
* forward simulation with events (:func:`simulate_with_limit`): a joint crossing its (armed) limit
  triggers the projection and the motion continues on the constraint; the constraint releases when
  its multiplier changes sign (6.5.1).

Every solver returns a :class:`PhaseSolution`, a frozen :class:`~wheelchair_ros.results.Result`
(success, status, message, residual, iterations, method, initial velocities, the dense trajectory
as arcs); refinements build new ones with :func:`dataclasses.replace`.  Systems are :class:`CompiledSystem` objects: a
compiled right-hand side (:data:`.integrate.RHS_SIGNATURE`) with its parameter array.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np

from wheelchair_ros.model.integrate import (STATUS_TEXT, Flow, entry_point, integrate, kernel_array, rhs_many,
                                              run_buffers)
from wheelchair_ros.model.shooting_kernels import (NEWTON_CONVERGED, NEWTON_LINE_SEARCH, NEWTON_MAX_ITER, NEWTON_NO_START,
                                                   NEWTON_SINGULAR, NEWTON_STALLED, MEMBER, SCAN, SIM_FREE, SIMULATE,
                                                   free_phase, lock_members)
from wheelchair_ros.results import Result, Status, failure


@dataclass(frozen=True)
class CompiledSystem:
    """A dynamical system in compiled form: ``rhs`` of :data:`RHS_SIGNATURE`, parameters ``params``,
    ``n`` coordinates (state = n angles then n angular velocities), ``n_aux`` multipliers in aux."""

    name: str
    rhs: object
    params: np.ndarray
    n: int
    n_aux: int = 0

    def flow(self, t0: float, t1: float, y0: np.ndarray, **kw) -> Flow:
        return integrate(self.rhs, t0, t1, y0, self.params, n_aux=self.n_aux, **kw)

    def derivatives(self, t: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dy/dt and aux at states Y (shape (m, 2n)) and times t, in one compiled loop."""
        t = np.broadcast_to(np.asarray(t, dtype=float), (Y.shape[0],)).copy()
        return entry_point(rhs_many)(self.rhs, t, kernel_array(Y),
                                     kernel_array(self.params), int(self.n_aux))


@dataclass(frozen=True)
class Arc:
    """One stretch of a phase on one system: the integrator's nominal run, time from phase start."""

    system: str
    flow: Flow

    @property
    def t0(self) -> float:
        return float(self.flow.t[0])

    @property
    def t1(self) -> float:
        return float(self.flow.t[-1])


@dataclass(frozen=True)
class PhaseEvent:
    """An event inside a phase: ``kind`` 'lock' (impact projection onto a joint limit) or 'release'
    (the lock's multiplier changed sign); velocities before and after (rad/s)."""

    kind: str
    time: float
    q: np.ndarray
    v_before: np.ndarray
    v_after: np.ndarray


@dataclass(frozen=True)
class PhaseSolution(Result):
    """Result of a phase BVP (frozen: see :mod:`wheelchair_ros.results`).

    ``residual`` is the largest end-configuration error (rad) of the single trajectory started
    from ``v0``; ``method`` names the solver that produced it; ``arcs`` hold the dense trajectory;
    ``events`` the impacts/releases inside the phase; ``rule`` how a non-unique member was chosen
    (``on_family_edge``: the member sits where the family ends, see :mod:`.stroke`)."""

    name: str
    success: bool
    status: Status
    message: str
    method: str
    iterations: int
    residual: float
    q0: np.ndarray
    qf: np.ndarray
    duration: float
    v0: np.ndarray
    arcs: tuple[Arc, ...] = ()
    events: tuple[PhaseEvent, ...] = ()
    rule: str = ""
    notes: tuple[str, ...] = ()
    on_family_edge: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("arcs", "events", "notes"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    def noted(self, note: str) -> PhaseSolution:
        """A copy with ``note`` appended to ``notes``."""
        return replace(self, notes=(*self.notes, note))

    @property
    def y_end(self) -> np.ndarray:
        """State at the end of the phase (angles, velocities)."""
        return self.arcs[-1].flow.y[-1].copy()

    def sample(self, times: np.ndarray) -> np.ndarray:
        """States at phase times ``times`` (each from the arc containing it)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        out = np.empty((len(times), self.arcs[0].flow.y.shape[1]))
        for i, t in enumerate(times):
            arc = next((a for a in self.arcs if t <= a.t1 + 1e-15), self.arcs[-1])
            out[i] = arc.flow.sample(np.array([min(max(t, arc.t0), arc.t1)]))[0]
        return out


NUMERICAL_FAILURES = (ValueError, ArithmeticError, np.linalg.LinAlgError)
"""What SciPy and NumPy raise when a solver meets a state it cannot use (a NaN function value in a
root finder, a singular matrix); :func:`guarded` turns them into a failed phase. The project's own
bad-input errors (:class:`~wheelchair_ros.errors.WheelchairError`, also ValueErrors) pass through."""


def unsolved_phase(name: str, q0: np.ndarray, qf: np.ndarray, duration: float, message: str,
                   status: Status = Status.NOT_CONVERGED) -> PhaseSolution:
    """A failed phase without a trajectory of its own (``method`` 'none'): it rests at ``q0`` with the
    straight-line velocities (qf - q0) / T, so a caller can still book and print it."""
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    v = (qf - q0) / duration
    y = np.concatenate([q0, v])[None, :]
    flow = Flow(0, 0.0, y, np.zeros(1), y.copy(), np.zeros_like(y), -1)
    return PhaseSolution(name, False, status, message, "none (stopped by a numerical failure)", 0, np.inf, q0, qf,
                         duration, v, [Arc("none", flow)])


def guarded(solve: Callable[[], PhaseSolution], name: str, q0: np.ndarray, qf: np.ndarray, duration: float,
            what: str) -> PhaseSolution:
    """``solve()``, or, when SciPy or NumPy raise inside it (:data:`NUMERICAL_FAILURES`), an
    :func:`unsolved_phase` whose message says ``what`` phase stopped and on what."""
    from wheelchair_ros.errors import WheelchairError

    try:
        return solve()
    except WheelchairError:
        raise
    except NUMERICAL_FAILURES as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        return unsolved_phase(name, q0, qf, duration,
                              f"{what} stopped on a numerical failure inside the solver, so no trajectory "
                              f"between its boundary configurations was found ({type(exc).__name__}: {detail})")


# ----------------------------------------------------------------------------------------------
# Damped Gauss-Newton

LOOSE_RTOL = 1e-7
"""Integrator tolerance while Newton iterates (the end map only has to point the right way)."""
TIGHT_RTOL = 1e-10
"""Integrator tolerance of the final polish and of the reported trajectory."""
SEARCH_RTOL = 1e-6
"""Integrator tolerance of unpolished solutions (members compared in a family search)."""


@dataclass(frozen=True)
class NewtonOutcome(Result):
    """Result of :func:`newton`: solution, residual (inf-norm), iterations, success/status/message,
    last Jacobian."""

    x: np.ndarray
    residual: float
    iterations: int
    success: bool
    status: Status
    message: str
    jacobian: np.ndarray | None = None


def newton(fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x0: np.ndarray, *,
           tol: float = 1e-11, max_iter: int = 40, max_step: float = np.inf,
           stall: int | None = None) -> NewtonOutcome:
    """Damped Gauss-Newton for ``fun(x) -> (r, J)``; least-squares steps handle consistent
    over-determined systems (a rank-deficient end map on a constraint manifold).  The step is
    capped at ``max_step`` (inf-norm) and halved until ||r|| decreases (Armijo).  With ``stall``
    it gives up when ``stall`` iterations in a row have not halved the residual (a plateau)."""
    x = np.array(x0, dtype=float)
    r, J = fun(x)
    norm = _norm(r)
    norms = [norm]
    if not np.isfinite(norm):
        return NewtonOutcome(x, norm, 0, False, Status.INTEGRATION_FAILED, "the first guess cannot be integrated", None)
    for it in range(1, max_iter + 1):
        if norm <= tol:
            return NewtonOutcome(x, norm, it - 1, True, Status.SUCCESS, "converged", J)
        dx = -_step_solve(J, r)
        big = np.max(np.abs(dx))
        if not np.isfinite(big):
            return NewtonOutcome(x, norm, it, False, Status.NOT_CONVERGED, "singular Jacobian", J)
        if big > max_step:
            dx *= max_step / big
        alpha = 1.0
        for _ in range(30):
            x_try = x + alpha * dx
            r_try, J_try = fun(x_try)
            n_try = _norm(r_try)
            if np.isfinite(n_try) and (n_try < (1.0 - 1e-4 * alpha) * norm or n_try <= tol):
                break
            alpha *= 0.5
        else:
            return NewtonOutcome(x, norm, it, False, Status.NOT_CONVERGED, "line search failed to reduce the residual", J)
        x, r, J, norm = x_try, r_try, J_try, n_try
        norms.append(norm)
        if stall is not None and norm > tol and len(norms) > stall and norm > 0.5 * norms[-1 - stall]:
            return NewtonOutcome(x, norm, it, False, Status.NOT_CONVERGED,
                                 f"stalled: {stall} iterations did not halve the residual ({norm:.3g})", J)
        if alpha * big < 1e-15 * max(1.0, np.max(np.abs(x))):
            break
    return NewtonOutcome(x, norm, max_iter, norm <= tol, failure(norm <= tol, Status.NOT_CONVERGED),
                         "converged" if norm <= tol else f"no convergence in {max_iter} iterations", J)


def _step_solve(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Newton step: LU for a square Jacobian, least squares when it is singular or not square
    (a consistent over-determined system on a constraint manifold)."""
    if J.shape[0] == J.shape[1] and np.all(np.isfinite(J)):
        try:
            return np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            pass
    return np.linalg.lstsq(J, r, rcond=1e-13)[0]


def _norm(r: np.ndarray) -> float:
    return float(np.max(np.abs(r))) if len(r) else 0.0


_NEWTON_OUTCOMES = {
    NEWTON_CONVERGED: (Status.SUCCESS, "converged"),
    NEWTON_MAX_ITER: (Status.NOT_CONVERGED, "no convergence in {max_iter} iterations"),
    NEWTON_NO_START: (Status.INTEGRATION_FAILED, "the first guess cannot be integrated"),
    NEWTON_SINGULAR: (Status.NOT_CONVERGED, "singular Jacobian"),
    NEWTON_LINE_SEARCH: (Status.NOT_CONVERGED, "line search failed to reduce the residual"),
    NEWTON_STALLED: (Status.NOT_CONVERGED, "stalled: {stall} iterations did not halve the residual ({norm:.3g})"),
}
"""The compiled Newton's outcomes (shooting_kernels.NEWTON_*) as :func:`newton` reports them."""


# ----------------------------------------------------------------------------------------------
# Single and multiple shooting for free phases


_NO_TIMES, _NO_BASIS, _NO_AIMS = np.zeros(0), np.zeros((0, 0)), np.zeros(0, dtype=np.int64)
"""The arguments of :func:`.shooting_kernels.free_phase` that the other of its two solves takes."""


def _shoot(system: CompiledSystem, q0, qf, duration, basis, aims, u0, tol, max_iter, max_step
           ) -> tuple[NewtonOutcome, Flow | None]:
    """Single shooting with v0 = basis @ u, aimed at qf[aims], from u0: Newton at LOOSE_RTOL, then
    chord iterations with the loose Jacobian at TIGHT_RTOL, a full tight Newton only if the chord
    stalls, in one compiled call (:func:`.shooting_kernels.polish_shooting`, through
    :func:`.shooting_kernels.free_phase`; the lock phase's
    two-arc problem takes the same stages: :func:`.shooting_kernels.lock_member`)."""
    code, u, norm, iterations, (run_code, *run) = entry_point(free_phase)(
        False, system.rhs, kernel_array(system.params), int(system.n_aux), kernel_array(q0), kernel_array(qf),
        float(duration), _NO_TIMES, kernel_array(basis), kernel_array(list(aims), np.int64), kernel_array(u0),
        LOOSE_RTOL, TIGHT_RTOL, *run_buffers(2 * system.n), float(tol), int(max_iter), float(max_step), 0)
    status, message = _NEWTON_OUTCOMES[int(code)]
    out = NewtonOutcome(u, float(norm), int(iterations), status is Status.SUCCESS, status,
                        message.format(max_iter=max_iter))
    return out, (Flow(int(run_code), float(run[0]), *run[1:], -1) if run_code != -99 else None)


def shoot_free(system: CompiledSystem, q0: np.ndarray, qf: np.ndarray, duration: float,
               v_guess: np.ndarray | None = None, *, segments: int = 1, name: str = "phase",
               tol: float = 1e-10, max_iter: int = 40, max_step: float = 20.0) -> PhaseSolution:
    """Free-phase BVP q(0)=q0, q(T)=qf by (multiple) shooting on the initial velocities.

    ``v_guess`` defaults to the straight line (qf - q0)/T; with ``segments`` = K > 1 the node
    states at K-1 interior times start on that straight line too."""
    n = system.n
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    v_guess = (qf - q0) / duration if v_guess is None else np.asarray(v_guess, float)
    total = 0
    if segments > 1:
        v_start, total, ms_message = _multiple_shooting(system, q0, qf, duration, v_guess, segments,
                                                        max_iter, max_step)
        if v_start is None:
            fl = system.flow(0.0, duration, np.concatenate([q0, v_guess]), rtol=TIGHT_RTOL)
            return PhaseSolution(name, False, Status.NOT_CONVERGED, f"multiple shooting: {ms_message}",
                                 f"multiple shooting ({segments} segments)", total, np.inf, q0, qf, duration,
                                 v_guess, [Arc(system.name, fl)])
        v_guess = v_start

    out, run = _shoot(system, q0, qf, duration, np.eye(n), range(n), v_guess, tol, max_iter, max_step)
    method = "shooting" if segments == 1 else f"multiple shooting ({segments} segments) + shooting"
    return _free_solution(system, q0, qf, duration, out.x, out, total + out.iterations, method, name, run)


def _free_solution(system, q0, qf, duration, v0, out, iterations, method, name, run: Flow | None = None):
    """The reported phase: the run from (q0, v0) at TIGHT_RTOL (``run``: the solver's own last run
    from there, the same steps; else integrated here)."""
    fl = run if run is not None else system.flow(0.0, duration, np.concatenate([q0, v0]), rtol=TIGHT_RTOL,
                                                 atol=TIGHT_RTOL * 0.1)
    res = float(np.max(np.abs(fl.y_end[0, :system.n] - qf))) if fl.success else np.inf
    status = out.status if fl.success else Status.INTEGRATION_FAILED
    msg = out.message if fl.success else f"integration failed: {fl.message}"
    return PhaseSolution(name, status is Status.SUCCESS, status, msg, method, iterations, res, q0, qf, duration, np.asarray(v0),
                         [Arc(system.name, fl)])


MULTIPLE_SHOOTING_MAX_ITER = 20
"""Newton iterations multiple shooting may take (at most; a caller's smaller max_iter wins).  From the
straight line it converges in 3-11 (the tests, the bench's grids and the 9.4 volume); a start it
cannot solve stalls on a residual plateau, and its next fallback (more segments, relaxation) should
not wait 40 iterations, each with up to 30 line-search halvings, to start."""
MULTIPLE_SHOOTING_STALL = 5
"""Multiple shooting gives up when this many Newton iterations in a row have not halved the
residual: no converging run in the tests and grids has such a stretch (they halve it at every
iteration but the first two or three), while a start it cannot solve sits on a plateau (the
160-180 deg volume's elbow-180 chunk starts: about 2.0 from the fifth iteration on)."""


def _multiple_shooting(system, q0, qf, duration, v_guess, K, max_iter, max_step):
    """Multiple shooting with K segments at LOOSE_RTOL (at most :data:`MULTIPLE_SHOOTING_MAX_ITER`
    Newton iterations, :func:`newton`'s steps with its stall rule, in one compiled call:
    :func:`.shooting_kernels.newton_multiple_shooting` through :func:`.shooting_kernels.free_phase`);
    returns (v0, iterations, message), v0 None on failure."""
    n = system.n
    times = np.linspace(0.0, duration, K + 1)
    v_line = (qf - q0) / duration
    nodes = [np.concatenate([q0 + (qf - q0) * (t / duration), v_line]) for t in times[1:-1]]
    z0 = np.concatenate([v_guess] + nodes)
    max_iter = min(max_iter, MULTIPLE_SHOOTING_MAX_ITER)
    code, z, norm, iterations, _ = entry_point(free_phase)(
        True, system.rhs, kernel_array(system.params), int(system.n_aux), kernel_array(q0), kernel_array(qf),
        float(duration), times, _NO_BASIS, _NO_AIMS, kernel_array(z0), LOOSE_RTOL, TIGHT_RTOL, *run_buffers(2 * n),
        1e-8, int(max_iter), float(max_step), int(MULTIPLE_SHOOTING_STALL))
    status, message = _NEWTON_OUTCOMES[int(code)]
    message = message.format(max_iter=max_iter, stall=MULTIPLE_SHOOTING_STALL, norm=float(norm))
    if status is not Status.SUCCESS:
        return None, int(iterations), message
    return z[:n], int(iterations), message


# ----------------------------------------------------------------------------------------------
# Constrained phases in free coordinates


def shoot_constrained(system: CompiledSystem, q0: np.ndarray, qf: np.ndarray, duration: float,
                      basis: np.ndarray, aim: Sequence[int], y_guess: np.ndarray | None = None, *,
                      name: str = "phase", tol: float = 1e-10, max_iter: int = 40,
                      max_step: float = 20.0) -> PhaseSolution:
    """Constrained phase: v0 = basis @ y (basis spans the constraint tangent space at q0) and the
    end residual is q(T)[aim] - qf[aim] (one coordinate per degree of freedom, docs/modelling-choices.md#push-shooting)."""
    n = system.n
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    basis = np.asarray(basis, float).reshape(n, -1)
    aim = list(aim)
    if y_guess is None:
        y_guess = np.linalg.lstsq(basis, (qf - q0) / duration, rcond=None)[0]

    out, run = _shoot(system, q0, qf, duration, basis, aim, np.asarray(y_guess, float), tol, max_iter, max_step)
    sol = _free_solution(system, q0, qf, duration, basis @ out.x, out, out.iterations,
                         "shooting in free coordinates", name, run)
    return sol.noted(f"aimed at coordinates {aim}; `residual` is the largest end error of all coordinates")


# ----------------------------------------------------------------------------------------------
# Phases with a joint lock at a prescribed time


@dataclass(frozen=True)
class LinearLimit:
    """A linear joint limit g(q) = a . q - b <= 0 inside (6.5.1), with what the impact needs:
    ``project(q, v)`` the post-impact velocities (the model's projection, 8.18), ``basis`` the
    tangent space of the limit (constant for a linear limit) and ``mass_coupling`` C of the free
    system, whose mass matrix M(q)_ij = C_ij cos(q_i - q_j) (Table 6.1) enters the projection
    theorem's condition B^T M (v+ - v-) = 0 (8.16), used as a shooting equation."""

    a: np.ndarray
    b: float
    project: Callable[[np.ndarray, np.ndarray], np.ndarray]
    basis: np.ndarray
    mass_coupling: np.ndarray
    name: str = "joint limit"

    def g(self, q: np.ndarray) -> float:
        return float(self.a @ q - self.b)

    def events(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate([self.a, np.zeros(n)])[None, :], np.array([self.b])


def _two_arc_args(free: CompiledSystem, locked: CompiledSystem, limit: LinearLimit, q0, v_guess, qf, duration,
                  t_lock, aim) -> tuple:
    """The compiled two-arc kernels' leading arguments (systems, start, first guess, the lock's
    shape and times, the aimed coordinates, the end), in the exact types they were compiled for
    (see :func:`.integrate.entry_point`)."""
    n = free.n
    return (free.rhs, kernel_array(free.params), locked.rhs, kernel_array(locked.params), int(locked.n_aux),
            kernel_array(q0), kernel_array(v_guess), kernel_array(np.asarray(limit.basis, float).reshape(n, -1)),
            kernel_array(limit.mass_coupling), kernel_array(limit.a), float(limit.b), float(t_lock), float(duration),
            kernel_array([aim] if np.ndim(aim) == 0 else list(aim), np.int64), kernel_array(qf))


def _pool_arrays(pool: Sequence[tuple[float, bool, np.ndarray, bool]], n: int) -> tuple[np.ndarray, ...]:
    """A lock-time search's members (lock time, converged, v0, is a probe) as the arrays of
    :func:`.shooting_kernels.lock_members`."""
    return (np.array([m[0] for m in pool], dtype=float), np.array([m[1] for m in pool], dtype=np.bool_),
            np.array([m[2] if m[1] else np.zeros(n) for m in pool], dtype=float).reshape(len(pool), n),
            np.array([m[3] for m in pool], dtype=np.bool_))


_NO_POOL = (np.zeros(0), np.zeros(0, dtype=np.bool_), np.zeros((0, 1)), np.zeros(0, dtype=np.bool_), np.zeros(0),
            np.zeros(0))
"""The search-pool arguments of :func:`.shooting_kernels.lock_members` when it solves one member."""


class LockShooting:
    """The two-arc problem of a lock phase with everything but the lock time and the first guess
    fixed: free motion from ``q0`` on [0, t_lock] ending on the limit, impact, locked motion to
    ``qf`` at ``duration`` (see :func:`shoot_locked`).  A lock-time search solves many members of
    one phase, so the kernels' fixed arguments are converted once (:func:`_two_arc_args`) and the
    integrator's scratch is allocated once (an instance is not shared between threads)."""

    def __init__(self, free: CompiledSystem, locked: CompiledSystem, limit: LinearLimit, q0: np.ndarray,
                 qf: np.ndarray, duration: float, *, aim: int = 0, name: str = "phase") -> None:
        self.free, self.locked, self.limit, self.name = free, locked, limit, name
        self.q0, self.qf, self.duration = np.asarray(q0, float), np.asarray(qf, float), float(duration)
        args = _two_arc_args(free, locked, limit, self.q0, self.q0, self.qf, duration, 0.0, aim)
        self._head, self._middle, self._tail = args[:6], args[7:11], args[12:]
        self.basis = args[7]
        self._scratch = run_buffers(2 * free.n)

    def _member(self, t_lock: float, v_guess: np.ndarray, guess_rtol, rtol, polish_rtol, tol, polish_tol, max_iter,
                max_step, early_end) -> tuple:
        """:func:`.shooting_kernels.lock_member`'s result at ``t_lock`` from ``v_guess`` (through
        :func:`.shooting_kernels.lock_members`, the one entry point of the lock phase's kernels)."""
        _, _, *packed, _ = entry_point(lock_members)(
            *self._head, *self._middle, *self._tail, guess_rtol, rtol, polish_rtol, *self._scratch, tol, polish_tol,
            max_iter, max_step, early_end, *_NO_POOL, kernel_array(v_guess), _NO_TIMES, MEMBER, 0.0, float(t_lock), 0.0,
            0.0, 0.0, 0)
        return unpack_members(*packed)[0][1]

    def polished(self, t_lock: float, v_guess: np.ndarray, *, tol: float = 1e-10, max_iter: int = 40,
                 max_step: float = 20.0) -> PhaseSolution:
        """:func:`shoot_locked` of this problem."""
        code, x, norm, iterations, *_ = self._member(t_lock, v_guess, LOOSE_RTOL, LOOSE_RTOL, TIGHT_RTOL,
                                                     float(max(tol, 1e-8)), float(tol), int(max_iter),
                                                     float(max_step), 0.0)
        status, message = _NEWTON_OUTCOMES[int(code)]
        out = NewtonOutcome(x, float(norm), int(iterations), status is Status.SUCCESS, status,
                            message.format(max_iter=max_iter))
        return _locked_solution(self.free, self.locked, self.limit, self.q0, self.qf, self.duration, t_lock,
                                x[:self.free.n], out, self.name, "two-arc shooting through the lock")

    def search(self, t_lock: float, v_guess: np.ndarray, *, tol: float = 1e-10, max_iter: int = 40,
               max_step: float = 20.0, judge_until: float = 0.0) -> tuple[PhaseSolution | SearchRun,
                                                                           SearchJudgement | None]:
        """:func:`search_locked` of this problem, a converged member returned as a :class:`SearchRun`
        (its :class:`PhaseSolution` built when first asked for)."""
        return self._searched(t_lock, self._member(t_lock, v_guess, LOOSE_RTOL, SEARCH_RTOL, 0.0,
                                                   float(max(tol, 1e-7)), float(max(tol, 1e-7)), int(max_iter),
                                                   float(max_step), float(judge_until)), max_iter)

    def family_root(self, kind: int, xa: float, xb: float, xtol: float, pool: Sequence[tuple[float, bool, np.ndarray, bool]],
                    known: dict[float, float], fallback: np.ndarray, *, margin: float = 0.0, tol: float = 1e-10,
                    max_iter: int = 40, max_step: float = 20.0) -> tuple[int, float, list[tuple]]:
        """scipy.optimize.brentq(f, xa, xb, xtol=xtol) where f(t) is the approach speed
        (``kind`` ROOT_APPROACH) or the inside excursion minus ``margin`` (ROOT_DEPTH) of the
        search member at lock time t, in one compiled call (:func:`.shooting_kernels.lock_members`):
        ``known`` the values at the lock times already solved, ``pool`` the search's members
        (lock time, converged, v0, is a probe) in the order its seeds look them up, ``fallback``
        the seed when none converged.  Returns (outcome, root, new members), each new member
        (t, what :meth:`search` returns for it, its depth)."""
        pool_t, pool_ok, pool_v0, pool_probe = _pool_arrays(pool, self.free.n)
        known_t, known_f = np.array(list(known), dtype=float), np.array(list(known.values()), dtype=float)
        tol = float(max(tol, 1e-7))
        outcome, root, *packed, _ = entry_point(lock_members)(
            *self._head, *self._middle, *self._tail, LOOSE_RTOL, SEARCH_RTOL, 0.0, *self._scratch, tol, tol,
            int(max_iter), float(max_step), 0.0, pool_t, pool_ok, pool_v0, pool_probe, known_t, known_f,
            kernel_array(fallback), _NO_TIMES, int(kind), float(margin), float(xa), float(xb), float(xtol),
            4 * np.finfo(float).eps, 100)
        return int(outcome), float(root), [(t, *self._searched(t, out, max_iter), depth)
                                           for t, out, depth in unpack_members(*packed)]

    def simulated(self, v0: np.ndarray, rtol: float, max_events: int) -> tuple:
        """:func:`.shooting_kernels.simulate_limit`'s result from (q0, v0) over the duration, through
        :func:`.shooting_kernels.lock_members` (SIMULATE)."""
        *_, sim = entry_point(lock_members)(
            *self._head, *self._middle, *self._tail, LOOSE_RTOL, float(rtol), 0.0, *self._scratch, 1e-7, 1e-7, 40,
            20.0, 0.0, *_NO_POOL, kernel_array(v0), _NO_TIMES, SIMULATE, 0.0, 0.0, 0.0, 0.0, 0.0, int(max_events))
        return sim

    def scan(self, times: Sequence[float], pool: Sequence[tuple[float, bool, np.ndarray, bool]],
             fallback: np.ndarray, *, tol: float = 1e-10, max_iter: int = 40, max_step: float = 20.0) -> list[tuple]:
        """:meth:`search` (judged) at each of ``times`` in turn, each from the seed over ``pool``
        (as :meth:`family_root` takes it) grown by the members before it, in one compiled call
        (:func:`.shooting_kernels.lock_members`, SCAN).  Returns (t, what :meth:`search` returns)
        per time."""
        pool_t, pool_ok, pool_v0, pool_probe = _pool_arrays(pool, self.free.n)
        tol = float(max(tol, 1e-7))
        _, _, *packed, _ = entry_point(lock_members)(
            *self._head, *self._middle, *self._tail, LOOSE_RTOL, SEARCH_RTOL, 0.0, *self._scratch, tol, tol,
            int(max_iter), float(max_step), 0.0, pool_t, pool_ok, pool_v0, pool_probe, *_NO_POOL[4:],
            kernel_array(fallback), kernel_array(np.asarray(times, dtype=float)), SCAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
        return [(t, *self._searched(t, out, max_iter)) for t, out, _ in unpack_members(*packed)]

    def _searched(self, t_lock, out, max_iter):
        code, x, norm, iterations, arc1, arc2, judged, early_code, early_t, lam = out
        if code != NEWTON_CONVERGED:
            status, message = _NEWTON_OUTCOMES[int(code)]
            out = NewtonOutcome(x, float(norm), int(iterations), False, status, message.format(max_iter=max_iter))
            return _locked_solution(self.free, self.locked, self.limit, self.q0, self.qf, self.duration, t_lock,
                                    x[:self.free.n], out, self.name, "two-arc shooting through the lock"), None
        run = SearchRun(self, float(t_lock), x, int(iterations), arc1, arc2)
        return run, (SearchJudgement(int(early_code), float(early_t), lam) if judged else None)


def unpack_members(ints, floats, xs, times, states, slopes, ends, lam) -> list[tuple]:
    """The members :func:`.shooting_kernels.lock_members` packed, each as (t, the result tuple
    of :func:`.shooting_kernels.lock_member`, depth); their arrays are views of the packed ones."""
    members, i_step, i_row, i_lam = [], 0, 0, 0
    for (outcome, iterations, judged, early_code, c1, s1, r1, c2, s2, r2, _), (t, norm, early_t, depth, end1, end2,
                                                                               n_lam), x in zip(ints.tolist(),
                                                                                                floats.tolist(), xs):
        j1, j2, k1, n_lam = i_step + s1, i_step + s1 + s2, i_row + r1, int(n_lam)
        run1 = (c1, end1, ends[i_row:k1], times[i_step:j1], states[i_step:j1], slopes[i_step:j1])
        run2 = (c2, end2, ends[k1:k1 + r2], times[j1:j2], states[j1:j2], slopes[j1:j2])
        members.append((t, (outcome, x, norm, iterations, run1, run2, bool(judged), early_code, early_t,
                            lam[i_lam:i_lam + n_lam]), depth))
        i_step, i_row, i_lam = j2, k1 + r2, i_lam + n_lam
    return members


class SearchRun:
    """A converged member of a lock-time search as the compiled kernel returned it: the quantities
    the search reads of every member (``v0``, ``y_end``, ``v_before`` the velocities just before the
    lock, ``free_run`` the free arc's times, states and derivatives, and the problem's ``q0``, ``qf``,
    ``duration``) at once, and its :class:`PhaseSolution` (``solution``, exactly the one
    :func:`search_locked` returns) only when asked for: most members are only compared, and building
    the solution's objects costs about half as much as solving the member.  Any other attribute is
    the solution's, so an objective may read a run as it reads a PhaseSolution."""

    __slots__ = ("problem", "t_lock", "x", "iterations", "arc1", "arc2", "v0", "_solution")
    success = True

    def __init__(self, problem: LockShooting, t_lock: float, x: np.ndarray, iterations: int, arc1: tuple,
                 arc2: tuple) -> None:
        self.problem, self.t_lock, self.x, self.iterations, self.arc1, self.arc2 = (problem, t_lock, x, iterations,
                                                                                    arc1, arc2)
        self.v0 = x[:problem.free.n].copy()
        self._solution = None

    q0 = property(lambda self: self.problem.q0)
    qf = property(lambda self: self.problem.qf)
    duration = property(lambda self: self.problem.duration)
    y_end = property(lambda self: self.arc2[4][-1].copy(), doc="State at the end of the phase (PhaseSolution.y_end).")
    v_before = property(lambda self: self.arc1[2][0, self.problem.free.n:].copy(),
                        doc="Velocities just before the lock (the lock event's v_before).")
    free_run = property(lambda self: self.arc1[3:6], doc="The free arc's step times, states and derivatives.")

    @property
    def solution(self) -> PhaseSolution:
        if self._solution is None:
            P, n = self.problem, self.problem.free.n
            f1, f2 = (Flow(int(c), float(t_end), y_end, t, y, f, -1) for c, t_end, y_end, t, y, f in (self.arc1, self.arc2))
            qc, vc = f1.y_end[0, :n], f1.y_end[0, n:]
            res = float(max(np.max(np.abs(f2.y_end[0, :n] - P.qf)), abs(P.limit.g(qc))))
            self._solution = PhaseSolution(
                P.name, True, Status.SUCCESS, "converged", "two-arc shooting through the lock (search tolerance)",
                self.iterations, res, P.q0, P.qf, P.duration, self.x[:n].copy(),
                [Arc(P.free.name, f1), Arc(P.locked.name, f2)],
                [PhaseEvent("lock", self.t_lock, qc.copy(), vc.copy(), P.basis @ self.x[n:])])
        return self._solution

    def __getattr__(self, name: str):
        return getattr(self.solution, name)


def shoot_locked(free: CompiledSystem, locked: CompiledSystem, limit: LinearLimit, q0: np.ndarray,
                 qf: np.ndarray, duration: float, t_lock: float, v_guess: np.ndarray, *, aim: int = 0,
                 name: str = "phase", tol: float = 1e-10, max_iter: int = 40,
                 max_step: float = 20.0) -> PhaseSolution:
    """Free motion on [0, t_lock] ending on the limit (g = 0), impact, locked motion on
    [t_lock, T] ending with q[aim] = qf[aim] (the other coordinates follow from the lock), solved
    to ``tol`` at TIGHT_RTOL (:func:`search_locked` stops at the search tolerance).

    Two-arc shooting: unknowns are the initial velocities v0 and the post-impact tangent speeds s
    (v+ = basis @ s); equations are g(q(t_lock)) = 0, the projection condition
    basis^T M (v+ - v-) = 0 at the lock (Eq. 8.16) and the aimed end coordinate.  Newton at
    LOOSE_RTOL, then chord iterations at TIGHT_RTOL (:func:`_shoot`'s stages), in one compiled call
    (:func:`.shooting_kernels.lock_member`); the reported trajectory is re-integrated from v0 at
    TIGHT_RTOL with the model's projection at the lock.  (A search over the lock time solves one
    :class:`LockShooting` many times.)"""
    return LockShooting(free, locked, limit, q0, qf, duration, aim=aim, name=name).polished(
        t_lock, v_guess, tol=tol, max_iter=max_iter, max_step=max_step)


@dataclass(frozen=True)
class SearchJudgement:
    """The two runs :func:`search_locked` makes to judge a converged member: ``early_code`` and
    ``early_t`` end the free run from its start state to just before the lock with the limit as an
    event (``STATUS_LIMIT``: the elbow reached it from inside earlier), ``lock_multiplier`` is the lock
    torque (aux[0] of the locked system) at the locked arc's steps."""

    early_code: int
    early_t: float
    lock_multiplier: np.ndarray


def search_locked(free: CompiledSystem, locked: CompiledSystem, limit: LinearLimit, q0: np.ndarray,
                  qf: np.ndarray, duration: float, t_lock: float, v_guess: np.ndarray, *, aim: int = 0,
                  name: str = "phase", tol: float = 1e-10, max_iter: int = 40, max_step: float = 20.0,
                  judge_until: float = 0.0) -> tuple[PhaseSolution, SearchJudgement | None]:
    """:func:`shoot_locked` without its polish (a member of a lock-time search, at SEARCH_RTOL), in
    one compiled call (:func:`.shooting_kernels.lock_member`), with the runs that judge it when
    ``judge_until`` > 0 (the early run's end) and the elbow reaches the limit from inside; the
    judgement is None otherwise.  A member that does not converge is reported as
    :func:`shoot_locked` reports it (re-integrated at TIGHT_RTOL).  (A search solves one
    :class:`LockShooting` many times, with its members as :class:`SearchRun`.)"""
    sol, judged = LockShooting(free, locked, limit, q0, qf, duration, aim=aim, name=name).search(
        t_lock, v_guess, tol=tol, max_iter=max_iter, max_step=max_step, judge_until=judge_until)
    return (sol.solution if isinstance(sol, SearchRun) else sol), judged


def _locked_solution(free, locked, limit, q0, qf, duration, t_lock, v0, out, name, method):
    """The reported two-arc trajectory: re-integrated at TIGHT_RTOL from v0, with the model's
    projection at the lock."""
    n = free.n
    f1 = free.flow(0.0, t_lock, np.concatenate([q0, v0]), rtol=TIGHT_RTOL, atol=TIGHT_RTOL * 0.1)
    qc, vc = f1.y_end[0, :n], f1.y_end[0, n:]
    vp = limit.project(qc, vc)
    f2 = locked.flow(t_lock, duration, np.concatenate([qc, vp]), rtol=TIGHT_RTOL, atol=TIGHT_RTOL * 0.1)
    ok = f1.success and f2.success
    res = float(max(np.max(np.abs(f2.y_end[0, :n] - qf)), abs(limit.g(qc)))) if ok else np.inf
    status = out.status if ok else Status.INTEGRATION_FAILED
    sol = PhaseSolution(name, status is Status.SUCCESS, status, out.message if ok else "integration failed",
                        method, out.iterations, res, q0, qf, duration, np.asarray(v0),
                        [Arc(free.name, f1), Arc(locked.name, f2)],
                        [PhaseEvent("lock", t_lock, qc.copy(), vc.copy(), vp.copy())])
    return sol


# ----------------------------------------------------------------------------------------------
# Forward simulation with limit events and multiplier release


def simulate_with_limit(free: CompiledSystem, locked: CompiledSystem, limit: LinearLimit,
                        q0: np.ndarray, v0: np.ndarray, duration: float, *, policy: str = "arm_from_inside",
                        rtol: float = TIGHT_RTOL, max_events: int = 10) -> tuple[list[Arc], list[PhaseEvent]]:
    """Integrate from (q0, v0): free until the armed limit is reached, project, continue locked
    until the lock multiplier (aux[0] of ``locked``) changes sign, release, and so on (in one
    compiled call, :func:`.shooting_kernels.simulate_limit` through ``lock_members``; its projection
    takes the steps of :func:`.impact.project_velocity`, 8.5, onto the limit's basis).

    ``policy`` 'arm_from_inside' arms a limit the start state is on or past the first time the
    joint is inside; 'strict' raises ValueError for such a start (docs/modelling-choices.md#limit-policy)."""
    if policy == "strict" and limit.g(q0) >= 0.0:
        raise ValueError(f"{limit.name}: start state is on or past the limit (g = {limit.g(q0):.3g}) "
                         f"and the policy is 'strict'")
    (failed, at), (kinds, ends, states, t, y, f), (ev_kind, ev_t, ev_q, ev_vb, ev_va) = \
        LockShooting(free, locked, limit, q0, q0, duration).simulated(v0, rtol, max_events)
    arcs, i = [], 0
    for (system, code, steps, event), t_end, end in zip(kinds.tolist(), ends.tolist(), states):
        flow = Flow(code, t_end, end[None, :].copy(), t[i:i + steps], y[i:i + steps], f[i:i + steps], event)
        arcs.append(Arc(free.name if system == SIM_FREE else locked.name, flow))
        i += steps
    events = [PhaseEvent("lock" if kind == 0 else "release", te, q.copy(), vb.copy(), va.copy())
              for kind, te, q, vb, va in zip(ev_kind.tolist(), ev_t.tolist(), ev_q, ev_vb, ev_va)]
    if failed < 0:
        raise RuntimeError(f"integration failed at t = {at:.6g} s: {STATUS_TEXT[int(failed)]}")
    return arcs, events


# ----------------------------------------------------------------------------------------------
# Relaxation (scipy.integrate.solve_bvp)


def _mesh_guess(sol: PhaseSolution | None, q0, qf, duration, n, nodes):
    tau = np.linspace(0.0, 1.0, nodes)
    if sol is not None:
        return tau, sol.sample(tau * duration).T
    v = (qf - q0) / duration
    Y = np.vstack([q0[:, None] + (qf - q0)[:, None] * tau[None, :], np.repeat(v[:, None], nodes, 1)])
    return tau, Y


def _relaxed_solution(bvp_sol, system, q0, qf, duration, name, method, v0):
    fl = system.flow(0.0, duration, np.concatenate([q0, v0]), rtol=TIGHT_RTOL, atol=TIGHT_RTOL * 0.1)
    res = float(np.max(np.abs(fl.y_end[0, :system.n] - qf))) if fl.success else np.inf
    ok = bool(bvp_sol.success)
    out = PhaseSolution(name, ok, failure(ok, Status.NOT_CONVERGED), bvp_sol.message, method, int(bvp_sol.niter),
                        res, q0, qf, duration, v0, [Arc(system.name, fl)])
    return out.noted("the trajectory is re-integrated from the relaxation's initial velocities")


def relax_free(system: CompiledSystem, q0: np.ndarray, qf: np.ndarray, duration: float,
               guess: PhaseSolution | None = None, *, name: str = "phase", tol: float = 1e-9,
               nodes: int = 30, max_nodes: int = 20000) -> tuple[PhaseSolution, object]:
    """Free phase by relaxation (solve_bvp, collocation); returns the phase solution (re-integrated
    from the relaxed initial velocities) and the raw solve_bvp result (for comparisons)."""
    from scipy.integrate import solve_bvp       # the fallback only: SciPy stays off the shooting path

    n = system.n
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    T = duration

    def f(tau, Y):
        dY, _ = system.derivatives(tau * T, Y.T)
        return T * dY.T

    def bc(ya, yb):
        return np.concatenate([ya[:n] - q0, yb[:n] - qf])

    tau, Y = _mesh_guess(guess, q0, qf, T, n, nodes)
    s = solve_bvp(f, bc, tau, Y, tol=tol, max_nodes=max_nodes)
    return _relaxed_solution(s, system, q0, qf, T, name, "relaxation (solve_bvp)", s.sol(0.0)[n:]), s


def relax_constrained(system: CompiledSystem, q0: np.ndarray, qf: np.ndarray, duration: float,
                      basis: np.ndarray, aim: Sequence[int], guess: PhaseSolution | None = None, *,
                      name: str = "phase", tol: float = 1e-9, nodes: int = 20, max_nodes: int = 20000,
                      ) -> tuple[PhaseSolution, object]:
    """Constrained phase by relaxation: q(0) = q0, v(0) orthogonal to the constraint normals at q0
    (the complement of ``basis``), q(T)[aim] = qf[aim]; the index-1 dynamics keep the constraint."""
    from scipy.integrate import solve_bvp

    from wheelchair_ros.model.impact import tangent_basis

    n = system.n
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    basis = np.asarray(basis, float).reshape(n, -1)
    normals = tangent_basis(basis)          # the nullspace of basis^T: the constraint normals
    aim = list(aim)
    T = duration

    def f(tau, Y):
        dY, _ = system.derivatives(tau * T, Y.T)
        return T * dY.T

    def bc(ya, yb):
        return np.concatenate([ya[:n] - q0, normals.T @ ya[n:], yb[aim] - qf[aim]])

    tau, Y = _mesh_guess(guess, q0, qf, T, n, nodes)
    if guess is None:
        Y[n:] = (basis @ np.linalg.lstsq(basis, (qf - q0) / T, rcond=None)[0])[:, None]
    s = solve_bvp(f, bc, tau, Y, tol=tol, max_nodes=max_nodes)
    return _relaxed_solution(s, system, q0, qf, T, name, "relaxation (solve_bvp)", s.sol(0.0)[n:]), s


def relax_locked(free: CompiledSystem, locked: CompiledSystem, limit: LinearLimit, q0: np.ndarray,
                 qf: np.ndarray, duration: float, t_lock: float, guess: PhaseSolution | None = None, *,
                 aim: int = 0, name: str = "phase", tol: float = 1e-9, nodes: int = 30,
                 max_nodes: int = 20000) -> tuple[PhaseSolution, object]:
    """The lock-at-t_lock phase by relaxation: both arcs rescaled to [0, 1] and stacked, coupled by
    the limit condition, configuration continuity and the projection at the interface."""
    from scipy.integrate import solve_bvp

    n = free.n
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    T1, T2 = t_lock, duration - t_lock
    d = 2 * n

    def f(tau, Y):
        a, _ = free.derivatives(tau * T1, Y[:d].T)
        b, _ = locked.derivatives(T1 + tau * T2, Y[d:].T)
        return np.vstack([T1 * a.T, T2 * b.T])

    def bc(ya, yb):
        qc, vc = yb[:n], yb[n:d]
        return np.concatenate([ya[:n] - q0, [limit.g(qc)], ya[d:d + n] - qc,
                               ya[d + n:] - limit.project(qc, vc), [yb[d + aim] - qf[aim]]])

    tau = np.linspace(0.0, 1.0, nodes)
    if guess is not None:
        Y = np.vstack([guess.sample(tau * T1).T, guess.sample(T1 + tau * T2).T])
    else:
        _, Y1 = _mesh_guess(None, q0, qf, duration, n, nodes)
        Y = np.vstack([Y1, Y1])
    s = solve_bvp(f, bc, tau, Y, tol=tol, max_nodes=max_nodes)
    v0 = s.sol(0.0)[n:d]
    out = NewtonOutcome(v0, 0.0, int(s.niter), bool(s.success), failure(bool(s.success), Status.NOT_CONVERGED),
                        s.message)
    sol = _locked_solution(free, locked, limit, q0, qf, duration, t_lock, v0, out, name,
                           "relaxation (solve_bvp)")
    return sol.noted("the trajectory is re-integrated from the relaxation's initial velocities"), s
