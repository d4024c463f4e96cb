"""``agvfleet up SITE --agvs N``: the whole distributed fleet on this machine, then its KPIs.

    agvfleet up printing-factory --agvs 3 --duration 5m             # lockstep, seed 1
    agvfleet up --agvs 8 --mode realtime --speedup 10 --duration 10m --json
    agvfleet up --agvs 3 --no-coordination                          # the reactive baseline
    agvfleet up printing-factory --vendor 4 --duration 10m          # vendor AGVs over MQTT
    agvfleet up printing-factory --vendor 2 --agvs 2 --duration 10m # a mixed fleet

Starts, as separate processes on loopback (a free port unless ``--endpoint`` is given): the
router, the dispatcher (``--clock sim``, a job store in a temporary folder unless
``--store``), N agents and the world; prints a live summary every few seconds (to stderr);
stops them all cleanly at the end or on Ctrl-C (world first, router last); and prints the
KPIs: a table, or with ``--json`` one object with the fields of ``agvfleet sim --json``
(plus ``trajectory_digest`` and ``mode``). Every process's log is kept in ``--log-dir``
(a temporary folder unless given, removed at the end unless something failed).

With ``--vendor N`` the fleet runs over an MQTT broker instead, with N vendor-style AGVs
beside ``--agvs`` agvfleet agents, in real time (:mod:`agvfleet.vendor_run`).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import secrets
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from agvfleet.cli import UserError
from agvfleet.commands.durations import duration_arg, duration_or_zero_arg, format_duration
from agvfleet.commands.options import fleet_size, site_argument
from agvfleet.commands.sim import format_kpis
from agvfleet.launch import Launched, Launcher, LaunchError, free_endpoint
from agvfleet.netfault import TcpProxy, router_address
from agvfleet.vendor_run import VendorRun, run_vendor_fleet
from fleet.dispatch.assignment import Policy
from fleet.protocol import JobStatus, Subtopic, agv_topic_pattern, jobs_status_pattern
from fleet.runtime.process import node_session, stop_on_signals
from fleet.runtime.simwire import SimClock, clock_key
from fleet.runtime.tokens import TokenTracker
from fleet.site import Site, load_site
from fleet.transport import (
    Credentials,
    SiteRoster,
    check_endpoints,
    config_dict,
    new_zid,
    site_access_control,
    subscribe_json,
    write_config_file,
    write_private_file,
)

__all__ = ["register", "run"]

log = logging.getLogger("agvfleet.commands.up")

# Bound on one process becoming ready, s (interpreter start and imports on a loaded box).
_READY_S = 90.0
# A live summary line every this many wall seconds.
_SUMMARY_S = 5.0


def register(sub: Any) -> None:
    """Add the ``up`` sub-command."""
    p = sub.add_parser("up",
                       description="Start the whole fleet as separate processes on loopback, "
                                   "print a live summary, stop them all at the end or on "
                                   "Ctrl-C, and print the KPIs.")
    site_argument(p)
    p.add_argument("--agvs", type=int, default=None, metavar="N",
                   help="how many agvfleet agents, the site's first N (default: all the site "
                        "has up to 8, or 0 with --vendor)")
    p.add_argument("--vendor", type=int, default=0, metavar="N",
                   help="N vendor-style VDA 5050 AGVs over an MQTT broker started on "
                        "loopback (Mosquitto, or amqtt without it), after the agents; real "
                        "time")
    p.add_argument("--duration", type=duration_arg, default="5m", metavar="TIME",
                   help="site time to simulate: 600s, 10m, 8h, 1h30m (a bare number is "
                        "seconds)")
    p.add_argument("--seed", type=int, default=1, help="the world's seed")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: as fast as the agents answer; realtime: on the wall clock")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="realtime: site seconds per wall second")
    p.add_argument("--policy", choices=[q.value for q in Policy], default="hungarian",
                   help="assignment policy (greedy is the baseline)")
    p.add_argument("--no-coordination", action="store_true",
                   help="no traffic coordination: the purely reactive fleet (the baseline)")
    p.add_argument("--endpoint", default=None,
                   help="the router's endpoint (default: a free loopback port)")
    p.add_argument("--dispatcher-latency", type=duration_or_zero_arg, default=0.0,
                   metavar="TIME",
                   help="a drill: the dispatcher reaches the router through a loopback proxy "
                        "that delays every message this long each way (e.g. 100ms); every "
                        "message between master and agents crosses it; 0: none. In lockstep "
                        "each tick waits for it: use with --mode realtime")
    p.add_argument("--store", type=Path, default=None,
                   help="the dispatcher's job store (default: one in a temporary folder)")
    p.add_argument("--log-dir", type=Path, default=None,
                   help="keep every process's log here (default: a temporary folder, "
                        "removed at the end unless something failed)")
    p.add_argument("--secure", action="store_true",
                   help="a router that asks every process for its own user name and password "
                        "(written to files only their owner can read in the run's folder) "
                        "and lets each do only its part: only the dispatcher commands AGVs, "
                        "each agent speaks only for its own AGV; no outside client gets in")
    p.add_argument("--json", action="store_true", help="print the KPIs as one JSON object")
    p.set_defaults(func=run)


class _Summary:
    """What the live summary shows, from the fleet's own topics."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.t = 0.0
        self.tick = 0
        self.jobs: dict[str, str] = {}

    def on_clock(self, key: str, clock: SimClock) -> None:
        with self.lock:
            self.t, self.tick = clock.t, clock.tick

    def on_job(self, key: str, job: JobStatus) -> None:
        with self.lock:
            self.jobs[job.id] = job.state.value

    def line(self, agents: int, total: int) -> str:
        with self.lock:
            counts: dict[str, int] = {}
            for state in self.jobs.values():
                counts[state] = counts.get(state, 0) + 1
            t = self.t
        jobs = ", ".join(f"{n} {s.lower()}" for s, n in sorted(counts.items())) or "none yet"
        return f"[up] t = {t:7.1f} s  agents {agents}/{total}  jobs: {jobs}"


