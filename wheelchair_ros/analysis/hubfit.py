"""The hub fitted to the wrist's circle during the pushes (offline; thesis 3.1.1 rides the wrist on
the pushrim during a push). Placeholder of the integrator until the hub-fit branch lands."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wheelchair_ros.results import Result, Status


@dataclass(frozen=True)
class HubFit(Result):
    centre: np.ndarray
    radius: float
    rounds: int
    success: bool
    status: Status
    message: str


def _circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    sol, *_ = np.linalg.lstsq(a, (xy ** 2).sum(1), rcond=None)
    c = sol[:2]
    return c, float(np.sqrt(sol[2] + c @ c))


def fit_hub(points: np.ndarray, *, detect, provisional=None, max_rounds: int = 5, tol: float = 1e-3) -> HubFit:
    ok = np.isfinite(points).all(1)
    low = points[ok][np.argsort(points[ok][:, 1])[: max(3, ok.sum() // 4)]]
    centre, radius = (_circle(low) if provisional is None else (np.asarray(provisional, float), 0.0))
    for k in range(1, max_rounds + 1):
        pushes = detect(points, np.broadcast_to(centre, points.shape))
        sel = np.zeros(len(points), bool)
        for c, r in zip(pushes.contacts, pushes.releases):
            sel[c:r + 1] = True
        sel &= ok
        if sel.sum() < 3:
            return HubFit(centre, radius, k, False, Status.NOT_CONVERGED, "too few push samples")
        new, radius = _circle(points[sel])
        moved = float(np.linalg.norm(new - centre))
        centre = new
        if moved < tol:
            break
    return HubFit(centre, radius, k, True, Status.SUCCESS, f"centre {centre.round(4).tolist()}, grip radius "
                  f"{radius:.4f} m after {k} round(s)")
