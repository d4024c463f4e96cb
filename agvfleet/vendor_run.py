"""``agvfleet up --vendor N``: the site over an MQTT broker with vendor-style AGVs, then KPIs.

On loopback, as processes of their own: an MQTT broker (Mosquitto with a password per
client and the fleet's ACL, or amqtt where Mosquitto is absent), the zenoh router, the
dispatcher with its MQTT link (``--mqtt``, the fleet's last N AGVs vendor AGVs), N
vendor-style AGVs (the test suite's simulator, ``python -m tests.vendor_agv``: this needs
a source checkout) and, for a mixed fleet (``--agvs M``), M agvfleet agents and the world
that simulates their vehicles (real time, no releases of its own). This module releases the
site's production plan (seeded) through the job API, and follows every AGV's
visualization (vendor AGVs' are relayed to zenoh by the dispatcher) and every job's state
to measure the KPIs of ``agvfleet sim`` that apply: jobs, lead times, distance, the closest
AGV-AGV gap and footprint overlaps (AGVs closer than their two radii), and the dispatcher's
counters. Vendor AGVs see no people or pallets (the world's, for the agents only).

Wall time and site time are one here (real time, speed-up 1).
"""

from __future__ import annotations

import itertools
import math
import secrets
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from agvfleet.broker import broker_url, start_broker, write_broker_files
from agvfleet.launch import Launched, Launcher, LaunchError, free_port, popen_in_own_group
from fleet.jobs import JobState
from fleet.protocol import (
    JobStatus,
    JobSubmit,
    JobSubmitReply,
    Subtopic,
    agv_topic_pattern,
    jobs_status_pattern,
    jobs_submit_key,
)
from fleet.protocol.vda5050 import Visualization
from fleet.runtime.process import node_session
from fleet.runtime.simwire import DispatcherReport, DispatcherReportRequest, report_key
from fleet.site import Site
from fleet.transport import QueryError, query_json, subscribe_json
from fleet.transport.mqtt import MqttRoster, VdaAddress, mosquitto_acl
from sim.lockstep import release_spec
from sim.production import ProductionPlan

__all__ = ["VENDOR_MANUFACTURER", "VendorRun", "run_vendor_fleet"]

VENDOR_MANUFACTURER = "vendorsim"
ROOT = Path(__file__).resolve().parents[1]
_READY_S = 90.0
_SUMMARY_S = 5.0


@dataclass
class VendorRun:
    """What ``up --vendor`` runs: site, AGV counts, duration (s), seed, speed of the
    vendor AGVs (m/s)."""

    site: Site
    vendor: int
    agents: int
    duration_s: float
    seed: int = 1
    speed_mps: float = 1.2
    versions: tuple[str, ...] = ("2.1.0", "2.0.0")


@dataclass
class _Watch:
    """Positions, distances, gaps and job states seen on zenoh."""

    radii: dict[str, float]
    lock: threading.Lock = field(default_factory=threading.Lock)
    pos: dict[str, tuple[float, float]] = field(default_factory=dict)
    distance_m: float = 0.0
    min_gap_m: float = math.inf
    overlapping: set[tuple[str, str]] = field(default_factory=set)
    overlaps: int = 0
    jobs: dict[str, JobStatus] = field(default_factory=dict)

    def on_vis(self, key: str, vis: Visualization) -> None:
        p = vis.agv_position
        serial = vis.serial_number
        if p is None or serial not in self.radii:
            return
        with self.lock:
            old = self.pos.get(serial)
            if old is not None:
                self.distance_m += math.hypot(p.x - old[0], p.y - old[1])
            self.pos[serial] = (p.x, p.y)
            for other, (x, y) in self.pos.items():
                if other == serial:
                    continue
                gap = math.hypot(p.x - x, p.y - y)
                self.min_gap_m = min(self.min_gap_m, gap)
                pair = (min(serial, other), max(serial, other))
                if gap < self.radii[serial] + self.radii[other]:
                    if pair not in self.overlapping:
                        self.overlapping.add(pair)
                        self.overlaps += 1
                else:
                    self.overlapping.discard(pair)

    def on_job(self, key: str, job: JobStatus) -> None:
        with self.lock:
            self.jobs[job.id] = job


