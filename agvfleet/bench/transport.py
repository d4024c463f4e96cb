"""``agvfleet bench transport``: what the dispatcher service takes in, at what cost, how fast.

From one run on loopback (router, dispatcher and a load generator as separate processes):

- **ingest**: VDA 5050 states per second the dispatcher takes in (validated, fed to the
  Dispatcher) while :mod:`agvfleet.bench.state_load` publishes ``--agvs`` x ``--rate`` of them,
  and the share of one core the dispatcher process uses meanwhile (its user + system CPU
  time from ``/proc``, over the wall time of the window). Goal: 100 AGVs x 10 Hz with under
  half a core.
- **submit -> order**: from just before a job-API submission leaves this process to the
  arrival here of the order the dispatcher sends for it (a subscriber on every AGV's
  order topic), p50 and p99, measured during the same window. Goal: p99 under 20 ms. The
  dispatcher runs as a site runs it, with its default round period: a submission's round
  runs at once whatever the period (which paces the rounds the AGVs' states call for).

The peer is the floor under the latency: a bare zenoh query round trip through the same
router to a queryable that answers at once.

    agvfleet bench transport                          # 100 AGVs x 10 Hz, 20 s window
    agvfleet bench transport --agvs 50 --rate 20 --window 10
    agvfleet bench transport --mqtt --rate 1          # vendor AGVs over an MQTT broker

With ``--mqtt`` the AGVs are vendor AGVs on an MQTT broker started on loopback (Mosquitto,
or amqtt without it; anonymous: the bench measures throughput, not logins): the load
(:mod:`agvfleet.bench.mqtt_load`) publishes their states there, the dispatcher takes them in
through its MQTT link (``--mqtt --vendor N``), and the orders are caught on the broker.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np
import yaml
import zenoh

from agvfleet.bench.jsonout import add_json_argument, write_json
from agvfleet.bench.state_load import bench_serials
from agvfleet.broker import broker_url, start_broker, write_broker_files
from agvfleet.commands.durations import duration_arg, duration_or_zero_arg
from agvfleet.launch import Launcher, free_endpoint, free_port
from fleet.protocol import JobSubmit, JobSubmitReply, Order, jobs_submit_key
from fleet.runtime.process import node_session
from fleet.runtime.simwire import DispatcherReport, report_key
from fleet.site import SITES_DIR, load_site
from fleet.transport import QueryError, query_json, subscribe_json, undeclare
from fleet.transport.mqtt import MqttClient, parse_broker_url

__all__ = ["add_arguments", "run"]

P99_GOAL_MS = 20.0
CORE_GOAL = 0.5
# The load the CPU goal is set for, states per s: 100 AGVs x 10 Hz.
GOAL_LOAD = 1000.0
# Jobs between stations of the bundled site, drawn in turn.
_ROUTES = (("CUT-out", "FOLD-in"), ("FG1", "DOCK1"), ("RS3", "P3-feed"), ("BIND-out", "FG2"),
           ("P1-delivery", "CUT-in"), ("FOLD-out", "BIND-in"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The benchmark's options."""
    parser.add_argument("--agvs", type=int, default=100, help="simulated AGVs (default 100)")
    parser.add_argument("--rate", type=float, default=10.0, help="states per AGV per s")
    parser.add_argument("--duration", dest="window", type=duration_arg, default="20s",
                        metavar="TIME", help="the measured window, wall time")
    parser.add_argument("--warmup-duration", dest="warmup", type=duration_or_zero_arg,
                        default="4s", metavar="TIME", help="wall time before the window")
    parser.add_argument("--jobs-every", type=duration_arg, default="200ms", metavar="TIME",
                        help="one job submitted this often in the window, wall time")
    parser.add_argument("--mqtt", action="store_true",
                        help="vendor AGVs over an MQTT broker instead of agents over zenoh")
    add_json_argument(parser)


