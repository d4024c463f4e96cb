"""Dispatch rounds: Hungarian optimality against brute force, infeasible pairs, greedy, ties."""

from __future__ import annotations

import itertools
import math
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.dispatch.assignment import (
    AgvSnapshot,
    CostWeights,
    Infeasible,
    OpenJob,
    Policy,
    assign,
    build_costs,
    greedy,
    hungarian,
    solve_min_cost,
)
from fleet.dispatch.travel import TravelCache
from fleet.energy import EnergyModel
from fleet.jobs import Job
from planner import GridMap
from tests.fleet.jobhelpers import spec

FULL = 4800.0


def brute_force(cost: np.ndarray) -> tuple[int, float]:
    """(most allowed pairs, least total cost among those) over every complete assignment."""
    rows, cols = cost.shape
    best = (0, 0.0)
    flip = rows > cols
    c = cost.T if flip else cost
    for perm in itertools.permutations(range(c.shape[1]), c.shape[0]):
        vals = [c[r, q] for r, q in enumerate(perm) if math.isfinite(c[r, q])]
        cand = (len(vals), float(sum(vals)))
        if cand[0] > best[0] or (cand[0] == best[0] and cand[1] < best[1]):
            best = cand
    return best


@st.composite
def cost_matrices(draw: st.DrawFn) -> np.ndarray:
    rows, cols = draw(st.integers(0, 5)), draw(st.integers(0, 5))
    cells = st.one_of(st.just(math.inf), st.integers(-40, 60).map(float),
                      st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False))
    values = draw(st.lists(cells, min_size=rows * cols, max_size=rows * cols))
    return np.array(values, dtype=np.float64).reshape(rows, cols)


@settings(max_examples=400, deadline=None)
@given(cost_matrices())
def test_solver_matches_brute_force(cost: np.ndarray) -> None:
    pairs = solve_min_cost(cost)
    count, total = brute_force(cost)
    assert len(pairs) == count
    assert sum(cost[r, q] for r, q in pairs) == pytest.approx(total, abs=1e-6)
    assert len({r for r, _ in pairs}) == len({q for _, q in pairs}) == len(pairs)
    assert all(math.isfinite(cost[r, q]) for r, q in pairs)


def test_solver_prefers_more_pairs_over_cheaper_ones_and_rejects_bad_input() -> None:
    cost = np.array([[1.0, 1000.0], [math.inf, 5.0]])
    # row 0 -> col 0 is cheap, but then row 1 only has col 1: both pairs are taken
    assert solve_min_cost(cost) == [(0, 0), (1, 1)]
    cost = np.array([[1.0, 2.0], [3.0, math.inf]])
    assert solve_min_cost(cost) == [(0, 1), (1, 0)], "two pairs beat one cheaper pair"
    assert solve_min_cost(np.full((3, 2), math.inf)) == []
    assert solve_min_cost(np.empty((0, 4))) == []
    with pytest.raises(ValueError, match="finite costs and \\+inf"):
        solve_min_cost([[math.nan]])
    with pytest.raises(ValueError, match="2-D"):
        solve_min_cost([1.0, 2.0])


# -------------------------------------------------------------- on a real grid
@cache
def hall() -> TravelCache:
    """A 40 x 10 m hall (0.5 m cells) and a walled-off cage at its east end."""
    blocked = np.zeros((20, 90), bool)
    blocked[:, 80] = True
    blocked[8:12, 30:50] = True  # a rack in the middle
    return TravelCache(GridMap.from_blocked(blocked, resolution=0.5, name="hall"))


def agv(name: str, x: int, y: int = 4, **kw: float) -> AgvSnapshot:
    fields = {"energy_wh": FULL, "capacity_kg": 1200.0, "available_at": 0.0} | kw
    return AgvSnapshot(name, (x, y), fields["energy_wh"], fields["capacity_kg"],
                       fields["available_at"])


def job(name: str, px: int, dx: int, *, y: int = 4, mass: float = 800.0, priority: int = 0,
        deadline: float | None = None, release: float = 0.0) -> OpenJob:
    return OpenJob(name, (px, y), (dx, y), mass, priority, release, deadline)


def pairs(result_assignments: list | tuple) -> set[tuple[str, str]]:  # type: ignore[type-arg]
    return {(a.agv_id, a.job_id) for a in result_assignments}


