"""A job in RECOVERY with real processes: its AGV, killed with the load on board and
restarted, takes no new job until an operator decides with ``agvfleet job recover``; the
decision is stored with the operator's name, and the AGV works again after it."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from agvfleet.launch import AGVFLEET
from fleet.dispatch.store import JobStore
from fleet.jobs import JobState
from tests.integration.fleet import READY_S, SITE, JobWatch, agvfleet, client, start_fleet, submit
from tests.integration.procs import ProcessPool

# Bounds of the waits, s: a lost agent noticed (its 2 s lease and the dispatcher's check),
# and a drive to a station and its dwell at x10 on two busy cores.
LOSS_WAIT_S = 30.0
DRIVE_S = 60.0
# How long the held AGV is watched while a job waits that it could take, s of wall time
# (at x10 that is minutes of site time, many dispatch rounds).
HOLD_WATCH_S = 8.0

pytestmark = pytest.mark.timeout(600)


def test_an_agv_whose_job_is_in_recovery_waits_for_the_operators_decision(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=("agv01", "agv02"))
    with client(endpoint) as session, JobWatch(session) as jobs:
        job = submit(session, "CUT-out", "FOLD-in")
        loaded = jobs.wait(job, {"TO_DROPOFF"}, timeout_s=2 * DRIVE_S, procs=procs)
        held = loaded.assigned_agv
        assert held in fleet.agents
        other = next(s for s in fleet.agents if s != held)
        fleet.agents[held].kill()
        jobs.wait(job, {"RECOVERY"}, timeout_s=LOSS_WAIT_S, procs=procs)
        mark = len(fleet.dispatcher.log_text())
        fleet.agents[held] = agvfleet(procs, f"agent-{held}-again", "agent", "--serial", held,
                                      "--site", SITE, "--agvs", "2", "--connect", endpoint,
                                      ready=r"ready: agent", ready_timeout_s=READY_S)
        fleet.dispatcher.wait_for_log(rf"{held} is held: {job} is in RECOVERY",
                                      timeout_s=LOSS_WAIT_S, start=mark)
        # two jobs; the other AGV can take only one at a time, the held one takes none
        waiting = [submit(session, "CUT-out", "FOLD-in"), submit(session, "RS1", "P2-feed")]
        deadline = time.monotonic() + HOLD_WATCH_S
        while time.monotonic() < deadline:
            for job_id in waiting:
                latest = jobs.latest(job_id)
                assert latest is None or latest.assigned_agv != held, latest
            time.sleep(0.2)
        assert any(jobs.latest(j) is None or jobs.latest(j).assigned_agv in (None, other)
                   for j in waiting)

        decided = subprocess.run(
            [*AGVFLEET, "job", "recover", job, "delivered", "--by", "anna",
             "--note", "found on the AGV, set down at FOLD-in", "--connect", endpoint],
            capture_output=True, text=True, timeout=60, check=False)
        assert decided.returncode == 0, decided.stderr
        assert "DONE" in decided.stdout
        again = subprocess.run(
            [*AGVFLEET, "job", "recover", job, "lost", "--by", "anna", "--connect", endpoint],
            capture_output=True, text=True, timeout=60, check=False)
        assert again.returncode == 1 and "not_in_recovery" in again.stderr
        assert len(again.stderr.strip().splitlines()) == 1

        def taken_by_held() -> bool:
            return any((s := jobs.latest(j)) is not None and s.assigned_agv == held
                       for j in waiting)

        deadline = time.monotonic() + 2 * DRIVE_S
        while not taken_by_held() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert taken_by_held()
    with JobStore(fleet.store) as store:
        last = store.events(job)[-1]
        assert (last.to_state, last.actor) == (JobState.DONE, "anna")
        assert last.reason is not None and "delivered" in last.reason
