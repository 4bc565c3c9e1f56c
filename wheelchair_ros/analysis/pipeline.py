"""The zero-lag offline chain on a whole trial.

:func:`analyze` runs gap fill -> cutoff selection -> zero-lag filter -> sagittal projection ->
2D and 3D angles -> energies -> push/cycle detection -> clinical parameters and returns an
:class:`AnalysisResult`. The live chain and its causal twin are in :mod:`streaming`, which names
where the two differ by design.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import angles3d as a3
from wheelchair_ros.analysis import energies as en
from wheelchair_ros.analysis.cycles import DEFAULT_MIN_PUSH_FRAMES, DEFAULT_TOLERANCE, CycleParameters, \
    PushDetection, cycle_parameters, detect_pushes, hand_angle
from wheelchair_ros.analysis.derivatives import central_difference
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.filters import CUTOFF_RESOLUTION, ResidualCutoff, SpectrumCutoff, filter_zero_lag, \
    residual_cutoff, spectrum_cutoff, true_runs
from wheelchair_ros.analysis.gaps import DEFAULT_MAX_GAP, GapReport, fill_gaps
from wheelchair_ros.analysis.jumps import JumpOptions, JumpReport, find_jumps
from wheelchair_ros.analysis.markerset import MarkerSet, RoleMap, resolve
from wheelchair_ros.analysis.sagittal import SagittalPlane, planar, sagittal_plane
from wheelchair_ros.analysis.trial import Trial
from wheelchair_ros.results import Result, Status

CUTOFF_LIMITS = (2.0, 20.0)  # Hz: automatic cutoffs are clipped to this band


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


def analyze(trial: Trial, markers: MarkerSet, options: AnalysisOptions = AnalysisOptions()) -> AnalysisResult:
    """Run the whole offline chain on a trial (see module docstring)."""
    messages: list[str] = []
    roles = resolve(markers, trial)
    segs = {name: tuple(roles.label[r] for r in members if roles.has(r)) for name, members in markers.segments.items()}
    jumps = find_jumps(trial, options=options.jumps)
    messages += jumps.messages
    filled, gaps = fill_gaps(jumps.cut_out(trial), max_gap=options.max_gap, segments=segs, no_fill=jumps.no_fill)
    for g, why in gaps.unfilled:
        messages.append(f"gap in {g.marker} frames {trial.first_frame + g.start}-{trial.first_frame + g.stop - 1} "
                        f"not filled: {why}")
    cutoff, evidence = _choose_cutoff(filled, options, messages)
    pos = filter_zero_lag(filled.positions, filled.rate, cutoff, valid=filled.valid)
    dt = 1.0 / trial.rate
    p = lambda role: pos[:, roles.index[markers.role(role)]]
    side = markers.side
    plane = sagittal_plane(p("LTUB"), p("RTUB"), p("C7"), p("L5"), markers.horizon_reference)
    sh3, el3, wr3 = a2.joint_centres(p("TUB"), p("LEP"), p("MEP"), p("RAD"), p("ULN"))
    hub3 = p("HUB")
    has_rim = roles.has(markers.role("RIM"))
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
    else:
        messages.append(f"no rim marker for side {side}: wheel speed and wheel energy unavailable")

    trunk = a3.trunk_frame(p("C7"), p("L5"), plane.normal)
    upper = a3.upper_arm_frame(p("TUB"), p("LEP"), p("MEP"), side)
    fore = a3.forearm_frame(p("LEP"), p("MEP"), p("RAD"), p("ULN"), side)
    joint3d = {"shoulder": a3.grood_suntay(trunk, upper, side), "elbow": a3.grood_suntay(upper, fore, side)}

    prm = options.params
    e2 = en.arm_energies_2d(ang["theta_up"], ang["theta_fore"], dt, prm, shoulder_height=sh3[:, 2] - options.floor)
    e3p = {"upper_arm": en.point_mass_energy_3d(sh3, el3, prm.upper_arm, dt, prm.g, floor=options.floor),
           "forearm": en.point_mass_energy_3d(el3, wr3, prm.forearm, dt, prm.g, floor=options.floor)}
    cluster = lambda *names: pos[:, [roles.index[markers.role(r)] for r in names]]   # noqa: E731
    up_mk, fo_mk = cluster("TUB", "LEP", "MEP"), cluster("LEP", "MEP", "RAD", "ULN")
    up_rot = a3.orientation_from_reference(up_mk, a3.reference_pose(up_mk, upper))
    fo_rot = a3.orientation_from_reference(fo_mk, a3.reference_pose(fo_mk, fore))
    e3f = {"upper_arm": en.frustum_energy_3d(sh3, el3, up_rot, prm.upper_arm, dt, prm.g, options.floor),
           "forearm": en.frustum_energy_3d(el3, wr3, fo_rot, prm.forearm, dt, prm.g, options.floor)}
    energies = {"2d": en.Energies(e2), "3d_point": en.Energies(e3p), "3d_frustum": en.Energies(e3f)}
    if has_rim:
        height = hub3[:, 2] - options.floor
        energies["2d"].segments["wheel"] = en.wheel_energy(height, wheel_omega, prm)
        w3 = en.wheel_speed_3d(hub3, p("RIM"), dt)
        for key in ("3d_point", "3d_frustum"):
            energies[key].segments["wheel"] = en.wheel_energy(height, w3, prm)
    else:
        for e in energies.values():
            e.unavailable["wheel"] = "no rim marker"

    d = np.linalg.norm(pts["wrist"] - pts["hub"], axis=1)
    pushes = detect_pushes(d, phi=hand_angle(pts["wrist"], pts["hub"]), push_distance=options.push_distance,
                           tolerance=options.tolerance, min_push_frames=options.min_push_frames)
    messages += [m for m in [pushes.rejected_message(trial.first_frame)] if m]
    cycles = [cycle_parameters(c, r, n, rate=trial.rate, shoulder=pts["shoulder"], wrist=pts["wrist"], hub=pts["hub"],
                               theta_up=ang["theta_up"], elbow=ang["elbow_angle"], wheel_omega=wheel_omega)
              for c, r, n in zip(pushes.contacts[:-1], pushes.releases[:-1], pushes.contacts[1:])]
    if not cycles:
        messages.append(f"{len(pushes.contacts)} push(es) detected: no complete cycle")
    return AnalysisResult(trial=trial, filled=filled, roles=roles, gaps=gaps, cutoff=cutoff,
                          cutoff_evidence=evidence, filtered=pos, plane=plane, points2d=pts, angles=ang,
                          joint3d=joint3d, energies=energies, pushes=pushes, cycles=cycles, success=True,
                          status=Status.SUCCESS, message=cycles_summary(cycles, messages), messages=messages,
                          jumps=jumps)


def cycles_summary(cycles, messages) -> str:
    """One line: the number of cycles and the first message (if any)."""
    head = f"{len(cycles)} cycle(s)"
    if not messages:
        return head
    more = f" (+{len(messages) - 1} more)" if len(messages) > 1 else ""
    return f"{head}; {messages[0]}{more}"
