"""Benchmarks behind ``agvfleet bench NAME``: figures side by side with named peers.

A benchmark is a module ``agvfleet.bench.<name>`` that defines

* ``add_arguments(parser)``: its options, on an ``argparse.ArgumentParser``;
* ``run(args, out=sys.stdout) -> int``: run from the parsed options, print the
  figures and the goals (met or missed) to ``out``, return the exit status.

and is registered by one line in :data:`BENCHMARKS` below (name, module,
one-line description). Modules are imported only when their benchmark runs,
so a heavy peer (networkx graphs, pyastar2d) never slows the other commands.
Speed goals are checked here, never in tests.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType

__all__ = ["BENCHMARKS", "Benchmark", "find", "load"]


@dataclass(frozen=True)
class Benchmark:
    """One entry of the registry."""

    name: str
    module: str
    description: str


#: Every benchmark, in the order ``agvfleet bench --help`` lists them.
BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark("planner", "agvfleet.bench.planner",
              "A* per query on MovingAI and a ROS warehouse map vs networkx and pyastar2d; "
              "improved A* vs classic"),
    Benchmark("dwa", "agvfleet.bench.dwa",
              "one DWA control step: compiled pass vs per-trajectory Python loop"),
    Benchmark("transport", "agvfleet.bench.transport",
              "dispatcher over zenoh: states ingested per s and CPU at 100 AGVs x 10 Hz, "
              "job submit -> order latency p50/p99"),
    Benchmark("api", "agvfleet.bench.api",
              "HTTP API at 100 AGVs reporting: GET AGV list and one job p50/p99, submit -> "
              "order p99 over HTTP, the round time with 20 event-stream clients"),
    Benchmark("sim", "agvfleet.bench.sim",
              "fleet simulator: real-time factor at 5-50 AGVs and where the time goes"),
    Benchmark("fleet", "agvfleet.bench.fleet",
              "throughput, lead time and utilisation against fleet size, with and without "
              "traffic coordination, on both bundled sites"),
    Benchmark("observers", "agvfleet.bench.observers",
              "a lockstep fleet alone and beside a slow and a hung outside subscriber: "
              "digest, KPIs and wall time, ten rounds"),
)


def find(name: str) -> Benchmark:
    """The registered benchmark called ``name``; KeyError lists the known ones."""
    for bench in BENCHMARKS:
        if bench.name == name:
            return bench
    known = ", ".join(b.name for b in BENCHMARKS)
    raise KeyError(f"unknown benchmark {name!r}; known: {known}")


def load(name: str) -> ModuleType:
    """Import the module of benchmark ``name``."""
    return importlib.import_module(find(name).module)
