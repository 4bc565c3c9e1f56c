"""The zero-lag offline chain on a whole trial.

:func:`analyze` runs gap fill -> cutoff selection -> zero-lag filter -> sagittal projection ->
2D and 3D angles -> energies -> push/cycle detection -> clinical parameters and returns an
:class:`AnalysisResult`. The live chain and its causal twin are in :mod:`streaming`, which names
where the two differ by design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import angles3d as a3
from wheelchair_ros.analysis import deceleration, signs
from wheelchair_ros.analysis import energies as en
from wheelchair_ros.analysis.cycles import DEFAULT_MIN_PUSH_FRAMES, DEFAULT_TOLERANCE, CycleParameters, \
    PushDetection, cycle_parameters, detect_pushes, hand_angle
from wheelchair_ros.analysis.derivatives import central_difference
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.filters import CUTOFF_RESOLUTION, ResidualCutoff, SpectrumCutoff, filter_zero_lag, \
    residual_cutoff, spectrum_cutoff, true_runs
from wheelchair_ros.analysis.gaps import DEFAULT_MAX_GAP, GapReport, fill_gaps
from wheelchair_ros.analysis.availability import (ARM_ENERGIES, ELBOW_3D, PUSHES, SHOULDER_3D, WHEEL, Availability,
                                                  availability, availability_messages, definitions_used)
from wheelchair_ros.analysis.cast import Calibration, landmark_notes
from wheelchair_ros.analysis.chairframe import chair_frame
from wheelchair_ros.analysis.definitions import CHAIR_ROLES
from wheelchair_ros.analysis.hubfit import HubFit, fit_hub
from wheelchair_ros.analysis.jumps import JumpOptions, JumpReport, find_jumps
from wheelchair_ros.analysis.markerset import RIM_POINTS, MarkerSet, RoleMap, definition_labels, resolve
from wheelchair_ros.analysis.projection import plane_labels, plane_of, plane_rows
from wheelchair_ros.analysis.sagittal import SagittalPlane, planar
from wheelchair_ros.analysis.trial import Trial
from wheelchair_ros.analysis.virtual import with_virtual
from wheelchair_ros.results import Result, Status

CUTOFF_LIMITS = (2.0, 20.0)  # Hz: automatic cutoffs are clipped to this band
ENERGY_MODELS = ("2d", "3d_point", "3d_frustum")


@dataclass(frozen=True)
class AnalysisOptions:
    """Choices of the offline chain. ``cutoff``: a frequency (Hz), ``"residual"`` (Winter, per
    marker and axis) or ``"spectrum"`` (cumulative-power criterion, per marker and axis)."""

    cutoff: float | str = "residual"
    max_gap: int = DEFAULT_MAX_GAP
    push_distance: float | None = None
    tolerance: float = DEFAULT_TOLERANCE
    min_push_frames: int = DEFAULT_MIN_PUSH_FRAMES
    params: en.BodyParameters = en.BodyParameters()
    floor: float = 0.0
    jumps: JumpOptions = JumpOptions()


@dataclass(frozen=True)
class AnalysisResult(Result):
    """Everything the offline chain produced; ``messages`` says what was unavailable and why.
    The chain has no failure mode (bad input raises): ``success`` is True and ``message`` counts
    the cycles and names the first of ``messages``."""

    trial: Trial
    filled: Trial
    roles: RoleMap
    gaps: GapReport
    cutoff: np.ndarray                               # (n_markers, 3) Hz used
    cutoff_evidence: ResidualCutoff | SpectrumCutoff | None
    filtered: np.ndarray
    plane: SagittalPlane
    points2d: dict[str, np.ndarray]                  # planar joint centres and hub
    angles: dict[str, np.ndarray]                    # radians, per frame
    joint3d: dict[str, a3.JointAngles]
    energies: dict[str, en.Energies]                 # "2d", "3d_point", "3d_frustum"
    pushes: PushDetection
    cycles: tuple[CycleParameters, ...]
    availability: Availability                       # what was computed, with which definition, and what not
    definitions: dict[str, str]                      # plane, hub, wheel -> the definition that served it
    hub_fit: HubFit | None                           # the fitted hub (hub: fit), else None
    fitted_hub: dict | None                          # ... as report.yaml gives it (frame, position, grip radius)
    pushrim_radius: float                            # the model's R_p: the wrist-hub distance on the rim
    pushrim_radius_source: str                       # ... and how it was measured (_pushrim_radius)
    success: bool
    status: Status
    message: str
    messages: tuple[str, ...] = ()
    jumps: JumpReport | None = None                  # marker jumps and label swaps cut out

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "cycles", tuple(self.cycles))
        object.__setattr__(self, "messages", tuple(self.messages))


def _choose_cutoff(filled: Trial, options: AnalysisOptions, messages: list[str]):
    """The (n_markers, 3) cutoffs and their evidence. Automatic cutoffs come from each marker's
    valid runs (:mod:`filters`); a marker without a long enough run gets the median of the others
    (said in a message), a marker without any valid sample gets NaN (no cutoff is invented for
    it; the filter skips it). No marker with a long enough run: an error naming ``--cutoff``."""
    if not isinstance(options.cutoff, str):
        cut = np.full((filled.n_markers, 3), float(options.cutoff))
        cut[~filled.valid.any(axis=0)] = np.nan
        return cut, None
    if options.cutoff == "residual":
        ev = residual_cutoff(filled.positions, filled.rate, valid=filled.valid)
    elif options.cutoff == "spectrum":
        ev = spectrum_cutoff(filled.positions, filled.rate, valid=filled.valid)
    else:
        raise ValueError(f"cutoff must be a number, 'residual' or 'spectrum', got {options.cutoff!r}")
    cut = ev.cutoff.copy()
    present = filled.valid.any(axis=0)
    short = present & np.array([not r for r in ev.runs])
    unfound = present & ~short & ~np.isfinite(cut).all(axis=1)
    seconds = ev.min_run / filled.rate
    run_rule = f"a valid run of at least {ev.min_run} frames ({seconds:.3g} s at {filled.rate:g} Hz)"
    if short.any() and not (present & ~short).any():
        longest = max((b - a for k in range(filled.n_markers) for a, b in true_runs(filled.valid[:, k])), default=0)
        raise AnalysisError(f"too little data for the automatic {options.cutoff} cutoff: no marker has {run_rule} "
                            f"after gap filling (a run must resolve {CUTOFF_RESOLUTION:g} Hz); the longest is "
                            f"{longest} frames. Give the cutoff with --cutoff HZ")
    if not np.isfinite(cut[present]).any():
        raise AnalysisError(f"the automatic {options.cutoff} cutoff found no cutoff for any marker; give the cutoff "
                            f"with --cutoff HZ")
    fallback = float(np.nanmedian(cut[present])) if (short | unfound).any() else 0.0
    for which, why in ((short, f"without {run_rule}"), (unfound, "whose residual never fell to its noise line")):
        if which.any():
            names = [lab for lab, b in zip(filled.labels, which) if b]
            messages.append(f"{options.cutoff} cutoff unavailable for {len(names)} marker(s) {why} "
                            f"({', '.join(names)}); the median {fallback:.2f} Hz of the others is used for them")
    cut[(short | unfound)[:, None] & ~np.isfinite(cut)] = fallback
    return np.clip(cut, *CUTOFF_LIMITS), ev


@dataclass(frozen=True)
class _Prepared:
    """The chain up to the plane: virtual markers, roles, gaps, cutoff, filter, plane."""

    trial: Trial
    roles: RoleMap
    filled: Trial
    gaps: GapReport
    cutoff: np.ndarray
    evidence: ResidualCutoff | SpectrumCutoff | None
    filtered: np.ndarray
    plane: SagittalPlane
    jumps: JumpReport


def _prepare(trial: Trial, markers: MarkerSet, options: AnalysisOptions, messages: list[str], *, hub=None,
             calibration: Calibration | None = None) -> _Prepared:
    extended, plan = with_virtual(trial, markers, hub=hub, calibration=calibration)
    roles = resolve(markers, extended)
    for label, why in plan.missing.items():
        role = next((r for r, v in definition_labels(markers).items() if v == label), None)
        if role is not None:
            roles.reasons[role] = f"({label}) {why}"
    segs = {name: tuple(roles.label[r] for r in members if roles.has(r)) for name, members in markers.segments.items()}
    jumps = find_jumps(extended, options=options.jumps)
    messages += jumps.messages
    filled, gaps = fill_gaps(jumps.cut_out(extended), max_gap=options.max_gap, segments=segs, no_fill=jumps.no_fill)
    serving, first = set(roles.label.values()), trial.first_frame
    idle = [g for g, _ in gaps.unfilled if g.marker not in serving]
    for g, why in gaps.unfilled:
        if g.marker in serving:
            messages.append(f"gap in {g.marker} frames {first + g.start}-{first + g.stop - 1} not filled: {why}")
    if idle:
        names = sorted({g.marker for g in idle})
        messages.append(f"{len(idle)} gap(s) not filled in {len(names)} marker(s) that serve no role "
                        f"({', '.join(names)}): listed in report.yaml")
    cutoff, evidence = _choose_cutoff(filled, options, messages)
    pos = filter_zero_lag(filled.positions, filled.rate, cutoff, valid=filled.valid)
    plane = plane_of(markers, pos[:, plane_rows(markers, roles)], plane_labels(markers, roles))
    return _Prepared(extended, roles, filled, gaps, cutoff, evidence, pos, plane, jumps)


def _detector(options: AnalysisOptions, *, rolling_sense: int = 1):
    """The push detector (3.1.1 with the sense and duration rules) on planar wrist and hub paths,
    with the chain's options. ``rolling_sense``: +1 in the sagittal frame (x along
    horizon_reference, backwards: a forward-rolling wheel turns counterclockwise); -1 in the chair
    frame's (x forward, z up), where the same wheel turns clockwise."""
    return lambda wrist, hub: detect_pushes(np.linalg.norm(wrist - hub, axis=-1), phi=hand_angle(wrist, hub),
                                            push_distance=options.push_distance, tolerance=options.tolerance,
                                            min_push_frames=options.min_push_frames, rolling_sense=rolling_sense)


