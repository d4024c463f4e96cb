"""Where one control period of an agent spends its time.

Run by hand: ``python -m agvfleet.devtools.step_timing``.

Runs ``n`` controllers on the bundled printing factory in the simulated world,
each with a transport job between stations drawn from a seeded generator, and
times every :meth:`~agents.controller.AgentController.step` in four nested
layers: the controller's own work, the fusion planner around the DWA, the DWA's
Python wrapper, and the compiled DWA kernel. The nested layers are timed by
wrapping them for the run (:mod:`agvfleet.devtools.timers`); nothing is timed in
tests. Figures are per AGV per period, in microseconds; the fleet
simulator's budget at 20 AGVs and 60x real time is about 80 us for all of it.

Example: ``python -m agvfleet.devtools.step_timing --agvs 20 --duration 60s``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import dataclass
from typing import TextIO

import numpy as np

import planner.dwa as dwa_module
import planner.fusion as fusion_module
from agents.controller import AgentController
from agents.known_map import KnownMap
from agents.observation import Peers
from agvfleet.commands.durations import duration_arg
from agvfleet.devtools.timers import CallTimer, patched
from fleet.protocol import HeaderCounter, Subtopic, Waypoint, site_timestamp, transport_order
from fleet.site import load_site
from sim.world import World

__all__ = ["StepTiming", "main", "measure"]

_LAYERS = ("step", "fusion", "dwa_step", "kernel")


@dataclass(frozen=True)
class StepTiming:
    """Medians and means (us per AGV step) of each layer's own time, and the run's size."""

    agvs: int
    steps: int
    median_us: dict[str, float]
    mean_us: dict[str, float]


def measure(*, agvs: int = 20, seconds: float = 60.0, seed: int = 1) -> StepTiming:
    """Run the fleet for ``seconds`` of site time and time every controller step."""
    site = load_site("printing-factory")
    world = World(site, agvs=agvs)
    step = world.reset(seed=seed)
    rng = np.random.default_rng(seed)
    radius = world.agv_configs[0].radius_m
    known = KnownMap.build(world.static_grid, radius_m=radius)
    stations = [s for s in site.stations if s.service_s is not None]
    headers = HeaderCounter()
    ctls: dict[str, AgentController] = {}
    for agv in world.agv_configs:
        ctl = AgentController(grid=world.static_grid, agv=agv, map_id="site",
                              known_map=known if abs(agv.radius_m - radius) < 1e-12 else None)
        pick, drop = rng.choice(len(stations), size=2, replace=False)
        x, y, _ = step.agvs[agv.id].pose
        a, b = stations[int(pick)], stations[int(drop)]
        order = transport_order(
            headers.header("agvfleet", agv.id, Subtopic.ORDER, site_timestamp(0.0)),
            order_id=f"{agv.id}-job", start=Waypoint("start", x, y),
            pickup=Waypoint(a.name, a.pose.x, a.pose.y, a.pose.theta), pickup_kind=a.kind,
            dropoff=Waypoint(b.name, b.pose.x, b.pose.y, b.pose.theta), dropoff_kind=b.kind,
            map_id="site", load_type="pallet")
        ctl.on_order(order, 0.0)
        ctls[agv.id] = ctl
    per_layer: dict[str, list[float]] = {k: [] for k in _LAYERS}
    timer = CallTimer(_LAYERS)
    spent = timer.spent
    with patched([(fusion_module.FusionPlanner, "step", timer.wrapper("fusion")),
                  (fusion_module, "dwa_step", timer.wrapper("dwa_step")),
                  (dwa_module, "dwa_kernel", timer.wrapper("kernel"))]):
        for _ in range(round(seconds / world.dt)):
            s = step.state
            peers = Peers.from_arrays(s.agv_ids, s.agv_pose, s.agv_vel, s.agv_radius)
            commands = {}
            for serial, ctl in ctls.items():
                for k in spent:
                    spent[k] = 0.0
                t0 = time.perf_counter()
                commands[serial] = ctl.step(step.t, step.agvs[serial], peers)
                spent["step"] = time.perf_counter() - t0
                # each layer's own time: what it took minus what it called
                per_layer["step"].append(spent["step"] - spent["fusion"])
                per_layer["fusion"].append(spent["fusion"] - spent["dwa_step"])
                per_layer["dwa_step"].append(spent["dwa_step"] - spent["kernel"])
                per_layer["kernel"].append(spent["kernel"])
            step = world.step(commands)
    us = {k: [v * 1e6 for v in vals] for k, vals in per_layer.items()}
    return StepTiming(agvs=agvs, steps=len(us["step"]),
                      median_us={k: statistics.median(v) for k, v in us.items()},
                      mean_us={k: statistics.fmean(v) for k, v in us.items()})


def main(argv: list[str] | None = None, out: TextIO = sys.stdout) -> int:
    """Print the per-layer figures of one run."""
    parser = argparse.ArgumentParser(prog="python -m agvfleet.devtools.step_timing",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--agvs", type=int, default=20)
    parser.add_argument("--duration", type=duration_arg, default="60s", metavar="TIME",
                        help="site time to run (default 60s)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    r = measure(agvs=args.agvs, seconds=args.duration, seed=args.seed)
    names = {"step": "controller (own work)", "fusion": "fusion planner around the DWA",
             "dwa_step": "dwa_step wrapper", "kernel": "DWA kernel (compiled)"}
    print(f"{r.agvs} AGVs, {r.steps} controller steps; us per AGV step (own time)", file=out)
    print(f"{'layer':32s} {'median':>8s} {'mean':>8s}", file=out)
    for k in _LAYERS:
        print(f"{names[k]:32s} {r.median_us[k]:8.1f} {r.mean_us[k]:8.1f}", file=out)
    total_med = sum(r.median_us.values())
    total_mean = sum(r.mean_us.values())
    print(f"{'sum':32s} {total_med:8.1f} {total_mean:8.1f}", file=out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
