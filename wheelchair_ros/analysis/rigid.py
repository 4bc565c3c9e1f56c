"""Closest rotation between two marker clusters (thesis Appendix B, Eq. 4.10; Arun et al. 1987)."""

from __future__ import annotations

import numpy as np


def closest_rotation(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation R minimising sum_i |y_i - R x_i|^2 over (..., m, 3) centred point sets.

    Eq. 4.10: with C = sum_i y_i x_i^T = P Gamma Q^T (SVD), R = P diag(1, 1, det(P Q^T)) Q^T; the
    determinant factor keeps R a proper rotation when the best orthogonal fit is a reflection.
    Computed here from the two largest singular pairs only (from the symmetric eigenproblem
    C^T C = Q Gamma^2 Q^T, p_i = C q_i / gamma_i): the third pair is then p1 x p2, q1 x q2, which is
    exactly the determinant correction and also covers three-marker clusters (rank-2 C).
    Batched over leading axes; frames with non-finite input give NaN.
    """
    c = np.einsum("...ij,...ik->...jk", target, source)
    out = np.full(c.shape, np.nan)
    ok = np.isfinite(c).all(axis=(-2, -1))
    c = c[ok]
    w, q = np.linalg.eigh(np.swapaxes(c, -1, -2) @ c)
    q1, q2 = q[..., :, 2], q[..., :, 1]
    p1 = np.einsum("...ij,...j->...i", c, q1) / np.sqrt(w[..., 2:3])
    p2 = np.einsum("...ij,...j->...i", c, q2) / np.sqrt(np.maximum(w[..., 1:2], 1e-300))
    p3, q3 = np.cross(p1, p2), np.cross(q1, q2)
    out[ok] = (p1[..., :, None] * q1[..., None, :] + p2[..., :, None] * q2[..., None, :]
               + p3[..., :, None] * q3[..., None, :])
    return out


def rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation (R, t) with target ~ R source + t, for (..., m, 3) point sets."""
    cs = source.mean(axis=-2, keepdims=True)
    ct = target.mean(axis=-2, keepdims=True)
    rot = closest_rotation(source - cs, target - ct)
    t = ct[..., 0, :] - np.einsum("...ij,...j->...i", rot, cs[..., 0, :])
    return rot, t
