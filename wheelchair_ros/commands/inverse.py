"""`wheelchair-ros inverse`: the N-phase "inverse" solution of a recorded cycle (thesis 9.3)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from wheelchair_ros.commands._options import finite, finite_nonnegative, whole
from wheelchair_ros.commands._progress import bar


def _times(text: str) -> list[float]:
    """``T0,T1,...``: finite boundary times."""
    return [finite(x) for x in text.split(",")]

NAME = "inverse"
HELP = "cost of a recorded stroke: solve N ballistic phases between its frames (thesis 9.3)"
DESCRIPTION = """\
Cut one recorded cycle (pushrim contact to the next contact) into N ballistic phases, solve each
phase between the recorded configurations and print the energy ledger of the velocity jumps at the
boundaries: the muscular energy cost of the performed stroke (thesis 9.3, Lagrangian inverse
method of 7.3).

TRAJECTORY is a CSV file with a header line t_s,upper_arm_deg,forearm_deg,wheel_deg (time from
contact; horizon angles; the wheel angle is the wheel segment's during Push and the free wheel's,
turning on, during recovery) and a comment line '# release_time_s: X' (end of Push), or give
--release-time.  The system, hub, pushrim radius and elbow limit come from --params.

Example (the thesis's 20 phases: 2 in Push, 18 in recovery):
  wheelchair-ros inverse cycle.csv --phases 20 --params config/piston_cycle_1.yaml
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trajectory", metavar="TRAJECTORY", help="recorded cycle, CSV (see above)")
    split = parser.add_mutually_exclusive_group(required=True)
    split.add_argument("--phases", type=whole(2), default=None,
                        help="number of phases, split equally within Push and within recovery")
    parser.add_argument("--push-phases", type=whole(1), default=None,
                        help="how many of them lie in Push (default 2 when --phases >= 4, else 1)")
    split.add_argument("--boundaries", type=_times, default=None, metavar="T0,T1,...",
                        help="explicit phase boundary times in s (from 0 to the cycle end, including "
                             "the release time) instead of --phases")
    parser.add_argument("--release-time", type=finite_nonnegative, default=None,
                        help="end of Push in s (overrides the file's '# release_time_s' line)")
    parser.add_argument("--params", default="piston_cycle_1.yaml", metavar="FILE",
                        help="stroke parameter file for the system, hub, pushrim radius, elbow limit "
                             "and lock rule (default: %(default)s)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override one parameter of --params (repeatable)")
    parser.add_argument("--no-elbow-limit", action="store_true",
                        help="solve every recovery phase as a free arm, without the elbow lock "
                             "(as the thesis's 9.3 solution)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def run(args: argparse.Namespace) -> int:
    from wheelchair_ros.commands.solve import json_failures

    return json_failures(_run, args) if args.json else _run(args)


def _run(args: argparse.Namespace) -> int:
    from wheelchair_ros.commands.solve import parse_overrides
    from wheelchair_ros.model.inverse import SampledTrajectory, phase_boundaries, solve_inverse
    from wheelchair_ros.model.stroke import load_stroke_parameters

    _no_wheel_angle(Path(args.trajectory))
    params = load_stroke_parameters(args.params, parse_overrides(args.set))
    traj = SampledTrajectory.from_csv(args.trajectory, args.release_time)
    bounds = args.boundaries or phase_boundaries(traj, args.phases, args.push_phases)
    print(f"solving {len(bounds) - 1} phases ...", file=sys.stderr)
    with bar(len(bounds) - 1, "inverse", unit="phase", quiet=args.json, mininterval=0) as phases:   # tens: draw each
        result = solve_inverse(traj, bounds, params, use_elbow_limit=not args.no_elbow_limit,
                               progress=lambda done, total: phases.update(done - phases.n))
    if args.json:
        from wheelchair_ros.report.inputs import recorded_inputs

        inputs = recorded_inputs(args, ("trajectory", "release_time", "params", "set", "no_elbow_limit"))
        print(json.dumps({**result.as_dict(), "inputs": inputs}, indent=2))     # for `report` to solve it again
    else:
        for k, (kind, ph) in enumerate(zip(result.kinds, result.phases)):
            print(f"phase {k + 1:2d} {kind:<7} {ph.duration:6.4f} s  {ph.method:<40} end error {ph.residual:.1e} rad"
                  + (f"  {ph.message}" if not ph.success else ""))
        if result.ledger is not None:
            print()
            print(result.ledger.table())
    if not result.success:
        print(f"wheelchair-ros inverse: error: {result.message}", file=sys.stderr)
        return 1
    return 0


def _no_wheel_angle(trajectory: Path) -> None:
    """A trajectory that does not exist in (or as) an analysis whose report.yaml says it has no wheel
    angle: ``analyze`` wrote no inverse/ trajectories there, and the error says why (rather than
    "No such file")."""
    from wheelchair_ros.analysis.availability import WHEEL
    from wheelchair_ros.model.clinical import StrokeParameterError
    from wheelchair_ros.yamlsafe import YamlError, read_yaml

    if trajectory.is_file():
        return
    for folder in (trajectory, trajectory.parent, trajectory.parent.parent):
        report = folder / "report.yaml"
        if not report.is_file():
            continue
        try:
            data = read_yaml(report)
        except YamlError:
            return
        why = ((data or {}).get("not_computed") or {}).get(WHEEL) if isinstance(data, dict) else None
        if why:
            from wheelchair_ros.analysis.report.tables import INVERSE_NEEDS_WHEEL

            raise StrokeParameterError("trajectory", str(trajectory),
                                       f"{'a folder, not a trajectory CSV' if trajectory.is_dir() else 'no such file'}"
                                       f": the analysis in {folder} has no wheel angle ({report}: {why}), "
                                       f"so analyze wrote no inverse/ trajectories; {INVERSE_NEEDS_WHEEL}, which "
                                       f"this session lacks")
        return
