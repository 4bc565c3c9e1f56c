"""The live chain: its options, its composition frame by frame, and its causal offline twin.

The chain's stages, in order: input normalisation (:mod:`normalise`), gaps (:mod:`gaps`), filter
(:mod:`filters`), plane and projection (:mod:`projection`), angles and rates, energies, events and
cycles (:mod:`kinematics`), clinical parameters (:mod:`clinical`). The ROS nodes run the same
streaming stages, split in two (filter_projection: normalisation to projection; kinematics: the
rest), and :class:`StreamingAnalyzer` runs them in one process.

Where the live chain differs from the zero-lag offline analysis (:func:`pipeline.analyze`), the
difference is by design, and :func:`analyze_causal` reproduces the live one over whole arrays:

* gaps: the stream holds or bridges (it cannot see the end of a gap); offline fills by spline;
* filter: causal order 2, lagging sqrt(2)/(2 pi f_c); offline zero-lag (forward and backward);
* the cutoff and the push distance: offline may estimate them from the whole trial; live they come
  from configuration (the same pipeline parameters file the nodes read: :meth:`StreamOptions.from_params_file`);
* unwrapping restarts after a missing sample; offline it continues across the gap;
* the wheel angle turns about the sagittal normal; offline about the wheel's fitted axle (camber);
* a cycle longer than ``cycles.STREAM_CYCLE_LIMIT`` (4 s) is dropped live (the stream buffers one
  cycle); offline keeps it.
* the sign convention (:mod:`signs`) is judged every ``signs.DECISION_TIME`` of stream live and in
  the twin, on the whole trial offline; a trial that breaks it stops the twin and the offline chain
  with the error, while the kinematics node reports it once and keeps running.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from wheelchair_ros.analysis import deceleration, signs
from wheelchair_ros.analysis import energies as en
from wheelchair_ros.analysis.availability import Availability, availability, availability_messages, definitions_used
from wheelchair_ros.analysis.clinical import DEFAULT_WHEEL_SPEED, WHEEL_SPEED_DEFINITIONS
from wheelchair_ros.analysis.cycles import (DEFAULT_MIN_PUSH_FRAMES, DEFAULT_TOLERANCE, STREAM_CYCLE_LIMIT,
                                            CycleParameters, PushDetection, check_min_push_frames, cycle_parameters,
                                            detect_pushes, hand_angle)
from wheelchair_ros.analysis.derivatives import OFFLINE_TWINS, STREAMING_DIFFERENCES
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.filters import filter_causal
from wheelchair_ros.analysis.gaps import DEFAULT_MAX_GAP, fill_gaps_causal
from wheelchair_ros.analysis.jumps import JumpOptions, JumpReport, find_jumps
from wheelchair_ros.analysis.kinematics import (KINEMATIC_ROLES, KinematicsFrame, KinematicsStream, PlanarKinematics,
                                                frame_energies, joint_points)
from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis.markerset import MarkerSet, resolve
from wheelchair_ros.analysis.normalise import FrameNormaliser, check_live_definitions, check_rate
from wheelchair_ros.analysis.pipeline import cycles_summary
from wheelchair_ros.analysis.projection import Projected, ProjectionStream, gap_segments, height, project
from wheelchair_ros.analysis.sagittal import SagittalPlane
from wheelchair_ros.analysis.trial import Trial
from wheelchair_ros.analysis.virtual import with_virtual
from wheelchair_ros.results import Result, Status

GAP_MODES = ("flag", "hold", "bridge")


@dataclass(frozen=True, kw_only=True)
class StreamOptions:
    """Settings of the live chain (the nodes' parameters in ``config/pipeline.yaml``).

    ``rate`` (Hz) is only a check: 0 takes the source's; another value must agree with it within
    0.1 %. ``push_distance`` (m) is the wrist-hub distance on the pushrim (the stream cannot
    estimate it); ``min_push_frames`` the frames a push spans at least (:mod:`cycles`);
    ``wheel_speed`` the definition of clinical parameter 1 (:mod:`clinical`); ``params`` the athlete
    and chair (the kinematics node's ``athlete`` file), with the free-wheel deceleration of
    parameter 1's Eq. 3.1 form when that file states it.
    """

    rate: float = 0.0
    cutoff: float = 10.0
    gap_mode: str = "hold"
    max_gap: int = DEFAULT_MAX_GAP
    push_distance: float = 0.186
    tolerance: float = DEFAULT_TOLERANCE
    min_push_frames: int = DEFAULT_MIN_PUSH_FRAMES
    rate_estimate: str = "central"
    wheel_speed: str = DEFAULT_WHEEL_SPEED
    params: en.BodyParameters = field(default_factory=en.BodyParameters)
    jumps: JumpOptions = JumpOptions()

    def __post_init__(self) -> None:
        for name, value, choices in (("gap_mode", self.gap_mode, GAP_MODES),
                                     ("rate_estimate", self.rate_estimate, tuple(STREAMING_DIFFERENCES)),
                                     ("wheel_speed", self.wheel_speed, WHEEL_SPEED_DEFINITIONS)):
            if value not in choices:
                raise AnalysisError(f"{name} {value!r}: choose one of {', '.join(choices)}")
        for name in ("cutoff", "push_distance"):
            if not getattr(self, name) > 0:
                raise AnalysisError(f"{name} must be positive, got {getattr(self, name)!r}")
        check_min_push_frames(self.min_push_frames)

    @classmethod
    def from_params_file(cls, path: str | Path, **overrides) -> StreamOptions:
        """The options the nodes take from a ROS parameters file (``/**/filter_projection`` and
        ``/**/kinematics`` sections); ``overrides`` win."""
        from wheelchair_ros.errors import WheelchairError
        from wheelchair_ros.yamlsafe import YamlError, read_yaml

        try:
            doc = read_yaml(path) or {}
        except YamlError as exc:
            raise AnalysisError(f"parameters file {exc}") from None
        if not isinstance(doc, dict):
            raise AnalysisError(f"parameters file {path}: top level must be a mapping, got {type(doc).__name__}")

        def section(node: str) -> dict:
            for key in (f"/**/{node}", node, f"/wheelchair/{node}"):
                if isinstance(doc.get(key), dict):
                    params = doc[key].get("ros__parameters") or {}
                    if not isinstance(params, dict):
                        raise AnalysisError(f"parameters file {path}: {key}.ros__parameters must be a mapping")
                    return params
            return {}

        def number(kind, params: dict, name: str, default):
            value = params.get(name, default)
            try:
                return kind(value)
            except (TypeError, ValueError, OverflowError):
                raise AnalysisError(f"parameters file {path}: {name} = {value!r}: must be a number") from None

        fp, km = section("filter_projection"), section("kinematics")
        values = {"rate": number(float, fp, "rate", km.get("rate", 0.0)), "cutoff": number(float, fp, "cutoff", 10.0),
                  "gap_mode": str(fp.get("gap_mode", "hold")), "max_gap": number(int, fp, "max_gap", DEFAULT_MAX_GAP),
                  "push_distance": number(float, km, "push_distance", 0.186),
                  "tolerance": number(float, km, "tolerance", DEFAULT_TOLERANCE),
                  "min_push_frames": number(int, km, "min_push_frames", DEFAULT_MIN_PUSH_FRAMES),
                  "rate_estimate": str(km.get("rate_estimate", "central")),
                  "wheel_speed": str(km.get("wheel_speed", DEFAULT_WHEEL_SPEED))}
        if km.get("athlete"):          # the athlete/chair file: energies and the Eq. 3.1 deceleration
            try:
                values["params"] = en.BodyParameters.from_config(str(km["athlete"]))
            except WheelchairError as exc:
                raise AnalysisError(f"parameters file {path}: athlete = {km['athlete']!r}: {exc}") from None
        values.update(overrides)
        return cls(**values)


class StreamFrame(NamedTuple):
    """One :meth:`StreamingAnalyzer.step`: the projection of this frame and the kinematics stage's
    output (rates and energies one frame late with central differences)."""

    frame: int
    projected: Projected
    kinematics: KinematicsFrame


class StreamingAnalyzer:
    """The live chain in one process: normalisation, projection and kinematics stages, per frame."""

    def __init__(self, labels: tuple[str, ...], markers: MarkerSet, *, rate: float,
                 options: StreamOptions = StreamOptions(), fast: bool = True, calibration=None) -> None:
        self.rate = check_rate(options.rate, rate, "the trial's")
        self.normaliser = FrameNormaliser(tuple(labels), markers, calibration=calibration)
        roles = self.normaliser.roles
        self.projection = ProjectionStream(markers, roles, len(self.normaliser.labels), rate=self.rate,
                                           cutoff=options.cutoff, max_gap=options.max_gap, gap_mode=options.gap_mode,
                                           fast=fast, jumps=options.jumps, labels=self.normaliser.labels)
        self.kinematics = KinematicsStream(markers, roles, rate=self.rate, push_distance=options.push_distance,
                                           tolerance=options.tolerance, params=options.params,
                                           rate_estimate=options.rate_estimate, fast=fast,
                                           min_push_frames=options.min_push_frames)
        self.frame = -1

    def step(self, positions: np.ndarray, valid: np.ndarray) -> StreamFrame:
        """One frame of positions (as recorded, in ``labels`` order) and their validity."""
        self.frame += 1
        pos, ok, _ = self.normaliser.step(self.normaliser.map.labels, positions, valid)
        p = self.projection.step(pos, ok)
        return StreamFrame(self.frame, p, self.kinematics.step(p.xy, p.valid, p.out_of_plane, p.plane))


@dataclass(frozen=True)
class CausalResult(Result):
    """The causal twin's output over a trial: what each live topic carries, frame by frame. Like
    :class:`pipeline.AnalysisResult` it has no failure mode (bad input raises): ``success`` is True
    and ``message`` counts the cycles and names the first of ``messages``."""

    trial: Trial
    options: StreamOptions
    filtered: np.ndarray          # (n, m, 3) markers/filtered
    valid: np.ndarray             # (n, m) finite in-plane coordinates
    plane: SagittalPlane          # per frame
    xy: np.ndarray                # (n, m, 2) sagittal
    out_of_plane: np.ndarray      # (n, m)
    kinematics: PlanarKinematics  # angles, rates (n, 7), energies (n, 3, 3)
    pushes: PushDetection
    events: tuple[tuple[str, int], ...]
    cycles: tuple[CycleParameters, ...]
    success: bool
    status: Status
    message: str
    messages: tuple[str, ...] = ()
    jumps: JumpReport | None = None   # marker jumps and label swaps cut out
    availability: Availability | None = None     # what was computed, with which definition, and what not
    definitions: dict[str, str] = field(default_factory=dict)   # plane, hub, wheel -> their definition


def analyze_causal(trial: Trial, markers: MarkerSet, options: StreamOptions = StreamOptions(), *,
                   calibration=None) -> CausalResult:
    """The live chain's twin over whole arrays (see module docstring): what the nodes publish for
    this trial with these options (and ``calibration``'s landmarks, :mod:`cast`). ``trial`` is
    z-up (as :func:`io.read_trial` gives it)."""
    rate = check_rate(options.rate, trial.rate, "the trial's")
    check_live_definitions(markers)
    trial, _ = with_virtual(trial, markers, calibration=calibration)
    roles = resolve(markers, trial)
    jumps = find_jumps(trial, options=options.jumps)
    x, ok, _ = fill_gaps_causal(trial.positions, trial.valid & ~jumps.cut, mode=options.gap_mode,
                                max_gap=options.max_gap, segments=gap_segments(markers, roles), no_fill=jumps.no_fill)
    y = filter_causal(x, rate, options.cutoff, valid=ok)
    plane, xy, oop = project(y, markers, roles)
    valid = ok & np.isfinite(xy).all(axis=-1)
    xy = np.where(valid[..., None], xy, np.nan)
    names = [markers.role(r) for r in KINEMATIC_ROLES]
    rows = [roles.index[r] if roles.has(r) else None for r in names]
    xy8 = np.stack([xy[:, i] if i is not None else np.full((trial.n_frames, 2), np.nan) for i in rows], axis=1)
    tub, hub = rows[0], rows[5]
    heights = [height(plane, xy[:, i], oop[:, i]) if i is not None else np.full(trial.n_frames, np.nan)
               for i in (tub, hub)]                                       # what the sagittal topic carries
    sh, el, wr, hb, l5, rim = joint_points(xy8)
    ang = a2.planar_angles(sh, el, wr, hb, l5, rim)
    for k in a2.CONTINUOUS:
        j = a2.ANGLE_KEYS.index(k)
        ang[:, j] = a2.unwrap(ang[:, j], across_gaps=False)
    rates = OFFLINE_TWINS[options.rate_estimate](ang, 1.0 / rate)
    if options.rate_estimate == "central":       # the stream has no centred rate at either end
        rates[[0, -1]] = np.nan
    energies = frame_energies(ang, rates, heights[0], heights[1], options.params)
    if rows[7] is None:           # no wheel measurement: no wheel energy (the node publishes the arm's only)
        energies[:, 2] = np.nan
    kin = PlanarKinematics({"shoulder": sh, "elbow": el, "wrist": wr, "hub": hb, "l5": l5}, ang, rates, energies)
    hand = roles.index.get(markers.role("MET1"))
    on_rim = wr if markers.rim_point == "wrist" else (xy[:, hand] if hand is not None else np.full_like(wr, np.nan))
    d = np.hypot(*(on_rim - hb).T)
    pushes = detect_pushes(d, phi=hand_angle(on_rim, hb), push_distance=options.push_distance,
                           tolerance=options.tolerance, min_push_frames=options.min_push_frames)
    wheel = rates[:, a2.ANGLE_KEYS.index("wheel_angle")] if rows[7] is not None else None
    lag = STREAMING_DIFFERENCES[options.rate_estimate].lag
    seen = np.full(trial.n_frames, np.nan)       # the wheel speed the stream has at each frame
    if wheel is not None:
        seen[lag:] = wheel[:trial.n_frames - lag]
    problem = signs.stream_problem(markers, rate, seen, plane.origin + hb[:, :1] * plane.e_x + hb[:, 1:] * plane.e_y,
                                   plane.e_x)
    if problem:
        raise signs.RollingSenseError(problem)
    nexts = list(pushes.contacts[1:]) + ([] if pushes.open_contact is None else [pushes.open_contact])
    longest = int(STREAM_CYCLE_LIMIT * rate)
    spans = list(zip(pushes.contacts, pushes.releases, nexts))
    decel = deceleration.resolve(trial, options.params.free_wheel_deceleration)
    cycles = [cycle_parameters(c, r, n, rate=rate, shoulder=sh, wrist=wr, hub=hb, theta_up=ang[:, 0], elbow=ang[:, 4],
                               wheel_omega=wheel, free_wheel_deceleration=decel)
              for c, r, n in spans if n - c <= longest]
    can = availability(markers, roles)
    messages = availability_messages(can, roles) + list(jumps.messages) + (
        [] if cycles else [f"{len(pushes.contacts)} push(es) detected: no complete cycle"])
    messages += [m for m in [pushes.rejected_message(trial.first_frame)] if m]
    if len(cycles) < len(spans):
        messages.append(f"{len(spans) - len(cycles)} cycle(s) longer than {STREAM_CYCLE_LIMIT:g} s dropped, "
                        f"as the stream drops them (it buffers one cycle)")
    return CausalResult(trial, options, y, valid, plane, xy, oop, kin, pushes, tuple(pushes.events()), tuple(cycles),
                        success=True, status=Status.SUCCESS, message=cycles_summary(cycles, messages),
                        messages=tuple(messages), jumps=jumps, availability=can, definitions=definitions_used(markers))
