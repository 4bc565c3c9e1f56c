"""One shape for results (wheelchair_ros.results): success, status, message; frozen; the alias."""

import dataclasses

import numpy as np
import pytest

from wheelchair_ros.analysis.cycles import PushDetection, detect_pushes
from wheelchair_ros.analysis.gaps import GapReport
from wheelchair_ros.analysis.pipeline import AnalysisResult
from wheelchair_ros.model.bvp import NewtonOutcome, PhaseSolution
from wheelchair_ros.model.impact import ImpactResult
from wheelchair_ros.model.inverse import InverseResult
from wheelchair_ros.model.search import GridCell, GridResult
from wheelchair_ros.model.stroke import LockFamily, LockFamilyMember, StrokeResult
from wheelchair_ros.results import Result, Status, failure

RESULTS = (PhaseSolution, NewtonOutcome, ImpactResult, StrokeResult, InverseResult, LockFamilyMember, LockFamily,
           GridCell, GridResult, PushDetection, AnalysisResult, GapReport)


@pytest.mark.parametrize("cls", RESULTS, ids=lambda c: c.__name__)
def test_every_result_has_the_shape(cls):
    assert issubclass(cls, Result) and dataclasses.is_dataclass(cls)
    assert cls.__dataclass_params__.frozen
    names = {f.name for f in dataclasses.fields(cls)}
    assert {"success", "status", "message"} <= names


def _outcome(**kw):
    args = dict(x=np.zeros(2), residual=0.0, iterations=3, success=True, status=Status.SUCCESS, message="converged")
    return NewtonOutcome(**{**args, **kw})


def test_frozen_and_replace():
    out = _outcome()
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.success = False
    failed = dataclasses.replace(out, success=False, status=Status.NOT_CONVERGED, message="no convergence")
    assert out.success and not failed.success and failed.status is Status.NOT_CONVERGED


def test_status_is_coerced_and_must_agree_with_success():
    assert _outcome(status=0).status is Status.SUCCESS
    with pytest.raises(ValueError, match="contradicts"):
        _outcome(success=False)
    with pytest.raises(ValueError, match="contradicts"):
        _outcome(status=Status.NOT_CONVERGED)
    assert failure(True, Status.CANCELLED) is Status.SUCCESS and failure(False, Status.CANCELLED) is Status.CANCELLED


def test_message_is_one_line():
    assert _outcome(message="first\n  second\n").message == "first; second"


def test_converged_is_a_deprecated_alias():
    out = _outcome(success=False, status=Status.NOT_CONVERGED, message="no")
    with pytest.warns(DeprecationWarning, match="use .success"):
        assert out.converged is False


def test_push_detection_counts_its_pushes():
    d = np.full(40, 0.30)
    d[5:12] = d[20:28] = 0.186
    found = detect_pushes(d, push_distance=0.186)
    assert found.success and found.status is Status.SUCCESS and found.message.startswith("2 push(es) detected")
