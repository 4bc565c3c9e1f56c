"""The two-phase cycle of thesis 9.4: Push, then one ballistic recovery from release to contact.

Thesis 9.4 argues by continuity that, since the Release 1 -> Release 2 muscle jump changes sign
across the motion space, "a two-phase wheelchair racing cycle should exist where no muscle energy
change occurs at the Release1-Release 2 boundary. In other words, the entire recovery period is a
single ballistic phase."  This module solves that cycle as a stroke of its own::

    from wheelchair_ros.model.two_phase import solve_two_phase
    result = solve_two_phase(params)        # StrokeParameters; release1_time_s and upper_arm_end_deg unused
    result.success, result.ledger.table(), result.recovery.events

* Push is the three-phase stroke's Push (:func:`.stroke.solve_push`: contact -> release, hub fixed);
* the recovery is one ballistic phase of the free arm over ``recovery_time_s``, from the release
  configuration to the contact configuration, with the elbow limit (``elbow_limit_deg``) armed:
  forward simulation with event detection (:func:`.bvp.simulate_with_limit`, policy
  ``arm_from_inside``): a lock when the elbow reaches the limit from inside (the impact projection,
  8.18), a release when the lock torque changes sign (6.5.1).  Its initial velocities are found by
  Newton on the end configuration through that event-driven simulation, so the reported recovery
  *is* a forward simulation from its own start state; there is no boundary inside it;
* admissibility is the Release 1 rule of docs/modelling-choices.md#lock-rule: when the release
  elbow is on or past its limit, a lock must follow a return inside by at least ``lock_margin_deg``;
* the ledger has the three-phase stroke's entries without the Release 1 -> Release 2 jump: the
  release jump (muscle), each elbow lock (impact), the pushrim contact (impact) and the braking
  step (muscle); the same distance and rolling-resistance dissipation (docs/modelling-choices.md#ledger-choices),
  so muscle energies compare directly with the three-phase strokes of the same parameters.

The recovery's two-point problem may have several solutions (with and without an elbow lock); the
first guesses are tried in a fixed order (``seeds``, e.g. a three-phase stroke's Release 1
velocities; the free arm's ballistic solution between the two configurations; the straight line)
and the result names the one that converged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from wheelchair_ros.model import BodyConfig, impact, kinetic_energy
from wheelchair_ros.model.bvp import PhaseSolution, newton, simulate_with_limit
from wheelchair_ros.model.clinical import BoundaryConfigurations, StrokeParameters
from wheelchair_ros.model.ledger import Ledger, LedgerEntry
from wheelchair_ros.model.stroke import (REPRODUCE_TOL_RAD, StrokeSystems, _return_depth, _zero_push,
                                         solve_free_phase, solve_push, systems_and_boundaries)
from wheelchair_ros.results import Result, Status

RECOVERY_TOL_RAD = 1e-10
"""Newton's tolerance on the recovery's end configuration (rad)."""


@dataclass(frozen=True)
class TwoPhaseResult(Result):
    """A solved (or failed) two-phase cycle: ``push`` and ``recovery`` (:class:`.bvp.PhaseSolution`,
    recovery time from release), the ledger (None on failure), the pushrim impact and notes."""

    success: bool
    status: Status
    message: str
    parameters: StrokeParameters
    boundaries: BoundaryConfigurations
    push: PhaseSolution
    recovery: PhaseSolution | None
    ledger: Ledger | None
    pushrim_impact: dict[str, Any]
    notes: tuple[str, ...]
    systems: StrokeSystems = field(repr=False)

    def trajectory(self, samples: int = 400) -> dict[str, np.ndarray]:
        """The cycle (Push, recovery) sampled uniformly from contact: time (s), the arm's horizon
        angles and angular velocities (rad, rad/s) and the boundary times."""
        bc = self.boundaries
        rec_time = bc.release1_time + bc.release2_time
        t = np.linspace(0.0, bc.push_time + rec_time, samples)
        y = np.empty((samples, 4))
        for i, ti in enumerate(t):
            if ti < bc.push_time:
                yp = self.push.sample(np.array([ti]))[0]
                y[i] = (yp[0], yp[1], yp[3], yp[4])
            else:
                y[i] = self.recovery.sample(np.array([ti - bc.push_time]))[0]
        return {"t": t, "theta": y[:, :2], "omega": y[:, 2:], "boundaries": np.array([bc.push_time, t[-1]])}

    def as_dict(self) -> dict[str, Any]:
        out = {"success": self.success, "status": int(self.status), "message": self.message, "notes": list(self.notes),
               "pushrim_impact": self.pushrim_impact}
        if self.recovery is not None:
            out["recovery"] = {"initial_velocities_deg_s": np.degrees(self.recovery.v0).tolist(),
                               "residual_rad": self.recovery.residual, "method": self.recovery.method,
                               "events": [{"kind": e.kind, "time_s": e.time} for e in self.recovery.events]}
        out.update(self.ledger.as_dict() if self.ledger is not None else {"muscle_energy_J": None})
        return out


def _recovery(S: StrokeSystems, q0: np.ndarray, qf: np.ndarray, T: float, v0: np.ndarray):
    """Forward simulation of the recovery from (q0, v0) with the elbow limit armed."""
    return simulate_with_limit(S.arm_c, S.locked_c, S.limit, q0, v0, T, policy="arm_from_inside")


def _shoot_recovery(S: StrokeSystems, q0, qf, T, v_guess) -> tuple[np.ndarray, float, int, str]:
    """Newton on the recovery's initial velocities through the event-driven simulation (forward
    differences, 1e-7 relative steps: the end map is smooth between changes of the event sequence)."""

    def fun(v):
        try:
            arcs, _ = _recovery(S, q0, qf, T, v)
        except RuntimeError:
            return np.full(2, np.nan), np.full((2, 2), np.nan)
        r = arcs[-1].flow.y[-1, :2] - qf
        J = np.empty((2, 2))
        for k in range(2):
            h = 1e-7 * max(1.0, abs(v[k]))
            vk = v.copy()
            vk[k] += h
            try:
                arcs_k, _ = _recovery(S, q0, qf, T, vk)
            except RuntimeError:
                return r, np.full((2, 2), np.nan)
            J[:, k] = (arcs_k[-1].flow.y[-1, :2] - qf - r) / h
        return r, J

    out = newton(fun, np.asarray(v_guess, float), tol=RECOVERY_TOL_RAD, max_iter=40, max_step=20.0)
    return out.x, out.residual, out.iterations, out.message


def solve_two_phase(params: StrokeParameters, *, system_config: BodyConfig | str | None = None,
                    systems: StrokeSystems | None = None, seeds: Sequence[np.ndarray] = ()) -> TwoPhaseResult:
    """Solve the two-phase cycle for the clinical parameters (module docstring); ``seeds`` are
    further first guesses for the recovery's initial velocities (rad/s), e.g. a three-phase
    stroke's Release 1 velocities."""
    params, S, bc = systems_and_boundaries(params, system_config=system_config, systems=systems)
    w = S.config.wheel
    a, w0 = w.free_deceleration, bc.wheel_speed
    T = bc.release1_time + bc.release2_time
    w_c = w0 - a * T
    q0, qf = bc.release[:2], bc.contact[:2]
    notes = [f"one ballistic recovery of {T:.4g} s (recovery_time_s) with the {params.elbow_limit_deg:g} deg elbow "
             f"limit armed from inside; release1_time_s and upper_arm_end_deg take no part"]
    def free_arm():
        free = solve_free_phase(S, q0, qf, T, name="recovery")
        return free.v0 if free.success else None

    guesses = [*((f"seed {i + 1}", (lambda s=s: np.asarray(s, float))) for i, s in enumerate(seeds)),
               ("the free arm's ballistic solution", free_arm), ("the straight line", lambda: (qf - q0) / T)]
    recovery, tried = None, []
    for label, make in guesses:
        v_guess = make()
        if v_guess is None:
            tried.append(f"from {label}: no such solution")
            continue
        v0, res, its, msg = _shoot_recovery(S, q0, qf, T, v_guess)
        if not res <= RECOVERY_TOL_RAD:
            tried.append(f"from {label}: {msg} (residual {res:.3g} rad)")
            continue
        arcs, events = _recovery(S, q0, qf, T, v0)
        recovery = PhaseSolution("recovery", True, Status.SUCCESS, "converged",
                                 f"Newton through the event-driven simulation, from {label}", its, res, q0, qf, T,
                                 v0, arcs, events)
        why = _inadmissible(S, recovery, params)
        if why:
            tried.append(f"from {label}: {why}")
            recovery = None
            continue
        break
    hit_pre = None
    if recovery is not None:
        hit_pre = np.array([*recovery.y_end[2:], w_c])
    push = solve_push(S, bc) if bc.push_time > 0.0 else None
    if recovery is None or (push is not None and not push.success):
        why = "; ".join(tried) if recovery is None else f"Push: {push.message}"
        part = "recovery" if recovery is None else "push"
        placeholder = push if push is not None else _zero_push(S, bc.contact, np.zeros(3))
        return TwoPhaseResult(False, Status.PART_FAILED,
                              f"the two-phase cycle's {part} did not solve (set by contact_angle_deg, release_angle_deg, "
                              f"recovery_time_s, elbow_limit_deg): {why}", params, bc, placeholder, recovery, None, {},
                              tuple(notes), S)
    hit = impact(S.push, [S.hub], bc.contact, hit_pre, before=S.recovery)
    if push is None:
        push = _zero_push(S, bc.contact, hit.omega_plus)
    ledger = _ledger(S, bc, push, recovery, hit, hit_pre, T)
    impact_info = {"pre_deg_s": np.degrees(hit_pre).tolist(), "post_deg_s": np.degrees(hit.omega_plus).tolist(),
                   "energy_loss_J": hit.energy_loss}
    kinds = [e.kind for e in recovery.events] or ["no event"]
    notes.append(f"recovery events: {', '.join(kinds)}; solved {recovery.method}")
    return TwoPhaseResult(True, Status.SUCCESS, "converged", params, bc, push, recovery, ledger, impact_info,
                          tuple(notes), S)


