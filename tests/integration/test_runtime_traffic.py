"""Traffic coordination over zenoh in real time, with real processes: two AGVs sent face to
face through a one-lane aisle (tests/integration/data/face-to-face.yaml, whose lane is a
same-direction zone) both deliver, without a collision, the dispatcher having leased the
lane over its queryable (the free-running lease path; the lockstep one is
test_runtime_lockstep's)."""

from __future__ import annotations

import json
import signal
from pathlib import Path

from fleet.jobs import JobState
from fleet.protocol import JobStatus
from fleet.runtime.simwire import DispatcherReport, DispatcherReportRequest, report_key
from fleet.site import load_site
from fleet.transport import query_json
from tests.integration.fleet import READY_S, JobWatch, agvfleet, client, submit
from tests.integration.procs import ManagedProcess, ProcessPool

SITE_FILE = Path(__file__).parent / "data" / "face-to-face.yaml"
SITE = "face-to-face"
SPEEDUP = 5.0            # site seconds per wall second
# Bound on both jobs being done, wall s: the in-process run takes 52 site s (about 10 s
# here); the rest is room for two agents planning on two busy cores.
DONE_S = 180.0
# The world's run, site s: longer than DONE_S lets it run, so that it is stopped, not over.
DURATION_S = SPEEDUP * DONE_S * 2


def _start(procs: ProcessPool, endpoint: str, tmp_path: Path) -> ManagedProcess:
    """Router, dispatcher (the world's clock), agents a and b, and the world in real time,
    each once ready; the world."""
    site = str(SITE_FILE)
    procs.start_router(endpoint)
    agvfleet(procs, "dispatcher", "dispatcher", site, "--clock", "sim", "--store",
             str(tmp_path / "jobs.db"), "--connect", endpoint, ready=r"ready: dispatcher")
    agents = [agvfleet(procs, f"agent-{s}", "agent", "--serial", s, "--site", site,
                       "--connect", endpoint) for s in ("a", "b")]
    for agent in agents:
        agent.wait_for_log(r"ready: agent", timeout_s=READY_S)
    return agvfleet(procs, "world", "world", site, "--agvs", "2", "--mode", "realtime",
                    "--speedup", str(SPEEDUP), "--duration", str(DURATION_S), "--no-releases",
                    "--report", str(tmp_path / "kpis.json"), "--connect", endpoint,
                    ready=r"ready: world")


def test_face_to_face_in_a_one_lane_aisle_over_zenoh_in_real_time(
        procs: ProcessPool, endpoint: str, tmp_path: Path) -> None:
    site = load_site(SITE_FILE)
    assert [(z.name, z.kind.value) for z in site.spec.zones] == [("lane", "same_direction")]
    world = _start(procs, endpoint, tmp_path)
    with client(endpoint) as session, JobWatch(session, site=SITE) as jobs:
        west_east = submit(session, "W", "E", site=SITE)
        east_west = submit(session, "E", "W", site=SITE)
        done: dict[str, JobStatus] = {}
        for job in (west_east, east_west):
            done[job] = jobs.wait(job, {"DONE", "FAILED", "CANCELLED"}, timeout_s=DONE_S,
                                  procs=procs)
        report = query_json(session, report_key(SITE), DispatcherReport,
                            request=DispatcherReportRequest(offset=0).to_json(), timeout_s=10.0,
                            service="the dispatcher")
        states = {job: [s.value for s in jobs.states(job)] for job in done}
    assert {j: s.state.value for j, s in done.items()} == {west_east: "DONE", east_west: "DONE"}, \
        (states, procs.report())
    # face to face: each AGV took the job that starts in its own room
    assert (done[west_east].assigned_agv, done[east_west].assigned_agv) == ("a", "b")
    assert all(s[-1] == "DONE" and "TO_DROPOFF" in s for s in states.values()), states
    # the lane was leased over zenoh, to each AGV as it went through (an AGV holds before a
    # zone it has no lease of): the desk's count, which only the lease queryable feeds
    assert report.counters["zone_leases"] >= 2, report.counters
    assert all(p.running for p in procs.processes), procs.report()

    world.signal(signal.SIGTERM)              # the world writes its KPIs as it stops
    assert world.popen.wait(60) == 0, world.describe()
    kpis = json.loads((tmp_path / "kpis.json").read_text(encoding="utf-8"))
    print(f"face to face: done at {[s.timestamps[JobState.DONE] for s in done.values()]} s, "
          f"dispatcher {report.counters}, min separation {kpis['min_agv_separation_m']:.2f} m")
    assert kpis["mode"] == "realtime" and kpis["coordination"] is True
    assert kpis["collisions"] == 0, kpis["collisions_by_kind"]
    assert kpis["jobs_completed"] == 2 and kpis["extra"]["zone_leases"] >= 2, kpis
    assert kpis["min_agv_separation_m"] > 0.0
    logs = "".join(p.log_text() for p in procs.processes)
    assert "Traceback" not in logs and "refused a lease query" not in logs
