"""``agvfleet bench api``: the HTTP API's answer times, and what it costs the dispatcher.

From one run on loopback (router, dispatcher, a load generator of ``--agvs`` AGVs' states
and ``agvfleet api`` as separate processes, as in ``agvfleet bench transport``):

- **GET** of the AGV list and of one job, one after another over a kept-alive
  connection: p50 and p99. Goal: p99 under 10 ms.
- **submit -> order over HTTP**: from just before a POST /api/v1/jobs leaves this process
  to the arrival here of the order the dispatcher sends for the job (a zenoh subscriber on
  every AGV's order topic), p50 and p99. Goal: p99 under 30 ms. The dispatcher runs with
  its default round period, as a site runs it (a submission's round runs at once).
- **event-stream clients**: the dispatcher's mean round time (wall time of its ticks, from
  its report's ``ticks`` and ``tick_us``) over windows with no client and windows with
  ``--sse-clients`` clients reading the event stream, in turn (``--pairs`` of each, their
  means compared), a job submitted over HTTP every 0.5 s in all. Goal: no more than 10 %
  higher. On a machine with fewer cores than processes the clients' CPU is the
  dispatcher's too: say how loaded it was. The CPU of
  the API process, of the dispatcher and of this process (its clients) over each window
  (% of one core) tell what the clients cost the API, what they cost themselves, and what
  is left of the dispatcher's share.

    agvfleet bench api                            # 100 AGVs x 10 Hz
    agvfleet bench api --agvs 50 --window 10 --json api.json

Wall seconds and milliseconds.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import httpx
import numpy as np

from agvfleet.bench.jsonout import add_json_argument, write_json
from agvfleet.bench.transport import _bench_site, _cpu_seconds, _Orders
from agvfleet.cli import UserError
from agvfleet.launch import Launcher, free_endpoint, free_port
from fleet.protocol import Order
from fleet.runtime.process import node_session
from fleet.runtime.simwire import DispatcherReport, report_key
from fleet.transport import query_json, subscribe_json

__all__ = ["add_arguments", "run"]

GET_P99_GOAL_MS = 10.0
SUBMIT_P99_GOAL_MS = 30.0
ROUND_RISE_GOAL = 0.10
_SITE = "bench-transport"
_TOKEN = "bench-operator-token-0123456789"
_ROUTES = (("CUT-out", "FOLD-in"), ("FG1", "DOCK1"), ("RS3", "P3-feed"), ("BIND-out", "FG2"),
           ("P1-delivery", "CUT-in"), ("FOLD-out", "BIND-in"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The benchmark's options."""
    parser.add_argument("--agvs", type=int, default=100, help="simulated AGVs (default 100)")
    parser.add_argument("--rate", type=float, default=10.0, help="states per AGV per s")
    parser.add_argument("--gets", type=int, default=300, help="GETs of each kind (default 300)")
    parser.add_argument("--jobs", type=int, default=60, help="jobs submitted (default 60)")
    parser.add_argument("--jobs-every", type=float, default=0.2, metavar="S",
                        help="one job every S wall seconds (default 0.2)")
    parser.add_argument("--sse-clients", type=int, default=20, help="event-stream clients")
    parser.add_argument("--window", type=float, default=15.0,
                        help="wall seconds of each round-time window (default 15)")
    parser.add_argument("--pairs", type=int, default=2,
                        help="round-time windows alone and with the clients, in turn "
                             "(default: 2)")
    parser.add_argument("--warmup", type=float, default=5.0, help="wall seconds before it")
    add_json_argument(parser)


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


@dataclass(frozen=True)
class _Figures:
    agv_list_ms: list[float]
    job_ms: list[float]
    refused: dict[str, int]
    submit_ms: list[float]
    submitted: int
    round_alone_ms: float
    round_with_sse_ms: float
    sse_connected: int
    sse_events: int
    agvs_listed: int
    cpu_alone: dict[str, float]        # process -> % of one core over the window
    cpu_with_sse: dict[str, float]


