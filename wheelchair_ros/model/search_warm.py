"""Imported by the search's fork server (:data:`wheelchair_ros.model.search_backends.PRELOAD`):
solves one stroke, so that every worker process forked from the server starts with the model's
compiled kernels loaded (numba loads a cached kernel on its first call, per process: seconds for
the stroke solver's kernels on a busy 2-core machine).  Not for other use."""

from __future__ import annotations


def warm() -> bool:
    """Solve the default stroke (thesis 9.2's parameters) once; True if it solved."""
    from wheelchair_ros.model.stroke import StrokeParameters, solve_stroke

    try:
        return solve_stroke(StrokeParameters()).success
    except Exception:        # noqa: BLE001 -- a warm-up only saves time; a worker meets a real error itself
        return False


WARM = warm()
