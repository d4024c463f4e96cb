"""The dispatcher core driven by real agents in the lockstep runner, on a small site.

Each test submits jobs by hand (the site has no production plan) and steps the
runner: the jobs' histories in the real SQLite store say what happened.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fleet.dispatch.dispatcher import Dispatcher, DispatcherConfig
from fleet.dispatch.fleet_view import AgvMode
from fleet.dispatch.store import JobStore
from fleet.errors import JobRejected, RejectCode
from fleet.jobs import JobSpec, JobState, Load
from fleet.site import Site, site_from_data
from sim.runner import FleetRunner, RunConfig

_STATIONS = [
    {"name": "A", "kind": "paper_roll_store", "pose": [2.0, 2.0, 0.0], "service_s": 3},
    {"name": "B", "kind": "press_feed", "pose": [18.0, 2.0, 0.0], "service_s": 3},
    {"name": "C", "kind": "cutter", "pose": [18.0, 8.0, 0.0], "service_s": 3},
    {"name": "CH", "kind": "charger", "pose": [10.0, 9.0, 0.0]},
    {"name": "P1", "kind": "parking", "pose": [4.0, 8.0, 0.0]},
    {"name": "P2", "kind": "parking", "pose": [6.0, 8.0, 0.0]},
    {"name": "IN", "kind": "cutter", "pose": [10.0, 5.0, 0.0]},   # walled in: unreachable
]


def _site(**fleet: Any) -> Site:
    data: dict[str, Any] = {
        "name": "yard",
        # a 20 x 10 m floor with a closed 2 x 2 m box around station IN
        "map": {"resolution": 0.25, "size_m": [20.0, 10.0],
                "obstacles": [[8.5, 3.5, 11.5, 3.75], [8.5, 6.25, 11.5, 6.5],
                              [8.5, 3.75, 8.75, 6.25], [11.25, 3.75, 11.5, 6.25]]},
        "stations": _STATIONS,
        "fleet": {"payload_kg": 1000, "agvs": [{"id": "v1", "start": [4.0, 5.0, 0.0]},
                                                {"id": "v2", "start": [15.0, 8.0, 0.0]}],
                  **fleet},
    }
    return site_from_data(data, source="<yard>")


def _job(pickup: str = "A", dropoff: str = "B", **kw: Any) -> JobSpec:
    return JobSpec(pickup=pickup, dropoff=dropoff, load=Load(mass_kg=200), **kw)


def _run_until(runner: FleetRunner, done: Any, max_s: float) -> float:
    t = runner.last.t
    while t < max_s:
        t = runner.step().t
        if done():
            return t
    return t


def _states(store: JobStore, job_id: str) -> list[JobState]:
    return [e.to_state for e in store.events(job_id)]


@pytest.fixture
def runner(tmp_path: Path) -> FleetRunner:
    r = FleetRunner(_site(), RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "jobs.db"))
    r.start()
    r.step()
    yield r
    r.close()


def test_a_job_walks_its_whole_lifecycle_in_order(runner: FleetRunner) -> None:
    job = runner.dispatcher.submit(_job(), at=runner.last.t).job
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.DONE, 240.0)
    assert _states(runner.store, job.id) == [
        JobState.QUEUED, JobState.ASSIGNED, JobState.TO_PICKUP, JobState.PICKING,
        JobState.TO_DROPOFF, JobState.DROPPING, JobState.DONE]
    # the nearer AGV took it
    assert runner.store.get(job.id).assigned_agv == "v1"
    assert runner.world.collisions == []


def test_bad_jobs_are_rejected_with_a_reason_and_nothing_is_stored(runner: FleetRunner) -> None:
    cases = [(_job(pickup="NOPE"), RejectCode.UNKNOWN_STATION),
             (_job(dropoff="IN"), RejectCode.UNREACHABLE_STATION),
             (JobSpec(pickup="A", dropoff="B", load=Load(mass_kg=5000)),
              RejectCode.NO_CAPABLE_AGV)]
    for spec, code in cases:
        with pytest.raises(JobRejected) as info:
            runner.dispatcher.submit(spec, at=runner.last.t)
        assert info.value.code == code
        assert str(info.value)
    assert runner.store.jobs() == []


def test_a_duplicate_client_id_is_stored_once(runner: FleetRunner) -> None:
    first = runner.dispatcher.submit(_job(client_id="erp-1"), at=0.0)
    again = runner.dispatcher.submit(_job(client_id="erp-1"), at=1.0)
    assert again.duplicate and again.job.id == first.job.id
    assert len(runner.store.jobs()) == 1


def test_lost_before_pickup_is_requeued_and_done_by_the_other_agv(runner: FleetRunner) -> None:
    job = runner.dispatcher.submit(_job(), at=runner.last.t).job
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.TO_PICKUP, 60.0)
    lost = runner.store.get(job.id).assigned_agv
    assert lost is not None
    runner.offline.add(lost)                   # its link is cut ...
    runner.controllers[lost].hold("lost")      # ... and it stands where it is
    runner.dispatcher.on_agent_lost(lost, at=runner.last.t)
    assert runner.store.get(job.id).state is JobState.QUEUED
    other = "v2" if lost == "v1" else "v1"
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.DONE, 300.0)
    done = runner.store.get(job.id)
    assert done.state is JobState.DONE and done.assigned_agv == other
    assert done.attempt == 2


def test_lost_with_the_load_on_board_goes_to_recovery_not_back_to_the_queue(
        runner: FleetRunner) -> None:
    job = runner.dispatcher.submit(_job(), at=runner.last.t).job
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.TO_DROPOFF, 240.0)
    agv = runner.store.get(job.id).assigned_agv
    assert agv is not None
    runner.offline.add(agv)
    runner.dispatcher.on_agent_lost(agv, at=runner.last.t)
    stored = runner.store.get(job.id)
    assert stored.state is JobState.RECOVERY and stored.failure_reason
    # no later round redoes it
    t0 = runner.last.t
    _run_until(runner, lambda: False, t0 + 20.0)
    assert runner.store.get(job.id).state is JobState.RECOVERY
    assert JobState.QUEUED not in _states(runner.store, job.id)[1:]
    # back online, still carrying the load: the job resumes and ends once
    runner.offline.discard(agv)
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.DONE, t0 + 200.0)
    history = _states(runner.store, job.id)
    assert history[-1] is JobState.DONE and history.count(JobState.DONE) == 1


def test_a_dispatcher_restarted_on_the_store_resynchronises(runner: FleetRunner) -> None:
    job = runner.dispatcher.submit(_job(), at=runner.last.t).job
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.PICKING, 240.0)
    # a new dispatcher on the same store file, as after a crash
    site = runner.site
    runner.dispatcher = Dispatcher(site, runner.store, energy=site.energy,
                                   agvs=runner.agv_configs, start_time=runner.last.t)
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.DONE, 300.0)
    history = _states(runner.store, job.id)
    assert history.count(JobState.DONE) == 1 and history[-1] is JobState.DONE
    assert history.count(JobState.PICKING) == 1       # not picked up twice
    assert runner.store.get(job.id).attempt == 1


def test_cancelling_before_pickup_stops_the_agv_and_frees_it(runner: FleetRunner) -> None:
    job = runner.dispatcher.submit(_job(), at=runner.last.t).job
    _run_until(runner, lambda: runner.store.get(job.id).state is JobState.TO_PICKUP, 60.0)
    runner.dispatcher.cancel(job.id, at=runner.last.t)
    assert runner.store.get(job.id).state is JobState.CANCELLED
    second = runner.dispatcher.submit(_job("C", "B"), at=runner.last.t).job
    _run_until(runner, lambda: runner.store.get(second.id).state is JobState.DONE, 300.0)
    assert runner.store.get(second.id).state is JobState.DONE


def test_a_low_battery_sends_the_agv_to_the_charger(tmp_path: Path) -> None:
    site = _site(battery={"initial_soc": 0.25, "capacity_wh": 4800})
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


def test_a_low_battery_waits_on_a_parking_spot_while_every_charger_is_taken(
        tmp_path: Path) -> None:
    # one charger, two AGVs that both need it: the one without stands on a parking spot
    # (not where it happened to be, perhaps in front of a dock), and charges after
    site = _site(battery={"initial_soc": 0.25, "capacity_wh": 4800})
    runner = FleetRunner(site, RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "j.db"))
    try:
        runner.start()
        ctls = runner.controllers

        def charging() -> list[str]:
            return [a for a, c in ctls.items() if c.charging]

        _run_until(runner, lambda: bool(charging()) and len(_parked_at(
            runner, ((4.0, 8.0), (6.0, 8.0)))) == 1, 180.0)
        assert len(charging()) == 1
        waiting = next(a for a in ctls if a not in charging())
        assert waiting in _parked_at(runner, ((4.0, 8.0), (6.0, 8.0)))
        assert runner.dispatcher.agv(waiting).mode is AgvMode.IDLE
    finally:
        runner.close()


def _parked_at(runner: FleetRunner, spots: tuple[tuple[float, float], ...]) -> dict[str, int]:
    """Which spot (index) each idle AGV stands on."""
    out = {}
    for agv_id, ctl in runner.controllers.items():
        x, y, _ = ctl.pose
        near = [k for k, (px, py) in enumerate(spots) if math.hypot(x - px, y - py) < 0.6]
        if near and ctl.status() == "idle":
            out[agv_id] = near[0]
    return out


def test_idle_agvs_go_to_free_parking_spots_one_each(runner: FleetRunner) -> None:
    spots = ((4.0, 8.0), (6.0, 8.0))

    def parked() -> set[int]:
        return set(_parked_at(runner, spots).values())

    _run_until(runner, lambda: parked() == {0, 1}, 180.0)
    assert parked() == {0, 1}


def test_one_agv_at_a_time_is_sent_to_a_pickup_station(runner: FleetRunner) -> None:
    first = runner.dispatcher.submit(_job(), at=runner.last.t).job
    second = runner.dispatcher.submit(_job(dropoff="C"), at=runner.last.t).job
    store = runner.store
    # both AGVs are free, but only one is sent to A until that one has its load on board
    _run_until(runner, lambda: store.get(first.id).state is JobState.TO_PICKUP, 60.0)
    assert store.get(second.id).state is JobState.QUEUED
    _run_until(runner, lambda: store.get(second.id).state is not JobState.QUEUED, 240.0)
    assert store.get(first.id).state in (JobState.TO_DROPOFF, JobState.DROPPING, JobState.DONE)
    _run_until(runner, lambda: store.get(second.id).state is JobState.DONE, 400.0)
    assert store.get(first.id).state is JobState.DONE
    assert store.get(first.id).assigned_agv != store.get(second.id).assigned_agv


def test_without_the_station_rule_both_agvs_head_for_the_same_pickup(tmp_path: Path) -> None:
    config = RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "jobs.db",
                       dispatcher=replace(DispatcherConfig(), one_per_station=False))
    r = FleetRunner(_site(), config)
    r.start()
    try:
        r.step()
        a = r.dispatcher.submit(_job(), at=r.last.t).job
        b = r.dispatcher.submit(_job(dropoff="C"), at=r.last.t).job
        _run_until(r, lambda: r.store.get(a.id).state is not JobState.QUEUED
                   and r.store.get(b.id).state is not JobState.QUEUED, 30.0)
        assert r.store.get(a.id).state is not JobState.QUEUED
        assert r.store.get(b.id).state is not JobState.QUEUED
    finally:
        r.close()


def test_a_spot_another_agv_stands_on_is_not_free(tmp_path: Path) -> None:
    # v2 stands on P1 from the start (no order holds the spot); P1 is v1's nearest spot,
    # and sending it there would leave it backing off in front of v2 for ever
    site = _site(agvs=[{"id": "v1", "start": [4.0, 5.0, 0.0]},
                       {"id": "v2", "start": [4.0, 8.0, 0.0]}])
    runner = FleetRunner(site, RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "j.db"))
    try:
        runner.start()
        spots = ((4.0, 8.0), (6.0, 8.0))
        _run_until(runner, lambda: _parked_at(runner, spots) == {"v1": 1, "v2": 0}, 120.0)
        assert _parked_at(runner, spots) == {"v1": 1, "v2": 0}
        assert runner.world.collisions == []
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


def _queue_of_one(tmp_path: Path) -> FleetRunner:
    """The yard's two AGVs, started, with a drop-off queue of one AGV per station."""
    config = RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "jobs.db",
                       dispatcher=replace(DispatcherConfig(), dropoff_queue=1))
    r = FleetRunner(_site(), config)
    r.start()
    return r


