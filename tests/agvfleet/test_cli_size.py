"""``agvfleet size``: one real short search on the bundled site, run again from its folder,
and bad input refused in one line before anything runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agvfleet.cli import main

# ten minutes of site time at twice the plan's demand: one AGV falls behind (its backlog
# is over an hour of its work), two keep up (the search: 1 fails, 2 carries)
_SEARCH = ["size", "printing-factory", "--seeds", "1", "--duration", "10m",
           "--demand-scale", "2", "--sizes", "1-2", "--workers", "1"]


@pytest.mark.timeout(600)
def test_a_short_search_on_the_bundled_site_finds_a_size_and_resumes(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    status = main([*_SEARCH, "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert status == 0, err
    assert "1 AGVs seed 1: misses the bar" in err and "2 AGVs seed 1: carries the plan" in err
    assert "answer: 2 AGVs carry the plan on every seed (1)" in out
    assert "margin: backlog " in out and "to spare" in out
    lines = out.splitlines()
    assert "the shifts around the answer:" in lines
    around = lines[lines.index("the shifts around the answer:") + 1:]
    assert around[0].startswith("  1 AGVs seed 1: ") and "MISSED backlog" in around[0]
    assert around[1].startswith("  2 AGVs seed 1: ") and around[1].endswith("carries the plan")
    head = next(i for i, line in enumerate(lines) if line.startswith("AGVs shifts"))
    rows = lines[head + 1:lines.index("verdict per fleet size (every part on every seed):")]
    table = {line.split()[0]: line for line in rows}
    assert set(table) == {"1", "2"} and "MISSED: backlog" in table["1"]
    png = tmp_path / "fleet-size.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    records = sorted(p.name for p in tmp_path.glob("*.json"))
    assert records == ["printing-factory_coord_a1_s1.json", "printing-factory_coord_a2_s1.json"]
    kept = [json.loads((tmp_path / name).read_text(encoding="utf-8")) for name in records]
    assert [r["spec"]["demand_scale"] for r in kept] == [2.0, 2.0]

    # run again: nothing to run, the same answer and table
    png.unlink()
    status = main([*_SEARCH, "--out", str(tmp_path)])
    again, err = capsys.readouterr()
    assert status == 0
    assert "(from the folder)" in err and "0 run now, 2 from the folder" in again
    assert again.replace("0 run now, 2 from", "") == out.replace("2 run now, 0 from", "")
    assert png.is_file()


@pytest.mark.parametrize(("args", "message"), [
    (["--seeds", "5-1"], "runs backwards"),
    (["--seeds", "x"], "'x' is not a seed"),
    (["--sizes", "0-3"], "must run from at least 1 upwards"),
    (["--sizes", "4-2"], "must run from at least 1 upwards"),
    (["--sizes", "2-999"], "too many"),
    (["--sizes", "a-b"], "is not a range of fleet sizes"),
    (["--workers", "0"], "--workers must be at least 1"),
    (["--cluster", "127.0.0.1:8786"], "is not a scheduler address"),
    (["--demand-scale", "0"], "--demand-scale must be a positive number"),
    (["--png", "/nonexistent/dir/f.png"], "--png: folder /nonexistent/dir does not exist"),
])
def test_a_search_refuses_bad_input_in_one_line_before_running_anything(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str],
        message: str) -> None:
    status = main(["size", "--out", str(tmp_path), *args])
    _, err = capsys.readouterr()
    assert status == 1
    assert message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_a_search_of_a_site_that_is_not_there_names_it_and_runs_nothing(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    status = main(["size", "no-such-site", "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert status == 1 and "no-such-site" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("duration", ["0", "ten minutes", "5 min"])
def test_a_bad_duration_is_a_one_line_usage_error(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, duration: str) -> None:
    status = main(["size", "--out", str(tmp_path), "--duration", duration])
    _, err = capsys.readouterr()
    assert status == 1 and len(err.strip().splitlines()) == 1
    assert "argument --duration: duration" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
