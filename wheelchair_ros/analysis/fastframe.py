"""One common frame of the streaming chain as a compiled kernel (numba): the 1 kHz fast path.

A *common* frame has every marker measured and every filter channel started: the gap filler
passes it through unchanged and the Butterworth is a plain DF2T update. For such a frame
:func:`filter_project_common` does, in one call and with the same arithmetic as the numpy
classes, the update of :class:`~wheelchair_ros.analysis.filters.StreamingButterworth`'s state,
the sagittal plane of the filtered frame (:func:`~wheelchair_ros.analysis.frame.frame_plane`,
thesis 5.2) and every marker's in-plane coordinates and distance from the plane (Eq. 5.1). Any
other frame (a gap, a restart) goes through the numpy classes; the tests run both over trials with
gaps and compare them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _unit(v0: float, v1: float, v2: float):
    n = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if n > 0:
        return v0 / n, v1 / n, v2 / n
    return math.nan, math.nan, math.nan


@njit(cache=True)
def filter_project_common(x, b, a, z, plane_idx, reference, y, local, plane, ok) -> bool:
    """Filter, plane and projection of one common frame; False (and nothing changed) if ``x``
    holds a non-finite value.

    ``x`` (n, 3) raw positions; ``b`` (s, 3), ``a`` (s, 2) the second-order sections (a0 = 1);
    ``z`` (s, 2, n, 3) the filter state, updated in place; ``plane_idx`` rows of LTUB, RTUB, C7, L5;
    ``reference`` the horizon reference (3,). Outputs: ``y`` (n, 3) filtered positions, ``local``
    (n, 3) coordinates along e_x, e_y and the normal about TubMid, ``plane`` (4, 3) origin,
    normal, e_x, e_y, ``ok`` (n,) finite in-plane coordinates.
    """
    n = x.shape[0]
    for i in range(n):
        for j in range(3):
            if not math.isfinite(x[i, j]):
                return False
    for i in range(n):
        for j in range(3):
            v = x[i, j]
            for s in range(b.shape[0]):
                out = b[s, 0] * v + z[s, 0, i, j]
                z[s, 0, i, j] = b[s, 1] * v - a[s, 0] * out + z[s, 1, i, j]
                z[s, 1, i, j] = b[s, 2] * v - a[s, 1] * out
                v = out
            y[i, j] = v
    lt, rt, c7, l5 = y[plane_idx[0]], y[plane_idx[1]], y[plane_idx[2]], y[plane_idx[3]]
    o0, o1, o2 = 0.5 * (lt[0] + rt[0]), 0.5 * (lt[1] + rt[1]), 0.5 * (lt[2] + rt[2])
    p0, p1, p2 = c7[0] - o0, c7[1] - o1, c7[2] - o2
    q0, q1, q2 = l5[0] - o0, l5[1] - o1, l5[2] - o2
    n0, n1, n2 = p1 * q2 - p2 * q1, p2 * q0 - p0 * q2, p0 * q1 - p1 * q0
    if n0 * (lt[0] - rt[0]) + n1 * (lt[1] - rt[1]) + n2 * (lt[2] - rt[2]) < 0:
        n0, n1, n2 = -n0, -n1, -n2
    n0, n1, n2 = _unit(n0, n1, n2)
    y0, y1, y2 = _unit(-n2 * n0, -n2 * n1, 1.0 - n2 * n2)
    x0, x1, x2 = y1 * n2 - y2 * n1, y2 * n0 - y0 * n2, y0 * n1 - y1 * n0
    if x0 * reference[0] + x1 * reference[1] + x2 * reference[2] < 0:
        x0, x1, x2 = -x0, -x1, -x2
    plane[0, 0], plane[0, 1], plane[0, 2] = o0, o1, o2
    plane[1, 0], plane[1, 1], plane[1, 2] = n0, n1, n2
    plane[2, 0], plane[2, 1], plane[2, 2] = x0, x1, x2
    plane[3, 0], plane[3, 1], plane[3, 2] = y0, y1, y2
    for i in range(n):
        v0, v1, v2 = y[i, 0] - o0, y[i, 1] - o1, y[i, 2] - o2
        local[i, 0] = v0 * x0 + v1 * x1 + v2 * x2
        local[i, 1] = v0 * y0 + v1 * y1 + v2 * y2
        local[i, 2] = v0 * n0 + v1 * n1 + v2 * n2
        ok[i] = math.isfinite(local[i, 0]) and math.isfinite(local[i, 1])
    return True


def compile_now() -> None:
    """Compile (or load from numba's cache) before a stream starts, not at its first frame."""
    n = 4
    readonly = np.zeros((n, 3))
    readonly.flags.writeable = False          # frames read straight from a message buffer are read-only
    for x in (np.zeros((n, 3)), readonly):
        filter_project_common(x, np.zeros((1, 3)), np.zeros((1, 2)), np.zeros((1, 2, n, 3)), np.arange(4),
                              np.array([-1.0, 0.0, 0.0]), np.empty((n, 3)), np.empty((n, 3)), np.empty((4, 3)),
                              np.empty(n, dtype=np.bool_))
