"""`wheelchair-ros solve`: the three-phase stroke from the ten clinical parameters (thesis 9.1-9.2)."""

from __future__ import annotations

import argparse
import json
import sys

from wheelchair_ros.commands._options import whole, writable_file

NAME = "solve"
HELP = "solve the three-phase stroke (Release 1, Release 2, Push) and print its energy ledger"
DESCRIPTION = """\
Solve the three ballistic phases of a stroke (thesis 9.1-9.2) from a parameter file with the ten
clinical parameters (wheel speed, hub distance and angle, cycle and recovery times, contact and
release angles, elbow limit, upper-arm angle at the end of Release 1, Release 1 time) and print
the energy ledger: every velocity jump (muscle or impact) with its energy change, the muscle
energy, the impact loss, the distance, the cost per metre and the mean muscle power per metre.

Example (Piston Cycle 1, and its 0.17 s variant):
  wheelchair-ros solve --params config/piston_cycle_1.yaml
  wheelchair-ros solve --params config/piston_cycle_1.yaml --set release1_time_s=0.17 --json

Release 1 ends on the elbow-lock manifold, so its solutions form a one-parameter family indexed
by the lock time (the default rule takes the member of least muscle energy).  --lock-family solves
the stroke across that family and prints (with --plot: plots) lock loss and muscle energy against
lock time, and the lock time at which the thesis's 0.374 J lock loss (section 9.2) occurs:
  wheelchair-ros solve --params config/piston_cycle_1.yaml --lock-family --plot family.png

A stroke_parameters.yaml written by `analyze` leaves out what the trial could not measure (a
comment in the file says which and why, e.g. the wheel speed without a rim marker); solve then
lists every parameter to give, each as --set NAME=VALUE.  --athlete FILE solves with the subject's
athlete file (the arm lengths of the push chain) instead of the file's system.  With --json every
outcome is one JSON object on stdout: the solved or failed stroke, or {success: false, status,
message} for refused input (plus missing: the parameters to give).
"""

