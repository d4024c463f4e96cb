"""The job model and its state machine: every legal transition, every illegal one, the rules."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from fleet.errors import IllegalTransitionError
from fleet.jobs import (
    ASSIGNABLE_STATES,
    LOAD_MAY_BE_ON_BOARD,
    OPEN_STATES,
    TERMINAL_STATES,
    TRANSITIONS,
    Job,
    JobState,
    Load,
    apply_transition,
    forward_path,
    is_legal,
    transition,
)
from tests.fleet.jobhelpers import PATH_TO, make_job, spec, step_args

S = JobState
LEGAL = [(a, b) for a in JobState for b in sorted(TRANSITIONS[a])]
ILLEGAL = [(a, b) for a, b in itertools.product(JobState, JobState) if b not in TRANSITIONS[a]]


def test_table_shape() -> None:
    assert set(TRANSITIONS) == set(JobState)
    assert all(not TRANSITIONS[s] for s in TERMINAL_STATES)
    assert all(TRANSITIONS[s] for s in OPEN_STATES)
    # once the load may be on board, the job never goes back to the queue or to an AGV
    for state in LOAD_MAY_BE_ON_BOARD:
        assert not TRANSITIONS[state] & {S.QUEUED, S.ASSIGNED, S.TO_PICKUP, S.PICKING}
    # reassignment until pickup: every assignable state but QUEUED may return to QUEUED
    assert {s for s in JobState if S.QUEUED in TRANSITIONS[s]} == ASSIGNABLE_STATES - {S.QUEUED}
    assert len(LEGAL) == 27


@pytest.mark.parametrize(("src", "dst"), LEGAL, ids=[f"{a}->{b}" for a, b in LEGAL])
def test_each_legal_transition(src: JobState, dst: JobState) -> None:
    job = make_job(src)
    before = job.model_copy(deep=True)
    args = step_args(job, dst)
    new, event = apply_transition(job, dst, at=100.0, **args)
    assert new.state is dst
    assert new.version == job.version + 1
    assert new.timestamps[dst] == 100.0 and new.updated_at == 100.0
    assert job == before, "the old job was changed"
    assert (event.job_id, event.from_state, event.to_state, event.at) == (job.id, src, dst, 100.0)
    assert event.reason == args["reason"]
    assert new.attempt == job.attempt + (dst is S.ASSIGNED)
    if dst is S.ASSIGNED:
        assert new.assigned_agv == args["agv"] != job.assigned_agv
        assert event.agv == args["agv"]
    elif dst is S.QUEUED:
        assert new.assigned_agv is None
        assert event.agv == job.assigned_agv is not None
    else:
        assert new.assigned_agv == job.assigned_agv
    if dst in (S.FAILED, S.RECOVERY):
        assert new.failure_reason == args["reason"]
    assert new.spec() == job.spec()


@pytest.mark.parametrize(("src", "dst"), ILLEGAL, ids=[f"{a}->{b}" for a, b in ILLEGAL])
def test_each_illegal_transition_raises_naming_job_and_states(src: JobState,
                                                              dst: JobState) -> None:
    job = make_job(src, job_id="job-000042")
    with pytest.raises(IllegalTransitionError) as info:
        transition(job, dst, at=100.0, agv="agv-9" if dst is S.ASSIGNED else None, reason="x")
    err = info.value
    assert (err.job_id, err.from_state, err.to_state) == ("job-000042", src.value, dst.value)
    assert "job-000042" in str(err) and f"{src} -> {dst}" in str(err)
    assert not is_legal(src, dst)


def test_assignment_needs_an_agv_and_reassignment_another_one() -> None:
    with pytest.raises(IllegalTransitionError, match="needs an agv"):
        transition(make_job(S.QUEUED), S.ASSIGNED, at=5.0)
    for state in (S.ASSIGNED, S.TO_PICKUP):
        job = make_job(state)
        assert job.assigned_agv == "agv-1"
        with pytest.raises(IllegalTransitionError, match="another agv"):
            transition(job, S.ASSIGNED, at=10.0, agv="agv-1")
        moved = transition(job, S.ASSIGNED, at=10.0, agv="agv-7", reason="agv-7 is nearer")
        assert moved.assigned_agv == "agv-7" and moved.state is S.ASSIGNED


def test_unassignment_clears_the_agv_and_takes_none() -> None:
    job = make_job(S.TO_PICKUP)
    with pytest.raises(IllegalTransitionError, match="takes no agv"):
        transition(job, S.QUEUED, at=10.0, agv="agv-1")
    back = transition(job, S.QUEUED, at=10.0, reason="agv-1 lost")
    assert back.assigned_agv is None and back.state is S.QUEUED
    again = transition(back, S.ASSIGNED, at=11.0, agv="agv-1")
    assert again.timestamps[S.QUEUED] == 10.0 and again.timestamps[S.ASSIGNED] == 11.0
    assert (job.attempt, again.attempt) == (1, 2), "each assignment is a new attempt"


@pytest.mark.parametrize("dst", [S.FAILED, S.RECOVERY])
@pytest.mark.parametrize("reason", [None, "", "   "])
def test_failure_and_recovery_need_a_reason(dst: JobState, reason: str | None) -> None:
    with pytest.raises(IllegalTransitionError, match="needs a reason"):
        transition(make_job(S.TO_DROPOFF), dst, at=50.0, reason=reason)


def test_only_the_assigned_agv_may_act_on_a_job() -> None:
    job = make_job(S.TO_PICKUP)
    with pytest.raises(IllegalTransitionError, match="assigned to 'agv-1', not 'agv-2'"):
        transition(job, S.PICKING, at=10.0, agv="agv-2")
    assert transition(job, S.PICKING, at=10.0, agv="agv-1").state is S.PICKING
    with pytest.raises(IllegalTransitionError, match="has no agv"):
        transition(make_job(S.QUEUED), S.CANCELLED, at=10.0, agv="agv-1")


def test_time_must_not_go_backwards() -> None:
    job = make_job(S.ASSIGNED, start=20.0)
    with pytest.raises(IllegalTransitionError, match="before the job's last transition"):
        transition(job, S.TO_PICKUP, at=20.5)
    with pytest.raises(IllegalTransitionError, match="before"):
        transition(job, S.TO_PICKUP, at=float("nan"))
    assert transition(job, S.TO_PICKUP, at=21.0).updated_at == 21.0


def test_recovery_is_open_not_assignable_and_never_requeued() -> None:
    job = make_job(S.RECOVERY)
    assert job.is_open and job.state not in ASSIGNABLE_STATES
    assert job.failure_reason == "to RECOVERY"
    for dst in (S.QUEUED, S.ASSIGNED, S.TO_PICKUP, S.PICKING):
        with pytest.raises(IllegalTransitionError):
            transition(job, dst, at=99.0, agv="agv-2" if dst is S.ASSIGNED else None)
    resumed = transition(job, S.TO_DROPOFF, at=99.0, agv="agv-1", reason="agv-1 came back")
    assert resumed.assigned_agv == "agv-1" and resumed.failure_reason == "to RECOVERY"


@pytest.mark.parametrize("state", [S.PICKING, S.TO_DROPOFF, S.DROPPING])
def test_a_loaded_job_cannot_be_cancelled(state: JobState) -> None:
    with pytest.raises(IllegalTransitionError, match=f"{state} -> CANCELLED"):
        transition(make_job(state), S.CANCELLED, at=99.0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(list(JobState)), st.sampled_from(["agv-1", "agv-2"])),
                max_size=25))
def test_random_walks_follow_the_table(steps: list[tuple[JobState, str]]) -> None:
    job = make_job(S.QUEUED)
    for i, (dst, agv) in enumerate(steps, start=1):
        legal_pair = is_legal(job.state, dst)
        same_agv = dst is S.ASSIGNED and agv == job.assigned_agv and job.state is not S.QUEUED
        try:
            new = transition(job, dst, at=float(i), reason="walk",
                             agv=agv if dst is S.ASSIGNED else None)
        except IllegalTransitionError:
            assert not legal_pair or same_agv
            continue
        assert legal_pair and not same_agv
        assert new.version == job.version + 1
        # an AGV is held exactly while the job is with a vehicle (or was, for the record)
        if new.state in (S.ASSIGNED, S.TO_PICKUP) or new.state in LOAD_MAY_BE_ON_BOARD:
            assert new.assigned_agv is not None
        if new.state is S.QUEUED:
            assert new.assigned_agv is None
        job = new


def test_forward_path_follows_the_progress_chain() -> None:
    assert forward_path(S.QUEUED, S.QUEUED) == ()
    assert forward_path(S.TO_PICKUP, S.TO_DROPOFF) == (S.PICKING, S.TO_DROPOFF)
    assert forward_path(S.PICKING, S.DONE) == (S.TO_DROPOFF, S.DROPPING, S.DONE)
    assert forward_path(S.QUEUED, S.DONE) == PATH_TO[S.DONE]
    assert forward_path(S.RECOVERY, S.DONE) == (S.DONE,)
    assert forward_path(S.RECOVERY, S.DROPPING) == (S.DROPPING,)
    for src, dst in [(S.DONE, S.QUEUED), (S.TO_DROPOFF, S.PICKING), (S.QUEUED, S.FAILED),
                     (S.QUEUED, S.RECOVERY), (S.CANCELLED, S.DONE)]:
        with pytest.raises(ValueError, match="cannot be reached forwards"):
            forward_path(src, dst)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("dropoff", "roll-store", "same station"),
    ("deadline", 0.0, "not after release_time"),
    ("priority", 11, "less than or equal to 10"),
    ("priority", -1, "greater than or equal to 0"),
    ("release_time", float("inf"), "finite"),
    ("pickup", "", "at least 1 character"),
    ("client_id", "x" * 129, "at most 128 characters"),
    ("load", {"mass_kg": 0.0}, "greater than 0"),
    ("load", {"mass_kg": 10.0, "colour": "red"}, "Extra inputs"),
    ("kind", "rocket", "Input should be"),
])
def test_bad_specs_are_refused_naming_the_field(field: str, value: object, message: str) -> None:
    with pytest.raises(ValidationError, match=message) as info:
        spec(**{field: value})
    assert field in str(info.value) or field == "dropoff"


def test_job_round_trips_through_json_and_is_frozen() -> None:
    job = make_job(S.DONE)
    again = Job.model_validate_json(job.model_dump_json())
    assert again == job and again.timestamps[S.DONE] == 6.0
    assert job.spec() == spec()
    with pytest.raises(ValidationError):
        job.state = S.QUEUED  # type: ignore[misc]
    with pytest.raises(ValidationError):
        Load(mass_kg=float("nan"))