def _check(args: argparse.Namespace, site: Site) -> None:
    if args.agvs is None:
        args.agvs = 0 if args.vendor else fleet_size(None, site)
    if args.vendor < 0 or args.agvs < 0 or args.vendor + args.agvs > len(site.agvs) or \
            args.vendor + args.agvs == 0:
        raise UserError(f"--agvs plus --vendor must be 1..{len(site.agvs)} for site "
                        f"{site.name!r}, got {args.agvs} + {args.vendor}")
    if not args.vendor:
        args.agvs = fleet_size(args.agvs, site)
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise UserError(f"--speedup must be a positive number, got {args.speedup}")
    if args.endpoint is not None:
        check_endpoints([args.endpoint], allow_remote=False, what="--endpoint")
    if args.dispatcher_latency and args.vendor:
        raise UserError("--dispatcher-latency is for agvfleet agents over zenoh, not --vendor")
    if args.dispatcher_latency and args.endpoint is not None:
        try:
            router_address(args.endpoint)
        except ValueError as exc:
            raise UserError(f"--dispatcher-latency: {exc}") from None
    if args.secure and args.vendor:
        raise UserError("--secure is for the zenoh fleet; the MQTT run of --vendor has its "
                        "own broker users (see deploy/mosquitto)")


def run(args: argparse.Namespace) -> int:
    """Run the fleet; exit status 0 when the world finished and every process stopped."""
    site = load_site(args.site)
    _check(args, site)
    endpoint = args.endpoint or free_endpoint()
    scratch = Path(tempfile.mkdtemp(prefix="agvfleet-up-"))
    log_dir = args.log_dir or scratch / "logs"
    store = args.store or scratch / "jobs.db"
    report = scratch / "kpis.json"
    err = sys.stderr
    ok = False
    kpis: dict[str, Any] | None = None
    try:
        with stop_on_signals("up") as stop, Launcher(log_dir) as launcher:
            if args.vendor:
                kpis = run_vendor_fleet(
                    VendorRun(site, vendor=args.vendor, agents=args.agvs,
                              duration_s=args.duration, seed=args.seed),
                    site_arg=args.site, scratch=scratch, launcher=launcher, stop=stop,
                    err=err)
            else:
                kpis = _run_fleet(args, site.name, endpoint, store, report, launcher, stop,
                                  err)
            ok = kpis is not None
    except LaunchError as exc:
        raise UserError(f"{exc}\n(logs in {log_dir})") from None
    finally:
        if ok and args.log_dir is None:
            shutil.rmtree(scratch, ignore_errors=True)
        elif not ok:
            print(f"[up] logs kept in {log_dir}", file=err)
    if kpis is None:
        return 1
    if args.json:
        print(json.dumps(kpis, sort_keys=True))
    else:
        print(format_kpis(kpis))
    return 0


