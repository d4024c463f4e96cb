"""``agvfleet bench sim``: the fleet simulator's real-time factor, and where its time goes.

Runs the real :class:`~sim.runner.FleetRunner` (World + Dispatcher + one
AgentController per AGV, lockstep, 0.1 s ticks) on a site (the bundled
printing factory by default) at 5, 10, 20 and 50 AGVs, once with a demand high
enough that most AGVs drive (the site's job generators scaled by ``AGVs / 4``:
the default plan is about four AGVs of work) and once at the site's own demand.
Each row is one run; its figures are

* the real-time factor: simulated seconds per wall second, everything included;
* where the wall time goes, in microseconds per AGV per tick: the world
  (kinematics, people, pallets, contacts, sensors), the controllers' own work,
  the fusion planner's Python around the DWA (global replans included), the
  compiled DWA kernel, the VDA 5050 messages (states built, orders applied),
  the dispatcher (rounds, job store), telemetry frames (built every
  ``--frame-every`` ticks into a sink that drops them) and the runner's own
  loop (the rest);
* how busy the fleet was: the share of AGV ticks that drove (|v| > 0.01 m/s)
  and the share that ran the DWA.

The parts are timed by wrapping the methods for the run
(:mod:`agvfleet.devtools.timers`, as :mod:`agvfleet.devtools.step_timing` does). The command
line is an edge of the system: this module may import the simulator. Speed goals are
printed, never asserted in tests.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

import planner.dwa as dwa_module
import planner.fusion as fusion_module
from agents.controller import AgentController
from agvfleet.bench.jsonout import add_json_argument, write_json
from agvfleet.bench.sim_record import add_record_arguments, run_record
from agvfleet.commands.durations import duration_arg, duration_or_zero_arg
from agvfleet.devtools.timers import CallTimer, patched
from fleet.site import Site, load_site
from fleet.telemetry.frames import TelemetryFrame
from sim.runner import FleetRunner, RunConfig

__all__ = ["DESCRIPTION", "GOAL_AGVS", "GOAL_RTF", "NAME", "PARTS", "SimCase",
           "add_arguments", "busy_demand", "format_header", "format_row", "format_table",
           "measure", "report_goal", "run", "run_bench"]

NAME = "sim"
DESCRIPTION = "fleet simulator: real-time factor at 5-50 AGVs and where the time goes"

GOAL_RTF = 60.0
GOAL_AGVS = 20

PARTS = ("world", "controller", "fusion", "kernel", "traffic", "messages", "dispatcher",
         "telemetry", "runner")
_LABELS = {"world": "world", "controller": "ctl", "fusion": "fusion", "kernel": "DWA",
           "traffic": "traffic", "messages": "msgs", "dispatcher": "disp",
           "telemetry": "telem", "runner": "runner"}
# how many of the site's job generators' work one AGV takes (the default plan: ~4 AGVs)
_AGVS_PER_DEMAND = 4.0


@dataclass(frozen=True)
class SimCase:
    """One run: its size, demand, clocks, per-part wall time (s) and fleet activity."""

    agvs: int
    demand_scale: float
    sim_s: float
    wall_s: float
    spent_s: dict[str, float]
    ticks: int
    driving_share: float
    dwa_share: float
    jobs_completed: int
    collisions: int
    stuck_events: int
    dwa: str = ""

    @property
    def rtf(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    @property
    def rtf_bare(self) -> float:
        """Simulated seconds per wall second without the telemetry frames (``agvfleet sim``
        builds none unless it records)."""
        wall = self.wall_s - self.spent_s["telemetry"]
        return self.sim_s / wall if wall > 0 else float("inf")

    def per_agv_tick_us(self, part: str) -> float:
        """Wall microseconds of ``part`` per AGV per tick."""
        return 1e6 * self.spent_s[part] / max(self.ticks * self.agvs, 1)


class _Clock(CallTimer):
    """Wall time per part while the wrappers are installed, and how many AGVs drive."""

    def __init__(self) -> None:
        super().__init__(("world", "ctl_step", "fusion_step", "kernel", "traffic", "state",
                          "orders", "dispatcher", "telemetry"))
        self.ticks = 0
        self.driving = 0

    def restart(self) -> None:
        """Forget what was measured so far (the warm-up)."""
        self.clear()
        self.ticks = self.driving = 0

    def wrap_world(self, inner: Callable[..., Any]) -> Callable[..., Any]:
        """The world's step, timed, counting the AGVs that drive after it."""
        timed = self.timed(inner, "world")

        def counted(commands: Any) -> Any:
            result = timed(commands)
            self.ticks += 1
            self.driving += int((abs(result.state.agv_vel[:, 0]) > 0.01).sum())
            return result

        return counted