def _inadmissible(S: StrokeSystems, rec: PhaseSolution, params: StrokeParameters) -> str:
    """Why a converged recovery breaks the lock rule (docs/modelling-choices.md#lock-rule), or ""."""
    miss = float(np.max(np.abs(rec.y_end[:2] - rec.qf)))
    if miss > REPRODUCE_TOL_RAD:
        return f"the recovery ends {miss:.3g} rad from the contact configuration"
    locks = [e for e in rec.events if e.kind == "lock"]
    if not locks or params.lock_margin_deg is None:
        return ""
    margin = math.radians(params.lock_margin_deg)
    if S.limit.g(rec.q0) >= 0.0:
        depth = _return_depth(S, rec)
        if depth < margin:
            return (f"the elbow comes back inside its limit by {math.degrees(depth):.3g} deg before the lock at "
                    f"{locks[0].time:.5f} s, less than the {params.lock_margin_deg:g} deg margin (lock_margin_deg)")
    return ""


def _ledger(S, bc, push, rec, hit, pre, T) -> Ledger:
    a, w0 = S.config.wheel.free_deceleration, bc.wheel_speed
    tp = bc.push_time
    coords3 = S.recovery.coordinates

    def ke_rec(q, v, t):
        th = bc.release[2] + w0 * t - 0.5 * a * t ** 2
        return kinetic_energy(S.recovery, np.array([q[0], q[1], th]), np.array([v[0], v[1], w0 - a * t]))

    v_push_end = push.y_end[3:]
    v_rec0 = np.array([*rec.v0, w0])
    entries = [LedgerEntry("release (push -> recovery)", "muscle", tp, kinetic_energy(S.push, bc.release, v_push_end),
                           kinetic_energy(S.recovery, bc.release, v_rec0), coords3, v_push_end, v_rec0)]
    for e in rec.events:
        if e.kind != "lock":
            continue   # a release leaves the velocities unchanged
        wl = w0 - a * e.time
        entries.append(LedgerEntry("elbow lock (recovery)", "impact", tp + e.time, ke_rec(e.q, e.v_before, e.time),
                                   ke_rec(e.q, e.v_after, e.time), coords3, np.array([*e.v_before, wl]),
                                   np.array([*e.v_after, wl])))
    t_c = tp + T
    entries.append(LedgerEntry("pushrim contact", "impact", t_c, hit.energy_before, hit.energy_after, coords3, pre,
                               hit.omega_plus))
    entries.append(LedgerEntry("braking at contact (-> push)", "muscle", t_c, hit.energy_after,
                               kinetic_energy(S.push, bc.contact, push.v0), coords3, hit.omega_plus, push.v0))
    turn_rec = w0 * T - 0.5 * a * T ** 2
    turn_push = bc.release[2] - bc.contact[2]
    dissipated = S.recovery.rolling_torque * turn_rec + S.push.rolling_torque * turn_push
    notes = ("dE = dKE at every jump (configurations are continuous)",
             "pushrim contact: recovery-system kinetic energy before, push-system after (docs/modelling-choices.md#impact-systems)",
             "dissipated = rolling torque x wheel turn, recovery and Push")
    return Ledger(tuple(entries), (turn_rec + turn_push) * S.config.wheel.radius, tp + T, dissipated, notes)