# The VDA 5050 manufacturer of the agents' topics (the agent's and dispatcher's default).
_MANUFACTURER = "agvfleet"


class _Wiring:
    """The zenoh configuration file of every process of one run, in ``folder`` (mode 0600).

    Each fleet process gets a zenoh id of its own, and the router's configuration names
    them all: data toward any other session (an outside monitor, a frozen viewer) goes with
    congestion control DROP, so that a slow outsider cannot hold up the lockstep
    (:func:`fleet.transport.outsider_qos`).

    ``via``: processes that reach the router another way (the dispatcher through the
    latency proxy of ``--dispatcher-latency``) and that way.

    ``secure``: each process also gets a user name (the agent's is its serial number) and a
    random password, and the router a dictionary of them and the site's access control
    (:func:`fleet.transport.site_access_control`, with the world's role): a session without
    a listed user is refused.
    """

    def __init__(self, folder: Path, endpoint: str, *, site: str, serials: list[str],
                 secure: bool, via: Mapping[str, str] | None = None) -> None:
        self.folder = folder
        self.endpoint = endpoint
        self.via = dict(via or {})   # process name -> the endpoint it connects to instead
        self.site = site
        self.serials = serials
        self.secure = secure
        # process name -> user name
        self.users = {"dispatcher": "dispatcher", "world": "world", "up": "up",
                      **{f"agent-{s}": s for s in serials}}
        self.zids = {name: new_zid() for name in self.users}
        self.passwords = {name: secrets.token_urlsafe(24) for name in self.users}

    def router(self) -> list[str]:
        """The router's arguments; writes every process's file too."""
        for name in self.users:
            credentials = (Credentials(self.users[name], self.passwords[name]) if self.secure
                           else None)
            write_config_file(self.client_file(name), config_dict(
                connect=[self.via.get(name, self.endpoint)], zid=self.zids[name],
                credentials=credentials))
        document = config_dict(mode="router", listen=[self.endpoint],
                               fleet_zids=list(self.zids.values()))
        if self.secure:
            users = write_private_file(self.folder / "zenoh-users.txt", "".join(
                f"{self.users[n]}:{self.passwords[n]}\n" for n in self.users))
            roster = SiteRoster(site=self.site, manufacturer=_MANUFACTURER,
                                agents=tuple(self.serials), dispatchers=("dispatcher",),
                                operators=(), viewers=("up",), worlds=("world",))
            document = config_dict(mode="router", listen=[self.endpoint],
                                   fleet_zids=list(self.zids.values()), users_file=users,
                                   access_control=site_access_control(roster))
        path = write_config_file(self.folder / "router.json5", document)
        return ["--config", str(path)]

    def client(self, name: str) -> list[str]:
        """The connection arguments of the fleet process ``name``."""
        return ["--config", str(self.client_file(name))]

    def client_file(self, name: str) -> Path:
        """The configuration file of the fleet process ``name``."""
        return self.folder / f"{name}.json5"


def _run_fleet(args: argparse.Namespace, site: str, endpoint: str, store: Path, report: Path,
               launcher: Launcher, stop: threading.Event, err: TextIO) -> dict[str, Any] | None:
    if not args.dispatcher_latency:
        return _start_fleet(args, site, endpoint, None, store, report, launcher, stop, err)
    with TcpProxy(router_address(endpoint), latency_s=args.dispatcher_latency) as proxy:
        print(f"[up] the dispatcher connects through {proxy.endpoint}, "
              f"{format_duration(args.dispatcher_latency)} each way", file=err)
        return _start_fleet(args, site, endpoint, proxy.endpoint, store, report, launcher,
                            stop, err)


