"""What a ``solve --json`` or ``inverse --json`` result was made from, so a report can solve it again.

The JSON holds the ledger, not the trajectory; the report re-solves from the recorded inputs
(deterministic) and checks that it gets the JSON's muscle energy again (:data:`AGREE_J`), so a
changed input file is refused rather than drawn as if it were the stroke of the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from wheelchair_ros.report.errors import ReportSourceError

AGREE_J = 1e-9
"""The re-solved muscle energy must equal the JSON's to this (J): the same code on the same inputs
gives the same numbers; the JSON prints 17 significant digits."""


def recorded_inputs(args: argparse.Namespace, names: tuple[str, ...]) -> dict[str, Any]:
    """The options ``names`` of a command as given, with the working directory they are relative to
    (the ``inputs`` of ``solve --json`` and ``inverse --json``)."""
    return {"cwd": os.getcwd(), **{n: getattr(args, n, None) for n in names}}


def read_json(path: Path) -> dict:
    """The JSON object of ``path`` (ReportSourceError naming the file when it is not one)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReportSourceError(str(path), f"not a JSON file ({exc})") from None
    if not isinstance(data, dict):
        raise ReportSourceError(str(path), "the JSON is not an object: not a solve or inverse result")
    return data


def resolved(inputs: dict, name: str) -> str | None:
    """Option ``name`` of ``inputs`` as the command read it, from here: a relative path joined to the
    recorded working directory; a bare name (``piston_cycle_1.yaml``, no directory part) left to the
    installed config/ lookup, which never reads the working directory (wheelchair_ros.share)."""
    value = inputs.get(name)
    return None if value is None else _as_read(inputs, name, str(value))


def _as_read(inputs: dict, name: str, text: str) -> str:
    """:func:`resolved`'s rule for one value ``text`` of option ``name``."""
    if Path(text).is_absolute() or ("/" not in text and name != "trajectory"):
        return text
    return str(Path(inputs.get("cwd") or ".") / text)


def stroke_parameters(source: Path, data: dict, *, athlete_key: str = "athlete"):
    """The StrokeParameters a ``solve``/``inverse`` JSON result was solved with: its ``inputs``
    (``params``, ``set``, ``athlete``), else the first of its ``files`` (a JSON written before
    ``inputs`` existed; the agreement check then says whether that was enough)."""
    from wheelchair_ros.commands.solve import parse_overrides
    from wheelchair_ros.model.stroke import load_stroke_parameters

    inputs = data.get("inputs")
    if isinstance(inputs, dict) and inputs.get("params"):
        overrides = parse_overrides(list(inputs.get("set") or []))
        if "system" in overrides:        # --set system=FILE: a path, read from the recorded directory
            overrides["system"] = _as_read(inputs, "system", overrides["system"])
        athlete = resolved(inputs, athlete_key)
        if athlete:
            overrides["system"] = athlete
        return load_stroke_parameters(resolved(inputs, "params"), overrides)
    files = data.get("files") or []
    if not files:
        raise ReportSourceError(str(source), "names neither its inputs nor its files: the stroke cannot be solved "
                                "again to draw it; run solve/inverse with --json again")
    return load_stroke_parameters(files[0])


def check_agrees(source: Path, data: dict, muscle_energy: float, what: str) -> None:
    """Refuse when the re-solved muscle energy differs from the JSON's (an input changed since)."""
    want = data.get("muscle_energy_J")
    if want is None or not abs(float(want) - muscle_energy) <= AGREE_J:
        raise ReportSourceError(str(source), f"solving {what} again from its inputs gives a muscle energy of "
                                f"{muscle_energy!r} J, the file says {want!r} J: an input file changed since the "
                                f"result was written (or the result names no inputs); run it again with --json and "
                                f"report on the new result")
