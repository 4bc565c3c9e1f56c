"""Virtual markers: columns computed from a frame's measured markers (see :mod:`definitions`).

:class:`VirtualMarkers` is planned once on a trial's (or stream's) labels and then computes its
columns for one frame ((m, 3) positions) or a whole trial ((n, m, 3)) with the same code, so the
offline chain, its causal twin and the live normalisation stage share it. Kinds, in the order
they are computed (a later one may use an earlier one):

* ``landmark``: a probed landmark of a CAST calibration (``calibration=``, :mod:`cast`), tracked
  with its cluster (e.g. ``acromion_R``; a role's label in the marker set, and usable by the kinds
  below);
* ``mean``: a marker set's ``virtual`` label, the mean of its labels (a hand cluster's centre);
* ``chair``: the hub fixed in the chair frame (:func:`chairframe.chair_frame`);
* ``turn``: the wheel cluster's rim point, hub + (b - a) for its first two markers a, b: the
  line a -> b turns with the wheel, so the point's angle about the hub is the wheel's rotation
  whatever the hub's error.

A column is valid in a frame only when every marker it is made from is.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from wheelchair_ros.analysis.cast import CalibratedLandmarks, Calibration, CalibrationError
from wheelchair_ros.analysis.chairframe import chair_frame
from wheelchair_ros.analysis.definitions import CHAIR_ROLES
from wheelchair_ros.analysis.markerset import MarkerSet, definition_labels, label_lookup
from wheelchair_ros.analysis.trial import Trial


@dataclass(frozen=True)
class VirtualColumn:
    label: str
    kind: str                       # landmark, mean, chair, turn
    members: tuple[int, ...]        # columns it is made from (in the extended order)
    position: tuple[float, float, float] | None = None


class VirtualMarkers:
    """The virtual columns of ``markers`` on ``labels`` (the source's, in its order).

    ``hub``: the fitted hub, once known (offline): ``("chair", xyz)`` in the chair frame.
    ``labels`` is the source's labels then the virtual ones;
    ``missing`` maps a virtual label that cannot be computed on these labels to the reason. A
    virtual label already among ``labels`` is taken as it comes (computed upstream: the live
    kinematics stage reads the columns the projection stage added).
    """

    def __init__(self, markers: MarkerSet, labels: tuple[str, ...], *,
                 hub: tuple[str, tuple[float, float, float]] | None = None,
                 calibration: Calibration | None = None) -> None:
        lookup, _ = label_lookup(markers, tuple(labels))
        names = list(labels)
        self.columns: list[VirtualColumn] = []
        self.missing: dict[str, str] = {}
        self.n_source = len(labels)
        self.chair_labels: tuple[str, ...] = CHAIR_ROLES
        self.landmarks: CalibratedLandmarks | None = None
        upstream = [lm.label for lm in calibration.landmarks if lm.label in names] if calibration else []
        if calibration is not None and len(upstream) < len(calibration.landmarks):
            if upstream:
                raise CalibrationError("trial", f"landmark label(s) {', '.join(upstream)} of the calibration "
                                                f"{calibration.source} are already among the trial's labels")
            self.landmarks = CalibratedLandmarks(calibration, tuple(labels))
            for lm in calibration.landmarks:
                cluster = calibration.cluster(lm.cluster)
                self.columns.append(VirtualColumn(lm.label, "landmark", tuple(names.index(m) for m in cluster.markers)))
            names += self.landmarks.labels

        def add(label: str, kind: str, members: list[str | None], position=None) -> None:
            if label in names:          # computed upstream (the stream carries the chain's columns)
                return
            absent = [m for m in members if m is None or m not in names]
            if absent:
                self.missing[label] = f"needs {', '.join(str(m) for m in absent)}, not in the trial"
                return
            self.columns.append(VirtualColumn(label, kind, tuple(names.index(m) for m in members), position))
            names.append(label)

        def role_label(role: str) -> str | None:
            spec = markers.roles.get(role)
            if spec is None:
                return None
            for x in spec.labels:
                if x in names:
                    return x
                if x in lookup:
                    return lookup[x]
            return None

        for name, members in markers.virtual.items():
            add(name, "mean", [x if x in names else lookup.get(x) for x in members])
        defined = definition_labels(markers)
        hub_role = markers.role("HUB")
        if markers.hub.kind in ("chair", "fit"):
            found = [role_label(r) for r in CHAIR_ROLES]
            self.chair_labels = tuple(f"{x} ({r})" for x, r in zip(found, CHAIR_ROLES))
        if markers.hub.kind == "chair":
            add(defined[hub_role], "chair", [role_label(r) for r in CHAIR_ROLES], markers.hub.position)
        elif markers.hub.kind == "fit":
            if hub is None:
                self.missing[defined[hub_role]] = "not fitted yet (a fitted hub is offline only)"
            else:
                add(defined[hub_role], "chair", [role_label(r) for r in CHAIR_ROLES], tuple(hub[1]))
        if markers.wheel.kind == "cluster":
            a, b = (x if x in names else lookup.get(x) for x in markers.wheel.labels[:2])
            hub_label = defined.get(hub_role) or role_label(hub_role)
            add(defined[markers.role("RIM")], "turn", [hub_label, a, b])
        self.labels = tuple(names)

    @property
    def added(self) -> tuple[str, ...]:
        return self.labels[self.n_source:]

    def compute(self, positions: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``positions`` (..., m, 3) and ``valid`` (..., m) with the virtual columns appended."""
        if not self.columns:
            return positions, valid
        lead = positions.shape[:-2]
        k = len(self.columns)
        p = np.concatenate([positions, np.full(lead + (k, 3), np.nan)], axis=-2)
        v = np.concatenate([valid, np.zeros(lead + (k,), bool)], axis=-1)
        if self.landmarks is not None:             # the landmark columns come first (one fit per cluster)
            n = len(self.landmarks.labels)
            p[..., self.n_source:self.n_source + n, :], v[..., self.n_source:self.n_source + n] = \
                self.landmarks.compute(positions, valid)[:2]
        for j, c in enumerate(self.columns):
            if c.kind == "landmark":
                continue
            m = list(c.members)
            ok = v[..., m].all(axis=-1)
            if c.kind == "mean":
                x = p[..., m, :].mean(axis=-2)
            elif c.kind == "chair":
                frame = chair_frame(p[..., m[0], :], p[..., m[1], :], p[..., m[2], :], labels=self.chair_labels)
                x = frame.to_lab(np.asarray(c.position, float))
            else:                                   # turn
                x = p[..., m[0], :] + p[..., m[2], :] - p[..., m[1], :]
            p[..., self.n_source + j, :] = np.where(np.asarray(ok)[..., None], x, np.nan)
            v[..., self.n_source + j] = ok
        return p, v


def with_virtual(trial: Trial, markers: MarkerSet, *, hub=None,
                 calibration: Calibration | None = None) -> tuple[Trial, VirtualMarkers]:
    """The trial with the marker set's virtual columns (and a calibration's landmarks) appended,
    and their plan."""
    plan = VirtualMarkers(markers, trial.labels, hub=hub, calibration=calibration)
    if not plan.columns:
        return trial, plan
    pos, ok = plan.compute(trial.positions, trial.valid)
    return replace(trial, labels=plan.labels, positions=pos, valid=ok), plan
