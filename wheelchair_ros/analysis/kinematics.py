"""Streaming stages angles -> rates -> energies -> events and cycles, from the sagittal plane.

Input per frame: every marker's in-plane coordinates, its distance from the plane and the plane
(what :class:`~wheelchair_ros.analysis.projection.ProjectionStream` gives and the ``sagittal``
topic carries). Per frame:

* the seven planar angles of :func:`~wheelchair_ros.analysis.angles.planar_angles` (5.4, Eq.
  5.2-5.4), the horizon and wheel angles kept continuous from frame to frame;
* their rates, by the central difference of Eq. 5.5/5.7 (one frame late) or, as a live display's
  choice, a backward difference (no wait; :mod:`~wheelchair_ros.analysis.derivatives`);
* Table 5.1 energies of upper arm and forearm and the wheel's (4.5.1, Eq. 5.6) at the rated frame;
* contact / release / cycle events (:class:`~wheelchair_ros.analysis.cycles.OnlineCycleDetector`,
  3.1.1) and the parameters of each closed cycle (:class:`~wheelchair_ros.analysis.cycles.CycleCollector`).
* the sign convention (:class:`~wheelchair_ros.analysis.signs.StreamCheck`): a wheel that does not
  roll forward in the planar frame gives the frame's ``problem``, once.

Angles, rates and energies of a frame run as one compiled kernel
(:func:`~wheelchair_ros.analysis.fastframe.kinematics_frame`); ``fast=False`` runs the numpy form
(the reference it is tested against to 1e-12). The offline form over whole arrays is
:func:`planar_kinematics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from wheelchair_ros.analysis import angles as a2
from wheelchair_ros.analysis import energies as en
from wheelchair_ros.analysis import fastframe
from wheelchair_ros.analysis.cycles import (DEFAULT_MIN_PUSH_FRAMES, DEFAULT_TOLERANCE, STREAM_CYCLE_LIMIT,
                                            CycleCollector, CycleParameters, OnlineCycleDetector)
from wheelchair_ros.analysis.derivatives import STREAMING_DIFFERENCES, central_difference
from wheelchair_ros.analysis.markerset import MarkerSet, RoleMap
from wheelchair_ros.analysis.projection import Plane
from wheelchair_ros.analysis.signs import StreamCheck

KINEMATIC_ROLES = ("TUB", "LEP", "MEP", "RAD", "ULN", "HUB", "L5", "RIM")   # rows the stage reads
SEGMENTS = ("upper_arm", "forearm", "wheel")
TERMS = ("potential", "kinetic", "rotational")


def energy_constants(params: en.BodyParameters) -> np.ndarray:
    """The constants of Table 5.1 and the wheel energy (4.5.1, Eq. 5.6) in the kernel's order."""
    up, fo = params.upper_arm, params.forearm
    return np.array([up.mass, up.com_from_proximal, up.length, fo.mass, fo.com_from_proximal, params.g,
                     params.g * (params.wheel_mass + 0.5 * params.rest_mass),
                     0.25 * params.wheel_mass * params.wheel_radius ** 2])


def frame_energies(rated: np.ndarray, rates: np.ndarray, h_shoulder, h_hub, params: en.BodyParameters
                   ) -> np.ndarray:
    """(..., 3 segments, 3 terms) energies (J) of upper arm and forearm (Table 5.1) and wheel
    (V = g (m_wh + m_rest/2) h, rotation 1/2 (m r^2/2) omega^2) from angles and rates in
    :data:`~wheelchair_ros.analysis.angles.ANGLE_KEYS` order."""
    i = {k: n for n, k in enumerate(a2.ANGLE_KEYS)}
    v_up, t_up, v_fo, t_fo = en.table51(rated[..., i["theta_up"]], rated[..., i["theta_fore"]],
                                        rates[..., i["theta_up"]], rates[..., i["theta_fore"]], params, h_shoulder)
    wheel = en.wheel_energy(np.asarray(h_hub, float), rates[..., i["wheel_angle"]], params)
    zero = np.zeros_like(t_up)
    return np.stack([np.stack([v_up, t_up, zero], -1), np.stack([v_fo, t_fo, zero], -1),
                     np.stack([wheel.potential, wheel.kinetic, wheel.rotational], -1)], -2)