def _patched(clock: _Clock, runner: Any) -> contextlib.AbstractContextManager[None]:
    """The timing wrappers: classes and modules for the run, the runner's parts on the
    instances."""
    parts: list[tuple[Any, str, str]] = [
        (AgentController, "step", "ctl_step"),
        (AgentController, "state", "state"),
        (AgentController, "on_order", "orders"),
        (AgentController, "on_instant_actions", "orders"),
        (fusion_module.FusionPlanner, "step", "fusion_step"),
        (dwa_module, "dwa_kernel", "kernel"),
        *((runner.dispatcher, name, "dispatcher") for name in ("on_state", "tick", "submit")),
        (runner, "_frame", "telemetry"),
    ]
    if hasattr(runner, "_coordinate"):
        parts.append((runner, "_coordinate", "traffic"))
    return patched([(runner.world, "step", clock.wrap_world),
                    *((owner, name, clock.wrapper(part)) for owner, name, part in parts)])


def measure(site: Site, *, agvs: int, minutes: float, warmup_minutes: float = 2.0,
            seed: int = 1, demand_scale: float | None = None,
            frame_every: int = 10) -> SimCase:
    """One run of ``warmup_minutes + minutes`` simulated minutes with ``agvs`` AGVs, timed
    after the warm-up (whole minutes: the fleet leaves its parking spots and the first
    jobs arrive); ``demand_scale`` multiplies the site's job generators (None: the
    site's own plan)."""
    run_site = site if demand_scale is None else site.with_demand_scale(demand_scale)
    warm_s = 60.0 * round(warmup_minutes)
    runner = FleetRunner(run_site, RunConfig(agvs=agvs, hours=(warm_s + 60.0 * minutes)
                                             / 3600.0, seed=seed, frame_every=frame_every))
    clock = _Clock()
    wall0 = time.perf_counter()
    sim0 = 0.0

    def sink(frame: TelemetryFrame) -> None:
        del frame  # built to be timed, then dropped

    def progress(t: float, end: float) -> None:
        # called once per simulated minute, at the end of a tick
        nonlocal wall0, sim0
        if abs(t - warm_s) < 1e-6:
            clock.restart()
            wall0, sim0 = time.perf_counter(), t

    with _patched(clock, runner):
        wall0 = time.perf_counter()
        result = runner.run(progress=progress, frames=sink)
        wall = time.perf_counter() - wall0
    s = clock.spent
    spent = {"world": s["world"], "controller": s["ctl_step"] - s["fusion_step"],
             "fusion": s["fusion_step"] - s["kernel"], "kernel": s["kernel"],
             "traffic": s["traffic"], "messages": s["state"] + s["orders"],
             "dispatcher": s["dispatcher"], "telemetry": s["telemetry"]}
    spent["runner"] = max(wall - sum(spent.values()), 0.0)
    k = result.kpis
    ticks = clock.ticks
    d = next(iter(runner.controllers.values())).fusion.dwa
    dwa = (f"{d.v_samples} v x {d.w_samples} w = {d.samples} samples, {d.rollout_steps} "
           f"rollout steps of {d.rollout_dt:g} s")
    return SimCase(agvs=agvs, demand_scale=run_site.spec.demand_scale,
                   sim_s=k.sim_seconds - sim0,
                   wall_s=wall, spent_s=spent, ticks=ticks,
                   driving_share=clock.driving / max(ticks * agvs, 1),
                   dwa_share=clock.calls["kernel"] / max(ticks * agvs, 1),
                   jobs_completed=k.jobs_completed, collisions=k.collisions,
                   stuck_events=k.stuck_events, dwa=dwa)


