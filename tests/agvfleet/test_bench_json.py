"""``--json FILE`` of the benchmarks and the generator of docs/benchmarks.md."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from agvfleet.bench import load
from agvfleet.bench.jsonout import command_line, typed_command
from agvfleet.cli import main
from agvfleet.devtools import benchmarks_md
from agvfleet.devtools.benchmarks_md import load_records, render

_MACHINE = {"cpu": "Test CPU 3000", "cores": 2, "python": "3.11.9", "numpy": "2.1.0",
            "numba": "0.60.0", "system": "Linux 6.1"}


def test_bench_dwa_writes_what_it_prints(capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path) -> None:
    path = tmp_path / "out" / "dwa.json"
    status = main(["bench", "dwa", "--states", "2", "--repeats", "2", "--loop-repeats", "1",
                   "--json", str(path)])
    out = capsys.readouterr().out
    assert status == 0
    rec = json.loads(path.read_text())
    assert rec["benchmark"] == "dwa"
    # the options that differ from the defaults, --json left out
    assert rec["command"] == "agvfleet bench dwa --states 2 --repeats 2 --loop-repeats 1"
    assert set(_MACHINE) <= set(rec["machine"]) and rec["machine"]["cores"] >= 1
    assert [c["name"] for c in rec["cases"]] == ["0 moving obstacles", "10 moving obstacles"]
    for case in rec["cases"]:
        assert case["states"] == 2 and case["speedup"] > 0
        assert f"{case['compiled_us']:.1f}" in out   # the printed figure
    assert isinstance(rec["goals"]["speedup_met"], bool)
    assert isinstance(rec["goals"]["step_met"], bool)


def test_a_record_repeats_the_command_as_typed_or_only_the_options_changed() -> None:
    assert typed_command(["bench", "observers", "--duration", "15m", "--json=o.json"]) == \
        "agvfleet bench observers --duration 15m"
    assert typed_command(["campaign", "--record", "c.json", "--json", "--out", "my dir/"],
                         without="--record", flags=("--json",)) == \
        "agvfleet campaign --out 'my dir/'"
    # without the words typed: a string default counts as the value it parses to
    parser = argparse.ArgumentParser()
    load("observers").add_arguments(parser)
    assert command_line("observers", parser.parse_args([])) == "agvfleet bench observers"
    assert command_line("observers", parser.parse_args(["--duration", "10m"])) == \
        "agvfleet bench observers --duration 600"


def _write(folder: Path, name: str, record: dict[str, object]) -> None:
    folder.mkdir(exist_ok=True)
    (folder / f"{name}.json").write_text(json.dumps(
        {"benchmark": name, "command": f"agvfleet bench {name} --fast", "machine": _MACHINE,
         **record}))


def _dwa_record() -> dict[str, object]:
    return {"mode": "improved", "samples": 75, "rollout_steps": 30, "rollout_dt_s": 0.1,
            "cases": [{"name": "0 moving obstacles", "compiled_us": 41.25, "loop_us": 14000.0,
                       "speedup": 339.4, "same_command": 40, "states": 40}],
            "goals": {"speedup": 100.0, "speedup_met": True, "step_us": 100.0,
                      "step_met": False}}


def _fleet_record() -> dict[str, object]:
    run = {"site": "printing-factory", "agvs": 5, "coordination": True, "hours": 0.25,
           "seed": 1, "demand": 4.0, "completed_per_hour": 116.0, "lead_time_mean_s": 308.2,
           "lead_time_p95_s": 610.0, "utilisation": 0.94, "deadlocks_unresolved": 0,
           "yields": 12, "collisions": 0, "backlog": 3, "real_time_factor": 55.5}
    return {"runs": [run, {**run, "coordination": False, "completed_per_hour": 112.0}]}


def test_the_document_has_a_table_per_benchmark_and_the_machine_once(tmp_path: Path) -> None:
    folder = tmp_path / "benchmarks"
    _write(folder, "fleet", _fleet_record())
    _write(folder, "dwa", _dwa_record())
    records = load_records(folder)
    assert [r["benchmark"] for r in records] == ["dwa", "fleet"]   # registry order
    text = render(records, note="Measured on a quiet machine.")
    assert text.count("Test CPU 3000") == 1
    assert "Measured on a quiet machine." in text
    assert "## dwa" in text and "## fleet" in text
    assert text.index("## dwa") < text.index("## fleet")
    assert "agvfleet bench dwa --fast" in text and "agvfleet bench fleet --fast" in text
    assert "| 0 moving obstacles | 41.2 | 14000 | 339x | 40/40 |" in text
    assert "loop: met; goal <= 100 us per step with 10 moving obstacles: missed" in text
    assert "| printing-factory | x4 | 5 | coordinated | 116.0 |" in text
    assert "| printing-factory | x4 | 5 | reactive | 112.0 |" in text


def test_the_observers_table_counts_equal_runs_and_the_wall_ratios(tmp_path: Path) -> None:
    def variant(same: int, wall: float, ratio: float) -> dict[str, float]:
        return {"same": same, "wall_median_s": wall, "wall_ratio_median": ratio,
                "wall_ratio_min": ratio - 0.05, "wall_ratio_max": ratio + 0.1}
    folder = tmp_path / "benchmarks"
    rounds = [{"alone": {"wall_s": 50.0, "messages": None, "same_as_alone": True},
               "slow": {"wall_s": 52.0, "messages": m, "same_as_alone": True},
               "hung": {"wall_s": 49.0, "messages": 1, "same_as_alone": True}}
              for m in (2400, 2610)]
    _write(folder, "observers", {
        "rounds": rounds, "jobs_completed": 5, "trajectory_digest": "ab" * 32,
        "summary": {"alone": variant(2, 50.0, 1.0), "slow": variant(2, 52.0, 1.04),
                    "hung": variant(1, 49.0, 0.98)},
        "goals": {"same": False, "wall": True}})
    text = render(load_records(folder))
    assert "| slow | 2/2 | 52.0 | 1.04 (0.99-1.14) | 2400-2610 |" in text
    assert "| hung | 1/2 | 49.0 | 0.98 (0.93-1.08) | 1-1 |" in text
    assert "| alone | 2/2 | 50.0 | - | - |" in text
    assert "digest and KPIs of the run alone: missed" in text


def test_the_command_writes_the_file_and_refuses_what_is_no_record(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[
                                                                      str]) -> None:
    folder = tmp_path / "benchmarks"
    _write(folder, "dwa", _dwa_record())
    out = tmp_path / "benchmarks.md"
    assert benchmarks_md.main([str(folder), "--out", str(out)]) == 0
    assert out.read_text().startswith("# Benchmarks\n")
    (folder / "notes.json").write_text(json.dumps({"what": "not a record"}))
    assert benchmarks_md.main([str(folder), "--out", str(out)]) == 1
    assert "notes.json: not a benchmark record" in capsys.readouterr().err
    assert benchmarks_md.main([str(tmp_path / "empty")]) == 1
