"""Streaming stages gaps -> causal filter -> sagittal plane and projection, one frame per step.

:class:`ProjectionStream` holds the state of the short-gap handler
(:class:`~wheelchair_ros.analysis.gaps.StreamingGapFiller`) and the causal Butterworth
(:class:`~wheelchair_ros.analysis.filters.StreamingButterworth`), then takes the sagittal plane of
the filtered frame (thesis 5.2, :func:`~wheelchair_ros.analysis.sagittal.sagittal_plane`) and every
marker's in-plane coordinates and distance from the plane (Eq. 5.1). A *common* frame (every
marker measured, every filter channel started) runs as one compiled kernel
(:func:`~wheelchair_ros.analysis.fastframe.filter_project_common`, the same arithmetic; tested
equal to the numpy form to 1e-12). Its offline twin is :func:`project_causal`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from wheelchair_ros.analysis import fastframe
from wheelchair_ros.analysis.filters import StreamingButterworth
from wheelchair_ros.analysis.gaps import StreamingGapFiller
from wheelchair_ros.analysis.jumps import JumpOptions, JumpStream
from wheelchair_ros.analysis.markerset import MarkerSet, RoleMap
from wheelchair_ros.analysis.normalise import to_z_up
from wheelchair_ros.analysis.chairframe import chair_frame, symmetry_plane
from wheelchair_ros.analysis.definitions import CHAIR_ROLES
from wheelchair_ros.analysis.sagittal import (MIN_REFERENCE_ALIGNMENT, SagittalPlane, check_reference_alignment,
                                              lab_plane, sagittal_plane)



def plane_rows(markers: MarkerSet, roles: RoleMap) -> np.ndarray:
    """Chain columns of the markers the plane definition reads (:mod:`definitions`), in its order."""
    return np.array([roles.index[r] for r in markers.plane.roles()], int)


def plane_of(markers: MarkerSet, points: np.ndarray, labels: tuple[str, ...] = CHAIR_ROLES) -> SagittalPlane:
    """The sagittal plane of the marker set's definition from its markers' positions (..., k, 3)
    (:func:`plane_rows` order; z-up lab; ``labels`` name them in messages), per frame: thesis 5.2
    (trunk), the chair's plane of symmetry moved to the analysed side (:mod:`chairframe`), or a
    fixed lab plane."""
    ref = np.asarray(markers.horizon_reference, float)
    d = markers.plane
    if d.kind == "trunk":
        return sagittal_plane(*(points[..., i, :] for i in range(4)), ref)
    if d.kind == "chair":
        frame = chair_frame(points[..., 0, :], points[..., 1, :], points[..., 2, :], labels=tuple(labels))
        return symmetry_plane(frame, side=markers.side, offset=d.offset, horizon_reference=ref)
    return lab_plane(to_z_up(np.asarray(d.normal, float), markers.up_axis), ref, d.offset, shape=points.shape[:-2])


def plane_labels(markers: MarkerSet, roles: RoleMap, which: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """``label (ROLE)`` of the markers serving the plane definition's roles (or ``which``), for messages."""
    return tuple(f"{roles.label[r]} ({r})" for r in (markers.plane.roles() if which is None else which))


class Plane:
    """The sagittal plane of one frame (lab frame): ``rows`` (4, 3) are the origin (TubMid), the unit
    normal and the in-plane basis e_x, e_y."""

    __slots__ = ("rows",)

    def __init__(self, rows: np.ndarray) -> None:
        self.rows = rows

    origin = property(lambda self: self.rows[0])
    normal = property(lambda self: self.rows[1])
    e_x = property(lambda self: self.rows[2])
    e_y = property(lambda self: self.rows[3])

    def to_lab(self, xy: np.ndarray, out_of_plane: np.ndarray | float = 0.0) -> np.ndarray:
        """Lab points from in-plane coordinates and distances from the plane (inverse of Eq. 5.1)."""
        xy = np.asarray(xy, float)
        return (self.origin + xy[..., :1] * self.e_x + xy[..., 1:2] * self.e_y
                + np.asarray(out_of_plane, float)[..., None] * self.normal)

    def height(self, xy: np.ndarray, out_of_plane: np.ndarray) -> np.ndarray:
        """Lab z of points given in the plane (for potential energies)."""
        return (self.origin[2] + xy[..., 0] * self.e_x[2] + xy[..., 1] * self.e_y[2]
                + out_of_plane * self.normal[2])

    def circle(self, centre: np.ndarray, radius: float, n: int = 36) -> np.ndarray:
        """(n+1, 3) closed circle of ``radius`` about a lab point, in the plane (wheel, pushrim)."""
        a = np.linspace(0.0, 2 * np.pi, n + 1)
        return centre + radius * (np.cos(a)[:, None] * self.e_x + np.sin(a)[:, None] * self.e_y)


class Projected(NamedTuple):
    """One processed frame: filtered lab positions and every marker in the sagittal plane."""

    filtered: np.ndarray        # (n, 3) m, NaN where unavailable
    valid: np.ndarray           # (n,) bool: finite in-plane coordinates
    status: np.ndarray          # (n,) StreamingGapFiller status (MEASURED/HELD/BRIDGED/MISSING)
    plane: Plane
    xy: np.ndarray              # (n, 2) in-plane coordinates about TubMid
    out_of_plane: np.ndarray    # (n,) signed distance from the plane


