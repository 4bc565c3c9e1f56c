"""The streaming chain's per-frame arithmetic as compiled kernels (numba): the 1 kHz fast path.

Two kernels, one per stage run, each the same arithmetic as the numpy form it stands behind
(the tests compare them to 1e-12):

* :func:`filter_project_common` -- filter, plane and projection of a common frame
  (:class:`~wheelchair_ros.analysis.projection.ProjectionStream`);
* :func:`kinematics_frame` -- angles, rates and energies of any frame
  (:class:`~wheelchair_ros.analysis.kinematics.KinematicsStream`).

A *common* frame has every marker measured and every filter channel started: the gap filler
passes it through unchanged and the Butterworth is a plain DF2T update. For such a frame
:func:`filter_project_common` does, in one call and with the same arithmetic as the numpy
classes, the update of :class:`~wheelchair_ros.analysis.filters.StreamingButterworth`'s state,
the sagittal plane of the filtered frame (:func:`~wheelchair_ros.analysis.sagittal.sagittal_plane`,
thesis 5.2) and every marker's in-plane coordinates and distance from the plane (Eq. 5.1). Any
other frame (a gap, a restart) goes through the numpy classes; the tests run both over trials with
gaps and compare them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


NOT_COMMON = -2.0      # filter_project_common's answer for a frame that is not common (below any cosine)


@njit(cache=True)
def _unit(v0: float, v1: float, v2: float):
    n = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if n > 0:
        return v0 / n, v1 / n, v2 / n
    return math.nan, math.nan, math.nan


@njit(cache=True)
def filter_project_common(x, valid, b, a, z, plane_idx, reference, y, xy, oop, plane, ok) -> float:
    """Filter, plane and projection of one common frame. Returns the cosine between e_x and the
    (unit) ``reference``, or :data:`NOT_COMMON` (and nothing changed) if a marker is not ``valid``
    or ``x`` holds a non-finite value.

    ``x`` (n, 3) raw positions; ``b`` (s, 3), ``a`` (s, 2) the second-order sections (a0 = 1);
    ``z`` (s, 2, n, 3) the filter state, updated in place; ``plane_idx`` rows of LTUB, RTUB, C7, L5;
    ``reference`` the unit horizon reference (3,). Outputs: ``y`` (n, 3) filtered positions, ``xy``
    (n, 2) coordinates along e_x, e_y about TubMid and ``oop`` (n,) along the normal, ``plane``
    (4, 3) origin, normal, e_x, e_y, ``ok`` (n,) finite in-plane coordinates.
    """
    n = x.shape[0]
    for i in range(n):
        if not valid[i]:
            return NOT_COMMON
        for j in range(3):
            if not math.isfinite(x[i, j]):
                return NOT_COMMON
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
        xy[i, 0] = v0 * x0 + v1 * x1 + v2 * x2
        xy[i, 1] = v0 * y0 + v1 * y1 + v2 * y2
        oop[i] = v0 * n0 + v1 * n1 + v2 * n2
        ok[i] = math.isfinite(xy[i, 0]) and math.isfinite(xy[i, 1])
    return x0 * reference[0] + x1 * reference[1] + x2 * reference[2]


@njit(cache=True)
def _horizon(p0, p1, d0, d1):
    return math.atan2(d1 - p1, d0 - p0)


@njit(cache=True)
def _between(a0, a1, b0, b1):
    return math.atan2(abs(a0 * b1 - a1 * b0), a0 * b0 + a1 * b1)


@njit(cache=True)
def kinematics_frame(xy, valid, oop, plane, rows, state, past_heights, k, lag, dt, c, ang, pts, rates, energies) -> bool:
    """Angles, rates and energies of frame ``k`` (0-based); True when rates exist (from frame 2
    with central differences, ``lag`` 1; from frame 1 with backward ones, ``lag`` 0).

    ``xy`` (n, 2) in-plane coordinates, ``valid`` (n,) and ``oop`` (n,) distances from the plane of
    every marker, ``plane`` (4, 3) origin, normal, e_x, e_y; ``rows`` (8,) the rows of TUB, LEP,
    MEP, RAD, ULN, HUB, L5, RIM (-1: absent; absent or invalid rows read as NaN). State, updated in place: ``state`` (3, 7) continuous
    angles of frames k-2, k-1, k; ``past_heights`` (3, 2) the lab z of TUB and HUB in the same
    frames. ``c``: the constants of :func:`~wheelchair_ros.analysis.kinematics.energy_constants`.
    Outputs: ``ang`` (7,) this frame's angles, ``pts`` (5, 2) planar shoulder, elbow, wrist, hub,
    L5; ``rates`` (7,) and ``energies`` (3, 3) of frame k - lag.
    """
    xy8 = np.empty((8, 2))
    for j in range(8):
        r = rows[j]
        use = r >= 0 and valid[r]
        xy8[j, 0] = xy[r, 0] if use else math.nan
        xy8[j, 1] = xy[r, 1] if use else math.nan
    for j in range(2):
        past_heights[0, j], past_heights[1, j] = past_heights[1, j], past_heights[2, j]
        r = rows[5 * j]
        past_heights[2, j] = (plane[0, 2] + xy8[5 * j, 0] * plane[2, 2] + xy8[5 * j, 1] * plane[3, 2]
                              + oop[r] * plane[1, 2])
    sh0, sh1 = xy8[0, 0], xy8[0, 1]
    el0, el1 = 0.5 * (xy8[1, 0] + xy8[2, 0]), 0.5 * (xy8[1, 1] + xy8[2, 1])
    wr0, wr1 = 0.5 * (xy8[3, 0] + xy8[4, 0]), 0.5 * (xy8[3, 1] + xy8[4, 1])
    hb0, hb1 = xy8[5, 0], xy8[5, 1]
    l50, l51 = xy8[6, 0], xy8[6, 1]
    pts[0, 0], pts[0, 1], pts[1, 0], pts[1, 1] = sh0, sh1, el0, el1
    pts[2, 0], pts[2, 1], pts[3, 0], pts[3, 1] = wr0, wr1, hb0, hb1
    pts[4, 0], pts[4, 1] = l50, l51
    ang[0] = _horizon(sh0, sh1, el0, el1)
    ang[1] = _horizon(el0, el1, wr0, wr1)
    ang[2] = _horizon(hb0, hb1, xy8[7, 0], xy8[7, 1])
    ang[3] = _between(l50 - sh0, l51 - sh1, el0 - sh0, el1 - sh1)
    ang[4] = _between(sh0 - el0, sh1 - el1, wr0 - el0, wr1 - el1)
    ang[5] = _between(el0 - wr0, el1 - wr1, hb0 - wr0, hb1 - wr1)
    ang[6] = _horizon(wr0, wr1, hb0, hb1)
    for j in range(3):                       # continuous from frame to frame (CONTINUOUS)
        prev = state[2, j]
        if math.isfinite(prev):
            ang[j] = prev + (ang[j] - prev + math.pi) % (2 * math.pi) - math.pi
    for j in range(7):
        state[0, j], state[1, j], state[2, j] = state[1, j], state[2, j], ang[j]
    if k < 2 * lag + (1 - lag):
        return False
    r = 2 - lag
    for j in range(7):
        if lag:
            rates[j] = (state[2, j] - state[0, j]) / (2.0 * dt)
        else:
            rates[j] = (state[2, j] - state[1, j]) / dt
    m_up, z_up, l_up, m_fo, z_fo, g, c_wheel_v, c_wheel_t = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    th_up, th_fo, w_up, w_fo = state[r, 0], state[r, 1], rates[0], rates[1]
    h, h_hub = past_heights[r, 0], past_heights[r, 1]
    energies[0, 0] = m_up * g * (h + z_up * math.sin(th_up))
    energies[0, 1] = 0.5 * m_up * z_up ** 2 * w_up ** 2
    energies[0, 2] = 0.0
    energies[1, 0] = m_fo * g * (h + l_up * math.sin(th_up) + z_fo * math.sin(th_fo))
    energies[1, 1] = 0.5 * m_fo * (z_fo ** 2 * w_fo ** 2 + l_up ** 2 * w_up ** 2
                                   + 2 * l_up * z_fo * math.cos(th_up - th_fo) * w_up * w_fo)
    energies[1, 2] = 0.0
    energies[2, 0] = c_wheel_v * h_hub
    energies[2, 1] = 0.0
    energies[2, 2] = c_wheel_t * rates[2] ** 2
    return True


def compile_projection() -> None:
    """Compile (or load from numba's cache) the projection kernel before a stream starts, for frames
    held in writable arrays and read-only ones straight from a message buffer."""
    n = 4
    readonly = np.zeros((n, 3))
    readonly.flags.writeable = False
    for x in (np.zeros((n, 3)), readonly):
        filter_project_common(x, np.ones(n, dtype=np.bool_), np.zeros((1, 3)), np.zeros((1, 2)),
                              np.zeros((1, 2, n, 3)), np.arange(4), np.array([-1.0, 0.0, 0.0]), np.empty((n, 3)),
                              np.empty((n, 2)), np.empty(n), np.empty((4, 3)), np.empty(n, dtype=np.bool_))


def compile_kinematics() -> None:
    """Compile (or load from numba's cache) the kinematics kernel (C-contiguous, writable arrays)."""
    n = 4
    kinematics_frame(np.zeros((n, 2)), np.ones(n, dtype=np.bool_), np.zeros(n), np.zeros((4, 3)),
                     np.zeros(8, dtype=np.int64), np.zeros((3, 7)), np.zeros((3, 2)), 0, 1, 0.01, np.zeros(8),
                     np.empty(7), np.empty((5, 2)), np.empty(7), np.empty((3, 3)))
