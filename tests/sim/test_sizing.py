"""The fleet-size search (:mod:`sim.sizing`) on synthetic verdicts: few sizes tried, the
smallest that carries found, a failing seed ends its size, a search run again resumes.

The synthetic shifts are plain records in which each AGV does 100 of the 700 jobs released
and the plan is carried from ``_NEEDED`` AGVs on (on every seed but where a test says
otherwise): the monotonicity the search assumes. They run in a real process pool."""

from __future__ import annotations

import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from sim.campaign import Bar, ShiftRecord, ShiftSpec, shift_path
from sim.sizing import SizeSearch, SizingPlan, find_fleet_size

_NEEDED = 7          # the synthetic plan needs 7 AGVs
_WEAK_SEED = 3       # ... and on seed 3 needs 10 (see _shift_with_a_weak_seed)


def _record(spec: ShiftSpec, needed: int) -> ShiftRecord:
    released = 700
    carries = spec.agvs >= needed
    done = released - 5 if carries else released * spec.agvs // needed
    kpis: dict[str, object] = {
        "agvs": spec.agvs, "seed": spec.seed, "jobs_released": released,
        "jobs_completed": done, "backlog": released - done, "accounted": True,
        "collisions": 0, "stuck_events": 0, "deadlocks_resolved": 0, "yields": 0,
        "extra": {}, "min_agv_separation_m": 1.0, "min_person_separation_m": 1.0,
        "completed_per_hour": done / spec.hours,
        "lead_time_mean_s": 200.0, "lead_time_p95_s": 400.0 if carries else 2500.0,
        "utilisation": min(1.0, 6.0 / spec.agvs), "sim_seconds": spec.hours * 3600.0}
    return {"spec": spec.key(), "kpis": kpis, "events": [], "contacts": []}


def _threshold_shift(spec: ShiftSpec) -> ShiftRecord:
    return _record(spec, _NEEDED)


def _shift_with_a_weak_seed(spec: ShiftSpec) -> ShiftRecord:
    return _record(spec, 10 if spec.seed == _WEAK_SEED else _NEEDED)


def _search(needed: int | None, largest: int,
            shortfall: float | None) -> SizeSearch:
    """The search over 1..largest against a plan that ``needed`` AGVs carry (None: no size
    does), told of a failing size's shortfall as ``needed / size`` times ``shortfall`` (None:
    not told)."""
    search = SizeSearch(1, largest)
    steps = 0
    while (size := search.next_size()) is not None:
        assert size not in search.tried, "a size is judged once"
        assert 1 <= size <= largest
        carries = needed is not None and size >= needed
        told = None if carries or shortfall is None else (needed or 2 * largest) / size * shortfall
        search.record(size, carries, told)
        steps += 1
        assert steps <= 2 * largest, "the search ends"
    return search


@pytest.mark.parametrize("shortfall", [None, 0.5, 0.8, 1.0, 1.3, 3.0])
@pytest.mark.parametrize("largest", [1, 2, 7, 50, 64])
def test_the_search_finds_the_smallest_size_that_carries_with_few_sizes_tried(
        largest: int, shortfall: float | None) -> None:
    for needed in [*range(1, largest + 1), None]:      # None: no size carries the plan
        search = _search(needed, largest, shortfall)
        assert search.answer == needed
        # doubling and bisecting: about 2 log2(answer) sizes; estimates that are off by a
        # factor cost at most two more
        bound = 2 * math.ceil(math.log2(max(needed or largest, 2))) + 1
        assert len(search.tried) <= bound + (0 if shortfall is None else 2), search.tried
        if needed is not None and needed > 1:
            assert search.tried[needed - 1] is False, "one AGV fewer was tried and failed"
            assert search.tried[needed] is True
        if needed is None:
            assert search.tried[largest] is False


def test_a_right_estimate_from_a_failing_size_ends_the_search_in_three_sizes() -> None:
    for needed in range(3, 51):
        assert list(_search(needed, 50, 1.0).tried) == [1, needed, needed - 1]
    # a shortfall that says "one more" twice in a row is not believed the second time
    search = SizeSearch(1, 50)
    search.record(1, False, 4.0)
    assert search.next_size() == 4
    search.record(4, False, 1.2)            # 4.8: five AGVs
    assert search.next_size() == 5
    search.record(5, False, 1.1)            # 5.5: six AGVs, one more again: doubled
    assert search.next_size() == 10


def test_a_search_over_a_narrower_range_starts_at_its_smallest_size() -> None:
    search = SizeSearch(5, 20)
    assert search.next_size() == 5
    search.record(5, False)
    assert search.next_size() == 10
    search.record(10, True)
    search.record(search.next_size() or 0, True)     # 7
    assert search.tried == {5: False, 10: True, 7: True}
    search.record(search.next_size() or 0, False)    # 6
    assert search.next_size() is None and search.answer == 7
    carried_at_once = SizeSearch(5, 20)
    carried_at_once.record(5, True)
    assert carried_at_once.next_size() is None and carried_at_once.answer == 5


