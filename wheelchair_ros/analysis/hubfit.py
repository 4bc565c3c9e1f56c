"""Offline: the wheel hub as the centre of a circle fitted to the hand path during the pushes (issue 13).

During a push the wrist (or the hand cluster's centre) rides on the pushrim (thesis 3.1.1), so it
moves on an arc about the wheel axle; a circle fitted to those samples gives the hub and the
radius at which the hand grips (the *grip radius*: the pushrim radius plus the offset of the
tracked point from the rim -- not the pushrim radius itself).

The fit needs a frame in which the hub is fixed: the chair frame
(:mod:`wheelchair_ros.analysis.chairframe`), in its sagittal coordinates ``(x forward, z up)``.
Points are given as (n, 2) chair-sagittal coordinates, or (n, 3) chair coordinates (their
``(x, z)`` columns are used); the hub comes back in the same ``(x, z)`` and goes to the lab with
:meth:`ChairFrame.to_lab` (at any lateral ``y``: :meth:`HubFit.hub_chair`). Offline only: live, the
hub comes from the configuration or a previous analysis, never from a fit of the current stream.

Push samples depend on the hub (the detector tests the hand-hub distance), and the hub on the push
samples, so fit and detection are iterated (issue 13, item 3):

0. a provisional centre ``c0``: given (a chair-frame default), or the *curvature mode* of the
   path (:func:`curvature_centre`): every stretch of the path gives a local circle, and on the
   pushrim they all share the hub, so the hub is where their centres crowd;
1. round ``k`` (1..``max_rounds``): ``detect`` finds contacts and releases with the centre
   ``c_{k-1}`` held fixed; the circle is fitted to the hand samples of the frames contact..release
   of every push; its centre is ``c_k``;
2. stop at a fixed point, ``|c_k - c_{k-1}| < tolerance`` (the same pushes give the same fit, so a
   repeated push set stops with a move of 0), or after ``max_rounds``.

Why not the centre of the path's lowest arc: a circle through the lowest quarter of the path mixes
the push with the start of the recovery where the hand leaves the rim low down (measured: 9 cm off
on a rim-riding synthetic path, 0.5-3 cm on the Kinetics Toolkit trial); the curvature mode is
within 0.5 mm and 2 cm there.

The iteration has a limited basin: with a centre a few cm off, the detector's narrow band (6 mm by
default) selects the part of the path closest to that centre, which can be the approach or the
recovery, and the rounds can settle on another arc of the path. So the result is checked:

* ``success`` False (the hub is NaN): fewer than ``min_pushes`` pushes in a round
  (``NOT_CONVERGED``: nothing to fit); a radius outside ``radius_bounds`` or push samples spanning
  less than ``min_arc`` about the centre (``INADMISSIBLE``: a short arc cannot fix the curvature);
* warnings (``success`` True, the last round's hub kept, ``message`` starting "warning:"): not at
  a fixed point after ``max_rounds``; a hub more than ``agreement`` from the curvature mode (two
  estimates disagree: the rounds may have settled on another arc).

Bad input raises :class:`~wheelchair_ros.analysis.errors.AnalysisError`.

The circle fit (:func:`fit_circle`) is the algebraic least-squares circle (Kasa: linear in
``x^2 + y^2 + D x + E y + F = 0``) refined geometrically -- the sum of squared distances
``(|p_i - c| - R)^2`` -- by :func:`scipy.optimize.least_squares` (Levenberg-Marquardt); the
geometric step removes the Kasa fit's bias toward small radii on short arcs. All push samples
weigh alike, so samples inside the detector's band but off the rim (the approach and the lift-off)
pull the circle outward (measured: +1.7 mm radius, 2.7 mm centre on the rim-riding synthetic path
with the 6 mm band).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
from scipy.optimize import least_squares

from wheelchair_ros.analysis.cycles import detect_pushes
from wheelchair_ros.analysis.errors import AnalysisError
from wheelchair_ros.results import Result, Status

DEFAULT_TOLERANCE = 0.001          # m: the centre moving less than this between rounds is a fixed point
DEFAULT_MAX_ROUNDS = 5
DEFAULT_CHORD = 0.08               # m along the path between the three samples of a local circle
DEFAULT_CELL = 0.01                # m: squares in which the local centres of curvature are counted
DEFAULT_MIN_ARC = np.deg2rad(30.0)  # the push samples must span this much arc about the fitted hub
DEFAULT_AGREEMENT = 0.03           # m: a hub further than this from the curvature mode gets a warning
DEFAULT_RADIUS_BOUNDS = (0.10, 0.40)   # m: pushrims of racing (~0.18) to everyday (~0.28) chairs,
#                                        plus a tracked point a few cm off the rim
MIN_ARC_SAMPLES = 8


class Pushes(Protocol):
    """What a detector returns: contact and release frame indices (cycles.PushDetection has them)."""

    contacts: np.ndarray
    releases: np.ndarray


Detector = Callable[[np.ndarray, np.ndarray], Pushes]


def distance_detector(wrist: np.ndarray, hub: np.ndarray) -> Pushes:
    """The chain's push detector on the wrist-hub distance (:func:`cycles.detect_pushes`, push
    distance estimated from the dips): the default ``detect`` of :func:`fit_hub`."""
    return detect_pushes(np.linalg.norm(np.asarray(wrist, float) - hub, axis=-1))


@dataclass(frozen=True)
class CircleFit:
    """A least-squares circle: centre (2,), radius and RMS distance of the points from it (m)."""

    centre: np.ndarray
    radius: float
    rms: float


def fit_circle(points: np.ndarray) -> CircleFit:
    """Circle through (n, 2) points (n >= 3, non-finite rows dropped): Kasa start, geometric refinement."""
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise AnalysisError(f"circle fit: points must be (n, 2), got shape {p.shape}")
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) < 3:
        raise AnalysisError(f"circle fit: need at least 3 finite points, got {len(p)}")
    mean = p.mean(axis=0)
    q = p - mean                                   # centred: better conditioned
    a = np.column_stack([q, np.ones(len(q))])
    (d, e, f), _, rank, _ = np.linalg.lstsq(a, -(q ** 2).sum(axis=1), rcond=None)
    c0 = -0.5 * np.array([d, e])
    r0 = float(np.sqrt(max(c0 @ c0 - f, 0.0)))
    if rank < 3 or not (np.isfinite(r0) and r0 > 0):
        raise AnalysisError("circle fit: the points are collinear or coincident (no circle through them)")

    def residual(x: np.ndarray) -> np.ndarray:
        return np.hypot(q[:, 0] - x[0], q[:, 1] - x[1]) - x[2]

    sol = least_squares(residual, np.array([c0[0], c0[1], r0]), method="lm")
    cx, cy, r = sol.x
    return CircleFit(centre=np.array([cx, cy]) + mean, radius=float(abs(r)),
                     rms=float(np.sqrt(np.mean(residual(sol.x) ** 2))))


def circumcentres(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (n, 2) and radii (n,) of the circles through the point triples ``a[i], b[i], c[i]``
    (closed form; NaN for collinear triples)."""
    (ax, ay), (bx, by), (cx, cy) = a.T, b.T, c.T
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    a2, b2, c2 = ax ** 2 + ay ** 2, bx ** 2 + by ** 2, cx ** 2 + cy ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.stack([(a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d,
                      (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d], axis=-1)
    return u, np.hypot(*(a - u).T)


def curvature_centre(points: np.ndarray, *, chord: float = DEFAULT_CHORD, cell: float = DEFAULT_CELL,
                     radius_bounds: tuple[float, float] = DEFAULT_RADIUS_BOUNDS) -> tuple[np.ndarray, int]:
    """The provisional hub: the most common local centre of curvature of the hand path (step 0).

    For every sample ``i`` of the (n, 2) path, the samples ``j``, ``k`` one and two ``chord``
    lengths further along the path (arc length, not time: the same at any rate or speed) give the
    circle through ``i, j, k``; triples across a gap (non-finite samples) are skipped, and so are
    circles with a radius outside ``radius_bounds``. On the pushrim every triple gives the hub,
    elsewhere the centre wanders, so the hub is where the centres crowd: the 3 x 3 block of
    ``cell``-sized squares holding the most of them; the provisional centre is the median of the
    centres within 1.5 ``cell`` of that block's middle. Returns it and how many centres it rests on (NaN and the count
    when fewer than :data:`MIN_ARC_SAMPLES` circles qualify).
    """
    p = np.asarray(points, float)
    step = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(np.where(np.isfinite(step), step, 1e6))])   # a gap: no triple spans it
    j, k = np.searchsorted(s, s + chord), np.searchsorted(s, s + 2 * chord)
    i = np.flatnonzero((k < len(p)) & np.isfinite(p).all(axis=1))
    i = i[(s[k[i]] - s[i] < 3 * chord) & np.isfinite(p[k[i]]).all(axis=1)]
    centres, radii = circumcentres(p[i], p[j[i]], p[k[i]])
    lo, hi = radius_bounds
    centres = centres[np.isfinite(radii) & (radii >= lo) & (radii <= hi)]
    if len(centres) < MIN_ARC_SAMPLES:
        return np.full(2, np.nan), len(centres)
    origin = centres.min(axis=0)
    idx = np.floor((centres - origin) / cell).astype(int)
    counts = np.zeros(idx.max(axis=0) + 3, int)
    np.add.at(counts, (idx[:, 0] + 1, idx[:, 1] + 1), 1)
    block = sum(np.roll(np.roll(counts, dx, 0), dy, 1) for dx in (-1, 0, 1) for dy in (-1, 0, 1))
    bx, by = np.unravel_index(np.argmax(block), block.shape)
    middle = origin + (np.array([bx, by]) - 1 + 0.5) * cell
    near = centres[np.hypot(*(centres - middle).T) <= 1.5 * cell]
    return np.median(near, axis=0), len(near)


