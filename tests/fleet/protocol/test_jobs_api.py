"""The job API messages: round trips, a real job store behind them, error replies that
say what was wrong, and bad payloads refused with the field named."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fleet.dispatch.store import JobStore
from fleet.errors import IllegalTransitionError, JobRejected, RejectCode, UnknownJobError
from fleet.jobs import Job, JobSpec, JobState, transition
from fleet.protocol import (
    ApiError,
    ApiErrorCode,
    JobCancel,
    JobCancelReply,
    JobList,
    JobListReply,
    JobStatus,
    JobStatusReply,
    JobSubmit,
    JobSubmitReply,
    ProtocolError,
    api_error,
)
from tests.strategies import job_cancels, job_lists, job_submits

REQUESTS: dict[str, tuple[type[Any], st.SearchStrategy[Any]]] = {
    "JobSubmit": (JobSubmit, job_submits()),
    "JobCancel": (JobCancel, job_cancels),
    "JobList": (JobList, job_lists),
}
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.parametrize("name", REQUESTS)
def test_requests_round_trip(name: str) -> None:
    model, strategy = REQUESTS[name]

    @SETTINGS
    @given(strategy)
    def check(request: Any) -> None:
        payload = request.to_json()
        assert model.from_json(payload) == request
        assert model.from_json(payload.decode()) == request

    check()


@settings(max_examples=40, deadline=None)
@given(job_submits())
def test_status_of_a_stored_job_round_trips(request: JobSubmit) -> None:
    job = transition(Job.new("job-000001", request, at=request.release_time),
                     JobState.ASSIGNED, at=request.release_time + 1.0, agv="agv-3")
    status = JobStatus.from_job(job)
    assert isinstance(status, Job)
    back = JobStatus.from_json(status.to_json())
    assert back == status and back.state is JobState.ASSIGNED and back.assigned_agv == "agv-3"
    for reply in (JobStatusReply(job=status), JobCancelReply(job_id=job.id, job=status),
                  JobListReply(jobs=(status,), total=7)):
        assert type(reply).from_json(reply.to_json()) == reply


def test_a_parsed_submission_goes_to_the_store_as_it_is(tmp_path: Path) -> None:
    payload = json.dumps({
        "client_id": "erp-17", "kind": "paper_roll", "pickup": "roll-store",
        "dropoff": "press-1-feed", "priority": 5, "release_time": 12.5, "deadline": None,
        "load": {"mass_kg": 900.0, "type": "paper_roll"},
    })
    with JobStore(tmp_path / "jobs.sqlite") as store:
        first = store.submit(JobSubmit.from_json(payload), at=12.5)
        again = store.submit(JobSubmit.from_json(payload), at=13.0)
        assert (again.job.id, again.duplicate) == (first.job.id, True)
        reply = JobSubmitReply(job_id=again.job.id, duplicate=again.duplicate)
        assert json.loads(reply.to_json()) == {"job_id": "job-000001", "duplicate": True}
        changed = payload.replace("900.0", "950.0")
        with pytest.raises(JobRejected) as info:
            store.submit(JobSubmit.from_json(changed), at=14.0)
        conflict = JobSubmitReply(error=api_error(info.value))
        assert conflict.error is not None
        assert conflict.error.code is ApiErrorCode.CLIENT_ID_CONFLICT
        assert "erp-17" in conflict.error.message
        status = JobStatus.from_job(store.get(first.job.id))
        assert status.spec() == JobSpec.model_validate(json.loads(payload))


# -- errors ---------------------------------------------------------------------------------


def test_every_dispatcher_reject_code_is_an_api_error_code() -> None:
    assert {c.value for c in RejectCode} <= {c.value for c in ApiErrorCode}


@pytest.mark.parametrize(
    ("exc", "code", "words"),
    [
        (JobRejected(RejectCode.UNKNOWN_STATION, "no station 'press-9'"),
         ApiErrorCode.UNKNOWN_STATION, "no station 'press-9'"),
        (JobRejected(RejectCode.NO_CAPABLE_AGV, "1800 kg is more than any AGV carries"),
         ApiErrorCode.NO_CAPABLE_AGV, "1800 kg"),
        (UnknownJobError("job-000009"), ApiErrorCode.UNKNOWN_JOB, "no job 'job-000009'"),
        (IllegalTransitionError("job-1", "DONE", "CANCELLED"), ApiErrorCode.ILLEGAL_TRANSITION,
         "illegal transition DONE -> CANCELLED"),
        (RuntimeError("disk full"), ApiErrorCode.INTERNAL_ERROR, "RuntimeError: disk full"),
    ],
)
def test_fleet_exceptions_become_api_errors(exc: Exception, code: ApiErrorCode,
                                            words: str) -> None:
    error = api_error(exc)
    assert error.code is code and words in error.message
    assert ApiError.from_json(error.to_json()) == error


def test_replies_hold_a_result_or_an_error() -> None:
    error = ApiError(code=ApiErrorCode.UNKNOWN_JOB, message="no job 'x'")
    for bad in (lambda: JobSubmitReply(), lambda: JobSubmitReply(job_id="j", error=error),
                lambda: JobStatusReply(), lambda: JobCancelReply(job_id="j"),
                lambda: JobListReply(jobs=(), total=-1)):
        with pytest.raises(ValueError, match=r"either|total"):
            bad()
    with pytest.raises(ProtocolError, match="either job_id or error"):
        JobSubmitReply.from_json(b"{}")
    assert JobListReply(error=error).jobs == ()


@pytest.mark.parametrize(
    ("payload", "field", "words"),
    [
        ({"pickup": "a", "dropoff": "a"}, "", "pickup and dropoff are the same station 'a'"),
        ({"deadline": 1.0, "release_time": 5.0}, "", "deadline 1.0 s is not after release_time"),
        ({"priority": 11}, "priority", "less than or equal to 10"),
        ({"priority": "5"}, "priority", "valid integer (got '5')"),
        ({"priority": 2.5}, "priority", "valid integer"),
        ({"kind": "coffee"}, "kind", "got 'coffee'"),
        ({"load": {"mass_kg": 0.0}}, "load.mass_kg", "greater than 0"),
        ({"load": {"mass_kg": 10.0, "colour": "red"}}, "load.colour", "unknown field"),
        ({"pickup": ""}, "pickup", "at least 1 character"),
        ({"release_time": -1.0}, "release_time", "greater than or equal to 0"),
        ({"urgent": True}, "urgent", "unknown field"),
    ],
)
def test_bad_submissions_are_refused_with_the_field_named(payload: dict[str, Any], field: str,
                                                         words: str) -> None:
    good = {"pickup": "roll-store", "dropoff": "press-1-feed", "load": {"mass_kg": 500.0}}
    with pytest.raises(ProtocolError) as info:
        JobSubmit.from_json(json.dumps({**good, **payload}))
    exc = info.value
    assert exc.field == field and words in str(exc), exc.problems
    assert str(exc).startswith("invalid JobSubmit message: ")
    error = api_error(exc)
    assert error.code is ApiErrorCode.INVALID_MESSAGE and (error.field or "") == field


def test_an_empty_list_request_means_the_defaults() -> None:
    assert JobList.from_json(b"") == JobList() == JobList.from_json("  ")
    assert JobList.from_json(b'{"states": ["RECOVERY"], "limit": 5}').states == (
        JobState.RECOVERY,)
    with pytest.raises(ProtocolError, match="limit: Input should be less than or equal to 1000"):
        JobList.from_json(b'{"limit": 5000}')
    with pytest.raises(ProtocolError, match="states\\[0\\]"):
        JobList.from_json(b'{"states": ["LOST"]}')


@pytest.mark.parametrize("name", REQUESTS)
def test_truncated_and_wrong_typed_requests_are_refused(name: str) -> None:
    model, strategy = REQUESTS[name]

    @SETTINGS
    @given(request=strategy, data=st.data())
    def check(request: Any, data: st.DataObject) -> None:
        payload = request.to_json()
        cut = data.draw(st.integers(1, len(payload) - 1))
        with pytest.raises(ProtocolError, match=r"not valid JSON|not UTF-8"):
            model.from_json(payload[:cut])
        tree = json.loads(payload)
        key = data.draw(st.sampled_from(sorted(tree)))
        tree[key] = [tree[key]]  # an array where no field takes one
        if key == "states":
            tree[key] = {"QUEUED": 1}
        with pytest.raises(ProtocolError) as info:
            model.from_json(json.dumps(tree))
        assert info.value.field.split(".")[0].split("[")[0] == key, info.value.problems

    check()
