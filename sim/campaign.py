"""A campaign: many seeded shifts of one site at several fleet sizes, and whether each size
carries the production plan.

A shift is one :class:`~sim.runner.FleetRunner` run (what ``agvfleet sim --json`` runs);
besides its KPIs it keeps every watchdog event (``stuck``, ``parking_abandoned``) and
resolved deadlock with the AGV's pose and its planner's reason at that tick, and every
contact, so that a missed bar says where to look.

A shift carries the plan (:func:`verdict`) when it had no collision, no stuck event (an
AGV with a job and no progress for more than the dispatcher's ``stuck_after_s``, 120 s: an
unresolved deadlock), every released job is accounted for, the jobs open at its end are
under :attr:`Bar.backlog_h` hours of the fleet's work (at the rate it finished jobs in the
shift) and the lead time p95 of the jobs done is under :attr:`Bar.lead_time_p95_s`; the
site file may set both bounds (``carries_plan``). A fleet size carries the plan when every
one of its shifts does.

Shifts are independent and deterministic (one seed, one run, bit for bit), so they run in
a pool of processes, and each finished shift is written to its own JSON file at once: an
interrupted campaign loses only the shifts still running, and run again with the same
folder it runs only those (:func:`shift_path`).

Example::

    records = [run_shift(ShiftSpec("printing-factory", agvs=10, seed=s, hours=0.1))
               for s in (1, 2)]
    summary = summarise(records, Bar.of_site(load_site("printing-factory")))[10]
    summary.meets_bar, summary.verdict.parts()
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TypedDict

from fleet.site import Site, load_site
from fleet.telemetry.frames import FleetEvent
from sim.runner import FleetRunner, RunConfig
from sim.world import StepResult

__all__ = [
    "WATCHED_EVENTS",
    "Bar",
    "BarPart",
    "ShiftRecord",
    "ShiftSpec",
    "SizeSummary",
    "Verdict",
    "backlog_hours",
    "load_shift",
    "run_shift",
    "shift_path",
    "summarise",
    "verdict",
    "write_shift",
]

# the dispatcher's events a campaign keeps, with the scene they happened in
WATCHED_EVENTS = ("stuck", "parking_abandoned", "deadlock_resolved")


class ShiftRecord(TypedDict):
    """What a campaign keeps of one shift (plain JSON): its spec (:meth:`ShiftSpec.key`),
    its KPIs (``agvfleet sim --json``'s), the watched events with the AGV's pose and its
    planner's reason, and the contacts."""

    spec: dict[str, object]
    kpis: dict[str, object]
    events: list[dict[str, object]]
    contacts: list[dict[str, object]]


@dataclass(frozen=True)
class ShiftSpec:
    """One shift: the site (a bundled name or a site file), fleet size, seed, simulated
    hours, traffic coordination on or off, and a demand scale (None: the site's own)."""

    site: str
    agvs: int
    seed: int
    hours: float
    coordination: bool = True
    demand_scale: float | None = None

    def key(self) -> dict[str, object]:
        """What identifies the shift in its record (a resumed campaign checks it)."""
        return asdict(self)


def run_shift(spec: ShiftSpec, watch: Sequence[str] = WATCHED_EVENTS) -> ShiftRecord:
    """Run one shift; its record: the spec, the KPIs (``agvfleet sim --json``'s), the
    dispatcher's events of the kinds in ``watch`` with their scenes, and the contacts."""
    site = load_site(spec.site)
    if spec.demand_scale is not None:
        site = site.with_demand_scale(spec.demand_scale)
    runner = FleetRunner(site, RunConfig(agvs=spec.agvs, hours=spec.hours, seed=spec.seed,
                                         coordination=spec.coordination))
    watched: list[dict[str, object]] = []

    def keep(result: StepResult, events: list[FleetEvent]) -> None:
        poses = dict(zip(result.state.agv_ids, result.state.agv_pose.tolist(), strict=True))
        for ev in events:
            if ev.kind not in watch:
                continue
            row: dict[str, object] = {"t": ev.t, "kind": ev.kind, "agv": ev.agv_id,
                                      "job": ev.job_id, "text": ev.text}
            if ev.agv_id in poses:
                row["pose"] = [round(v, 3) for v in poses[ev.agv_id]]
                decision = runner.controllers[ev.agv_id].decision
                row["planner"] = None if decision is None else decision.reason
            watched.append(row)

    kpis = runner.run(events=keep).kpis.as_dict()
    contacts = [{"t": c.t, "kind": str(c.kind), "agv": c.agv_id, "other": c.other,
                 "x": round(c.x, 3), "y": round(c.y, 3)} for c in runner.world.collisions]
    return {"spec": spec.key(), "kpis": kpis, "events": watched, "contacts": contacts}


def shift_path(folder: Path, spec: ShiftSpec) -> Path:
    """Where a shift's record is kept in a campaign's folder."""
    mode = "coord" if spec.coordination else "reactive"
    return folder / f"{Path(spec.site).stem}_{mode}_a{spec.agvs}_s{spec.seed}.json"


def load_shift(path: Path, spec: ShiftSpec) -> ShiftRecord | None:
    """A finished shift's record from ``path``, or None when there is none or it is not
    a whole record (a write cut short: the shift is run again).

    Raises:
        ValueError: ``path`` holds the record of another shift (other hours, demand or
            site file of the same name): another campaign's, which is not overwritten.
    """
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or not isinstance(record.get("kpis"), dict) \
            or not isinstance(record.get("events"), list) \
            or not isinstance(record.get("contacts"), list):
        return None
    if record.get("spec") != spec.key():
        raise ValueError(f"{path} holds another campaign's shift ({record.get('spec')}); "
                         "give this campaign a folder of its own")
    return ShiftRecord(spec=record["spec"], kpis=record["kpis"], events=record["events"],
                       contacts=record["contacts"])


def write_shift(path: Path, record: ShiftRecord) -> None:
    """Write a shift's record whole or not at all (a crash mid-write leaves no half file)."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, sort_keys=True), encoding="utf-8")
    tmp.replace(path)


@dataclass(frozen=True)
class Bar:
    """The plan's bounds: the backlog at a shift's end under ``backlog_h`` hours of the
    fleet's work, the lead time p95 of the jobs done under ``lead_time_p95_s`` seconds."""

    backlog_h: float = 1.0
    lead_time_p95_s: float = 1800.0

    @classmethod
    def of_site(cls, site: Site) -> Bar:
        """The bounds the site file sets (``carries_plan``; the defaults where it does not)."""
        spec = site.spec.carries_plan
        return cls(backlog_h=spec.backlog_h, lead_time_p95_s=spec.lead_time_p95_s)


@dataclass(frozen=True)
class BarPart:
    """One part of a verdict: its name, whether it is met, and what was found against what
    was asked (one short phrase for a table)."""

    name: str
    met: bool
    found: str


@dataclass(frozen=True)
class Verdict:
    """Whether shifts carry the plan, part by part; the figures are the worst over the shifts
    (collisions and stuck events summed, backlog in hours of work h, lead time p95 s)."""

    bar: Bar
    collisions: int
    stuck: int
    accounted: bool
    backlog_h: float
    lead_time_p95_s: float

    def parts(self) -> tuple[BarPart, ...]:
        """Every part of the bar in a fixed order: collisions, stuck, accounted, backlog,
        lead p95."""
        bar = self.bar
        return (
            BarPart("collisions", self.collisions == 0, f"{self.collisions} (none allowed)"),
            BarPart("stuck", self.stuck == 0, f"{self.stuck} (none allowed)"),
            BarPart("accounted", self.accounted,
                    "every job" if self.accounted else "jobs missing"),
            BarPart("backlog", self.backlog_h < bar.backlog_h,
                    f"{_hours(self.backlog_h)} (under {bar.backlog_h:g} h)"),
            BarPart("lead p95", self.lead_time_p95_s < bar.lead_time_p95_s,
                    f"{_seconds(self.lead_time_p95_s)} (under {bar.lead_time_p95_s:g} s)"),
        )

    @property
    def carries(self) -> bool:
        """Every part met."""
        return all(part.met for part in self.parts())

    @property
    def margin(self) -> dict[str, float]:
        """How far the plan's figures are inside their bounds, as a fraction of each bound
        (1: nothing of it used, 0: at the bound, negative: over it)."""
        return {"backlog": 1.0 - self.backlog_h / self.bar.backlog_h,
                "lead p95": 1.0 - self.lead_time_p95_s / self.bar.lead_time_p95_s}


def _hours(value: float) -> str:
    return f"{value:.2f} h of work" if math.isfinite(value) else "endless, no job done"


def _seconds(value: float) -> str:
    return f"{value:.0f} s" if math.isfinite(value) else "none, no job done"


def backlog_hours(kpis: dict[str, object]) -> float:
    """The jobs open at a shift's end in hours of the fleet's work at the rate it finished
    jobs in the shift (h): 0 without a backlog, inf when it finished none."""
    backlog = _number(kpis["backlog"])
    if backlog == 0:
        return 0.0
    completed = _number(kpis["jobs_completed"])
    if completed == 0:
        return math.inf
    return backlog * _number(kpis["sim_seconds"]) / 3600.0 / completed


def verdict(kpis: Sequence[dict[str, object]], bar: Bar) -> Verdict:
    """Whether the shifts of these KPIs (``agvfleet sim --json``'s) carry the plan."""
    if not kpis:
        raise ValueError("a verdict needs at least one shift")
    return Verdict(
        bar=bar, collisions=sum(int(_number(k["collisions"])) for k in kpis),
        stuck=sum(int(_number(k["stuck_events"])) for k in kpis),
        accounted=all(k["accounted"] is True for k in kpis),
        backlog_h=max(backlog_hours(k) for k in kpis),
        lead_time_p95_s=max(_number(k["lead_time_p95_s"]) for k in kpis))


@dataclass(frozen=True)
class SizeSummary:
    """One fleet size over its shifts (sums, ranges and means as named; gaps m, lead s,
    backlog jobs) and its verdict."""

    agvs: int
    seeds: tuple[int, ...]
    released: int
    completed: int
    backlog: int
    accounted: bool
    collisions: int
    stuck: int
    deadlocks_resolved: int
    yields: tuple[int, int]
    parking_abandoned: int
    min_agv_gap_m: float
    min_person_gap_m: float
    jobs_per_hour: float
    lead_time_s: float
    lead_time_p95_s: float
    utilisation: float
    verdict: Verdict

    @property
    def meets_bar(self) -> bool:
        """The size carries the plan: every part of the bar met on every shift."""
        return self.verdict.carries


def summarise(records: Iterable[ShiftRecord], bar: Bar) -> dict[int, SizeSummary]:
    """The records' KPIs by fleet size, smallest first, each with its verdict on ``bar``."""
    by_size: dict[int, list[dict[str, object]]] = {}
    for record in records:
        kpis = record["kpis"]
        by_size.setdefault(int(_number(kpis["agvs"])), []).append(kpis)
    return {n: _summary(n, sorted(ks, key=lambda k: _number(k["seed"])), bar)
            for n, ks in sorted(by_size.items())}


def _number(value: object) -> float:
    """A KPI's number (None, an infinity in JSON, is inf)."""
    if value is None:
        return math.inf
    if not isinstance(value, int | float):
        raise TypeError(f"a KPI should be a number, got {value!r}")
    return float(value)


def _summary(agvs: int, ks: list[dict[str, object]], bar: Bar) -> SizeSummary:
    def total(key: str) -> int:
        return sum(int(_number(k[key])) for k in ks)

    def extra(key: str) -> int:
        return sum(int(_number(e.get(key, 0))) for e in (k.get("extra") for k in ks)
                   if isinstance(e, dict))

    def mean(key: str) -> float:
        values = [_number(k[key]) for k in ks if k[key] is not None]
        return sum(values) / len(values) if values else math.nan

    yields = [int(_number(k["yields"])) for k in ks]
    judged = verdict(ks, bar)
    return SizeSummary(
        agvs=agvs, seeds=tuple(int(_number(k["seed"])) for k in ks),
        released=total("jobs_released"), completed=total("jobs_completed"),
        backlog=total("backlog"), accounted=judged.accounted, collisions=judged.collisions,
        stuck=judged.stuck, deadlocks_resolved=total("deadlocks_resolved"),
        yields=(min(yields), max(yields)), parking_abandoned=extra("parking_abandoned"),
        min_agv_gap_m=min(_number(k["min_agv_separation_m"]) for k in ks),
        min_person_gap_m=min(_number(k["min_person_separation_m"]) for k in ks),
        jobs_per_hour=mean("completed_per_hour"), lead_time_s=mean("lead_time_mean_s"),
        lead_time_p95_s=judged.lead_time_p95_s, utilisation=mean("utilisation"),
        verdict=judged)
