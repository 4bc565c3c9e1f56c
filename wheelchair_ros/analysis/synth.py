"""Lab in a box: synthetic 3D marker trials with known truth (no recorded data needed).

The arm moves in the athlete's sagittal plane (a chain shoulder -> elbow -> wrist, thesis 5.4)
around a fixed wheel hub. The wrist path is designed in polar coordinates about the hub: it rides
the pushrim (radius ``pushrim_radius``) at the push and leaves it during recovery; the two-link
inverse kinematics (flexed elbow branch, docs/modelling-choices.md#joint-angle-form) gives the horizon angles, which are
then truncated to ``harmonics`` Fourier harmonics of the cycle frequency. So the motion is exactly
band-limited: its highest frequency is ``harmonics / cycle_time`` (``SynthTruth.highest_frequency``),
and the angles' rates are known in closed form. A solved stroke can replace the designed path
(pass ``angles=(theta_up(t), theta_fore(t))`` callables).

The plane is tilted in the lab (``tilt``: roll about x, yaw about z), markers sit on the segments
as a real set would (Table 3.1, both sides, epicondyles and styloids across the joint, hub and
rim markers per wheel with camber), and the recording gets Gaussian noise, a smooth skin-motion
artefact on the body markers and occlusion gaps. Truth holds the joint centres the markers were
made from, angles, rates, wheel speed, energies (Table 5.1) and the push events.

The push events come from the generated motion itself, not from the push detector: the designed
wrist touches the rim at mid-push (phase 0) and lifts off as ``recovery_lift * sin^2(pi s)``; after
the harmonic truncation it passes 1.4-1.9 mm off the rim there. So, as in thesis 3.1.1,
"on the pushrim" means within ``rim_band`` of the pushrim radius, and the truth holds the instants
where the continuous wrist path (the closed-form series, or the ``angles`` callables) enters and
leaves that band (``contact_times``, ``release_times``; root-found between fine samples) and the
frames they fall on: the first frame at or after contact, the last at or before release. A push
under way at the first frame or still open at the last is left out (its contact or release is not
in the trial), as the detector does.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import yaml
from scipy.optimize import brentq

from wheelchair_ros.analysis.cycles import DEFAULT_TOLERANCE
from wheelchair_ros.analysis.energies import BodyParameters
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.trial import Trial

WHEEL_RADIUS = BodyParameters().wheel_radius    # m (Table 4.3): the overground speed is wheel_speed * this
LABELS = ("C7", "L5", "LTUB", "LLEP", "LMEP", "LRAD", "LULN", "LMET1",
          "RTUB", "RLEP", "RMEP", "RRAD", "RULN", "RMET1", "LHUB", "LRIM", "RHUB", "RRIM")
PASS_TAPER = 0.15   # cycle phases over which a recovery pass (issue 13) blends in and out (raised cosine)


@dataclass(frozen=True)
class SynthConfig:
    """Every knob of the generator (SI units, radians)."""

    rate: float = 120.0
    duration: float = 10.0
    cycle_time: float = 0.483                     # Piston Cycle 1 (9.1)
    harmonics: int = 4
    first_contact: float = 0.15                   # s, mid-push of the first cycle
    hub_distance: float = 0.490                   # D (9.1)
    hub_angle: float = np.deg2rad(-41.971)
    pushrim_radius: float = 0.186                 # docs/modelling-choices.md#pushrim-radius
    upper_arm_length: float = 0.275
    forearm_length: float = 0.253
    mid_push_wheel_angle: float = np.deg2rad(42.5)  # wrist -> hub direction at mid-push
    recovery_lift: float = 0.20                   # m, how far the wrist leaves the rim
    recovery_swing: float = np.deg2rad(36.0)
    push_sweep_rate: float = 4.2                  # rad/s of the wrist about the hub at mid-push
    wheel_speed: float = np.deg2rad(1226.7)       # mean (9.1)
    wheel_speed_swing: float = 0.3                # rad/s
    rim_marker_radius: float = 0.25
    camber: float = np.deg2rad(10.0)
    shoulder_half_width: float = 0.19
    hub_lateral: float = 0.24
    shoulder_height: float = 0.655
    tilt: tuple[float, float] = (np.deg2rad(4.0), np.deg2rad(3.0))
    noise: float = 0.001                          # m, RMS per coordinate
    skin_artefact: float = 0.001                  # m, amplitude per coordinate of the smooth artefact
    n_gaps: int = 6                               # short occlusions (fillable)
    gap_length: tuple[int, int] = (2, 10)
    long_gap: int = 0                             # frames of one long occlusion on LMET1 (0 = none)
    rim_band: float = DEFAULT_TOLERANCE           # m: the wrist this close to the pushrim is on it (3.1.1)
    seed: int = 1
    # issue 13: overground
    overground: bool = False     # athlete and chair roll forward (-e_x: lab +x, yawed by tilt) at the wheel's
                                 # speed, wheel_speed * WHEEL_RADIUS (no slip; 7.02 m/s at the default 1226.7 deg/s)
    volume_length: float = 0.0   # m along the travel: markers are seen only inside this capture volume, centred
                                 # where the shoulder is at mid-trial (0: seen everywhere)
    # issue 13: recovery pass -- the recovering wrist dips into the rim band once a cycle (_recovery_pass)
    recovery_pass_depth: float = 0.0              # m inside the rim band at the dip's bottom (0 = no dip)
    recovery_pass_phase: float = 0.3              # cycle phase of the dip's middle (0 = mid-push; the hand
                                                  # turns against the rolling sense at 0.1-0.5, with it after)
    recovery_pass_length: float = 0.05            # cycle phases at the bottom (flat); PASS_TAPER either side
    # issue 13: role definitions (extra markers; off, the trial is unchanged)
    chair_markers: bool = False                   # WheelchairRearL/RearR/Front, fixed to the chair
    wheel_cluster: bool = False                   # LWheel1-3: a rigid cluster on the left wheel

    def __post_init__(self) -> None:
        for name in ("rate", "duration", "cycle_time", "pushrim_radius", "upper_arm_length", "forearm_length"):
            if not getattr(self, name) > 0:
                raise AnalysisError(f"synthetic trial: {name} must be positive, got {getattr(self, name)!r}")
        for name in ("noise", "skin_artefact", "n_gaps", "long_gap", "rim_band"):
            if getattr(self, name) < 0:
                raise AnalysisError(f"synthetic trial: {name} must not be negative, got {getattr(self, name)!r}")
        if self.harmonics < 1 or not 1 <= self.gap_length[0] <= self.gap_length[1]:
            raise AnalysisError(f"synthetic trial: need harmonics >= 1 and 1 <= gap_length[0] <= gap_length[1], "
                                f"got {self.harmonics!r} and {self.gap_length!r}")
        n = int(round(self.duration * self.rate))
        if self.n_gaps and n < 41 + self.gap_length[1]:
            raise AnalysisError(f"synthetic trial: {n} frames ({self.duration:g} s at {self.rate:g} Hz) are too "
                                f"few to place occlusions of up to {self.gap_length[1]} frames; need at least "
                                f"{41 + self.gap_length[1]} (or no gaps)")
        if self.volume_length < 0 or (self.volume_length and not self.overground):
            raise AnalysisError(f"synthetic trial: volume_length must be positive and needs overground=True, got "
                                f"{self.volume_length!r} with overground={self.overground!r}")
        reach = self.recovery_pass_length / 2 + PASS_TAPER
        if self.recovery_pass_depth and not (0.0 < self.recovery_pass_depth <= self.rim_band
                                             and self.recovery_pass_length >= 0
                                             and 0.1 - 1e-9 <= self.recovery_pass_phase - reach
                                             and self.recovery_pass_phase + reach <= 0.9 + 1e-9):
            raise AnalysisError(f"synthetic trial: a recovery pass needs 0 < recovery_pass_depth <= rim_band "
                                f"({self.rim_band!r}) and, with its tapers ({PASS_TAPER} each side), to lie within "
                                f"cycle phases 0.1-0.9, clear of the push: got depth {self.recovery_pass_depth!r}, "
                                f"phase {self.recovery_pass_phase!r}, length {self.recovery_pass_length!r}")
        if self.long_gap > n - n // 2:
            raise AnalysisError(f"synthetic trial: long_gap of {self.long_gap} frames does not fit in the second "
                                f"half of {n} frames")


@dataclass
class SynthTruth:
    """Ground truth of a synthetic trial (planar = in-plane coordinates about TubMid)."""

    times: np.ndarray
    highest_frequency: float
    shoulder: np.ndarray          # planar (n, 2)
    elbow: np.ndarray
    wrist: np.ndarray
    hub: np.ndarray
    l5: np.ndarray
    theta_up: np.ndarray
    theta_fore: np.ndarray
    omega_up: np.ndarray
    omega_fore: np.ndarray
    wheel_angle: np.ndarray       # rim marker rotation angle (rad, unwrapped)
    wheel_omega: np.ndarray
    forearm_twist: np.ndarray     # rotation of the styloid line about the forearm axis (rad)
    forearm_twist_rate: np.ndarray
    joint_centres_3d: dict[str, np.ndarray]
    contacts: np.ndarray          # frame indices: first frame on the pushrim
    releases: np.ndarray          # frame indices: last frame on the pushrim
    contact_times: np.ndarray     # s: the wrist enters the rim band (between frames in general)
    release_times: np.ndarray     # s: ... and leaves it
    plane_origin: np.ndarray
    plane_normal: np.ndarray
    plane_e_x: np.ndarray
    plane_e_y: np.ndarray
    config: SynthConfig
    gaps: list[tuple[str, int, int]] = field(default_factory=list)
    recovery_passes: np.ndarray = field(default_factory=lambda: np.empty((0, 2), int))  # (first, last) frames


def _fourier(values: np.ndarray, harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    """Cosine and sine coefficients (k = 0..harmonics) of samples over one period."""
    spec = np.fft.rfft(values) / len(values)
    a = 2 * spec.real[:harmonics + 1]
    b = -2 * spec.imag[:harmonics + 1]
    a[0] /= 2
    return a, b


def _series(a: np.ndarray, b: np.ndarray, s: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(len(a))[:, None]
    ph = 2 * np.pi * k * s[None, :]
    val = (a[:, None] * np.cos(ph) + b[:, None] * np.sin(ph)).sum(axis=0)
    rate = (2 * np.pi * k / period * (-a[:, None] * np.sin(ph) + b[:, None] * np.cos(ph))).sum(axis=0)
    return val, rate


def designed_angles(cfg: SynthConfig, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizon angles (theta_up, theta_fore) of the designed wrist path at cycle phases ``s``."""
    hub = cfg.hub_distance * np.array([np.cos(cfg.hub_angle), np.sin(cfg.hub_angle)])
    phi_mid = cfg.mid_push_wheel_angle + np.pi                     # hub -> wrist direction
    sweep = cfg.push_sweep_rate * cfg.cycle_time / (2 * np.pi)
    phi = phi_mid - cfg.recovery_swing * (1 - np.cos(2 * np.pi * s)) + sweep * np.sin(2 * np.pi * s)
    r = cfg.pushrim_radius + cfg.recovery_lift * np.sin(np.pi * s) ** 2
    w = hub[:, None] + r * np.array([np.cos(phi), np.sin(phi)])
    c = np.hypot(*w)
    lu, lf = cfg.upper_arm_length, cfg.forearm_length
    cos_g = (lu ** 2 + c ** 2 - lf ** 2) / (2 * lu * c)
    if np.any(np.abs(cos_g) > 1):
        raise AnalysisError(f"designed wrist path leaves the arm's reach (|cos| up to {np.max(np.abs(cos_g)):.3f})")
    th_up = np.arctan2(w[1], w[0]) + np.arccos(cos_g)
    e = lu * np.array([np.cos(th_up), np.sin(th_up)])
    th_fore = np.arctan2(w[1] - e[1], w[0] - e[0])
    return np.unwrap(th_up), np.unwrap(th_fore)


