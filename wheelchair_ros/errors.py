"""The project's common base of bad-input errors.

Every error the project raises for input it cannot use (a file, a field in it, a request, an
option) derives from :class:`WheelchairError` and names that file, field or option and the rule it
breaks, so a caller can report it as one line without digging: the CLI does
(``wheelchair_ros.cli``). A bug is never one of these: it keeps its traceback.
"""

from __future__ import annotations

from typing import Any


class WheelchairError(Exception):
    """Base class: input the project cannot use; the message names where and why."""


class OptionError(WheelchairError, ValueError):
    """A command-line option whose value breaks a rule argparse cannot check alone (one that
    depends on another option or on the file system)."""

    def __init__(self, option: str, value: Any, rule: str) -> None:
        self.option, self.value, self.rule = option, value, rule
        super().__init__(f"argument {option}: {value!r}: {rule}")