def test_hungarian_beats_greedy_where_greedy_is_myopic() -> None:
    # greedy gives the urgent job at x=16 to the nearest AGV (at 20), which strands
    # the AGV at 0 far from the other job at x=24; the optimum swaps them
    agvs = [agv("a", 20), agv("b", 0)]
    jobs = [job("urgent", 16, 10, priority=5), job("other", 24, 30)]
    travel = hall()
    g = assign(agvs, jobs, travel, now=0.0, policy=Policy.GREEDY)
    h = assign(agvs, jobs, travel, now=0.0, policy="hungarian")
    assert pairs(g.assignments) == {("a", "urgent"), ("b", "other")}
    assert pairs(h.assignments) == {("b", "urgent"), ("a", "other")}
    assert h.total_cost < g.total_cost


def test_more_jobs_than_agvs_serves_the_most_valuable() -> None:
    agvs = [agv("a", 10)]
    jobs = [job("low", 12, 20, priority=0), job("high", 12, 20, priority=10),
            job("mid", 12, 20, priority=1)]
    result = assign(agvs, jobs, hall(), now=0.0)
    assert pairs(result.assignments) == {("a", "high")} and not result.unassignable
    # with equal priorities the tighter deadline wins
    jobs = [job("loose", 12, 20, deadline=5000.0), job("tight", 12, 20, deadline=120.0)]
    assert pairs(assign(agvs, jobs, hall(), now=0.0).assignments) == {("a", "tight")}
    # and with nothing else to choose by, the one that has waited longer
    jobs = [job("new", 12, 20, release=90.0), job("old", 12, 20, release=10.0)]
    assert pairs(assign(agvs, jobs, hall(), now=100.0).assignments) == {("a", "old")}


def test_more_agvs_than_jobs_sends_the_one_that_finishes_first() -> None:
    agvs = [agv("far", 2), agv("near", 14), agv("busy", 12, available_at=200.0)]
    result = assign(agvs, [job("j", 12, 20)], hall(), now=0.0)
    [a] = result.assignments
    assert a.agv_id == "near"
    travel = hall()
    empty = travel.travel_time_s((14, 4), (12, 4))
    loaded = travel.travel_time_s((12, 4), (20, 4))
    assert a.pickup_eta == pytest.approx(empty)
    assert a.finish_eta == pytest.approx(empty + 30.0 + loaded)
    assert a.cost == pytest.approx(a.finish_eta)  # no priority, deadline or age terms


def test_infeasible_pairs_are_reported_by_reason() -> None:
    model = EnergyModel()
    agvs = [agv("small", 10, capacity_kg=500.0), agv("flat", 12, energy_wh=485.0),
            agv("ok", 14)]
    jobs = [job("heavy", 16, 20, mass=1000.0), job("caged", 16, 85),
            job("fine", 16, 20, mass=400.0)]
    table = build_costs(agvs, jobs, hall(), now=0.0, energy=model, chargers=[(5, 15)])
    assert table.agv_ids == ("flat", "ok", "small") and table.job_ids == ("caged", "fine",
                                                                            "heavy")
    assert table.why[2, 2] == Infeasible.TOO_HEAVY
    assert table.why[1, 0] == Infeasible.UNREACHABLE
    assert table.why[0, 1] == Infeasible.BATTERY  # 485 Wh: 5 Wh above the reserve
    assert table.why[1, 1] == "" and math.isfinite(table.cost[1, 1])
    result = assign(agvs, jobs, hall(), now=0.0, energy=model, chargers=[(5, 15)])
    assert result.unassignable == {"caged": frozenset({Infeasible.UNREACHABLE})}
    assert pairs(result.assignments) == {("ok", "heavy"), ("small", "fine")}
    only_small = assign([agvs[0]], [jobs[0]], hall(), now=0.0)
    assert only_small.unassignable == {"heavy": frozenset({Infeasible.TOO_HEAVY})}
    assert only_small.assignments == ()


def test_battery_verdict_agrees_with_the_energy_model() -> None:
    model = EnergyModel()
    travel = hall()
    charger = (5, 15)
    rng = np.random.default_rng(3)
    agvs = [agv(f"agv-{i}", int(rng.integers(0, 80)), int(rng.integers(0, 8)),
                energy_wh=float(rng.uniform(470.0, 560.0))) for i in range(6)]
    jobs = [job(f"job-{k}", int(rng.integers(0, 30)), int(rng.integers(50, 80)),
                mass=float(rng.uniform(100, 1100))) for k in range(5)]
    table = build_costs(agvs, jobs, travel, now=0.0, energy=model, chargers=[charger])
    by_id = {a.id: a for a in agvs} | {j.id: j for j in jobs}
    verdicts = set()
    for i, a_id in enumerate(table.agv_ids):
        for k, j_id in enumerate(table.job_ids):
            a, j = by_id[a_id], by_id[j_id]
            assert isinstance(a, AgvSnapshot) and isinstance(j, OpenJob)
            empty_m, _ = travel.leg(a.cell, j.pickup)
            loaded_m, _ = travel.leg(j.pickup, j.dropoff)
            back_m, back_s = travel.leg(j.dropoff, charger)
            ok = model.can_complete(a.energy_wh, empty_m=empty_m, loaded_m=loaded_m,
                                    load_kg=j.mass_kg, duration_s=float(table.finish_eta[i, k]),
                                    to_charger_m=back_m, to_charger_s=back_s)
            assert ok == (table.why[i, k] != Infeasible.BATTERY)
            verdicts.add(ok)
    assert verdicts == {True, False}, "the case should have both verdicts"


