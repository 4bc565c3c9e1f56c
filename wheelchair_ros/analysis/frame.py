"""One frame's sagittal geometry and planar angles in plain Python floats.

The streaming chain handles one frame of ~18 markers at a time, where numpy's per-call overhead
costs more than the arithmetic. :func:`frame_geometry` evaluates, for a single frame, exactly the
formulas of :func:`sagittal.sagittal_plane`, :func:`sagittal.planar` (Eq. 5.1-5.2),
:mod:`angles` (Eq. 5.3-5.4, joint centres, wheel angles) with ``math``; the tests check it against
the vectorised functions to 1e-12.
"""

from __future__ import annotations

import math
from typing import Sequence

Vec = Sequence[float]

ROW_ORDER = ("LTUB", "RTUB", "C7", "L5", "TUB", "LEP", "MEP", "RAD", "ULN", "HUB", "RIM")


def _sub(a: Vec, b: Vec) -> list[float]:
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _unit(a: Vec) -> list[float]:
    n = math.sqrt(_dot(a, a))
    return [a[0] / n, a[1] / n, a[2] / n] if n > 0 else [math.nan] * 3


def _mid(a: Vec, b: Vec) -> list[float]:
    return [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]


def _angle2(a: Vec, b: Vec) -> float:
    return math.atan2(abs(a[0] * b[1] - a[1] * b[0]), a[0] * b[0] + a[1] * b[1])


def frame_plane(ltub: Vec, rtub: Vec, c7: Vec, l5: Vec, horizon_reference: Vec = (-1.0, 0.0, 0.0)
                ) -> tuple[list[float], list[float], list[float], list[float]]:
    """One frame's sagittal plane (5.2 step 1): origin TubMid, unit normal toward the left,
    in-plane basis e_x (toward ``horizon_reference``), e_y (lab vertical in the plane).

    The formulas of :func:`sagittal.sagittal_plane` for one frame, without its check that
    ``horizon_reference`` is not perpendicular to the plane's horizontal (callers check
    ``abs(dot(e_x, reference))`` themselves).
    """
    origin = _mid(ltub, rtub)
    n = _cross(_sub(c7, origin), _sub(l5, origin))
    if _dot(n, _sub(ltub, rtub)) < 0:
        n = [-n[0], -n[1], -n[2]]
    n = _unit(n)
    e_y = _unit([-n[2] * n[0], -n[2] * n[1], 1.0 - n[2] * n[2]])
    e_x = _cross(e_y, n)
    if _dot(e_x, horizon_reference) < 0:
        e_x = [-e_x[0], -e_x[1], -e_x[2]]
    return origin, n, e_x, e_y


def frame_geometry(rows: Sequence[Vec], horizon_reference: Vec = (-1.0, 0.0, 0.0),
                   wheel_axis: Vec | None = None) -> tuple[dict[str, tuple[float, float]], dict[str, float], float]:
    """Planar points, angles and the shoulder height of one frame.

    ``rows`` holds lab points in ``ROW_ORDER`` (the analysed side's TUB ... HUB, then RIM if
    present). Returns ``(points, angles, shoulder_height)``: planar shoulder/elbow/wrist/hub/l5,
    the angles theta_up, theta_fore, wheel_contact_angle, shoulder_angle, elbow_angle,
    pushrim_contact_angle
    (and wheel_angle with a rim marker; about ``wheel_axis``, default the sagittal normal).
    """
    ltub, rtub, c7, l5, tub, lep, mep, rad, uln, hub = rows[:10]
    origin, n, e_x, e_y = frame_plane(ltub, rtub, c7, l5, horizon_reference)

    def flat(p: Vec) -> tuple[float, float]:
        v = _sub(p, origin)
        return (_dot(v, e_x), _dot(v, e_y))

    elbow, wrist = _mid(lep, mep), _mid(rad, uln)
    sh, el, wr, hb = flat(tub), flat(elbow), flat(wrist), flat(hub)
    pts = {"shoulder": sh, "elbow": el, "wrist": wr, "hub": hb, "l5": flat(l5)}
    ang = {"theta_up": math.atan2(el[1] - sh[1], el[0] - sh[0]),
           "theta_fore": math.atan2(wr[1] - el[1], wr[0] - el[0]),
           "wheel_contact_angle": math.atan2(hb[1] - wr[1], hb[0] - wr[0]),
           "shoulder_angle": _angle2((pts["l5"][0] - sh[0], pts["l5"][1] - sh[1]), (el[0] - sh[0], el[1] - sh[1])),
           "elbow_angle": _angle2((sh[0] - el[0], sh[1] - el[1]), (wr[0] - el[0], wr[1] - el[1])),
           "pushrim_contact_angle": _angle2((el[0] - wr[0], el[1] - wr[1]), (hb[0] - wr[0], hb[1] - wr[1]))}
    if len(rows) > 10:
        axis = n if wheel_axis is None else wheel_axis
        d = _dot(e_x, axis)
        u = _unit([e_x[0] - d * axis[0], e_x[1] - d * axis[1], e_x[2] - d * axis[2]])
        v = _cross(axis, u)
        if _dot(v, e_y) < 0:
            v = [-v[0], -v[1], -v[2]]
        rel = _sub(rows[10], hub)
        ang["wheel_angle"] = math.atan2(_dot(rel, v), _dot(rel, u))
    return pts, ang, tub[2]
