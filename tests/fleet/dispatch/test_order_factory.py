"""Order and instant-action ids: unique within a dispatcher's life and across its restarts."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from fleet.dispatch.dispatcher import Dispatcher
from fleet.dispatch.fleet_view import OrderKind
from fleet.dispatch.order_factory import OrderFactory
from fleet.protocol.wire import site_timestamp
from fleet.site import Site, site_from_data
from sim.runner import FleetRunner, RunConfig


def _site() -> Site:
    data: dict[str, Any] = {
        "name": "yard",
        "map": {"resolution": 0.25, "size_m": [20.0, 10.0], "obstacles": []},
        "stations": [
            {"name": "A", "kind": "paper_roll_store", "pose": [2.0, 2.0, 0.0], "service_s": 3},
            {"name": "B", "kind": "press_feed", "pose": [18.0, 2.0, 0.0], "service_s": 3},
            {"name": "CH", "kind": "charger", "pose": [10.0, 9.0, 0.0]},
            {"name": "P1", "kind": "parking", "pose": [17.0, 8.0, 0.0]},
        ],
        "fleet": {"payload_kg": 1000, "agvs": [{"id": "v1", "start": [3.0, 5.0, 0.0]}]},
    }
    return site_from_data(data, source="<yard>")


def _ids(factory: OrderFactory, site: Site, at: float) -> list[str]:
    spot, charger, start = site.station("P1"), site.station("CH"), (3.0, 5.0, 0.0)
    return [factory.park_order("v1", spot, start=start, at=at).order_id,
            factory.charge_order("v1", charger, start=start, at=at).order_id,
            factory.go_to_order("v1", goals=[("g", 5.0, 5.0)], start=start, at=at).order_id,
            factory.cancel("v1", at=at).actions[0].action_id,
            factory.stop_charging("v1", at=at).actions[0].action_id,
            factory.instant("v1", "goToRefuge", at=at).actions[0].action_id]


def test_ids_are_unique_within_a_life_and_after_a_restart() -> None:
    site = _site()
    first = OrderFactory(site, manufacturer="m", timestamp=site_timestamp)
    before = _ids(first, site, 12.0) + _ids(first, site, 12.0)   # twice at the same time
    assert len(set(before)) == len(before)
    assert before[0] == "park-v1-1-t12000"
    # a restarted dispatcher counts from 1 again, later in site time
    again = _ids(OrderFactory(site, manufacturer="m", timestamp=site_timestamp), site, 30.5)
    assert not set(again) & set(before)
    assert again[0] == "park-v1-1-t30500"


def _parked(runner: FleetRunner) -> bool:
    ctl = runner.controllers["v1"]
    x, y, _ = ctl.pose
    return math.hypot(x - 17.0, y - 8.0) < 0.6 and ctl.status() == "idle"


def test_a_restarted_dispatcher_parks_an_agv_whose_park_order_it_stopped(tmp_path: Path) -> None:
    """The AGV drives to park under the first dispatcher, which dies; the second one stops
    that order of a previous life and, the AGV idle, sends its own park order: the AGV
    parks under that very order (one with the old id would be the same order to it: it
    would ignore it, and the dispatcher would take the park as done)."""
    site = _site()
    runner = FleetRunner(site, RunConfig(agvs=1, hours=1.0, store_path=tmp_path / "jobs.db"))
    try:
        runner.start()
        t = runner.step().t
        while runner.dispatcher.agv("v1").order_kind is not OrderKind.PARK and t < 60.0:
            t = runner.step().t
        old_id = runner.dispatcher.agv("v1").order_id
        for _ in range(20):                                  # under way to the spot
            t = runner.step().t
        assert not _parked(runner)
        runner.dispatcher = Dispatcher(site, runner.store, energy=site.energy,
                                       agvs=runner.agv_configs, start_time=t)
        first_new: str | None = None
        while not _parked(runner) and t < 240.0:
            t = runner.step().t
            record = runner.dispatcher.agv("v1")
            if first_new is None and record.order_kind is OrderKind.PARK:
                first_new = record.order_id
        assert _parked(runner), runner.controllers["v1"].pose
        assert first_new is not None and first_new != old_id
        assert runner.controllers["v1"].order_context.order_id == first_new
    finally:
        runner.close()
