"""``agvfleet viewer --save`` on a real fleet of processes over zenoh (router, dispatcher, two
agents, a lockstep world): the recording read back shows the fleet the world simulated."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fleet.site import load_site
from fleet.viewer.entities import AGV_FOOTPRINT, PEOPLE
from fleet.viewer.rrd_read import read_rrd
from planner.grid import OCCUPIED
from tests.integration.fleet import READY_S, SITE, JobWatch, agvfleet, client, start_fleet, submit
from tests.integration.procs import ProcessPool

AGENTS = ("agv01", "agv02")
SECONDS = 60.0


def test_the_viewer_records_a_lockstep_fleet(procs: ProcessPool, endpoint: str,
                                             tmp_path: Path) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=AGENTS, world=False)
    saved = tmp_path / "live.rrd"
    viewer = agvfleet(procs, "viewer", "viewer", SITE, "--connect", endpoint, "--clock", "sim",
                      "--save", str(saved), "--duration", "600",
                      ready=r"ready: viewer", ready_timeout_s=READY_S)
    # a job before the world starts: the dispatcher gives it out in the first ticks
    with client(endpoint) as session, JobWatch(session) as jobs:
        job_id = submit(session, "RS3", "CUT-in")
        jobs.wait(job_id, {"QUEUED"}, timeout_s=30, procs=procs)
    fleet.world = agvfleet(procs, "world", "world", SITE, "--agvs", str(len(AGENTS)),
                           "--seed", "1", "--mode", "lockstep", "--duration", str(SECONDS),
                           "--no-releases", "--connect", endpoint, ready=r"ready: world")
    # the world's run ends, it publishes its KPIs, and the viewer closes its file by itself
    assert viewer.popen.wait(240) == 0, procs.report()
    assert "the world's run is over" in viewer.log_text()

    rec = read_rrd(saved)
    paths = set(rec.entity_paths())
    assert {"/world/map", "/world/stations", "/world/agvs/footprint", "/world/agvs/heading",
            "/world/people", "/world/jobs", "/kpi/throughput_per_h", "/kpi/queue_length",
            "/kpi/battery/agv01", "/kpi/battery/agv02", "/events/job_submitted",
            "/events/assignment", "/events/job_transition", "/events/agent_online"} <= paths
    assert rec.timelines == {"tick", "sim_time"}

    # a frame per world tick, stamped with the world's time: tick k at k x 0.1 s
    centers = rec.get_series(AGV_FOOTPRINT, "Ellipses2D:centers")
    ticks = centers.ticks.tolist()
    assert ticks == sorted(set(ticks)) and ticks[-1] == round(SECONDS / 0.1)
    assert len(ticks) >= 0.95 * SECONDS / 0.1
    assert centers.times_ns.tolist() == [round(k * 0.1 * 1e9) for k in ticks]

    # both AGVs, on the map's free cells, and one of them drove to the job
    grid = load_site(SITE).grid
    first, last = rec.agv_positions(ticks[0]), rec.agv_positions(ticks[-1])
    assert set(first) == set(last) == set(AGENTS)
    for xy in centers.values[::20]:
        for x, y in xy:
            cx, cy = grid.world_to_cell(float(x), float(y))
            assert 0 <= cx < grid.width and 0 <= cy < grid.height
            assert grid.cells[cy, cx] != OCCUPIED
    moved = max(float(np.hypot(last[a][0] - first[a][0], last[a][1] - first[a][1]))
                for a in AGENTS)
    assert moved > 2.0

    # the people the world simulates, on the same timeline
    people = rec.get_series(PEOPLE, "Points2D:positions")
    assert len(people.ticks) >= 0.95 * SECONDS / 0.1 and len(people.values[-1]) > 0

    # the job's story as events: submitted, assigned to an agent, on its way
    texts = [(e.kind, e.text) for e in rec.events()]
    assert ("job_submitted", f"{job_id} generic RS3 -> CUT-in") in texts
    assigned = [t for k, t in texts if k == "assignment" and t.startswith(job_id)]
    assert len(assigned) == 1 and assigned[0].split(" -> ")[1] in AGENTS
    assert any(k == "job_transition" and t.startswith(f"{job_id} ASSIGNED -> TO_PICKUP")
               for k, t in texts)
    assert {t for k, t in texts if k == "agent_online"} == {f"{a} online" for a in AGENTS}


def test_the_live_viewer_refuses_a_remote_router_in_one_line(procs: ProcessPool,
                                                              tmp_path: Path) -> None:
    viewer = agvfleet(procs, "viewer", "viewer", SITE, "--save", str(tmp_path / "x.rrd"),
                      "--connect", "tcp/10.1.2.3:7447")
    assert viewer.popen.wait(60) == 1
    text = viewer.log_text()
    assert "agvfleet viewer: " in text and "is not a loopback address" in text
    assert "Traceback" not in text and not (tmp_path / "x.rrd").exists()
