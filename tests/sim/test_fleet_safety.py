"""The bundled factory with 8 AGVs: no contact of any kind, every job done or in
the backlog. One seed for a bounded time in the default run; seeds 1 to 5 for a full hour
each with ``-m slow``."""

from __future__ import annotations

import pytest

from fleet.site import load_site
from sim.kpi import Kpis
from sim.runner import FleetRunner, RunConfig


def _run(seed: int, hours: float) -> Kpis:
    return FleetRunner(load_site("printing-factory"),
                       RunConfig(agvs=8, hours=hours, seed=seed)).run().kpis


def _assert_safe_and_accounted(k: Kpis) -> None:
    assert k.collisions == 0, k.collisions_by_kind
    assert all(n == 0 for n in k.collisions_by_kind.values()), k.collisions_by_kind
    assert k.min_agv_separation_m > 0.0
    assert k.min_person_separation_m > 0.0
    assert k.accounted, (k.jobs_released, k.jobs_completed, k.backlog)


def test_eight_agvs_for_ten_minutes_touch_nothing_and_do_their_jobs() -> None:
    k = _run(seed=1, hours=600.0 / 3600.0)
    _assert_safe_and_accounted(k)
    # about 105 jobs an hour are released; most of those of the first ten minutes are done
    assert k.jobs_released >= 10
    assert k.jobs_completed >= k.jobs_released // 2


@pytest.mark.slow
@pytest.mark.timeout(900)  # an hour of eight AGVs
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_eight_agvs_for_an_hour_touch_nothing_and_do_their_jobs(seed: int) -> None:
    k = _run(seed=seed, hours=1.0)
    _assert_safe_and_accounted(k)
    assert k.jobs_completed >= k.jobs_released * 2 // 3


def test_ten_agvs_on_the_busy_warehouse_never_stand_stuck_by_a_rack() -> None:
    # at twice the warehouse's demand AGVs come round corners' arcs to rest a few
    # centimetres outside their guard radius from a rack, facing the aisle they enter,
    # where every forward arc closes in on the rack: an AGV whose DWA would stand inside a
    # wall's safety margin backs out first, and none stands stuck
    site = load_site("warehouse").with_demand_scale(2.0)
    k = FleetRunner(site, RunConfig(agvs=10, hours=300.0 / 3600.0, seed=1)).run().kpis
    _assert_safe_and_accounted(k)
    assert k.stuck_events == 0
