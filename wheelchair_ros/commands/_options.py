"""Argument types shared by the commands: numbers refused at parse time when they make no sense.

Each is an argparse ``type=``; a bad value is a usage error naming the option (argparse adds
``argument --rate:``) and the rule, e.g. ``wheelchair-ros launch: error: argument --rate: 'nan' is
not a finite number``. NaN and infinity are never accepted.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path


def finite(text: str) -> float:
    """Any finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def finite_positive(text: str) -> float:
    """A finite number > 0."""
    value = finite(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return value


def finite_nonnegative(text: str) -> float:
    """A finite number >= 0."""
    value = finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must not be negative")
    return value


def whole(minimum: int) -> Callable[[str], int]:
    """A whole number >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} must be at least {minimum}")
        return value

    parse.__name__ = f"whole number >= {minimum}"
    return parse


def bounded(limit: float, why: str) -> Callable[[str], float]:
    """A finite number of magnitude at most ``limit``; ``why`` says what the bound stands for."""
    def parse(text: str) -> float:
        value = finite(text)
        if abs(value) > limit:
            raise argparse.ArgumentTypeError(f"{text!r} is out of range: |value| <= {limit:g} ({why})")
        return value

    parse.__name__ = f"number within +-{limit:g}"
    return parse


def writable_file(option: str, path: str | Path) -> None:
    """Raise :class:`~wheelchair_ros.errors.OptionError` unless ``path``'s directory exists and is
    a directory, so a command fails before its work rather than after it (``--plot``)."""
    from wheelchair_ros.errors import OptionError

    parent = Path(path).parent
    if not parent.is_dir():
        raise OptionError(option, str(path), f"no directory {parent} to write into")
    if Path(path).is_dir():
        raise OptionError(option, str(path), "is a directory, not a file name")