def _fitted_hub(trial: Trial, markers: MarkerSet, options: AnalysisOptions, messages: list[str],
                calibration: Calibration | None):
    """The hub fitted to the wrist's circle during the pushes (:mod:`hubfit`) in the chair frame, the
    frame it is fixed in, as a virtual-marker definition ``("chair", (x, y, z))``, and the fit."""
    first = _prepare(trial, markers, options, [], calibration=calibration)
    pos, roles = first.filtered, first.roles
    rim = [markers.role(r) for r in RIM_POINTS[markers.rim_point]]
    absent = [r for r in rim + list(CHAIR_ROLES) if not roles.has(r)]
    if absent:
        messages.append(f"hub not fitted: {absent[0]} not served ({roles.reasons.get(absent[0], 'not in the marker set')})")
        return None, None
    wrist = np.mean([pos[:, roles.index[r]] for r in rim], axis=0)          # what rides the rim (rim_point)
    frame = chair_frame(*(pos[:, roles.index[r]] for r in CHAIR_ROLES), labels=plane_labels(markers, roles, CHAIR_ROLES))
    local = frame.to_chair(wrist)
    fit = fit_hub(local[:, [0, 2]], detect=_detector(options, rolling_sense=-1))
    if not fit.success:
        messages.append(f"hub fit failed: {fit.message}")
        return None, fit
    on_rim = np.concatenate([np.arange(c, r + 1) for c, r in zip(fit.contacts, fit.releases)])
    lateral = float(np.nanmedian(local[on_rim, 1]))          # the hub's lateral place: the hand's on the rim
    return ("chair", tuple(float(v) for v in fit.hub_chair(lateral))), fit


