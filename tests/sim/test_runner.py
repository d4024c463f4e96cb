"""The lockstep fleet runner and `agvfleet sim`: determinism, KPIs, the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fleet.site import bundled_sites, load_site
from sim.runner import FleetRunner, RunConfig, run_digest

SHORT = 240.0 / 3600.0      # four simulated minutes


@pytest.mark.parametrize("name", bundled_sites())
def test_one_seed_gives_the_same_run_bit_for_bit(name: str) -> None:
    site = load_site(name)
    config = RunConfig(agvs=4, hours=SHORT, seed=3)
    first, second = run_digest(site, config), run_digest(site, config)
    assert first == second
    assert run_digest(site, RunConfig(agvs=4, hours=SHORT, seed=4)) != first


def test_a_short_shift_does_jobs_without_collisions_and_accounts_for_every_job() -> None:
    result = FleetRunner(load_site("printing-factory"),
                         RunConfig(agvs=6, hours=600.0 / 3600.0, seed=2)).run()
    k = result.kpis
    assert k.collisions == 0, k.collisions_by_kind
    assert k.jobs_released > 0 and k.jobs_completed > 0
    assert k.accounted
    assert k.min_agv_separation_m > 0.0
    assert 0.0 < k.utilisation <= 1.0
    assert k.distance_m > 0 and k.energy_wh > 0


def test_the_reactive_baseline_runs_without_traffic_layer() -> None:
    runner = FleetRunner(load_site("printing-factory"),
                         RunConfig(agvs=3, hours=SHORT, seed=1, coordination=False))
    assert runner.traffic == {}
    k = runner.run().kpis
    assert not k.coordination and k.yields == 0 and k.accounted


def test_sim_command_prints_the_kpis_as_json() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "agvfleet.cli", "sim", "--agvs", "2", "--duration", "72s",
         "--seed", "5", "--json"], capture_output=True, text=True, timeout=600, check=True)
    k = json.loads(out.stdout)
    for key in ("jobs_completed", "collisions", "sim_seconds", "wall_seconds",
                "min_agv_separation_m", "min_person_separation_m", "stuck_events", "yields",
                "deadlocks_resolved", "deadlocks_unresolved"):
        assert key in k
    assert k["sim_seconds"] == pytest.approx(72.0)
    assert k["agvs"] == 2 and k["seed"] == 5


@pytest.mark.parametrize(("args", "message"), [
    (["--agvs", "0"], "--agvs must be 1..50 for site 'printing-factory', got 0"),
    (["--agvs", "99"], "--agvs must be 1..50"),
    (["--duration", "-1"], "argument --duration: duration '-1' must be a positive time"),
    (["--duration", "ten minutes"], "is not a time"),
    (["--hours", "1"], "--hours is gone: write --duration"),
    (["no-such-site"], "no-such-site"),
])
def test_sim_command_refuses_bad_input_in_one_line(args: list[str], message: str) -> None:
    out = subprocess.run([sys.executable, "-m", "agvfleet.cli", "sim", *args],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1
    assert message in out.stderr and "Traceback" not in out.stderr


def test_the_kpis_of_a_run_stopped_at_tick_0_are_zeros_not_a_crash() -> None:
    runner = FleetRunner(load_site("printing-factory"), RunConfig(agvs=2, hours=SHORT, seed=1))
    try:
        runner.world.reset(1)
        k = runner._kpis(end=0.0, wall=0.0)          # a world stopped before its first step
    finally:
        runner.close()
    assert k.completed_per_hour == 0.0 and k.jobs_completed == 0 and k.sim_seconds == 0.0