def test_a_dropoff_station_takes_only_dropoff_queue_agvs_at_once(tmp_path: Path) -> None:
    r = _queue_of_one(tmp_path)
    try:
        r.step()
        store = r.store
        first = r.dispatcher.submit(_job(pickup="A", dropoff="B"), at=r.last.t).job
        second = r.dispatcher.submit(_job(pickup="C", dropoff="B"), at=r.last.t).job
        _run_until(r, lambda: store.get(first.id).state is JobState.TO_PICKUP
                   or store.get(second.id).state is JobState.TO_PICKUP, 60.0)
        states = {store.get(first.id).state, store.get(second.id).state}
        assert states == {JobState.TO_PICKUP, JobState.QUEUED}
        waiting = first if store.get(first.id).state is JobState.QUEUED else second
        going = second if waiting is first else first
        # the waiting job is assigned only once the other has left B's queue (done)
        _run_until(r, lambda: store.get(waiting.id).state is not JobState.QUEUED, 400.0)
        assert store.get(going.id).state is JobState.DONE
        _run_until(r, lambda: store.get(waiting.id).state is JobState.DONE, 700.0)
        assert store.get(waiting.id).state is JobState.DONE
    finally:
        r.close()



def test_an_agv_bound_to_pick_up_at_a_station_takes_a_place_in_its_dropoff_queue(
        tmp_path: Path) -> None:
    # 10 AGVs, seed 5, at 3203226: one AGV picked up at the finished-goods store FG1 while
    # two more were sent to drop off there (dropoff_queue 2 counted only those); the one
    # picking was walled in at the dock by the two waiting in front, the last waited 121 s
    r = _queue_of_one(tmp_path)
    try:
        r.step()
        store = r.store
        picking = r.dispatcher.submit(_job(pickup="B", dropoff="A"), at=r.last.t).job
        _run_until(r, lambda: store.get(picking.id).state is JobState.TO_PICKUP, 60.0)
        assert store.get(picking.id).state is JobState.TO_PICKUP
        dropping = r.dispatcher.submit(_job(pickup="C", dropoff="B"), at=r.last.t).job
        # the other AGV is free, yet B's one place is taken until the first has left B
        _run_until(r, lambda: store.get(dropping.id).state is not JobState.QUEUED, 400.0)
        assert store.get(dropping.id).state is not JobState.QUEUED
        assert store.get(picking.id).state in (JobState.TO_DROPOFF, JobState.DROPPING,
                                                JobState.DONE)
        _run_until(r, lambda: store.get(dropping.id).state is JobState.DONE, 700.0)
        assert store.get(dropping.id).state is JobState.DONE
    finally:
        r.close()

def test_a_bad_dispatcher_config_is_refused_with_the_field_named() -> None:
    with pytest.raises(ValueError, match="dropoff_queue"):
        DispatcherConfig(dropoff_queue=-1)
    with pytest.raises(ValueError, match="occupied_m"):
        DispatcherConfig(occupied_m=float("nan"))
    with pytest.raises(ValueError, match="spot_retry_s"):
        DispatcherConfig(spot_retry_s=-1.0)
    with pytest.raises(ValueError, match="no_route_after_s"):
        DispatcherConfig(no_route_after_s=0.0)
    with pytest.raises(ValueError, match="blocked_retry_s"):
        DispatcherConfig(blocked_retry_s=-1.0)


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
        job = runner.dispatcher.submit(_job(pickup="A", dropoff="B"), at=0.0).job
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
