"""``agvfleet campaign``: does a site's layout, at each fleet size, carry the production plan?

    agvfleet campaign --sizes 10,20,40 --seeds 1-10 --duration 8h --out campaign/
    agvfleet campaign warehouse --sizes 20 --seeds 1,2 --duration 1h --check
    agvfleet campaign --sizes 8 --seeds 1-4 --cluster tcp://127.0.0.1:8786

Runs one shift per fleet size and seed (:mod:`sim.campaign`), two or more at a time (in
local processes, or on a Dask distributed cluster with ``--cluster``), and prints a table
per fleet size: jobs released, done and open at the end, collisions, stuck events (an AGV
with a job and no progress for over 120 s), deadlocks resolved, yields, parking orders
abandoned, the closest AGVs and people came, throughput, lead time and utilisation; then
each size's verdict part by part (collisions, stuck, accounted, backlog in hours of work,
lead time p95, against the site's ``carries_plan`` bounds) and every stuck event and
contact with where it happened. With ``--out`` each shift's record
is kept as JSON, and a campaign run again with the same folder runs only the shifts it
lacks. On a terminal a progress line shows the site time of the shifts done, their jobs
done, the real-time factor and the time left. Ctrl-C stops the shifts under way and
prints the table of the shifts finished (exit status 130; with ``--out`` they are kept, so
the same command goes on from there). Exit status 0 when it ran; with ``--check``, 3 when a
fleet size missed the bar.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import tempfile
import threading
from collections.abc import Mapping
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path
from typing import TextIO

from agvfleet.bench.jsonout import typed_command, write_json
from agvfleet.cli import INTERRUPTED, UserError
from agvfleet.commands.durations import duration_arg, format_duration
from agvfleet.commands.options import (
    ShiftPool,
    add_pool_arguments,
    check_pool_arguments,
    removed_option,
    shift_pool,
    site_argument,
)
from agvfleet.commands.progress import ProgressLine, first_interrupt
from fleet.site import load_site
from sim.campaign import (
    Bar,
    ShiftRecord,
    ShiftSpec,
    SizeSummary,
    load_shift,
    run_shift,
    shift_path,
    summarise,
    write_shift,
)

__all__ = ["check_demand_scale", "parse_seeds", "print_verdicts", "register", "run"]

# the exit status of a campaign that ran and missed the bar (with --check)
BAR_MISSED = 3
# How often the campaign looks at Ctrl-C while it waits for a shift, wall s.
_POLL_S = 0.2


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``campaign`` sub-command."""
    p = sub.add_parser("campaign",
                       description="Run one simulated shift per fleet size and seed and say, "
                                   "per size, whether any had a collision or a stuck AGV.")
    site_argument(p)
    p.add_argument("--sizes", default="10,20,40", help="comma-separated fleet sizes")
    p.add_argument("--seeds", default="1-10",
                   help="seeds: a range A-B and/or a comma-separated list")
    p.add_argument("--duration", type=duration_arg, default="8h", metavar="TIME",
                   help="site time per shift: 600s, 10m, 8h, 1h30m")
    removed_option(p, "--hours", "--duration with a unit, e.g. --duration 8h")
    p.add_argument("--no-coordination", action="store_true",
                   help="the purely reactive fleet (the baseline)")
    p.add_argument("--demand-scale", type=float, default=None,
                   help="multiply every job generator's rate by this (default: the site's)")
    add_pool_arguments(p)
    p.add_argument("--out", type=Path, default=None,
                   help="keep each shift's record here as JSON; shifts already there are "
                        "not run again (default: a temporary folder)")
    p.add_argument("--check", action="store_true",
                   help=f"exit with status {BAR_MISSED} when a fleet size misses the bar (a "
                        "collision, a stuck AGV, a job unaccounted for, or the plan not "
                        "carried: backlog or lead time p95 over the site's bounds)")
    p.add_argument("--json", action="store_true",
                   help="print every shift's record as one JSON list after the table")
    p.add_argument("--record", type=Path, default=None, metavar="FILE",
                   help="also write the table and verdicts to FILE as one JSON object, a "
                        "record for docs/benchmarks (python -m agvfleet.devtools.benchmarks_md)")
    p.set_defaults(func=run)


def parse_seeds(text: str) -> list[int]:
    """``1-10``, ``1,4,7`` or ``1-3,9``: the seeds, in order, each once."""
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        try:
            if "-" in part[1:]:
                lo, hi = (int(v) for v in part.split("-", 1))
                if hi < lo:
                    raise UserError(f"--seeds: range {part!r} runs backwards")
                seeds += range(lo, hi + 1)
            else:
                seeds.append(int(part))
        except ValueError:
            raise UserError(f"--seeds: {part!r} is not a seed or a range A-B") from None
    return list(dict.fromkeys(seeds))


