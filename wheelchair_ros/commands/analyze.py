"""`wheelchair-ros analyze TRIAL`: the offline marker analysis of thesis chapters 3-5."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from wheelchair_ros.analysis.clinical import (DEFAULT_WHEEL_SPEED, WHEEL_SPEED_DEFINITIONS, WHEEL_SPEED_MEANING,
                                              ClinicalParameters)
from wheelchair_ros.analysis.athlete import DEFAULT_ATHLETE, DEFAULT_TABLE, MASS_TABLES, SEXES
from wheelchair_ros.commands._options import finite_positive, whole
from wheelchair_ros.commands._progress import Stages

NAME = "analyze"
HELP = "analyse a marker trial (C3D/TRC/CSV): angles, energies, cycles, clinical parameters"
DESCRIPTION = """Reads a trial, fills short gaps, chooses the filter cutoff, filters, projects into the
sagittal plane and writes to --out: angles.csv (rad, rad/s and _deg, _deg_s copies), energies.csv (J),
cycles.csv/.yaml (the ten clinical parameters of thesis 9.1 per cycle), report.yaml (gaps and fills,
filter cutoffs, push detection with the rejected push candidates, messages), the stroke solver's
inputs (stroke_parameters.yaml, inverse/cycle_NNN.csv), the subject's athlete.yaml (named by
stroke_parameters.yaml's system) and plots (angles.png, energies.png, cutoff.png, pushes.png). Prints the
median clinical parameters; progress and notes go to stderr.

The subject's athlete (wheelchair_ros.analysis.athlete): segment lengths are the trial's median
distances between the joint centres (shoulder = TUB, elbow = mean of LEP and MEP, wrist = mean of RAD
and ULN); masses and centres of mass come from --body-mass through --mass-table (default: thesis Table
4.1), else from the athlete file; the pushrim radius is the fitted grip radius or the push distance;
what markers cannot give (radii, wheel, chair, deceleration) comes from --athlete, --chair or --set.
report.yaml's athlete section says of each value whether it was measured, given, or assumed (the
default athlete file, athlete_piston: the thesis's athlete).

