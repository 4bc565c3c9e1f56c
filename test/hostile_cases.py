"""The registry of hostile inputs the tests try: what `tools/reliability_table.py` counts.

A hostile test file (bad CLI input, bad bag, bad service request, a killed node, a full disk)
exports ``HOSTILE_CASES``: a list of :class:`Case`, one per input it tries, each with the ``id`` of the
test (its parametrize id, or the test function's name) that tries it. The tool finds every
``test/*.py`` with a top-level ``HOSTILE_CASES``, tallies them by kind for ``docs/reliability.md`` and,
with ``--run``, runs those files and joins each case to its test's outcome.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Case:
    """One hostile input: ``kind`` groups it in the table (e.g. ``"CLI solve"``, ``"bag recover"``,
    ``"stroke_solver request"``), ``what`` says what was tried, ``expected`` the outcome the test
    asserts, ``test_id`` names that test."""

    kind: str
    what: str
    expected: str
    test_id: str
