"""``agvfleet up --vendor``: the printing factory over a real broker, vendor AGVs alone and
mixed with agvfleet agents; jobs done, no two footprints overlapping, no unresolved
deadlock. Slow (minutes of real time each): ``python3 dev.py test -m slow``."""

from __future__ import annotations

import json
import subprocess

import pytest

from agvfleet.launch import AGVFLEET
from tests.integration.procs import ROOT


def _up(*args: str, timeout_s: float) -> dict[str, object]:
    done = subprocess.run([*AGVFLEET, "up", "printing-factory", *args, "--json"], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout_s)
    assert done.returncode == 0, done.stderr[-4000:]
    kpis: dict[str, object] = json.loads(done.stdout.strip().splitlines()[-1])
    return kpis


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize(("vendor", "agents"), [(4, 0), (2, 2)])
def test_the_factory_runs_over_mqtt(vendor: int, agents: int) -> None:
    kpis = _up("--vendor", str(vendor), "--agvs", str(agents), "--duration", "5m",
               timeout_s=800)
    assert kpis["vendor_agvs"] == vendor and kpis["agents"] == agents
    assert isinstance(kpis["jobs_completed"], int) and kpis["jobs_completed"] >= 3
    assert kpis["collisions"] == 0
    assert kpis["deadlocks_unresolved"] == 0 and kpis["accounted"] is True
    assert kpis["agents_lost"] == 0
