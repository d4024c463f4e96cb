"""A submission's round follows it at once, whatever the round period: a dispatcher (wall
clock, a round period of an hour) fed by the bench's load generator (real processes: router,
dispatcher, two AGVs standing idle and reporting) assigns a job submitted after its first
round, instead of holding it for the hour."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from agvfleet.bench.transport import _bench_site
from fleet.runtime.simwire import DispatcherReport, report_key
from fleet.transport import query_json
from tests.integration.fleet import JobWatch, agvfleet, client, submit
from tests.integration.procs import ProcessPool

_SITE = "bench-transport"
# Bounds of the waits, wall s: the load's first states taken in, and a job assigned.
_STATES_S = 60.0
_ASSIGNED_S = 20.0


@pytest.mark.timeout(300)
def test_a_job_is_assigned_at_once_though_the_round_period_is_an_hour(
        procs: ProcessPool, endpoint: str, tmp_path: Path) -> None:
    site = _bench_site(tmp_path, 2)
    procs.start_router(endpoint)
    agvfleet(procs, "dispatcher", "dispatcher", str(site), "--clock", "wall",
             "--round-period", "1h", "--agvs", "2", "--store", str(tmp_path / "jobs.db"),
             "--connect", endpoint, ready=r"ready: dispatcher")
    procs.start_python("load", "agvfleet.bench.state_load", "--connect", endpoint, "--site",
                       str(site), "--agvs", "2", "--rate", "5", "--duration", "5m",
                       ready=r"ready: load")
    pause = threading.Event()
    with client(endpoint) as session, JobWatch(session, site=_SITE) as jobs:
        for _ in range(int(_STATES_S / 0.5)):          # bounded: the first round is over
            report = query_json(session, report_key(_SITE), DispatcherReport,
                                timeout_s=10.0, service="the dispatcher")
            if report.states_ingested >= 4 and report.counters.get("rounds", 0) >= 1:
                break
            pause.wait(0.5)
        else:
            raise AssertionError(f"no state taken in and no round\n{procs.report()}")
        job = submit(session, "CUT-out", "FOLD-in", site=_SITE)
        # the load reports an order done at once: any state from ASSIGNED on will do
        got = jobs.wait(job, {"ASSIGNED", "TO_PICKUP", "PICKING", "TO_DROPOFF", "DROPPING",
                              "DONE"}, timeout_s=_ASSIGNED_S, procs=procs)
        assert got.assigned_agv in ("agv001", "agv002"), got
