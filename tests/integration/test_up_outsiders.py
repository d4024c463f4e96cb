"""``agvfleet up`` with outside subscribers that keep up badly: a monitor whose callback takes
20 ms per message and a frozen viewer whose callback never returns, both on ``uagv/v2/**``.
The lockstep fleet beside them must run as it runs alone: the same KPIs (jobs done, the
ledger accounted) and the same trajectory digest, as the router drops what they cannot take
instead of holding up the fleet's links for them."""

from __future__ import annotations

import json
from typing import Any

import pytest

from agvfleet.launch import AGVFLEET
from tests.integration.procs import ManagedProcess, ProcessPool, free_port

# Site time of each run: long enough for jobs to be done, and (before the router dropped
# toward outsiders) for their queues to fill and stall the lockstep.
DURATION = "300s"
AGVS = "4"
# Bound of one run of up, s: a few minutes of processes on a loaded 2-core box.
RUN_BOUND_S = 600.0
# Bound of an outsider's connection, s (up starts the router first, on a loaded box slowly).
OUTSIDER_BOUND_S = 300.0
# What differs between two runs of one lockstep simulation: the wall clock only.
WALL_FIELDS = ("wall_seconds", "real_time_factor")


def _up(procs: ProcessPool, name: str, endpoint: str) -> ManagedProcess:
    return procs.start(name, [*AGVFLEET, "up", "printing-factory", "--agvs", AGVS,
                              "--duration", DURATION, "--seed", "1", "--endpoint", endpoint,
                              "--json"])


def _kpis(run: ManagedProcess) -> dict[str, Any]:
    status = run.popen.wait(RUN_BOUND_S)
    assert status == 0, run.describe()
    lines = [line for line in run.log_text().splitlines() if line.startswith("{")]
    assert lines, run.describe()
    kpis: dict[str, Any] = json.loads(lines[-1])
    return {key: value for key, value in kpis.items() if key not in WALL_FIELDS}


@pytest.mark.timeout(900)
def test_slow_and_hung_outsiders_change_nothing_in_the_fleet(procs: ProcessPool) -> None:
    watched = f"tcp/127.0.0.1:{free_port()}"
    alone = _up(procs, "up-alone", f"tcp/127.0.0.1:{free_port()}")
    # one fleet's start-up at a time (eight planners warming up at once on two cores can
    # outlast up's bound on an agent's start); the two simulations then run side by side
    alone.wait_for_log(r"world in lockstep", timeout_s=RUN_BOUND_S)
    beside = _up(procs, "up-watched", watched)
    outsiders = [procs.start_python("outsider", "agvfleet.bench.outsider", "--connect",
                                    watched, "--mode", mode) for mode in ("slow", "hung")]
    for outsider in outsiders:
        outsider.wait_for_log(r"ready: outsider", timeout_s=OUTSIDER_BOUND_S)
    expected, got = _kpis(alone), _kpis(beside)
    assert expected["jobs_completed"] >= 1 and expected["accounted"] is True
    assert got == expected
    # both were there to the end, taking messages (the hung one stuck in its first)
    for outsider in outsiders:
        assert outsider.running and "first message on uagv/v2/" in outsider.log_text(), \
            outsider.describe()