def _sizes(text: str, available: int, site: str) -> list[int]:
    try:
        sizes = sorted({int(v) for v in text.split(",") if v.strip()})
    except ValueError:
        raise UserError(f"--sizes: {text!r} is not a comma-separated list of numbers") \
            from None
    if not sizes or sizes[0] < 1:
        raise UserError(f"--sizes must be fleet sizes of at least 1, got {text!r}")
    if sizes[-1] > available:
        raise UserError(f"site {site!r} has {available} AGVs; --sizes {sizes[-1]} is too many")
    return sizes


def check_demand_scale(value: float | None) -> None:
    """Refuse a --demand-scale that is not a positive number (None: the site's own)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UserError(f"--demand-scale must be a positive number, got {value}")


def run(args: argparse.Namespace) -> int:
    """Run the campaign's missing shifts, print the table; see the module docstring."""
    hours = args.duration / 3600.0
    check_pool_arguments(args)
    check_demand_scale(args.demand_scale)
    site = load_site(args.site)          # a bad site fails here, before any shift runs
    sizes = _sizes(args.sizes, len(site.agvs), site.name)
    seeds = parse_seeds(args.seeds)
    specs = [ShiftSpec(args.site, n, s, hours, not args.no_coordination,
                       args.demand_scale) for n in sizes for s in seeds]
    with tempfile.TemporaryDirectory(prefix="agvfleet-campaign-") as scratch, \
            first_interrupt() as stopped:
        folder = args.out if args.out is not None else Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        records = {spec: load_shift(shift_path(folder, spec), spec) for spec in specs}
        todo = [spec for spec, record in records.items() if record is None]
        line = ProgressLine.on_terminal(sys.stderr)
        try:
            with shift_pool(args, initializer=_ignore_sigint) as pool:
                print(f"agvfleet campaign: {site.name}, {len(specs)} shifts of "
                      f"{format_duration(args.duration)} "
                      f"({len(specs) - len(todo)} already in {folder}), {len(todo)} to run "
                      f"on {pool.where}", file=sys.stderr)
                _run_shifts(todo, pool, folder, records, line, stopped)
        finally:
            if line is not None:
                line.close()
    finished = [r for spec in specs if (r := records[spec]) is not None]
    if stopped.is_set():
        kept = f"; kept in {folder}: run the same command to go on" if args.out else ""
        print(f"agvfleet campaign: interrupted: {len(finished)} of {len(specs)} shifts "
              f"finished{kept}", file=sys.stderr)
    summaries = summarise(finished, Bar.of_site(site))
    _print_table(site.name, args, summaries, sys.stdout)
    print_verdicts(summaries, sys.stdout)
    _print_scenes(finished, sys.stdout)
    if args.json:
        print(json.dumps(finished, sort_keys=True))
    if args.record is not None:
        write_json(args.record, "campaign", args, _record_figures(site.name, args, summaries,
                                                                  finished),
                   command=typed_command(getattr(args, "argv", None) or ["campaign"],
                                         without="--record", flags=("--json",)))
    if stopped.is_set():
        return INTERRUPTED
    missed = [n for n, s in summaries.items() if not s.meets_bar]
    return BAR_MISSED if args.check and missed else 0


def _ignore_sigint() -> None:
    """A worker's start: Ctrl-C is the campaign's to handle (the terminal sends it to every
    process of the group); the campaign ends the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_shifts(todo: list[ShiftSpec], pool: ShiftPool, folder: Path,
                records: dict[ShiftSpec, ShiftRecord | None], line: ProgressLine | None,
                stopped: threading.Event) -> None:
    """Run ``todo`` on ``pool``, each record written to ``folder`` and put in ``records`` as
    it comes; until all are done or ``stopped`` is set (then the shifts under way are
    abandoned: the pool ends them when it closes)."""
    total_s = sum(spec.hours for spec in todo) * 3600.0
    done_s, jobs = 0.0, 0
    running: dict[Future[ShiftRecord], ShiftSpec] = {
        pool.executor.submit(run_shift, spec): spec for spec in todo}
    while running and not stopped.is_set():
        done, _ = wait(running, timeout=_POLL_S, return_when=FIRST_COMPLETED)
        for future in done:
            spec = running.pop(future)
            record = future.result()
            write_shift(shift_path(folder, spec), record)
            records[spec] = record
            text = (f"  {spec.agvs} AGVs seed {spec.seed}: "
                    f"{record['kpis']['stuck_events']} stuck, "
                    f"{record['kpis']['collisions']} collisions")
            done_s += spec.hours * 3600.0
            completed = record["kpis"]["jobs_completed"]
            jobs += completed if isinstance(completed, int) else 0
            if line is None:
                print(text, file=sys.stderr)
            else:
                line.show(done_s, total_s, jobs,
                          f"  {len(todo) - len(running)}/{len(todo)} shifts")
                line.above(text)
    for future in running:
        future.cancel()


def print_verdicts(summaries: Mapping[int, SizeSummary], out: TextIO) -> None:
    """Each size's verdict, part by part, on one line."""
    print("verdict per fleet size (every part on every seed):", file=out)
    for n, s in summaries.items():
        parts = "; ".join(f"{p.name} {p.found} {'ok' if p.met else 'MISSED'}"
                          for p in s.verdict.parts())
        print(f"  {n:>3} AGVs: {'carries the plan' if s.meets_bar else 'bar MISSED'}: "
              f"{parts}", file=out)