def _vendor_process(log_dir: Path, serial: str, url: str, pose: tuple[float, float, float],
                    version: str, speed: float) -> Launched:
    if not (ROOT / "tests" / "vendor_agv" / "agv.py").is_file():
        raise LaunchError("up --vendor runs the test suite's vendor AGV simulator "
                          "(tests/vendor_agv): it needs a source checkout of agvfleet")
    x, y, theta = pose
    argv = [sys.executable, "-m", "tests.vendor_agv", "--broker", url, "--manufacturer",
            VENDOR_MANUFACTURER, "--serial", serial, "--x", repr(x), "--y", repr(y),
            "--theta", repr(theta), "--version", version, "--speed", repr(speed)]
    log_path = log_dir / f"vendor-{serial}.log"
    log_file = log_path.open("wb")
    popen = popen_in_own_group(argv, log_file, cwd=ROOT)
    return Launched(f"vendor-{serial}", argv, log_path, popen, log_file)


def run_vendor_fleet(run: VendorRun, *, site_arg: str, scratch: Path, launcher: Launcher,
                     stop: threading.Event, err: TextIO) -> dict[str, Any] | None:
    """Run the fleet for ``run.duration_s``; its KPIs (None if it was stopped early)."""
    site = run.site
    fleet = site.agvs[:run.agents + run.vendor]
    vendors = fleet[run.agents:]
    agents = fleet[:run.agents]
    # -- the broker: one password per client, the fleet's ACL
    passwords = {"dispatcher": secrets.token_urlsafe(12),
                 **{a.id: secrets.token_urlsafe(12) for a in vendors}}
    roster = MqttRoster("dispatcher", {a.id: VdaAddress(VENDOR_MANUFACTURER, a.id)
                                       for a in vendors})
    files = write_broker_files(scratch / "broker", port=free_port(), users=passwords,
                               acl=mosquitto_acl(roster))
    launcher.log_dir.mkdir(parents=True, exist_ok=True)
    broker = start_broker(files, launcher.log_dir / "mqtt-broker.log")
    launcher.processes.append(broker)
    kind = "mosquitto (passwords, ACL)" if files.secured else "amqtt (no mosquitto here)"
    print(f"[up] MQTT broker {kind} on 127.0.0.1:{files.port}", file=err)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    connect = ["--connect", endpoint]
    launcher.start("router", ["router", "--listen", endpoint], ready=r"ready: zenoh router",
                   ready_timeout_s=_READY_S)
    clock = ["--clock", "sim"] if agents else []
    launcher.start("dispatcher", [
        "dispatcher", site_arg, *clock, "--store", str(scratch / "jobs.db"), "--agvs",
        str(len(fleet)), "--mqtt", broker_url(files, "dispatcher", passwords["dispatcher"]),
        "--vendor", str(len(vendors)), "--vendor-manufacturer", VENDOR_MANUFACTURER,
        *connect], ready=r"ready: dispatcher", ready_timeout_s=_READY_S)
    for i, agv in enumerate(vendors):
        process = _vendor_process(launcher.log_dir, agv.id,
                                  broker_url(files, agv.id, passwords[agv.id]), agv.start,
                                  run.versions[i % len(run.versions)], run.speed_mps)
        launcher.processes.append(process)
        process.wait_ready(r"ready: vendor AGV", timeout_s=_READY_S)
    size = ["--agvs", str(len(agents))]
    started = [launcher.start(f"agent-{a.id}", ["agent", "--serial", a.id, "--site", site_arg,
                                                *size, *connect]) for a in agents]
    for agent in started:
        agent.wait_ready(r"ready: agent", timeout_s=_READY_S)
    if agents:
        launcher.start("world", [
            "world", site_arg, *size, "--seed", str(run.seed), "--mode", "realtime",
            "--speedup", "1", "--duration", str(run.duration_s + 60.0), "--no-releases",
            *connect], ready=r"ready: world", ready_timeout_s=_READY_S)
    print(f"[up] {len(vendors)} vendor AGVs over MQTT, {len(agents)} agvfleet agents; "
          f"running {run.duration_s:g} s", file=err)
    return _drive(run, site, endpoint, fleet, launcher, stop, err)