Parameter 1, the wheel speed at the start of Release 1, has two definitions (--wheel-speed):
  eq31        the cycle's mean speed plus the free wheel's constant deceleration (Eq. 3.1) over half
              a cycle, as the thesis does (9.1: 1226.7 deg/s over 0.483 s -> 1244.1 deg/s on its
              roller, 72.19 deg/s^2); the default, also of the kinematics node's cycles topic. The
              deceleration comes from --set free_wheel_deceleration_deg_s2=X, else the trial (a CSV's
              '# free_wheel_deceleration_deg_s2: X' line), else the --athlete file's
              wheel.free_wheel_deceleration_deg_s2; without one eq31 is unavailable
  at_release  the speed measured at pushrim release"""


def _cutoff(text: str) -> str | float:
    if text in ("residual", "spectrum"):
        return text
    try:
        return finite_positive(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither a positive number (Hz) nor 'residual' or "
                                         "'spectrum'") from None


def _body_mass(text: str) -> float:
    try:
        return finite_positive(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text!r}: the subject's body mass must be a positive number of kilograms "
                                         f"(e.g. --body-mass 70)") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trial", help="trial file (.c3d, .trc or .csv)")
    parser.add_argument("--markers", help="marker-set YAML (default config/markers_thesis.yaml)")
    parser.add_argument("--out", default="out/analysis", help="output directory (default out/analysis)")
    parser.add_argument("--cutoff", default="residual", type=_cutoff,
                        help="filter cutoff in Hz, or 'residual' (Winter) or 'spectrum' (default residual)")
    parser.add_argument("--max-gap", type=whole(0), default=12, help="longest gap filled, frames (default 12)")
    parser.add_argument("--push-distance", type=finite_positive, default=None,
                        help="wrist-hub distance on the pushrim, m (default: estimated from the trial)")
    parser.add_argument("--min-push-frames", type=whole(2), default=None,
                        help="frames a push spans at least, the hand turning about the hub in the wheel's rolling "
                             "sense (>= 2; default 3, or with --causal the params file's)")
    parser.add_argument("--calibration", metavar="FILE",
                        help="a CAST calibration (`wheelchair-ros calibrate`): its probed landmarks (e.g. acromion_R) "
                             "are tracked with their clusters and become marker labels the marker set's roles can name")
    parser.add_argument("--push-tolerance", type=finite_positive, default=None, metavar="M",
                        help="how far above the push distance the tracked point still counts as on the pushrim, m "
                             "(default 0.006 for the wrist centre; a hand cluster's centre, which rolls on the rim, "
                             "needs about 0.025)")
    parser.add_argument("--expected-rate", type=finite_positive, default=None,
                        help="fail if the trial's frame rate differs from this (Hz)")
    parser.add_argument("--athlete", default=None,
                        help="athlete and chair parameters: a config/ name or a YAML path with upper_arm and forearm "
                             "(mass, length, com, frustum radii) and a wheel; given, its segment lengths win over the "
                             "measured ones (default: the measured lengths, the rest from athlete_piston, the thesis's "
                             "athlete, Tables 4.2-4.3, reported as assumed). analyze writes the subject's athlete.yaml "
                             "to --out and names it in stroke_parameters.yaml")
    parser.add_argument("--body-mass", type=_body_mass, default=None, metavar="KG",
                        help="the subject's body mass: segment masses and centres of mass through --mass-table "
                             "(default: the athlete file's masses)")
    parser.add_argument("--mass-table", choices=tuple(MASS_TABLES), default=DEFAULT_TABLE,
                        help="segment fractions for --body-mass: thesis (Table 4.1, Dempster 1955; the hand kept "
                             "apart) or de_leva_1996 (needs --sex) (default %(default)s)")
    parser.add_argument("--sex", choices=SEXES, default=None, help="with --mass-table de_leva_1996")
    parser.add_argument("--chair", metavar="FILE",
                        help="chair values markers cannot give (wheel mass and radius, chair_mass, "
                             "free_wheel_deceleration_deg_s2) from this YAML's wheel: section, the athlete file's "
                             "layout (default: the athlete file's wheel)")
    parser.add_argument("--wheel-speed", choices=WHEEL_SPEED_DEFINITIONS, default=None,
                        help=f"definition of the wheel speed at Release 1 start (see above; default "
                             f"{DEFAULT_WHEEL_SPEED}, or with --causal the params file's)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override a value of the athlete/chair file: free_wheel_deceleration_deg_s2=X (deg/s^2, "
                             "Eq. 3.1; see above), wheel.mass=KG, wheel.radius=M, wheel.chair_mass=KG")
    parser.add_argument("--plots", choices=("all", "evidence", "none"), default="all",
                        help="which PNG plots to write: all (default); evidence: only cutoff.png and pushes.png, "
                             "the filter's and the push detection's evidence (what `report` shows of them); none")
    parser.add_argument("--no-plots", dest="plots", action="store_const", const="none",
                        help="skip the PNG plots (= --plots none)")
    parser.add_argument("--causal", action="store_true",
                        help="run the live chain's causal twin instead (hold/bridge gaps, causal filter, the "
                             "nodes' settings from --params-file) and write what each topic would carry, one CSV "
                             "per topic: compare a replay with it")
    parser.add_argument("--params-file", metavar="FILE",
                        help="with --causal: the pipeline parameters the nodes read (default config/pipeline.yaml)")


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from wheelchair_ros.analysis import athlete, io, markerset, pipeline
    from wheelchair_ros.analysis.report.tables import median_clinical_parameters, solver_input_notes, write_tables
    from wheelchair_ros.errors import OptionError

    if args.causal:
        return _run_causal(args)
    args.wheel_speed = args.wheel_speed or DEFAULT_WHEEL_SPEED
    if args.params_file:
        raise OptionError("--params-file", args.params_file, "goes with --causal")
    ms = markerset.load_marker_set(args.markers)
    spec = athlete_spec(args)
    params = athlete.build(spec).params
    plots = args.plots != "none"
    stages = Stages(3 + plots, "analyze")      # read, analyse, tables, plots
    try:
        stages.start(f"reading {args.trial}")
        trial = io.read_trial(args.trial, up_axis=ms.up_axis, expected_rate=args.expected_rate, isolate=True)
        for note in trial.notes:
            stages.say(f"note: {args.trial}: {note}")
        _deceleration_note(trial, params, args.wheel_speed, stages.say)
        pushes = {k: v for k, v in (("min_push_frames", args.min_push_frames), ("tolerance", args.push_tolerance))
                  if v is not None}
        stages.start(f"analysing {trial.n_frames} frames of {trial.n_markers} markers at {trial.rate:g} Hz")
        options = pipeline.AnalysisOptions(cutoff=args.cutoff, max_gap=args.max_gap, push_distance=args.push_distance,
                                           params=params, **pushes)
        calibration = _calibration(args)
        result = pipeline.analyze(trial, ms, options, calibration=calibration)
        subject = athlete.subject_athlete(result, ms, spec, push_distance_given=args.push_distance is not None)
        if (subject.params.upper_arm, subject.params.forearm) != (params.upper_arm, params.forearm):
            stages.say("energies with the subject's measured segments")
            result = pipeline.with_body_parameters(result, ms, replace(options, params=subject.params))
        out = Path(args.out)
        stages.start(f"writing tables{' and plots' if plots else ''} to {out}")
        system = str(subject.write(out).resolve())
        paths = write_tables(result, out, system=system, wheel_speed=args.wheel_speed,
                             files=used_files(trial, ms, spec.athlete, chair=spec.chair, calibration=calibration))
        athlete.append_report(paths["report"], subject)
        paths["athlete"] = out / "athlete.yaml"
        if plots:
            from wheelchair_ros.analysis.report.plots import write_plots
            stages.bar.update(1)                 # the tables are written; the plots are the last stage
            paths.update(write_plots(result, out, evidence_only=args.plots == "evidence"))
    finally:
        stages.close()
    for m in [*result.messages, *solver_input_notes(result)]:
        print(f"note: {m}", file=sys.stderr)
    print(f"note: {subject.note()}", file=sys.stderr)
    for m in subject.notes:
        print(f"note: athlete: {m}", file=sys.stderr)
    mean = (f" (mean cycle time {sum(c.cycle_time for c in result.cycles) / len(result.cycles):.3f} s)"
            if result.cycles else "")
    print(f"{len(result.pushes.contacts)} pushes, {len(result.cycles)} cycles{mean}; wrote {len(paths)} files to {out}")
    if result.cycles:
        print(_summary(median_clinical_parameters(result, wheel_speed=args.wheel_speed)))
    if "elbow" in result.joint3d:
        print(_joint_ranges(result.joint3d["elbow"]))
    return 0


def _joint_ranges(elbow) -> str:
    """The 3D elbow's flexion and axial rotation (pronation-supination) ranges, 5-95 % of the trial."""
    import numpy as np

    def span(v) -> str:
        v = np.degrees(v[np.isfinite(v)])
        return f"{np.percentile(v, 5):.1f} to {np.percentile(v, 95):.1f} deg" if v.size else "unavailable"

    return (f"3D elbow (Grood-Suntay, upper arm -> forearm), 5-95 % of the trial: flexion {span(elbow.flexion)}, "
            f"pronation-supination (axial rotation) {span(elbow.rotation)}")


