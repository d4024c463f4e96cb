"""Obstacle memory: stamps grow by the footprint, stay while seen, and are forgotten when gone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.dwa import DwaInputError
from planner.fusion import FusionConfig
from planner.grid import GridMap
from planner.obstacle_memory import ObstacleMemory

RES = 0.25


def _room() -> GridMap:
    blocked = np.zeros((40, 60), bool)  # 15 x 10 m at 0.25 m
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    return GridMap.from_blocked(blocked, resolution=RES)


def _rows(*obstacles: tuple[float, float, float, float, float]) -> np.ndarray:
    return np.array(obstacles, dtype=np.float64).reshape(-1, 5)


def test_a_slow_obstacle_is_stamped_grown_by_the_footprint_and_half_a_cell() -> None:
    grid = _room()
    memory = ObstacleMemory(grid, footprint_m=0.5)
    assert memory.grid() is grid  # nothing stamped: the plan grid itself
    new = memory.stamp(_rows((7.5, 5.0, 0.0, 0.0, 0.3), (3.0, 3.0, 1.0, 0.0, 0.3)),
                       slow_mps=0.1, t=0.0)
    assert new == 1  # the walking one is not stamped
    stamped = memory.grid()
    added = stamped.blocked & ~grid.blocked
    ys, xs = np.nonzero(added)
    centres = grid.cells_to_world(np.column_stack([xs, ys]))
    reach = 0.3 + 0.5 + 0.5 * RES
    d = np.hypot(centres[:, 0] - 7.5, centres[:, 1] - 5.0)
    assert d.max() < reach
    # every free cell of the plan grid whose centre is that close is blocked now
    ys, xs = np.nonzero(~grid.blocked)
    centres = grid.cells_to_world(np.column_stack([xs, ys]))
    near = np.hypot(centres[:, 0] - 7.5, centres[:, 1] - 5.0) < reach
    assert stamped.blocked[ys[near], xs[near]].all()
    assert memory.grid() is stamped  # built once while the stamps stay the same


def test_a_berth_grows_every_stamp_by_that_much_more_in_a_grid_of_its_own() -> None:
    grid = _room()
    memory = ObstacleMemory(grid, footprint_m=0.5)
    assert memory.grid(0.5) is grid  # nothing stamped: no berth either
    memory.stamp(_rows((7.5, 5.0, 0.0, 0.0, 0.3)), slow_mps=0.1, t=0.0)
    tight, wide = memory.grid(), memory.grid(0.5)
    assert wide is not tight and memory.grid(0.5) is wide  # each built once
    ys, xs = np.nonzero(~grid.blocked)
    centres = grid.cells_to_world(np.column_stack([xs, ys]))
    d = np.hypot(centres[:, 0] - 7.5, centres[:, 1] - 5.0)
    reach = 0.3 + 0.5 + 0.5 * RES
    assert wide.blocked[ys[d < reach + 0.5], xs[d < reach + 0.5]].all()
    assert not wide.blocked[ys[d >= reach + 0.5], xs[d >= reach + 0.5]].any()
    assert not tight.blocked[ys[d >= reach], xs[d >= reach]].any()
    # a change of the stamps makes both again
    memory.stamp(_rows((3.0, 3.0, 0.0, 0.0, 0.3)), slow_mps=0.1, t=1.0)
    assert memory.grid(0.5) is not wide and memory.grid() is not tight
    assert memory.grid(0.5).blocked[ys[d < reach + 0.5], xs[d < reach + 0.5]].all()


def test_a_stamp_seen_again_stays_and_one_not_seen_goes_after_its_time() -> None:
    memory = ObstacleMemory(_room(), footprint_m=0.5, forget_after_s=10.0, clear_range_m=2.0)
    pallet = _rows((7.5, 5.0, 0.0, 0.0, 0.0))
    memory.stamp(pallet, slow_mps=0.1, t=0.0)
    # seen again, nearly where it was: kept for as long as it is seen
    moved = pallet + np.array([0.2, 0.1, 0.0, 0.0, 0.0])
    for t in np.arange(0.0, 30.0, 1.0):
        assert not memory.update(8.5, 5.0, moved, slow_mps=0.1, t=float(t))
    assert len(memory) == 1
    # the AGV drives away (farther than the clear range): kept until forget_after_s passes
    assert not memory.update(14.0, 9.0, _rows(), slow_mps=0.1, t=35.0)
    assert len(memory) == 1
    assert memory.update(14.0, 9.0, _rows(), slow_mps=0.1, t=39.5)
    assert len(memory) == 0
    assert memory.grid() is memory.base


def test_a_stamp_the_agv_stands_near_and_sees_nothing_at_is_forgotten_at_once() -> None:
    memory = ObstacleMemory(_room(), footprint_m=0.5, forget_after_s=60.0, clear_range_m=2.5)
    memory.stamp(_rows((7.5, 5.0, 0.0, 0.0, 0.5)), slow_mps=0.1, t=0.0)
    before = memory.grid()
    # the AGV that stood there drove off: it moves, so it does not refresh the stamp
    assert memory.update(6.0, 5.0, _rows((9.5, 5.0, 1.0, 0.0, 0.5)), slow_mps=0.1, t=1.0)
    assert len(memory) == 0
    assert memory.grid() is not before


def test_the_same_obstacle_is_stamped_once() -> None:
    memory = ObstacleMemory(_room(), footprint_m=0.5)
    rows = _rows((7.5, 5.0, 0.0, 0.0, 0.3), (7.52, 5.0, 0.0, 0.0, 0.4))
    assert memory.stamp(rows, slow_mps=0.1, t=0.0) == 1
    assert memory.stamp(rows, slow_mps=0.1, t=1.0) == 0
    assert len(memory) == 1
    assert memory.discs[0, 2] == pytest.approx(0.4)  # the larger radius is kept
    memory.clear()
    assert len(memory) == 0


@pytest.mark.parametrize("kwargs", [{"footprint_m": -0.1}, {"footprint_m": 0.5,
                                                          "forget_after_s": math.nan},
                                    {"footprint_m": 0.5, "clear_range_m": -1.0}])
def test_bad_settings_are_named_errors(kwargs: dict[str, float]) -> None:
    with pytest.raises(DwaInputError, match=r"ObstacleMemory: .* must be a finite number"):
        ObstacleMemory(_room(), **kwargs)


def test_a_memory_made_alone_forgets_as_the_fusion_planner_does() -> None:
    memory = ObstacleMemory(_room(), footprint_m=0.5)
    cfg = FusionConfig()
    assert memory.forget_after_s == cfg.forget_after_s
    assert memory.clear_range_m == cfg.forget_near_m
