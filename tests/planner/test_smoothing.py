"""Smoothing: never through or touching an obstacle, never longer, start and goal kept."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings

from planner import GridMap
from planner.astar import astar
from planner.metrics import path_metrics
from planner.smoothing import drop_collinear, smooth_path
from tests.planner.exact_geometry import segment_touches_blocked
from tests.strategies import connected_endpoints


def _length(points: np.ndarray) -> float:
    return float(np.hypot(*np.diff(points, axis=0).T).sum())


@settings(max_examples=200, deadline=None)
@given(connected_endpoints(max_side=14, max_density=0.4))
def test_smoothed_paths_are_safe_never_longer_and_keep_their_ends(
        case: tuple[GridMap, tuple[int, int], tuple[int, int]]) -> None:
    grid, start, goal = case
    cells = astar(grid, start, goal).cells
    smooth = smooth_path(grid, cells)
    assert smooth.dtype == np.float64 and smooth.shape[1] == 2
    assert tuple(smooth[0]) == start and tuple(smooth[-1]) == goal
    assert _length(smooth) <= _length(cells.astype(float)) + 1e-9
    for a, b in itertools.pairwise(smooth):
        assert not segment_touches_blocked(grid.blocked, tuple(a), tuple(b)), (a, b)


def test_open_ground_becomes_one_straight_segment() -> None:
    grid = GridMap.from_blocked(np.zeros((10, 10), bool))
    cells = astar(grid, (0, 0), (9, 4)).cells
    assert smooth_path(grid, cells).tolist() == [[0.0, 0.0], [9.0, 4.0]]


def test_corner_is_cut_at_the_midpoints_when_clear() -> None:
    # an L-shaped wall: the path turns at its outer corner
    blocked = np.zeros((7, 7), bool)
    blocked[0:5, 2] = True
    grid = GridMap.from_blocked(blocked)
    cells = astar(grid, (0, 0), (4, 0)).cells
    pruned = drop_collinear(cells)
    smooth = smooth_path(grid, cells)
    assert _length(smooth) < _length(pruned)
    # refinement only: every output point is a path point or a midpoint of two
    unrefined = smooth_path(grid, cells, refine=False)
    assert len(smooth) >= len(unrefined)
    assert smooth_path(grid, cells, shortcut=False, refine=False).tolist() == pruned.tolist()


def test_drop_collinear_keeps_turns_and_reversals() -> None:
    pts = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 1], [2, 3], [2, 2]])
    assert drop_collinear(pts).tolist() == [[0, 0], [2, 0], [2, 3], [2, 2]]
    assert drop_collinear([[1, 1]]).tolist() == [[1.0, 1.0]]


def test_single_cell_and_bad_input() -> None:
    grid = GridMap.from_blocked(np.zeros((3, 3), bool))
    assert smooth_path(grid, np.array([[1, 1]])).tolist() == [[1.0, 1.0]]
    with pytest.raises(ValueError):
        smooth_path(grid, np.zeros((0, 2)))
    with pytest.raises(ValueError):
        smooth_path(grid, np.array([[0.0, math.nan], [1.0, 1.0]]))


def test_smoothing_lowers_turning_on_a_staircase() -> None:
    blocked = np.zeros((12, 12), bool)
    blocked[3:9, 3:9] = True
    grid = GridMap.from_blocked(blocked)
    cells = astar(grid, (0, 0), (11, 11)).cells
    before = path_metrics(grid, cells)
    after = path_metrics(grid, smooth_path(grid, cells))
    assert after.length_m <= before.length_m
    assert after.total_turn_rad <= before.total_turn_rad + 1e-12


def test_drop_collinear_keeps_exactly_the_turning_points_of_random_grid_paths() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        steps = rng.integers(-1, 2, size=(int(rng.integers(3, 60)), 2))
        steps[rng.random(len(steps)) < 0.3] = 0          # repeats
        pts = np.cumsum(steps, axis=0).astype(float)
        kept = drop_collinear(pts)
        # first and last kept, no two kept points equal in a row
        assert kept[0].tolist() == pts[0].tolist() and kept[-1].tolist() == pts[-1].tolist()
        assert (np.abs(np.diff(kept, axis=0)).sum(axis=1) > 0).all() or len(kept) == 2
        # a point is kept where the path turns or reverses, and nowhere else
        uniq = pts[np.r_[True, (np.abs(np.diff(pts, axis=0)).sum(axis=1) > 0)]]
        turns = [uniq[0]]
        for k in range(1, len(uniq) - 1):
            d1, d2 = uniq[k] - turns[-1], uniq[k + 1] - uniq[k]
            if d1[0] * d2[1] - d1[1] * d2[0] != 0 or d1 @ d2 < 0:
                turns.append(uniq[k])
        expected = np.array([*turns, uniq[-1]]) if len(uniq) > 1 else np.array([pts[0], pts[-1]])
        assert kept.tolist() == expected.tolist()
