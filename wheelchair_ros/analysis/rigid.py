"""Closest rotation between two marker clusters (thesis Appendix B, Eq. 4.10; Arun et al. 1987)."""

from __future__ import annotations

import numpy as np


def closest_rotation(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation R minimising sum_i |y_i - R x_i|^2 over (..., m, 3) centred point sets.

    Eq. 4.10: with C = sum_i y_i x_i^T = P Gamma Q^T (SVD), R = P diag(1, 1, det(P Q^T)) Q^T; the
    determinant factor keeps R a proper rotation when the best orthogonal fit is a reflection.
    Batched over leading axes.
    """
    c = np.einsum("...ij,...ik->...jk", target, source)
    p, _, qt = np.linalg.svd(c)
    d = np.sign(np.linalg.det(p @ qt))
    d = np.where(d == 0, 1.0, d)
    p = p.copy()
    p[..., :, 2] *= d[..., None]
    return p @ qt


def rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation (R, t) with target ~ R source + t, for (..., m, 3) point sets."""
    cs = source.mean(axis=-2, keepdims=True)
    ct = target.mean(axis=-2, keepdims=True)
    rot = closest_rotation(source - cs, target - ct)
    t = ct[..., 0, :] - np.einsum("...ij,...j->...i", rot, cs[..., 0, :])
    return rot, t
