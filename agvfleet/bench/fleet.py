"""``agvfleet bench fleet``: throughput against fleet size, with and without coordination.

For each site, fleet size and mode (traffic coordination on, or the purely
reactive baseline) it runs one seeded simulation and prints throughput (jobs
completed per hour), mean and p95 lead time, utilisation, stuck AGVs (a job
and no progress for over 120 s), yields and deadlocks, side by side. The
demand is raised (``--demand``) so that the larger fleets can saturate the
floor; the table then says where throughput stops rising.

Runs are independent, so they go to a pool of worker processes (``--workers``,
default: the machine's cores); each run's own real-time factor is reported.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import TextIO

from agvfleet.bench.jsonout import add_json_argument, write_json
from agvfleet.commands.durations import duration_arg
from fleet.site import load_site
from sim.runner import FleetRunner, RunConfig

__all__ = ["add_arguments", "run"]

_DEFAULT_DEMAND = {"printing-factory": 4.0, "warehouse": 2.0}


@dataclass(frozen=True)
class _Case:
    site: str
    agvs: int
    coordination: bool
    hours: float
    seed: int
    demand: float


def _hours(text: str) -> float:
    """A duration option's value in hours."""
    return duration_arg(text) / 3600.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The benchmark's options."""
    parser.add_argument("--sites", default="printing-factory,warehouse",
                        help="comma-separated bundled sites (default: both)")
    parser.add_argument("--sizes", default="5,10,20,40",
                        help="comma-separated fleet sizes (default 5,10,20,40)")
    parser.add_argument("--duration", dest="hours", type=_hours, default="1h", metavar="TIME",
                        help="site time per run: 600s, 10m, 1h")
    parser.add_argument("--seed", type=int, default=1, help="the runs' seed (default 1)")
    parser.add_argument("--demand", type=float, default=None,
                        help="demand scale for every site (default: printing-factory 4, "
                             "warehouse 2)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="parallel runs (default: the number of cores)")
    add_json_argument(parser)


def _one(case: _Case) -> dict[str, object]:
    site = load_site(case.site).with_demand_scale(case.demand)
    k = FleetRunner(site, RunConfig(agvs=case.agvs, hours=case.hours, seed=case.seed,
                                    coordination=case.coordination)).run().kpis
    out = k.as_dict()
    out["demand"] = case.demand
    return out


def run(args: argparse.Namespace, out: TextIO) -> int:
    """Run every case and print the table."""
    sites = [s for s in args.sites.split(",") if s]
    sizes = sorted({int(n) for n in args.sizes.split(",") if n})
    cases = [_Case(site, n, coord, args.hours, args.seed,
                   args.demand if args.demand is not None else _DEFAULT_DEMAND.get(site, 1.0))
             for site in sites for n in sizes for coord in (True, False)]
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        results = list(pool.map(_one, cases))
    print(f"agvfleet bench fleet: {args.hours:g} simulated h per run, seed {args.seed}, "
          f"{len(cases)} runs on {args.workers} workers", file=out)
    for site in sites:
        rows = [(c, r) for c, r in zip(cases, results, strict=True) if c.site == site]
        print(f"\n{site} (demand x{rows[0][0].demand:g}; {rows[0][1]['jobs_released']} "
              f"jobs released per run)", file=out)
        print(f"{'AGVs':>4} {'mode':<9} {'jobs/h':>7} {'lead s':>7} {'p95 s':>7} "
              f"{'util %':>6} {'stuck':>5} {'yields':>6} {'dl res':>6} {'collis':>6} "
              f"{'backlog':>7} {'RTF':>6}", file=out)
        for case, r in rows:
            print(f"{case.agvs:>4} {'coord' if case.coordination else 'reactive':<9} "
                  f"{_f(r['completed_per_hour'], 1):>7} {_f(r['lead_time_mean_s'], 0):>7} "
                  f"{_f(r['lead_time_p95_s'], 0):>7} {100 * float(r['utilisation']):>6.1f} "  # type: ignore[arg-type]
                  f"{r['deadlocks_unresolved']:>5} {r['yields']:>6} "
                  f"{r['deadlocks_resolved']:>6} {r['collisions']:>6} {r['backlog']:>7} "
                  f"{_f(r['real_time_factor'], 1):>6}", file=out)
        print(_verdict(rows), file=out)
    if args.json is not None:
        runs = [{**asdict(c), **r} for c, r in zip(cases, results, strict=True)]
        write_json(args.json, "fleet", args, {"runs": runs})
    return 0


def _f(value: object, digits: int) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{float(value):.{digits}f}"  # type: ignore[arg-type]


def _verdict(rows: list[tuple[_Case, dict[str, object]]]) -> str:
    """Where coordination beats the baseline, and where throughput stops rising."""
    coord = [(c.agvs, float(r["completed_per_hour"])) for c, r in rows  # type: ignore[arg-type]
             if c.coordination]
    base = {c.agvs: float(r["completed_per_hour"]) for c, r in rows  # type: ignore[arg-type]
            if not c.coordination}
    better = [n for n, v in coord if v > base.get(n, math.inf)]
    worse = [n for n, v in coord if v < base.get(n, -math.inf)]
    saturation = None
    for (n0, v0), (_, v1) in itertools.pairwise(coord):
        if v1 < v0 * 1.05:            # less than 5 % more for the larger fleet
            saturation = n0
            break
    text = [f"  coordination beats the reactive fleet at {better or 'no size'}"
            + (f", trails it at {worse}" if worse else "")]
    text.append(f"  throughput stops rising (< 5 % gain) beyond {saturation} AGVs"
                if saturation is not None else
                "  throughput still rises at the largest fleet size run")
    return "\n".join(text)
