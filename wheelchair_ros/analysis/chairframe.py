"""The chair's own frame from three chair markers, and the chair's plane of symmetry (issue 13).

A session without trunk markers (no C7/L5, thesis 5.2 needs them) still has markers fixed to the
chair: two at the rear, one on each side, and one at the front on the chair's midline. They give
a frame rigidly attached to the chair, per frame:

* origin ``o`` = midpoint of the rear markers;
* ``e_y`` = unit(rear_left - rear_right): to the chair's (and athlete's) left;
* ``e_x`` = the component of ``front - o`` orthogonal to ``e_y``, normalised: forward along the
  chair. It is rigid with the chair, not levelled: a chair whose front marker sits lower than its
  rear ones has ``e_x`` pitched down (:attr:`ChairFrame.pitch`);
* ``e_z`` = ``e_x`` x ``e_y``: up, so (x, y, z) is right-handed.

A wheel hub is fixed in this frame, so a hub fitted to the hand path (:mod:`hubfit`) is fitted in
chair coordinates ``(x, z)`` -- the chair's sagittal coordinates -- and carried back to the lab by
:meth:`ChairFrame.to_lab`. The chair's plane of symmetry (:func:`symmetry_plane`) has normal
``e_y`` and passes through ``o``, optionally moved along ``e_y`` to the analysed side.

Checked: coincident rear markers, a front marker on the rear markers' line, and a frame whose
``e_z`` points down in the lab (two rear labels swapped, or the front label on a marker behind the
rear ones): each a :class:`~wheelchair_ros.analysis.errors.AnalysisError` naming the labels. All
functions broadcast over leading axes ((3,) one frame or (n, 3) a trial); NaN frames stay NaN and
are skipped by the checks. SI units (metres, radians).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.analysis.sagittal import LAB_UP, SagittalPlane, _cross, _dot, _unit, plane_from_normal

MIN_REAR_SPAN = 0.05      # m: rear markers closer than this cannot give the lateral axis
MIN_FRONT_REACH = 0.10    # m: the front marker this close to the rear line cannot give forward
KTK_LABELS = ("WheelchairRearR", "WheelchairRearL", "WheelchairFront")   # the Kinetics Toolkit chair


@dataclass(frozen=True)
class ChairFrame:
    """Origin and unit axes of the chair frame in the lab, per frame ((..., 3) each)."""

    origin: np.ndarray
    e_x: np.ndarray     # forward
    e_y: np.ndarray     # left
    e_z: np.ndarray     # up (e_x x e_y)

    def to_chair(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) chair coordinates (x forward, y left, z up) of lab points."""
        v = np.asarray(points, float) - self.origin
        return np.stack([_dot(v, self.e_x), _dot(v, self.e_y), _dot(v, self.e_z)], axis=-1)

    def to_lab(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) lab points from chair coordinates (e.g. a fixed hub, (3,), into every frame)."""
        p = np.asarray(points, float)
        return self.origin + p[..., :1] * self.e_x + p[..., 1:2] * self.e_y + p[..., 2:3] * self.e_z

    def sagittal(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) chair-sagittal coordinates ``(x, z)`` of lab points: the frame the hub is fixed in."""
        c = self.to_chair(points)
        return c[..., [0, 2]]

    @property
    def pitch(self) -> np.ndarray:
        """Angle of ``e_x`` above the lab horizontal (rad; negative: the front is lower)."""
        return np.arcsin(np.clip(self.e_x[..., 2], -1.0, 1.0))


