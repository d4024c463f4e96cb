"""Classic and improved A*: MovingAI optima, bounds, corner rules, limits, workspaces."""

from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.datafiles import reference_data_dir
from planner import GridMap, InvalidEndpointError, NoPathError, SearchLimitError
from planner.astar import (
    DEFAULT_WEIGHT_CAP,
    SearchWorkspace,
    astar,
    improved_astar,
    path_cost_cells,
)
from planner.maps import load_map
from planner.scenarios import ScenarioRow, load_scenario
from tests.strategies import connected_endpoints, grids

SCEN_FILES = sorted((reference_data_dir() / "movingai").glob("*.scen"))
SAMPLE_ROWS = 12          # per .scen file in the default run, spread over its buckets


def _matches(row: ScenarioRow, grid: GridMap, **kw: object) -> bool:
    try:
        res = astar(grid, row.start, row.goal, **kw)  # type: ignore[arg-type]
    except NoPathError:
        return row.unreachable
    return not row.unreachable and abs(res.cost_m - row.optimal_length) <= 1e-5 * max(
        row.optimal_length, 1.0)


def _sample(path: Path) -> tuple[GridMap, list[ScenarioRow]]:
    scen = load_scenario(path)
    step = max(1, len(scen.rows) // SAMPLE_ROWS)
    rows = list(scen.rows[::step]) + [r for r in scen.rows if r.unreachable]
    return load_map(scen.map_path(rows[0])), rows


@pytest.mark.parametrize("queue", ["radix", "binary"])
@pytest.mark.parametrize("scen_path", SCEN_FILES, ids=lambda p: p.name)
def test_classic_astar_is_optimal_on_a_sample_of_rows(scen_path: Path, queue: str) -> None:
    grid, rows = _sample(scen_path)
    ws = SearchWorkspace.for_grid(grid)
    bad = [r.line for r in rows if not _matches(r, grid, workspace=ws, queue=queue)]
    assert bad == []


@pytest.mark.slow
@pytest.mark.timeout(1200)  # every row of a MovingAI file, with the classic search
@pytest.mark.parametrize("scen_path", SCEN_FILES, ids=lambda p: p.name)
def test_classic_astar_is_optimal_on_every_row(scen_path: Path) -> None:
    scen = load_scenario(scen_path)
    grid = load_map(scen.map_path(scen.rows[0]))
    ws = SearchWorkspace.for_grid(grid)
    bad = [r.line for r in scen.rows if not _matches(r, grid, workspace=ws)]
    assert bad == []


def test_rows_without_a_path_raise_no_path_error(data_dir: Path) -> None:
    scen = load_scenario(data_dir / "movingai" / "rmtst01.map.scen")
    grid = load_map(scen.map_path(scen.rows[0]))
    unreachable = [r for r in scen.rows if r.unreachable]
    assert len(unreachable) == 2
    for row in unreachable:
        with pytest.raises(NoPathError, match="no path"):
            astar(grid, row.start, row.goal)
        with pytest.raises(NoPathError):
            improved_astar(grid, row.start, row.goal)


@pytest.mark.parametrize("scen_path", SCEN_FILES, ids=lambda p: p.name)
@pytest.mark.parametrize(("cap", "rate"), [(DEFAULT_WEIGHT_CAP, True), (1.2, True),
                                           (3.0, True), (2.0, False)])
def test_improved_astar_stays_within_its_bound(scen_path: Path, cap: float,
                                               rate: bool) -> None:
    grid, rows = _sample(scen_path)
    ws = SearchWorkspace.for_grid(grid)
    for row in rows:
        if row.unreachable:
            continue
        res = improved_astar(grid, row.start, row.goal, weight_cap=cap, obstacle_rate=rate,
                             workspace=ws)
        assert row.optimal_length * (1 - 1e-5) <= res.cost_m
        assert res.cost_m <= cap * row.optimal_length * (1 + 1e-5), row.line


def _dijkstra(grid: GridMap, start: tuple[int, int], goal: tuple[int, int],
              strict: bool) -> float | None:
    """An independent reference: plain Dijkstra over the 8-connected grid."""
    blocked = grid.blocked
    h, w = blocked.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if (x, y) == goal:
            return d
        if d > dist[(x, y)]:
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nx, ny = x + dx, y + dy
                if (dx, dy) == (0, 0) or not (0 <= nx < w and 0 <= ny < h) or blocked[ny, nx]:
                    continue
                if dx and dy and strict and (blocked[y, nx] or blocked[ny, x]):
                    continue
                nd = d + (math.sqrt(2.0) if dx and dy else 1.0)
                if nd < dist.get((nx, ny), math.inf) - 1e-12:
                    dist[(nx, ny)] = nd
                    heapq.heappush(heap, (nd, (nx, ny)))
    return None


def _check_path(grid: GridMap, cells: np.ndarray, start: tuple[int, int],
                goal: tuple[int, int], strict: bool) -> None:
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    steps = np.abs(np.diff(cells, axis=0))
    assert (steps.max(axis=1) == 1).all()
    assert not grid.blocked[cells[:, 1], cells[:, 0]].any()
    if strict:
        a, b = cells[:-1], cells[1:]
        assert not (grid.blocked[a[:, 1], b[:, 0]] | grid.blocked[b[:, 1], a[:, 0]]).any()


@settings(max_examples=150, deadline=None)
@given(grids(max_side=10), st.data(), st.sampled_from(["strict", "allow"]),
       st.sampled_from(["octile", "euclidean"]))
def test_classic_matches_dijkstra_and_improved_keeps_its_bound(
        grid: GridMap, data: st.DataObject, corners: str, heuristic: str) -> None:
    free = np.argwhere(~grid.blocked)
    if len(free) == 0:
        return
    (sy, sx), (gy, gx) = (free[data.draw(st.integers(0, len(free) - 1))] for _ in range(2))
    start, goal = (int(sx), int(sy)), (int(gx), int(gy))
    best = _dijkstra(grid, start, goal, corners == "strict")
    if best is None:
        with pytest.raises(NoPathError):
            astar(grid, start, goal, corners=corners)  # type: ignore[arg-type]
        return
    res = astar(grid, start, goal, corners=corners, heuristic=heuristic)  # type: ignore[arg-type]
    assert res.cost_m == pytest.approx(best, rel=1e-12)
    _check_path(grid, res.cells, start, goal, corners == "strict")
    binary = astar(grid, start, goal, corners=corners, heuristic=heuristic,  # type: ignore[arg-type]
                   queue="binary")
    assert binary.cost_m == pytest.approx(best, rel=1e-12)
    _check_path(grid, binary.cells, start, goal, corners == "strict")
    cap = data.draw(st.floats(1.0, 4.0))
    imp = improved_astar(grid, start, goal, weight_cap=cap, corners=corners,  # type: ignore[arg-type]
                         heuristic=heuristic)  # type: ignore[arg-type]
    assert best - 1e-9 <= imp.cost_m <= cap * best + 1e-9
    _check_path(grid, imp.cells, start, goal, corners == "strict")


def test_corner_rules() -> None:
    # two blocked cells touching at a corner: only 'allow' slips between them
    blocked = np.zeros((2, 2), bool)
    blocked[0, 1] = blocked[1, 0] = True
    grid = GridMap.from_blocked(blocked)
    with pytest.raises(NoPathError):
        astar(grid, (0, 0), (1, 1))
    res = astar(grid, (0, 0), (1, 1), corners="allow")
    assert res.cells.tolist() == [[0, 0], [1, 1]]
    assert res.cost_m == pytest.approx(math.sqrt(2))


def test_costs_are_in_metres_and_start_equal_goal_is_a_one_cell_path() -> None:
    grid = GridMap.from_blocked(np.zeros((5, 5), bool), resolution=0.25)
    res = astar(grid, (0, 0), (4, 2))
    assert res.cost_m == pytest.approx((2 + 2 * math.sqrt(2)) * 0.25)
    assert res.cost_m == pytest.approx(path_cost_cells(res.cells) * 0.25)
    same = astar(grid, (3, 3), (3, 3))
    assert same.cells.tolist() == [[3, 3]] and same.cost_m == 0.0 and same.expanded == 1


def test_searches_are_deterministic_with_and_without_a_workspace(data_dir: Path) -> None:
    grid = load_map(data_dir / "movingai" / "arena.map")
    ws = SearchWorkspace.for_grid(grid)
    a = astar(grid, (2, 6), (44, 40))
    b = astar(grid, (2, 6), (44, 40), workspace=ws)
    c = astar(grid, (2, 6), (44, 40), workspace=ws)
    assert a.cells.tolist() == b.cells.tolist() == c.cells.tolist()
    assert a.expanded == b.expanded == c.expanded


def test_workspace_follows_the_grid_and_its_shape() -> None:
    open_grid = GridMap.from_blocked(np.zeros((3, 3), bool))
    walled = np.zeros((3, 3), bool)
    walled[:, 1] = True
    walled_grid = GridMap.from_blocked(walled)
    ws = SearchWorkspace.for_grid(open_grid)
    assert astar(open_grid, (0, 1), (2, 1), workspace=ws).cost_m == 2.0
    with pytest.raises(NoPathError):
        astar(walled_grid, (0, 1), (2, 1), workspace=ws)
    with pytest.raises(ValueError, match="workspace"):
        astar(GridMap.from_blocked(np.zeros((4, 3), bool)), (0, 0), (1, 1), workspace=ws)


def test_generation_stamps_wrap_around_safely() -> None:
    grid = GridMap.from_blocked(np.zeros((4, 4), bool))
    ws = SearchWorkspace.for_grid(grid)
    expect = astar(grid, (0, 0), (3, 2), workspace=ws).cells.tolist()
    ws._gen = 2**31 - 2                      # the next queries cross the wrap
    for _ in range(3):
        assert astar(grid, (0, 0), (3, 2), workspace=ws).cells.tolist() == expect


def _trap() -> tuple[GridMap, tuple[int, int], tuple[int, int]]:
    """A wall across the heuristic's way: A* floods the space behind it."""
    blocked = np.zeros((200, 200), bool)
    blocked[5:195, 150] = True
    return GridMap.from_blocked(blocked), (100, 100), (199, 100)


def test_expansion_limit() -> None:
    grid, start, goal = _trap()
    full = astar(grid, start, goal)
    with pytest.raises(SearchLimitError, match="expansions"):
        astar(grid, start, goal, max_expansions=full.expanded - 1)
    assert astar(grid, start, goal, max_expansions=full.expanded).cost_m == full.cost_m
    with pytest.raises(SearchLimitError):
        improved_astar(grid, start, goal, max_expansions=10)
    with pytest.raises(SearchLimitError):
        astar(grid, start, goal, max_expansions=0)


def test_time_budget() -> None:
    grid, start, goal = _trap()
    # more expansions than one kernel call makes between two looks at the clock
    assert astar(grid, start, goal).expanded > 16384
    with pytest.raises(SearchLimitError, match="time budget"):
        astar(grid, start, goal, time_budget_s=1e-9)
    assert astar(grid, start, goal, time_budget_s=600.0).cost_m > 0
    with pytest.raises(ValueError, match="time_budget_s"):
        astar(grid, start, goal, time_budget_s=0.0)


def test_bad_endpoints_and_options() -> None:
    blocked = np.zeros((3, 4), bool)
    blocked[1, 1] = True
    grid = GridMap.from_blocked(blocked, name="tiny")
    with pytest.raises(InvalidEndpointError, match=r"start \(4, 0\) lies off the 4x3 map tiny"):
        astar(grid, (4, 0), (0, 0))
    with pytest.raises(InvalidEndpointError, match=r"goal \(1, 1\) is on an obstacle"):
        astar(grid, (0, 0), (1, 1))
    with pytest.raises(InvalidEndpointError, match="integers"):
        astar(grid, (0.5, 0), (1, 0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="corners"):
        astar(grid, (0, 0), (2, 2), corners="cut")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="weight_cap"):
        improved_astar(grid, (0, 0), (2, 2), weight_cap=0.5)


def test_weight_cap_one_is_classic_astar(data_dir: Path) -> None:
    grid = load_map(data_dir / "movingai" / "arena.map")
    a = astar(grid, (2, 6), (44, 40), queue="binary")
    b = improved_astar(grid, (2, 6), (44, 40), weight_cap=1.0)
    assert (a.cells.tolist(), a.expanded) == (b.cells.tolist(), b.expanded)
    assert astar(grid, (2, 6), (44, 40)).cost_m == a.cost_m


@settings(max_examples=60, deadline=None)
@given(connected_endpoints(max_side=14))
def test_paths_exist_between_cells_of_one_region(
        case: tuple[GridMap, tuple[int, int], tuple[int, int]]) -> None:
    grid, start, goal = case
    res = astar(grid, start, goal)
    _check_path(grid, res.cells, start, goal, strict=True)


def test_second_phase_runs_when_the_bound_is_not_certified(data_dir: Path) -> None:
    # at a tight cap the no-reopening pass cannot always certify cost <= W x optimal
    # from its lower bound; the reopening pass then runs, and the bound still holds
    from planner import astar_kernel

    scen = load_scenario(data_dir / "movingai" / "AcrosstheCape.map.scen")
    grid = load_map(scen.map_path(scen.rows[0]))
    ws = SearchWorkspace.for_grid(grid)
    second = 0
    for row in scen.rows[491:2700:245]:
        res = improved_astar(grid, row.start, row.goal, weight_cap=1.2, workspace=ws)
        second += int(ws.state[astar_kernel.S_PHASE])
        assert res.cost_m <= 1.2 * row.optimal_length * (1 + 1e-5)
        _check_path(grid, res.cells, row.start, row.goal, strict=True)
    assert second > 0


def test_radix_pool_grows_when_it_runs_short() -> None:
    grid, start, goal = _trap()
    expect = astar(grid, start, goal)
    ws = SearchWorkspace.for_grid(grid)
    keys, nodes, nexts = ws.radix_pool()
    ws._pool = (keys[:16], nodes[:16], nexts[:16])     # far too small for this search
    res = astar(grid, start, goal, workspace=ws)
    assert res.cost_m == expect.cost_m and res.expanded == expect.expanded
    assert len(ws.radix_pool()[0]) > 16
