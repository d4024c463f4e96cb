"""Jobs in RECOVERY: the AGV that had one takes no new job until an operator decides, and
the operator's decision (delivered, returned, lost) is stored with who took it."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from fleet.dispatch.store import SCHEMA_VERSION, JobStore
from fleet.errors import JobRejected, RejectCode, UnknownJobError
from fleet.jobs import JobState
from tests.fleet.dispatch.harness import Harness, ScriptedAgent
from tests.fleet.dispatch.yard import states_of, transport


def _restarted_in_recovery(h: Harness) -> tuple[str, ScriptedAgent]:
    """A job whose AGV was lost with the load on board, and that AGV restarted: it reports
    no order and no load (a restarted agent knows nothing of its deck)."""
    job = h.submit(transport())
    h.step()
    agent = h.agent_of(job.id)
    agent.arrive()
    h.step()
    agent.finish()
    h.step()
    assert h.job(job.id).state is JobState.TO_DROPOFF and agent.loads
    h.dispatcher.on_agent_lost(agent.serial, at=h.t)
    assert h.job(job.id).state is JobState.RECOVERY
    agent.nodes, agent.order_id, agent.statuses, agent.actions, agent.loads = [], "", {}, {}, []
    h.run(2.0)
    return job.id, agent


def test_a_restarted_agent_whose_job_is_in_recovery_gets_no_new_job(h: Harness) -> None:
    job_id, held = _restarted_in_recovery(h)
    other = next(a for a in h.agents.values() if a is not held)
    # two jobs at two pickups, both AGVs idle: only the one not held may take one
    first = h.submit(transport("A", "C"))
    second = h.submit(transport("C", "B"))
    h.run(5.0)
    assigned = {h.job(first.id).assigned_agv, h.job(second.id).assigned_agv} - {None}
    assert assigned == {other.serial}
    assert held.order_id == ""                          # nothing was sent to it
    assert h.job(job_id).state is JobState.RECOVERY
    held_events = [e for e in h.dispatcher.take_events() if "is held" in e.text]
    assert held_events and job_id in held_events[0].text


@pytest.mark.parametrize(("outcome", "state"), [("delivered", JobState.DONE),
                                                ("returned", JobState.CANCELLED),
                                                ("lost", JobState.FAILED)])
def test_an_operator_decision_closes_the_job_and_frees_its_agv(
        h: Harness, outcome: str, state: JobState) -> None:
    job_id, held = _restarted_in_recovery(h)
    job = h.dispatcher.resolve_recovery(job_id, outcome, actor="anna", note="seen at B",
                                        at=h.t)
    assert job.state is state
    last = h.store.events(job_id)[-1]
    assert (last.from_state, last.to_state, last.actor) == (JobState.RECOVERY, state, "anna")
    assert last.reason is not None and outcome in last.reason and "seen at B" in last.reason
    other = next(a for a in h.agents.values() if a is not held)
    other.lose_next = 10**6                             # the other AGV takes nothing now
    h.dispatcher.on_agent_lost(other.serial, at=h.t)
    nxt = h.submit(transport("A", "C"))
    h.run(3.0, silent=(other.serial,))
    assert h.job(nxt.id).assigned_agv == held.serial
    assert h.store.verify() == []


def test_a_decision_on_a_job_not_in_recovery_is_refused_and_changes_nothing(
        h: Harness) -> None:
    job = h.submit(transport())
    h.step()
    before = h.job(job.id)
    with pytest.raises(JobRejected) as refused:
        h.dispatcher.resolve_recovery(job.id, "delivered", actor="anna", at=h.t)
    assert refused.value.code is RejectCode.NOT_IN_RECOVERY
    assert h.job(job.id) == before
    with pytest.raises(UnknownJobError):
        h.dispatcher.resolve_recovery("job-999999", "lost", actor="anna", at=h.t)
    with pytest.raises(ValueError, match="'found'"):
        h.dispatcher.resolve_recovery(job.id, "found", actor="anna", at=h.t)
    assert states_of(h.store, job.id) == states_of(h.store, before.id)


def test_a_store_of_schema_1_is_upgraded_and_keeps_its_events(tmp_path: Path) -> None:
    path = tmp_path / "jobs.db"
    with JobStore(path) as store:
        job = store.submit(transport(), at=0.0).job
        store.transition(job.id, JobState.ASSIGNED, at=1.0, agv="v1")
        urgent = store.submit(transport(priority=8), at=0.0).job
    with sqlite3.connect(path) as db:                   # as schema 1 wrote it
        db.execute("ALTER TABLE events DROP COLUMN actor")
        db.execute("UPDATE jobs SET body = json_set(body, '$.priority', 80) WHERE id = ?",
                   (urgent.id,))
        db.execute("UPDATE jobs SET body = json_set(body, '$.priority', 1000) WHERE id = ?",
                   (job.id,))
        db.execute("PRAGMA user_version=1")
    with JobStore(path) as store:
        assert store.get(urgent.id).priority == 8       # 0..1000 (80) to 0..10
        assert store.get(job.id).priority == 10         # the top of both scales
        assert [(e.to_state, e.actor) for e in store.events(job.id)] == [
            (JobState.QUEUED, None), (JobState.ASSIGNED, None)]
        store.transition(job.id, JobState.QUEUED, at=2.0, actor="ben")
        assert store.events(job.id)[-1].actor == "ben"
    with sqlite3.connect(path) as db:
        assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 2
