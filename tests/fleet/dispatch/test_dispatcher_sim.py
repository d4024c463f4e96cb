"""The dispatcher with real agents and the world, in the lockstep runner, on a small site.

What scripted agents cannot show (:mod:`tests.fleet.dispatch.test_dispatcher` covers the
dispatcher's decisions): that real agents carry a job through without a collision, charge
at the charger they are sent to, and that a way physically blocked (an AGV parked in a
corridor's mouth, a pallet across it) is seen by the agents' planners and given up by the
dispatcher. Each test submits jobs by hand and steps the runner.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fleet.dispatch.dispatcher import DispatcherConfig
from fleet.jobs import JobState
from fleet.site import site_from_data
from sim.runner import FleetRunner, RunConfig
from tests.fleet.dispatch.yard import states_of, transport, yard


def _run_until(runner: FleetRunner, done: Any, max_s: float) -> float:
    t = runner.last.t
    while t < max_s:
        t = runner.step().t
        if done():
            return t
    return t


@pytest.fixture
def runner(tmp_path: Path) -> FleetRunner:
    r = FleetRunner(yard(), RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "jobs.db"))
    r.start()
    r.step()
    yield r
    r.close()


def test_a_job_walks_its_whole_lifecycle_in_order(runner: FleetRunner) -> None:
    job = runner.dispatcher.submit(transport(), at=runner.last.t).job
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.DONE, 240.0)
    assert states_of(runner.store, job.id) == [
        JobState.QUEUED, JobState.ASSIGNED, JobState.TO_PICKUP, JobState.PICKING,
        JobState.TO_DROPOFF, JobState.DROPPING, JobState.DONE]
    # the nearer AGV took it
    assert runner.store.get(job.id).assigned_agv == "v1"
    assert runner.world.collisions == []


def test_a_low_battery_sends_the_agv_to_the_charger(tmp_path: Path) -> None:
    site = yard(battery={"initial_soc": 0.25, "capacity_wh": 4800})
    runner = FleetRunner(site, RunConfig(agvs=1, hours=1.0, store_path=tmp_path / "j.db"))
    try:
        runner.start()
        _run_until(runner, lambda: runner.controllers["v1"].charging, 120.0)
        ctl = runner.controllers["v1"]
        assert ctl.charging
        x, y, _ = ctl.pose
        assert math.hypot(x - 10.0, y - 9.0) < 0.6
        before = float(runner.battery.energy_wh[0])
        _run_until(runner, lambda: False, runner.last.t + 60.0)
        assert float(runner.battery.energy_wh[0]) > before     # it charges
    finally:
        runner.close()


def test_a_way_to_a_spot_that_stays_blocked_is_given_up(tmp_path: Path) -> None:
    # P1 at the end of a 1.5 m dead-end corridor, v2 parked on P2 in its mouth: v1, sent to
    # P1 (P2 is taken), cannot get past (no coordination: v2 never makes way)
    stations = [{"name": "P1", "kind": "parking", "pose": [3.5, 9.0, 0.0]},
                {"name": "P2", "kind": "parking", "pose": [3.5, 6.25, 0.0]},
                {"name": "A", "kind": "paper_roll_store", "pose": [15.0, 2.0, 0.0]}]
    site = site_from_data({
        "name": "corridor",
        "map": {"resolution": 0.25, "size_m": [20.0, 10.0],
                "obstacles": [[2.5, 5.0, 2.75, 10.0], [4.25, 5.0, 4.5, 10.0]]},
        "stations": stations,
        "fleet": {"payload_kg": 1000, "agvs": [{"id": "v1", "start": [10.0, 3.0, 0.0]},
                                                {"id": "v2", "start": [3.5, 6.25, 1.5708]}]},
    }, source="<corridor>")
    config = RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "j.db", coordination=False,
                       dispatcher=DispatcherConfig(stuck_after_s=30.0))
    runner = FleetRunner(site, config)
    try:
        runner.start()
        counters = runner.dispatcher.counters
        _run_until(runner, lambda: counters["parking_abandoned"] >= 1, 150.0)
        assert counters["parking_abandoned"] >= 1
        events = [e for e in runner.dispatcher.take_events() if e.kind == "parking_abandoned"]
        assert events and events[0].agv_id == "v1" and "P1" in events[0].text
        # the cancel reaches v1: it stops driving at P1 and is idle again
        _run_until(runner, lambda: runner.controllers["v1"].status() == "idle", 170.0)
        assert runner.controllers["v1"].status() == "idle"
        assert math.hypot(*(np.subtract(runner.controllers["v1"].pose[:2], (3.5, 9.0)))) > 2.0
        # the spot it gave up is not chosen for it again (spot_retry_s): it stays idle,
        # P2 being taken, and is not sent back to P1 to give it up once more
        _run_until(runner, lambda: counters["parking_abandoned"] >= 2, 300.0)
        assert counters["parking_abandoned"] == 1
        assert runner.dispatcher.agv("v1").reserved is None
        assert runner.world.collisions == []
    finally:
        runner.close()


def test_a_pickup_whose_way_stays_blocked_is_given_back_and_done_once_clear(
        tmp_path: Path) -> None:
    # A at the end of a 1.5 m dead-end corridor; a pallet across its mouth: v1, sent to
    # pick up at A, finds no way; it gives the job back instead of standing there with it
    site = site_from_data({
        "name": "corridor",
        "map": {"resolution": 0.25, "size_m": [20.0, 10.0],
                "obstacles": [[2.5, 5.0, 2.75, 10.0], [4.25, 5.0, 4.5, 10.0]]},
        "stations": [{"name": "A", "kind": "paper_roll_store", "pose": [3.5, 9.0, 1.5708],
                      "service_s": 3},
                     {"name": "B", "kind": "press_feed", "pose": [15.0, 2.0, 0.0],
                      "service_s": 3}],
        "fleet": {"payload_kg": 1000, "agvs": [{"id": "v1", "start": [10.0, 3.0, 0.0]}]},
    }, source="<corridor>")
    cfg = DispatcherConfig(no_route_after_s=30.0, blocked_retry_s=100.0)
    runner = FleetRunner(site, RunConfig(agvs=1, hours=1.0, store_path=tmp_path / "j.db",
                                         dispatcher=cfg))
    try:
        runner.start()
        runner.world.pallets.place((2.75, 5.5, 4.25, 6.3), until=200.0)
        job = runner.dispatcher.submit(transport(pickup="A", dropoff="B"), at=0.0).job
        counters = runner.dispatcher.counters
        t_blocked = _run_until(runner, lambda: counters["ways_blocked"] >= 1, 150.0)
        assert counters["ways_blocked"] == 1
        events = [e for e in runner.dispatcher.take_events() if e.kind == "way_blocked"]
        assert len(events) == 1 and events[0].agv_id == "v1" and "A" in events[0].text
        # and, coordination on, it is sent to a refuge (nobody waits for it here)
        assert counters["no_route_refuges"] == 1
        # the cancel reaches v1: the job is queued again and v1 is free, not stuck with it
        _run_until(runner, lambda: runner.store.get(job.id).state is JobState.QUEUED,
                   t_blocked + 10.0)
        assert runner.store.get(job.id).state is JobState.QUEUED
        assert runner.dispatcher.agv("v1").job_id is None
        # no AGV is sent to A while the block stands (blocked_retry_s)
        _run_until(runner, lambda: runner.store.get(job.id).state is not JobState.QUEUED,
                   t_blocked + 95.0)
        assert runner.store.get(job.id).state is JobState.QUEUED
        # the pallet is gone at 200 s; after the retry time the job is done
        _run_until(runner, lambda: runner.store.get(job.id).state is JobState.DONE, 600.0)
        assert runner.store.get(job.id).state is JobState.DONE
        assert counters["stuck_events"] == 0
        assert runner.world.collisions == []
    finally:
        runner.close()
