"""Exceptions raised by the analysis core on bad input.

Each names the offending values (file, label, role, rates, ...) so a caller can report the problem
without digging. All derive from :class:`AnalysisError` (a ``ValueError``).
"""

from __future__ import annotations

from typing import Sequence

from wheelchair_ros.errors import WheelchairError


class AnalysisError(WheelchairError, ValueError):
    """Base class: the analysis was given input it cannot use."""


class TrialFormatError(AnalysisError):
    """A marker file (C3D, TRC, CSV) is malformed: bad header, truncated, columns that disagree."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class C3DReadError(TrialFormatError):
    """A C3D file failed header validation or made the C3D reader fail (or crash)."""


class FrameRateMismatchError(AnalysisError):
    """Two sources of the frame rate disagree (declared rate vs time column, trial vs expected)."""

    def __init__(self, source: str, declared: float, found: float,
                 wording: tuple[str, str] = ("declared", "found")) -> None:
        self.source = source
        self.declared = float(declared)
        self.found = float(found)
        super().__init__(f"{source}: frame rate {self.declared:g} Hz {wording[0]} but "
                         f"{self.found:g} Hz {wording[1]}")


class MissingRoleError(AnalysisError):
    """A required marker role has none of its candidate labels in the trial."""

    def __init__(self, role: str, candidates: Sequence[str], found: Sequence[str], hint: str = "") -> None:
        self.role = role
        self.candidates = tuple(candidates)
        self.found = tuple(found)
        super().__init__(f"required marker role {role!r} (labels tried: {', '.join(self.candidates)}) "
                         f"is not in the trial{hint}; labels found: {', '.join(self.found) or '(none)'}")


class EmptyMarkerError(AnalysisError):
    """A required marker is present but has no valid sample in the whole trial."""

    def __init__(self, role: str, label: str, hint: str = "") -> None:
        self.role = role
        self.label = label
        super().__init__(f"required marker role {role!r} (label {label!r}) has no valid sample "
                         f"in the whole trial{hint}")


class MarkerSetError(AnalysisError):
    """A marker-set file is malformed (missing key, unknown role, bad type)."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"marker set {self.path}: {problem}")


class ShapeError(AnalysisError):
    """An array argument has the wrong shape."""

    def __init__(self, name: str, shape: tuple, expected: str) -> None:
        self.name = name
        self.shape = tuple(shape)
        super().__init__(f"{name} has shape {self.shape}, expected {expected}")


class FilterDesignError(AnalysisError):
    """A filter cannot be designed (cutoff at or above Nyquist, non-positive rate, too few samples)."""

    def __init__(self, problem: str, **values: float) -> None:
        self.values = values
        detail = ", ".join(f"{k}={v:g}" for k, v in values.items())
        super().__init__(f"{problem} ({detail})" if detail else problem)
