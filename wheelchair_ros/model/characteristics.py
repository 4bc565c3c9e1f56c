"""What a solved stroke looks like (thesis 9.4, Table 9.3 and its discussion): the maximal shoulder
extension, the minimal elbow angle, the peak wrist height and the wrist path over the pushrim.

The thesis calls "shoulder extension" the upper arm's horizon angle (9.4: "the maximum upper arm
horizon angle (shoulder extension)"), so ``max_shoulder_extension`` is the largest th_up over the
cycle, in the planar frame of the stroke solver (e_y up, e_x along the horizon reference, which
points backwards; the shoulder at the origin).  The elbow angle is pi - (th_up - th_fore)
(docs/modelling-choices.md#joint-angle-form); ``min_elbow_angle`` is its smallest value over the
cycle.  The wrist lies at L_up u(th_up) + L_fore u(th_fore); the hub at D u(th_hub)
(docs/modelling-choices.md#push-chain).

Each phase is sampled per arc (cubic Hermite interpolation of the integrated flow's steps, as
:meth:`wheelchair_ros.model.integrate.Flow.sample` does), the arc's ends included, so the phase
boundaries (where the extremes of Table 9.3 usually lie) are exact. The extremes are taken on
:data:`SAMPLES_PER_STEP` points per integrator step; the wrist path keeps :data:`SAMPLES_PER_ARC`
points per arc (enough to draw, and small in a search's table and cache).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wheelchair_ros.model.stroke import PHASES, StrokeResult

SAMPLES_PER_ARC = 41
"""Points per integrated arc (ends included) of the wrist path."""
SAMPLES_PER_STEP = 8
"""Points per integrator step for the extremes: a smooth extreme between two samples differs from
the sampled one by O(h^2); per step (not per arc: Release 2's arc takes ~190 steps) that is about
2e-5 deg (Piston Cycle 1's piston stroke: 41 points per arc missed its shoulder extension by 0.029 deg)."""


@dataclass(frozen=True)
class StrokeCharacteristics:
    """Table 9.3's shape figures of one stroke (radians, metres, planar frame, shoulder at origin)."""

    max_shoulder_extension: float
    min_elbow_angle: float
    peak_wrist_height: float
    wrist_path: np.ndarray = field(repr=False)        # (N, 2): the cycle from contact (Push, Release 1, Release 2)
    wrist_path_hub: np.ndarray = field(repr=False)    # (2,): the hub
    pushrim_radius: float = 0.0


def hermite(t: np.ndarray, y: np.ndarray, f: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of the steps (t, y, f) at ``times`` (the formula of
    :meth:`wheelchair_ros.model.integrate.Flow.sample`, vectorised without building a spline)."""
    if len(t) < 2:
        return np.repeat(y[:1], len(times), axis=0)
    i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
    h = t[i + 1] - t[i]
    s = np.divide(times - t[i], h, out=np.zeros_like(h), where=h > 0)[:, None]
    h = h[:, None]
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * y[i] + (s3 - 2 * s2 + s) * h * f[i] + (3 * s2 - 2 * s3) * y[i + 1]
            + (s3 - s2) * h * f[i + 1])


def arm_angles(result: StrokeResult, *, per_step: int | None = None) -> np.ndarray:
    """(N, 2) horizon angles (th_up, th_fore) over the cycle: Push, Release 1, Release 2 in order;
    :data:`SAMPLES_PER_ARC` points per arc, or ``per_step`` points per integrator step."""
    parts = []
    for name in PHASES:
        for arc in result.phases[name].arcs:
            flow = arc.flow
            n = SAMPLES_PER_ARC
            if per_step is not None:
                n = max(n, per_step * int(np.count_nonzero((flow.t > arc.t0) & (flow.t <= arc.t1))) + 1)
            t = np.linspace(arc.t0, arc.t1, n) if arc.t1 > arc.t0 else np.array([arc.t0])
            parts.append(hermite(flow.t, flow.y[:, :2], flow.f[:, :2], t))
    return np.concatenate(parts)


def stroke_characteristics(result: StrokeResult) -> StrokeCharacteristics:
    """The characteristics of a solved stroke (raises ValueError for a failed one)."""
    if not result.success:
        raise ValueError(f"stroke_characteristics needs a solved stroke: {result.message}")
    segments = result.systems.arm.config.segments
    l_up, l_fore = segments[0].length, segments[1].length

    def wrist_of(q: np.ndarray) -> np.ndarray:
        return np.column_stack([l_up * np.cos(q[:, 0]) + l_fore * np.cos(q[:, 1]),
                                l_up * np.sin(q[:, 0]) + l_fore * np.sin(q[:, 1])])

    dense = arm_angles(result, per_step=SAMPLES_PER_STEP)
    elbow = math.pi - (dense[:, 0] - dense[:, 1])
    bc = result.boundaries
    hub = np.array([bc.hub_distance * math.cos(bc.hub_angle), bc.hub_distance * math.sin(bc.hub_angle)])
    return StrokeCharacteristics(float(dense[:, 0].max()), float(elbow.min()), float(wrist_of(dense)[:, 1].max()),
                                 wrist_of(arm_angles(result)), hub, float(result.systems.config.wheel.pushrim_radius))
