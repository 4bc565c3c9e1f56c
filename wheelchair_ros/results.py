"""One shape for every solver, analysis and search result (like SciPy's ``OptimizeResult``).

Every result is a frozen dataclass deriving from :class:`Result` with three fields:

* ``success`` (bool): the result can be used;
* ``status`` (:class:`Status`): ``SUCCESS`` or the kind of failure, shared by all solvers;
* ``message`` (str, one line): what happened, e.g. ``"converged"`` or the phase that failed.

Results are never mutated once returned: code that refines a result builds a new one with
:func:`dataclasses.replace`.  ``converged`` is a deprecated alias of ``success`` (one release).
No ROS here: the nodes map ``success`` onto their message fields.
"""

from __future__ import annotations

import warnings
from enum import IntEnum

__all__ = ["Status", "Result", "failure"]


class Status(IntEnum):
    """Why a result is (not) a success.  0 is success; the others are failure kinds."""

    SUCCESS = 0
    NOT_CONVERGED = 1
    """An iteration (Newton, relaxation, root finding) stopped short of its tolerance."""
    INTEGRATION_FAILED = 2
    """The integrator could not reach the end time (step limit, underflow, non-finite state)."""
    INADMISSIBLE = 3
    """A solution was found but breaks a modelling rule (e.g. a lock time the elbow cannot reach)."""
    PART_FAILED = 4
    """A part of a composite result (a phase of a stroke, a cell of a grid) failed: see ``message``."""
    INVALID_INPUT = 5
    """The parameters were refused (the message names the parameter)."""
    CANCELLED = 6
    """Stopped on request before it was done."""


def failure(success: bool, kind: Status) -> Status:
    """``Status.SUCCESS`` if ``success``, else ``kind`` (a helper for constructing results)."""
    return Status.SUCCESS if success else Status(kind)


class Result:
    """Base of the result dataclasses: checks the three fields and keeps the ``converged`` alias.

    Subclasses are ``@dataclass(frozen=True)`` and declare ``success: bool``, ``status: Status``
    and ``message: str``.  ``status`` is coerced to :class:`Status`; ``success`` must agree with
    it; a multi-line ``message`` is joined into one line."""

    __slots__ = ()

    def __post_init__(self) -> None:
        status = Status(self.status)
        object.__setattr__(self, "status", status)
        object.__setattr__(self, "success", bool(self.success))
        if self.success != (status is Status.SUCCESS):
            raise ValueError(f"{type(self).__name__}: success={self.success} contradicts status {status.name}")
        if "\n" in self.message:  # one line: a multi-line text (e.g. from a library) is joined
            object.__setattr__(self, "message", "; ".join(ln.strip() for ln in self.message.splitlines() if ln.strip()))

    @property
    def converged(self) -> bool:
        """Deprecated alias of ``success`` (kept for one release)."""
        warnings.warn(f"{type(self).__name__}.converged is deprecated; use .success (and .status)",
                      DeprecationWarning, stacklevel=2)
        return self.success
