"""The marker trial: positions in metres with an explicit validity mask (no sentinel values)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from wheelchair_ros.analysis.errors import AnalysisError, ShapeError


@dataclass(frozen=True)
class Trial:
    """A recorded (or synthetic) marker trial.

    ``positions`` is (n_frames, n_markers, 3) float64 in metres in a right-handed, z-up lab frame;
    ``valid`` is (n_frames, n_markers) bool. Invalid samples hold NaN in ``positions`` so they
    can never be used by accident. ``first_frame`` is the capture system's number of frame 0.
    ``notes``: one line for each thing a reader did to accept the file as exported (labels
    without data dropped, a rounded time column), reported by ``analyze`` and in report.yaml.
    """

    labels: tuple[str, ...]
    rate: float
    positions: np.ndarray
    valid: np.ndarray
    first_frame: int = 1
    units: str = "m"
    source: str = ""
    meta: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()       # what a reader did to accept the file (one line each)

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[2] != 3:
            raise ShapeError("positions", pos.shape, "(n_frames, n_markers, 3)")
        valid = np.asarray(self.valid, dtype=bool)
        if valid.shape != pos.shape[:2]:
            raise ShapeError("valid", valid.shape, f"{pos.shape[:2]} (n_frames, n_markers)")
        if len(self.labels) != pos.shape[1]:
            raise ShapeError("labels", (len(self.labels),), f"({pos.shape[1]},) one per marker")
        if len(set(self.labels)) != len(self.labels):
            dup = sorted({x for x in self.labels if list(self.labels).count(x) > 1})
            raise AnalysisError(f"duplicate marker labels: {', '.join(dup)}")
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise AnalysisError(f"frame rate must be positive and finite, got {self.rate!r}")
        finite = np.isfinite(pos)
        valid = valid & finite[..., 0] & finite[..., 1] & finite[..., 2]   # all(axis=2), faster
        pos = pos.copy()
        pos[~valid] = np.nan
        object.__setattr__(self, "labels", tuple(str(x) for x in self.labels))
        object.__setattr__(self, "rate", float(self.rate))
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "valid", valid)

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def n_markers(self) -> int:
        return self.positions.shape[1]

    @property
    def times(self) -> np.ndarray:
        """Time of each frame in seconds from frame 0."""
        return np.arange(self.n_frames) / self.rate

    def index(self, label: str) -> int:
        try:
            return self.labels.index(label)
        except ValueError:
            raise AnalysisError(f"no marker {label!r}; labels: {', '.join(self.labels)}") from None

    def marker(self, label: str) -> np.ndarray:
        """(n_frames, 3) positions of one marker (NaN where invalid)."""
        return self.positions[:, self.index(label)]

    def with_positions(self, positions: np.ndarray, valid: np.ndarray | None = None) -> "Trial":
        """A copy with new positions (and mask); labels, rate and metadata are kept."""
        return replace(self, positions=positions, valid=self.valid if valid is None else valid)

    def select(self, labels: list[str]) -> "Trial":
        """A copy holding only the given markers, in that order."""
        idx = [self.index(x) for x in labels]
        return replace(self, labels=tuple(labels), positions=self.positions[:, idx],
                       valid=self.valid[:, idx])
