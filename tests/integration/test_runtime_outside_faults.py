"""Faults from outside the happy path, with real processes: an agent hung past its lease that
comes back running the order of a job given to another AGV, states stamped in the future or
numbered far ahead, two dispatchers on one store or one site, and what a client may put in
a job or learn from a reply. Fleets run in real time without the production plan."""

from __future__ import annotations

import re
import signal
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import zenoh

from fleet.jobs import Load
from fleet.protocol import (
    JobStatusReply,
    JobSubmit,
    JobSubmitReply,
    Subtopic,
    agv_topic,
    job_key,
    jobs_submit_key,
)
from fleet.protocol.jobs_api import ApiErrorCode
from fleet.protocol.vda5050 import ActionStatus, State
from fleet.transport import query_json, subscribe_json
from tests.integration.fleet import READY_S, SITE, JobWatch, agvfleet, client, start_fleet, submit
from tests.integration.procs import ManagedProcess, ProcessPool

# Bounds of what a fleet does in wall time: drive to a station, dwell, drive on.
DRIVE_S = 60.0
# The bound for noticing a lost agent (a 2 s lease and the dispatcher's grace), s.
LOSS_BOUND_S = 4.0
JSON = zenoh.Encoding.APPLICATION_JSON


class States:
    """Every state one agent publishes, in order of arrival."""

    def __init__(self, session: zenoh.Session, serial: str) -> None:
        self._cond = threading.Condition()
        self.seen: list[State] = []
        self._sub = subscribe_json(session, agv_topic("agvfleet", serial, Subtopic.STATE),
                                   State, self._on_state, name="test")

    def _on_state(self, key: str, state: State) -> None:
        with self._cond:
            self.seen.append(state)
            self._cond.notify_all()

    def latest(self, timeout_s: float, *, after: int = 0) -> State:
        """The latest state stamped before 2030 with a headerId below 2^29 (the agent's own,
        not the test's), once one has come after the ``after``-th."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                own = [s for s in self.seen[after:]
                       if s.timestamp.year < 2030 and s.header_id < 2 ** 29]
                if own:
                    return own[-1]
                left = deadline - time.monotonic()
                assert left > 0, "no state heard"
                self._cond.wait(min(left, 0.1))

    def close(self) -> None:
        self._sub.undeclare()


def _wait_assigned(jobs: JobWatch, job_id: str, agv: str, procs: ProcessPool) -> None:
    deadline = time.monotonic() + DRIVE_S
    while True:
        latest = jobs.latest(job_id)
        if latest is not None and latest.assigned_agv == agv and \
                latest.state.value in ("ASSIGNED", "TO_PICKUP"):
            return
        assert time.monotonic() < deadline, f"{job_id} never went to {agv}\n{procs.report()}"
        time.sleep(0.05)


def test_an_agent_hung_past_its_lease_is_cancelled_when_back_and_the_job_done_once(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=("agv01", "agv02"), speedup=5.0)
    with client(endpoint) as session, JobWatch(session) as jobs:
        job = submit(session, "RS1", "P1-feed")
        first = jobs.wait(job, {"TO_PICKUP"}, timeout_s=DRIVE_S, procs=procs)
        victim = first.assigned_agv
        assert victim is not None
        other = next(s for s in fleet.agents if s != victim)
        watched = States(session, victim)
        mark = len(fleet.dispatcher.log_text())
        stopped = time.monotonic()
        fleet.agents[victim].signal(signal.SIGSTOP)      # a hang, or a Wi-Fi dropout
        try:
            fleet.dispatcher.wait_for_log(rf"agent {victim} lost", timeout_s=LOSS_BOUND_S,
                                          start=mark)
            _wait_assigned(jobs, job, other, procs)
            time.sleep(max(0.0, 6.0 - (time.monotonic() - stopped)))
        finally:
            fleet.agents[victim].signal(signal.SIGCONT)
        back = len(watched.seen)
        fleet.dispatcher.wait_for_log(rf"{victim} resynchronised \(reports order {job}-1\)",
                                      timeout_s=DRIVE_S, start=mark)
        fleet.dispatcher.wait_for_log(rf"{victim} runs order {job}-1, not one of ours: "
                                      "cancelled", timeout_s=5.0, start=mark)
        done = jobs.wait(job, {"DONE"}, timeout_s=3 * DRIVE_S, procs=procs)
        states = jobs.states(job)
        after = watched.seen[back:]
        watched.close()
    assert done.assigned_agv == other
    assert [s.value for s in states].count("PICKING") == 1, states
    # the one that came back never picked the load of its old attempt
    picks = [a.action_status for s in after for a in s.action_states
             if a.action_id == f"{job}-1:pick"]
    assert ActionStatus.FINISHED not in picks and not any(s.loads for s in after), picks
    assert any(not s.node_states for s in after)           # its order was called off


def test_a_state_stamped_in_2030_or_numbered_far_ahead_does_not_blind_the_dispatcher(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=("agv01",))
    key = agv_topic("agvfleet", "agv01", Subtopic.STATE)
    with client(endpoint) as session, JobWatch(session) as jobs:
        watched = States(session, "agv01")
        real = watched.latest(timeout_s=DRIVE_S)
        mark = len(fleet.dispatcher.log_text())
        future = real.model_copy(update={"header_id": real.header_id + 5,
                                         "timestamp": datetime(2030, 1, 1, tzinfo=UTC)})
        session.put(key, future.to_json(), encoding=JSON)
        fleet.dispatcher.wait_for_log(r"dropped a state of agv01 from the future",
                                      timeout_s=10.0, start=mark)
        ahead = watched.latest(timeout_s=DRIVE_S, after=len(watched.seen))
        ahead = ahead.model_copy(update={"header_id": ahead.header_id + 2 ** 30})
        session.put(key, ahead.to_json(), encoding=JSON)
        fleet.dispatcher.wait_for_log(r"the states of agv01 count again from headerId",
                                      timeout_s=10.0, start=mark)
        watched.close()
        # the AGV is followed as before: its job moves on, and losing it with the load on
        # board is a recovery, not a second pickup
        job = submit(session, "CUT-out", "FOLD-in")
        jobs.wait(job, {"TO_DROPOFF"}, timeout_s=2 * DRIVE_S, procs=procs)
        fleet.agents["agv01"].kill()
        flagged = jobs.wait(job, {"RECOVERY"}, timeout_s=LOSS_BOUND_S, procs=procs)
    assert flagged.assigned_agv == "agv01"


def _dispatcher(procs: ProcessPool, name: str, endpoint: str, store: Path, *extra: str,
                ready: str | None = r"ready: dispatcher") -> ManagedProcess:
    return agvfleet(procs, name, "dispatcher", SITE, "--clock", "sim", "--store", str(store),
                    "--agvs", "1", "--connect", endpoint, *extra, ready=ready)


def _refused(process: ManagedProcess) -> str:
    status = process.popen.wait(READY_S)
    assert status != 0, process.describe()
    return process.log_text()


def test_one_dispatcher_per_store_and_site_and_a_standby_takes_over(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    procs.start_router(endpoint)
    store = tmp_path / "jobs.db"
    first = _dispatcher(procs, "dispatcher", endpoint, store)
    same_store = _refused(_dispatcher(procs, "same-store", endpoint, store, ready=None))
    assert re.search(rf"{re.escape(str(store))}: held by another dispatcher \(dispatcher "
                     rf"of {SITE} pid {first.pid} on ", same_store), same_store
    assert "Traceback" not in same_store and "ready: dispatcher" not in same_store
    same_site = _refused(_dispatcher(procs, "same-site", endpoint, tmp_path / "other.db",
                                     ready=None))
    assert f"another dispatcher already serves site '{SITE}'" in same_site, same_site
    assert "ready: dispatcher" not in same_site
    standby = _dispatcher(procs, "standby", endpoint, store, "--standby", ready=None)
    standby.wait_for_log(rf"standby: .* is held by dispatcher of {SITE} pid {first.pid}",
                         timeout_s=READY_S)
    first.kill()                       # the kernel drops a killed holder's lock at once
    standby.wait_for_log(r"ready: dispatcher", timeout_s=READY_S)
    with client(endpoint) as session:
        assert submit(session, "CUT-in", "FG1").startswith("job-")
    standby.stop()
    # a lock left by a killed dispatcher does not block a restart
    again = _dispatcher(procs, "again", endpoint, store)
    assert again.running


def test_the_job_api_refuses_forged_names_and_impossible_times_and_hides_the_store(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    procs.start_router(endpoint)
    store = tmp_path / "jobs.db"
    dispatcher = agvfleet(procs, "dispatcher", "dispatcher", SITE, "--clock", "wall",
                          "--store", str(store), "--agvs", "1", "--connect", endpoint,
                          ready=r"ready: dispatcher")
    forged = "fleet.dispatch.service WARNING agv01 lost"
    with client(endpoint) as session:
        def ask(**fields: object) -> JobSubmitReply:
            body: dict[str, Any] = {"pickup": "RS1", "dropoff": "P1-feed",
                                    "load": Load(mass_kg=100.0, type="pallet"), **fields}
            payload = JobSubmit.model_construct(**body).to_json()     # unchecked: as sent
            return query_json(session, jobs_submit_key(SITE), JobSubmitReply,
                              request=payload, timeout_s=10.0, service="the dispatcher")

        for bad in (f"RS1\n{forged}", "RS1\x00", "RS1\u202e1SR"):
            reply = ask(pickup=bad)
            assert reply.error is not None and reply.error.code is ApiErrorCode.INVALID_JOB
        never = ask(release_time=1e308)
        assert never.error is not None and never.error.code is ApiErrorCode.INVALID_JOB
        assert "release_time" in never.error.message
        late = ask(deadline=1000.0)                   # site time 1000 s: early in 2024
        assert late.error is not None and late.error.code is ApiErrorCode.INVALID_JOB
        assert "deadline" in late.error.message
        assert ask().job_id is not None
        status = query_json(session, job_key(SITE, "job-424242"), JobStatusReply,
                            timeout_s=10.0, service="the dispatcher")
    assert status.error is not None and status.error.code is ApiErrorCode.UNKNOWN_JOB
    assert str(tmp_path) not in status.error.message and "jobs.db" not in status.error.message
    text = dispatcher.log_text()
    assert not any(line.startswith(forged) for line in text.splitlines()), text
    assert "\x00" not in text and "\u202e" not in text