def test_the_search_refuses_a_range_or_a_verdict_it_cannot_use() -> None:
    with pytest.raises(ValueError, match="1 <= smallest <= largest"):
        SizeSearch(0, 4)
    with pytest.raises(ValueError, match="1 <= smallest <= largest"):
        SizeSearch(5, 4)
    search = SizeSearch(1, 8)
    search.record(1, False)
    with pytest.raises(ValueError, match="outside the open range"):
        search.record(1, True)      # already known to fail


def _plan(largest: int = 20) -> SizingPlan:
    return SizingPlan("printing-factory", seeds=(1, 2, 3), hours=1.0, largest=largest,
                      bar=Bar())


def test_find_fleet_size_runs_every_seed_of_a_size_that_carries_and_resumes(
        tmp_path: Path) -> None:
    notes: list[tuple[int, int, bool, bool]] = []
    with ProcessPoolExecutor(max_workers=2) as pool:
        first = find_fleet_size(_plan(), tmp_path, pool, slots=2, shift=_threshold_shift,
                                note=lambda s, r, loaded, ok: notes.append(
                                    (s.agvs, s.seed, loaded, ok)))
    assert first.answer == _NEEDED
    # one AGV does a seventh of the jobs: the estimate is 7, and 6 is checked
    assert first.tried == {1: False, 7: True, 6: False}
    # a failing size stops at its first seed once it fails (two run at once here); a
    # carrying one runs them all
    assert {n: s.seeds for n, s in first.summaries.items()} == {
        1: (1, 2), 6: (1, 2), 7: (1, 2, 3)}
    assert first.shifts_run == 7 and first.shifts_loaded == 0
    assert not any(loaded for *_, loaded, _ in notes)
    assert first.summaries[7].meets_bar and not first.summaries[6].meets_bar
    assert len(list(tmp_path.glob("*.json"))) == 7

    # run again: every shift comes from the folder, the same path to the same answer
    notes.clear()
    with ProcessPoolExecutor(max_workers=1) as pool:
        again = find_fleet_size(_plan(), tmp_path, pool, slots=1, shift=_threshold_shift,
                                note=lambda s, r, loaded, ok: notes.append(
                                    (s.agvs, s.seed, loaded, ok)))
    assert again.answer == _NEEDED and again.tried == first.tried
    assert again.shifts_run == 0
    # loaded, a failing size needs only its failing seed
    assert again.shifts_loaded == 1 + 3 + 1
    assert all(loaded for *_, loaded, _ in notes)

    # a record cut short by a crash is run again, and only that one
    cut = shift_path(tmp_path, _plan().spec(7, 2))
    cut.write_text('{"spec": {"site"', encoding="utf-8")
    with ProcessPoolExecutor(max_workers=1) as pool:
        third = find_fleet_size(_plan(), tmp_path, pool, slots=1, shift=_threshold_shift)
    assert third.answer == _NEEDED and third.shifts_run == 1
    assert json.loads(cut.read_text(encoding="utf-8"))["kpis"]["agvs"] == 7


def test_one_failing_seed_fails_its_size_and_its_later_seeds_are_not_run(
        tmp_path: Path) -> None:
    with ProcessPoolExecutor(max_workers=1) as pool:
        result = find_fleet_size(_plan(), tmp_path, pool, slots=1,
                                 shift=_shift_with_a_weak_seed)
    assert result.answer == 10
    # 7 and 8 fail on seed 3 only, their shortfall says one more each time: the second
    # time the search doubles instead, then bisects
    assert result.tried == {1: False, 7: False, 8: False, 16: True, 12: True, 10: True,
                            9: False}
    assert result.summaries[9].seeds == (1, 2, 3)          # failed on its last seed
    assert result.summaries[1].seeds == (1,)               # failed on its first
    assert not shift_path(tmp_path, _plan().spec(1, 2)).exists()


def test_nothing_carries_the_plan_up_to_the_largest_size(tmp_path: Path) -> None:
    with ProcessPoolExecutor(max_workers=1) as pool:
        result = find_fleet_size(_plan(largest=5), tmp_path, pool, slots=1,
                                 shift=_threshold_shift)
    # one AGV's shortfall says seven: the range ends at five
    assert result.answer is None and result.tried == {1: False, 5: False}


def test_a_folder_with_another_searchs_shift_is_refused_and_left_alone(tmp_path: Path) -> None:
    other = SizingPlan("printing-factory", seeds=(1,), hours=2.0, largest=20, bar=Bar())
    path = shift_path(tmp_path, other.spec(1, 1))
    path.write_text(json.dumps(_threshold_shift(other.spec(1, 1))), encoding="utf-8")
    before = path.read_bytes()
    with ProcessPoolExecutor(max_workers=1) as pool, \
            pytest.raises(ValueError, match="another campaign's shift"):
        find_fleet_size(_plan(), tmp_path, pool, slots=1, shift=_threshold_shift)
    assert path.read_bytes() == before


def test_find_fleet_size_needs_a_slot() -> None:
    with ProcessPoolExecutor(max_workers=1) as pool, \
            pytest.raises(ValueError, match="slots must be at least 1"):
        find_fleet_size(_plan(), Path("unused"), pool, slots=0, shift=_threshold_shift)
