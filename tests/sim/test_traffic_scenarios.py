"""Traffic scenarios: each ends with every AGV at its goal and no collision.

Real world, dispatcher, agents and traffic layer (sim.scenario), on the small
sites of tests/sim/traffic_sites.py. Each scenario is bounded in simulated time.
"""

from __future__ import annotations

import math

import pytest

from fleet.protocol import (
    HeaderCounter,
    Subtopic,
    build_instant_actions,
    instant_action,
    site_timestamp,
)
from sim.runner import FleetRunner, RunConfig
from sim.scenario import ScenarioResult, run_scenario
from tests.sim import traffic_sites as sites


def _assert_clean(result: ScenarioResult) -> None:
    assert result.collisions == 0, result
    assert result.all_arrived, result


def test_face_to_face_in_a_one_lane_aisle() -> None:
    result = run_scenario(sites.face_to_face(), {"a": [(21.0, 4.0)], "b": [(3.0, 4.0)]},
                          max_s=240.0)
    _assert_clean(result)
    assert result.yields >= 1          # one of them had to give way


def test_face_to_face_without_coordination_jams() -> None:
    """The purely reactive baseline: two AGVs meet head-on in the lane and stay stuck."""
    result = run_scenario(sites.face_to_face(zones=False),
                          {"a": [(21.0, 4.0)], "b": [(3.0, 4.0)]},
                          coordination=False, max_s=180.0)
    assert result.collisions == 0
    assert not result.all_arrived


def test_four_way_crossing_of_one_lane_aisles() -> None:
    result = run_scenario(sites.crossing(),
                          {"w": [(21.0, 12.0)], "e": [(3.0, 12.0)], "s": [(12.0, 21.0)],
                           "n": [(12.0, 3.0)]}, max_s=480.0)
    _assert_clean(result)


def test_ring_of_four_each_heading_for_the_next() -> None:
    result = run_scenario(sites.ring(), {"r1": [(14.0, 2.0)], "r2": [(14.0, 14.0)],
                                         "r3": [(2.0, 14.0)], "r4": [(2.0, 2.0)]},
                          max_s=240.0)
    _assert_clean(result)


def test_dead_end_corridor_is_entered_one_at_a_time() -> None:
    # a goes to the end of the dead end and comes back; b wants to go in as well
    result = run_scenario(sites.dead_end(), {"a": [(21.0, 4.0), (3.0, 6.5)],
                                             "b": [(21.0, 4.0)]}, max_s=300.0)
    _assert_clean(result)


@pytest.mark.parametrize("seed", [0, 1])
def test_person_standing_in_a_one_lane_aisle(seed: int) -> None:
    result = run_scenario(sites.person_in_aisle(), {"a": [(21.0, 4.0)]}, max_s=240.0,
                          seed=seed)
    _assert_clean(result)
    assert result.min_person_separation_m > 0.0


def test_an_agv_bound_for_a_station_bay_waits_outside_until_the_one_in_it_has_left() -> None:
    """``a`` stands at the end of a station's bay, idle (its order ended there) but unable
    to move for 30 s (paused: as an AGV dwelling for its drop is); ``b`` is sent to the very
    spot. ``a`` is idle and must clear the way, and ``b`` must not come into the bay
    meanwhile: coming on, it wedges both in the bay."""
    site = sites.station_bay()
    runner = FleetRunner(site, RunConfig(agvs=2, hours=240.0 / 3600.0, seed=0))
    try:
        runner.start()
        result = runner.step()
        headers = HeaderCounter()

        def instant(kind: str, at: float) -> None:
            header = headers.header("agvfleet", "a", Subtopic.INSTANT_ACTIONS, site_timestamp(at))
            runner.dispatcher.send_instant(
                "a", build_instant_actions(header, [instant_action(kind, f"{kind}-1")]))

        instant("startPause", result.t)
        runner.dispatcher.send_move("b", [("b-goal", 10.0, 1.75)], at=result.t)
        b_in_bay_while_a_paused = False
        while result.t < 240.0:
            result = runner.step()
            if abs(result.t - 30.0) < 1e-6:
                instant("stopPause", result.t)
            (ax, ay, _), (bx, by, _) = runner.controllers["a"].pose, runner.controllers["b"].pose
            b_in_bay_while_a_paused |= result.t < 30.0 and by < 3.5
            b_ctl = runner.controllers["b"]
            if (not b_ctl.order_context.nodes and b_ctl.status() == "idle"
                    and math.hypot(bx - 10.0, by - 1.75) <= 0.5):
                break
        assert math.hypot(bx - 10.0, by - 1.75) <= 0.5, (result.t, (ax, ay), (bx, by))
        assert not b_in_bay_while_a_paused          # it held outside the bay
        assert runner.world.collisions == []
        assert math.hypot(ax - 10.0, ay - 1.75) > 1.0  # a made room
    finally:
        runner.close()


def test_an_agv_parked_beside_the_goal_is_not_sent_away() -> None:
    """``a`` stands 1.29 m from ``b``'s goal: 0.29 m between the footprints with ``b``
    there, so ``a`` is not on it and need not move. (Counted as on it, with the traffic
    gap, AGVs parking in the overflow strip held for a neighbour a hair off its spot.)"""
    # (a is sent to where it stands, so that the result tells where it ends)
    result = run_scenario(sites.parking_strip(), {"a": [(18.0, 5.29)], "b": [(18.0, 4.0)]},
                          max_s=120.0)
    _assert_clean(result)
    assert result.final_xy["a"] == pytest.approx((18.0, 5.29), abs=0.02)