def run(args: argparse.Namespace, out: TextIO = sys.stdout) -> int:
    """Run the benchmark and print its figures and goals; exit status 0."""
    if args.pairs < 1:
        raise UserError(f"--pairs must be at least 1, got {args.pairs}")
    with tempfile.TemporaryDirectory(prefix="agvfleet-bench-") as tmp:
        folder = Path(tmp)
        site = _bench_site(folder, args.agvs)
        tokens = folder / "tokens.txt"
        tokens.write_text(f"bench:operator:{_TOKEN}\n")
        endpoint = free_endpoint()
        port = free_port()
        duration = (args.warmup + 2 * args.pairs * (args.window + 2.0)
                    + args.jobs * args.jobs_every + 120.0)
        with Launcher(folder / "logs") as launcher:
            launcher.start("router", ["router", "--listen", endpoint],
                           ready=r"ready: zenoh router")
            launcher.start("dispatcher", ["dispatcher", str(site), "--clock", "wall",
                                          "--agvs", str(args.agvs),
                                          "--store", str(folder / "jobs.db"),
                                          "--connect", endpoint],
                           ready=r"ready: dispatcher", ready_timeout_s=120.0)
            load = subprocess.Popen(
                [sys.executable, "-m", "agvfleet.bench.state_load", "--connect", endpoint,
                 "--site", str(site), "--agvs", str(args.agvs), "--rate", str(args.rate),
                 "--duration", str(duration)],
                stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
            try:
                launcher.start("api", ["api", str(site), "--tokens", str(tokens), "--port",
                                       str(port), "--connect", endpoint],
                               ready=r"ready: api", ready_timeout_s=120.0)
                pids = {p.name: p.popen.pid for p in launcher.processes
                        if p.name in ("dispatcher", "api")}
                pids["bench"] = os.getpid()     # this process: its HTTP and stream clients
                figures = _measure(args, endpoint, f"http://127.0.0.1:{port}", pids)
            finally:
                load.terminate()
                load.wait(30)
    _report(args, figures, out)
    if args.json is not None:
        write_json(args.json, "api", args, _figures_json(figures))
    return 0


def _timed(client: httpx.Client, path: str, count: int) -> tuple[list[float], dict[str, int]]:
    """Times (ms) of the answered GETs, and how many were refused, by problem code."""
    times = []
    refused: dict[str, int] = {}
    for _ in range(count):
        t0 = time.perf_counter()
        response = client.get(path)
        if response.status_code == 200:
            times.append(1000 * (time.perf_counter() - t0))
        else:
            code = str(response.json().get("code", response.status_code))
            refused[code] = refused.get(code, 0) + 1
    return times, refused


def _round_ms(session: Any, window: float,
              pids: dict[str, int]) -> tuple[float, dict[str, float]]:
    """The dispatcher's mean tick wall time (ms) over ``window`` s from now, and the CPU of
    each process of ``pids`` over it (% of one core)."""
    first: DispatcherReport = query_json(session, report_key(_SITE), DispatcherReport,
                                          service="the dispatcher")
    cpu0, wall0 = {n: _cpu_seconds(pid) for n, pid in pids.items()}, time.perf_counter()
    time.sleep(window)
    cpu1, wall1 = {n: _cpu_seconds(pid) for n, pid in pids.items()}, time.perf_counter()
    last: DispatcherReport = query_json(session, report_key(_SITE), DispatcherReport,
                                         service="the dispatcher")
    ticks = last.counters.get("ticks", 0) - first.counters.get("ticks", 0)
    spent = last.counters.get("tick_us", 0) - first.counters.get("tick_us", 0)
    cpu = {n: 100 * (cpu1[n] - cpu0[n]) / (wall1 - wall0) for n in pids}
    return (spent / ticks / 1000 if ticks else float("nan")), cpu


class _Listeners:
    """``count`` event-stream clients, each in a thread reading until told to stop."""

    def __init__(self, base_url: str, count: int) -> None:
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.connected = 0
        self.events = 0
        self.threads = [threading.Thread(target=self._listen, args=(base_url,), daemon=True)
                        for _ in range(count)]

    def _listen(self, base_url: str) -> None:
        headers = {"Authorization": f"Bearer {_TOKEN}"}
        with httpx.Client(base_url=base_url, headers=headers, timeout=30.0) as client, \
                client.stream("GET", "/api/v1/events") as response:
            with self.lock:
                self.connected += response.status_code == 200
            for line in response.iter_lines():
                if line.startswith("event: "):
                    with self.lock:
                        self.events += 1
                if self.stop.is_set():
                    return

    def __enter__(self) -> _Listeners:
        for thread in self.threads:
            thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for thread in self.threads:
            thread.join(timeout=35.0)


class _Feeder:
    """A job submitted over HTTP every ``every`` s while it runs (keys from ``first``)."""

    def __init__(self, base_url: str, *, first: int, every: float = 0.5) -> None:
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._feed, args=(base_url, first, every),
                                       daemon=True)

    def _feed(self, base_url: str, first: int, every: float) -> None:
        headers = {"Authorization": f"Bearer {_TOKEN}"}
        with httpx.Client(base_url=base_url, headers=headers, timeout=30.0) as client:
            k = first
            while not self.stop.wait(every):
                pickup, dropoff = _ROUTES[k % len(_ROUTES)]
                client.post("/api/v1/jobs", json={"pickup": pickup, "dropoff": dropoff,
                                                  "load": {"mass_kg": 300.0}},
                            headers={"Idempotency-Key": f"bench-{k}"})
                k += 1

    def __enter__(self) -> _Feeder:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=35.0)