def _start_fleet(args: argparse.Namespace, site: str, endpoint: str,
                 dispatcher_endpoint: str | None, store: Path, report: Path,
                 launcher: Launcher, stop: threading.Event,
                 err: TextIO) -> dict[str, Any] | None:
    serials = [a.id for a in load_site(args.site).agvs[:args.agvs]]
    # the run's scratch folder (the report's): removed with it at the end
    wiring = _Wiring(report.parent / "zenoh", endpoint, site=site, serials=serials,
                     secure=args.secure,
                     via={"dispatcher": dispatcher_endpoint} if dispatcher_endpoint else {})
    print(f"[up] router on {endpoint}; logs in {launcher.log_dir}", file=err)
    router = wiring.router()  # writes every process's file: only then are they announced
    if args.secure:
        print(f"[up] secure: each process's user and password in {wiring.folder}", file=err)
    launcher.start("router", ["router", *router], ready=r"ready: zenoh router",
                   ready_timeout_s=_READY_S)
    fleet = ["--agvs", str(args.agvs), *(["--no-coordination"] if args.no_coordination
                                          else [])]
    launcher.start("dispatcher", ["dispatcher", args.site, "--clock", "sim", "--store",
                                  str(store), "--policy", args.policy, *fleet,
                                  *wiring.client("dispatcher")],
                   ready=r"ready: dispatcher", ready_timeout_s=_READY_S)
    agents = [launcher.start(f"agent-{s}", ["agent", "--serial", s, "--site", args.site,
                                            *fleet, *wiring.client(f"agent-{s}")])
              for s in serials]
    for agent in agents:
        agent.wait_ready(r"ready: agent", timeout_s=_READY_S)
    world = launcher.start("world", [
        "world", args.site, *fleet, "--seed", str(args.seed), "--mode", args.mode,
        "--speedup", str(args.speedup), "--duration", str(args.duration),
        "--policy", args.policy, "--report", str(report), *wiring.client("world")])
    # once ready it stops on SIGTERM with its KPIs; before that a signal would just kill it
    world.wait_ready(r"ready: world", timeout_s=_READY_S)
    print(f"[up] {len(agents)} agents, world in {args.mode}; running "
          f"{format_duration(args.duration)} of site time", file=err)
    finished = _watch(site, wiring.client_file("up"), launcher, world, len(agents), stop, err)
    if not finished:
        world.stop()
    status = world.popen.wait(60)
    if status != 0 or not report.is_file():
        print(world.tail(), file=err)
        return None
    # the dispatcher before the agents: an agent that leaves at the end is not a loss
    for name in ("dispatcher", *(a.name for a in agents), "router"):
        next(p for p in launcher.processes if p.name == name).stop()
    broken = [p for p in launcher.processes if p.popen.returncode not in (0, None)]
    for process in broken:
        print(f"[up] {process.name} ended with status {process.popen.returncode}\n"
              f"{process.tail()}", file=err)
    kpis: dict[str, Any] = json.loads(report.read_text(encoding="utf-8"))
    return kpis


def _watch(site: str, config: Path, launcher: Launcher, world: Launched, agents: int,
           stop: threading.Event, err: TextIO) -> bool:
    """Print the live summary until the world exits (True) or a stop is asked (False); a
    process that dies meanwhile stops the run."""
    summary = _Summary()
    with node_session(connect=None, config_file=str(config), name="up") as session, \
            subscribe_json(session, clock_key(site), SimClock, summary.on_clock, name="up"), \
            subscribe_json(session, jobs_status_pattern(site), JobStatus, summary.on_job,
                           name="up"), \
            TokenTracker(session, agv_topic_pattern(Subtopic.CONNECTION)) as tokens:
        next_line = time.monotonic() + _SUMMARY_S
        while world.running:
            if stop.wait(0.2):
                print("[up] stopping: the world first, then the rest", file=err)
                return False
            dead = [p for p in launcher.failed() if p is not world]
            if dead:
                print(f"[up] {dead[0].name} died:\n{dead[0].tail()}", file=err)
                return False
            if time.monotonic() >= next_line:
                next_line += _SUMMARY_S
                print(summary.line(len(tokens.alive()), agents), file=err, flush=True)
        print(summary.line(len(tokens.alive()), agents), file=err, flush=True)
    return True
