"""``agvfleet bench sim``: one timed run per fleet size, its parts adding up to its wall time."""

from __future__ import annotations

import io

import pytest

from agvfleet.bench.sim import PARTS, SimCase, busy_demand, format_row, measure, report_goal
from agvfleet.cli import main
from fleet.site import load_site


def test_a_timed_run_splits_its_wall_time_into_the_parts() -> None:
    case = measure(load_site("printing-factory"), agvs=3, minutes=1.0, warmup_minutes=1.0,
                   demand_scale=busy_demand(12), frame_every=10)
    assert case.agvs == 3 and case.demand_scale == 3.0
    assert case.sim_s == pytest.approx(60.0, abs=0.2)  # the minute after the warm-up
    assert case.ticks == 600
    assert set(case.spent_s) == set(PARTS)
    assert all(v >= 0.0 for v in case.spent_s.values())
    assert sum(case.spent_s.values()) == pytest.approx(case.wall_s, rel=1e-6)
    assert case.spent_s["world"] > 0 and case.spent_s["telemetry"] > 0
    assert 0.0 <= case.driving_share <= 1.0 and 0.0 <= case.dwa_share <= 1.0
    assert case.rtf_bare >= case.rtf > 0
    assert "samples" in case.dwa and "rollout steps" in case.dwa
    row = format_row(case)
    assert row.split()[0] == "3"


def test_the_command_prints_the_table_and_the_goal(capsys: pytest.CaptureFixture[str]) -> None:
    status = main(["bench", "sim", "--agvs", "2", "--duration", "12s", "--warmup-duration", "0",
                   "--busy-only"])
    out = capsys.readouterr().out
    assert status == 0
    assert "RTF" in out and "fusion" in out and "DWA per AGV step" in out
    assert "goal >= 60x real time at 20 AGVs: not measured" in out


def _case(agvs: int, demand: float, rtf: float, bare: float) -> SimCase:
    """A run of 600 simulated s at ``rtf`` (``bare`` without its telemetry frames)."""
    spent = dict.fromkeys(PARTS, 0.0)
    spent["telemetry"] = 600.0 / rtf - 600.0 / bare
    return SimCase(agvs=agvs, demand_scale=demand, sim_s=600.0, wall_s=600.0 / rtf,
                   spent_s=spent, ticks=6000, driving_share=0.5, dwa_share=0.5,
                   jobs_completed=1, collisions=0, stuck_events=0)


def test_the_goal_is_judged_at_the_sites_demand_with_telemetry_busy_demand_beside_it() -> None:
    out = io.StringIO()
    assert report_goal([_case(20, 1.0, 61.0, 70.0), _case(20, 5.0, 30.0, 35.0)], out)
    text = out.getvalue()
    assert "the site's demand" in text and "met (61.0x, 70.0x without frames" in text
    assert "stress, not the goal: busy demand (5x the plan) 30.0x" in text
    out = io.StringIO()
    # 65x without frames is not enough: the frames are part of the shift
    assert not report_goal([_case(20, 1.0, 59.0, 65.0), _case(10, 1.0, 90.0, 99.0)], out)
    assert "MISSED (59.0x" in out.getvalue()


@pytest.mark.parametrize(("argv", "word"), [(["--agvs", "0"], "--agvs"),
                                            (["--duration", "0"], "argument --duration"),
                                            (["--agvs", "99"], "asked for [99]")])
def test_bad_options_are_refused_with_a_reason(capsys: pytest.CaptureFixture[str],
                                               argv: list[str], word: str) -> None:
    status = main(["bench", "sim", *argv])
    assert status == 1
    assert word in capsys.readouterr().err