def _pushrim_radius(markers: MarkerSet, pushes: PushDetection, pts: dict) -> tuple[float, str]:
    """The model's pushrim radius R_p, the wrist-hub distance on the rim (thesis push chain, the
    wrist rides the pushrim): the push detection's push distance when the wrist is what rides it;
    when the hand does (``rim_point: hand``), the median wrist-hub distance over the pushes' frames."""
    if markers.rim_point == "wrist" or not len(pushes.contacts):
        return float(pushes.push_distance), "the push detection's wrist-hub push distance (median of the dips' minima)"
    frames = np.concatenate([np.arange(c, r + 1) for c, r in zip(pushes.contacts, pushes.releases)])
    d = np.linalg.norm(pts["wrist"][frames] - pts["hub"][frames], axis=1)
    return float(np.nanmedian(d)), (f"the median wrist-hub distance over the {len(pushes.contacts)} pushes' frames "
                                    f"(the hand rides the rim: rim_point hand)")


def segment_energies(pos, roles, markers: MarkerSet, can, ang, *, dt: float, params: en.BodyParameters,
                     floor: float) -> dict[str, en.Energies]:
    """The segment energies of every energy model (``ENERGY_MODELS``: 2D Eqs. 4.1-4.4, 3D point
    masses, 3D frusta) from the filtered marker positions ``pos`` and the planar angles ``ang`` of
    :func:`analyze`, for the body segments of ``params``. Outputs that the trial cannot serve name
    why (``can``: :func:`availability`)."""
    nan3 = np.full((pos.shape[0], 3), np.nan)
    p = lambda role: pos[:, roles.index[markers.role(role)]] if roles.has(markers.role(role)) else nan3  # noqa: E731
    sh3, el3, wr3 = a2.joint_centres(p("TUB"), p("LEP"), p("MEP"), p("RAD"), p("ULN"))
    hub3 = p("HUB")
    wheel_omega = ang.get("wheel_omega")
    prm = params
    energies = {key: en.Energies({}) for key in ENERGY_MODELS}
    if can.can(ARM_ENERGIES):
        energies["2d"].segments.update(en.arm_energies_2d(ang["theta_up"], ang["theta_fore"], dt, prm,
                                                          shoulder_height=sh3[:, 2] - floor))
        energies["3d_point"].segments.update(
            {"upper_arm": en.point_mass_energy_3d(sh3, el3, prm.upper_arm, dt, prm.g, floor=floor),
             "forearm": en.point_mass_energy_3d(el3, wr3, prm.forearm, dt, prm.g, floor=floor)})
        upper = a3.upper_arm_frame(p("TUB"), p("LEP"), p("MEP"), markers.side)
        fore = a3.forearm_frame(p("LEP"), p("MEP"), p("RAD"), p("ULN"), markers.side)
        cluster = lambda *names: pos[:, [roles.index[markers.role(r)] for r in names]]   # noqa: E731
        up_mk, fo_mk = cluster("TUB", "LEP", "MEP"), cluster("LEP", "MEP", "RAD", "ULN")
        up_rot = a3.orientation_from_reference(up_mk, a3.reference_pose(up_mk, upper))
        fo_rot = a3.orientation_from_reference(fo_mk, a3.reference_pose(fo_mk, fore))
        energies["3d_frustum"].segments.update(
            {"upper_arm": en.frustum_energy_3d(sh3, el3, up_rot, prm.upper_arm, dt, prm.g, floor),
             "forearm": en.frustum_energy_3d(el3, wr3, fo_rot, prm.forearm, dt, prm.g, floor)})
    else:
        for e in energies.values():
            e.unavailable.update({"upper_arm": can.not_computed[ARM_ENERGIES], "forearm": can.not_computed[ARM_ENERGIES]})
    if can.can(WHEEL):
        height = hub3[:, 2] - floor
        energies["2d"].segments["wheel"] = en.wheel_energy(height, wheel_omega, prm)
        w3 = en.wheel_speed_3d(hub3, p("RIM"), dt)
        for key in ("3d_point", "3d_frustum"):
            energies[key].segments["wheel"] = en.wheel_energy(height, w3, prm)
    else:
        for e in energies.values():
            e.unavailable["wheel"] = can.not_computed[WHEEL]
    return energies