def athlete_spec(args: argparse.Namespace):
    """What the options say about the athlete (:class:`~wheelchair_ros.analysis.athlete.AthleteSpec`):
    --athlete, --chair, --body-mass through --mass-table (and --sex), and --set's chair values."""
    from wheelchair_ros.analysis.athlete import SET_KEYS, AthleteSpec, BodyMass
    from wheelchair_ros.analysis.deceleration import KEY, FreeWheelDeceleration
    from wheelchair_ros.analysis.errors import AnalysisError
    from wheelchair_ros.commands.solve import parse_overrides
    from wheelchair_ros.errors import OptionError

    overrides = parse_overrides(args.set)
    unknown = sorted(set(overrides) - {KEY, *SET_KEYS})
    if unknown:
        raise OptionError("--set", unknown[0], f"not a value analyze takes; known: {KEY}, {', '.join(SET_KEYS)}")
    wheel = {}
    for key, unit in SET_KEYS.items():
        if key in overrides:
            try:
                wheel[key] = finite_positive(overrides[key])
            except argparse.ArgumentTypeError:
                raise OptionError("--set", f"{key}={overrides[key]}", f"must be a positive number ({unit})") from None
    table = getattr(args, "mass_table", DEFAULT_TABLE)
    sex = getattr(args, "sex", None)
    body_mass = getattr(args, "body_mass", None)
    if body_mass is None and (sex is not None or table != DEFAULT_TABLE):
        raise OptionError("--mass-table" if table != DEFAULT_TABLE else "--sex", table if sex is None else sex,
                          "goes with --body-mass KG (the table's fractions are of the body mass)")
    if body_mass is not None:
        if MASS_TABLES[table].needs_sex and sex is None:
            raise OptionError("--mass-table", table, "needs the sex: add --sex female or --sex male")
        if not MASS_TABLES[table].needs_sex and sex is not None:
            raise OptionError("--sex", sex, f"--mass-table {table} does not distinguish the sexes; leave out --sex")
        try:
            body_mass = BodyMass(body_mass, table, sex)
        except AnalysisError as exc:
            raise OptionError("--body-mass", body_mass, str(exc)) from None
    decel = (FreeWheelDeceleration.from_text(overrides[KEY], source=f"--set {KEY}", origin="option")
             if KEY in overrides else None)
    return AthleteSpec(athlete=args.athlete or DEFAULT_ATHLETE, given=args.athlete is not None,
                       chair=getattr(args, "chair", None), body_mass=body_mass, wheel=wheel, deceleration=decel)


