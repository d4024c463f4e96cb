"""``agvfleet sim``: the whole fleet of a site in one process, in lockstep, and its KPIs.

    agvfleet sim                                   # printing-factory, 8 AGVs, 1 h, seed 1
    agvfleet sim printing-factory --agvs 20 --duration 8h --seed 3 --json
    agvfleet sim --record run.rrd                  # also record for the Rerun viewer

On a terminal, a progress line on stderr shows the site time done, jobs done, the real-time
factor and the time left. Ctrl-C ends the run after its current tick and prints the KPIs of
the site time simulated so far, marked partial (``"partial": true`` with ``--json``), with
exit status 130; a second Ctrl-C stops at once.

The command line is an edge of the system: it may import the simulator, which
the dispatcher's own modules never do.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from agvfleet.cli import INTERRUPTED, UserError
from agvfleet.commands.durations import duration_arg, format_duration
from agvfleet.commands.options import agvs_argument, fleet_size, removed_option, site_argument
from agvfleet.commands.progress import ProgressLine, first_interrupt
from fleet.dispatch.assignment import Policy
from fleet.dispatch.store import JobStore
from fleet.jobs import JobState
from fleet.site import Site, load_site
from fleet.viewer.entities import recording_id_for
from fleet.viewer.rerun_log import FleetRecorder
from sim.runner import FleetRunner, RunConfig, RunResult

__all__ = ["format_kpis", "register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sim`` sub-command."""
    p = sub.add_parser("sim",
                       description="Run World + Dispatcher + one AgentController per AGV in one "
                                   "process, in fixed steps, and print the KPIs.")
    site_argument(p)
    agvs_argument(p)
    p.add_argument("--duration", type=duration_arg, default="1h", metavar="TIME",
                   help="site time to simulate: 600s, 10m, 8h, 1h30m")
    removed_option(p, "--hours", "--duration with a unit, e.g. --duration 8h")
    p.add_argument("--seed", type=int, default=1, help="the world's seed")
    p.add_argument("--policy", choices=[p.value for p in Policy], default="hungarian",
                   help="assignment policy (greedy is the baseline)")
    p.add_argument("--no-coordination", action="store_true",
                   help="turn traffic coordination off: the purely reactive fleet")
    p.add_argument("--demand-scale", type=float, default=None,
                   help="multiply every job generator's rate by this (default: the site's "
                        "plan as it is)")
    p.add_argument("--store", type=Path, default=None,
                   help="keep the job store in this SQLite file (default: a temporary one)")
    p.add_argument("--record", type=Path, default=None, metavar="FILE.rrd",
                   help="record the run for the Rerun viewer")
    p.add_argument("--record-every", type=int, default=1, metavar="N",
                   help="with --record: one frame every N ticks (default 1)")
    p.add_argument("--json", action="store_true", help="print the KPIs as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the simulation; exit status 0 when it ran (the KPIs say how well)."""
    if args.record_every < 1:
        raise UserError(f"--record-every must be at least 1 tick, got {args.record_every}")
    if args.store is not None:
        _check_fresh_store(args.store)
    site = load_site(args.site)
    if args.demand_scale is not None:
        site = site.with_demand_scale(args.demand_scale)
    agvs = fleet_size(args.agvs, site)
    hours = args.duration / 3600.0
    config = RunConfig(agvs=agvs, hours=hours, seed=args.seed,
                       policy=Policy(args.policy), store_path=args.store,
                       coordination=not args.no_coordination, frame_every=args.record_every)
    runner = FleetRunner(site, config)
    line = ProgressLine.on_terminal(sys.stderr)

    def progress(t: float, end: float) -> None:
        if line is not None:
            line.show(t, end, runner.store.counts().get(JobState.DONE, 0))

    with first_interrupt() as stopped:
        try:
            result = _run(args, runner, site, progress if line is not None else None,
                          stopped.is_set, agvs, hours)
        finally:
            if line is not None:
                line.close()
    kpis = result.kpis.as_dict()
    if result.partial:
        kpis["partial"] = True
        print(f"agvfleet sim: interrupted at {format_duration(round(result.kpis.sim_seconds))} "
              f"of {format_duration(args.duration)}: the KPIs so far (partial)",
              file=sys.stderr)
    if args.json:
        kpis["trajectory_digest"] = result.trajectory_digest
        print(json.dumps(kpis, sort_keys=True))
    else:
        print(format_kpis(kpis))
    return INTERRUPTED if result.partial else 0


def _run(args: argparse.Namespace, runner: FleetRunner, site: Site,
         progress: Callable[[float, float], None] | None, stop: Callable[[], bool], agvs: int,
         hours: float) -> RunResult:
    if args.record is not None:
        # One id per scenario and seed: the same run is the same recording, another run
        # of the site (more AGVs, another policy) is not merged with it in the viewer.
        scenario = (f"{site.name}:{agvs}:{hours:g}h:{args.policy}:"
                    f"{'reactive' if args.no_coordination else 'coordinated'}:"
                    f"{site.spec.demand_scale:g}")
        try:
            with FleetRecorder(save=args.record, name=f"{site.name} seed {args.seed}",
                               recording_id=recording_id_for(args.seed, scenario)) as recorder:
                recorder.log_site(runner.site_view())
                return runner.run(progress=progress, frames=recorder.log_frame, stop=stop)
        finally:
            runner.close()   # run() closes its store itself; a refused sink must too
    return runner.run(progress=progress, stop=stop)


def _check_fresh_store(path: Path) -> None:
    """Refuse a store that holds jobs: a run starts from an empty one, and another run's
    jobs would meet this run's under the same ids and times."""
    if not path.exists():
        return
    store = JobStore(path)
    try:
        held = sum(store.counts().values())
    finally:
        store.close()
    if held:
        raise UserError(f"--store {path} holds another run's jobs ({held}); a run needs a "
                        "store of its own: give a new file, or delete this one")


def format_kpis(k: dict[str, object]) -> str:
    """The KPI table for a terminal."""
    def num(key: str, fmt: str = "{:.1f}") -> str:
        v = k.get(key)
        return "-" if v is None else fmt.format(v)

    kinds = k.get("collisions_by_kind") or {}
    assert isinstance(kinds, dict)
    rows = [("PARTIAL", "stopped before its end: the KPIs of the site time simulated")] \
        if k.get("partial") else []
    rows += [
        ("site", f"{k['site']} ({k['agvs']} AGVs, seed {k['seed']}, {k['policy']}, "
                 f"coordination {'on' if k['coordination'] else 'off'})"),
        ("simulated", f"{num('sim_seconds', '{:.0f}')} s in {num('wall_seconds')} s wall "
                      f"({num('real_time_factor')}x real time)"),
        ("jobs released", num("jobs_released", "{}")),
        ("jobs completed", f"{num('jobs_completed', '{}')} ({num('completed_per_hour')} per h)"),
        ("rejected / failed / cancelled", f"{k['jobs_rejected']} / {k['jobs_failed']} / "
                                          f"{k['jobs_cancelled']}"),
        ("backlog at end", f"{k['backlog']} {k['backlog_by_state'] or ''}"),
        ("lead time mean / p95", f"{num('lead_time_mean_s')} / {num('lead_time_p95_s')} s"),
        ("late jobs", num("late_jobs", "{}")),
        ("AGV utilisation", f"{100 * float(k['utilisation']):.1f} %"),  # type: ignore[arg-type]
        ("distance driven", f"{num('distance_m', '{:.0f}')} m"),
        ("energy used / charged", f"{num('energy_wh', '{:.0f}')} / {num('charged_wh', '{:.0f}')}"
                                  f" Wh ({k['charging_visits']} charger visits)"),
        ("collisions", f"{k['collisions']} " + " ".join(f"{n}={c}" for n, c in kinds.items())),
        ("min separation AGV-AGV / AGV-person",
         f"{num('min_agv_separation_m', '{:.2f}')} / {num('min_person_separation_m', '{:.2f}')} m"),
        ("stuck events", num("stuck_events", "{}")),
        ("yields / deadlocks resolved / unresolved",
         f"{k['yields']} / {k['deadlocks_resolved']} / {k['deadlocks_unresolved']}"),
        ("every job accounted for", "yes" if k["accounted"] else "NO"),
    ]
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)