def _basis(cfg: SynthConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    roll, yaw = cfg.tilt
    rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    rot = rz @ rx
    return rot @ np.array([-1.0, 0, 0]), rot @ np.array([0, 0, 1.0]), rot @ np.array([0, 1.0, 0])


def _recovery_pass(cfg: SynthConfig, up: Callable[[np.ndarray], np.ndarray], fore: Callable[[np.ndarray], np.ndarray]
                   ) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]]:
    """The motion ``(up, fore)`` with a recovery pass (issue 13): once a cycle, around phase
    ``recovery_pass_phase``, the wrist's distance to the hub is blended down to pushrim radius +
    rim_band - ``recovery_pass_depth`` (flat over ``recovery_pass_length`` cycle phases, raised-cosine
    tapers of :data:`PASS_TAPER`), keeping its angle about the hub; the arm follows by the same
    two-link inverse kinematics as the designed path. A pass at phase 0.1-0.5 moves against the
    rolling sense (the recovering hand goes back), one at 0.6-0.9 with it."""
    lu, lf = cfg.upper_arm_length, cfg.forearm_length
    hub = cfg.hub_distance * np.array([np.cos(cfg.hub_angle), np.sin(cfg.hub_angle)])
    target = cfg.pushrim_radius + cfg.rim_band - cfg.recovery_pass_depth
    half = cfg.recovery_pass_length / 2

    def blended(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tt = np.asarray(tt, float)
        a, b = up(tt), fore(tt)
        w = np.stack([lu * np.cos(a) + lf * np.cos(b), lu * np.sin(a) + lf * np.sin(b)], axis=-1) - hub
        off = np.abs(((tt - cfg.first_contact) / cfg.cycle_time - cfg.recovery_pass_phase + 0.5) % 1.0 - 0.5)
        x = np.clip((off - half) / PASS_TAPER, 0.0, 1.0)
        weight = 0.5 * (1 + np.cos(np.pi * x))          # 1 at the bottom, 0 outside the taper
        r = np.hypot(w[..., 0], w[..., 1])
        wrist = hub + (w * ((r + weight * (target - r)) / r)[..., None])
        c = np.hypot(wrist[..., 0], wrist[..., 1])
        th_up = np.arctan2(wrist[..., 1], wrist[..., 0]) + np.arccos((lu ** 2 + c ** 2 - lf ** 2) / (2 * lu * c))
        th_fore = np.arctan2(wrist[..., 1] - lu * np.sin(th_up), wrist[..., 0] - lu * np.cos(th_up))
        return a + np.angle(np.exp(1j * (th_up - a))), b + np.angle(np.exp(1j * (th_fore - b)))

    return (lambda tt: blended(tt)[0]), (lambda tt: blended(tt)[1])


def _rim_visits(cfg: SynthConfig, up: Callable[[np.ndarray], np.ndarray], fore: Callable[[np.ndarray], np.ndarray],
                *, per_frame: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Instants (s) where the wrist of the motion ``(up(t), fore(t))`` enters and leaves the rim band.

    The wrist-hub distance minus (pushrim radius + ``rim_band``) is sampled ``per_frame`` times a
    frame over the trial and each sign change is root-found (scipy ``brentq``). Visits under way
    at the first frame or still open at the last are dropped.
    """
    lu, lf = cfg.upper_arm_length, cfg.forearm_length
    hub = cfg.hub_distance * np.array([np.cos(cfg.hub_angle), np.sin(cfg.hub_angle)])

    def gap(tt: np.ndarray) -> np.ndarray:
        a, b = up(tt), fore(tt)
        wrist = np.stack([lu * np.cos(a) + lf * np.cos(b), lu * np.sin(a) + lf * np.sin(b)], axis=-1)
        return np.linalg.norm(wrist - hub, axis=-1) - (cfg.pushrim_radius + cfg.rim_band)

    t_end = (int(round(cfg.duration * cfg.rate)) - 1) / cfg.rate
    tt = np.linspace(0.0, t_end, int(round(t_end * cfg.rate)) * per_frame + 1)
    inside = gap(tt) <= 0.0
    flips = np.flatnonzero(inside[1:] != inside[:-1])
    root = lambda k: brentq(lambda x: float(gap(np.array([x]))[0]), tt[k], tt[k + 1], xtol=1e-12)
    enter = [root(k) for k in flips if inside[k + 1]]
    leave = [root(k) for k in flips if inside[k]]
    if inside[0]:
        leave = leave[1:]
    if inside[-1]:
        enter = enter[:-1]
    return np.array(enter, float), np.array(leave, float)


def _travel(cfg: SynthConfig, pos: np.ndarray, valid: np.ndarray, t: np.ndarray, forward: np.ndarray,
            truth3d: dict[str, np.ndarray], gaps: list) -> tuple[np.ndarray, np.ndarray]:
    """Issue 13's overground trial: every marker (and the 3D truth, in place) moves ``forward`` by
    ``wheel_speed * WHEEL_RADIUS * t``; with ``volume_length`` a marker is invalid wherever its
    coordinate along ``forward`` lies more than half the length from the shoulder's at mid-trial,
    so each marker enters and leaves at its own frames (added to ``gaps``)."""
    shift = cfg.wheel_speed * WHEEL_RADIUS * t[:, None] * forward
    for key in truth3d:
        truth3d[key] = truth3d[key] + shift
    pos = pos + shift[:, None, :]
    if cfg.volume_length:
        centre = cfg.wheel_speed * WHEEL_RADIUS * t[len(t) // 2]
        outside = np.abs((pos - np.array([0.0, 0.0, cfg.shoulder_height])) @ forward - centre) > cfg.volume_length / 2
        for k in range(len(LABELS)):
            edges = np.flatnonzero(np.diff(np.concatenate([[0], (outside[:, k] & valid[:, k]).astype(np.int8), [0]])))
            gaps += [(LABELS[k], int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]
        valid = valid & ~outside
    return pos, valid


def generate(cfg: SynthConfig = SynthConfig(),
             angles: tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]] | None = None
             ) -> tuple[Trial, SynthTruth]:
    """A synthetic trial and its truth (see module docstring)."""
    rng = np.random.default_rng(cfg.seed)
    n = int(round(cfg.duration * cfg.rate))
    t = np.arange(n) / cfg.rate
    s = ((t - cfg.first_contact) / cfg.cycle_time) % 1.0
    designed = angles is None
    if designed:
        grid = np.arange(1024) / 1024
        up_d, fo_d = designed_angles(cfg, grid)
        cu, cf = _fourier(up_d, cfg.harmonics), _fourier(fo_d, cfg.harmonics)
        th_up, w_up = _series(*cu, s, cfg.cycle_time)
        th_fo, w_fo = _series(*cf, s, cfg.cycle_time)
        highest = cfg.harmonics / cfg.cycle_time
        cycle_phase = lambda tt: ((tt - cfg.first_contact) / cfg.cycle_time) % 1.0
        angles = (lambda tt: _series(*cu, cycle_phase(tt), cfg.cycle_time)[0],
                  lambda tt: _series(*cf, cycle_phase(tt), cfg.cycle_time)[0])
    if cfg.recovery_pass_depth:          # issue 13: not band-limited any more; rates by differences
        angles = _recovery_pass(cfg, *angles)
    if cfg.recovery_pass_depth or not designed:
        th_up, th_fo = angles[0](t), angles[1](t)
        w_up, w_fo = np.gradient(th_up, t), np.gradient(th_fo, t)
        highest = float("nan")
    lu, lf = cfg.upper_arm_length, cfg.forearm_length
    u = lambda a: np.stack([np.cos(a), np.sin(a)], axis=-1)
    sh_p = np.zeros((n, 2))
    el_p = lu * u(th_up)
    wr_p = el_p + lf * u(th_fo)
    hub_p = np.broadcast_to(cfg.hub_distance * u(np.array(cfg.hub_angle)), (n, 2)).copy()
    c7_p = np.broadcast_to([-0.05, 0.06], (n, 2))
    l5_p = np.broadcast_to([-0.25, -0.40], (n, 2)).copy()
    wheel_omega = cfg.wheel_speed + cfg.wheel_speed_swing * np.sin(2 * np.pi * s)
    wheel_angle = cfg.wheel_speed * t - cfg.wheel_speed_swing * cfg.cycle_time / (2 * np.pi) * np.cos(2 * np.pi * s)

    ex, ey, left = _basis(cfg)
    origin = np.array([0.0, 0.0, cfg.shoulder_height])
    to3 = lambda p, lat: origin + p[..., :1] * ex + p[..., 1:2] * ey + lat * left
    w = cfg.shoulder_half_width
    truth3d, markers = {}, {}
    markers["C7"], markers["L5"] = to3(c7_p, 0.0), to3(l5_p, 0.0)
    pron = np.deg2rad(20.0) + np.deg2rad(15.0) * np.sin(2 * np.pi * s + 0.5)
    pron_rate = np.deg2rad(15.0) * 2 * np.pi / cfg.cycle_time * np.cos(2 * np.pi * s + 0.5)
    fore_perp = np.stack([-np.sin(th_fo), np.cos(th_fo)], axis=-1)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        sh, el, wr = to3(sh_p, sign * w), to3(el_p, sign * w), to3(wr_p, sign * w)
        hub = to3(hub_p, sign * cfg.hub_lateral)
        truth3d.update({f"{side}shoulder": sh, f"{side}elbow": el, f"{side}wrist": wr, f"{side}hub": hub})
        lat = sign * left
        styl = np.cos(pron)[:, None] * lat + np.sin(pron)[:, None] * (fore_perp[:, :1] * ex + fore_perp[:, 1:] * ey)
        hand_dir = u(th_fo + np.deg2rad(10.0))
        markers[f"{side}TUB"] = sh
        markers[f"{side}LEP"], markers[f"{side}MEP"] = el + 0.035 * lat, el - 0.035 * lat
        markers[f"{side}RAD"], markers[f"{side}ULN"] = wr + 0.025 * styl, wr - 0.025 * styl
        markers[f"{side}MET1"] = wr + 0.08 * (hand_dir[:, :1] * ex + hand_dir[:, 1:] * ey) + 0.02 * styl
        wheel_up = np.cos(cfg.camber) * ey - sign * np.sin(cfg.camber) * left
        markers[f"{side}HUB"] = hub
        markers[f"{side}RIM"] = hub + cfg.rim_marker_radius * (np.cos(wheel_angle)[:, None] * ex
                                                               + np.sin(wheel_angle)[:, None] * wheel_up)
    labels = LABELS + _extra_markers(cfg, markers, to3, hub_p, wheel_angle, ex, ey, left)
    pos = np.stack([markers[x] for x in labels], axis=1)
    body = np.array([not x.endswith(("HUB", "RIM")) for x in LABELS])
    f0 = 1.0 / cfg.cycle_time
    phase = rng.uniform(0, 2 * np.pi, size=(len(LABELS), 3))
    art = cfg.skin_artefact * np.sin(2 * np.pi * f0 * t[:, None, None] + phase[None])
    m = len(LABELS)
    pos[:, :m] += art * body[None, :, None] + rng.normal(0.0, cfg.noise, size=(n, m, 3))
    pos[:, m:] += np.random.default_rng(cfg.seed + 1000).normal(0.0, cfg.noise, size=pos[:, m:].shape)
    valid = np.ones(pos.shape[:2], bool)
    gaps = []
    body_idx = np.flatnonzero(body)
    for _ in range(cfg.n_gaps):
        k = int(rng.choice(body_idx))
        length = int(rng.integers(cfg.gap_length[0], cfg.gap_length[1] + 1))
        start = int(rng.integers(20, n - 20 - length))
        valid[start:start + length, k] = False
        gaps.append((LABELS[k], start, start + length))
    if cfg.long_gap:
        k = LABELS.index("LMET1")
        start = n // 2
        valid[start:start + cfg.long_gap, k] = False
        gaps.append(("LMET1", start, start + cfg.long_gap))
    if cfg.overground:
        pos, valid = _travel(cfg, pos, valid, t, -ex, truth3d, gaps)
    trial = Trial(labels=labels, rate=cfg.rate, positions=pos, valid=valid, first_frame=1,
                  source="synthetic", meta={"generator": "wheelchair_ros.analysis.synth"})
    contact_times, release_times = _rim_visits(cfg, *angles)
    contacts, releases = np.ceil(contact_times * cfg.rate - 1e-9), np.floor(release_times * cfg.rate + 1e-9)
    seen = contacts <= releases                   # a visit between two frames is not on any frame
    passes = np.zeros(len(contacts), bool)
    if cfg.recovery_pass_depth:                   # visits of the recovery pass are no pushes
        mid = ((contact_times + release_times) / 2 - cfg.first_contact) / cfg.cycle_time
        passes = np.abs((mid - cfg.recovery_pass_phase + 0.5) % 1.0 - 0.5) < cfg.recovery_pass_length / 2 + PASS_TAPER
    push = seen & ~passes
    truth = SynthTruth(times=t, highest_frequency=highest, shoulder=sh_p, elbow=el_p, wrist=wr_p, hub=hub_p,
                       l5=l5_p, theta_up=th_up, theta_fore=th_fo, omega_up=w_up, omega_fore=w_fo,
                       wheel_angle=wheel_angle, wheel_omega=wheel_omega, forearm_twist=pron,
                       forearm_twist_rate=pron_rate, joint_centres_3d=truth3d,
                       contacts=contacts[push].astype(int), releases=releases[push].astype(int),
                       contact_times=contact_times[push], release_times=release_times[push], plane_origin=origin,
                       plane_normal=left, plane_e_x=ex, plane_e_y=ey, config=cfg, gaps=gaps,
                       recovery_passes=np.stack([contacts, releases], -1)[seen & passes].astype(int).reshape(-1, 2))
    return trial, truth


CHAIR_LABELS = ("WheelchairRearL", "WheelchairRearR", "WheelchairFront")
WHEEL_CLUSTER_LABELS = ("LWheel1", "LWheel2", "LWheel3")
WHEEL_CLUSTER_RADIUS = 0.12     # m from the axle, 120 deg apart


def _extra_markers(cfg: SynthConfig, markers: dict, to3, hub_p, wheel_angle, ex, ey, left) -> tuple[str, ...]:
    """Chair markers (in the athlete's plane of symmetry: rear ones 0.10 m behind the hubs and
    0.22 m to each side, the front one 0.80 m ahead of the hubs and 0.15 m lower) and a wheel
    cluster (three markers turning with the left wheel), added to ``markers``; their labels."""
    added: tuple[str, ...] = ()
    if cfg.chair_markers:
        rear, front = hub_p + np.array([0.10, 0.0]), hub_p + np.array([-0.80, -0.15])
        markers["WheelchairRearL"], markers["WheelchairRearR"] = to3(rear, 0.22), to3(rear, -0.22)
        markers["WheelchairFront"] = to3(front, 0.0)
        added += CHAIR_LABELS
    if cfg.wheel_cluster:
        wheel_up = np.cos(cfg.camber) * ey - np.sin(cfg.camber) * left       # the left wheel's plane, as LRIM
        for k, label in enumerate(WHEEL_CLUSTER_LABELS):
            a = wheel_angle + 2 * np.pi * k / 3
            markers[label] = markers["LHUB"] + WHEEL_CLUSTER_RADIUS * (np.cos(a)[:, None] * ex
                                                                     + np.sin(a)[:, None] * wheel_up)
        added += WHEEL_CLUSTER_LABELS
    return added


RIM_RIDING = SynthConfig(hub_distance=0.30, hub_angle=np.deg2rad(-60.0))
"""A layout for :func:`rim_riding_angles`: the hub 0.30 m from the shoulder at -60 deg."""


def rim_riding_wrist(cfg: SynthConfig, t: np.ndarray, *, push_fraction: float = 0.35,
                     first_angle: float = np.deg2rad(170.0), sweep: float = np.deg2rad(120.0),
                     lift: float = 0.10) -> tuple[np.ndarray, np.ndarray]:
    """A racing-like planar wrist path (shoulder at the origin) that rides the pushrim: on the rim
    for ``push_fraction`` of the cycle while its angle about the hub grows by ``sweep`` from
    ``first_angle`` (front to bottom-back: counterclockwise, forward rolling), then round the rest
    of the circle up to ``lift`` off the rim; C1 at both joins. The designed path of :func:`generate`
    touches the rim only at mid-push (about 10 deg of arc in the band), too little to fit a hub to."""
    s = ((np.asarray(t, float) - cfg.first_contact) / cfg.cycle_time) % 1.0
    push = s < push_fraction
    q = np.where(push, s / push_fraction, (s - push_fraction) / (1 - push_fraction))
    turn = np.where(push, sweep * (1 - np.cos(np.pi * q)) / 2, sweep + (2 * np.pi - sweep) * (1 - np.cos(np.pi * q)) / 2)
    r = cfg.pushrim_radius + np.where(push, 0.0, lift * np.sin(np.pi * q) ** 2)
    hub = cfg.hub_distance * np.array([np.cos(cfg.hub_angle), np.sin(cfg.hub_angle)])
    return hub[0] + r * np.cos(first_angle + turn), hub[1] + r * np.sin(first_angle + turn)


def rim_riding_angles(cfg: SynthConfig = RIM_RIDING, **path) -> tuple[Callable, Callable]:
    """``angles`` for :func:`generate`: the two-link inverse kinematics (flexed elbow, as
    :func:`designed_angles`) of :func:`rim_riding_wrist`."""
    lu, lf = cfg.upper_arm_length, cfg.forearm_length

    def both(t):
        wx, wy = rim_riding_wrist(cfg, t, **path)
        c = np.hypot(wx, wy)
        up = np.arctan2(wy, wx) + np.arccos((lu ** 2 + c ** 2 - lf ** 2) / (2 * lu * c))
        return up, np.arctan2(wy - lu * np.sin(up), wx - lu * np.cos(up))

    return (lambda t: both(t)[0]), (lambda t: both(t)[1])


def true_arm_energies(truth: SynthTruth, params: BodyParameters = BodyParameters(),
                      side: str = "L") -> dict[str, np.ndarray]:
    """Energies of the truth from its angles and closed-form rates (no differencing).

    Point mass: Table 5.1 with the shoulder's lab height. Distributed mass adds the rotation
    about the centre of mass: the segments turn at their horizon-angle rate about the plane
    normal and the forearm also twists about its long axis, so
    T_rot = 1/2 I_x omega_seg^2 (+ 1/2 I_z twist_rate^2 for the forearm), with the frustum
    inertias of Appendix A.
    """
    from wheelchair_ros.model.frustum import frustum_inertia
    up, fo = params.upper_arm, params.forearm
    h = truth.joint_centres_3d[f"{side}shoulder"][:, 2]
    g = params.g
    a, b, wa, wb = truth.theta_up, truth.theta_fore, truth.omega_up, truth.omega_fore
    fu = frustum_inertia(up.mass, up.length, up.proximal_radius, up.distal_radius)
    ff = frustum_inertia(fo.mass, fo.length, fo.proximal_radius, fo.distal_radius)
    return {
        "upper_arm_potential": up.mass * g * (h + up.com_from_proximal * np.sin(a)),
        "upper_arm_kinetic": 0.5 * up.mass * up.com_from_proximal ** 2 * wa ** 2,
        "forearm_potential": fo.mass * g * (h + up.length * np.sin(a) + fo.com_from_proximal * np.sin(b)),
        "forearm_kinetic": 0.5 * fo.mass * (fo.com_from_proximal ** 2 * wb ** 2 + up.length ** 2 * wa ** 2
                                            + 2 * up.length * fo.com_from_proximal * np.cos(a - b) * wa * wb),
        "upper_arm_rotational": 0.5 * fu.transverse_inertia * wa ** 2,
        "forearm_rotational": 0.5 * ff.transverse_inertia * wb ** 2
        + 0.5 * ff.axial_inertia * truth.forearm_twist_rate ** 2,
        "wheel_kinetic": 0.25 * params.wheel_mass * params.wheel_radius ** 2 * truth.wheel_omega ** 2,
    }


def save(trial: Trial, truth: SynthTruth, out_dir: str | Path, stem: str = "synthetic") -> dict[str, Path]:
    """Write the trial as C3D, TRC and CSV and the truth beside it (NPZ arrays + YAML summary).

    A trial longer than a C3D file can hold (``io.C3D_MAX_FRAMES``) gets no C3D (no ``"c3d"`` key).
    """
    from wheelchair_ros.analysis import io
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"c3d": out / f"{stem}.c3d", "trc": out / f"{stem}.trc", "csv": out / f"{stem}.csv",
             "truth_npz": out / f"{stem}_truth.npz", "truth_yaml": out / f"{stem}_truth.yaml"}
    if trial.n_frames <= io.C3D_MAX_FRAMES:
        io.write_c3d(trial, paths["c3d"])
    else:
        del paths["c3d"]
    io.write_trc(trial, paths["trc"])
    io.write_csv(trial, paths["csv"])
    arrays = {k: v for k, v in vars(truth).items() if isinstance(v, np.ndarray)}
    arrays.update({f"jc_{k}": v for k, v in truth.joint_centres_3d.items()})
    np.savez_compressed(paths["truth_npz"], **arrays)
    cfg = {k: ([float(x) for x in v] if isinstance(v, tuple) else v if isinstance(v, int) else float(v))
           for k, v in asdict(truth.config).items()}
    summary = {"highest_frequency_hz": float(truth.highest_frequency),
               "contact_frames": truth.contacts.tolist(), "release_frames": truth.releases.tolist(),
               "contact_times_s": truth.contact_times.tolist(), "release_times_s": truth.release_times.tolist(),
               "gaps": [list(g) for g in truth.gaps], "config": cfg,
               "frame_numbering": "0-based frame index (C3D/CSV frame number = index + first_frame)"}
    paths["truth_yaml"].write_text(yaml.safe_dump(summary, sort_keys=False))
    return paths


# issue 13: label swap

@dataclass(frozen=True)
class LabelSwap:
    """Where :func:`label_swap` corrupted the trial (0-based frames; ``stop`` one past the last)."""

    swap_start: int          # LHUB carries RHUB's track (and RHUB LHUB's) from here ...
    swap_stop: int           # ... to here
    gap_stop: int            # then LHUB is missing up to here, and comes back
    spike_marker: str
    spike_frame: int
    spike: np.ndarray        # m, lab vector added to that one sample
    chair_yaw: float         # rad


def label_swap(cfg: SynthConfig = SynthConfig(), *, chair_yaw: float = np.deg2rad(12.0), swap_start: int = 460,
               swap_frames: int = 10, gap_after: int = 4, spike_marker: str = "LRAD", spike_frame: int = 700,
               spike: float = 0.630) -> tuple[Trial, Trial, SynthTruth, LabelSwap]:
    """A hub label swap and a marker spike (issue 13): ``(clean, corrupted, truth, where)``.

    ``clean`` is :func:`generate` with the right wheel's markers (RHUB, RRIM) turned by
    ``chair_yaw`` about the vertical through LHUB: the chair sits yawed against the trunk's plane,
    so the other hub lies ``2 hub_lateral sin(chair_yaw)`` (100 mm) off LHUB along the plane, not
    only across it (mirror-image hubs would make a swap invisible in the plane). The left side's
    chain does not use the right wheel, so ``clean`` gives :func:`generate`'s cycles. ``corrupted``
    exchanges the LHUB and RHUB samples for ``swap_frames`` frames from ``swap_start`` (LHUB carries
    RHUB's track), leaves LHUB missing for ``gap_after`` frames after that, and adds ``spike`` (m,
    straight up) to ``spike_marker`` in the one frame ``spike_frame``.
    """
    trial, truth = generate(cfg)
    labels = trial.labels
    left, right = labels.index("LHUB"), labels.index("RHUB")
    c, s = np.cos(chair_yaw), np.sin(chair_yaw)
    yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pos = trial.positions.copy()
    for k in (right, labels.index("RRIM")):
        pos[:, k] = (pos[:, k] - pos[:, left]) @ yaw.T + pos[:, left]
    clean = trial.with_positions(pos, trial.valid)
    stop, gap_stop = swap_start + swap_frames, swap_start + swap_frames + gap_after
    bad, valid = pos.copy(), clean.valid.copy()
    if not (0 < swap_start and gap_stop < len(pos) and 0 < spike_frame < len(pos) - 1):
        raise AnalysisError(f"label swap: frames {swap_start}-{gap_stop} and spike frame {spike_frame} must lie "
                            f"inside the trial's {len(pos)} frames")
    bad[swap_start:stop, [left, right]] = pos[swap_start:stop, [right, left]]
    valid[stop:gap_stop, left] = False
    k = labels.index(spike_marker)
    if not valid[spike_frame - 1:spike_frame + 2, k].all():
        raise AnalysisError(f"label swap: {spike_marker} must be measured around the spike frame {spike_frame}")
    lift = np.array([0.0, 0.0, spike])
    bad[spike_frame, k] += lift
    where = LabelSwap(swap_start, stop, gap_stop, spike_marker, spike_frame, lift, chair_yaw)
    return clean, clean.with_positions(bad, valid), truth, where
