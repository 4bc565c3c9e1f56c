"""Report kind ``stroke``: a ``wheelchair-ros solve --json`` result (the three-phase stroke, thesis 9.1-9.2).

Shows the horizon angles, angular velocities and system kinetic energy against time with the phase
boundaries named (Figures 9.5-9.9), the energy ledger, the pushrim impact in Table 9.1's layout and
the stroke animation. The JSON holds no trajectory: the stroke is solved again from its inputs
and must give the JSON's muscle energy (:func:`.inputs.check_agrees`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wheelchair_ros.report import animation
from wheelchair_ros.report.figures import label_phases, pyplot
from wheelchair_ros.report.html import Figure, Page, Section, Table, bullets, png
from wheelchair_ros.report.inputs import check_agrees, read_json, stroke_parameters

NAME = "stroke"
DESCRIBES = "a `solve --json` result (a JSON object with phases and boundaries)"
SAMPLES = 600
PHASE_NAMES = ("Push", "Release 1", "Release 2")


def recognise(path: Path) -> bool:
    if not (path.is_file() and path.suffix == ".json"):
        return False
    data = read_json(path)
    return isinstance(data.get("phases"), dict) and isinstance(data.get("boundaries"), dict)


def solve_again(path: Path, data: dict):
    """The stroke of the JSON, solved again from its inputs (and checked against it)."""
    from wheelchair_ros.model.stroke import solve_stroke

    if not data.get("success"):
        from wheelchair_ros.report.errors import ReportSourceError
        raise ReportSourceError(str(path), f"the stroke did not converge ({data.get('message')}): there is no "
                                "trajectory to draw; solve a stroke that converges")
    result = solve_stroke(stroke_parameters(path, data))
    check_agrees(path, data, result.ledger.muscle_energy if result.ledger else float("nan"), "the stroke")
    return result


def stroke_motion(result, t: np.ndarray, theta: np.ndarray) -> animation.ArmMotion:
    """The model stroke's arm, wheel and pushrim at times ``t`` (absolute horizon angles ``theta``)."""
    S, p = result.systems, result.parameters
    hub = p.hub_distance_m * np.array([np.cos(np.radians(p.hub_angle_deg)), np.sin(np.radians(p.hub_angle_deg))])
    return animation.ArmMotion.from_angles(
        t, theta[:, 0], theta[:, 1], theta[:, 2], upper_arm=S.arm.config.segments[0].length,
        forearm=S.arm.config.segments[1].length, hub=hub, pushrim_radius=S.config.wheel.pushrim_radius,
        wheel_radius=S.config.wheel.radius, phase=np.searchsorted(_edges(result)[1:-1], t, side="right"),
        phase_names=PHASE_NAMES)


def _edges(result) -> np.ndarray:
    bc = result.boundaries
    return np.array([0.0, bc.push_time, bc.push_time + bc.release1_time,
                     bc.push_time + bc.release1_time + bc.release2_time])


def figures(result) -> tuple[list[Figure], animation.ArmMotion]:
    plt = pyplot()
    edges = _edges(result)
    t = np.linspace(0.0, edges[-1], SAMPLES)
    theta, omega, ke = result.sample_cycle(t)
    deg = np.degrees
    out = []
    specs = [("horizon angle (deg)", [(deg(theta[:, 0]), "upper arm"), (deg(theta[:, 1]), "forearm")],
              "Model solution arm segments' horizon angles over the cycle (thesis Figure 9.5)."),
             ("horizon angle (deg)", [(deg(theta[:, 2] - theta[0, 2]), "wheel, turned since contact")],
              "Model solution wheel's horizon angle, turned since pushrim contact (thesis Figure 9.6)."),
             ("angular velocity (deg/s)", [(deg(omega[:, 0]), "upper arm"), (deg(omega[:, 1]), "forearm")],
              "Model solution arm segments' angular velocities; jumps at the boundaries are muscle or impact "
              "(thesis Figure 9.7)."),
             ("angular velocity (deg/s)", [(deg(omega[:, 2]), "wheel")],
              "Model solution wheel's angular velocity: coupled in Push, decelerating freely in recovery "
              "(thesis Figure 9.8)."),
             ("kinetic energy (J)", [(ke, "athlete/chair system")],
              "Model solution kinetic energy of the athlete/chair system; each jump is a ledger entry "
              "(thesis Figure 9.9).")]
    for ylabel, lines, caption in specs:
        fig, ax = plt.subplots(figsize=(8, 3.2))
        for y, lab in lines:
            ax.plot(t, y, label=lab)
        label_phases(ax, edges, PHASE_NAMES)
        ax.set_xlabel("time in cycle from pushrim contact (s)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        out.append(Figure(png(fig), caption))
    return out, stroke_motion(result, t, theta)


def ledger_table(ledger, caption: str) -> Table:
    rows = [(e.boundary, e.label, e.time, e.delta) for e in ledger.entries]
    rows += [("muscle energy", "", "", ledger.muscle_energy), ("impact loss", "", "", ledger.impact_loss),
             ("distance (m)", "", "", ledger.distance), ("cost (J/m)", "", "", ledger.cost_per_metre),
             ("mean muscle power (W/m)", "", "", ledger.power_per_metre),
             ("dissipated by rolling resistance", "", "", ledger.dissipated),
             ("energy balance residual (jumps - dissipated)", "", "", ledger.balance_residual)]
    return Table(("boundary", "kind", "t (s)", "dE (J)"), tuple(rows), caption)


def impact_table(imp: dict) -> Table:
    """Table 9.1's layout: pre- and post-impact velocities of the three coordinates, and the loss."""
    return Table(("pushrim impact (deg/s)", "upper arm", "forearm", "wheel"),
                 (("pre-impact", *imp["pre_deg_s"]), ("post-impact", *imp["post_deg_s"]),
                  ("energy loss (J)", imp["energy_loss_J"], "", "")),
                 "Pushrim impact at contact, in the layout of thesis Table 9.1 (velocities in deg/s).")


def build(path: Path, out: Path, **_) -> Page:
    data = read_json(path)
    result = solve_again(path, data)
    figs, motion = figures(result)
    led = result.ledger
    p = result.parameters
    params = Table(("clinical parameter (thesis 9.1)", "value"),
                   tuple((name, float(getattr(p, name))) for name in p.CLINICAL), "The ten parameters solved.")
    anim_caption = ("The model stroke: arm (shoulder at the origin), wheel with a radial line turning with it, "
                    "pushrim (green) and the wrist path (blue), in the planar frame (x backwards, y up); "
                    f"played at {animation.SLOW_MOTION:g}x. stroke.gif beside this page holds the same for slides.")
    return Page(
        title=f"Three-phase stroke: {led.muscle_energy:.3f} J muscle energy, {led.cost_per_metre:.3f} J/m",
        meta=(f"source: {path} (solve --json)", f"solved from: {', '.join(result.files)}",
              f"lock rule: {result.phases['release1'].rule}"),
        sections=(Section("Stroke animation", (animation.canvas_html(motion, anim_caption),
                                               '<p><a href="stroke.gif">stroke.gif</a> (for slides)</p>')),
                  Section("Horizon angles, angular velocities and kinetic energy (Figures 9.5-9.9)", tuple(figs)),
                  Section("Energy ledger (thesis 9.2)", (ledger_table(led, "Every velocity jump of the cycle, muscle "
                                                                           "or impact, and the totals."),)),
                  Section("Pushrim impact (Table 9.1)", (impact_table(result.pushrim_impact),)),
                  Section("Parameters and notes", (params, bullets(result.notes)))),
        beside={"stroke.gif": animation.gif(motion, "model stroke")})