def chair_frame(rear_right: np.ndarray, rear_left: np.ndarray, front: np.ndarray, *,
                labels: tuple[str, str, str] = ("rear right", "rear left", "front"),
                up: np.ndarray = LAB_UP) -> ChairFrame:
    """The chair frame from its three markers (lab, z-up), per frame (see module docstring).

    ``labels`` name the three markers in messages. Raises :class:`AnalysisError` when the rear
    markers are under :data:`MIN_REAR_SPAN` apart, the front marker is within
    :data:`MIN_FRONT_REACH` of their line, or ``e_z`` points below the lab horizontal (the labels
    look swapped) -- in any frame where all three are finite.
    """
    rr, rl, fr = (np.asarray(p, float) for p in (rear_right, rear_left, front))
    origin = 0.5 * (rr + rl)
    lateral = rl - rr
    span = np.sqrt(_dot(lateral, lateral))
    _require(span, MIN_REAR_SPAN, f"the rear markers {labels[0]!r} and {labels[1]!r} are {{worst:.3f}} m apart "
             f"(need {MIN_REAR_SPAN} m) {{where}}: they cannot give the chair's lateral axis; check the labels")
    e_y = _unit(lateral)
    ahead = fr - origin
    ahead = ahead - _dot(ahead, e_y)[..., None] * e_y
    reach = np.sqrt(_dot(ahead, ahead))
    _require(reach, MIN_FRONT_REACH, f"the front marker {labels[2]!r} is {{worst:.3f}} m from the line through "
             f"the rear markers (need {MIN_FRONT_REACH} m) {{where}}: it cannot give the chair's forward axis")
    e_x = _unit(ahead)
    e_z = _cross(e_x, e_y)
    upness = _dot(e_z, np.asarray(up, float))
    down = np.isfinite(upness) & (upness < 0)
    if down.any():
        frames = np.flatnonzero(np.atleast_1d(down))
        raise AnalysisError(
            f"chair frame: forward ({labels[2]!r} ahead of the rear markers' midpoint) x left ({labels[0]!r} -> "
            f"{labels[1]!r}) points down in {frames.size} frame(s) (first index {frames[0]}): {labels[0]!r} and "
            f"{labels[1]!r} look swapped ({labels[0]!r} is on the chair's left), or {labels[2]!r} labels a marker "
            f"behind the rear ones; swap the two rear labels in the marker set")
    return ChairFrame(origin=origin, e_x=e_x, e_y=e_y, e_z=e_z)


def _require(value: np.ndarray, minimum: float, text: str) -> None:
    value = np.atleast_1d(value)
    bad = np.isfinite(value) & (value < minimum)
    if bad.any():
        frames = np.flatnonzero(bad)
        raise AnalysisError("chair frame: " + text.format(
            worst=float(value[bad].min()), where=f"in {frames.size} frame(s) (first index {frames[0]})"))


def symmetry_plane(frame: ChairFrame, *, side: str = "L", offset: float = 0.0,
                   horizon_reference: np.ndarray = (-1.0, 0.0, 0.0), up: np.ndarray = LAB_UP) -> SagittalPlane:
    """The chair's plane of symmetry as a :class:`SagittalPlane` (the chain's plane, thesis 5.2's role).

    Normal ``e_y`` (to the left, as :func:`~wheelchair_ros.analysis.sagittal.sagittal_plane`
    orients it), through the origin moved ``offset`` metres (>= 0) towards the analysed ``side``
    ("L": +e_y, "R": -e_y). The in-plane basis follows the chain's convention: ``e_y`` the lab
    vertical with its normal component removed, ``e_x`` perpendicular to it on the side of
    ``horizon_reference``. The offset moves the plane, not the in-plane coordinates of a point:
    it changes only projected lab points (Eq. 5.1) and signed distances from the plane.
    """
    if side not in ("L", "R"):
        raise AnalysisError(f"chair plane: side must be 'L' or 'R', got {side!r}")
    if not (np.isfinite(offset) and offset >= 0):
        raise AnalysisError(f"chair plane: offset must be a distance >= 0 in metres towards the analysed side, "
                            f"got {offset!r}")
    n = frame.e_y
    return plane_from_normal(frame.origin + (offset if side == "L" else -offset) * n, n, horizon_reference, up)