THESIS_LOCK_LOSS_J = 0.374
"""Section 9.2's elbow-lock loss, located on the family by --lock-family."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", required=True, metavar="FILE",
                        help="stroke parameter file (YAML), e.g. config/piston_cycle_1.yaml")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override one parameter (repeatable), e.g. release1_time_s=0.17, "
                             "lock_time_s=0.05, limit_policy=strict, pushrim_radius_m=0.1807")
    parser.add_argument("--athlete", metavar="FILE",
                        help="athlete and chair configuration (a config/ name or a YAML path, e.g. the athlete.yaml "
                             "analyze measured for the subject); overrides the parameter file's system")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object (keys success, status, message, phases, boundaries, muscle_energy_J, "
                             "impact_loss_J, distance_m, cost_J_per_m, power_W_per_m, pushrim_impact, ...); on a "
                             "failure before the solve, {success: false, status, message} (and missing: the "
                             "parameters to give)")
    parser.add_argument("--plot", metavar="PNG",
                        help="also plot horizon angles, angular velocities and kinetic energy over the "
                             "cycle with the phase boundaries (Figures 9.5-9.9) into this PNG file; with "
                             "--lock-family: lock loss and muscle energy against lock time instead")
    parser.add_argument("--lock-family", action="store_true",
                        help="also solve the stroke across the Release 1 family (lock time fixed at "
                             "--family-samples times) and report lock loss and muscle energy per lock time")
    parser.add_argument("--family-samples", type=whole(2), default=24, metavar="N",
                        help="number of lock times spread over Release 1 for --lock-family (default 24)")


def parse_overrides(items: list[str]) -> dict[str, str]:
    """``["a=1", "b=x"]`` -> ``{"a": "1", "b": "x"}``; a malformed item raises OptionError."""
    from wheelchair_ros.errors import OptionError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise OptionError("--set", item, "expects NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def run(args: argparse.Namespace) -> int:
    if not args.json:
        return _run(args)
    return json_failures(_run, args)


def json_failures(command, args: argparse.Namespace) -> int:
    """``command(args)``, with every input error (the CLI's :func:`~wheelchair_ros.cli.input_errors`)
    printed as ONE JSON object on stdout, ``{success: false, status, message}`` plus ``missing`` (the
    parameters to give) when parameters are missing, and the CLI's one line on stderr; exit 2.
    So ``--json`` always prints one object: a solved stroke, a failed one, or this."""
    from wheelchair_ros.cli import EXIT_INPUT, describe, input_errors
    from wheelchair_ros.results import Status

    try:
        return command(args)
    except input_errors() as exc:
        message = describe(exc)
        data = {"success": False, "status": int(Status.INVALID_INPUT), "message": message}
        if hasattr(exc, "missing"):
            data["missing"] = list(exc.missing)
            data["not_measured"] = dict(getattr(exc, "reasons", {}))
        print(json.dumps(data, indent=2))
        print(f"{args._prog}: error: {message}", file=sys.stderr)
        return EXIT_INPUT


def parameters(args: argparse.Namespace):
    """The stroke parameters of ``--params`` with ``--set`` and ``--athlete`` applied."""
    from wheelchair_ros.model.stroke import load_stroke_parameters

    overrides = parse_overrides(args.set)
    if getattr(args, "athlete", None):
        overrides["system"] = args.athlete
    return load_stroke_parameters(args.params, overrides)


def assumption_notes(params, overrides: dict[str, str]) -> list[str]:
    """What the stroke rests on besides measurement: each ``--set`` value (given), and the origins
    of the athlete file's values when ``analyze`` wrote it (its ``origins``: measured, option,
    table, assumed ...), so assumed values are labelled as such."""
    from wheelchair_ros.model.config import read_mapping
    from wheelchair_ros.model.errors import ConfigError

    lines = [f"given with --set (not measured): {k}={v}" for k, v in overrides.items() if k != "system"]
    try:
        doc, path = read_mapping(params.system)
    except ConfigError:
        return lines                    # the solve itself reports an unreadable athlete file
    origins = doc.get("origins")
    if isinstance(origins, dict):
        lines += [f"athlete {path}: {origin}: {', '.join(map(str, keys))}" for origin, keys in origins.items()
                  if isinstance(keys, list) and keys]
    return lines


def _run(args: argparse.Namespace) -> int:
    from wheelchair_ros.model.stroke import lock_family, solve_stroke

    family = None
    if args.plot:
        writable_file("--plot", args.plot)            # before the solve, not after it
    params = parameters(args)
    for line in assumption_notes(params, parse_overrides(args.set)):
        print(f"note: {line}", file=sys.stderr)
    print("solving the three-phase stroke ...", file=sys.stderr)
    if args.lock_family:
        family = lock_family(params, samples=args.family_samples, progress=_progress)
        result = family.chosen
    else:
        result = solve_stroke(params)
    if args.json:
        from wheelchair_ros.report.inputs import recorded_inputs

        data = result.as_dict()
        data["inputs"] = recorded_inputs(args, ("params", "set", "athlete"))     # for `report` to solve it again
        if family is not None:
            data["lock_family"] = family.as_dict()
            data["lock_family"]["thesis_lock_loss_J"] = THESIS_LOCK_LOSS_J
            data["lock_family"]["thesis_lock_time_s"] = family.lock_time_for_loss(THESIS_LOCK_LOSS_J)
        print(json.dumps(data, indent=2))
    else:
        print(format_result(result))
        if family is not None:
            print("\n" + format_family(family))
    if args.plot and family is not None:
        plot_family(family, args.plot)
        print(f"plot written to {args.plot}", file=sys.stderr)
    elif args.plot:
        if not result.success:
            print("wheelchair-ros solve: nothing to plot, the stroke did not converge", file=sys.stderr)
        else:
            plot_stroke(result, args.plot)
            print(f"plot written to {args.plot}", file=sys.stderr)
    if not result.success:
        print(f"wheelchair-ros solve: error: {result.message}", file=sys.stderr)
        return 1
    return 0


def _progress(done: int, total: int) -> None:
    print(f"\rRelease 1 family: {done}/{total} lock times", end="\n" if done == total else "", file=sys.stderr)


def format_family(family) -> str:
    """The Release 1 family table and where the thesis's lock loss lies on it."""
    t = family.lock_time_for_loss(THESIS_LOCK_LOSS_J)
    where = (f"the thesis's {THESIS_LOCK_LOSS_J} J lock loss (section 9.2) occurs at a lock {t:.4f} s after release"
             if t is not None else f"no admissible member has the thesis's {THESIS_LOCK_LOSS_J} J lock loss")
    return "\n".join(["Release 1 family (lock time fixed, docs/modelling-choices.md#lock-rule)", family.table(), where])