def wrist_path(points) -> np.ndarray:
    """(k, 3) lab points of ``(planar point (2,), plane rows (4, 3))`` pairs, each in its own
    frame's plane (the inverse of Eq. 5.1 within the plane): a drawn wrist path."""
    if not points:
        return np.empty((0, 3))
    xy = np.array([p for p, _ in points])
    planes = np.array([rows for _, rows in points])
    return planes[:, 0] + xy[:, :1] * planes[:, 2] + xy[:, 1:] * planes[:, 3]


def joint_points(xy8: np.ndarray) -> tuple[np.ndarray, ...]:
    """Planar shoulder, elbow, wrist, hub, L5 and rim (3.1.1 joint centres) from the
    :data:`KINEMATIC_ROLES` rows (..., 8, 2)."""
    sh, el, wr = a2.joint_centres(xy8[..., 0, :], xy8[..., 1, :], xy8[..., 2, :], xy8[..., 3, :], xy8[..., 4, :])
    return sh, el, wr, xy8[..., 5, :], xy8[..., 6, :], xy8[..., 7, :]


@dataclass(frozen=True)
class PlanarKinematics:
    """Offline form of the stage over a trial: (n, 7) angles and rates, (n, 3, 3) energies."""

    points: dict[str, np.ndarray]      # planar shoulder, elbow, wrist, hub, l5: (n, 2)
    angles: np.ndarray
    rates: np.ndarray
    energies: np.ndarray


def planar_kinematics(xy8: np.ndarray, h_shoulder: np.ndarray, h_hub: np.ndarray, rate: float,
                      params: en.BodyParameters, *, across_gaps: bool = True) -> PlanarKinematics:
    """Angles (unwrapped), central-difference rates (Eq. 5.7) and energies of a whole trial.

    ``across_gaps=False`` restarts the unwrapping after every missing sample, as the stream does.
    """
    sh, el, wr, hub, l5, rim = joint_points(xy8)
    ang = a2.planar_angles(sh, el, wr, hub, l5, rim)
    for k in a2.CONTINUOUS:
        j = a2.ANGLE_KEYS.index(k)
        ang[:, j] = a2.unwrap(ang[:, j], across_gaps=across_gaps)
    rates = central_difference(ang, 1.0 / rate)
    return PlanarKinematics({"shoulder": sh, "elbow": el, "wrist": wr, "hub": hub, "l5": l5}, ang, rates,
                            frame_energies(ang, rates, h_shoulder, h_hub, params))


class KinematicsFrame(NamedTuple):
    """What one :meth:`KinematicsStream.step` gives (``step`` counts frames from 0).

    ``angles`` (7,) and ``points`` (planar shoulder, elbow, wrist, hub, l5: (5, 2)) are the current
    frame's. ``rated`` (its angles), ``rates`` (7,) and ``energies`` (3 segments x 3 terms; the
    wheel's NaN without a rim marker) belong to frame ``step - lag``; None until the difference
    has its frames. Angle order: :data:`~wheelchair_ros.analysis.angles.ANGLE_KEYS`.
    """

    step: int
    angles: np.ndarray
    points: np.ndarray
    wrist_hub_distance: float
    rated: np.ndarray | None
    rates: np.ndarray | None
    energies: np.ndarray | None
    events: list[tuple[str, float, int]]
    cycle: CycleParameters | None
    problem: str | None = None       # the sign convention broken (signs.StreamCheck), given once