def _measure(args: argparse.Namespace, endpoint: str, base_url: str,
             pids: dict[str, int]) -> _Figures:
    orders = _Orders()
    submitted: dict[str, float] = {}
    headers = {"Authorization": f"Bearer {_TOKEN}"}
    with node_session(connect=[endpoint], config_file=None, name="bench") as session, \
            subscribe_json(session, "uagv/v2/*/*/order", Order, orders.on_order,
                           name="bench"), \
            httpx.Client(base_url=base_url, headers=headers, timeout=30.0) as http:
        time.sleep(args.warmup)
        for k in range(args.jobs):
            pickup, dropoff = _ROUTES[k % len(_ROUTES)]
            body = {"pickup": pickup, "dropoff": dropoff, "load": {"mass_kg": 300.0}}
            t0 = time.perf_counter()
            response = http.post("/api/v1/jobs", json=body,
                                 headers={"Idempotency-Key": f"bench-{k}"})
            if response.status_code == 201:
                submitted[response.json()["id"]] = t0
            time.sleep(max(args.jobs_every - (time.perf_counter() - t0), 0.0))
        time.sleep(0.5)        # the last orders on their way
        job_id = next(iter(submitted), "job-000001")
        agv_list, agv_refused = _timed(http, "/api/v1/agvs", args.gets)
        listed = http.get("/api/v1/agvs")
        agvs_listed = len(listed.json()) if listed.status_code == 200 else 0
        job, job_refused = _timed(http, f"/api/v1/jobs/{job_id}", args.gets)
        # the same work in both windows: a job every 0.5 s, over HTTP
        # windows alone and with the clients in turn, so that a drift of the machine's
        # load (the two cores are shared by every process of the bench) falls on both
        alone: list[tuple[float, dict[str, float]]] = []
        with_sse: list[tuple[float, dict[str, float]]] = []
        connected, events = args.sse_clients, 0
        with _Feeder(base_url, first=args.jobs):
            for _ in range(args.pairs):
                alone.append(_round_ms(session, args.window, pids))
                with _Listeners(base_url, args.sse_clients) as listeners:
                    time.sleep(2.0)    # every client connected and past its first snapshot
                    with_sse.append(_round_ms(session, args.window, pids))
                    connected = min(connected, listeners.connected)
                    events += listeners.events
        round_alone, cpu_alone = _mean_windows(alone)
        round_with, cpu_with = _mean_windows(with_sse)
    with orders.lock:
        latencies = [1000 * (orders.arrived[j] - t) for j, t in submitted.items()
                     if j in orders.arrived]
    return _Figures(agv_list_ms=agv_list, job_ms=job, refused={**agv_refused, **{
                        f"job {k}": v for k, v in job_refused.items()}}, submit_ms=latencies,
                    submitted=len(submitted), round_alone_ms=round_alone,
                    round_with_sse_ms=round_with, sse_connected=connected, sse_events=events,
                    agvs_listed=agvs_listed, cpu_alone=cpu_alone, cpu_with_sse=cpu_with)


def _mean_windows(windows: list[tuple[float, dict[str, float]]]) -> tuple[float, dict[str, float]]:
    """The mean round time (ms) and CPU (% of one core per process) of several windows."""
    rounds = [r for r, _ in windows]
    names = windows[0][1] if windows else {}
    return (statistics.fmean(rounds) if rounds else float("nan"),
            {n: statistics.fmean(c[n] for _, c in windows) for n in names})


