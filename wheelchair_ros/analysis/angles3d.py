"""3D segment frames, Grood-Suntay joint angles and Euler xyz orientation (thesis 4.3, 4.5.2).

Segment frames (Table 4.4; the table is partly garbled in the source, so the general rule stated
with it is used: k along the segment's long axis, i anterior, j to the athlete's *left* on both
sides, i = j x k). Rotation matrices hold the axes as columns (i, j, k), lab coordinates:

* trunk: k from L5 to C7, j = the sagittal normal toward the left, i = j x k (anterior);
* upper arm: k from the elbow centre to the shoulder centre, j = the epicondyle line
  (LEP - MEP on the left side, MEP - LEP on the right) made perpendicular to k;
* forearm: k from the wrist centre to the elbow centre, j = the styloid line (RAD - ULN on the
  left, ULN - RAD on the right) made perpendicular to k.

Grood-Suntay (4.3.1): e1 = j_prox (flexion axis), e3 = k_dist, floating l = j_prox x k_dist. Flexion
alpha = atan2(l.k_prox, l.i_prox) (0 with aligned segments, positive = flexion); abduction
beta = -asin(j_prox.k_dist) (sign flipped on the right side so abduction is positive on both);
rotation gamma = atan2(l.j_dist, l.i_dist) (sign flipped on the right). The thesis's 3D elbow angle
("0 = full flexion, -180 = full extension") is alpha - 180 deg; the 2D elbow angle of Eq. 5.3 is
180 deg - alpha. ``gimbal`` flags frames with |j_prox.k_dist| > cos(GIMBAL_TOLERANCE), where l is
ill-defined.

Euler xyz (Eq. 4.9): E = R3(theta3) R2(theta2) R1(theta1) maps lab to segment coordinates, so
E = R^T for the column-axes matrix R. Angles are read off as theta1 = atan2(-r32, r33),
theta2 = asin(-r31), theta3 = atan2(-r21, r11) (r_ij of E).

Body angular velocity. Differentiating E of Eq. 4.9 as printed gives
omega_x' = th1' c2 c3 - th2' s3, omega_y' = -th1' c2 s3 - th2' c3, omega_z' = -th1' s2 + th3'
(derived with sympy in the tests). Eq. 4.11 as printed has the opposite sign on the th2' terms,
which belongs to the other sign convention for R2; the two disagree in the cross terms of the
rotational energy (4.13-4.14). :func:`body_angular_velocity` uses the form consistent with Eq. 4.9.

Orientation. Eq. 4.10 fits the markers of frame t to those of frame t+1 and reads Euler angles
off that *increment*; the increment's angles are about omega dt, not an orientation, so
differencing them (Eq. 4.12) does not give the Euler rates. Here every frame is instead fitted
against a *reference pose* (the markers' positions in the anatomical segment frame, from frames
where all markers are valid): :func:`orientation_from_reference` gives the segment's absolute
orientation, whose Euler angles are then differenced with Eq. 4.12.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wheelchair_ros.analysis.rigid import closest_rotation

GIMBAL_TOLERANCE = np.deg2rad(10.0)


def _xyz(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return v[..., 0], v[..., 1], v[..., 2]


def _dot(a: tuple, b: tuple) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: tuple, b: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def _frame(k: np.ndarray, j_hint: np.ndarray) -> np.ndarray:
    """Segment axes as columns (i, j, k) (Table 4.4): k the unit ``k``, j the unit part of
    ``j_hint`` normal to it, i = j x k.

    Component-wise over the frames (the same arithmetic as the vector form, without its
    per-call overheads)."""
    k = _xyz(k)
    kn = np.sqrt(_dot(k, k))
    k = (k[0] / kn, k[1] / kn, k[2] / kn)
    h = _xyz(j_hint)
    d = _dot(h, k)
    j = (h[0] - d * k[0], h[1] - d * k[1], h[2] - d * k[2])
    jn = np.sqrt(_dot(j, j))
    j = (j[0] / jn, j[1] / jn, j[2] / jn)
    i = _cross(j, k)
    out = np.empty(np.broadcast_shapes(k[0].shape, j[0].shape) + (3, 3))
    for col, axis in enumerate((i, j, k)):
        for row in range(3):
            out[..., row, col] = axis[row]
    return out


def trunk_frame(c7: np.ndarray, l5: np.ndarray, left_normal: np.ndarray) -> np.ndarray:
    """Trunk axes (Table 4.4): k L5 -> C7, j toward the left (sagittal normal), i anterior."""
    return _frame(c7 - l5, left_normal)


def upper_arm_frame(shoulder: np.ndarray, lep: np.ndarray, mep: np.ndarray, side: str) -> np.ndarray:
    """Upper-arm axes: k elbow -> shoulder, j along the epicondyles toward the left."""
    elbow = 0.5 * (lep + mep)
    lateral = lep - mep if side == "L" else mep - lep
    return _frame(shoulder - elbow, lateral)


def forearm_frame(lep: np.ndarray, mep: np.ndarray, rad: np.ndarray, uln: np.ndarray, side: str) -> np.ndarray:
    """Forearm axes: k wrist -> elbow, j along the styloids (radius lateral) toward the left."""
    elbow, wrist = 0.5 * (lep + mep), 0.5 * (rad + uln)
    lateral = rad - uln if side == "L" else uln - rad
    return _frame(elbow - wrist, lateral)


@dataclass(frozen=True)
class JointAngles:
    """Grood-Suntay angles (radians) per frame and the gimbal-lock flag."""

    flexion: np.ndarray
    abduction: np.ndarray
    rotation: np.ndarray
    gimbal: np.ndarray


def grood_suntay(prox: np.ndarray, dist: np.ndarray, side: str = "L") -> JointAngles:
    """Joint angles between proximal and distal segment frames (4.3.1; see module docstring)."""
    i_p, j_p, k_p = _xyz(prox[..., :, 0]), _xyz(prox[..., :, 1]), _xyz(prox[..., :, 2])
    i_d, j_d, k_d = _xyz(dist[..., :, 0]), _xyz(dist[..., :, 1]), _xyz(dist[..., :, 2])
    cos_b = np.clip(_dot(j_p, k_d), -1.0, 1.0)
    l_raw = _cross(j_p, k_d)
    gimbal = np.abs(cos_b) > np.cos(GIMBAL_TOLERANCE)
    norm = np.sqrt(_dot(l_raw, l_raw))
    norm = np.where(norm > 0, norm, np.nan)
    l = (l_raw[0] / norm, l_raw[1] / norm, l_raw[2] / norm)
    flexion = np.arctan2(_dot(l, k_p), _dot(l, i_p))
    sign = 1.0 if side == "L" else -1.0
    abduction = -sign * np.arcsin(cos_b)
    rotation = sign * np.arctan2(_dot(l, j_d), _dot(l, i_d))
    return JointAngles(flexion=flexion, abduction=abduction, rotation=rotation, gimbal=gimbal)


def euler_matrix(theta: np.ndarray) -> np.ndarray:
    """E(theta1, theta2, theta3) of Eq. 4.9 (lab -> segment coordinates), batched over frames."""
    t = np.asarray(theta, float)
    c1, c2, c3 = np.cos(t[..., 0]), np.cos(t[..., 1]), np.cos(t[..., 2])
    s1, s2, s3 = np.sin(t[..., 0]), np.sin(t[..., 1]), np.sin(t[..., 2])
    rows = [[c2 * c3, c1 * s3 - s1 * s2 * c3, s1 * s3 + c1 * s2 * c3],
            [-c2 * s3, c1 * c3 + s1 * s2 * s3, s1 * c3 - c1 * s2 * s3],
            [-s2, -s1 * c2, c1 * c2]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def euler_xyz(axes: np.ndarray) -> np.ndarray:
    """Euler xyz angles (theta1, theta2, theta3) of a column-axes orientation (E = axes^T)."""
    e = np.swapaxes(axes, -1, -2)
    return np.stack([np.arctan2(-e[..., 2, 1], e[..., 2, 2]),
                     np.arcsin(np.clip(-e[..., 2, 0], -1.0, 1.0)),
                     np.arctan2(-e[..., 1, 0], e[..., 0, 0])], axis=-1)


def body_angular_velocity(theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """Angular velocity in segment axes from Euler xyz angles and rates (consistent with Eq. 4.9)."""
    c2, c3 = np.cos(theta[..., 1]), np.cos(theta[..., 2])
    s2, s3 = np.sin(theta[..., 1]), np.sin(theta[..., 2])
    d1, d2, d3 = theta_dot[..., 0], theta_dot[..., 1], theta_dot[..., 2]
    return np.stack([d1 * c2 * c3 - d2 * s3, -d1 * c2 * s3 - d2 * c3, -d1 * s2 + d3], axis=-1)


def reference_pose(markers: np.ndarray, axes: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Markers' mean positions in the segment frame (about their centroid): the reference pose.

    ``markers`` (n, m, 3) and ``axes`` (n, 3, 3); frames with any invalid marker are skipped.
    """
    ok = np.ones(markers.shape[0], bool) if valid is None else valid.all(axis=1)
    ok &= np.isfinite(markers).all(axis=(1, 2)) & np.isfinite(axes).all(axis=(1, 2))
    sel, rot = markers[ok], axes[ok]
    centred = sel - _centroid(sel)
    local = np.empty_like(centred)          # R^T (x - centroid), component-wise
    for i in range(3):
        local[..., i] = (rot[:, None, 0, i] * centred[..., 0] + rot[:, None, 1, i] * centred[..., 1]
                         + rot[:, None, 2, i] * centred[..., 2])
    return local.mean(axis=0)


def orientation_from_reference(markers: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Absolute segment orientation per frame: the closest rotation (Eq. 4.10, App. B) taking the
    reference pose (m, 3) onto the frame's centred markers (n, m, 3)."""
    centred = markers - _centroid(markers)
    return closest_rotation(np.broadcast_to(reference, centred.shape), centred)


def _centroid(markers: np.ndarray) -> np.ndarray:
    """``markers.mean(axis=-2, keepdims=True)`` with the same arithmetic (the markers summed in
    order, divided by their number), without numpy's slow reduction over a short middle axis."""
    total = markers[..., 0, :]
    for i in range(1, markers.shape[-2]):
        total = total + markers[..., i, :]
    return (total / markers.shape[-2])[..., None, :]
