"""Exceptions raised by the model core on bad input.

Every error names the offending values so a caller can report them without digging; all derive
from :class:`ModelError` (a ``ValueError``), so ``except ModelError`` catches every bad-input case.
"""

from __future__ import annotations

from typing import Any, Sequence

from wheelchair_ros.errors import WheelchairError


class ModelError(WheelchairError, ValueError):
    """Base class: the model was given input it cannot use."""


class InvalidParameterError(ModelError):
    """A physical parameter is out of its domain (e.g. a mass or length that is not positive)."""

    def __init__(self, name: str, value: Any, requirement: str) -> None:
        self.name = name
        self.value = value
        self.requirement = requirement
        super().__init__(f"parameter {name!r} = {value!r}: {requirement}")


class UnknownSegmentError(ModelError):
    """A segment (or coordinate) name that the system does not contain."""

    def __init__(self, name: str, known: Sequence[str]) -> None:
        self.name = name
        self.known = tuple(known)
        super().__init__(f"unknown segment {name!r}; known segments: {', '.join(self.known)}")


class ConfigError(ModelError):
    """A configuration file or mapping is malformed (missing key, wrong type, bad tree)."""


class ConstraintViolationError(ModelError):
    """A configuration violates an active constraint by more than the stated tolerance."""

    def __init__(self, constraint: str, residual: Sequence[float], tolerance: Sequence[float],
                 units: Sequence[str]) -> None:
        self.constraint = constraint
        self.residual = tuple(float(r) for r in residual)
        self.tolerance = tuple(float(t) for t in tolerance)
        self.units = tuple(units)
        parts = ", ".join(f"|{r:.6g}| > {t:.6g} {u}" if abs(r) > t else f"{r:.6g} {u}"
                          for r, t, u in zip(self.residual, self.tolerance, self.units))
        super().__init__(f"configuration violates constraint {constraint!r}: residual {parts}")


class SingularConstraintError(ModelError):
    """The active constraints are dependent (their Jacobian has deficient rank)."""

    def __init__(self, constraints: Sequence[str], rank: int, rows: int,
                 singular_values: Sequence[float]) -> None:
        self.constraints = tuple(constraints)
        self.rank = int(rank)
        self.rows = int(rows)
        self.singular_values = tuple(float(s) for s in singular_values)
        sv = ", ".join(f"{s:.3g}" for s in self.singular_values)
        super().__init__(
            f"constraint set {list(self.constraints)} is singular: Jacobian rank {self.rank} < "
            f"{self.rows} rows (singular values {sv})")


class IncompatibleSystemsError(ModelError):
    """Two systems that must share generalized coordinates do not."""

    def __init__(self, first: Sequence[str], second: Sequence[str]) -> None:
        self.first = tuple(first)
        self.second = tuple(second)
        super().__init__(f"systems have different coordinates: {list(self.first)} vs "
                         f"{list(self.second)}")


class StateShapeError(ModelError):
    """A state vector does not have one entry per generalized coordinate."""

    def __init__(self, name: str, shape: tuple, expected: int) -> None:
        self.name = name
        self.shape = tuple(shape)
        self.expected = int(expected)
        super().__init__(f"{name} has shape {self.shape}; expected ({self.expected},)")


class FastPathUnsupportedError(ModelError):
    """A constraint has no row form the compiled fast path understands."""

    def __init__(self, constraint: str) -> None:
        self.constraint = constraint
        super().__init__(f"constraint {constraint!r} is not supported by the fast path; "
                         "use the reference dynamics")
