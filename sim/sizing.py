"""The smallest fleet that carries a site's production plan, found with few shifts.

The search assumes that the bar is monotone in the fleet size: if ``n`` AGVs carry the plan
on every seed, so do ``n + 1``. (More AGVs can add congestion, so this is an assumption, not
a law; the search checks only the sizes it needs, and the answer always comes with the size
one below it tried and failing, unless the answer is the smallest size allowed.) Under it,
:class:`SizeSearch` goes up from the smallest size until a size carries the plan, then
bisects between the largest size that failed and the smallest that carried. Going up, a
size that failed having done some jobs says how many AGVs the demand needs at its rate per
AGV (its size times the jobs released over the jobs done): the next size is that estimate
(at least one more; never two single steps in a row, so that a fleet that fails for another
reason than throughput is still passed over quickly), else the double. An estimate that
carries the plan is checked first with one AGV fewer. When the estimates are right that is
three sizes or so; without them (no job done) doubling and bisection try about
``2 log2(answer)`` sizes; never every size.

A size is judged on its campaign: one shift per seed (:func:`sim.campaign.run_shift`), at
most as many at once as the pool runs; it fails as soon as one shift fails, and its seeds
not yet started are then not run. Every finished shift is written to the folder at once
(:func:`sim.campaign.shift_path`), so a search run again with the same folder replays the
sizes already judged from their records and runs only the shifts it still lacks; shifts are
deterministic, so it takes the same path to the same answer.

Example::

    plan = SizingPlan("printing-factory", seeds=(1, 2, 3), hours=8.0, largest=50,
                      bar=Bar.of_site(load_site("printing-factory")))
    with ProcessPoolExecutor(2) as pool:
        result = find_fleet_size(plan, Path("size_run"), pool, slots=2)
    result.answer, result.summaries[result.answer].verdict.margin
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path

from sim.campaign import (
    Bar,
    ShiftRecord,
    ShiftSpec,
    SizeSummary,
    load_shift,
    run_shift,
    shift_path,
    summarise,
    verdict,
    write_shift,
)

__all__ = ["SizeSearch", "SizingPlan", "SizingResult", "find_fleet_size"]


class SizeSearch:
    """The smallest size in ``smallest..largest`` that carries the plan, assuming that every
    size above one that carries carries too.

    Ask :meth:`next_size`, judge that size, tell :meth:`record`; when :meth:`next_size` is
    None, :attr:`answer` is the smallest size that carries (None: not even ``largest``).
    """

    def __init__(self, smallest: int, largest: int) -> None:
        if not 1 <= smallest <= largest:
            raise ValueError(f"sizes to search must be 1 <= smallest <= largest, got "
                             f"{smallest}..{largest}")
        self.smallest = smallest
        self.largest = largest
        self._failed = smallest - 1      # the largest size known to fail (or below the range)
        self._carried = largest + 1      # the smallest size known to carry (or above it)
        self._next = smallest
        self._single_step = False            # the last step up was one AGV
        self._estimated = False              # the next size is an estimate from a shortfall
        self.tried: dict[int, bool] = {}

    def next_size(self) -> int | None:
        """The size to judge next, or None when the answer is known."""
        return None if self._carried - self._failed <= 1 else self._next

    def record(self, size: int, carries: bool, shortfall: float | None = None) -> None:
        """The verdict on ``size`` (the one :meth:`next_size` gave); ``shortfall`` is, for a
        size that failed, the jobs released over the jobs done (>= 1; None: not known)."""
        if not self._failed < size < self._carried:
            raise ValueError(f"size {size} is outside the open range "
                             f"{self._failed}..{self._carried} still searched")
        self.tried[size] = carries
        estimated, self._estimated = self._estimated, False
        if carries:
            first = self._carried > self.largest
            self._carried = size
            # an estimate that carried is checked first with one AGV fewer: where it was
            # right, that ends the search
            self._next = size - 1 if first and estimated else (self._failed + size) // 2
            return
        self._failed = size
        if self._carried <= self.largest:
            self._next = (self._failed + self._carried) // 2
            return
        step = 2 * self._failed              # nothing carried yet: up
        if shortfall is not None and math.isfinite(shortfall):
            estimate = max(math.ceil(size * shortfall - 1e-9), size + 1)
            if not (estimate == size + 1 and self._single_step):
                step, self._estimated = estimate, True
        self._single_step = step == size + 1
        self._next = min(step, self.largest)

    @property
    def answer(self) -> int | None:
        """The smallest size that carries the plan (once :meth:`next_size` is None)."""
        return self._carried if self._carried <= self.largest else None


@dataclass(frozen=True)
class SizingPlan:
    """What to size: the site (a bundled name or a site file), the seeds every size is
    judged on, simulated hours per shift, the range of fleet sizes, the bar, the demand
    scale (None: the site's own) and traffic coordination."""

    site: str
    seeds: tuple[int, ...]
    hours: float
    largest: int
    bar: Bar
    smallest: int = 1
    demand_scale: float | None = None
    coordination: bool = True

    def spec(self, agvs: int, seed: int) -> ShiftSpec:
        """The shift of ``agvs`` AGVs on ``seed``."""
        return ShiftSpec(self.site, agvs, seed, self.hours, self.coordination,
                         self.demand_scale)


@dataclass(frozen=True)
class SizingResult:
    """The answer (None: even the largest size missed the bar), each size tried in the order
    tried with whether it carried the plan, every size's summary over the shifts it ran, the
    records, and how many shifts ran now and how many came from the folder."""

    answer: int | None
    tried: dict[int, bool]
    summaries: dict[int, SizeSummary]
    records: list[ShiftRecord] = field(repr=False)
    shifts_run: int
    shifts_loaded: int


# what the search reports of each shift: its spec, its record, whether it was loaded from
# the folder, whether it carries the plan
ShiftNote = Callable[[ShiftSpec, ShiftRecord, bool, bool], None]


def find_fleet_size(plan: SizingPlan, folder: Path, executor: Executor, slots: int,
                    note: ShiftNote | None = None,
                    shift: Callable[[ShiftSpec], ShiftRecord] = run_shift) -> SizingResult:
    """Search ``plan``'s sizes, running the shifts the folder lacks on ``executor`` (at most
    ``slots`` at once) with ``shift`` (a module-level function, so that it pickles; the
    simulator's :func:`~sim.campaign.run_shift` unless a test gives records of its own);
    ``note`` hears of every shift as it is judged.

    Raises:
        ValueError: the folder holds another search's or campaign's shift of the same name.
    """
    if slots < 1:
        raise ValueError(f"slots must be at least 1, got {slots}")
    folder.mkdir(parents=True, exist_ok=True)
    search = SizeSearch(plan.smallest, plan.largest)
    records: list[ShiftRecord] = []
    counts = {"run": 0, "loaded": 0}
    while (size := search.next_size()) is not None:
        judged = _judge(plan, size, folder, _Pool(executor, slots, shift), note, counts)
        records += judged
        kpis = [r["kpis"] for r in judged]
        search.record(size, verdict(kpis, plan.bar).carries, _shortfall(kpis))
    return SizingResult(answer=search.answer, tried=dict(search.tried),
                        summaries=summarise(records, plan.bar), records=records,
                        shifts_run=counts["run"], shifts_loaded=counts["loaded"])


@dataclass(frozen=True)
class _Pool:
    executor: Executor
    slots: int
    shift: Callable[[ShiftSpec], ShiftRecord]


def _judge(plan: SizingPlan, size: int, folder: Path, pool: _Pool, note: ShiftNote | None,
           counts: dict[str, int]) -> list[ShiftRecord]:
    """The shifts that decide ``size``: its seeds in order until one fails (the ones already
    in the folder first)."""
    judged: list[ShiftRecord] = []
    todo: deque[ShiftSpec] = deque()
    for seed in plan.seeds:
        spec = plan.spec(size, seed)
        record = load_shift(shift_path(folder, spec), spec)
        if record is None:
            todo.append(spec)
            continue
        counts["loaded"] += 1
        judged.append(record)
        carries = _carries(record, plan.bar)
        if note is not None:
            note(spec, record, True, carries)
        if not carries:
            return judged
    running: dict[Future[ShiftRecord], ShiftSpec] = {}
    failed = False
    while todo or running:
        # no new seed of a size that failed; the ones running are finished and kept
        while todo and not failed and len(running) < pool.slots:
            spec = todo.popleft()
            running[pool.executor.submit(pool.shift, spec)] = spec
        if not running:
            break
        done, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in sorted(done, key=lambda f: running[f].seed):
            spec = running.pop(future)
            record = future.result()
            write_shift(shift_path(folder, spec), record)
            counts["run"] += 1
            judged.append(record)
            carries = _carries(record, plan.bar)
            failed = failed or not carries
            if note is not None:
                note(spec, record, False, carries)
    return judged


def _shortfall(kpis: list[dict[str, object]]) -> float | None:
    """Jobs released over jobs done in these shifts (None when none was done)."""
    released = sum(_count(k["jobs_released"]) for k in kpis)
    done = sum(_count(k["jobs_completed"]) for k in kpis)
    return released / done if done > 0 else None


def _count(value: object) -> int:
    if not isinstance(value, int):
        raise TypeError(f"a count of jobs should be an integer, got {value!r}")
    return value


def _carries(record: ShiftRecord, bar: Bar) -> bool:
    return verdict([record["kpis"]], bar).carries
