"""The paper reproduction: maps, the one-AGV world, the experiments and the written report."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from agvfleet.cli import main
from agvfleet.reports.paper import (
    BarPanel,
    Disc,
    Line,
    MapPanel,
    ScatterPanel,
    Section,
    SeriesPanel,
    Table,
    markdown_table,
    render_figure,
    wilson_interval,
    write_markdown,
)
from agvfleet.reports.paper_study import (
    PAPER,
    ClearPairs,
    clear_pairs,
    compare,
    pct,
    run_all,
    study_tables,
)
from planner.dwa import Obstacles
from planner.global_planner import plan_path
from sim.paper.experiments import (
    RANDOM_CONTROLLERS,
    Layout,
    TrialRow,
    layouts,
    obstacles_met,
    paper_scenario,
    planned_path,
    random_study,
    table1,
    table3,
)
from sim.paper.maps import (
    PAPER_GOAL_CELL,
    PAPER_START_CELL,
    RECON_GOAL_CELL,
    RECON_START_CELL,
    paper_map_a,
    paper_map_b,
    paper_map_r,
    random_map,
)
from sim.paper.world import Mover, Scenario, run_episode

PNG = b"\x89PNG\r\n\x1a\n"


def test_paper_style_maps_are_20_by_20_with_the_documented_obstacle_rates() -> None:
    a, b = paper_map_a(), paper_map_b()
    for g in (a, b):
        assert (g.width, g.height, g.resolution) == (20, 20, 1.0)
        assert g.is_free(*PAPER_START_CELL) and g.is_free(*PAPER_GOAL_CELL)
    assert a.obstacle_rate == pytest.approx(0.265)
    assert 0.30 <= b.obstacle_rate < 0.32
    # map A is written top line first: its top-left block sits at high y
    assert a.blocked[18, 2] and not a.blocked[1, 2]


def test_random_maps_are_seeded_and_keep_the_endpoints_free() -> None:
    one = random_map(np.random.default_rng(5), 30, 0.2, (1, 1), (28, 28))
    two = random_map(np.random.default_rng(5), 30, 0.2, (1, 1), (28, 28))
    assert np.array_equal(one.blocked, two.blocked)
    assert one.obstacle_rate >= 0.2
    assert not one.blocked[0:3, 0:3].any() and not one.blocked[27:30, 27:30].any()
    with pytest.raises(ValueError, match="obstacle rate must be in"):
        random_map(np.random.default_rng(5), 30, 0.9, (1, 1), (28, 28))


def test_a_mover_ping_pongs_along_its_segment_at_its_speed() -> None:
    m = Mover((0.0, 0.0), (4.0, 0.0), speed=0.5)
    assert m.state(0.0) == pytest.approx((0.0, 0.0, 0.5, 0.0))
    assert m.state(4.0) == pytest.approx((2.0, 0.0, 0.5, 0.0))
    assert m.state(12.0) == pytest.approx((2.0, 0.0, -0.5, 0.0))  # on its way back
    assert m.state(16.0)[:2] == pytest.approx((0.0, 0.0))


class _Parked:
    """A controller that never moves."""

    done = False
    reached = False

    def step(self, pose: tuple[float, float, float], velocity: tuple[float, float],
             obstacles: Obstacles, t: float) -> tuple[float, float]:
        return (0.0, 0.0)


def test_the_world_counts_each_contact_once_and_says_what_it_was_with() -> None:
    blocked = np.zeros((10, 10), bool)
    grid = paper_map_a().with_cells(blocked.astype(np.uint8))
    walker = Mover((2.0, 5.0), (8.0, 5.0), speed=1.0, radius=0.3)
    scn = Scenario(grid, (5.0, 5.0, 0.0), (9.0, 9.0, None), movers=(walker,))
    ep = run_episode(scn, _Parked(), radius=0.3, max_time_s=5.0)
    # the walker passes through the parked AGV once in 5 s: one contact, at rest, where it
    # stands
    assert ep.collisions == 1
    assert ep.contacts == ("mover",)
    assert ep.contact_speeds == (0.0,)
    assert ep.contact_points == ((5.0, 5.0),)
    assert not ep.reached
    assert ep.length_m == 0.0
    assert ep.mover_tracks.shape == (len(ep.poses), 1, 2)


def test_obstacles_met_counts_what_came_within_a_metre_of_the_footprint() -> None:
    grid = paper_map_a().with_cells(np.zeros((10, 10), np.uint8))
    # parked at (5, 5), radius 0.3: a disc 0.9 m beyond the footprint is met, one 1.5 m
    # beyond is not; the walker passes through the AGV, the far one keeps 3.2 m off
    discs = np.array([[6.6, 5.0, 0.4], [5.0, 7.2, 0.4]])
    near = Mover((2.0, 5.0), (8.0, 5.0), speed=1.0, radius=0.3)
    far = Mover((2.0, 8.8), (8.0, 8.8), speed=1.0, radius=0.3)
    scn = Scenario(grid, (5.0, 5.0, 0.0), (9.0, 9.0, None), unknown=discs, movers=(near, far))
    ep = run_episode(scn, _Parked(), radius=0.3, max_time_s=5.0)
    assert obstacles_met(scn, ep) == (1, 1)
    assert obstacles_met(scn, ep, within_m=2.0) == (2, 1)


def test_the_reconstruction_has_the_papers_size_and_path_lengths() -> None:
    r = layouts()["R"]
    assert r.reconstruction and (r.start, r.goal) == (RECON_START_CELL, RECON_GOAL_CELL)
    assert (r.grid.width, r.grid.height, r.grid.resolution) == (20, 20, 1.0)
    assert r.grid is not paper_map_r() and np.array_equal(r.grid.blocked, paper_map_r().blocked)
    # the optimal (shortest 8-connected, strict corners) path and the smoothed improved A*
    # path are as long as the paper's 16-18 m, not the 27 m corner-to-corner diagonal
    optimal = plan_path(r.grid, r.start, r.goal, method="astar", smooth=False)
    improved = plan_path(r.grid, r.start, r.goal, method="improved")
    assert 16.0 <= optimal.metrics.length_m <= 18.0
    assert 16.0 <= improved.metrics.length_m <= 18.0
    assert improved.metrics.length_m < optimal.metrics.length_m
    # the start faces the goal
    (sx, sy, th), (gx, gy, _) = r.poses()
    assert th == pytest.approx(math.atan2(gy - sy, gx - sx))


def test_the_reconstruction_has_unknown_obstacles_on_its_path_and_a_crossing_mover() -> None:
    scn = paper_scenario(layouts()["R"], unknown=True, mover=True)
    assert len(scn.unknown) == 3 and len(scn.movers) == 1


def test_table1_plans_both_ways_on_both_maps() -> None:
    rows = table1({"A": Layout("A", paper_map_a())})
    assert [r.method for r in rows] == ["traditional A*", "improved A*"]
    trad, imp = rows
    assert trad.plan.corners == "allow" and imp.plan.corners == "strict"
    # improved A* smooths: far fewer waypoints than cells
    assert len(imp.plan.waypoints) < len(imp.plan.cells)
    assert len(trad.plan.waypoints) == len(trad.plan.cells)
    for r in rows:
        assert r.length_m > math.hypot(19, 19) - 1e-9
        assert r.search_ms > 0 and r.expanded > 0
        # the figure's shaded cells are the search's expansions, all on free cells
        assert int(r.expanded_mask.sum()) == r.expanded
        assert not (r.expanded_mask & paper_map_a().blocked).any()


def test_table3_blind_follower_collides_and_the_fusion_does_not() -> None:
    rows = {r.name: r for r in table3(layouts()["A"])}
    blind = rows["improved A* alone"].episode
    fusion = rows["fusion (improved A* + improved DWA)"].episode
    assert blind.collisions >= 1 and "unknown" in blind.contacts
    assert fusion.reached and fusion.collisions == 0


def test_the_paper_scenario_puts_unknown_discs_on_the_path_and_a_mover_across_it() -> None:
    scn = paper_scenario(Layout("A", paper_map_a()), unknown=True, mover=True)
    assert len(scn.unknown) == 3 and len(scn.movers) == 1
    path = planned_path(scn.grid, scn.start, scn.goal)
    for x, y, r in scn.unknown:
        seg = np.diff(path, axis=0)
        # every disc touches the planned path
        d = min(np.hypot(*(np.array([x, y]) - (path[i] + np.clip(
            np.dot([x, y] - path[i], seg[i]) / np.dot(seg[i], seg[i]), 0, 1) * seg[i])))
            for i in range(len(seg)))
        assert d < r


def test_figures_and_markdown_are_written(tmp_path: Path) -> None:
    blocked = np.zeros((5, 8), bool)
    blocked[2, 3:5] = True
    line = Line(np.array([[0.5, 0.5], [7.5, 4.5]]), "path")
    png = render_figure(tmp_path / "f.png", [
        MapPanel("map", blocked, lines=(line,), discs=(Disc(2.0, 2.0, 0.3),),
                 marks=((0.5, 0.5, "S"),)),
        SeriesPanel("v", "t", "v", {"a": (np.arange(3.0), np.ones(3))}),
        BarPanel("bars", "rate", {"g": {"x": 0.5, "y": 0.25}},
                 {"g": {"x": wilson_interval(5, 10)}}),
        ScatterPanel("pairs", "a", "b", {"p": (np.arange(3.0), np.arange(3.0) + 1)})],
        ncols=2)
    assert png.read_bytes().startswith(PNG)
    table = Table("T", ("a", "b"), (("1", "2"),), "note")
    assert markdown_table(table).splitlines()[2:4] == ["| a | b |", "|---|---|"]
    md = write_markdown(tmp_path / "R.md", "Title", [Section("S", "text", (table,), ("f.png",))])
    text = md.read_text()
    assert text.startswith("# Title") and "## S" in text and "![f.png](f.png)" in text
    with pytest.raises(ValueError, match="a row has 1 cells"):
        markdown_table(Table("bad", ("a", "b"), (("1",),)))
    with pytest.raises(ValueError, match="at least one panel"):
        render_figure(tmp_path / "none.png", [])


def test_wilson_interval_matches_the_closed_form_and_stays_in_the_unit_interval() -> None:
    # 8 of 10 at 95 %: the textbook value
    lo, hi = wilson_interval(8, 10)
    assert (lo, hi) == pytest.approx((0.4902, 0.9433), abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(0, 20)[1] > 0.0
    assert wilson_interval(20, 20)[1] == 1.0 and wilson_interval(20, 20)[0] < 1.0
    # narrower with more trials, always around the rate
    assert wilson_interval(80, 100)[1] - wilson_interval(80, 100)[0] < hi - lo
    with pytest.raises(ValueError, match="at least one trial"):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match="successes must be in"):
        wilson_interval(11, 10)


def test_our_values_are_set_beside_the_papers_with_percent_changes_both_ways() -> None:
    assert pct(16.728, 17.556) == "-4.7 %" and pct(17.556, 16.728) == "+4.9 %"
    assert pct(1.0, 0.0) == "n/a"
    ours = {"traditional A*": {"length": 20.0, "time": 1e-4, "nearest": 0.4},
            "improved A*": {"length": 19.0, "time": 2e-4, "nearest": 0.5}}
    rows = {(c.method, c.quantity): c for c in compare("table 1", "X", ours)}
    assert len(rows) == 6
    imp = rows[("improved A*", "length")]
    assert imp.paper == PAPER[("table 1", "improved A*")]["length"] == 16.728
    assert imp.ours_change == pytest.approx(-1.0)
    assert imp.paper_change == pytest.approx(16.728 - 17.556)
    assert imp.same_way == "yes"  # shorter, as in the paper
    assert rows[("improved A*", "time")].same_way == "no"  # slower, against it
    assert rows[("traditional A*", "length")].same_way == "reference"
    # section 3.2 gives the improved DWA's nearest obstacle only as a change
    dwa = compare("section 3.2", "X", {"traditional DWA": {"length": 19.0, "nearest": 0.2},
                                       "improved DWA": {"length": 17.0, "nearest": 0.1}})
    near = next(c for c in dwa if c.quantity == "nearest")
    assert math.isnan(near.paper) and near.paper_change == 0.56 and near.same_way == "no"
    # a run that did not reach the goal is not compared for direction
    t3 = compare("table 3", "X", {
        "improved DWA alone": {"length": 10.0, "time": 120.0, "nearest": 0.1, "reached": 0.0},
        "fusion (improved A* + improved DWA)": {"length": 17.0, "time": 30.0, "nearest": 0.2,
                                                "reached": 1.0}})
    assert {c.same_way for c in t3 if c.method.startswith("fusion")} == {
        "- (improved DWA alone did not reach the goal)"}


def test_paper_command_rejects_bad_arguments(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "--maps", "0", "--out", str(tmp_path)]) == 1
    assert "--maps must be at least 1" in capsys.readouterr().err
    afile = tmp_path / "file"
    afile.write_text("x")
    assert main(["paper", "--out", str(afile)]) == 1
    assert "is not a folder" in capsys.readouterr().err
    for seeds, error in (("3-1", "runs backwards"), ("one", "is not a seed or a range"),
                         ("2,-4", "a seed is a number >= 0")):
        assert main(["paper", "--seeds", seeds, "--out", str(tmp_path)]) == 1
        assert error in capsys.readouterr().err
    assert not (tmp_path / "REPORT.md").exists()


@pytest.mark.slow
@pytest.mark.timeout(1200)  # the whole report: every study of the paper
def test_agvfleet_paper_writes_the_report_and_its_figures(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "--out", str(tmp_path), "--maps", "2", "--seeds", "1,2",
                 "--quiet"]) == 0
    report = Path(capsys.readouterr().out.strip())
    assert report == tmp_path / "REPORT.md"
    text = report.read_text()
    for heading in ("## Maps", "## Global planning", "## Local planning", "## Fusion",
                    "## Beyond the paper", "## Where we differ"):
        assert heading in text
    assert "not recovered" not in text
    assert "4 seeded random maps of each size (2 from each of the seeds 1, 2" in text
    assert "reconstruction" in text
    # the paper's values beside ours, with the percent changes both ways
    for value in ("17.556", "16.728", "19.255", "16.401", "19.575", "33.93", "16.617",
                  "14.84", "+0.560 (+56.0 %)", "-2.854 (-14.8 %)"):
        assert value in text
    for header in ("ours vs paper", "paper vs ours", "the paper's way?",
                   "success rate [95 % Wilson]"):
        assert header in text
    for name in ("fig6_astar.png", "fig7_dwa.png", "fig7_dwa_map_a.png", "fig9_fusion.png",
                 "fig9_fusion_map_a.png", "random_study.png", "random_paired.png"):
        assert (tmp_path / name).read_bytes().startswith(PNG)
        assert f"]({name})" in text


@pytest.mark.slow
@pytest.mark.timeout(900)  # eight random maps per size, each controller on each
def test_the_fusion_beats_traditional_dwa_on_random_maps() -> None:
    rows = random_study(8, seeds=(3,))
    rate = {c: np.mean([r.success for r in rows if r.controller == c])
            for c in RANDOM_CONTROLLERS}
    assert rate["fusion"] >= 0.7
    assert rate["fusion"] > rate["traditional DWA"]
    assert rate["fusion"] > rate["improved DWA"]


def test_a_paired_map_is_driven_again_without_its_discs_and_movers() -> None:
    # seed 3's first 20 x 20 map: the fusion and improved DWA both succeed on it
    rows = random_study(1, sizes=(20,), seeds=(3,), clear_pairs=True)
    dressed = {r.controller: r for r in rows if r.dressed}
    clear = {r.controller: r for r in rows if not r.dressed}
    assert set(dressed) == set(RANDOM_CONTROLLERS)
    assert dressed["fusion"].success and dressed["improved DWA"].success
    assert set(clear) == {"fusion", "improved DWA"}
    # nothing unknown on the map: nothing met, and nothing to go round or wait for
    assert all(r.discs_met == r.movers_met == 0 for r in clear.values())
    assert clear["fusion"].time_s < dressed["fusion"].time_s
    assert clear["fusion"].length_m < dressed["fusion"].length_m
    # without clear_pairs (the default) the study drives each map once per controller
    assert all(r.dressed for r in random_study(1, sizes=(20,), seeds=(3,)))


def _row(trial: int, ctl: str, length: float, time_s: float, *, dressed: bool = True,
         ok: bool = True) -> TrialRow:
    return TrialRow(20, trial, ctl, 0.2, ok, 0, length, time_s, dressed=dressed)


def test_clear_pairs_compare_the_maps_with_all_four_drives() -> None:
    rows = [
        # map 0: all four drives succeed
        _row(0, "fusion", 30.0, 40.0), _row(0, "improved DWA", 28.0, 35.0),
        _row(0, "fusion", 26.0, 28.0, dressed=False),
        _row(0, "improved DWA", 27.0, 33.0, dressed=False),
        # map 1: likewise
        _row(1, "fusion", 34.0, 50.0), _row(1, "improved DWA", 33.0, 45.0),
        _row(1, "fusion", 30.0, 32.0, dressed=False),
        _row(1, "improved DWA", 31.0, 37.0, dressed=False),
        # map 2: DWA alone fails without the obstacles: not compared
        _row(2, "fusion", 20.0, 20.0), _row(2, "improved DWA", 20.0, 20.0),
        _row(2, "fusion", 19.0, 19.0, dressed=False),
        _row(2, "improved DWA", 9.0, 120.0, dressed=False, ok=False),
        # map 3: the fusion failed with them: not a pair, never driven again
        _row(3, "fusion", 5.0, 120.0, ok=False), _row(3, "improved DWA", 25.0, 30.0),
    ]
    assert clear_pairs(rows, 20) == ClearPairs(
        2, fusion_with=(32.0, 45.0), fusion_without=(28.0, 30.0), dwa_with=(30.5, 40.0),
        dwa_without=(29.0, 35.0), fusion_cost=(4.0, 15.0), dwa_cost=(1.5, 5.0))
    assert clear_pairs(rows, 50) is None
    # the drives without obstacles stay out of the study's own tables
    table, paired, _bars, _scatters = study_tables(rows)
    fusion_row = next(r for r in table.rows if r[1] == "fusion")
    assert fusion_row[2] == "4"  # runs: the four dressed maps, not the clear drives
    assert next(r for r in paired.rows if r[1] == "fusion vs improved DWA")[2] == "3"


def test_run_all_rejects_zero_maps(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="maps per size must be >= 1"):
        run_all(tmp_path, maps_per_size=0)
