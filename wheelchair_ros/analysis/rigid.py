"""Closest rotation between two marker clusters (thesis Appendix B, Eq. 4.10; Arun et al. 1987)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JACOBI_SWEEPS = 50   # cyclic Jacobi sweeps at most; a 3x3 converges in about 5


@njit(cache=True, error_model="numpy")
def _closest_rotations(source: np.ndarray, target: np.ndarray, out: np.ndarray) -> None:
    """Eq. 4.10 per frame f of ``target`` (n, m, 3) against ``source`` (n or 1, m, 3), into ``out``.

    C = sum_i y_i x_i^T; C^T C = Q Gamma^2 Q^T by cyclic Jacobi rotations (accurate to round-off in
    every eigenpair); p_i = C q_i / gamma_i for the two largest, p3 = p1 x p2, q3 = q1 x q2 and
    R = sum_i p_i q_i^T. A frame with a non-finite C gives NaN.
    """
    c = np.empty((3, 3))
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for f in range(target.shape[0]):
        fs = f if source.shape[0] > 1 else 0
        finite = True
        for j in range(3):
            for k in range(3):
                acc = 0.0
                for i in range(target.shape[1]):
                    acc += target[f, i, j] * source[fs, i, k]
                c[j, k] = acc
                finite = finite and math.isfinite(acc)
        if not finite:
            out[f] = np.nan
            continue
        for i in range(3):
            for j in range(3):
                a[i, j] = c[0, i] * c[0, j] + c[1, i] * c[1, j] + c[2, i] * c[2, j]
                v[i, j] = 1.0 if i == j else 0.0
        for _ in range(_JACOBI_SWEEPS):
            if a[0, 1] == 0.0 and a[0, 2] == 0.0 and a[1, 2] == 0.0:
                break
            for p, q in ((0, 1), (0, 2), (1, 2)):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                app, aqq = a[p, p], a[q, q]
                g = 100.0 * abs(apq)
                if abs(app) + g == abs(app) and abs(aqq) + g == abs(aqq):
                    a[p, q] = a[q, p] = 0.0        # below round-off of both diagonal entries
                    continue
                theta = (aqq - app) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                cs = 1.0 / math.sqrt(t * t + 1.0)
                sn = t * cs
                tau = sn / (1.0 + cs)
                a[p, p] = app - t * apq
                a[q, q] = aqq + t * apq
                a[p, q] = a[q, p] = 0.0
                r = 3 - p - q
                arp, arq = a[r, p], a[r, q]
                a[r, p] = a[p, r] = arp - sn * (arq + tau * arp)
                a[r, q] = a[q, r] = arq + sn * (arp - tau * arq)
                for k in range(3):
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p] = vkp - sn * (vkq + tau * vkp)
                    v[k, q] = vkq + sn * (vkp - tau * vkq)
        i1, i2, i3 = 0, 1, 2                       # ascending eigenvalues: i3 largest, i2 middle
        if a[i1, i1] > a[i2, i2]:
            i1, i2 = i2, i1
        if a[i2, i2] > a[i3, i3]:
            i2, i3 = i3, i2
        if a[i1, i1] > a[i2, i2]:
            i1, i2 = i2, i1
        g1 = math.sqrt(a[i3, i3])
        g2 = math.sqrt(max(a[i2, i2], 1e-300))
        q10, q11, q12 = v[0, i3], v[1, i3], v[2, i3]
        q20, q21, q22 = v[0, i2], v[1, i2], v[2, i2]
        p10 = (c[0, 0] * q10 + c[0, 1] * q11 + c[0, 2] * q12) / g1
        p11 = (c[1, 0] * q10 + c[1, 1] * q11 + c[1, 2] * q12) / g1
        p12 = (c[2, 0] * q10 + c[2, 1] * q11 + c[2, 2] * q12) / g1
        p20 = (c[0, 0] * q20 + c[0, 1] * q21 + c[0, 2] * q22) / g2
        p21 = (c[1, 0] * q20 + c[1, 1] * q21 + c[1, 2] * q22) / g2
        p22 = (c[2, 0] * q20 + c[2, 1] * q21 + c[2, 2] * q22) / g2
        p30, p31, p32 = p11 * p22 - p12 * p21, p12 * p20 - p10 * p22, p10 * p21 - p11 * p20
        q30, q31, q32 = q11 * q22 - q12 * q21, q12 * q20 - q10 * q22, q10 * q21 - q11 * q20
        out[f, 0, 0] = p10 * q10 + p20 * q20 + p30 * q30
        out[f, 0, 1] = p10 * q11 + p20 * q21 + p30 * q31
        out[f, 0, 2] = p10 * q12 + p20 * q22 + p30 * q32
        out[f, 1, 0] = p11 * q10 + p21 * q20 + p31 * q30
        out[f, 1, 1] = p11 * q11 + p21 * q21 + p31 * q31
        out[f, 1, 2] = p11 * q12 + p21 * q22 + p31 * q32
        out[f, 2, 0] = p12 * q10 + p22 * q20 + p32 * q30
        out[f, 2, 1] = p12 * q11 + p22 * q21 + p32 * q31
        out[f, 2, 2] = p12 * q12 + p22 * q22 + p32 * q32


def _frames(x: np.ndarray, lead: tuple[int, ...]) -> np.ndarray:
    """(k, m, 3) C-contiguous rows of a point set broadcast to ``lead``: k = 1 when ``x`` does not
    vary along the leading axes (e.g. a reference pose given with np.broadcast_to), else all."""
    if all(s == 0 for s in x.strides[:-2]) or x.ndim == 2:
        return np.ascontiguousarray(x[(0,) * (x.ndim - 2)][None])
    return np.ascontiguousarray(np.broadcast_to(x, lead + x.shape[-2:]).reshape(-1, *x.shape[-2:]))


def closest_rotation(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation R minimising sum_i |y_i - R x_i|^2 over (..., m, 3) centred point sets.

    Eq. 4.10: with C = sum_i y_i x_i^T = P Gamma Q^T (SVD), R = P diag(1, 1, det(P Q^T)) Q^T; the
    determinant factor keeps R a proper rotation when the best orthogonal fit is a reflection.
    Computed here from the two largest singular pairs only (from the symmetric eigenproblem
    C^T C = Q Gamma^2 Q^T, p_i = C q_i / gamma_i): the third pair is then p1 x p2, q1 x q2, which is
    exactly the determinant correction and also covers three-marker clusters (rank-2 C).
    Batched over leading axes (one compiled loop over the frames); frames with non-finite input
    give NaN.
    """
    source, target = np.asarray(source, dtype=np.float64), np.asarray(target, dtype=np.float64)
    lead = np.broadcast_shapes(source.shape[:-2], target.shape[:-2])
    tgt = _frames(target, lead)
    src = _frames(source, lead)
    if src.shape[0] != tgt.shape[0] and src.shape[0] > 1:    # the target is the constant one
        tgt = np.ascontiguousarray(np.broadcast_to(tgt, src.shape))
    out = np.empty((max(src.shape[0], tgt.shape[0]), 3, 3))
    _closest_rotations(src, tgt, out)
    return out.reshape(lead + (3, 3))


def rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation (R, t) with target ~ R source + t, for (..., m, 3) point sets."""
    cs = source.mean(axis=-2, keepdims=True)
    ct = target.mean(axis=-2, keepdims=True)
    rot = closest_rotation(source - cs, target - ct)
    t = ct[..., 0, :] - np.einsum("...ij,...j->...i", rot, cs[..., 0, :])
    return rot, t
