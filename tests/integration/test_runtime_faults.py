"""Faults with real processes: a killed agent, a killed and restarted dispatcher, a restarted
router. Each fleet runs in real time (x10) without the production plan; the test submits its
own jobs through the job API and follows them on ``fleet/{site}/jobs/*``."""

from __future__ import annotations

import re
import signal
import time
from pathlib import Path

import pytest

from fleet.dispatch.store import JobStore
from fleet.jobs import JobState
from fleet.transport import LivelinessWatch, wait_for_router
from tests.integration.fleet import JobWatch, client, start_fleet, submit
from tests.integration.procs import ProcessPool

# Bound of the waits for a lost agent to be noticed, s: a hang guard, well above the 2 s
# lease a hung agent's token outlives.
LOSS_WAIT_S = 30.0
# Bounds of what a fleet at x5 does in wall time: drive to a station, dwell, drive on.
DRIVE_S = 60.0
ACTIVE = {"ASSIGNED", "TO_PICKUP"}
LOADED = {"PICKING", "TO_DROPOFF", "DROPPING"}
TOKEN = "uagv/v2/agvfleet/{}/connection"

# Longer than the default bound: each test starts a fleet and follows jobs that drive in real
# time, a few minutes on two busy cores.
pytestmark = pytest.mark.timeout(600)


def _lost_line(serial: str) -> str:
    return rf"agent {serial} lost \(no liveliness token"


def test_a_killed_agent_is_noticed_its_job_reassigned_or_flagged_for_recovery(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=("agv01", "agv02"))
    with client(endpoint) as session, JobWatch(session) as jobs:
        job = submit(session, "CUT-out", "FOLD-in")
        first = jobs.wait(job, {"TO_PICKUP"}, timeout_s=DRIVE_S, procs=procs)
        victim = first.assigned_agv
        assert victim in fleet.agents
        other = next(s for s in fleet.agents if s != victim)
        mark, seen = len(fleet.dispatcher.log_text()), len(jobs.states(job))
        fleet.agents[victim].kill()
        # noticed, and the job goes back to the queue (not yet picked up)
        fleet.dispatcher.wait_for_log(_lost_line(victim), timeout_s=LOSS_WAIT_S, start=mark)
        jobs.wait_seen(job, "QUEUED", after=seen, timeout_s=LOSS_WAIT_S, procs=procs)
        again = jobs.wait(job, ACTIVE | LOADED, timeout_s=DRIVE_S, procs=procs)
        assert again.assigned_agv == other and again.attempt == first.attempt + 1
        # now the load is on board of the other one: killing it flags the job for recovery
        jobs.wait(job, {"TO_DROPOFF"}, timeout_s=2 * DRIVE_S, procs=procs)
        mark = len(fleet.dispatcher.log_text())
        fleet.agents[other].kill()
        fleet.dispatcher.wait_for_log(_lost_line(other), timeout_s=LOSS_WAIT_S, start=mark)
        flagged = jobs.wait(job, {"RECOVERY"}, timeout_s=LOSS_WAIT_S, procs=procs)
        assert flagged.failure_reason is not None and other in flagged.failure_reason
        states = jobs.states(job)
    # never silently redone: after the load went on board the job never went back to the queue
    loaded_at = states.index(JobState.PICKING)
    assert JobState.QUEUED not in states[loaded_at:]
    assert fleet.dispatcher.running and fleet.world is not None and fleet.world.running


def _events_by_job(store: Path) -> dict[str, list[JobState]]:
    with JobStore(store) as opened:
        out: dict[str, list[JobState]] = {}
        for event in opened.events():
            out.setdefault(event.job_id, []).append(event.to_state)
        return out


