"""The offline chain on a whole trial and the same chain frame by frame.

:func:`analyze` runs gap fill -> cutoff selection -> zero-lag filter -> sagittal projection ->
2D and 3D angles -> energies -> push/cycle detection -> clinical parameters and returns an
:class:`AnalysisResult`. :class:`StreamingAnalyzer` runs gap handling -> causal filter ->
projection -> angles -> rates (one frame late) -> energies -> online events, one frame per
``step``; see the package docstring for how the two differ.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import angles3d as a3
from wheelchair_ros.analysis import energies as en
from wheelchair_ros.analysis.cycles import (DEFAULT_TOLERANCE, CycleParameters, OnlineCycleDetector,
                                            PushDetection, CycleCollector, cycle_parameters,
                                            detect_pushes)
from wheelchair_ros.analysis.derivatives import StreamingCentralDifference, central_difference
from wheelchair_ros.analysis.filters import (ResidualCutoff, SpectrumCutoff, StreamingButterworth,
                                             filter_zero_lag, residual_cutoff, spectrum_cutoff)
from wheelchair_ros.analysis.frame import ROW_ORDER, frame_geometry
from wheelchair_ros.analysis.gaps import DEFAULT_MAX_GAP, GapReport, StreamingGapFiller, fill_gaps
from wheelchair_ros.analysis.markerset import MarkerSet, RoleMap, resolve
from wheelchair_ros.analysis.sagittal import SagittalPlane, planar, sagittal_plane
from wheelchair_ros.analysis.trial import Trial

CUTOFF_LIMITS = (2.0, 20.0)  # Hz: automatic cutoffs are clipped to this band


@dataclass(frozen=True)
class AnalysisOptions:
    """Choices of the offline chain. ``cutoff``: a frequency (Hz), ``"residual"`` (Winter, per
    marker and axis) or ``"spectrum"`` (cumulative-power criterion, per marker and axis)."""

    cutoff: float | str = "residual"
    max_gap: int = DEFAULT_MAX_GAP
    push_distance: float | None = None
    tolerance: float = DEFAULT_TOLERANCE
    params: en.BodyParameters = en.BodyParameters()
    floor: float = 0.0


@dataclass
class AnalysisResult:
    """Everything the offline chain produced; ``messages`` says what was unavailable and why."""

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
    cycles: list[CycleParameters]
    messages: list[str] = field(default_factory=list)


def _choose_cutoff(filled: Trial, options: AnalysisOptions, messages: list[str]):
    if not isinstance(options.cutoff, str):
        return np.full((filled.n_markers, 3), float(options.cutoff)), None
    if options.cutoff == "residual":
        ev = residual_cutoff(filled.positions, filled.rate, valid=filled.valid)
    elif options.cutoff == "spectrum":
        ev = spectrum_cutoff(filled.positions, filled.rate, valid=filled.valid)
    else:
        raise ValueError(f"cutoff must be a number, 'residual' or 'spectrum', got {options.cutoff!r}")
    cut = ev.cutoff.copy()
    bad = ~np.isfinite(cut)
    if bad.all():
        raise ValueError("no marker is gap-free after filling: cannot choose a cutoff automatically")
    if bad.any():
        fallback = float(np.nanmedian(cut))
        messages.append(f"{options.cutoff} cutoff unavailable for {int(bad.sum())} marker axes (unfilled "
                        f"gaps); the median {fallback:.2f} Hz is used for them")
        cut[bad] = fallback
    return np.clip(cut, *CUTOFF_LIMITS), ev


def analyze(trial: Trial, markers: MarkerSet, options: AnalysisOptions = AnalysisOptions()) -> AnalysisResult:
    """Run the whole offline chain on a trial (see module docstring)."""
    messages: list[str] = []
    roles = resolve(markers, trial)
    segs = {name: tuple(roles.label[r] for r in members if roles.has(r)) for name, members in markers.segments.items()}
    filled, gaps = fill_gaps(trial, options.max_gap, segs)
    for g, why in gaps.unfilled:
        messages.append(f"gap in {g.marker} frames {g.start}-{g.stop - 1} not filled: {why}")
    cutoff, evidence = _choose_cutoff(filled, options, messages)
    pos = filter_zero_lag(filled.positions, filled.rate, cutoff, valid=filled.valid)
    dt = 1.0 / trial.rate
    p = lambda role: pos[:, roles.index[markers.role(role)]]
    side = markers.side
    plane = sagittal_plane(p("LTUB"), p("RTUB"), p("C7"), p("L5"), markers.horizon_reference)
    sh3, el3, wr3 = a2.joint_centres(p("TUB"), p("LEP"), p("MEP"), p("RAD"), p("ULN"))
    hub3 = p("HUB")
    pts = {"shoulder": planar(sh3, plane), "elbow": planar(el3, plane), "wrist": planar(wr3, plane),
           "hub": planar(hub3, plane), "l5": planar(p("L5"), plane)}
    ang = {"theta_up": a2.unwrap(a2.horizon_angle(pts["shoulder"], pts["elbow"])),
           "theta_fore": a2.unwrap(a2.horizon_angle(pts["elbow"], pts["wrist"])),
           "wheel_contact_angle": a2.wheel_contact_angle(pts["wrist"], pts["hub"]),
           "shoulder_angle": a2.shoulder_angle(pts["shoulder"], pts["elbow"], pts["l5"]),
           "elbow_angle": a2.elbow_angle(pts["shoulder"], pts["elbow"], pts["wrist"]),
           "pushrim_contact_angle": a2.pushrim_contact_angle(pts["elbow"], pts["wrist"], pts["hub"]),
           "pushrim_contact_angle_3d": a2.pushrim_contact_angle(el3, wr3, hub3)}
    ang["omega_up"] = central_difference(ang["theta_up"], dt)
    ang["omega_fore"] = central_difference(ang["theta_fore"], dt)
    wheel_omega = None
    has_rim = roles.has(markers.role("RIM"))
    if has_rim:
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
    up_mk = np.stack([p("TUB"), p("LEP"), p("MEP")], axis=1)
    fo_mk = np.stack([p("LEP"), p("MEP"), p("RAD"), p("ULN")], axis=1)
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
    pushes = detect_pushes(d, options.push_distance, options.tolerance)
    cycles = [cycle_parameters(c, r, n, trial.rate, pts["shoulder"], pts["wrist"], pts["hub"], ang["theta_up"],
                               ang["elbow_angle"], wheel_omega)
              for c, r, n in zip(pushes.contacts[:-1], pushes.releases[:-1], pushes.contacts[1:])]
    if not cycles:
        messages.append(f"{len(pushes.contacts)} push(es) detected: no complete cycle")
    return AnalysisResult(trial=trial, filled=filled, roles=roles, gaps=gaps, cutoff=cutoff,
                          cutoff_evidence=evidence, filtered=pos, plane=plane, points2d=pts, angles=ang,
                          joint3d=joint3d, energies=energies, pushes=pushes, cycles=cycles, messages=messages)


@dataclass
class StreamFrame:
    """What one :meth:`StreamingAnalyzer.step` returns.

    ``filtered`` and ``points2d`` are for the current frame; ``angles`` hold the current frame's
    angles; ``rates`` and ``energies`` belong to the *previous* frame (central differences need
    one frame of look-ahead) and are None until three frames have been seen.
    """

    frame: int
    filtered: np.ndarray
    status: np.ndarray
    points2d: dict[str, np.ndarray]
    angles: dict[str, float]
    rates: dict[str, float] | None
    energies: dict[str, float] | None
    events: list[tuple[str, float, int]]
    cycle: CycleParameters | None


class StreamingAnalyzer:
    """The chain frame by frame with explicit state (gap handler, filter, differences, detector).

    ``wheel_axis`` is the wheel's axle direction in the lab (e.g. ``angles.wheel_axis`` from an
    offline run); without it the sagittal normal is used, which ignores camber (a cambered rim
    marker then traces an ellipse and the wheel speed ripples by about 1 - cos(camber)).
    """

    def __init__(self, labels: tuple[str, ...], rate: float, markers: MarkerSet, cutoff: float,
                 push_distance: float, max_gap: int = DEFAULT_MAX_GAP, gap_mode: str = "hold",
                 params: en.BodyParameters = en.BodyParameters(), tolerance: float = DEFAULT_TOLERANCE,
                 buffer_frames: int | None = None, wheel_axis: np.ndarray | None = None) -> None:
        probe = Trial(labels=labels, rate=rate, positions=np.zeros((1, len(labels), 3)),
                      valid=np.ones((1, len(labels)), bool))
        self.roles = resolve(markers, probe)
        self.markers = markers
        self.rate, self.dt = rate, 1.0 / rate
        segs = [[self.roles.index[r] for r in members if self.roles.has(r)] for members in markers.segments.values()]
        self.gaps = StreamingGapFiller(len(labels), max_gap, gap_mode, [s for s in segs if len(s) >= 4])
        self.filter = StreamingButterworth(len(labels), rate, cutoff)
        self.diff = StreamingCentralDifference(self.dt)
        self.detector = OnlineCycleDetector(push_distance, tolerance)
        self.params = params
        self.frame = -1
        self._prev_angles: dict[str, float] | None = None
        self._prev_height = 0.0
        self._cycles = CycleCollector(rate, buffer_frames or int(4 * rate))
        roles = [markers.role(r) for r in ROW_ORDER]
        if not self.roles.has(roles[-1]):
            roles.pop()
        self._rows = np.array([self.roles.index[r] for r in roles])
        self.wheel_axis = None if wheel_axis is None else (np.asarray(wheel_axis, float)
                                                           / np.linalg.norm(wheel_axis)).tolist()

    def _angles(self, x: np.ndarray) -> tuple[dict, dict, float]:
        pts, ang, height = frame_geometry(x[self._rows].tolist(), self.markers.horizon_reference, self.wheel_axis)
        return {k: np.array(v) for k, v in pts.items()}, ang, height

    def step(self, frame: np.ndarray, valid: np.ndarray | None = None) -> StreamFrame:
        self.frame += 1
        x, ok, status = self.gaps.step(frame, valid)
        y = self.filter.step(x, ok)
        pts, ang, height = self._angles(y)
        prev = self._prev_angles
        if prev is not None:       # keep angles continuous for differencing
            for k in ("theta_up", "theta_fore", "wheel_angle"):
                if k in ang and np.isfinite(prev[k]):
                    ang[k] = prev[k] + (ang[k] - prev[k] + np.pi) % (2 * np.pi) - np.pi
        d = self.diff.step(np.array([ang["theta_up"], ang["theta_fore"], ang.get("wheel_angle", 0.0),
                                     ang["shoulder_angle"], ang["elbow_angle"]]))
        rates = energies = None
        if d is not None:
            w_up, w_fo, w_wh, w_sh, w_eb = (float(v) for v in d)
            rates = {"omega_up": w_up, "omega_fore": w_fo, "shoulder_angle_rate": w_sh, "elbow_angle_rate": w_eb}
            v_up, t_up, v_fo, t_fo = en.table51(prev["theta_up"], prev["theta_fore"], w_up, w_fo, self.params,
                                                self._prev_height)
            energies = {"upper_arm_potential": v_up, "upper_arm_kinetic": t_up,
                        "forearm_potential": v_fo, "forearm_kinetic": t_fo}
            if "wheel_angle" in ang:
                rates["wheel_omega"] = w_wh
                energies["wheel_kinetic"] = 0.25 * self.params.wheel_mass * self.params.wheel_radius ** 2 * w_wh ** 2
        events = self.detector.step(self.frame * self.dt, pts["wrist"], pts["hub"])
        cycle = self._cycles.add((pts["shoulder"], pts["wrist"], pts["hub"], ang["theta_up"], ang["elbow_angle"],
                                  rates.get("wheel_omega", np.nan) if rates else np.nan), events)
        self._prev_angles, self._prev_height = ang, height
        return StreamFrame(self.frame, y, status, pts, ang, rates, energies, events, cycle)