def _bench_site(folder: Path, agvs: int) -> Path:
    """The bundled site with ``agvs`` AGVs (ids of :func:`bench_serials`), written there.

    They start on free cells at least 1.5 m apart, 0.7 m clear of any wall, scanning the map
    row by row (no two AGVs may start at one place)."""
    source = SITES_DIR / "printing-factory.yaml"
    data = yaml.safe_load(source.read_text(encoding="utf-8"))
    grid = load_site(source).grid
    picked: list[tuple[float, float]] = []
    for cy, cx in zip(*np.nonzero(~grid.blocked), strict=True):
        if len(picked) == agvs:
            break
        x, y = grid.cell_to_world(int(cx), int(cy))
        if grid.clearance_at(x, y) >= 0.7 and all(
                (x - px) ** 2 + (y - py) ** 2 >= 1.5 ** 2 for px, py in picked):
            picked.append((x, y))
    data["name"] = "bench-transport"
    data["map"] = str(SITES_DIR / data["map"])
    data["fleet"]["agvs"] = [{"id": serial, "start": [x, y, 0.0]}
                             for serial, (x, y) in zip(bench_serials(agvs), picked, strict=True)]
    path = folder / "bench-transport.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its threads so far, s (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


class _Orders:
    """When each job's first order arrives here (perf_counter s)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.arrived: dict[str, float] = {}

    def on_order(self, key: str, order: Order) -> None:
        now = time.perf_counter()
        job_id = order.order_id.rsplit("-", 1)[0]
        with self.lock:
            self.arrived.setdefault(job_id, now)

    def on_mqtt_order(self, topic: str, payload: bytes) -> None:
        now = time.perf_counter()
        try:
            order_id = str(json.loads(payload)["orderId"])
        except (ValueError, KeyError, TypeError):
            return
        with self.lock:
            self.arrived.setdefault(order_id.rsplit("-", 1)[0], now)


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _query_floor(session: zenoh.Session, samples: int = 200) -> list[float]:
    """Round trips (ms) of a bare query to a queryable in this process, via the router."""
    def answer(query: zenoh.Query) -> None:
        with query:
            query.reply("bench/echo", b"{}")

    queryable = session.declare_queryable("bench/echo", answer)
    try:
        times = []
        for _ in range(samples):
            t0 = time.perf_counter()
            for _reply in session.get("bench/echo", timeout=2.0):
                pass
            times.append(1000 * (time.perf_counter() - t0))
        return times
    finally:
        undeclare(queryable)


def run(args: argparse.Namespace, out: TextIO = sys.stdout) -> int:
    """Run the benchmark and print its figures and goals; exit status 0."""
    with tempfile.TemporaryDirectory(prefix="agvfleet-bench-") as tmp:
        folder = Path(tmp)
        site = _bench_site(folder, args.agvs)
        endpoint = free_endpoint()
        with Launcher(folder / "logs") as launcher:
            launcher.start("router", ["router", "--listen", endpoint],
                           ready=r"ready: zenoh router")
            mqtt: list[str] = []
            broker_at = ""
            if args.mqtt:
                files = write_broker_files(folder / "broker", port=free_port(), users=None,
                                           acl=None)
                launcher.log_dir.mkdir(parents=True, exist_ok=True)
                launcher.processes.append(start_broker(files, launcher.log_dir / "broker.log"))
                broker_at = broker_url(files)
                mqtt = ["--mqtt", broker_at, "--vendor", str(args.agvs),
                        "--vendor-manufacturer", "agvfleet"]
            dispatcher = launcher.start(
                "dispatcher", ["dispatcher", str(site), "--clock", "wall",
                               "--agvs", str(args.agvs),
                               "--store", str(folder / "jobs.db"), "--connect", endpoint,
                               *mqtt],
                ready=r"ready: dispatcher", ready_timeout_s=120.0)
            duration = args.warmup + _FLOWING_S + args.window + 5.0   # stopped at the end
            source = (["agvfleet.bench.mqtt_load", "--broker", broker_at] if args.mqtt
                      else ["agvfleet.bench.state_load", "--connect", endpoint])
            load = subprocess.Popen(
                [sys.executable, "-m", *source,
                 "--site", str(site), "--agvs", str(args.agvs), "--rate", str(args.rate),
                 "--duration", str(duration)],
                stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
            try:
                figures = _measure(args, endpoint, dispatcher.popen.pid, broker_at)
            finally:
                load.terminate()
                load.wait(30)
    _report(args, figures, out)
    if args.json is not None:
        write_json(args.json, "transport", args, _figures_json(args, figures))
    return 0


@dataclass(frozen=True)
class _Figures:
    """What one run measured (rates per wall s, times in ms)."""

    ingested_per_s: float     # processed, and superseded by a later state of the same AGV
    superseded_per_s: float
    dropped: int
    cpu_share: float
    latencies_ms: list[float]
    submitted: int
    floor_ms: list[float]
    wall_s: float


def _measure(args: argparse.Namespace, endpoint: str, pid: int, broker: str = "") -> _Figures:
    orders = _Orders()
    submitted: dict[str, float] = {}
    with contextlib.ExitStack() as stack:
        session = stack.enter_context(node_session(connect=[endpoint], config_file=None,
                                                   name="bench"))
        if broker:
            catcher = MqttClient(parse_broker_url(broker), client_id="bench-orders")
            catcher.subscribe("uagv/v2/+/+/order", orders.on_mqtt_order)
            catcher.connect(timeout_s=10.0)
            stack.callback(catcher.close)
        else:
            stack.enter_context(subscribe_json(session, "uagv/v2/*/*/order", Order,
                                               orders.on_order, name="bench"))
        floor = _query_floor(session)
        time.sleep(args.warmup)
        site = "bench-transport"
        first = _flowing(session, site)
        cpu0, wall0 = _cpu_seconds(pid), time.perf_counter()
        k = 0
        while time.perf_counter() - wall0 < args.window:
            pickup, dropoff = _ROUTES[k % len(_ROUTES)]
            job = JobSubmit.model_validate({"pickup": pickup, "dropoff": dropoff,
                                            "client_id": f"bench-{k}",
                                            "load": {"mass_kg": 300.0}})
            t0 = time.perf_counter()
            try:
                reply = query_json(session, jobs_submit_key(site), JobSubmitReply,
                                   request=job.to_json(), timeout_s=5.0,
                                   service="the dispatcher")
            except QueryError:
                k += 1                       # an overloaded dispatcher: counted as not sent
                continue
            if reply.job_id is not None:
                submitted[reply.job_id] = t0
            k += 1
            time.sleep(max(args.jobs_every - (time.perf_counter() - t0), 0.0))
        cpu1, wall1 = _cpu_seconds(pid), time.perf_counter()
        last: DispatcherReport = query_json(session, report_key(site), DispatcherReport,
                                             service="the dispatcher")
        time.sleep(0.5)  # the last orders on their way
    with orders.lock:
        latencies = [1000 * (orders.arrived[j] - t) for j, t in submitted.items()
                     if j in orders.arrived]
    wall = wall1 - wall0
    superseded = last.states_superseded - first.states_superseded
    return _Figures(ingested_per_s=(last.states_ingested - first.states_ingested
                                    + superseded) / wall,
                    superseded_per_s=superseded / wall,
                    dropped=last.states_dropped - first.states_dropped,
                    cpu_share=(cpu1 - cpu0) / wall, latencies_ms=latencies,
                    submitted=len(submitted), floor_ms=floor, wall_s=wall)


# Bound on the load generator's first states reaching the dispatcher after the warm-up, s
# (its interpreter and imports on a busy machine).
_FLOWING_S = 60.0


def _flowing(session: zenoh.Session, site: str) -> DispatcherReport:
    """The dispatcher's report once it has taken in a state: the window starts with the load
    flowing, however slowly the load generator started. RuntimeError past the bound."""
    deadline = time.monotonic() + _FLOWING_S
    while True:
        report: DispatcherReport = query_json(session, report_key(site), DispatcherReport,
                                              service="the dispatcher")
        if report.states_ingested + report.states_superseded + report.states_dropped > 0:
            return report
        if time.monotonic() > deadline:
            raise RuntimeError(f"no state reached the dispatcher within {_FLOWING_S:g} s of "
                               "the warm-up: is the load generator running?")
        time.sleep(0.2)


def _met(ok: bool) -> str:
    return "met" if ok else "MISSED"


def _figures_json(args: argparse.Namespace, f: _Figures) -> dict[str, object]:
    """The printed figures as a JSON-ready mapping (rates per wall s, times in ms)."""
    offered = args.agvs * args.rate
    lat, floor = f.latencies_ms, f.floor_ms
    p99 = _percentile(lat, 99)
    return {
        "agvs": args.agvs, "rate_hz": args.rate, "offered_per_s": offered,
        "transport": "mqtt" if args.mqtt else "zenoh",
        "window_s": f.wall_s, "ingested_per_s": f.ingested_per_s,
        "superseded_per_s": f.superseded_per_s, "dropped": f.dropped,
        "cpu_share": f.cpu_share, "latency_n": len(lat), "submitted": f.submitted,
        "latency_p50_ms": _percentile(lat, 50), "latency_p99_ms": p99,
        "latency_mean_ms": statistics.fmean(lat) if lat else None,
        "latency_max_ms": max(lat) if lat else None,
        "floor_p50_ms": _percentile(floor, 50), "floor_p99_ms": _percentile(floor, 99),
        "goals": {"cpu_share": CORE_GOAL, "p99_ms": P99_GOAL_MS,
                  "cpu_met": f.cpu_share < CORE_GOAL and f.ingested_per_s >= 0.95 * offered,
                  "cpu_goal_load": offered == GOAL_LOAD,
                  "p99_met": p99 < P99_GOAL_MS},
    }


def _report(args: argparse.Namespace, f: _Figures, out: TextIO) -> None:
    lat, floor = f.latencies_ms, f.floor_ms
    rate, share = f.ingested_per_s, f.cpu_share
    offered = args.agvs * args.rate
    p50, p99 = _percentile(lat, 50), _percentile(lat, 99)
    f50, f99 = _percentile(floor, 50), _percentile(floor, 99)
    over = "MQTT (vendor AGVs)" if args.mqtt else "zenoh"
    print(f"bench transport: {args.agvs} AGVs x {args.rate:g} Hz of VDA 5050 states "
          f"({offered:.0f} per s offered) over {over}, {f.wall_s:.0f} s window, loopback",
          file=out)
    merged = (f", {f.superseded_per_s:.0f} of them superseded by a later state of their AGV"
              if f.superseded_per_s else "")
    print(f"  states ingested by the dispatcher  {rate:8.0f} per s  "
          f"({rate / offered:.2f}x the offered load{merged}; {f.dropped} dropped)", file=out)
    verdict = (_met(share < CORE_GOAL and rate >= 0.95 * offered) if offered == GOAL_LOAD
               else f"not this load ({offered:.0f} per s offered)")
    print(f"  dispatcher CPU                     {share:8.2f} core   "
          f"goal < {CORE_GOAL} core at 100 x 10 Hz: {verdict}", file=out)
    print(f"  submit -> order (n={len(lat)} of {f.submitted})  p50 {p50:6.2f} ms  "
          f"p99 {p99:6.2f} ms   goal p99 < {P99_GOAL_MS:g} ms: {_met(p99 < P99_GOAL_MS)}",
          file=out)
    print(f"  peer: bare zenoh query round trip  p50 {f50:6.2f} ms  p99 {f99:6.2f} ms   "
          f"(submit -> order is {p50 / f50:.1f}x it at p50)", file=out)
    if lat:
        print(f"  latency mean {statistics.fmean(lat):.2f} ms, max {max(lat):.2f} ms",
              file=out)
