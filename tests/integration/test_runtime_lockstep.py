"""The same site, seed and fleet in lockstep over zenoh (``agvfleet up``, six processes) gives
the KPIs of the in-process simulator (``agvfleet sim``), to the last bit."""

from __future__ import annotations

import json
import math
import signal
from pathlib import Path

import pytest

from fleet.site import load_site
from sim.runner import FleetRunner, RunConfig
from tests.integration.fleet import SITE, agvfleet
from tests.integration.procs import ProcessPool, free_port

# Wall-clock figures differ; so does the float sum of sim_seconds (hours x 3600 in the runner).
NOT_COMPARED = {"wall_seconds", "real_time_factor", "sim_seconds"}


# Longer than the default bound: the in-process run, then agvfleet up (whose wait is 600 s).
@pytest.mark.timeout(900)
@pytest.mark.parametrize(("agvs", "seconds", "seed", "coordination"), [
    # six AGVs for 400 s, seed 3: zone leases and AGVs yielding, all over zenoh
    (6, 400.0, 3, True),
    # the purely reactive fleet over zenoh: with the slow tests (python3 dev.py test -m slow)
    pytest.param(3, 300.0, 1, False, marks=pytest.mark.slow),
])
def test_lockstep_over_zenoh_gives_the_kpis_of_the_in_process_run(
        procs: ProcessPool, agvs: int, seconds: float, seed: int, coordination: bool) -> None:
    run = FleetRunner(load_site(SITE), RunConfig(
        agvs=agvs, hours=seconds / 3600.0, seed=seed, coordination=coordination)).run().kpis
    expected = run.as_dict()
    up = agvfleet(procs, "up", "up", SITE, "--agvs", str(agvs), "--duration", str(seconds),
                  "--seed", str(seed), "--json",
                  *([] if coordination else ["--no-coordination"]))
    assert up.popen.wait(600) == 0, up.describe()
    line = next(ln for ln in reversed(up.log_text().splitlines()) if ln.startswith("{"))
    got = json.loads(line)
    assert got["mode"] == "lockstep" and got["coordination"] is coordination
    assert math.isclose(got["sim_seconds"], run.sim_seconds, rel_tol=1e-9)
    # the run did something worth comparing: jobs done, distance driven
    assert run.jobs_completed >= 1 and run.distance_m > 50
    if coordination:
        # and the traffic layer worked: leases granted, AGVs yielding to each other
        assert run.extra["zone_leases"] > 0 and run.yields >= 1
    differing = {k: (expected[k], got.get(k)) for k in expected
                 if k not in NOT_COMPARED and expected[k] != got.get(k)}
    assert differing == {}


@pytest.mark.parametrize("bad", [["--agvs", "0"], ["--duration", "-5"],
                                 ["--endpoint", "tcp/10.0.0.1:7447"]])
def test_up_refuses_bad_options_in_one_line(procs: ProcessPool, bad: list[str]) -> None:
    up = agvfleet(procs, "up", "up", SITE, *bad)
    assert up.popen.wait(60) == 1
    text = up.log_text()
    assert "agvfleet up: " in text and "Traceback" not in text


def _children_of(parent: int) -> list[int]:
    """The pids of this machine's live processes whose parent is ``parent``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                # stat is "pid (comm) state ppid ...": comm may hold spaces, so after ')'
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == parent and fields[0] != "Z":
                pids.append(int(entry.name))
    return pids


def test_up_stops_every_process_on_ctrl_c_and_still_reports(procs: ProcessPool) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    up = agvfleet(procs, "up", "up", SITE, "--agvs", "1", "--duration", "36000",
                  "--endpoint", endpoint, "--json", ready=r"\[up\] t = ")
    children = _children_of(up.pid)
    assert len(children) == 4                             # router, dispatcher, agent, world
    up.signal(signal.SIGINT)
    assert up.popen.wait(120) == 0, up.describe()
    text = up.log_text()
    kpis = json.loads(next(ln for ln in reversed(text.splitlines()) if ln.startswith("{")))
    assert 0 < kpis["sim_seconds"] < 36000 and kpis["agvs"] == 1
    assert "stopping: the world first" in text
    assert not any(Path(f"/proc/{pid}").exists() for pid in children)
