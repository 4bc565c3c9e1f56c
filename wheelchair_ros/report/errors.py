"""The report's bad-input error: a SOURCE (or a file in it) that cannot be reported on."""

from __future__ import annotations

from wheelchair_ros.errors import WheelchairError


class ReportSourceError(WheelchairError, ValueError):
    """``source`` (a path, or what in it) and the rule it breaks, with what to do."""

    def __init__(self, source: str, problem: str) -> None:
        self.source, self.problem = str(source), problem
        super().__init__(f"{source}: {problem}")
