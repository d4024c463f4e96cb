"""``agvfleet plan``, ``scen`` and ``bench planner`` through the real entry point."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from agvfleet.cli import main


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_plan_json_on_a_movingai_map(capsys: pytest.CaptureFixture[str],
                                     data_dir: Path) -> None:
    arena = str(data_dir / "movingai" / "arena.map")
    status, out, _ = _run(capsys, "plan", arena, "--start", "19,26", "--goal", "19,29",
                          "--method", "astar", "--no-smooth", "--json")
    assert status == 0
    rec = json.loads(out)
    assert rec["found"] is True
    assert rec["length_m"] == pytest.approx(3.0)          # the .scen row's optimum
    assert rec["cells"][0] == [19, 26] and rec["cells"][-1] == [19, 29]
    assert rec["waypoints"] == [[float(x), float(y)] for x, y in rec["cells"]]
    for key in ("expanded", "time_ms", "min_clearance_m", "turns"):
        assert key in rec
    assert rec["expanded"] >= 1 and rec["turns"] == 0


def test_plan_smoothed_is_never_longer(capsys: pytest.CaptureFixture[str],
                                       data_dir: Path) -> None:
    arena = str(data_dir / "movingai" / "arena.map")
    _, out, _ = _run(capsys, "plan", arena, "--start", "2,6", "--goal", "44,40", "--json",
                     "--corners", "strict")
    rec = json.loads(out)
    assert rec["length_m"] <= rec["search_length_m"] + 1e-9
    assert rec["waypoints"][0] == [2.0, 6.0] and rec["waypoints"][-1] == [44.0, 40.0]
    assert rec["method"] == "improved"


def test_plan_human_summary_on_a_ros_map(capsys: pytest.CaptureFixture[str],
                                         data_dir: Path) -> None:
    ros = str(data_dir / "ros-maps" / "aws-small-warehouse" / "map_rotated.yaml")
    status, out, _ = _run(capsys, "plan", ros, "--start", "0.5,-0.5", "--goal", "1,2.5",
                          "--snap", "0.5")
    assert status == 0
    assert "map_rotated.yaml" in out and "nodes expanded" in out and "clearance" in out
    assert "points in metres in the map frame, 0.05 m cells" in out
    assert "(0.53, -0.47) -> (1.03, 2.53)" in out and " m over " in out


def test_plan_on_a_map_with_a_resolution_is_in_metres(capsys: pytest.CaptureFixture[str],
                                                      data_dir: Path) -> None:
    ros = str(data_dir / "ros-maps" / "aws-small-warehouse" / "map_rotated.yaml")
    status, out, _ = _run(capsys, "plan", ros, "--start", "0.5,-0.5", "--goal", "1,2.5",
                          "--json")
    assert status == 0
    rec = json.loads(out)
    # origin (-7, -10.5) m, 0.05 m cells: the cells holding those points, and their centres
    assert rec["units"] == "m" and rec["resolution_m"] == 0.05
    assert rec["start_cell"] == [150, 200] and rec["goal_cell"] == [160, 260]
    assert rec["start"] == pytest.approx([0.525, -0.475])
    assert rec["goal"] == pytest.approx([1.025, 2.525])
    assert rec["waypoints"][0] == pytest.approx(rec["start"])
    assert rec["waypoints"][-1] == pytest.approx(rec["goal"])
    assert rec["cells"][0] == [150, 200]
    status, _, err = _run(capsys, "plan", ros, "--start", "0.5", "--goal", "1,2.5")
    assert status == 1 and err.count("\n") == 1 and "two numbers (metres)" in err


def test_plan_on_a_movingai_map_is_in_cells(capsys: pytest.CaptureFixture[str],
                                            data_dir: Path) -> None:
    arena = str(data_dir / "movingai" / "arena.map")
    _, out, _ = _run(capsys, "plan", arena, "--start", "2,6", "--goal", "44,40", "--json")
    rec = json.loads(out)
    assert rec["units"] == "cells" and rec["start"] == [2.0, 6.0] == rec["waypoints"][0]
    _, out, _ = _run(capsys, "plan", arena, "--start", "2,6", "--goal", "44,40")
    assert "points in cells (column, row), a MovingAI map" in out and " cells over " in out
    status, _, err = _run(capsys, "plan", arena, "--start", "2.5,6", "--goal", "44,40")
    assert status == 1 and "two integers" in err


def test_plan_errors_exit_1_with_one_line(capsys: pytest.CaptureFixture[str],
                                          data_dir: Path, tmp_path: Path) -> None:
    arena = str(data_dir / "movingai" / "arena.map")
    status, out, err = _run(capsys, "plan", arena, "--start", "0,0", "--goal", "19,29")
    assert status == 1 and out == ""
    assert err.count("\n") == 1 and "on an obstacle" in err
    status, _, err = _run(capsys, "plan", str(tmp_path / "none.map"), "--start", "0,0",
                          "--goal", "1,1")
    assert status == 1 and "no such file" in err and err.count("\n") == 1
    status, _, err = _run(capsys, "plan", arena, "--start", "zero", "--goal", "1,1")
    assert status == 1 and "X,Y" in err


def test_plan_no_path_prints_found_false(capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path) -> None:
    walled = tmp_path / "walled.yaml"
    walled.write_text("resolution: 1\nrows: |\n  .#.\n  .#.\n")
    status, out, err = _run(capsys, "plan", str(walled), "--start", "0,0", "--goal", "2,1",
                            "--json")
    assert status == 1
    assert json.loads(out)["found"] is False
    assert err.count("\n") == 1 and "no path" in err


def test_scen_json_matches_every_row(capsys: pytest.CaptureFixture[str],
                                     data_dir: Path) -> None:
    scen = str(data_dir / "movingai" / "rmtst01.map.scen")
    status, out, _ = _run(capsys, "scen", scen, "--method", "astar", "--json")
    assert status == 0
    rec = json.loads(out)
    assert rec["rows"] == 470 and rec["matched"] == 470 and rec["no_path_rows"] == 2
    assert rec["mean_ratio"] == pytest.approx(1.0, abs=1e-5)
    assert rec["max_ratio"] == pytest.approx(1.0, abs=1e-5)
    assert rec["total_time_s"] > 0 and rec["expanded_total"] > 0


def test_scen_improved_reports_its_bound(capsys: pytest.CaptureFixture[str],
                                         data_dir: Path) -> None:
    scen = str(data_dir / "movingai" / "arena.map.scen")
    status, out, _ = _run(capsys, "scen", scen, "--json", "--rows", "--weight-cap", "2")
    rec = json.loads(out)
    assert status == 0 and rec["rows"] == 130 and rec["within_bound"] == 130
    assert 1.0 <= rec["mean_ratio"] <= rec["max_ratio"] <= 2.0 + 1e-9
    assert len(rec["records"]) == 130 and rec["records"][0]["line"] == 2


def test_scen_bad_file_exits_1(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.scen"
    bad.write_text("version 1\n0\tnone.map\t4\t4\t0\t0\t1\t1\t1.41421\n")
    status, _, err = _run(capsys, "scen", str(bad))
    assert status == 1 and "none.map" in err and "no such file" in err


def test_bench_planner_runs_on_small_inputs(capsys: pytest.CaptureFixture[str],
                                            data_dir: Path, tmp_path: Path) -> None:
    figures = tmp_path / "bench.json"
    small = tmp_path / "scens"
    small.mkdir()
    for name in ("arena.map", "arena.map.scen"):
        shutil.copy(data_dir / "movingai" / name, small / name)
    status, out, _ = _run(
        capsys, "bench", "planner", "--sections", "movingai,warehouse,improved",
        "--scen", str(data_dir / "movingai" / "arena.map.scen"), "--peer-every", "26",
        "--ros-map", str(data_dir / "ros-maps" / "aws-small-warehouse" / "map_rotated.yaml"),
        "--pairs", "2", "--peers", "networkx", "--scen-dir", str(small),
        "--weights", "1.5", "--json", str(figures))
    assert status == 0
    assert "networkx.astar_path" in out and "goal >=" in out
    rec = json.loads(figures.read_text())
    assert rec["movingai"]["all_rows"]["matched"] == 130
    peers = rec["movingai"]["peers"]
    assert peers["networkx.astar_path"]["optimal"] == peers["agvfleet A*"]["optimal"] == 5
    assert rec["warehouse"]["equal_to_networkx"] == 2
    assert rec["improved"]["bound_ok"] is True
    assert math.isfinite(rec["improved"]["pooled"]["Q-weight W=1.5"]["expansions"])


def test_bench_rejects_unknown_names(capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = _run(capsys, "bench", "nothing")
    assert status == 1 and err.count("\n") == 1 and "invalid choice: 'nothing'" in err
    status, _, err = _run(capsys, "bench", "planner", "--sections", "nope")
    assert status == 1 and "unknown section" in err


@pytest.mark.skipif(shutil.which("agvfleet") is None and not
                    (Path(sys.executable).parent / "agvfleet").exists(),
                    reason="the agvfleet console script is not installed")
def test_console_script(data_dir: Path) -> None:
    exe = shutil.which("agvfleet") or str(Path(sys.executable).parent / "agvfleet")
    arena = str(data_dir / "movingai" / "arena.map")
    done = subprocess.run([exe, "plan", arena, "--start", "19,26", "--goal", "0,0"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.startswith("agvfleet plan: ") and "on an obstacle" in done.stderr
