"""Faults that come from outside the dispatcher's happy path: an agent lost and back while
its job went to another AGV (on scripted agents: one job, never two AGVs carrying it), the
order of an agent's states, the store's lock, and what the job API takes and tells."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fleet.dispatch.admission import check_submission
from fleet.dispatch.fleet_view import AgvMode
from fleet.dispatch.service import _Sequence
from fleet.dispatch.store import JobStore, StoreLock, StoreLockedError
from fleet.errors import (
    IllegalTransitionError,
    JobRejected,
    RejectCode,
    StoreError,
    UnknownJobError,
)
from fleet.jobs import JobSpec, JobState, Load
from fleet.protocol.jobs_api import ApiErrorCode, api_error, unprintable
from tests.fleet.dispatch.harness import Harness, ScriptedAgent
from tests.fleet.dispatch.yard import states_of, transport


def _cancels(agent: ScriptedAgent) -> int:
    return sum(a.action_type == "cancelOrder" for a in agent.instant)


def _lost_and_reassigned(h: Harness) -> tuple[str, ScriptedAgent, ScriptedAgent]:
    """A job on its way to the pickup whose AGV is lost (but still runs its order, as a
    hung agent or one out of radio reach does) and which goes to the other AGV."""
    job = h.submit(transport())
    h.step()
    h.step()
    assert h.job(job.id).state is JobState.TO_PICKUP
    first = h.agent_of(job.id)
    h.dispatcher.on_agent_lost(first.serial, at=h.t)
    h.run(3.0, silent=(first.serial,))
    second = h.agent_of(job.id)
    assert second is not first and h.job(job.id).state is JobState.TO_PICKUP
    return job.id, first, second


def test_an_agent_back_with_a_withdrawn_order_is_cancelled_and_the_job_done_once(
        h: Harness) -> None:
    job_id, first, second = _lost_and_reassigned(h)
    assert first.order_id == f"{job_id}-1" and first.nodes    # it still runs the old attempt
    h.step()                                                   # it is heard again
    assert _cancels(first) == 1
    assert h.dispatcher.agv(first.serial).job_id is None
    second.arrive()
    h.step()
    second.finish()
    h.step()
    second.arrive()
    second.finish()
    h.run(3.0)
    history = states_of(h.store, job_id)
    assert history[-1] is JobState.DONE and history.count(JobState.PICKING) == 1
    assert h.job(job_id).assigned_agv == second.serial
    assert h.dispatcher.agv(first.serial).mode is AgvMode.IDLE


def test_an_agent_back_with_the_load_of_a_withdrawn_order_sends_its_job_to_recovery(
        h: Harness) -> None:
    job_id, first, second = _lost_and_reassigned(h)
    first.arrive()                         # out of reach, it went on and picked the load
    first.finish()
    assert first.loads
    h.step()
    job = h.job(job_id)
    assert job.state is JobState.RECOVERY and job.assigned_agv == first.serial
    assert job.failure_reason is not None and first.serial in job.failure_reason
    assert _cancels(first) == 1 and _cancels(second) == 1    # nothing left to pick up
    h.run(10.0)
    history = states_of(h.store, job_id)
    assert JobState.DONE not in history and history[-1] is JobState.RECOVERY
    assert h.dispatcher.agv(second.serial).job_id is None
    assert h.store.verify() == []


def test_an_agent_back_with_no_order_of_ours_and_nothing_picked_changes_nothing(
        h: Harness) -> None:
    job_id, first, second = _lost_and_reassigned(h)
    first.nodes, first.order_id, first.statuses = [], "", {}
    h.step()
    assert _cancels(first) == 0 and _cancels(second) == 0
    assert h.job(job_id).state is JobState.TO_PICKUP


def test_load_taken_puts_the_load_where_it_is_in_one_commit(tmp_path: Path) -> None:
    with JobStore(tmp_path / "jobs.db") as store:
        spec = JobSpec(pickup="A", dropoff="B", load=Load(mass_kg=1.0))
        job = store.submit(spec, at=0.0).job
        store.transition(job.id, JobState.ASSIGNED, at=1.0, agv="v2")
        store.transition(job.id, JobState.TO_PICKUP, at=1.0)
        taken = store.load_taken(job.id, "v1", at=2.0, reason="v1 has it")
        assert taken.state is JobState.RECOVERY and taken.assigned_agv == "v1"
        assert [e.to_state for e in store.events(job.id)][-4:] == [
            JobState.ASSIGNED, JobState.TO_PICKUP, JobState.PICKING, JobState.RECOVERY]
        assert store.load_taken(job.id, "v1", at=3.0, reason="again") == taken
        assert store.verify() == []
        done = store.submit(JobSpec(pickup="A", dropoff="C", load=Load(mass_kg=1.0)),
                            at=0.0).job
        store.transition(done.id, JobState.CANCELLED, at=1.0)
        with pytest.raises(IllegalTransitionError):
            store.load_taken(done.id, "v1", at=2.0, reason="late")


# ======================================================== the order of an agent's states
def test_states_count_by_header_id_and_a_stray_mark_does_not_blind_for_good() -> None:
    sequence = _Sequence(10)
    assert sequence.take(11) == ""              # in order, whatever the timestamps say
    assert sequence.take(11) == "dropped"       # the same state again
    assert sequence.take(5) == "dropped"        # a late one
    assert sequence.take(2 ** 31) == ""         # a stray headerId far ahead
    # the agent's own states, below that mark: a few in a row start the count anew
    assert [sequence.take(h) for h in (12, 13, 14, 15)] == ["dropped", "dropped",
                                                             "restarted", ""]
    wrapping = _Sequence(2 ** 32 - 1)
    assert wrapping.take(0) == ""               # headerIds wrap to 0 after the uint32 maximum


# ================================================================= the store's lock
def test_a_second_holder_of_the_store_lock_is_refused_with_the_holders_pid(
        tmp_path: Path) -> None:
    store = tmp_path / "jobs.db"
    with StoreLock(store, owner="first") as first:
        assert first.held
        second = StoreLock(store, owner="second")
        with pytest.raises(StoreLockedError) as refused:
            second.acquire()
        assert f"first pid {os.getpid()}" in str(refused.value)
        assert str(store) in str(refused.value)
        told: list[str] = []
        assert not second.acquire(wait=True, poll_s=0.01, on_wait=told.append,
                                  stop=lambda: bool(told))
        assert told and "first pid" in told[0] and not second.held
    # released (as the kernel does when a holder dies): the next one gets it
    with StoreLock(store, owner="third") as third:
        assert third.held and "third pid" in third.holder()


# ============================================================= the job API's hygiene
def test_names_that_would_forge_a_log_line_are_refused() -> None:
    for bad in ("RS1\nfleet.dispatch.service WARNING forged", "RS1\x00", "RS1\u202egnp"):
        spec = JobSpec(pickup=bad, dropoff="P1-feed", load=Load(mass_kg=1.0))
        with pytest.raises(JobRejected, match="pickup: holds the character") as refused:
            check_submission(spec, now=0.0)
        assert refused.value.code is RejectCode.INVALID_JOB
        assert unprintable(refused.value.reason) is None      # the reason itself is clean
    assert unprintable("RS1 north\u00a0\u00e9") is None


def test_a_release_time_far_ahead_and_a_deadline_past_are_refused() -> None:
    spec = JobSpec(pickup="A", dropoff="B", load=Load(mass_kg=1.0))
    check_submission(spec, now=100.0)
    with pytest.raises(JobRejected, match="release_time") as far:
        check_submission(spec.model_copy(update={"release_time": 1e308}), now=100.0)
    assert far.value.code is RejectCode.INVALID_JOB
    with pytest.raises(JobRejected, match="deadline: 50 s has passed"):
        check_submission(spec.model_copy(update={"deadline": 50.0}), now=100.0)
    check_submission(spec.model_copy(update={"deadline": 150.0}), now=100.0)


def test_an_unknown_job_reply_does_not_show_where_the_store_is(tmp_path: Path) -> None:
    with JobStore(tmp_path / "jobs.db") as store, pytest.raises(UnknownJobError) as unknown:
        store.get("job-999999")
    error = api_error(unknown.value)
    assert error.code is ApiErrorCode.UNKNOWN_JOB and error.message == "no job 'job-999999'"
    assert str(tmp_path) not in api_error(StoreError(tmp_path / "jobs.db", "corrupt")).message