def athlete_parameters(args: argparse.Namespace):
    """The energies' :class:`BodyParameters` before the trial is measured: the athlete file with
    --chair, --set and --body-mass in force (:func:`athlete_spec`)."""
    from wheelchair_ros.analysis import athlete

    return athlete.build(athlete_spec(args)).params


def _deceleration_note(trial, params, wheel_speed: str | None, say=lambda line: print(line, file=sys.stderr)) -> None:
    """One stderr note (through ``say``): where parameter 1's Eq. 3.1 deceleration comes from, or that it is unavailable."""
    from wheelchair_ros.analysis import deceleration

    if (wheel_speed or DEFAULT_WHEEL_SPEED) == "eq31":
        found = deceleration.resolve(trial, params.free_wheel_deceleration)
        say(f"note: parameter 1: {found.note if found else deceleration.UNAVAILABLE}")


def _calibration(args: argparse.Namespace):
    """The --calibration file's calibration, or None."""
    from wheelchair_ros.analysis.cast import read_calibration

    return read_calibration(args.calibration) if args.calibration else None


def used_files(trial, markers, athlete: str, params_file: str | None = None, *, chair: str | None = None,
               calibration=None) -> dict[str, str]:
    """What -> path of every file a result was made from (report.yaml, files.yaml)."""
    from wheelchair_ros.model.config import config_path

    files = {"trial": str(trial.source), "marker_set": markers.source, "athlete": str(config_path(athlete))}
    if chair:
        files["chair"] = str(config_path(chair))
    if calibration is not None:
        files["calibration"] = str(calibration.source)
    if params_file:
        files["params_file"] = str(params_file)
    return files