def busy_demand(agvs: int) -> float:
    """The demand scale that gives ``agvs`` AGVs about a full load of work."""
    return max(agvs / _AGVS_PER_DEMAND, 1.0)


def run_bench(site: Site, *, fleet: tuple[int, ...] = (5, 10, 20, 50), minutes: float = 10.0,
              warmup_minutes: float = 2.0, seed: int = 1, frame_every: int = 10,
              default_demand: bool = True,
              out: TextIO | None = None) -> list[SimCase]:
    """One run per fleet size at busy demand, then (``default_demand``) at the site's own;
    each row is printed to ``out`` as soon as it is measured."""
    cases = []
    for busy in (True, False) if default_demand else (True,):
        for n in fleet:
            case = measure(site, agvs=n, minutes=minutes, warmup_minutes=warmup_minutes,
                           seed=seed,
                           demand_scale=busy_demand(n) if busy else None,
                           frame_every=frame_every)
            cases.append(case)
            if out is not None:
                print(format_row(case), file=out, flush=True)
    return cases


def format_header() -> str:
    """The table's column names."""
    parts = "".join(f"{_LABELS[p]:>8}" for p in PARTS)
    return (f"{'AGVs':>4} {'demand':>6} {'RTF':>7} {'bare':>7} {'drive':>6} {'DWA':>5} |"
            f"{parts} {'sum':>7} | {'jobs':>4} {'coll':>4} {'stuck':>5}")


def format_row(c: SimCase) -> str:
    """One run as a table row: us per AGV per tick for each part."""
    us = [c.per_agv_tick_us(p) for p in PARTS]
    parts = "".join(f"{u:8.1f}" for u in us)
    return (f"{c.agvs:>4} {c.demand_scale:>5.2f}x {c.rtf:>6.1f}x {c.rtf_bare:>6.1f}x "
            f"{100 * c.driving_share:>5.0f}%"
            f" {100 * c.dwa_share:>4.0f}% |{parts} {sum(us):7.1f} | {c.jobs_completed:>4} "
            f"{c.collisions:>4} {c.stuck_events:>5}")


def format_table(cases: list[SimCase]) -> str:
    """The whole table."""
    return "\n".join([format_header(), *(format_row(c) for c in cases)])


def report_goal(cases: list[SimCase], out: TextIO) -> bool:
    """Print the goal lines; whether the goal is met.

    The goal is an 8-hour shift of the site in under 10 minutes: >= 60x at
    20 AGVs at the site's own demand (its production plan, what ``agvfleet sim`` runs),
    judged on the RTF with telemetry frames built (the lower of the two). The busy-demand
    run (the plan x AGVs / 4, every AGV driving) is printed beside it as a stress figure,
    not judged."""
    def shift_min(rtf: float) -> float:
        return 8 * 3600 / rtf / 60

    head = f"goal >= {GOAL_RTF:.0f}x real time at {GOAL_AGVS} AGVs"
    own = [c for c in cases if c.agvs == GOAL_AGVS and c.demand_scale == 1.0]
    met = False
    if own:
        rtf = own[0].rtf
        met = rtf >= GOAL_RTF
        print(f"{head} (the site's demand, telemetry frames built): "
              f"{'met' if met else 'MISSED'} ({rtf:.1f}x, {own[0].rtf_bare:.1f}x without "
              f"frames; an 8-hour shift in {shift_min(rtf):.1f} min)", file=out)
    else:
        print(f"{head}: not measured (no run at the site's demand with {GOAL_AGVS} AGVs)",
              file=out)
    busy = [c for c in cases if c.agvs == GOAL_AGVS and c.demand_scale > 1.0]
    if busy:
        rtf = busy[0].rtf
        print(f"  stress, not the goal: busy demand ({busy[0].demand_scale:.0f}x the plan) "
              f"{rtf:.1f}x ({busy[0].rtf_bare:.1f}x without frames; "
              f"{shift_min(rtf):.1f} min a shift)", file=out)
    return met


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``agvfleet bench sim``."""
    parser.add_argument("site", nargs="?", default="printing-factory",
                        help="a site file or bundled site name (default: printing-factory)")
    parser.add_argument("--agvs", type=int, nargs="+", default=[5, 10, 20, 50],
                        help="fleet sizes, one run each (default: 5 10 20 50)")
    parser.add_argument("--duration", dest="minutes", type=_minutes, default="10m",
                        metavar="TIME", help="site time per run, timed: 600s, 10m, 1h")
    parser.add_argument("--warmup-duration", dest="warmup", type=_minutes_or_zero,
                        default="2m", metavar="TIME",
                        help="site time run before the timing starts, in whole minutes")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--frame-every", type=int, default=10,
                        help="build a telemetry frame every N ticks (default 10: 1 per s)")
    parser.add_argument("--busy-only", action="store_true",
                        help="skip the runs at the site's own demand")
    add_json_argument(parser)
    # The recording-cost section lives in its own module.
    add_record_arguments(parser)


def _minutes(text: str) -> float:
    """A duration option's value in minutes."""
    return duration_arg(text) / 60.0


