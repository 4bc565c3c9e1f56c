"""Report kind ``inverse``: a ``wheelchair-ros inverse --json`` result (the N-phase solution, thesis 9.3).

The performed stroke's cost (the number a clinic wants) next to the model stroke's (the
three-phase solution of the same parameter file), its horizon angles against the recording
(Figure 9.10) and its system kinetic energy (Figure 9.11), the ledger, and the animation of the
solved cycle. The JSON holds no trajectory: the phases are solved again from its inputs and must
give its muscle energy (:func:`.inputs.check_agrees`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wheelchair_ros.report import animation
from wheelchair_ros.report.errors import ReportSourceError
from wheelchair_ros.report.figures import label_phases, pyplot
from wheelchair_ros.report.html import Figure, Page, Section, Table, bullets, para, png
from wheelchair_ros.report.inputs import check_agrees, read_json, resolved, stroke_parameters
from wheelchair_ros.report.stroke import ledger_table

NAME = "inverse"
DESCRIBES = "an `inverse --json` result (a JSON object with boundaries_s and a list of phases)"
PER_PHASE = 12
"""Samples per phase for the figures and the animation."""


def recognise(path: Path) -> bool:
    if not (path.is_file() and path.suffix == ".json"):
        return False
    data = read_json(path)
    return isinstance(data.get("boundaries_s"), list) and isinstance(data.get("phases"), list)


def solve_again(path: Path, data: dict):
    """(trajectory, parameters, the N-phase result solved again and checked against the JSON)."""
    from wheelchair_ros.model.inverse import SampledTrajectory, solve_inverse

    inputs = data.get("inputs")
    if not data.get("success"):
        raise ReportSourceError(str(path), f"the inverse solution did not converge ({data.get('message')}): there "
                                "is no cost to show; solve with other phases (--phases, --boundaries)")
    if not isinstance(inputs, dict) or not inputs.get("trajectory"):
        raise ReportSourceError(str(path), "names no trajectory in 'inputs' (written by `inverse --json`): the "
                                "phases cannot be solved again to draw them; run inverse with --json again")
    traj = SampledTrajectory.from_csv(resolved(inputs, "trajectory"), inputs.get("release_time"))
    params = stroke_parameters(path, data)
    result = solve_inverse(traj, data["boundaries_s"], params, use_elbow_limit=not inputs.get("no_elbow_limit"))
    check_agrees(path, data, result.ledger.muscle_energy if result.ledger else float("nan"), "the inverse phases")
    return traj, params, result


def sample_inverse(result, traj, params, systems, per_phase: int = PER_PHASE):
    """Times (s), horizon angles (rad; upper arm, forearm, wheel) and system kinetic energy (J) of
    the solved phases: a Push phase's state is the push system's; a recovery phase's arm is its
    solution and its wheel decelerates freely from the speed that joins the recorded wheel angles
    (the closed form of :mod:`wheelchair_ros.model.inverse`). A phase's samples include both ends,
    so each boundary appears twice: before and after its jump."""
    from wheelchair_ros.model import kinetic_energy

    b = result.boundaries
    wheel = traj.at(b)[:, 2]
    a = systems.config.wheel.free_deceleration
    ts, th, ke = [], [], []
    for k, (kind, ph) in enumerate(zip(result.kinds, result.phases)):
        T = b[k + 1] - b[k]
        tau = np.linspace(0.0, T, per_phase)
        y = ph.sample(tau)
        if kind == "push":
            for row in y:
                th.append(row[:3])
                ke.append(kinetic_energy(systems.push, row[:3], row[3:]))
        else:
            w0 = (wheel[k + 1] - wheel[k] + 0.5 * a * T * T) / T
            for t_, row in zip(tau, y):
                q = np.array([row[0], row[1], wheel[k] + w0 * t_ - 0.5 * a * t_ * t_])
                th.append(q)
                ke.append(kinetic_energy(systems.recovery, q, np.array([row[2], row[3], w0 - a * t_])))
        ts.extend(b[k] + tau)
    return np.array(ts), np.array(th), np.array(ke)


CONTINUOUS_RAD = 1e-6
"""Configurations meeting at a phase boundary closer than this (rad) are one configuration."""


def discontinuities(result) -> list[str]:
    """The boundaries where a phase ends at another arm configuration than the next one starts at:
    there the ledger's jump is not a velocity jump alone (thesis 7.3 books only velocity jumps), so
    its energy is not the muscles' alone; the page warns about each."""
    out = []
    for k in range(len(result.phases) - 1):
        end, start = result.phases[k].y_end, result.phases[k + 1]
        gap = np.abs(np.angle(np.exp(1j * (end[:2] - start.q0[:2]))))
        if np.max(gap) > CONTINUOUS_RAD:
            out.append(f"phase {k + 1} ({result.kinds[k]}) ends at upper arm {np.degrees(end[0]):.2f} deg, forearm "
                       f"{np.degrees(end[1]):.2f} deg, but phase {k + 2} ({result.kinds[k + 1]}) starts at "
                       f"{np.degrees(start.q0[0]):.2f} deg, {np.degrees(start.q0[1]):.2f} deg (at "
                       f"{result.boundaries[k + 1]:.4f} s): the arm is not continuous there, so that boundary's "
                       f"energy change is not a velocity jump alone; treat the cost as uncertain")
    return out


