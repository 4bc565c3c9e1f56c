"""``wheelchair-ros report SOURCE --out DIR``: one self-contained HTML page of a result (issue 16).

Each kind of SOURCE is one module with ``NAME``, ``DESCRIBES`` (what it accepts, for the refusal
message), ``recognise(path) -> bool`` and ``build(path, out, **options) -> Page``; :data:`KINDS`
names them in the order they are tried (a stroke and an inverse result, an analyze folder, a
recorded bag, a search folder, a calibration); another kind is one more module there. The page is written only once complete (:func:`.html.write_page`).

The kind modules are imported by :func:`kinds`, when a page is built: ``solve --json`` imports
:mod:`.inputs` (its ``inputs`` record) without paying for every kind.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from wheelchair_ros.report.errors import ReportSourceError

KINDS = ("stroke", "inverse", "trial", "bag", "search", "calibration")
"""The report kinds' modules in this package, tried in this order (the first that recognises SOURCE builds its page)."""


def kinds() -> tuple:
    """The kind modules of :data:`KINDS`, in order."""
    return tuple(importlib.import_module(f"{__name__}.{name}") for name in KINDS)


def kind_of(source: Path):
    """The kind module that recognises ``source``; ReportSourceError listing every kind when none does."""
    if not source.exists():
        raise ReportSourceError(str(source), "no such file or directory")
    for kind in kinds():
        if kind.recognise(source):
            return kind
    what = "; ".join(f"{k.NAME}: {k.DESCRIBES}" for k in kinds())
    raise ReportSourceError(str(source), f"none of the report kinds ({what}); give one of them")


def write_report(source: str | Path, out: str | Path, **options) -> tuple[str, Path]:
    """Build the page of ``source`` and write ``out/index.html``; returns (kind name, page path).
    ``options`` go to the kind's build (``markers``: the marker set a bag's markers are analysed with)."""
    from wheelchair_ros.report.html import write_page

    source, out = Path(source), Path(out)
    kind = kind_of(source)
    page = kind.build(source, out, **options)
    return kind.NAME, write_page(page, out)
