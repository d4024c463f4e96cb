"""Travel times from cached distance fields: the speed profile, caching, unreachable, snapping."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from fleet.dispatch.travel import DEFAULT_CRUISE_SPEED, TravelCache, travel_time_for_distance
from planner import GridMap, InvalidEndpointError
from planner.distance_field import distance_field


def two_rooms() -> GridMap:
    """Two 10 x 8 m rooms (0.5 m cells) split by a wall, and a closed store room."""
    blocked = np.zeros((16, 44), bool)
    blocked[:, 20] = True
    blocked[:, 40] = True           # the store room x in 41..43 has no door
    blocked[2:4, 20] = False        # a door between the two rooms
    return GridMap.from_blocked(blocked, resolution=0.5, name="two-rooms")


def test_speed_profile_is_trapezoidal_or_triangular() -> None:
    v, a = 1.2, 0.4
    assert travel_time_for_distance(0.0) == 0.0
    assert math.isinf(travel_time_for_distance(math.inf))
    assert travel_time_for_distance(30.0, cruise_speed=v, acceleration=a) == pytest.approx(
        30.0 / v + v / a)
    assert travel_time_for_distance(1.0, cruise_speed=v, acceleration=a) == pytest.approx(
        2 * math.sqrt(1.0 / a))
    knee = v * v / a  # the two formulas meet where cruise speed is just reached
    assert travel_time_for_distance(knee * (1 - 1e-12)) == pytest.approx(
        travel_time_for_distance(knee * (1 + 1e-12)))
    assert pytest.approx(0.6 * 2.0) == DEFAULT_CRUISE_SPEED


def test_lookup_equals_the_field_and_fields_are_cached_per_station() -> None:
    grid = two_rooms()
    travel = TravelCache(grid)
    station, agv = (30, 8), (2, 12)
    d = travel.distance_m(agv, station)
    assert d == pytest.approx(distance_field(grid, station)[12, 2])
    assert d == pytest.approx(distance_field(grid, agv)[8, 30])  # symmetric
    assert travel.travel_time_s(agv, station) == pytest.approx(travel_time_for_distance(d))
    assert travel.leg(agv, station) == (d, travel.travel_time_s(agv, station))
    assert len(travel) == 1 and travel.field(station) is travel.field(station)
    travel.precompute([(5, 5), (30, 8), (10, 10)])
    assert len(travel) == 3


def test_unreachable_station_is_inf_and_blocked_station_raises() -> None:
    travel = TravelCache(two_rooms())
    assert math.isinf(travel.distance_m((2, 2), (42, 5)))
    assert travel.leg((2, 2), (42, 5)) == (math.inf, math.inf)
    with pytest.raises(InvalidEndpointError, match=r"\(20, 10\) is blocked on map two-rooms"):
        travel.distance_m((2, 2), (20, 10))


def test_blocked_source_snaps_to_a_nearby_free_cell() -> None:
    grid = two_rooms()
    travel = TravelCache(grid, snap_radius_cells=2)
    # an AGV centre on the wall cell (20, 10), next to free (19, 10) and (21, 10)
    d = travel.distance_m((20, 10), (30, 10))
    assert d == pytest.approx(travel.distance_m((21, 10), (30, 10)) + 0.5)
    assert math.isinf(TravelCache(grid, snap_radius_cells=0).distance_m((20, 10), (30, 10)))
    assert math.isinf(travel.distance_m((400, 400), (30, 10)))  # far off the map


def test_nearest_candidate_skips_unreachable_ones() -> None:
    travel = TravelCache(two_rooms())
    near, far, closed = (4, 12), (30, 3), (42, 8)
    assert travel.nearest((2, 12), [closed, far, near]) == (near, pytest.approx(1.0))
    assert travel.nearest((2, 12), [closed]) is None
    assert travel.nearest((2, 12), []) is None


def test_concurrent_first_use_gives_one_field() -> None:
    travel = TravelCache(two_rooms())
    results: list[float] = []

    def ask() -> None:
        results.append(travel.distance_m((2, 12), (30, 8)))

    threads = [threading.Thread(target=ask) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert len(results) == 6 and len(set(results)) == 1 and len(travel) == 1


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"cruise_speed": 0.0}, "cruise_speed"), ({"acceleration": -1.0}, "acceleration"),
    ({"snap_radius_cells": -1}, "snap_radius_cells"),
])
def test_bad_parameters(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TravelCache(two_rooms(), **kwargs)  # type: ignore[arg-type]


def test_batched_legs_equal_single_legs_including_snapped_and_off_map_cells() -> None:
    travel = TravelCache(two_rooms())
    srcs = [(2, 12), (20, 10), (42, 5), (400, 3), (-1, 0), (30, 8), (21, 3)]
    metres, seconds = travel.legs(srcs, (30, 8))
    for src, m, s in zip(srcs, metres, seconds, strict=True):
        single = travel.leg(src, (30, 8))
        assert (m, s) == pytest.approx(single) or (math.isinf(m) and math.isinf(single[0]))
    assert math.isinf(metres[2]) and math.isinf(seconds[3]) and seconds[5] == 0.0
    empty = travel.legs([], (30, 8))
    assert empty[0].shape == empty[1].shape == (0,)