def _minutes_or_zero(text: str) -> float:
    return duration_or_zero_arg(text) / 60.0


def run(args: argparse.Namespace, out: TextIO = sys.stdout) -> int:
    """Run the benchmark from parsed options; exit status 0 (the goal is reported)."""
    if getattr(args, "record", False):
        return run_record(args, out)
    if any(n < 1 for n in args.agvs):
        raise ValueError(f"--agvs must be >= 1, got {args.agvs}")
    if args.frame_every < 1:
        raise ValueError(f"--frame-every must be >= 1, got {args.frame_every}")
    site = load_site(args.site)
    too_many = [n for n in args.agvs if n > len(site.agvs)]
    if too_many:
        raise ValueError(f"site {site.name!r} has {len(site.agvs)} AGVs; asked for {too_many}")
    print(f"agvfleet bench sim: {site.name}, {args.minutes:g} simulated min per run timed "
          f"after {round(args.warmup)} min of warm-up, seed {args.seed}, 0.1 s ticks;", file=out)
    print("busy demand = the site's plan x AGVs / 4; jobs, coll, stuck: whole run", file=out)
    print("RTF: simulated s per wall s (bare: without telemetry frames); drive: AGV ticks "
          "with |v| > 0.01 m/s; DWA: AGV ticks that ran the DWA; parts in us per AGV per "
          "tick:", file=out)
    print("world = World.step, ctl = controllers' own work, fusion = fusion planner Python "
          "(replans included), DWA = compiled kernel,", file=out)
    print("traffic = coordination layer, msgs = VDA 5050 states and orders, disp = dispatcher, "
          "telem = telemetry frames, runner = the rest", file=out)
    print(format_header(), file=out, flush=True)
    cases = run_bench(site, fleet=tuple(args.agvs), minutes=args.minutes,
                      warmup_minutes=args.warmup, seed=args.seed,
                      frame_every=args.frame_every, default_demand=not args.busy_only,
                      out=out)
    if cases:
        print(f"DWA per AGV step: {cases[0].dwa}", file=out)
    met = report_goal(cases, out)
    if args.json is not None:
        write_json(args.json, NAME, args, {
            "site": site.name, "minutes": args.minutes, "warmup_minutes": round(args.warmup),
            "seed": args.seed, "goal_rtf": GOAL_RTF, "goal_agvs": GOAL_AGVS, "goal_met": met,
            "dwa": cases[0].dwa if cases else "",
            "cases": [{"agvs": c.agvs, "demand_scale": c.demand_scale, "rtf": c.rtf,
                       "rtf_bare": c.rtf_bare, "sim_s": c.sim_s, "wall_s": c.wall_s,
                       "driving_share": c.driving_share, "dwa_share": c.dwa_share,
                       "us_per_agv_tick": {p: c.per_agv_tick_us(p) for p in PARTS},
                       "jobs_completed": c.jobs_completed, "collisions": c.collisions,
                       "stuck_events": c.stuck_events} for c in cases]})
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(prog="python -m agvfleet.bench.sim", description=DESCRIPTION)
    add_arguments(p)
    sys.exit(run(p.parse_args()))
