"""``agvfleet size``: the smallest fleet that carries a site's production plan.

    agvfleet size printing-factory --seeds 1-3 --duration 8h --out size_run/
    agvfleet size mine.yaml --seeds 1-5 --duration 8h --demand-scale 1.5 --sizes 4-20
    agvfleet size --seeds 1-5 --cluster tcp://127.0.0.1:8786 --out size_run/

Searches the fleet sizes (:mod:`sim.sizing`: up from the smallest, to the size a failing
size's shortfall suggests or the double, until a size carries the plan on every seed, then
bisecting; a size fails as soon as one seed fails),
running each size's shifts in local processes or on a Dask distributed cluster. Prints the
sizes tried (jobs per hour, lead time p95, backlog in hours of work, utilisation, the verdict
and the parts that missed), the answer with its margin on each bound, and the shifts around
it (one AGV fewer fails the bar, the answer meets it on every seed); writes a PNG of the
figures against fleet size. With ``--out`` every shift is kept as JSON and a search run
again with the same folder runs only the shifts it lacks. Exit status 0 with an answer,
3 when not even the largest size carries the plan.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from agvfleet.cli import UserError
from agvfleet.commands.campaign import check_demand_scale, parse_seeds, print_verdicts
from agvfleet.commands.durations import duration_arg, format_duration
from agvfleet.commands.options import (
    add_pool_arguments,
    check_pool_arguments,
    shift_pool,
    site_argument,
)
from fleet.site import load_site
from sim.campaign import Bar, ShiftRecord, ShiftSpec, backlog_hours, verdict
from sim.sizing import SizingPlan, SizingResult, find_fleet_size

__all__ = ["NO_SIZE", "parse_size_range", "register", "run"]

# the exit status of a search in which not even the largest size carried the plan
NO_SIZE = 3


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``size`` sub-command."""
    p = sub.add_parser("size", description="Find the smallest fleet that carries the site's "
                                           "production plan on every seed.")
    site_argument(p)
    p.add_argument("--seeds", default="1-5",
                   help="seeds every size is judged on: a range A-B and/or a comma-separated "
                        "list (default %(default)s)")
    p.add_argument("--duration", type=duration_arg, default=8 * 3600.0, metavar="TIME",
                   help="simulated time per shift: 600s, 10m, 8h (default 8h)")
    p.add_argument("--sizes", default=None, metavar="A-B",
                   help="the fleet sizes to search (default: 1 to the site's AGV count)")
    p.add_argument("--demand-scale", type=float, default=None,
                   help="multiply every job generator's rate by this (default: the site's)")
    p.add_argument("--no-coordination", action="store_true",
                   help="the purely reactive fleet (the baseline)")
    add_pool_arguments(p)
    p.add_argument("--out", type=Path, default=None,
                   help="keep each shift's record here as JSON and the figure as "
                        "fleet-size.png; shifts already there are not run again (default: a "
                        "temporary folder, the figure in the current folder)")
    p.add_argument("--png", type=Path, default=None,
                   help="write the figure here instead (default: OUT/fleet-size.png, or "
                        "SITE-fleet-size.png in the current folder without --out)")
    p.set_defaults(func=run)


def parse_size_range(text: str | None, available: int, site: str) -> tuple[int, int]:
    """``4-20`` (or one size ``8``): the smallest and largest fleet size to search; None is
    1 to the site's AGV count."""
    if text is None:
        return 1, available
    lo_text, _, hi_text = text.partition("-")
    try:
        lo = int(lo_text)
        hi = int(hi_text) if hi_text else lo
    except ValueError:
        raise UserError(f"--sizes: {text!r} is not a range of fleet sizes A-B") from None
    if lo < 1 or hi < lo:
        raise UserError(f"--sizes: {text!r} must run from at least 1 upwards")
    if hi > available:
        raise UserError(f"site {site!r} has {available} AGVs; --sizes up to {hi} is too many")
    return lo, hi


