"""The N-phase "inverse" solution of thesis 9.3: the muscular cost of a performed stroke.

A recorded cycle (horizon angles sampled from pushrim contact to the next contact) is cut at phase
boundaries; each phase is solved as a ballistic BVP between the recorded configurations and the
velocity jumps at the boundaries are booked in the same :class:`~.ledger.Ledger` as the
three-phase stroke.  As N approaches the number of frames this becomes a Lagrangian inverse
dynamics (7.3).

Library entry point::

    from wheelchair_ros.model.inverse import SampledTrajectory, solve_inverse, phase_boundaries
    traj = SampledTrajectory.from_csv("cycle.csv")             # t_s, upper_arm_deg, forearm_deg, wheel_deg
    result = solve_inverse(traj, phase_boundaries(traj, 20), params)   # -> InverseResult
    result.ledger.muscle_energy, result.ledger.cost_per_metre

Phases and their systems:

* phases inside [0, release_time] are Push phases: the hub is fixed and the recorded
  configurations are projected onto the fixed-hub constraint (the arm is re-solved by inverse
  kinematics for the recorded wheel-segment angle); shot on one tangent-space speed;
* the other phases are recovery phases: the arm is a free pendulum and the free wheel decelerates
  at the configured constant rate, so its BVP has the closed form
  ``omega_0 = (d theta + a T^2 / 2) / T``.  With ``params.elbow_limit_deg`` in force
  (``use_elbow_limit``) a phase that ends on the elbow limit is solved with the lock (the rule of
  :func:`.stroke.solve_lock_phase`), and a phase that starts and ends on it is the locked arm;
* the cycle closes at contact: the last recovery velocities are projected onto the push system at
  the contact configuration (the pushrim impact), then braked to the first Push phase's velocities.

The recorded wheel angle is absolute: the wheel segment's angle during Push, then the free wheel's
angle turning on (so the recovery wheel speed comes from the recorded turn).
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from wheelchair_ros.model import impact, kinetic_energy, tangent_basis
from wheelchair_ros.model.bvp import PhaseSolution, guarded, shoot_constrained
from wheelchair_ros.model.clinical import (ArmGeometry, StrokeParameterError, StrokeParameters, UnreachableRimError,
                                           push_chain_ik)
from wheelchair_ros.model.ledger import Ledger, LedgerEntry
from wheelchair_ros.model.stroke import (StrokeSystems, build_systems, explain_unreachable, solve_free_phase,
                                         solve_lock_phase)
from wheelchair_ros.results import Result, Status

ON_LIMIT = 1e-9
"""A configuration within this many radians of the elbow limit counts as on it."""


@dataclass(frozen=True)
class SampledTrajectory:
    """One recorded cycle: times ``t`` (s, 0 = pushrim contact), horizon angles ``theta`` (rad,
    shape (m, 3): upper arm, forearm, wheel) and the pushrim release time (end of Push, s)."""

    t: np.ndarray
    theta: np.ndarray
    release_time: float

    def __post_init__(self) -> None:
        t, th = np.asarray(self.t, float), np.asarray(self.theta, float)
        if t.ndim != 1 or th.shape != (len(t), 3):
            raise StrokeParameterError("trajectory", th.shape, f"needs angles of shape ({len(t)}, 3)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(th)) and math.isfinite(self.release_time)):
            raise StrokeParameterError("trajectory", "nan/inf", "times, angles and the release time must be finite")
        if len(t) < 2 or np.any(np.diff(t) <= 0):
            raise StrokeParameterError("trajectory", len(t), "sample times must increase strictly")
        if not t[0] <= self.release_time < t[-1]:
            raise StrokeParameterError("release_time", self.release_time,
                                       f"must lie inside the recording [{t[0]}, {t[-1]}) s")

    @property
    def cycle_time(self) -> float:
        return float(self.t[-1] - self.t[0])

    def at(self, times: Sequence[float]) -> np.ndarray:
        """Angles at ``times``: the sample itself when a time matches one (to 1e-9 s), otherwise a
        cubic spline through the samples (never across a velocity jump when boundaries sit on
        samples)."""
        from scipy.interpolate import CubicSpline

        spline = CubicSpline(self.t, self.theta, axis=0)
        out = []
        for x in np.atleast_1d(times):
            i = int(np.argmin(np.abs(self.t - x)))
            out.append(self.theta[i] if abs(self.t[i] - x) < 1e-9 else spline(x))
        return np.array(out)

    @classmethod
    def from_csv(cls, path: str | pathlib.Path, release_time: float | None = None) -> "SampledTrajectory":
        """Read ``t_s, upper_arm_deg, forearm_deg, wheel_deg`` columns (header line; a comment line
        ``# release_time_s: X`` gives the release time unless passed here)."""
        try:
            text = pathlib.Path(path).read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError as exc:
            raise StrokeParameterError("trajectory", str(path), f"not UTF-8 text: {exc.reason} at byte {exc.start}"
                                       ) from None
        for line in text:
            if line.startswith("#") and "release_time_s" in line and release_time is None:
                try:
                    release_time = float(line.split(":", 1)[1])
                except ValueError:
                    raise StrokeParameterError("release_time", line, f"{path}: not a number") from None
        if release_time is None:
            raise StrokeParameterError("release_time", None, f"{path}: no '# release_time_s: X' line and none given")
        rows = [line for line in text if line.strip() and not line.startswith("#")]
        if len(rows) < 3:
            raise StrokeParameterError("trajectory", str(path), f"{max(len(rows) - 1, 0)} data rows after the "
                                       "header; a cycle needs at least 2")
        try:
            data = np.loadtxt(rows[1:], delimiter=",", ndmin=2)
        except ValueError as exc:
            raise StrokeParameterError("trajectory", str(path), f"not a table of numbers: {exc}") from None
        bad = np.flatnonzero(~np.isfinite(data).all(axis=1))
        if bad.size:
            raise StrokeParameterError("trajectory", str(path), f"data row {bad[0] + 1} is not finite: "
                                       f"{rows[bad[0] + 1]!r}")
        traj = cls(data[:, 0], np.radians(data[:, 1:4]), float(release_time))
        check_wheel_turns_forward(traj, str(path))
        return traj

    def to_csv(self, path: str | pathlib.Path) -> None:
        header = f"# release_time_s: {self.release_time!r}\nt_s,upper_arm_deg,forearm_deg,wheel_deg"
        np.savetxt(path, np.column_stack([self.t, np.degrees(self.theta)]), delimiter=",", header=header,
                   comments="", fmt="%.17g")


def check_wheel_turns_forward(traj: SampledTrajectory, source: str = "trajectory") -> None:
    """Refuse a cycle whose wheel angle does not increase from contact to the next contact
    (:class:`StrokeParameterError` naming the wheel column and the likely cause).

    In the planar frame a forward-rolling wheel turns counterclockwise (docs/modelling-choices.md#planar-frame):
    the distance, the cost per metre and the rolling-resistance dissipation all scale with that
    turn, so a cycle turning the other way would give them negative. The usual cause is a cycle
    analysed with the marker set's ``horizon_reference`` along the athlete's facing direction,
    which mirrors every angle (theta -> 180 deg - theta). ``source`` names the trajectory (its file)."""
    turn = math.degrees(traj.theta[-1, 2] - traj.theta[0, 2])
    if not turn > 0:
        raise StrokeParameterError(
            f"{source} wheel_deg", f"{math.degrees(traj.theta[0, 2]):.2f} -> {math.degrees(traj.theta[-1, 2]):.2f}",
            f"the wheel turns {turn:.1f} deg over the cycle, so its distance would be {turn:.1f} deg x the wheel "
            f"radius, negative; a forward-rolling wheel turns counterclockwise (its angle increases) when the "
            f"marker set's horizon_reference points backwards, opposite to the athlete's facing direction (Eq. 5.2): "
            f"the cycle was most likely analysed with horizon_reference along the facing direction; analyse the "
            f"trial again with it reversed")


def phase_boundaries(traj: SampledTrajectory, phases: int, push_phases: int | None = None) -> np.ndarray:
    """Boundary times for ``phases`` phases: ``push_phases`` equal Push phases (default 2 when
    phases >= 4, else 1) and equal recovery phases, snapped to the nearest sample when within 1 ms
    of one (so boundaries sit on recorded frames, as in 9.3)."""
    if push_phases is None:
        push_phases = 2 if phases >= 4 else 1
    if not 1 <= push_phases < phases:
        raise StrokeParameterError("phases", phases, f"needs at least one recovery phase besides {push_phases} Push phase(s)")
    t0, tr, tc = traj.t[0], traj.release_time, traj.t[-1]
    b = np.concatenate([np.linspace(t0, tr, push_phases + 1), np.linspace(tr, tc, phases - push_phases + 1)[1:]])
    for k in range(1, len(b) - 1):
        if k == push_phases:
            continue  # the release boundary stays the release time exactly
        i = int(np.argmin(np.abs(traj.t - b[k])))
        if abs(traj.t[i] - b[k]) < 1e-3:
            b[k] = traj.t[i]
    return b


@dataclass(frozen=True)
class InverseResult(Result):
    """The N-phase solution: per phase its kind ('push', 'free', 'lock', 'locked') and solution,
    the boundary times and the ledger (None when a phase failed: ``status`` PART_FAILED)."""

    success: bool
    status: Status
    message: str
    boundaries: np.ndarray
    kinds: tuple[str, ...]
    phases: tuple[PhaseSolution, ...]
    ledger: Ledger | None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("kinds", "phases", "notes"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    def as_dict(self) -> dict[str, Any]:
        out = {"success": self.success, "status": int(self.status), "message": self.message,
               "boundaries_s": self.boundaries.tolist(),
               "phases": [{"kind": k, "method": p.method, "success": p.success, "status": int(p.status),
                           "message": p.message,
                           "residual_rad": p.residual, "iterations": p.iterations, "rule": p.rule}
                          for k, p in zip(self.kinds, self.phases)], "notes": list(self.notes)}
        if self.ledger is not None:
            led = self.ledger.as_dict()
            out.update({k: led[k] for k in ("muscle_energy_J", "impact_loss_J", "distance_m", "cost_J_per_m",
                                            "power_W_per_m", "dissipated_J", "balance_residual_J")})
            out["ledger"] = led["entries"]
        return out


def _push_config(S: StrokeSystems, params: StrokeParameters, q: np.ndarray, t: float) -> np.ndarray:
    """The recorded Push configuration at time ``t`` projected onto the fixed-hub constraint; a
    wheel angle at which the model's wrist cannot be on the pushrim means the model cannot
    represent the recorded Push (the message says why and where the arm lengths came from)."""
    w = S.config.wheel
    geo = ArmGeometry(S.arm.config.segments[0].length, S.arm.config.segments[1].length, w.pushrim_radius)
    try:
        return push_chain_ik(geo, params.hub_distance_m, math.radians(params.hub_angle_deg), float(q[2]),
                             name="trajectory wheel angle")
    except UnreachableRimError as exc:
        raise explain_unreachable(exc, S.config, f"the recorded Push at t = {t:.4g} s cannot be represented by the "
                                                 f"model's arm on the pushrim (fixed hub)") from None


def solve_inverse(traj: SampledTrajectory, boundaries: Sequence[float], params: StrokeParameters, *,
                  use_elbow_limit: bool = True, systems: StrokeSystems | None = None,
                  progress=None) -> InverseResult:
    """Solve every phase between the recorded configurations and book the jumps (module docstring).

    ``boundaries`` are phase boundary times from 0 to the cycle end, including the release time;
    ``params`` supplies the system, hub, pushrim radius, elbow limit, lock rule and limit policy.
    ``progress(done, total)`` is called after each phase is solved."""
    params = params.coerced()
    b = np.asarray(boundaries, dtype=float)
    if b[0] != traj.t[0] or abs(b[-1] - traj.t[-1]) > 1e-12 or np.any(np.diff(b) <= 0):
        raise StrokeParameterError("boundaries", b.tolist(), "must increase from the first to the last sample time")
    if not np.any(np.abs(b - traj.release_time) < 1e-12):
        raise StrokeParameterError("boundaries", b.tolist(), f"must include the release time {traj.release_time} s")
    check_wheel_turns_forward(traj)
    S = systems if systems is not None else build_systems(params)
    Q = traj.at(b)
    n_push = int(np.sum(b < traj.release_time - 1e-12))
    for k in range(n_push + 1):
        Q[k] = _push_config(S, params, Q[k], float(b[k]))
    a = S.config.wheel.free_deceleration
    kinds: list[str] = []
    phases: list[PhaseSolution | None] = []
    wheel: list[tuple[float, float]] = []
    lock_phases = []

    def solved() -> None:
        if progress is not None:
            progress(sum(p is not None for p in phases), len(b) - 1)

    for k in range(len(b) - 1):
        T = b[k + 1] - b[k]
        if k < n_push:
            basis = tangent_basis(S.hub.jacobian(Q[k]))
            basis = basis if basis[2, 0] > 0 else -basis
            guess = basis.T @ phases[-1].y_end[3:] if phases else None
            phases.append(guarded(lambda: shoot_constrained(S.push_c, Q[k], Q[k + 1], T, basis, [2], guess,
                                                            name=f"phase {k + 1} (push)"),
                                  f"phase {k + 1} (push)", Q[k], Q[k + 1], T, _what(k, "push", b)))
            kinds.append("push")
            wheel.append((math.nan, math.nan))
            solved()
            continue
        w0 = (Q[k + 1, 2] - Q[k, 2] + 0.5 * a * T * T) / T
        wheel.append((w0, w0 - a * T))
        q0, qf = Q[k, :2], Q[k + 1, :2]
        g0, gf = S.limit.g(q0), S.limit.g(qf)
        if use_elbow_limit and abs(gf) < ON_LIMIT and abs(g0) < ON_LIMIT:
            phases.append(guarded(lambda: shoot_constrained(S.locked_c, q0, qf, T, S.limit.basis, [0],
                                                            name=f"phase {k + 1} (locked)"),
                                  f"phase {k + 1} (locked)", q0, qf, T, _what(k, "locked", b)))
            kinds.append("locked")
        elif use_elbow_limit and abs(gf) < ON_LIMIT:
            phases.append(None)
            kinds.append("lock")
            lock_phases.append(k)
        else:
            seed = phases[-1] if phases and kinds[-1] == "free" else None
            phases.append(guarded(lambda: _free(S, q0, qf, T, seed, k), f"phase {k + 1} (free)", q0, qf, T,
                                  _what(k, "free", b)))
            kinds.append("free")
        solved()
    for k in lock_phases:
        T = b[k + 1] - b[k]
        objective = _lock_objective(S, traj, b, Q, kinds, phases, wheel, k)
        phases[k] = guarded(lambda: solve_lock_phase(S, Q[k, :2], Q[k + 1, :2], T, params, objective,
                                                     name=f"phase {k + 1} (lock)"),
                            f"phase {k + 1} (lock)", Q[k, :2], Q[k + 1, :2], T, _what(k, "lock", b))
        left_out = [phases[j].name for j in sorted(_failed_neighbours(phases, k))]
        if left_out and params.lock_time_s is None:
            phases[k] = phases[k].noted(f"lock time chosen without the jump(s) to {' and '.join(left_out)}: a phase "
                                        f"that did not converge has no end state to jump from")
        solved()
    failed = [p for p in phases if not p.success]
    if failed:
        return InverseResult(False, Status.PART_FAILED, "phase(s) did not converge: "
                             + "; ".join(f"{p.name}: {p.message}" for p in failed), b, kinds, phases, None)
    ledger = _ledger(S, traj, b, Q, kinds, phases, wheel)
    notes = [f"{len(phases)} phases ({n_push} Push); elbow limit "
             + (f"{params.elbow_limit_deg:g} deg in force" if use_elbow_limit else "not used")]
    return InverseResult(True, Status.SUCCESS, "converged", b, kinds, phases, ledger, notes)


def _what(k: int, kind: str, b: np.ndarray) -> str:
    """How a phase is named when it fails: its number, kind and the recorded interval it spans."""
    return f"phase {k + 1} ({kind}, recorded {b[k]:.4g}-{b[k + 1]:.4g} s)"


def _free(S, q0, qf, T, neighbour, k):
    """A free recovery phase, seeded by the previous free phase's end velocities when there is one."""
    seed = None
    if neighbour is not None:
        seed = PhaseSolution("seed", True, Status.SUCCESS, "", "", 0, 0.0, q0, qf, T, neighbour.y_end[2:])
    return solve_free_phase(S, q0, qf, T, seed, name=f"phase {k + 1} (free)")


def _state(S, kinds, phases, wheel, Q, k, end):
    """(system, q, v) of phase k at its start or end, the wheel included."""
    ph = phases[k]
    if kinds[k] == "push":
        y = ph.y_end if end else np.concatenate([ph.q0, ph.v0])
        return S.push, y[:3], y[3:]
    y = ph.y_end if end else np.concatenate([ph.q0, ph.v0])
    q = np.array([y[0], y[1], Q[k + 1 if end else k, 2]])
    return S.recovery, q, np.array([y[2], y[3], wheel[k][1 if end else 0]])


def _failed_neighbours(phases, k) -> set[int]:
    """The neighbours of lock phase k that did not converge: their end state is only where their
    solver stopped, so their jump is left out of its objective (:func:`_lock_objective`)."""
    return {j for j in (k - 1, k + 1) if 0 <= j < len(phases) and phases[j] is not None and not phases[j].success}


def _lock_objective(S, traj, b, Q, kinds, phases, wheel, k):
    """|jump into phase k| + |jump out of it|: the lock phase's share of the muscle energy, without
    the jump of a neighbour that did not converge (:func:`_failed_neighbours`)."""
    failed = _failed_neighbours(phases, k)

    def value(sol: PhaseSolution) -> float:
        trial = list(phases)
        trial[k] = sol
        total = 0.0
        for j in (k, k + 1):       # the jump from phase j - 1 to phase j: into phase k, then out of it
            if 0 < j < len(trial) and trial[j - 1] is not None and trial[j] is not None and not {j - 1, j} & failed:
                s0, q0, v0 = _state(S, kinds, trial, wheel, Q, j - 1, True)
                s1, q1, v1 = _state(S, kinds, trial, wheel, Q, j, False)
                total += abs(kinetic_energy(s1, q1, v1) - kinetic_energy(s0, q0, v0))
        return total
    return value


def _ledger(S, traj, b, Q, kinds, phases, wheel) -> Ledger:
    entries = []
    coords = S.recovery.coordinates
    for k in range(1, len(phases)):
        s0, q0, v0 = _state(S, kinds, phases, wheel, Q, k - 1, True)
        s1, q1, v1 = _state(S, kinds, phases, wheel, Q, k, False)
        label = "release" if kinds[k - 1] == "push" and kinds[k] != "push" else "boundary"
        entries.append(LedgerEntry(f"{label} {k} ({kinds[k - 1]} -> {kinds[k]})", "muscle", float(b[k]),
                                   kinetic_energy(s0, q0, v0), kinetic_energy(s1, q1, v1), coords, v0, v1))
    for k, (kind, ph) in enumerate(zip(kinds, phases)):
        for e in ph.events:
            wl = wheel[k][0] - S.config.wheel.free_deceleration * e.time
            q = np.array([e.q[0], e.q[1], Q[k, 2]])
            entries.append(LedgerEntry(f"elbow lock (phase {k + 1})", "impact", float(b[k] + e.time),
                                       kinetic_energy(S.recovery, q, np.array([*e.v_before, wl])),
                                       kinetic_energy(S.recovery, q, np.array([*e.v_after, wl])), coords,
                                       np.array([*e.v_before, wl]), np.array([*e.v_after, wl])))
    _, q_end, v_end = _state(S, kinds, phases, wheel, Q, len(phases) - 1, True)
    contact = Q[0]
    hit = impact(S.push, [S.hub], contact, v_end, before=S.recovery)
    entries.append(LedgerEntry("pushrim contact", "impact", float(b[-1]), hit.energy_before, hit.energy_after,
                               coords, v_end, hit.omega_plus))
    v_push = phases[0].v0
    entries.append(LedgerEntry("braking at contact (-> push)", "muscle", float(b[-1]), hit.energy_after,
                               kinetic_energy(S.push, contact, v_push), coords, hit.omega_plus, v_push))
    i_rel = next(i for i, k in enumerate(kinds) if k != "push")
    turn_push = Q[i_rel, 2] - Q[0, 2]
    turn_rec = Q[-1, 2] - Q[i_rel, 2]
    dissipated = S.recovery.rolling_torque * turn_rec + S.push.rolling_torque * turn_push
    entries.sort(key=lambda e: e.time)
    return Ledger(tuple(entries), (turn_push + turn_rec) * S.config.wheel.radius, float(b[-1] - b[0]), dissipated,
                  ("dE = dKE at every jump", "pushrim contact: recovery-system energy before, push-system after"))