def _run_causal(args: argparse.Namespace) -> int:
    """The causal twin (``--causal``): the nodes' settings, per-topic files."""
    from wheelchair_ros.analysis import io, markerset, streaming
    from wheelchair_ros.analysis.clinical import clinical_parameters
    from wheelchair_ros.analysis.report.causal import write_causal
    from wheelchair_ros.launch import default_params_file

    ms = markerset.load_marker_set(args.markers)
    params_file = args.params_file or default_params_file()
    overrides = {"params": athlete_parameters(args)}
    if args.wheel_speed:
        overrides["wheel_speed"] = args.wheel_speed
    if args.push_distance is not None:
        overrides["push_distance"] = args.push_distance
    if args.min_push_frames is not None:
        overrides["min_push_frames"] = args.min_push_frames
    if args.push_tolerance is not None:
        overrides["tolerance"] = args.push_tolerance
    options = (streaming.StreamOptions.from_params_file(params_file, **overrides) if params_file
               else streaming.StreamOptions(**overrides))
    stages = Stages(3, "analyze --causal")        # read, the causal twin, the per-topic files
    try:
        stages.start(f"reading {args.trial}")
        trial = io.read_trial(args.trial, up_axis=ms.up_axis, expected_rate=args.expected_rate, isolate=True)
        for note in trial.notes:
            stages.say(f"note: {args.trial}: {note}")
        _deceleration_note(trial, options.params, options.wheel_speed, stages.say)
        stages.start(f"causal twin of the live chain on {trial.n_frames} frames at {trial.rate:g} Hz "
                     f"(parameters: {params_file or 'defaults'})")
        calibration = _calibration(args)
        result = streaming.analyze_causal(trial, ms, options, calibration=calibration)
        stages.start(f"writing the per-topic files to {args.out}")
        paths = write_causal(result, Path(args.out), files=used_files(trial, ms, args.athlete or DEFAULT_ATHLETE,
                                                                      params_file, chair=args.chair,
                                                                      calibration=calibration))
    finally:
        stages.close()
    for m in result.messages:
        print(f"note: {m}", file=sys.stderr)
    print(f"{len(result.events)} events, {len(result.cycles)} cycles; wrote {len(paths)} files to {args.out}")
    if result.cycles:
        import numpy as np

        from wheelchair_ros.analysis.clinical import FIELDS, ClinicalParameters
        each = [clinical_parameters(c, wheel_speed=options.wheel_speed) for c in result.cycles]
        median = ClinicalParameters.from_si({f: float(np.nanmedian([getattr(c, f) for c in each])) for f in FIELDS},
                                            wheel_speed_definition=options.wheel_speed)
        print(_summary(median))
    return 0


def _summary(c: ClinicalParameters) -> str:
    """The ten clinical parameters (thesis 9.1) in one readable block, headed by the wheel-speed definition."""
    p = c.as_dict()
    rows = (("1  wheel speed at Release 1 start", p["wheel_speed_deg_s"], "deg/s"),
            ("2  hub-shoulder distance D", p["hub_distance"], "m"),
            ("3  hub-shoulder angle", p["hub_angle_deg"], "deg"),
            ("4  cycle time", p["cycle_time"], "s"),
            ("5  recovery time", p["recovery_time"], "s"),
            ("6  wheel contact angle", p["wheel_contact_angle_deg"], "deg"),
            ("7  wheel release angle", p["wheel_release_angle_deg"], "deg"),
            ("8  elbow limit in Release 1", p["elbow_limit_deg"], "deg"),
            ("9  upper-arm angle at Release 1 end", p["upper_arm_end_angle_deg"], "deg"),
            ("10 Release 1 time", p["release1_time"], "s"))
    head = (f"clinical parameters (median over cycles; wheel speed {c.wheel_speed_definition}: "
            f"{WHEEL_SPEED_MEANING[c.wheel_speed_definition]}):")
    shown = lambda v, unit: f"{v:9.3f} {unit}" if math.isfinite(v) else "unavailable (see the notes)"  # noqa: E731
    return head + "\n" + "\n".join(f"  {name:44s} {shown(value, unit)}" for name, value, unit in rows)
