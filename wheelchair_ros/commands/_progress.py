"""Progress bars of the long commands (analyze, inverse, bag recover): tqdm on stderr, drawn only
when stderr is a terminal, so a piped run, a log file or ``--json`` output stays clean."""

from __future__ import annotations

import sys


def shown(quiet: bool = False) -> bool:
    """Whether a bar is drawn: stderr is a terminal and the command was not asked for machine output."""
    isatty = getattr(sys.stderr, "isatty", None)
    return not quiet and bool(isatty and isatty())


def bar(total: float | None, desc: str, *, unit: str = "it", quiet: bool = False, **kwargs):
    """A tqdm bar on stderr (``leave=False``: it is wiped when done, the command's own lines stay);
    a silent one (updates accepted, nothing drawn) unless :func:`shown`."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=not shown(quiet), leave=False,
                dynamic_ncols=True, **kwargs)


class Stages:
    """A bar over a command's stages (``total`` of them). :meth:`start` ends the running stage and
    prints the next one's line to stderr, above the bar when there is one (as the command prints
    it without a bar); :meth:`say` prints a line in between; :meth:`close` ends the last stage."""

    def __init__(self, total: int, desc: str, *, quiet: bool = False) -> None:
        self.bar = bar(total, desc, unit="stage", quiet=quiet, mininterval=0)   # few updates: draw each
        self.running = False

    def say(self, line: str) -> None:
        if self.bar.disable:
            print(line, file=sys.stderr)
        else:
            self.bar.write(line, file=sys.stderr)

    def start(self, line: str) -> None:
        """The next stage, with ``line``."""
        if self.running:
            self.bar.update(1)
        self.running = True
        self.say(line)

    def close(self) -> None:
        if self.running:
            self.bar.update(1)
            self.running = False
        self.bar.close()
