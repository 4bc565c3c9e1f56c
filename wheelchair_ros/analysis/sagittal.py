"""The athlete's sagittal plane and projection into it (thesis 3.2.2, 5.2, Eq. 5.1).

The plane passes through TubMid (the mean of the two tubercle markers), C7 and L5; its normal is
(C7 - TubMid) x (L5 - TubMid), oriented here toward the athlete's left (toward LTUB - RTUB).
Planar coordinates use an in-plane basis: ``e_y`` is the lab vertical with its normal component
removed, ``e_x`` is perpendicular to it in the plane on the side of ``horizon_reference`` (the lab
direction horizon angle 0 points along, backwards: Eq. 5.2 measures from the lab's -x axis with the
athlete facing +x; the sign convention and its check: :mod:`signs`). With an
untilted plane (normal along the lab y axis) angles in this basis equal Eq. 5.2 exactly; with a
tilted plane they stay true in-plane angles where Eq. 5.2 would mix in the tilt.

All functions broadcast over leading axes, so one frame ((3,) arrays) or a whole trial
((n_frames, 3)) go through the same code: that is the streaming form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wheelchair_ros.analysis.errors import AnalysisError

LAB_UP = np.array([0.0, 0.0, 1.0])
MIN_REFERENCE_ALIGNMENT = 0.1   # |cos| between horizon_reference and the plane's horizontal (84 deg)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a.ndim == 1 and b.ndim == 1:
        return a @ b
    return (a * b).sum(axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (cheaper than np.cross, above all for single frames)."""
    if a.ndim == 1 and b.ndim == 1:
        (a0, a1, a2), (b0, b1, b2) = a.tolist(), b.tolist()
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _unit(v: np.ndarray) -> np.ndarray:
    if v.ndim == 1:
        n = float(v @ v) ** 0.5
        return v / n if n > 0 else np.full(3, np.nan)
    n = np.sqrt(_dot(v, v))[..., None]
    return v / np.where(n > 0, n, np.nan)


@dataclass(frozen=True)
class SagittalPlane:
    """Plane origin (TubMid), unit normal (to the left) and in-plane basis, per frame."""

    origin: np.ndarray
    normal: np.ndarray
    e_x: np.ndarray
    e_y: np.ndarray


def sagittal_plane(ltub: np.ndarray, rtub: np.ndarray, c7: np.ndarray, l5: np.ndarray,
                   horizon_reference: np.ndarray = (-1.0, 0.0, 0.0), up: np.ndarray = LAB_UP) -> SagittalPlane:
    """Sagittal plane from the tubercles, C7 and L5 (5.2 step 1), per frame."""
    tubmid = 0.5 * (np.asarray(ltub, float) + np.asarray(rtub, float))
    n = _cross(c7 - tubmid, l5 - tubmid)
    left = np.sign(_dot(n, ltub - rtub))[..., None]
    return plane_from_normal(tubmid, _unit(n * np.where(left == 0, 1.0, left)), horizon_reference, up)


def lab_plane(normal: np.ndarray, horizon_reference: np.ndarray, offset: float = 0.0, *, shape: tuple = (),
              up: np.ndarray = LAB_UP) -> SagittalPlane:
    """A fixed plane with unit normal ``normal`` (z-up lab, to the athlete's left), ``offset`` m from
    the lab origin along it; broadcast to ``shape`` frames."""
    n = np.broadcast_to(_unit(np.asarray(normal, float)), tuple(shape) + (3,)).copy()
    return plane_from_normal(offset * n, n, horizon_reference, up)


def plane_from_normal(origin: np.ndarray, n: np.ndarray, horizon_reference: np.ndarray, up: np.ndarray = LAB_UP
                      ) -> SagittalPlane:
    """The plane's in-plane basis: e_y the lab vertical with its normal component removed, e_x
    perpendicular to it on the side of ``horizon_reference`` (checked against it, 5.2)."""
    up = np.asarray(up, float)
    e_y = _unit(up - _dot(up, n)[..., None] * n)
    e_x = _cross(e_y, n)
    ref = np.asarray(horizon_reference, float)
    along = _dot(e_x, ref / np.linalg.norm(ref))
    check_reference_alignment(along, ref)
    return SagittalPlane(origin=origin, normal=n, e_x=e_x * np.sign(along)[..., None], e_y=e_y)


def check_reference_alignment(along: np.ndarray | float, horizon_reference: np.ndarray) -> None:
    """Raise :class:`AnalysisError` when ``horizon_reference`` is too close to perpendicular to the
    plane's horizontal in some frame (``along``: cosine between them per frame; NaN frames skipped)."""
    along = np.abs(np.asarray(along, float))
    if not np.isfinite(along).any():
        return
    worst = float(np.nanmin(along))
    if worst < MIN_REFERENCE_ALIGNMENT:
        ref = tuple(np.asarray(horizon_reference, float).tolist())
        raise AnalysisError(f"horizon_reference {ref} is {np.degrees(np.arccos(worst)):.1f} deg from "
                            f"the sagittal plane's horizontal, so it cannot tell forward from backward (at most "
                            f"{np.degrees(np.arccos(MIN_REFERENCE_ALIGNMENT)):.0f} deg): set horizon_reference in the "
                            f"marker set to the lab direction opposite to the one the athlete faces (Eq. 5.2)")


def project(points: np.ndarray, plane: SagittalPlane) -> np.ndarray:
    """Eq. 5.1: x_sag = TubMid + v - (n.v) n with v = x - TubMid (n unit). Lab coordinates."""
    v = points - plane.origin
    return plane.origin + v - _dot(plane.normal, v)[..., None] * plane.normal


def planar(points: np.ndarray, plane: SagittalPlane) -> np.ndarray:
    """(..., 2) in-plane coordinates (along e_x, e_y) of points relative to TubMid.

    ``points`` may carry extra leading axes before the plane's (e.g. (k, 3) points of one frame).
    """
    v = points - plane.origin
    if plane.e_x.ndim == 1:             # one frame: a single (k, 3) @ (3, 2) product
        return v @ np.array([plane.e_x, plane.e_y]).T
    return np.stack([_dot(v, plane.e_x), _dot(v, plane.e_y)], axis=-1)