def _print_table(site: str, args: argparse.Namespace, summaries: Mapping[int, SizeSummary],
                 out: TextIO) -> None:
    mode = "reactive (coordination off)" if args.no_coordination else "coordination on"
    print(f"{site}, {format_duration(args.duration)} shifts, {mode}, demand x"
          f"{args.demand_scale if args.demand_scale is not None else 1:g}", file=out)
    print(f"{'AGVs':>4} {'shifts':>6} {'released':>8} {'done':>6} {'open':>5} {'acctd':>5} "
          f"{'collis':>6} {'stuck':>5} {'dl res':>6} {'yields':>9} {'parking':>7} "
          f"{'AGV gap':>7} {'person':>6} {'jobs/h':>6} {'lead s':>6} {'p95 s':>6} "
          f"{'util':>5}  bar", file=out)
    for n, s in summaries.items():
        print(f"{n:>4} {len(s.seeds):>6} {s.released:>8} {s.completed:>6} {s.backlog:>5} "
              f"{'yes' if s.accounted else 'NO':>5} {s.collisions:>6} {s.stuck:>5} "
              f"{s.deadlocks_resolved:>6} {f'{s.yields[0]}-{s.yields[1]}':>9} "
              f"{s.parking_abandoned:>7} {s.min_agv_gap_m:>7.2f} {s.min_person_gap_m:>6.2f} "
              f"{s.jobs_per_hour:>6.1f} {_figure(s.lead_time_s, 0):>6} "
              f"{_figure(s.lead_time_p95_s, 0):>6} {s.utilisation:>5.2f}  "
              f"{'met' if s.meets_bar else 'MISSED'}", file=out)


def _record_figures(site: str, args: argparse.Namespace,
                    summaries: Mapping[int, SizeSummary],
                    records: list[ShiftRecord]) -> dict[str, object]:
    """What ``--record`` writes besides the command and machine: the run's settings and,
    per fleet size, the table's figures, its verdict and the mean wall time of a shift
    (s)."""
    walls: dict[object, list[float]] = {}
    for record in records:
        kpis = record["kpis"]
        wall = kpis["wall_seconds"]
        seconds = float(wall) if isinstance(wall, int | float) else math.nan
        walls.setdefault(kpis["agvs"], []).append(seconds)
    sizes = []
    for n, s in summaries.items():
        sizes.append({
            "agvs": n, "seeds": list(s.seeds), "released": s.released,
            "completed": s.completed, "backlog": s.backlog, "accounted": s.accounted,
            "collisions": s.collisions, "stuck": s.stuck,
            "deadlocks_resolved": s.deadlocks_resolved, "jobs_per_hour": s.jobs_per_hour,
            "lead_time_s": s.lead_time_s, "lead_time_p95_s": s.lead_time_p95_s,
            "utilisation": s.utilisation, "meets_bar": s.meets_bar,
            "wall_s_per_shift": sum(walls[n]) / len(walls[n])})
    return {"site": site, "hours": args.duration / 3600.0,
            "coordination": not args.no_coordination,
            "demand_scale": args.demand_scale if args.demand_scale is not None else 1.0,
            "workers": args.workers if args.cluster is None else None, "sizes": sizes}


def _figure(value: float, digits: int) -> str:
    """A number for the table, "-" where there is none (no job done: no lead time)."""
    return f"{value:.{digits}f}" if math.isfinite(value) else "-"


def _print_scenes(records: list[ShiftRecord], out: TextIO) -> None:
    """Every stuck event and contact, with where it happened."""
    lines = []
    for record in records:
        spec = record["spec"]
        head = f"{spec['agvs']} AGVs seed {spec['seed']}"
        for ev in record["events"]:
            if ev["kind"] == "stuck":
                lines.append(f"  {head}, t {ev['t']:.0f} s: {ev['text']}; at "
                             f"{ev.get('pose')}, planner: {ev.get('planner')}")
        for c in record["contacts"]:
            lines.append(f"  {head}, t {c['t']:.1f} s: contact {c['kind']} {c['agv']} - "
                         f"{c['other']} at ({c['x']}, {c['y']})")
    if lines:
        print("stuck events and contacts:", file=out)
        print("\n".join(lines), file=out)