def test_a_killed_dispatcher_restarts_on_its_store_and_loses_or_repeats_nothing(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=("agv01", "agv02"))
    with client(endpoint) as session, JobWatch(session) as jobs:
        loaded = submit(session, "CUT-out", "FOLD-in", client_id="c-loaded")
        queued = [submit(session, "CUT-in", "FG1", client_id=f"c-{k}") for k in range(2)]
        jobs.wait(loaded, {"TO_DROPOFF"}, timeout_s=2 * DRIVE_S, procs=procs)
        before = {j: jobs.latest(j) for j in (loaded, *queued)}
        open_before = sum(1 for j in before.values() if j is not None and j.is_open)
        fleet.dispatcher.kill()
        restarted = fleet.start_dispatcher()
        ready = re.search(r"(\d+) open job\(s\) recovered", restarted.log_text())
        assert ready is not None and int(ready.group(1)) == open_before
        # both agents are heard again and agreed with, and the loaded job finishes
        for serial in fleet.agents:
            restarted.wait_for_log(rf"recovery: {serial} resynchronised", timeout_s=DRIVE_S)
        jobs.wait(loaded, {"DONE"}, timeout_s=2 * DRIVE_S, procs=procs)
        # a submission repeated after the restart is the same job, not a second one
        assert submit(session, "CUT-in", "FG1", client_id="c-0") == queued[0]
    for process in reversed(procs.processes):
        process.stop()
    events = _events_by_job(fleet.store)
    assert set(events) == {loaded, *queued}                       # nothing lost, nothing new
    for job_id, states in events.items():
        assert states.count(JobState.DONE) <= 1, (job_id, states)
        if JobState.PICKING in states:                            # never picked up twice
            after = states[states.index(JobState.PICKING) + 1:]
            assert JobState.PICKING not in after and JobState.QUEUED not in after, states
    assert events[loaded][-1] is JobState.DONE


def test_after_a_router_restart_everyone_reconnects_and_the_fleet_resumes(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=("agv01", "agv02"))
    with client(endpoint) as session, JobWatch(session) as jobs, \
            LivelinessWatch(session, "uagv/v2/*/*/connection") as tokens:
        job = submit(session, "CUT-out", "FOLD-in")
        jobs.wait(job, {"TO_PICKUP"}, timeout_s=DRIVE_S, procs=procs)
        mark = len(fleet.dispatcher.log_text())
        router = procs.processes[0]
        assert router.name == "router" and router.stop() == 0
        for serial in fleet.agents:
            tokens.wait_gone(TOKEN.format(serial), timeout_s=LOSS_WAIT_S)
        # Part of the scenario, not a wait: the outage outlasts the dispatcher's grace for a
        # gone token (its loss_grace_s, a fraction of this), so that only its wait for the
        # router to be back keeps the agents from being called lost.
        time.sleep(1.0)
        procs.start_router(endpoint)
        wait_for_router(session, timeout_s=10.0)
        for serial in fleet.agents:
            tokens.wait_alive(TOKEN.format(serial), timeout_s=10.0)
        # the job goes on where it was: done without being requeued
        jobs.wait(job, {"DONE"}, timeout_s=3 * DRIVE_S, procs=procs)
        states = jobs.states(job)
        later = submit(session, "CUT-in", "FG1")
        jobs.wait(later, ACTIVE | LOADED, timeout_s=DRIVE_S, procs=procs)
    assert JobState.QUEUED not in states[1:]
    assert "lost (no liveliness token" not in fleet.dispatcher.log_text()[mark:]
    for process in (fleet.dispatcher, *fleet.agents.values()):
        assert process.running


def test_a_hung_agent_is_noticed(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=("agv01",), world=False)
    fleet.dispatcher.wait_for_log(r"agv01 is connected", timeout_s=10.0)
    mark = len(fleet.dispatcher.log_text())
    hung = fleet.agents["agv01"]
    hung.signal(signal.SIGSTOP)
    # its lease runs out, the router drops its token, the dispatcher calls it lost: the
    # process is still there, only silent
    fleet.dispatcher.wait_for_log(_lost_line("agv01"), timeout_s=LOSS_WAIT_S, start=mark)
    assert hung.running and fleet.dispatcher.running