def test_ties_do_not_depend_on_input_order() -> None:
    # four identical AGVs at one cell and four identical jobs: every assignment ties
    agvs = [agv(f"agv-{i}", 10) for i in range(4)]
    jobs = [job(f"job-{k}", 20, 30) for k in range(4)]
    results = set()
    rng = np.random.default_rng(0)
    for policy in Policy:
        for _ in range(6):
            shuffled_a = [agvs[i] for i in rng.permutation(4)]
            shuffled_j = [jobs[i] for i in rng.permutation(4)]
            results.add((policy, tuple(assign(shuffled_a, shuffled_j, hall(), now=0.0,
                                              policy=policy).assignments)))
    assert len(results) == 2  # one answer per policy
    for _, answer in results:
        assert [(a.agv_id, a.job_id) for a in answer] == [(f"agv-{i}", f"job-{i}")
                                                          for i in range(4)]


@st.composite
def rounds(draw: st.DrawFn) -> tuple[list[AgvSnapshot], list[OpenJob]]:
    n_a, n_j = draw(st.integers(1, 5)), draw(st.integers(1, 5))
    # any cell off the wall at x = 80: the cage beyond it is unreachable
    cells = st.tuples(st.integers(0, 89).filter(lambda x: x != 80), st.sampled_from([2, 4, 17]))
    agvs = [AgvSnapshot(f"a{i}", draw(cells), draw(st.floats(470.0, FULL)),
                        draw(st.sampled_from([600.0, 1200.0])), draw(st.sampled_from([0.0, 60.0])))
            for i in range(n_a)]
    jobs = [OpenJob(f"j{k}", draw(cells), draw(cells),
                    draw(st.sampled_from([300.0, 900.0])), draw(st.integers(0, 20)),
                    0.0, draw(st.sampled_from([None, 100.0, 600.0])))
            for k in range(n_j)]
    return agvs, jobs


@settings(max_examples=120, deadline=None)
@given(rounds())
def test_hungarian_is_never_worse_than_greedy(case: tuple[list[AgvSnapshot],
                                                          list[OpenJob]]) -> None:
    agvs, jobs = case
    jobs = [j for j in jobs if j.pickup != j.dropoff]
    table = build_costs(agvs, jobs, hall(), now=0.0, chargers=[(5, 15)])
    h, g = hungarian(table), greedy(table)
    assert len(h) >= len(g)
    if len(h) == len(g):
        assert sum(a.cost for a in h) <= sum(a.cost for a in g) + 1e-6
    for chosen in (h, g):
        assert len({a.agv_id for a in chosen}) == len({a.job_id for a in chosen}) == len(chosen)
        assert all(math.isfinite(a.cost) for a in chosen)


def test_open_job_view_of_a_stored_job_and_bad_rounds() -> None:
    stored = Job.new("job-000007", spec(priority=4, deadline=600.0), at=0.0)
    cells = {"roll-store": (3, 4), "press-1-feed": (60, 4)}
    view = OpenJob.from_job(stored, cells)
    assert view == OpenJob("job-000007", (3, 4), (60, 4), 850.0, 4, 0.0, 600.0)
    with pytest.raises(ValueError, match=r"duplicate AGV ids in one round: \['a'\]"):
        build_costs([agv("a", 1), agv("a", 2)], [view], hall(), now=0.0)
    with pytest.raises(ValueError, match=r"CostWeights\.lateness"):
        CostWeights(lateness=-1.0)
    with pytest.raises(ValueError, match="AGV 'x': capacity_kg must be > 0"):
        AgvSnapshot("x", (1, 1), 100.0, 0.0)
    with pytest.raises(ValueError, match="AGV 'x': energy_wh must be finite"):
        AgvSnapshot("x", (1, 1), math.nan, 100.0)
    with pytest.raises(ValueError, match="job 'j': mass_kg must be > 0"):
        OpenJob("j", (1, 1), (2, 2), -1.0)
    with pytest.raises(ValueError, match="job 'j': release_time and deadline must be finite"):
        OpenJob("j", (1, 1), (2, 2), 1.0, deadline=math.inf)
    empty = assign([], [view], hall(), now=0.0)
    assert empty.assignments == () and not empty.unassignable