def arc_span(points: np.ndarray, centre: np.ndarray) -> float:
    """The smallest angle (rad) about ``centre`` that holds every one of the (n, 2) points."""
    a = np.sort(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
    gaps = np.diff(np.concatenate([a, [a[0] + 2 * np.pi]]))
    return float(2 * np.pi - gaps.max())


@dataclass(frozen=True)
class HubFit(Result):
    """A hub fitted to the hand path (see module docstring); coordinates are chair-sagittal (x, z), m."""

    centre: np.ndarray            # (2,) hub; NaN when the fit failed
    grip_radius: float            # m: radius of the fitted circle (tracked point, not the pushrim)
    rms_residual: float           # m: RMS distance of the push samples from the circle
    arc: float                    # rad: the arc the push samples span about the centre
    rounds: int                   # detection + fit rounds run
    fixed_point: bool             # the last round moved the centre less than ``tolerance``
    contacts: np.ndarray          # frame indices (0-based) of the pushes the last round fitted
    releases: np.ndarray
    n_samples: int                # hand samples in the last round's fit
    provisional: np.ndarray       # (2,) the centre round 1 detected with
    provisional_source: str       # "given" or "curvature mode"
    curvature_mode: np.ndarray    # (2,) the curvature-mode centre (NaN if the path has too few arcs)
    history: np.ndarray           # (rounds + 1, 2): provisional, then each round's centre
    tolerance: float
    warnings: tuple[str, ...] = ()
    success: bool = True
    status: Status = Status.SUCCESS
    message: str = ""

    def hub_chair(self, lateral: float = 0.0) -> np.ndarray:
        """(3,) chair coordinates (x, y, z) of the hub at ``lateral`` metres along the chair's y."""
        return np.array([self.centre[0], lateral, self.centre[1]])

    def as_dict(self) -> dict:
        """The report's entry (m; frame indices are 0-based: add the trial's first frame to show them)."""
        return {"centre_x_m": float(self.centre[0]), "centre_z_m": float(self.centre[1]),
                "grip_radius_m": float(self.grip_radius), "rms_residual_m": float(self.rms_residual),
                "arc_deg": float(np.degrees(self.arc)), "rounds": self.rounds, "fixed_point": self.fixed_point,
                "pushes": int(len(self.contacts)), "samples": self.n_samples,
                "provisional": [float(x) for x in self.provisional], "provisional_source": self.provisional_source,
                "warnings": list(self.warnings), "message": self.message}


def fit_hub(points: np.ndarray, *, detect: Detector = distance_detector, provisional: np.ndarray | None = None,
            max_rounds: int = DEFAULT_MAX_ROUNDS, tolerance: float = DEFAULT_TOLERANCE, min_pushes: int = 2,
            radius_bounds: tuple[float, float] = DEFAULT_RADIUS_BOUNDS, min_arc: float = DEFAULT_MIN_ARC,
            agreement: float = DEFAULT_AGREEMENT, chord: float = DEFAULT_CHORD, cell: float = DEFAULT_CELL) -> HubFit:
    """Fit the hub to the hand path ``points`` in the chair frame, iterating with ``detect``.

    ``points``: (n, 2) chair-sagittal (x, z) or (n, 3) chair coordinates of the wrist or hand
    centre per frame (NaN where missing). ``detect(wrist (n, 2), hub (n, 2))`` returns an object
    with ``contacts`` and ``releases`` (frame indices; a push is contact..release inclusive).
    ``provisional``: (2,) chair-sagittal centre to start from, else the curvature mode. The rounds,
    the stopping rule, the checks and the result's status: see the module docstring.
    """
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise AnalysisError(f"hub fit: points must be (n, 2) chair-sagittal (x, z) or (n, 3) chair coordinates, "
                            f"got shape {p.shape}")
    if p.shape[1] == 3:
        p = p[:, [0, 2]]
    if int(max_rounds) < 1 or not tolerance > 0:
        raise AnalysisError(f"hub fit: need max_rounds >= 1 and tolerance > 0, got {max_rounds!r} and {tolerance!r}")
    if np.isfinite(p).all(axis=1).sum() < MIN_ARC_SAMPLES:
        raise AnalysisError(f"hub fit: the hand path has fewer than {MIN_ARC_SAMPLES} finite samples")
    mode, support = curvature_centre(p, chord=chord, cell=cell, radius_bounds=radius_bounds)
    if provisional is None:
        if not np.isfinite(mode).all():
            raise AnalysisError(f"hub fit: the hand path has only {support} arcs of radius {radius_bounds[0]:g}-"
                                f"{radius_bounds[1]:g} m (need {MIN_ARC_SAMPLES}): give a provisional hub centre "
                                f"in the chair frame")
        centre, source = mode, "curvature mode"
    else:
        centre, source = np.asarray(provisional, float).reshape(2), "given"
        if not np.isfinite(centre).all():
            raise AnalysisError(f"hub fit: provisional centre must be finite, got {centre.tolist()}")
    start, history = centre, [centre]
    common = dict(provisional=start, provisional_source=source, curvature_mode=mode, tolerance=tolerance)

    def failed(status: Status, rounds: int, text: str, contacts: np.ndarray, releases: np.ndarray) -> HubFit:
        return HubFit(centre=np.full(2, np.nan), grip_radius=float("nan"), rms_residual=float("nan"),
                      arc=float("nan"), rounds=rounds, fixed_point=False, contacts=contacts, releases=releases,
                      n_samples=0, history=np.array(history), success=False, status=status,
                      message=f"hub fit: {text}; give the hub (a marker, or a centre in the chair frame)", **common)

    for k in range(1, int(max_rounds) + 1):
        pushes = detect(p, np.broadcast_to(centre, p.shape))
        contacts, releases = np.asarray(pushes.contacts, int), np.asarray(pushes.releases, int)
        if len(contacts) < min_pushes:
            return failed(Status.NOT_CONVERGED, k, f"round {k} found {len(contacts)} push(es) with the centre "
                          f"({centre[0]:.3f}, {centre[1]:.3f}) m (need {min_pushes}), nothing to fit",
                          contacts, releases)
        frames = np.concatenate([np.arange(c, r + 1) for c, r in zip(contacts, releases)])
        sample = p[frames]
        sample = sample[np.isfinite(sample).all(axis=1)]
        fit = fit_circle(sample)
        move = float(np.hypot(*(fit.centre - centre)))
        centre = fit.centre
        history.append(centre)
        if move < tolerance:
            break
    lo, hi = radius_bounds
    where = f"centre ({centre[0]:.3f}, {centre[1]:.3f}) m after {k} round(s) from the {source} centre"
    if not lo <= fit.radius <= hi:
        return failed(Status.INADMISSIBLE, k, f"grip radius {fit.radius:.3f} m is outside {lo:g}-{hi:g} m ({where}): "
                      f"the pushes found are not arcs about a hub", contacts, releases)
    span = arc_span(sample, centre)
    if span < min_arc:
        return failed(Status.INADMISSIBLE, k, f"the push samples span only {np.degrees(span):.0f} deg about the "
                      f"{where} (need {np.degrees(min_arc):.0f}): too short an arc to fix the circle",
                      contacts, releases)
    warnings = []
    if move >= tolerance:
        warnings.append(f"not at a fixed point after {k} rounds (the centre still moved {move * 1000:.1f} mm, "
                        f"tolerance {tolerance * 1000:g} mm): last round kept")
    off = float(np.hypot(*(centre - mode)))
    if not np.isfinite(off):
        warnings.append("no curvature-mode centre to cross-check the fit against (too few arcs in the path)")
    elif off > agreement:
        warnings.append(f"the fitted hub is {off * 1000:.0f} mm from the curvature mode ({mode[0]:.3f}, "
                        f"{mode[1]:.3f}) m (more than {agreement * 1000:g} mm): the rounds may have settled on "
                        f"another arc of the path; check the provisional centre")
    text = (f"hub ({centre[0]:.4f}, {centre[1]:.4f}) m in the chair frame, grip radius {fit.radius:.4f} m, "
            f"rms {fit.rms * 1000:.1f} mm over {len(contacts)} pushes ({len(sample)} samples, "
            f"{np.degrees(span):.0f} deg of arc), {k} round(s) from the {source} centre")
    return HubFit(centre=centre, grip_radius=fit.radius, rms_residual=fit.rms, arc=span, rounds=k,
                  fixed_point=move < tolerance, contacts=contacts, releases=releases, n_samples=len(sample),
                  history=np.array(history), warnings=tuple(warnings),
                  message="".join(f"warning: {w}; " for w in warnings) + text, **common)