def run(args: argparse.Namespace) -> int:
    """Search the fleet sizes, print the table, write the figure; see the module docstring."""
    check_pool_arguments(args)
    check_demand_scale(args.demand_scale)
    seeds = tuple(parse_seeds(args.seeds))
    site = load_site(args.site)          # a bad site fails here, before any shift runs
    smallest, largest = parse_size_range(args.sizes, len(site.agvs), site.name)
    if args.png is not None and not args.png.parent.is_dir():
        raise UserError(f"--png: folder {args.png.parent} does not exist")
    bar = Bar.of_site(site)
    hours = float(args.duration) / 3600.0
    plan = SizingPlan(args.site, seeds, hours, largest, bar, smallest=smallest,
                      demand_scale=args.demand_scale, coordination=not args.no_coordination)
    with tempfile.TemporaryDirectory(prefix="agvfleet-size-") as scratch:
        folder = args.out if args.out is not None else Path(scratch)
        with shift_pool(args) as pool:
            print(f"agvfleet size: {site.name}, sizes {smallest}-{largest}, seeds "
                  f"{args.seeds}, {format_duration(args.duration)} shifts, on {pool.where}; "
                  f"records in {folder}", file=sys.stderr)
            result = find_fleet_size(plan, folder, pool.executor, pool.slots,
                                     note=_noter(bar))
    png = args.png or (args.out / "fleet-size.png" if args.out is not None
                       else Path(f"{site.name}-fleet-size.png"))
    from agvfleet.reports.fleet_size import plot_fleet_size  # matplotlib only when drawing

    title = (f"{site.name}: {format_duration(args.duration)} shifts, seeds {args.seeds}, "
             f"demand x{args.demand_scale if args.demand_scale is not None else 1:g}")
    plot_fleet_size(result.records, bar, result.answer, title, png)
    _report(site.name, plan, result, png, sys.stdout)
    return 0 if result.answer is not None else NO_SIZE


def _noter(bar: Bar) -> Callable[[ShiftSpec, ShiftRecord, bool, bool], None]:
    """The progress line of each shift judged, with the parts of the bar it missed."""
    def note(spec: ShiftSpec, record: ShiftRecord, loaded: bool, carries: bool) -> None:
        missed = [f"{p.name} {p.found}" for p in verdict([record["kpis"]], bar).parts()
                  if not p.met]
        print(f"  {spec.agvs} AGVs seed {spec.seed}: "
              f"{'carries the plan' if carries else 'misses the bar: ' + '; '.join(missed)}"
              f"{' (from the folder)' if loaded else ''}", file=sys.stderr, flush=True)
    return note


def _report(site: str, plan: SizingPlan, result: SizingResult, png: Path,
            out: TextIO) -> None:
    print(f"{site}: fleet sizes tried, in size order ({len(result.tried)} sizes, "
          f"{result.shifts_run + result.shifts_loaded} shifts: {result.shifts_run} run now, "
          f"{result.shifts_loaded} from the folder)", file=out)
    print(f"{'AGVs':>4} {'shifts':>6} {'jobs/h':>7} {'lead p95 s':>10} {'backlog h':>9} "
          f"{'util':>5}  verdict", file=out)
    for n, s in result.summaries.items():
        missed = ", ".join(p.name for p in s.verdict.parts() if not p.met)
        print(f"{n:>4} {len(s.seeds):>6} {s.jobs_per_hour:>7.1f} "
              f"{_fig(s.lead_time_p95_s, 0):>10} {_fig(s.verdict.backlog_h, 2):>9} "
              f"{s.utilisation:>5.2f}  "
              f"{'carries the plan' if s.meets_bar else 'MISSED: ' + missed}", file=out)
    print_verdicts(result.summaries, out)
    answer = result.answer
    if answer is None:
        print(f"no fleet size up to {plan.largest} carries the plan on every seed; the "
              f"figure: {png}", file=out)
        return
    at = result.summaries[answer].verdict
    margin = at.margin
    print(f"answer: {answer} AGVs carry the plan on every seed ({', '.join(map(str, plan.seeds))})"
          f"; margin: backlog {_fig(at.backlog_h, 2)} h of {plan.bar.backlog_h:g} h "
          f"({margin['backlog']:.0%} to spare), lead time p95 {_fig(at.lead_time_p95_s, 0)} s "
          f"of {plan.bar.lead_time_p95_s:g} s ({margin['lead p95']:.0%} to spare); the "
          f"figure: {png}", file=out)
    print("the shifts around the answer:", file=out)
    if answer - 1 not in result.summaries:
        print(f"  {answer} AGVs is the smallest size searched (--sizes); nothing below it "
              "was tried", file=out)
    for record in result.records:
        spec = record["spec"]
        if spec["agvs"] not in (answer - 1, answer):
            continue
        k = record["kpis"]
        judged = verdict([k], plan.bar)
        missed = ", ".join(f"{p.name} {p.found}" for p in judged.parts() if not p.met)
        print(f"  {spec['agvs']} AGVs seed {spec['seed']}: {k['jobs_completed']} of "
              f"{k['jobs_released']} done, {k['backlog']} open ({_fig(backlog_hours(k), 2)} h), "
              f"lead p95 {_fig(_num(k['lead_time_p95_s']), 0)} s: "
              f"{'carries the plan' if judged.carries else 'MISSED ' + missed}", file=out)


def _num(value: object) -> float:
    return math.inf if value is None else float(value)  # type: ignore[arg-type]


def _fig(value: float, digits: int) -> str:
    return f"{value:.{digits}f}" if math.isfinite(value) else "-"