def with_body_parameters(result: AnalysisResult, markers: MarkerSet, options: AnalysisOptions) -> AnalysisResult:
    """``result`` with its segment energies recomputed for ``options.params`` (e.g. the subject's
    measured segments): nothing else in the chain depends on the body's segments."""
    energies = segment_energies(result.filtered, result.roles, markers, result.availability, result.angles,
                                dt=1.0 / result.trial.rate, params=options.params, floor=options.floor)
    return replace(result, energies=energies)


def analyze(trial: Trial, markers: MarkerSet, options: AnalysisOptions = AnalysisOptions(), *,
            calibration: Calibration | None = None) -> AnalysisResult:
    """Run the whole offline chain on a trial (see module docstring). Roles the trial does not
    serve disable only what needs them (:mod:`availability`); the plane's roles are required.
    ``calibration``: a CAST calibration (:mod:`cast`) whose landmarks become marker columns."""
    messages: list[str] = []
    if calibration is not None:
        messages += landmark_notes(calibration, trial)
    hub, fit = (_fitted_hub(trial, markers, options, messages, calibration) if markers.hub.kind == "fit"
                else (None, None))
    prep = _prepare(trial, markers, options, messages, hub=hub, calibration=calibration)
    roles, pos, plane = prep.roles, prep.filtered, prep.plane
    can = availability(markers, roles)
    messages += availability_messages(can, roles)
    dt = 1.0 / trial.rate
    nan3 = np.full((trial.n_frames, 3), np.nan)
    p = lambda role: pos[:, roles.index[markers.role(role)]] if roles.has(markers.role(role)) else nan3  # noqa: E731
    side = markers.side
    sh3, el3, wr3 = a2.joint_centres(p("TUB"), p("LEP"), p("MEP"), p("RAD"), p("ULN"))
    hub3 = p("HUB")
    has_rim = can.can(WHEEL)
    pts = {"shoulder": planar(sh3, plane), "elbow": planar(el3, plane), "wrist": planar(wr3, plane),
           "hub": planar(hub3, plane), "l5": planar(p("L5"), plane)}
    rim2 = planar(p("RIM"), plane) if has_rim else np.full_like(pts["hub"], np.nan)
    planar_all = a2.planar_angles(pts["shoulder"], pts["elbow"], pts["wrist"], pts["hub"], pts["l5"], rim2)
    ang = {k: planar_all[:, j] for j, k in enumerate(a2.ANGLE_KEYS) if k != "wheel_angle"}
    ang["theta_up"], ang["theta_fore"] = a2.unwrap(ang["theta_up"]), a2.unwrap(ang["theta_fore"])
    ang["pushrim_contact_angle_3d"] = a2.pushrim_contact_angle(el3, wr3, hub3)
    ang["omega_up"] = central_difference(ang["theta_up"], dt)
    ang["omega_fore"] = central_difference(ang["theta_fore"], dt)
    wheel_omega = None
    if has_rim:     # offline-only: about the wheel's fitted axle, so a cambered rim is read in its own plane
        rim3 = p("RIM")
        axis = a2.wheel_axis(hub3, rim3)
        ang["wheel_angle"] = a2.unwrap(a2.wheel_rotation_angle(hub3, rim3, axis, plane.e_x, plane.e_y))
        wheel_omega = central_difference(ang["wheel_angle"], dt)
        ang["wheel_omega"] = wheel_omega
    chair = [pos[:, roles.index[r]] for r in CHAIR_ROLES if roles.has(r)]
    forward = chair_frame(*chair, labels=plane_labels(markers, roles, CHAIR_ROLES)).e_x if len(chair) == 3 else None
    signs.check_rolling_sense(markers, wheel=signs.wheel_sense(wheel_omega),
                              forward_cos=math.nan if forward is None else signs.forward_along_e_x(forward, plane.e_x),
                              travel=signs.travel_along_e_x(hub3, plane.e_x))

    joint3d = {}
    if can.can(ELBOW_3D):
        upper = a3.upper_arm_frame(p("TUB"), p("LEP"), p("MEP"), side)
        fore = a3.forearm_frame(p("LEP"), p("MEP"), p("RAD"), p("ULN"), side)
        if can.can(SHOULDER_3D):
            joint3d["shoulder"] = a3.grood_suntay(a3.trunk_frame(p("C7"), p("L5"), plane.normal), upper, side)
        joint3d["elbow"] = a3.grood_suntay(upper, fore, side)

    energies = segment_energies(pos, roles, markers, can, ang, dt=dt, params=options.params,
                                floor=options.floor)

    if can.can(PUSHES):
        on_rim = pts["wrist"] if markers.rim_point == "wrist" else planar(p("MET1"), plane)
        pushes = _detector(options)(on_rim, pts["hub"])
        messages += [m for m in [pushes.rejected_message(trial.first_frame)] if m]
    else:
        pushes = PushDetection(np.array([], int), np.array([], int), float("nan"), float("nan"),
                               message=f"no pushes: {can.not_computed[PUSHES]}")
    decel = deceleration.resolve(trial, options.params.free_wheel_deceleration)
    pushrim_radius, pushrim_source = _pushrim_radius(markers, pushes, pts)
    cycles = [cycle_parameters(c, r, n, rate=trial.rate, shoulder=pts["shoulder"], wrist=pts["wrist"], hub=pts["hub"],
                               theta_up=ang["theta_up"], elbow=ang["elbow_angle"], wheel_omega=wheel_omega,
                               free_wheel_deceleration=decel)
              for c, r, n in zip(pushes.contacts[:-1], pushes.releases[:-1], pushes.contacts[1:])]
    fitted = None
    if hub is not None:
        fitted = {"position_m": [round(v, 5) for v in hub[1]], **fit.as_dict()}
        messages.insert(0, f"hub fitted at {fitted['position_m']} m in the chair frame (x forward, y left, z up), "
                           f"grip radius {fit.grip_radius:.4f} m, {len(fit.contacts)} pushes, {fit.rounds} round(s)"
                           f"{'' if fit.fixed_point else ' (not at a fixed point)'}; for a live session: "
                           f"hub: {{from: chair, position: {fitted['position_m']}}}")
        messages[1:1] = [f"hub fit {w}" for w in fit.warnings]
    definitions = definitions_used(markers)
    if can.can(PUSHES) and not cycles:
        messages.append(f"{len(pushes.contacts)} push(es) detected: no complete cycle")
    return AnalysisResult(trial=prep.trial, filled=prep.filled, roles=roles, gaps=prep.gaps, cutoff=prep.cutoff,
                          cutoff_evidence=prep.evidence, filtered=pos, plane=plane, points2d=pts, angles=ang,
                          joint3d=joint3d, energies=energies, pushes=pushes, cycles=cycles, availability=can,
                          definitions=definitions, hub_fit=fit, fitted_hub=fitted, pushrim_radius=pushrim_radius,
                          pushrim_radius_source=pushrim_source, success=True,
                          status=Status.SUCCESS, message=cycles_summary(cycles, messages), messages=messages,
                          jumps=prep.jumps)


def cycles_summary(cycles, messages) -> str:
    """One line: the number of cycles and the first message (if any)."""
    head = f"{len(cycles)} cycle(s)"
    if not messages:
        return head
    more = f" (+{len(messages) - 1} more)" if len(messages) > 1 else ""
    return f"{head}; {messages[0]}{more}"