def gap_segments(markers: MarkerSet, roles: RoleMap) -> list[list[int]]:
    """Marker indices of each rigid segment with at least four markers (for bridging gaps)."""
    segs = [[roles.index[r] for r in members if roles.has(r)] for members in markers.segments.values()]
    return [s for s in segs if len(s) >= 4]


class ProjectionStream:
    """Gap handling, causal filter, plane and projection with explicit state; no ROS.

    ``fast=False`` keeps every frame on the numpy classes (the reference the compiled path is
    tested against).
    """

    def __init__(self, markers: MarkerSet, roles: RoleMap, n_markers: int, *, rate: float, cutoff: float,
                 max_gap: int, gap_mode: str, fast: bool = True, jumps: JumpOptions = JumpOptions(),
                 labels: tuple[str, ...] | None = None) -> None:
        self.markers = markers
        names = {roles.index[r]: roles.label[r] for r in roles.index}
        self.jumps = JumpStream(labels or tuple(names.get(k, f"marker {k}") for k in range(n_markers)), rate,
                                options=jumps, record=False)   # every frame, before the gaps and the fast path
        self.gaps = StreamingGapFiller(n_markers, max_gap, gap_mode, gap_segments(markers, roles))
        self.filter = StreamingButterworth(n_markers, rate, cutoff)
        self._plane_idx = plane_rows(markers, roles)
        self._plane_labels = plane_labels(markers, roles)
        self._reference = np.asarray(markers.horizon_reference, float)
        self._reference_unit = self._reference / np.linalg.norm(self._reference)
        sos = self.filter.design.sos
        self._b, self._a = np.ascontiguousarray(sos[:, :3]), np.ascontiguousarray(sos[:, 4:])
        self.fast = fast and markers.plane.kind == "trunk"   # the compiled kernel knows the trunk plane only
        self._started = False      # every filter channel started: a measured frame can take the fast path
        self._measured = np.zeros(n_markers, dtype=int)       # the status of a common frame (read-only, shared)
        self._measured.flags.writeable = False
        if fast:
            fastframe.compile_projection()

    def step(self, positions: np.ndarray, valid: np.ndarray) -> Projected:
        """One frame (z-up lab positions in chain order): gaps, filter, plane (5.2), Eq. 5.1."""
        valid, no_fill = self.jumps.step(positions, valid)
        if self.fast and self._started:
            out = self._common(np.asarray(positions, dtype=np.float64), valid)
            if out is not None:
                return out
        x, ok, status = self.gaps.step(positions, valid, no_fill)
        y = self.filter.step(x, ok)
        self._started = bool(self.filter.started.all())
        p = plane_of(self.markers, y[self._plane_idx], self._plane_labels)
        v = y - p.origin
        xy, oop = v @ np.array([p.e_x, p.e_y]).T, v @ p.normal
        ok = ok & np.isfinite(xy).all(axis=1)
        return Projected(y, ok, status, Plane(np.stack([p.origin, p.normal, p.e_x, p.e_y])), xy, oop)

    def _common(self, x: np.ndarray, valid: np.ndarray) -> Projected | None:
        n = len(x)
        y, xy, oop = np.empty((n, 3)), np.empty((n, 2)), np.empty(n)
        plane, ok = np.empty((4, 3)), np.empty(n, dtype=bool)
        along = fastframe.filter_project_common(x, valid, self._b, self._a, self.filter.state, self._plane_idx,
                                                self._reference_unit, y, xy, oop, plane, ok)
        if along == fastframe.NOT_COMMON:
            return None
        self.gaps.pass_through(x)
        if abs(along) < MIN_REFERENCE_ALIGNMENT:
            check_reference_alignment(along, self._reference)
        return Projected(y, ok, self._measured, Plane(plane), xy, oop)


def height(plane: SagittalPlane, xy: np.ndarray, out_of_plane: np.ndarray) -> np.ndarray:
    """Offline form of :meth:`Plane.height`: lab z of points (n, 2) given in the per-frame plane."""
    return (plane.origin[:, 2] + xy[:, 0] * plane.e_x[:, 2] + xy[:, 1] * plane.e_y[:, 2]
            + out_of_plane * plane.normal[:, 2])


def project(filtered: np.ndarray, markers: MarkerSet, roles: RoleMap) -> tuple[SagittalPlane, np.ndarray, np.ndarray]:
    """Offline form of the plane stage: the plane per frame and every marker's in-plane
    coordinates (n, m, 2) and distance from it (n, m) (5.2, Eq. 5.1)."""
    p = plane_of(markers, filtered[:, plane_rows(markers, roles)], plane_labels(markers, roles))
    v = filtered - p.origin[:, None, :]
    local = np.stack([np.einsum("fmk,fk->fm", v, e) for e in (p.e_x, p.e_y, p.normal)], axis=-1)
    return p, local[..., :2], local[..., 2]