def _drive(run: VendorRun, site: Site, endpoint: str, fleet: Any, launcher: Launcher,
           stop: threading.Event, err: TextIO) -> dict[str, Any] | None:
    watch = _Watch({a.id: a.radius_m for a in fleet})
    plan = ProductionPlan(site.spec.production, site.spec.demand_scale,
                          np.random.SeedSequence(run.seed))
    released: list[str] = []
    rejected = 0
    with node_session(connect=[endpoint], config_file=None, name="up") as session, \
            subscribe_json(session, agv_topic_pattern(Subtopic.VISUALIZATION), Visualization,
                           watch.on_vis, name="up"), \
            subscribe_json(session, jobs_status_pattern(site.name), JobStatus, watch.on_job,
                           name="up"):
        t0 = time.monotonic()
        # the first releases right away: job release times are site seconds from the start
        for n in itertools.count():
            now = time.monotonic() - t0
            if now >= run.duration_s:
                break
            if stop.wait(0.2):
                print("[up] stopping", file=err)
                return None
            dead = launcher.failed()
            if dead:
                print(f"[up] {dead[0].name} died:\n{dead[0].tail()}", file=err)
                return None
            for release in plan.due(now):
                spec = release_spec(release)
                # no release time nor deadline: the plan counts from 0 s, the site's wall
                # clock from its epoch
                request = JobSubmit.model_validate(
                    {"client_id": spec.client_id, "kind": spec.kind, "pickup": spec.pickup,
                     "dropoff": spec.dropoff, "priority": spec.priority,
                     "load": spec.load.model_dump()})
                try:
                    reply = query_json(session, jobs_submit_key(site.name), JobSubmitReply,
                                       request=request.to_json(), timeout_s=5.0,
                                       service="the dispatcher")
                except QueryError as exc:
                    print(f"[up] a job was not submitted: {exc}", file=err)
                    rejected += 1
                    continue
                if reply.job_id is None:
                    rejected += 1
                else:
                    released.append(reply.job_id)
            if n % int(_SUMMARY_S / 0.2) == 0:
                with watch.lock:
                    done = sum(j.state is JobState.DONE for j in watch.jobs.values())
                print(f"[up] t = {now:6.0f} s  jobs: {len(released)} released, {done} done, "
                      f"AGVs seen {len(watch.pos)}/{len(fleet)}", file=err, flush=True)
        elapsed = time.monotonic() - t0
        try:
            report = query_json(session, report_key(site.name), DispatcherReport,
                                request=DispatcherReportRequest(offset=0).to_json(),
                                timeout_s=5.0, service="the dispatcher")
            counters: dict[str, int] = dict(report.counters)
        except QueryError:
            counters = {}
    return _kpis(run, site, watch, released, rejected, elapsed, counters)


def _kpis(run: VendorRun, site: Site, watch: _Watch, released: list[str], rejected: int,
          elapsed: float, counters: dict[str, int]) -> dict[str, Any]:
    with watch.lock:
        jobs = [watch.jobs[j] for j in released if j in watch.jobs]
        done = [j for j in jobs if j.state is JobState.DONE]
        lead = sorted(j.updated_at - j.created_at for j in done)
        backlog: dict[str, int] = {}
        for j in jobs:
            if j.is_open:
                backlog[j.state.value] = backlog.get(j.state.value, 0) + 1
        return {
            "site": site.name, "agvs": run.vendor + run.agents, "vendor_agvs": run.vendor,
            "agents": run.agents, "seed": run.seed, "policy": "hungarian", "coordination": True,
            "mode": "mqtt", "sim_seconds": elapsed, "wall_seconds": elapsed,
            "real_time_factor": 1.0, "jobs_released": len(released),
            "jobs_completed": len(done),
            "completed_per_hour": len(done) * 3600.0 / max(elapsed, 1e-9),
            "jobs_rejected": rejected,
            "jobs_failed": sum(j.state is JobState.FAILED for j in jobs),
            "jobs_cancelled": sum(j.state is JobState.CANCELLED for j in jobs),
            "backlog": sum(backlog.values()), "backlog_by_state": backlog,
            "lead_time_mean_s": float(np.mean(lead)) if lead else None,
            "lead_time_p95_s": float(np.percentile(lead, 95)) if lead else None,
            "late_jobs": None,
            "utilisation": 0.0, "distance_m": watch.distance_m, "energy_wh": None,
            "charged_wh": None, "charging_visits": counters.get("charges", 0),
            "collisions": watch.overlaps,
            "collisions_by_kind": {"agv-agv": watch.overlaps} if watch.overlaps else {},
            "min_agv_separation_m": None if math.isinf(watch.min_gap_m) else watch.min_gap_m,
            "min_person_separation_m": None,
            "stuck_events": counters.get("stuck_events", 0),
            "yields": counters.get("yields", 0),
            "deadlocks_resolved": counters.get("deadlocks_resolved", 0),
            "deadlocks_unresolved": counters.get("deadlocks_unresolved", 0),
            "accounted": len(jobs) == len(released),
            "orders_rejected": counters.get("orders_rejected", 0),
            "agents_lost": counters.get("agents_lost", 0),
        }