def _met(ok: bool) -> str:
    return "met" if ok else "MISSED"


def _rise(f: _Figures) -> float:
    return f.round_with_sse_ms / f.round_alone_ms - 1.0 if f.round_alone_ms > 0 else float("nan")


def _figures_json(f: _Figures) -> dict[str, object]:
    """The printed figures as a JSON-ready mapping (ms)."""
    agv99, job99 = _percentile(f.agv_list_ms, 99), _percentile(f.job_ms, 99)
    sub99 = _percentile(f.submit_ms, 99)
    return {
        "get_agvs_p50_ms": _percentile(f.agv_list_ms, 50), "get_agvs_p99_ms": agv99,
        "get_job_p50_ms": _percentile(f.job_ms, 50), "get_job_p99_ms": job99,
        "get_refused": f.refused, "submit_order_n": len(f.submit_ms), "submitted": f.submitted,
        "submit_order_p50_ms": _percentile(f.submit_ms, 50), "submit_order_p99_ms": sub99,
        "round_alone_ms": f.round_alone_ms, "round_with_sse_ms": f.round_with_sse_ms,
        "round_rise": _rise(f), "sse_connected": f.sse_connected, "sse_events": f.sse_events,
        "agvs_listed": f.agvs_listed,
        "cpu_alone_percent": f.cpu_alone, "cpu_with_sse_percent": f.cpu_with_sse,
        "goals": {"get_p99_ms": GET_P99_GOAL_MS, "submit_p99_ms": SUBMIT_P99_GOAL_MS,
                  "round_rise": ROUND_RISE_GOAL,
                  "get_met": max(agv99, job99) < GET_P99_GOAL_MS,
                  "submit_met": sub99 < SUBMIT_P99_GOAL_MS,
                  "round_met": _rise(f) <= ROUND_RISE_GOAL},
    }


def _report(args: argparse.Namespace, f: _Figures, out: TextIO) -> None:
    agv50, agv99 = _percentile(f.agv_list_ms, 50), _percentile(f.agv_list_ms, 99)
    job50, job99 = _percentile(f.job_ms, 50), _percentile(f.job_ms, 99)
    sub50, sub99 = _percentile(f.submit_ms, 50), _percentile(f.submit_ms, 99)
    print(f"bench api: {args.agvs} AGVs x {args.rate:g} Hz reporting, loopback "
          f"({f.agvs_listed} of them in the API's AGV list)", file=out)
    print(f"  GET /api/v1/agvs      (n={len(f.agv_list_ms)})  p50 {agv50:6.2f} ms  "
          f"p99 {agv99:6.2f} ms   goal p99 < {GET_P99_GOAL_MS:g} ms: "
          f"{_met(agv99 < GET_P99_GOAL_MS)}", file=out)
    print(f"  GET /api/v1/jobs/ID   (n={len(f.job_ms)})  p50 {job50:6.2f} ms  "
          f"p99 {job99:6.2f} ms   goal p99 < {GET_P99_GOAL_MS:g} ms: "
          f"{_met(job99 < GET_P99_GOAL_MS)}", file=out)
    print(f"  submit -> order (n={len(f.submit_ms)} of {f.submitted})  p50 {sub50:6.2f} ms  "
          f"p99 {sub99:6.2f} ms   goal p99 < {SUBMIT_P99_GOAL_MS:g} ms: "
          f"{_met(sub99 < SUBMIT_P99_GOAL_MS)}", file=out)
    if f.refused:
        print(f"  GETs refused: {f.refused}", file=out)
    rise = _rise(f)
    print(f"  round time: {f.round_alone_ms:.3f} ms alone, {f.round_with_sse_ms:.3f} ms with "
          f"{f.sse_connected} of {args.sse_clients} event-stream clients ({f.sse_events} "
          f"events read): {100 * rise:+.1f} %   goal <= +{100 * ROUND_RISE_GOAL:.0f} %: "
          f"{_met(rise <= ROUND_RISE_GOAL)}", file=out)
    print("  CPU, % of one core, alone -> with the clients: " + ", ".join(
        f"{name} {f.cpu_alone[name]:.0f} -> {f.cpu_with_sse[name]:.0f}"
        for name in sorted(f.cpu_alone)), file=out)