def _compare(inv, model) -> Table:
    rows = []
    for label, key in (("muscle energy (J)", "muscle_energy"), ("impact loss (J)", "impact_loss"),
                       ("distance (m)", "distance"), ("cost (J/m)", "cost_per_metre"),
                       ("mean muscle power (W/m)", "power_per_metre"), ("cycle time (s)", "cycle_time")):
        rows.append((label, getattr(inv, key), getattr(model, key) if model is not None else float("nan")))
    return Table(("", "performed stroke (N-phase inverse)", "model stroke (three-phase)"), tuple(rows),
                 "The performed stroke's cost next to the model stroke's, solved from the same parameter file.")


def build(path: Path, out: Path, **_) -> Page:
    from wheelchair_ros.model.stroke import build_systems, solve_stroke

    data = read_json(path)
    traj, params, result = solve_again(path, data)
    systems = build_systems(params)
    warnings = discontinuities(result)
    model = solve_stroke(params, systems=systems)
    if not model.success:
        warnings.append(f"the model stroke of {', '.join(params.files)} did not converge ({model.message}): "
                        "no comparison")
    t, theta, ke = sample_inverse(result, traj, params, systems)
    plt = pyplot()
    n_push = sum(k == "push" for k in result.kinds)
    edges = [result.boundaries[0], traj.release_time, result.boundaries[-1]]
    figs = []
    fig, ax = plt.subplots(figsize=(8, 3.4))
    for i, (lab, col) in enumerate((("upper arm", "C0"), ("forearm", "C1"))):
        ax.plot(traj.t, np.degrees(traj.theta[:, i]), color="0.7", lw=3, label=f"{lab}, recorded" if i == 0 else
                "recorded")
        ax.plot(t, np.degrees(theta[:, i]), color=col, lw=1, label=f"{lab}, inverse solution")
    label_phases(ax, edges, ("Push", "Recovery"))
    ax.set_xlabel("time in cycle from pushrim contact (s)")
    ax.set_ylabel("horizon angle (deg)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    figs.append(Figure(png(fig), f'"Inverse" solution arm segments\' horizon angles over {len(result.phases)} phases '
                                 f"({n_push} in Push), the recording in gray (thesis Figure 9.10)."))
    fig, ax = plt.subplots(figsize=(8, 3.4))
    ax.plot(t, ke, color="k", lw=1, label="inverse solution")
    if model.success:
        tm = np.linspace(0.0, model.ledger.cycle_time, 400)
        ax.plot(tm, model.sample_cycle(tm)[2], color="0.6", ls="--", lw=1, label="model stroke (three-phase)")
    for b in result.boundaries[1:-1]:
        ax.axvline(b, color="0.85", lw=0.6, zorder=0)
    label_phases(ax, edges, ("Push", "Recovery"))
    ax.set_xlabel("time in cycle from pushrim contact (s)")
    ax.set_ylabel("kinetic energy (J)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    figs.append(Figure(png(fig), '"Inverse" solution kinetic energy of the athlete/chair system; thin lines: the '
                                 "phase boundaries, where muscles act (thesis Figure 9.11)."))
    p = params
    hub = p.hub_distance_m * np.array([np.cos(np.radians(p.hub_angle_deg)), np.sin(np.radians(p.hub_angle_deg))])
    motion = animation.ArmMotion.from_angles(
        t, theta[:, 0], theta[:, 1], theta[:, 2], upper_arm=systems.arm.config.segments[0].length,
        forearm=systems.arm.config.segments[1].length, hub=hub, pushrim_radius=systems.config.wheel.pushrim_radius,
        wheel_radius=systems.config.wheel.radius, phase=(t >= traj.release_time).astype(int),
        phase_names=("Push", "Recovery"))
    phases = Table(("phase", "kind", "method", "end error (rad)"),
                   tuple((k + 1, kind, ph.method, ph.residual) for k, (kind, ph) in
                         enumerate(zip(result.kinds, result.phases))), "The phases solved.")
    inputs = data["inputs"]
    return Page(
        title=f"Performed stroke: {result.ledger.muscle_energy:.3f} J muscle energy, "
              f"{result.ledger.cost_per_metre:.3f} J/m over {len(result.phases)} phases",
        meta=(f"source: {path} (inverse --json)", f"trajectory: {resolved(inputs, 'trajectory')}",
              f"parameters: {', '.join(p.files)}"),
        warnings=tuple(warnings),
        sections=(Section("Cost of the performed stroke", (
                      para("The muscle energy of the recorded cycle cut into ballistic phases (thesis 9.3), next "
                           "to the model's three-phase stroke of the same parameters (9.2)."),
                      _compare(result.ledger, model.ledger if model.success else None))),
                  Section("Stroke animation", (animation.canvas_html(motion, "The solved cycle: arm, wheel, pushrim "
                          f"and wrist path in the planar frame (x backwards, y up); {animation.SLOW_MOTION:g}x."),
                          '<p><a href="stroke.gif">stroke.gif</a> (for slides)</p>')),
                  Section("Horizon angles and kinetic energy (Figures 9.10-9.11)", tuple(figs)),
                  Section("Energy ledger", (ledger_table(result.ledger, "Every velocity jump of the N-phase "
                                                                        "solution, and the totals."), phases,
                                            bullets(result.notes)))),
        beside={"stroke.gif": animation.gif(motion, "performed stroke")})
