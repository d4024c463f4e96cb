"""``agvfleet campaign`` and :mod:`sim.campaign`: shifts, their records, the bar, resuming."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from agvfleet.cli import main
from agvfleet.devtools.benchmarks_md import load_records, render
from fleet.site import SITES_DIR, SiteError, load_site, site_from_data
from sim.campaign import (
    Bar,
    ShiftSpec,
    backlog_hours,
    load_shift,
    run_shift,
    shift_path,
    summarise,
    verdict,
)
from sim.runner import FleetRunner, RunConfig

SHORT = 0.02   # simulated hours: 72 s, a few jobs assigned


def _kpis_but_wall(k: dict[str, object]) -> dict[str, object]:
    return {key: v for key, v in k.items() if key not in ("wall_seconds", "real_time_factor")}


def test_a_shift_is_the_run_agvfleet_sim_makes_with_its_events_where_they_happened() -> None:
    spec = ShiftSpec("printing-factory", agvs=3, seed=2, hours=SHORT)
    record = run_shift(spec, watch=("assignment",))
    plain = FleetRunner(load_site("printing-factory"),
                        RunConfig(agvs=3, hours=SHORT, seed=2)).run().kpis.as_dict()
    assert _kpis_but_wall(record["kpis"]) == _kpis_but_wall(plain)
    assert record["spec"] == spec.key()
    events = record["events"]
    assert isinstance(events, list) and events, "three AGVs are given jobs in 72 s"
    for ev in events:
        assert ev["kind"] == "assignment" and ev["agv"].startswith("agv")
        assert len(ev["pose"]) == 3 and 0.0 <= ev["t"] <= SHORT * 3600
    assert record["contacts"] == []
    json.dumps(record)   # a record is plain JSON


def test_the_runner_hands_each_ticks_events_to_the_hook_and_still_to_the_frames() -> None:
    seen: list[tuple[float, float]] = []
    framed: list[float] = []
    runner = FleetRunner(load_site("printing-factory"),
                         RunConfig(agvs=3, hours=SHORT, seed=2, frame_every=5))
    runner.run(events=lambda result, evs: seen.extend((result.t, e.t) for e in evs),
               frames=lambda frame: framed.extend(e.t for e in frame.events
                                                  if e.kind == "assignment"))
    assert seen
    # an event comes with the tick it happened in (tick 0's with the first step)
    assert all(ev_t <= t < ev_t + 0.1 + 1e-6 for t, ev_t in seen)
    hooked = sorted(ev_t for t, ev_t in seen)
    assert set(framed) <= set(hooked) and framed


def _record(agvs: int, seed: int, **kpis: object) -> dict[str, object]:
    base: dict[str, object] = {
        "agvs": agvs, "seed": seed, "jobs_released": 10, "jobs_completed": 9, "backlog": 1,
        "accounted": True, "collisions": 0, "stuck_events": 0, "deadlocks_resolved": 1,
        "yields": 5, "extra": {"parking_abandoned": 2}, "min_agv_separation_m": 0.2,
        "min_person_separation_m": None, "completed_per_hour": 90.0,
        "lead_time_mean_s": 100.0, "lead_time_p95_s": 300.0, "utilisation": 0.5,
        "sim_seconds": 360.0}
    base.update(kpis)
    return {"spec": {}, "kpis": base, "events": [], "contacts": []}


def test_a_size_meets_the_bar_only_without_collisions_stuck_agvs_or_lost_jobs() -> None:
    s = summarise([_record(10, 2, yields=9, min_agv_separation_m=0.1,
                           completed_per_hour=110.0),
                   _record(10, 1), _record(20, 1, stuck_events=1),
                   _record(40, 1, collisions=2), _record(5, 1, accounted=False)], Bar())
    assert list(s) == [5, 10, 20, 40]
    ten = s[10]
    assert ten.meets_bar and ten.seeds == (1, 2) and ten.released == 20
    assert ten.completed == 18 and ten.yields == (5, 9) and ten.parking_abandoned == 4
    assert ten.min_agv_gap_m == pytest.approx(0.1) and ten.jobs_per_hour == pytest.approx(100)
    assert ten.min_person_gap_m == float("inf")     # no person met: JSON's null
    assert not s[20].meets_bar and s[20].stuck == 1
    assert not s[40].meets_bar and s[40].collisions == 2
    assert not s[5].meets_bar and not s[5].accounted
    assert [(p.name, p.met) for p in s[40].verdict.parts()] == [
        ("collisions", False), ("stuck", True), ("accounted", True), ("backlog", True),
        ("lead p95", True)]


def test_the_plan_is_not_carried_with_a_backlog_of_hours_of_work_or_slow_jobs() -> None:
    # 76 released and 3 done in 0.15 h: 73 open would take the fleet 3.65 h at its rate
    swamped = _record(1, 1, jobs_released=76, jobs_completed=3, backlog=73,
                      sim_seconds=540.0, lead_time_p95_s=412.0)
    assert backlog_hours(swamped["kpis"]) == pytest.approx(3.65)     # type: ignore[arg-type]
    judged = summarise([swamped], Bar())[1]
    assert not judged.meets_bar
    assert {p.name for p in judged.verdict.parts() if not p.met} == {"backlog"}
    assert "3.65 h of work (under 1 h)" in judged.verdict.parts()[3].found

    nothing_done = _record(1, 1, jobs_completed=0, backlog=10, lead_time_p95_s=None)
    assert backlog_hours(nothing_done["kpis"]) == float("inf")       # type: ignore[arg-type]
    parts = verdict([nothing_done["kpis"]], Bar()).parts()           # type: ignore[list-item]
    assert [p.found for p in parts[3:]] == ["endless, no job done (under 1 h)",
                                            "none, no job done (under 1800 s)"]
    assert backlog_hours(_record(1, 1, backlog=0)["kpis"]) == 0.0    # type: ignore[arg-type]

    # the site's bounds: a stricter lead time, a looser backlog
    two_seeds = [_record(4, 1, lead_time_p95_s=250.0), _record(4, 2, lead_time_p95_s=700.0,
                                                               backlog=8, sim_seconds=3600.0)]
    assert summarise(two_seeds, Bar())[4].meets_bar
    strict = summarise(two_seeds, Bar(backlog_h=2.0, lead_time_p95_s=600.0))[4]
    assert not strict.meets_bar and strict.verdict.lead_time_p95_s == 700.0   # the worst seed
    assert strict.verdict.backlog_h == pytest.approx(8 / 9)
    assert strict.verdict.margin == pytest.approx(
        {"backlog": 1 - (8 / 9) / 2, "lead p95": 1 - 700 / 600})
    assert not summarise(two_seeds, Bar(backlog_h=0.5))[4].meets_bar


def test_a_site_file_may_set_the_plans_bounds_and_a_bad_one_is_refused() -> None:
    assert Bar.of_site(load_site("printing-factory")) == Bar(backlog_h=1.0,
                                                              lead_time_p95_s=1800.0)
    data = yaml.safe_load((SITES_DIR / "printing-factory.yaml").read_text(encoding="utf-8"))
    data["carries_plan"] = {"lead_time_p95_s": 900}
    site = site_from_data(data, base_dir=SITES_DIR)
    assert Bar.of_site(site) == Bar(backlog_h=1.0, lead_time_p95_s=900.0)
    del data["carries_plan"]
    assert Bar.of_site(site_from_data(data, base_dir=SITES_DIR)) == Bar()
    data["carries_plan"] = {"backlog_h": -1}
    with pytest.raises(SiteError, match=r"carries_plan\.backlog_h"):
        site_from_data(data, base_dir=SITES_DIR)


def _campaign(capsys: pytest.CaptureFixture[str], out: Path,
              *extra: str) -> tuple[int, str, str]:
    status = main(["campaign", "--sizes", "2", "--seeds", "1-2", "--duration", "36s",
                   "--workers", "1", "--out", str(out), *extra])
    stdout, stderr = capsys.readouterr()
    return status, stdout, stderr


def _carried(path: Path) -> None:
    """Make a stored shift one that carried its plan (every job done, quickly)."""
    record = json.loads(path.read_text(encoding="utf-8"))
    k = record["kpis"]
    k["jobs_completed"], k["backlog"], k["backlog_by_state"] = k["jobs_released"], 0, {}
    k["lead_time_p95_s"] = 120.0
    path.write_text(json.dumps(record), encoding="utf-8")


def test_a_campaign_keeps_each_shift_and_run_again_runs_only_what_it_lacks(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    status, first, err = _campaign(capsys, tmp_path, "--check")
    # 36 s of site time: no job is done yet, the plan is not carried
    assert status == 3, err
    assert "2 to run" in err
    files = sorted(p.name for p in tmp_path.glob("*.json"))
    assert files == ["printing-factory_coord_a2_s1.json", "printing-factory_coord_a2_s2.json"]
    table = [line for line in first.splitlines() if line.startswith("   2 ")]
    assert len(table) == 1 and table[0].endswith("MISSED")
    verdict_line = next(line for line in first.splitlines() if "2 AGVs: " in line)
    assert "bar MISSED" in verdict_line and "collisions 0 (none allowed) ok" in verdict_line
    assert "lead p95 none, no job done (under 1800 s) MISSED" in verdict_line

    # a record cut short by a crash is run again; the whole one is not
    spec = ShiftSpec("printing-factory", agvs=2, seed=2, hours=0.01)
    shift_path(tmp_path, spec).write_text('{"spec": {"site"', encoding="utf-8")
    kept = shift_path(tmp_path, ShiftSpec("printing-factory", agvs=2, seed=1, hours=0.01))
    before = kept.stat().st_mtime_ns
    status, again, err = _campaign(capsys, tmp_path)
    assert status == 0 and "(1 already in" in err and "1 to run" in err
    assert kept.stat().st_mtime_ns == before
    assert again == first                  # the same shifts, bit for bit, the same table
    assert load_shift(shift_path(tmp_path, spec), spec) is not None

    # stored shifts that carried the plan: the size meets the bar, part by part
    _carried(kept)
    _carried(shift_path(tmp_path, spec))
    status, met, err = _campaign(capsys, tmp_path, "--check")
    assert status == 0 and "0 to run" in err, met
    assert "2 AGVs: carries the plan: " in met and "MISSED" not in met
    assert "backlog 0.00 h of work (under 1 h) ok; lead p95 120 s (under 1800 s) ok" in met

    # a stored shift with a stuck AGV: the size misses the bar, and --check says so
    record = json.loads(kept.read_text(encoding="utf-8"))
    record["kpis"]["stuck_events"] = 1
    record["events"] = [{"t": 30.0, "kind": "stuck", "agv": "agv01", "job": "j1",
                         "text": "agv01 made no progress for 121 s on j1",
                         "pose": [1.0, 2.0, 0.0], "planner": "DWA towards path node 1"}]
    kept.write_text(json.dumps(record), encoding="utf-8")
    status, missed, err = _campaign(capsys, tmp_path, "--check")
    assert status == 3 and "0 to run" in err
    assert "MISSED" in missed and "agv01 made no progress for 121 s" in missed
    assert "stuck 1 (none allowed) MISSED" in missed
    assert "[1.0, 2.0, 0.0]" in missed


def test_a_campaign_record_holds_the_table_and_renders_in_the_benchmarks_page(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    record_path = tmp_path / "docs" / "campaign.json"
    status, table, err = _campaign(capsys, tmp_path / "shifts", "--json", "--record",
                                   str(record_path))
    assert status == 0, err
    record = json.loads(record_path.read_text(encoding="utf-8"))
    # the command as typed, less the record's own file and the --json flag
    assert record["command"] == ("agvfleet campaign --sizes 2 --seeds 1-2 --duration 36s "
                                 f"--workers 1 --out {tmp_path / 'shifts'}")
    assert record["benchmark"] == "campaign" and record["site"] == "printing-factory"
    assert record["hours"] == pytest.approx(0.01) and record["workers"] == 1
    (size,) = record["sizes"]
    assert size["agvs"] == 2 and size["seeds"] == [1, 2] and size["meets_bar"] is False
    row = next(line for line in table.splitlines() if line.startswith("   2 "))
    assert row.split()[2:4] == [str(size["released"]), str(size["completed"])]
    assert size["wall_s_per_shift"] > 0
    page = render(load_records(record_path.parent))
    assert "## campaign" in page and record["command"] in page
    assert (f"| 2 | 2 | {size['released']} | {size['completed']} | "
            f"{size['jobs_per_hour']:.1f} |") in page
    assert "seeds 1, 2, coordination on, demand x1" in page


def test_a_shift_of_another_campaign_in_the_folder_is_neither_taken_nor_overwritten(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    status, _, _ = _campaign(capsys, tmp_path)
    assert status == 0
    kept = shift_path(tmp_path, ShiftSpec("printing-factory", agvs=2, seed=1, hours=0.01))
    before = kept.read_bytes()
    status = main(["campaign", "--sizes", "2", "--seeds", "1", "--duration", "18s",
                   "--workers", "1", "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert status == 1 and "another campaign's shift" in err and "Traceback" not in err
    assert kept.read_bytes() == before


@pytest.mark.parametrize(("args", "message"), [
    (["--seeds", "5-1"], "runs backwards"),
    (["--seeds", "1,x"], "'x' is not a seed"),
    (["--sizes", "0"], "at least 1"),
    (["--sizes", "2,999"], "too many"),
    (["--sizes", "two"], "not a comma-separated list"),
    (["--duration", "0"], "argument --duration: duration '0' must be a positive time"),
    (["--hours", "8"], "--hours is gone: write --duration"),
    (["--workers", "0"], "--workers must be at least 1"),
    (["--cluster", "localhost"], "is not a scheduler address"),
    (["--demand-scale", "-2"], "--demand-scale must be a positive number"),
    (["no-such-site"], "no-such-site"),
])
def test_a_campaign_refuses_bad_input_in_one_line_before_running_anything(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str],
        message: str) -> None:
    status = main(["campaign", "--out", str(tmp_path), *args])
    _, err = capsys.readouterr()
    assert status == 1
    assert message in err and "Traceback" not in err
    assert not list(tmp_path.glob("*.json"))
