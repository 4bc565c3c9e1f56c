"""Planar angles in the sagittal frame (thesis 5.4, Eq. 5.2-5.4) and joint centres (3.1.1).

Points are (..., 2) in-plane coordinates from :func:`wheelchair_ros.analysis.sagittal.planar`
(x along the horizon reference, y up), so every function works on one frame or a whole trial.
Two angles are kept apart by name:

* :func:`wheel_contact_angle` -- the *wheel* contact/release angle of the clinical parameters
  6-7 (thesis 9.1): the horizon angle of the direction from the wrist to the hub;
* :func:`pushrim_contact_angle` -- alpha_wh (Eq. 4.1/5.4): the angle at the wrist between the
  forearm (wrist -> elbow) and the wrist -> hub line.
"""

from __future__ import annotations

import numpy as np

from wheelchair_ros.analysis.sagittal import _cross, _dot, _unit


ANGLE_KEYS = ("theta_up", "theta_fore", "wheel_angle", "shoulder_angle", "elbow_angle",
              "pushrim_contact_angle", "wheel_contact_angle")
"""The chain's seven planar angles, in the order every array of them uses (:func:`planar_angles`)."""
CONTINUOUS = ("theta_up", "theta_fore", "wheel_angle")   # unwrapped along time before differencing


def unwrap(angles: np.ndarray, *, across_gaps: bool = True) -> np.ndarray:
    """``np.unwrap`` along axis 0 over the finite samples only (a NaN gap would otherwise turn
    every later sample into NaN); NaNs stay where they are. ``across_gaps=False`` starts afresh
    after each missing sample, as a stream must (it cannot tell how far the angle turned)."""
    a = np.asarray(angles, dtype=np.float64)
    out = a.copy()
    cols = out.reshape(len(a), -1)
    for j in range(cols.shape[1]):
        ok = np.isfinite(cols[:, j])
        if across_gaps:
            cols[ok, j] = np.unwrap(cols[ok, j])
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            cols[start:stop, j] = np.unwrap(cols[start:stop, j])
    return out


def planar_angles(shoulder: np.ndarray, elbow: np.ndarray, wrist: np.ndarray, hub: np.ndarray, l5: np.ndarray,
                  rim: np.ndarray) -> np.ndarray:
    """(..., 7) planar angles in :data:`ANGLE_KEYS` order from planar joint centres (5.4):
    horizon angles of upper arm and forearm (5.4.1), the rim marker's angle about the hub (the
    wheel's rotation; NaN without a rim marker), shoulder and elbow angles (Eq. 5.3), the
    pushrim contact angle alpha_wh (Eq. 5.4) and the wheel contact angle (clinical 6-7)."""
    return np.stack([horizon_angle(shoulder, elbow), horizon_angle(elbow, wrist), horizon_angle(hub, rim),
                     shoulder_angle(shoulder, elbow, l5), elbow_angle(shoulder, elbow, wrist),
                     pushrim_contact_angle(elbow, wrist, hub), wheel_contact_angle(wrist, hub)], axis=-1)


def joint_centres(tub: np.ndarray, lep: np.ndarray, mep: np.ndarray, rad: np.ndarray,
                  uln: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shoulder = TUB, elbow = mean(LEP, MEP), wrist = mean(RAD, ULN) (thesis 3.1.1, 4.3.2)."""
    return tub, 0.5 * (lep + mep), 0.5 * (rad + uln)


def horizon_angle(prox: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Segment horizon angle theta (5.4.1): direction prox -> dist, counterclockwise from e_x."""
    d = dist - prox
    return np.arctan2(d[..., 1], d[..., 0])


def horizon_angle_eq52(prox: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Eq. 5.2 literally, on projected *lab* (x, y, z) points: measured from the lab's -x axis.

    theta = sign(z_d - z_p) atan2(sqrt((y_p - y_d)^2 + (z_p - z_d)^2), x_p - x_d). Kept to show that
    :func:`horizon_angle` in the in-plane basis equals it for an untilted plane.
    """
    dy, dz = prox[..., 1] - dist[..., 1], prox[..., 2] - dist[..., 2]
    return np.sign(-dz) * np.arctan2(np.hypot(dy, dz), prox[..., 0] - dist[..., 0])


def vector_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors, Eq. 5.3/5.4/4.1 (arccos of the normalised dot product).

    Evaluated as atan2(|a x b|, a.b), which is the same angle without arccos's loss of precision
    near 0 and 180 degrees. Works for 2D and 3D vectors.
    """
    dot = _dot(a, b)
    if a.shape[-1] == 2:
        cross = np.abs(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])
    else:
        c = _cross(a, b)
        cross = np.sqrt(_dot(c, c))
    return np.arctan2(cross, dot)


def shoulder_angle(shoulder: np.ndarray, elbow: np.ndarray, l5: np.ndarray) -> np.ndarray:
    """Shoulder flexion/extension alpha_sh (Eq. 5.3): trunk (shoulder -> L5) vs upper arm."""
    return vector_angle(l5 - shoulder, elbow - shoulder)


def elbow_angle(shoulder: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Elbow angle alpha_eb (Eq. 5.3): elbow -> shoulder vs elbow -> wrist (pi = straight arm)."""
    return vector_angle(shoulder - elbow, wrist - elbow)


def pushrim_contact_angle(elbow: np.ndarray, wrist: np.ndarray, hub: np.ndarray) -> np.ndarray:
    """alpha_wh (Eq. 5.4 in 2D, Eq. 4.1 in 3D): wrist -> elbow vs wrist -> hub."""
    return vector_angle(elbow - wrist, hub - wrist)


def wheel_contact_angle(wrist: np.ndarray, hub: np.ndarray) -> np.ndarray:
    """Wheel angle of clinical parameters 6-7: horizon angle of the wrist -> hub direction."""
    return horizon_angle(wrist, hub)


def wheel_axis(hub: np.ndarray, rim: np.ndarray) -> np.ndarray:
    """Unit normal of the wheel plane: the least-variance direction of the rim marker about the
    hub over the trial (SVD), so a cambered wheel is measured in its own plane."""
    rel = rim - hub
    rel = rel[np.isfinite(rel).all(axis=1)]
    rel = rel - rel.mean(axis=0)
    return np.linalg.svd(rel, full_matrices=False)[2][-1]


def wheel_rotation_angle(hub: np.ndarray, rim: np.ndarray, axis: np.ndarray, e_x: np.ndarray,
                         e_y: np.ndarray) -> np.ndarray:
    """Rotation angle of the rim marker about the hub in the wheel's own plane (radians).

    The in-wheel basis is the sagittal e_x made perpendicular to ``axis`` and the in-wheel
    direction closest to e_y, so the angle turns the same way as planar horizon angles. Not
    unwrapped (one frame at a time works); unwrap along time before differencing.
    """
    u = _unit(e_x - _dot(e_x, axis)[..., None] * axis)
    v = _cross(axis, u)
    v = v * np.sign(_dot(v, e_y))[..., None]
    rel = rim - hub
    return np.arctan2(_dot(rel, v), _dot(rel, u))