class KinematicsStream:
    """Angles, rates, energies, events and cycles frame by frame, with explicit state; no ROS.

    ``roles`` is the marker set resolved on the chain's labels. ``rate_estimate``: ``central``
    (Eq. 5.5/5.7, the thesis's; rates one frame late) or ``backward``.
    """

    def __init__(self, markers: MarkerSet, roles: RoleMap, *, rate: float, push_distance: float,
                 tolerance: float = DEFAULT_TOLERANCE, params: en.BodyParameters = en.BodyParameters(),
                 rate_estimate: str = "central", buffer_frames: int | None = None, fast: bool = True,
                 min_push_frames: int = DEFAULT_MIN_PUSH_FRAMES) -> None:
        if rate_estimate not in STREAMING_DIFFERENCES:
            raise ValueError(f"rate_estimate {rate_estimate!r}: choose one of {', '.join(STREAMING_DIFFERENCES)}")
        names = [markers.role(r) for r in KINEMATIC_ROLES]
        self.has_wheel = roles.has(names[-1])
        self.rows = np.array([roles.index[r] if roles.has(r) else -1 for r in names])   # -1: no such marker
        hand = markers.role("MET1")
        self.rim_row = (roles.index[hand] if roles.has(hand) else -1) if markers.rim_point == "hand" else None
        self.rate, self.dt = rate, 1.0 / rate
        self.params = params
        self.lag = STREAMING_DIFFERENCES[rate_estimate].lag
        self.detector = OnlineCycleDetector(push_distance, tolerance, min_push_frames=min_push_frames)
        self.cycles = CycleCollector(rate, buffer_frames or int(STREAM_CYCLE_LIMIT * rate), self.lag,
                                     delay=min_push_frames - 1, free_wheel_deceleration=params.free_wheel_deceleration)
        self.signs = StreamCheck(markers, rate)
        self.frame = -1
        self.fast = fast
        self._constants = energy_constants(params)
        self._state = np.full((3, len(a2.ANGLE_KEYS)), np.nan)   # angles of frames k-2, k-1, k
        self._heights = np.full((3, 2), np.nan)                   # shoulder and hub heights of the same
        self._diff = STREAMING_DIFFERENCES[rate_estimate](self.dt)
        if fast:
            fastframe.compile_kinematics()

    def step(self, xy: np.ndarray, valid: np.ndarray, out_of_plane: np.ndarray, plane: Plane) -> KinematicsFrame:
        """One frame: ``xy`` (n, 2) in-plane coordinates of every marker, ``valid`` (n,) whether
        each is available, ``out_of_plane`` (n,) its distance from ``plane``."""
        self.frame += 1
        if self.fast:
            ang, pts, rates, energies = np.empty(7), np.empty((5, 2)), np.empty(7), np.empty((3, 3))
            ready = fastframe.kinematics_frame(xy, valid, out_of_plane, plane.rows, self.rows, self._state,
                                               self._heights, self.frame, self.lag, self.dt, self._constants, ang,
                                               pts, rates, energies)
            rated = self._state[2 - self.lag].copy() if ready else None
            if not ready:
                rates = energies = None
        else:
            ang, pts, rated, rates, energies = self._numpy(xy, valid, out_of_plane, plane)
        sh, _, wr, hub, _ = pts.tolist()
        on_rim = wr if self.rim_row is None else (
            xy[self.rim_row].tolist() if self.rim_row >= 0 and valid[self.rim_row] else [math.nan, math.nan])
        d = math.hypot(on_rim[0] - hub[0], on_rim[1] - hub[1])
        events = self.detector.update(self.frame * self.dt, d, math.atan2(on_rim[1] - hub[1], on_rim[0] - hub[0]))
        omega = float(rates[2]) if rates is not None and self.has_wheel else math.nan
        a = ang.tolist()
        cycle = self.cycles.add((sh, wr, hub, a[0], a[4], omega), events)
        due = self.signs.add(omega)
        if self.signs.first_hub is None:
            self.signs.hub(plane.to_lab(pts[3]))
        problem = self.signs.decide(plane.to_lab(pts[3]), plane.e_x) if due else None
        return KinematicsFrame(self.frame, ang, pts, d, rated, rates, energies, events, cycle, problem)

    def _numpy(self, xy: np.ndarray, valid: np.ndarray, out_of_plane: np.ndarray, plane: Plane):
        xy8 = np.where(((self.rows >= 0) & valid[self.rows])[:, None], xy[self.rows], np.nan)
        tub_hub = self.rows[[0, 5]]
        heights = plane.height(xy8[[0, 5]], out_of_plane[tub_hub])
        sh, el, wr, hub, l5, rim = joint_points(xy8)
        ang = a2.planar_angles(sh, el, wr, hub, l5, rim)
        prev = self._state[2]
        for k in a2.CONTINUOUS:
            j = a2.ANGLE_KEYS.index(k)
            if math.isfinite(prev[j]):
                ang[j] = prev[j] + (ang[j] - prev[j] + math.pi) % (2 * math.pi) - math.pi
        self._state = np.stack([self._state[1], self._state[2], ang])
        self._heights = np.stack([self._heights[1], self._heights[2], heights])
        rates = self._diff.step(ang)
        pts = np.stack([sh, el, wr, hub, l5])
        if rates is None:
            return ang, pts, None, None, None
        rated, (h_shoulder, h_hub) = self._state[2 - self.lag], self._heights[2 - self.lag]
        return ang, pts, rated.copy(), rates, frame_energies(rated, rates, h_shoulder, h_hub, self.params)