def format_result(result) -> str:
    """Phases, pushrim impact (Table 9.1 layout) and the ledger as text."""
    import numpy as np

    lines = [f"converged: {result.success} ({result.message})", ""]
    for name, ph in result.phases.items():
        v0 = np.round(np.degrees(ph.v0), 3).tolist()
        lines.append(f"{name:<9} {ph.duration:6.3f} s  {ph.method:<46} iterations {ph.iterations:4d}  "
                     + (f"end error {ph.residual:.1e} rad  v0 (deg/s) {v0}" if ph.success else
                        f"FAILED ({ph.status.name.lower().replace('_', ' ')}): end error {ph.residual:.1e} rad, "
                        f"where the solver stopped: v0 (deg/s) {v0}"))
        if ph.rule:
            lines.append(f"          rule: {ph.rule}")
        if ph.rule.startswith("min_cost"):
            lines.append("          (one member of a family indexed by the lock time: see --lock-family)")
    imp = result.pushrim_impact
    lines += ["", "pushrim impact (deg/s)      upper arm    forearm      wheel",
              "  pre-impact            " + "".join(f"{v:11.3f}" for v in imp["pre_deg_s"]),
              "  post-impact           " + "".join(f"{v:11.3f}" for v in imp["post_deg_s"]),
              f"  energy loss {imp['energy_loss_J']:.4f} J"]
    r2 = result.phases.get("release2")
    if r2 is not None and not r2.success:
        lines.append("  (from where Release 2's solver stopped: Release 2 did not converge, so this is not a result)")
    lines.append("")
    if result.ledger is not None:
        lines.append(result.ledger.table())
    lines += [""] + [f"note: {n}" for n in result.notes]
    return "\n".join(lines)


def plot_stroke(result, path: str) -> None:
    """Horizon angles, angular velocities and system kinetic energy over the cycle (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tr = result.trajectory(600)
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    labels = ("upper arm", "forearm", "wheel (turned since contact)")
    for i in range(2):
        axes[0].plot(tr["t"], np.degrees(tr["theta"][:, i]), label=labels[i])
        axes[1].plot(tr["t"], np.degrees(tr["omega"][:, i]), label=labels[i])
    axes[1].plot(tr["t"], np.degrees(tr["omega"][:, 2]), label="wheel")
    axes[2].plot(tr["t"], tr["kinetic_energy"], color="k")
    axes[0].set_ylabel("horizon angle (deg)")
    axes[1].set_ylabel("angular velocity (deg/s)")
    axes[2].set_ylabel("kinetic energy (J)")
    axes[2].set_xlabel("time in cycle (s): Push, Release 1, Release 2")
    for ax in axes:
        for b in tr["boundaries"][:-1]:
            ax.axvline(b, ls="--", color="0.5", lw=0.8)
    axes[0].legend()
    axes[1].legend()
    led = result.ledger
    fig.suptitle(f"three-phase stroke: {led.muscle_energy:.3f} J muscle, {led.cost_per_metre:.3f} J/m")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_family(family, path: str) -> None:
    """Lock loss and muscle energy against lock time across the Release 1 family (Agg backend),
    with the rule's member and the thesis's lock loss marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = family.admissible
    t = [m.lock_time for m in ok]
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    axes[0].plot(t, [m.lock_loss for m in ok], "o-", ms=3, label="lock loss")
    axes[1].plot(t, [m.muscle_energy for m in ok], "o-", ms=3, color="C1", label="muscle energy")
    c = family.chosen
    if c.ledger is not None:
        for ax, y in zip(axes, (family.chosen_lock_loss, c.ledger.muscle_energy)):
            ax.plot([c.lock_time], [y], "k*", ms=12, label="chosen by the lock rule")
    axes[0].axhline(THESIS_LOCK_LOSS_J, ls="--", color="0.5", lw=0.8, label=f"thesis {THESIS_LOCK_LOSS_J} J")
    t_thesis = family.lock_time_for_loss(THESIS_LOCK_LOSS_J)
    if t_thesis is not None:
        for ax in axes:
            ax.axvline(t_thesis, ls=":", color="0.5", lw=0.8)
    axes[0].set_ylabel("elbow-lock loss (J)")
    axes[1].set_ylabel("stroke muscle energy (J)")
    axes[1].set_xlabel("lock time after release (s)")
    for ax in axes:
        ax.legend(fontsize=8)
    fig.suptitle("Release 1 family: one stroke per lock time")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
