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
    Section,
    SeriesPanel,
    Table,
    markdown_table,
    render_figure,
    write_markdown,
)
from agvfleet.reports.paper_study import run_all
from planner.dwa import Obstacles
from sim.paper.experiments import (
    paper_scenario,
    planned_path,
    random_study,
    table1,
    table3,
)
from sim.paper.maps import (
    PAPER_GOAL_CELL,
    PAPER_START_CELL,
    paper_map_a,
    paper_map_b,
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
    # the walker passes through the parked AGV once in 5 s: one contact, at rest
    assert ep.collisions == 1
    assert ep.contacts == ("mover",)
    assert ep.contact_speeds == (0.0,)
    assert not ep.reached
    assert ep.length_m == 0.0
    assert ep.mover_tracks.shape == (len(ep.poses), 1, 2)


def test_table1_plans_both_ways_on_both_maps() -> None:
    rows = table1({"A": paper_map_a()})
    assert [r.method for r in rows] == ["traditional A*", "improved A*"]
    trad, imp = rows
    assert trad.plan.corners == "allow" and imp.plan.corners == "strict"
    # improved A* smooths: far fewer waypoints than cells
    assert len(imp.plan.waypoints) < len(imp.plan.cells)
    assert len(trad.plan.waypoints) == len(trad.plan.cells)
    for r in rows:
        assert r.length_m > math.hypot(19, 19) - 1e-9
        assert r.search_ms > 0 and r.expanded > 0


def test_table3_blind_follower_collides_and_the_fusion_does_not() -> None:
    rows = {r.name: r for r in table3(paper_map_a())}
    blind = rows["improved A* alone"].episode
    fusion = rows["fusion (improved A* + improved DWA)"].episode
    assert blind.collisions >= 1 and "unknown" in blind.contacts
    assert fusion.reached and fusion.collisions == 0


def test_the_paper_scenario_puts_unknown_discs_on_the_path_and_a_mover_across_it() -> None:
    scn = paper_scenario(paper_map_a(), unknown=True, mover=True)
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
        BarPanel("bars", "rate", {"g": {"x": 0.5, "y": 0.25}})], ncols=2)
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


def test_paper_command_rejects_bad_arguments(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "--maps", "0", "--out", str(tmp_path)]) == 1
    assert "--maps must be at least 1" in capsys.readouterr().err
    afile = tmp_path / "file"
    afile.write_text("x")
    assert main(["paper", "--out", str(afile)]) == 1
    assert "is not a folder" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.timeout(1200)  # the whole report: every study of the paper
def test_agvfleet_paper_writes_the_report_and_its_four_figures(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "--out", str(tmp_path), "--maps", "2", "--quiet"]) == 0
    report = Path(capsys.readouterr().out.strip())
    assert report == tmp_path / "REPORT.md"
    text = report.read_text()
    for heading in ("## Maps", "## Global planning", "## Local planning", "## Fusion",
                    "## Beyond the paper", "## Where we differ"):
        assert heading in text
    assert "not recovered" in text
    for name in ("fig6_astar.png", "fig7_dwa.png", "fig9_fusion.png", "random_study.png"):
        assert (tmp_path / name).read_bytes().startswith(PNG)
        assert f"]({name})" in text


@pytest.mark.slow
@pytest.mark.timeout(900)  # eight random maps per size, each controller on each
def test_the_fusion_beats_traditional_dwa_on_random_maps() -> None:
    rows = random_study(8, seed=3)
    rate = {c: np.mean([r.success for r in rows if r.controller == c])
            for c in ("fusion", "traditional DWA")}
    assert rate["fusion"] >= 0.7
    assert rate["fusion"] > rate["traditional DWA"]


def test_run_all_rejects_zero_maps(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="maps per size must be >= 1"):
        run_all(tmp_path, maps_per_size=0)
