"""The fusion planner's compiled geometry against plain numpy on random cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.dwa import DwaMap, refine_grid
from planner.fusion_kernel import (
    clearance_at,
    crossing_speed,
    curve_point_from,
    first_blocking,
    nearest_gap,
    polyline_distance,
    segment_clear,
    speed_profile,
    stamp_discs,
    stand_speed,
    suffix_lengths,
    threatened,
)
from planner.grid import GridMap


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.hypot(*(p - a - s * ab)))


@pytest.fixture(scope="module")
def field() -> tuple[GridMap, DwaMap]:
    rng = np.random.default_rng(3)
    blocked = rng.random((16, 24)) < 0.15
    grid = GridMap.from_blocked(blocked, resolution=0.5, origin=(1.0, -2.0, 0.0))
    return refine_grid(grid), DwaMap.from_grid(grid)


def test_clearance_is_the_grids_bilinear_sample(field: tuple[GridMap, DwaMap]) -> None:
    fine, local = field
    rng = np.random.default_rng(1)
    for x, y in rng.uniform((-1.0, -4.0), (15.0, 8.0), (200, 2)):
        assert clearance_at(local.padded_clearance, *local.geometry, x, y) == pytest.approx(
            fine.clearance_at(x, y), abs=1e-12)


def test_segment_clear_is_the_sampled_minimum(field: tuple[GridMap, DwaMap]) -> None:
    fine, local = field
    rng = np.random.default_rng(2)
    discs = np.array([[6.0, 2.0, 0.3], [9.0, 0.0, 0.0]])
    for _ in range(150):
        a, b = rng.uniform((1.0, -2.0), (13.0, 6.0), (2, 2))
        need = float(rng.uniform(0.1, 0.8))
        n = max(2, math.ceil(float(np.hypot(*(b - a))) / 0.1) + 1)
        pts = a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]
        walls = min(fine.clearance_at(x, y) for x, y in pts)
        gaps = np.hypot(pts[:, None, 0] - discs[:, 0], pts[:, None, 1] - discs[:, 1]) \
            - discs[:, 2]
        expect = walls >= need and gaps.min() >= need
        got = segment_clear(local.padded_clearance, *local.geometry, *a, *b, need, discs)
        assert got == expect


def test_path_lengths_and_distances() -> None:
    rng = np.random.default_rng(4)
    path = np.cumsum(rng.uniform(-2.0, 2.0, (9, 2)), axis=0)
    suffix = suffix_lengths(path)
    seg = np.hypot(*np.diff(path, axis=0).T)
    np.testing.assert_allclose(suffix, np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]]))
    for p in rng.uniform(-6.0, 6.0, (50, 2)):
        first, last = sorted(int(i) for i in rng.integers(0, len(path), 2))
        expect = min((_segment_distance(p, path[i], path[i + 1]) for i in range(first, last)),
                     default=math.inf)
        assert polyline_distance(*p, path, first, last) == pytest.approx(expect)


def test_first_blocking_is_the_first_slow_obstacle_on_the_way_ahead() -> None:
    rng = np.random.default_rng(5)
    for _ in range(100):
        path = np.cumsum(rng.uniform(-1.5, 1.5, (6, 2)), axis=0)
        x, y = rng.uniform(-1.0, 1.0, 2)
        index = int(rng.integers(0, len(path)))
        rows = np.column_stack([rng.uniform(-5, 5, (8, 2)), rng.uniform(-0.3, 0.3, (8, 2)),
                                rng.uniform(0.0, 0.5, 8)])
        look = float(rng.uniform(1.0, 6.0))
        pts = np.vstack([[x, y], path[index:]])
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        keep = min(max(1, int((cum < look).sum())), len(pts) - 1)
        expect = -1
        for o, (ox, oy, vx, vy, r) in enumerate(rows):
            if math.hypot(vx, vy) > 0.1 or keep < 1:
                continue
            if min(_segment_distance(np.array([ox, oy]), pts[i], pts[i + 1])
                   for i in range(keep)) < r + 0.4:
                expect = o
                break
        assert first_blocking(x, y, path, index, rows, 0.1, look, 0.4, _NO_DISCS, 0.0) \
            == expect
        # an obstacle the path was planned round (a stamp within known_m) does not count
        if expect >= 0:
            known = rows[[expect], :][:, [0, 1, 4]] + np.array([[0.2, 0.0, 0.0]])
            after = first_blocking(x, y, path, index, rows, 0.1, look, 0.4, known, 0.3)
            assert after != expect
            assert first_blocking(x, y, path, index, rows, 0.1, look, 0.4, known, 0.1) \
                == expect


_NO_DISCS = np.zeros((0, 3))


def test_speed_profile_is_the_arc_speed_lowered_to_brake_in_time() -> None:
    # 10 m straight, a 2 m stretch of radius 0.5 m, 10 m straight; samples every 0.1 m
    radius = np.full(221, np.inf)
    radius[100:121] = 0.5
    step = np.full(220, 0.1)
    v = speed_profile(step, radius, 2.0, 0.7, 0.4, 0.1)
    assert v[100:121] == pytest.approx(0.35)            # w_max r on the arc
    assert v[121:] == pytest.approx(2.0)                # nothing to brake for after it
    assert v[0] == pytest.approx(2.0)                   # far enough to brake from the top
    for k in range(1, 60):                              # the braking curve before it
        assert v[100 - k] == pytest.approx(min(2.0, math.sqrt(0.35 ** 2 + 2 * 0.4 * 0.1 * k)))
    # never below the creep speed, even for a corner point (radius 0)
    radius[50] = 0.0
    assert speed_profile(step, radius, 2.0, 0.7, 0.4, 0.1)[50] == pytest.approx(0.1)


def test_curve_point_from_is_where_a_circle_leaves_the_curve() -> None:
    curve = np.column_stack([np.arange(0.0, 5.01, 0.1), np.zeros(51)])
    assert curve_point_from(curve, 0, 0.0, 1.0, 1.5) == 12     # hypot(1.2, 1) >= 1.5
    assert curve_point_from(curve, 30, 0.0, 0.0, 1.0) == 30    # from the start sample on
    assert curve_point_from(curve, 0, 0.0, 0.0, 10.0) == 50    # or the last


def test_crossing_speed_gives_way_unless_through_in_time() -> None:
    # the path runs along y = 0 from x = 0; a mover walks down x = 5 at 0.5 m/s
    curve = np.column_stack([np.arange(0.0, 10.01, 0.1), np.zeros(101)])
    along = curve[:, 0].copy()
    no_agility = np.zeros(0)
    no_fleet = np.zeros(0, dtype=np.bool_)

    def cap(mover_y: float, v: float, vy: float = -0.5,
            fleet: np.ndarray = no_fleet) -> float:
        rows = np.array([[5.0, mover_y, 0.0, vy, 0.3]])
        return float(crossing_speed(curve, along, 0, 0.0, 0.0, v, rows, no_agility, fleet,
                                    0.1, 0.35, 8.0, 1.0, 0.25, 0.4, 0.1, 2.0))

    # its sweep begins at the first sample within 0.65 m of x = 5 (x = 4.4): stand 0.25 m
    # short of that
    stand = float(stand_speed(4.4 - 0.25, 0.0, 0.4, 0.1))
    assert cap(1.0, 0.5) == pytest.approx(stand)             # it comes in 0.7 s
    assert cap(40.0, 2.0) == 2.0                            # it comes in 79 s: go
    assert cap(1.0, 0.5, vy=0.5) == 2.0                     # walking away: go
    assert cap(1.0, 0.5, vy=0.05) == 2.0                    # too slow to be a mover
    # an AGV of the fleet: the traffic rules settle who goes first, not this cap
    assert cap(1.0, 0.5, fleet=np.array([True])) == 2.0
    assert cap(1.0, 0.5, fleet=np.array([False])) == pytest.approx(stand)
    # an agile one (a person) is left to the people cap
    rows = np.array([[5.0, 1.0, 0.0, -0.5, 0.3]])
    assert crossing_speed(curve, along, 0, 0.0, 0.0, 0.5, rows, np.array([1.3]), no_fleet,
                          0.1, 0.35, 8.0, 1.0, 0.25, 0.4, 0.1, 2.0) == 2.0
    # an AGV already in its sweep is not held there
    assert crossing_speed(curve, along, 50, 5.0, 0.0, 0.5, rows, no_agility, no_fleet,
                          0.1, 0.35, 8.0, 1.0, 0.25, 0.4, 0.1, 2.0) == 2.0


def test_threat_and_nearest_gap() -> None:
    rows = np.array([[5.0, 0.0, -1.0, 0.0, 0.3],    # walks at the AGV, 5 m off
                     [0.0, 4.0, 1.0, 0.0, 0.3]])    # walks past, 4 m to the side
    assert threatened(0.0, 0.0, rows, 5.0, 0.8, 0.1)
    assert not threatened(0.0, 0.0, rows[1:], 5.0, 0.8, 0.1)
    assert not threatened(0.0, 0.0, rows[:1], 3.0, 0.8, 0.1)  # 2 m off at the horizon
    # what stands, or barely moves, is no threat however near; it is once it walks
    still = np.array([[0.5, 0.0, 0.0, 0.0, 0.3], [0.0, 0.6, 0.05, 0.0, 0.3]])
    assert not threatened(0.0, 0.0, still, 5.0, 0.8, 0.1)
    assert threatened(0.0, 0.0, still, 5.0, 0.8, 0.01)
    assert nearest_gap(0.0, 0.0, rows) == pytest.approx(3.7)
    assert nearest_gap(0.0, 0.0, rows[:0]) == math.inf


def test_stamping_marks_exactly_the_cells_inside_each_disc() -> None:
    rng = np.random.default_rng(6)
    discs = np.column_stack([rng.uniform(-3, 33, 6), rng.uniform(-3, 23, 6),
                             rng.uniform(0.5, 4.0, 6)])
    blocked = np.zeros((20, 30), bool)
    stamp_discs(blocked, discs)
    ys, xs = np.indices(blocked.shape)
    expect = np.zeros_like(blocked)
    for cx, cy, r in discs:
        expect |= np.hypot(xs - cx, ys - cy) < r
    np.testing.assert_array_equal(blocked, expect)
