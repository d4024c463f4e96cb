"""The world node: simulated vehicles, people and sensors served over zenoh (``agvfleet world``).

Per tick it publishes the clock (``fleet/{site}/sim/clock``, also answered as a query),
what viewers draw of the world besides the AGVs (``fleet/{site}/sim/world``: people, pallets,
contacts) and each AGV's observation (pose, velocity, sensed discs, battery), and steps the
world with the
commands the agents send back; the production plan's releases are submitted through the
job API, as any client would. The books (batteries, busy ticks, KPIs) are
:class:`sim.lockstep.FleetLedger`'s, the in-process runner's own.

Two modes:

- ``lockstep``: deterministic. Tick k is the barrier of :mod:`fleet.runtime.simwire`: the
  world publishes clock k and observations k, and steps to k + 1 only once it holds every
  taking part agent's command k (which each agent sends after the dispatcher's messages of
  tick k are applied). One seed, site and fleet give the KPIs of ``agvfleet sim``.
- ``realtime``: the world steps every ``dt / speedup`` wall seconds and holds each AGV's
  last command for up to ``command_timeout_s`` of site time; agents and dispatcher run
  freely. A command older than that is dropped and the vehicle brakes (its drive's limits),
  as a real AGV's drive stops when its controller falls silent: an agent that is late (short
  of CPU, or hung) does not drive on blind on an arc it chose for one step.

A missing agent (lockstep): one whose liveliness token is gone (killed: at once; hung: after
its 2 s lease) is left out at once (its vehicle gets no command and stops) and taken back when
its token returns; one whose token is alive but that sends no command within
``agent_wait_s`` (30 s: a live process may be compiling its planner's kernels) is reported
and suspended (it still gets observations; the world waits for it again once it answers a
tick in time). Determinism holds only while nobody is left out. A
lockstep tick with no dispatcher (its token gone) goes on without it; releases wait until
one answers, and are submitted again with their idempotent client ids.

Example::

    node = WorldNode(session, load_site("printing-factory"),
                     WorldNodeConfig(agvs=3, seed=1, mode="lockstep", duration_s=300))
    kpis = node.run(stop_event)
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import zenoh

from fleet.errors import RejectCode
from fleet.jobs import Job
from fleet.protocol import (
    JobSubmit,
    JobSubmitReply,
    Subtopic,
    agv_topic,
    agv_topic_pattern,
    dispatcher_alive_key,
    jobs_submit_key,
)
from fleet.protocol.jobs_api import JobStatus
from fleet.runtime.simwire import (
    DispatcherReport,
    DispatcherReportRequest,
    SimClock,
    SimCommand,
    SimMode,
    SimObservation,
    SimSensed,
    SimWorld,
    clock_key,
    command_pattern,
    kpis_key,
    obs_key,
    report_key,
    sim_dispatcher_key,
    world_key,
)
from fleet.runtime.tokens import TokenTracker
from fleet.site import Site
from fleet.transport import (
    BadRequestError,
    QueryError,
    WaitTimeoutError,
    query_json,
    serve_bytes,
    subscribe_json,
    wait_for_queryable,
)
from sim.kpi import Kpis
from sim.lockstep import FleetLedger, RunLabels, release_spec, traffic_extra
from sim.production import JobRelease
from sim.sensor import SensedPoints
from sim.world import StepResult, World, WorldConfig

__all__ = ["READY_MESSAGE", "WorldNode", "WorldNodeConfig", "sensed_message", "world_message"]

log = logging.getLogger("sim.world_node")

READY_MESSAGE = "ready: world"
"""The start of the line logged once every participant is there and the run begins."""

JSON = zenoh.Encoding.APPLICATION_JSON
# Log a progress line every this much site time, s.
_PROGRESS_S = 60.0
# How long a submission or a report query may take, s.
_QUERY_S = 2.0
_REJECT_CODES = frozenset(c.value for c in RejectCode)


@dataclass(frozen=True)
class WorldNodeConfig:
    """What the world node simulates and how (SI units; wall seconds for the waits).

    agvs: the site's first N AGVs. seed: the world's seed. mode: lockstep or realtime.
    speedup: site seconds per wall second (realtime). dt: the step, s. duration_s: site time
    to run. releases: submit the production plan's jobs. agent_wait_s: a lockstep tick's
    wait for an agent's command. start_timeout_s: the wait for every participant at start.
    command_timeout_s: realtime, the site time a vehicle keeps driving on its agent's last
    command before it brakes. policy, coordination: labels of the KPI record (the
    dispatcher's settings).
    dispatcher: agvfleet's dispatcher is there (False: the agents' master control is another
    one, over MQTT; it is not waited for, and there are no releases).
    """

    agvs: int = 8
    seed: int = 1
    mode: SimMode = "lockstep"
    speedup: float = 1.0
    dt: float = 0.1
    duration_s: float = 3600.0
    releases: bool = True
    agent_wait_s: float = 30.0
    start_timeout_s: float = 60.0
    command_timeout_s: float = 0.5
    manufacturer: str = "agvfleet"
    policy: str = "hungarian"
    coordination: bool = True
    dispatcher: bool = True

    def __post_init__(self) -> None:
        if self.releases and not self.dispatcher:
            raise ValueError("the production plan's releases need agvfleet's dispatcher")
        if self.agvs < 1:
            raise ValueError(f"the world needs at least one AGV, got {self.agvs}")
        for name in ("speedup", "dt", "duration_s", "agent_wait_s", "start_timeout_s",
                     "command_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode {self.mode!r} is not lockstep or realtime")


def sensed_message(sensed: SensedPoints) -> SimSensed:
    """The wire form of what one AGV senses."""
    xy = np.asarray(sensed.xy, dtype=np.float64)
    vel = np.asarray(sensed.vel, dtype=np.float64)
    radius = np.asarray(sensed.radius, dtype=np.float64)
    kind = np.asarray(sensed.kind, dtype=np.int64)
    return SimSensed(xy=tuple(xy.reshape(-1).tolist()), vel=tuple(vel.reshape(-1).tolist()),
                     radius=tuple(radius.tolist()), kind=tuple(kind.tolist()))


def world_message(result: StepResult) -> SimWorld:
    """The wire form of what a viewer draws of the world at ``result``'s tick."""
    state = result.state
    return SimWorld(
        tick=result.tick, t=result.t, person_ids=state.person_ids,
        person_xy=tuple(np.asarray(state.person_xy, dtype=np.float64).reshape(-1).tolist()),
        person_radius=tuple(np.asarray(state.person_radius, dtype=np.float64).tolist()),
        pallet_ids=state.pallet_ids,
        pallet_rects=tuple(np.asarray(state.pallet_rects, dtype=np.float64).reshape(-1).tolist()),
        contacts=tuple(f"{c.kind} {c.agv_id} {c.other} {c.x:.2f} {c.y:.2f}"
                       for c in result.collisions))


class WorldNode:
    """See the module docstring."""

    def __init__(self, session: zenoh.Session, site: Site, config: WorldNodeConfig,
                 *, name: str = "world") -> None:
        if config.agvs > len(site.agvs):
            raise ValueError(f"site {site.name!r} has {len(site.agvs)} AGVs, asked for "
                             f"{config.agvs}")
        self.session = session
        self.site = site
        self.config = config
        self.name = name
        self.agv_configs = site.agvs[:config.agvs]
        self.ids = tuple(a.id for a in self.agv_configs)
        self.world = World(site, agvs=self.ids, config=WorldConfig(dt=config.dt))
        self.ledger = FleetLedger(site, self.agv_configs, dt=config.dt)
        self._cond = threading.Condition()
        self._commands: dict[str, SimCommand] = {}
        self._clock: SimClock | None = None
        self._suspended: set[str] = set()
        self._pending: list[JobRelease] = []
        self._agents: TokenTracker | None = None
        self._dispatchers: TokenTracker | None = None
        self.kpis: Kpis | None = None
        self.digest: str | None = None

    # ================================================================= running
    def run(self, stop: threading.Event) -> Kpis | None:
        """Wait for the participants, run until ``duration_s`` or ``stop``; the KPIs (None if
        the run never started)."""
        site = self.site.name
        with contextlib.ExitStack() as stack:
            enter = stack.enter_context
            enter(subscribe_json(self.session, command_pattern(site), SimCommand,
                                 self._on_command, name=self.name))
            enter(serve_bytes(self.session, clock_key(site), self._clock_query, name=self.name))
            self._agents = enter(TokenTracker(self.session,
                                              agv_topic_pattern(Subtopic.CONNECTION)))
            self._dispatchers = enter(TokenTracker(
                self.session, sim_dispatcher_key(site) if self.config.mode == "lockstep"
                else dispatcher_alive_key(site)))
            if not self._wait_for_participants(stop):
                return None
            log.info("%s %s: %d AGVs, seed %d, %s%s, %.0f s", READY_MESSAGE, site,
                     len(self.ids), self.config.seed, self.config.mode,
                     f" x{self.config.speedup:g}" if self.config.mode == "realtime" else "",
                     self.config.duration_s)
            wall0 = time.perf_counter()
            if self.config.mode == "lockstep":
                last = self._run_lockstep(stop)
            else:
                last = self._run_realtime(stop)
            wall = time.perf_counter() - wall0
            return self._finish(last, wall)

    def _token_key(self, serial: str) -> str:
        return agv_topic(self.config.manufacturer, serial, Subtopic.CONNECTION)

    def _agent_alive(self, serial: str) -> bool:
        agents = self._agents
        return agents is not None and agents.is_alive(self._token_key(serial))

    def _dispatcher_alive(self) -> bool:
        tracker = self._dispatchers
        return tracker is not None and bool(tracker.alive())

    def _wait_for_participants(self, stop: threading.Event) -> bool:
        """Every agent's token, the dispatcher's and its job API, within the bound."""
        deadline = time.monotonic() + self.config.start_timeout_s
        while not stop.is_set():
            missing = [s for s in self.ids if not self._agent_alive(s)]
            if self.config.dispatcher and not self._dispatcher_alive():
                missing.append("the dispatcher" + (" (with --clock sim)" if
                                                   self.config.mode == "lockstep" else ""))
            if not missing:
                break
            if time.monotonic() >= deadline:
                raise WaitTimeoutError(f"{self.name}: not there within "
                                       f"{self.config.start_timeout_s:g} s: "
                                       f"{', '.join(missing)}")
            stop.wait(0.1)
        if stop.is_set():
            return False
        if self.config.releases:
            wait_for_queryable(self.session, jobs_submit_key(self.site.name),
                               timeout_s=max(deadline - time.monotonic(), 1.0))
        return True

    # ================================================================ lockstep
    def _run_lockstep(self, stop: threading.Event) -> StepResult:
        cfg = self.config
        end = cfg.duration_s
        result = self.world.reset(cfg.seed)
        roster = self._publish_tick(result, step=False)
        self._await_commands(result.tick, roster, stop)
        next_progress = _PROGRESS_S
        while result.t < end - 1e-9 and not stop.is_set():
            commands = self._tick_commands(result.tick, roster)
            result = self.world.step(commands)
            self._integrate(result)
            self._take_releases(result)
            roster = self._publish_tick(result, step=True)
            got = self._await_commands(result.tick, roster, stop)
            self.ledger.count_busy([bool(got[s].busy) if s in got else False
                                    for s in self.ids])
            if result.t >= next_progress - 1e-9:
                next_progress += _PROGRESS_S
                self._progress(result)
        return result

    def _tick_commands(self, tick: int, roster: Sequence[str]) -> dict[str, tuple[float, float]]:
        """The commands for the step after ``tick``: those of agents that answered it."""
        with self._cond:
            return {s: (c.v, c.w) for s, c in self._commands.items()
                    if c.tick == tick and s in roster}

    def _await_commands(self, tick: int, roster: Sequence[str],
                        stop: threading.Event) -> dict[str, SimCommand]:
        """Wait (bounded) for tick ``tick``'s command of each agent of ``roster``."""
        deadline = time.monotonic() + self.config.agent_wait_s

        def missing() -> list[str]:
            return [s for s in roster if self._agent_alive(s)
                    and (s not in self._commands or self._commands[s].tick != tick)]

        with self._cond:
            while missing() and not stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(min(left, 0.05))
            late = missing()
            got = {s: c for s, c in self._commands.items() if c.tick == tick}
        for serial in late:
            self._suspended.add(serial)
            log.warning("%s: tick %d: no command from %s within %.1f s; it is suspended from "
                        "the lockstep until it answers in time", self.name, tick, serial,
                        self.config.agent_wait_s)
        return got

    def _on_command(self, key: str, command: SimCommand) -> None:
        if command.serial not in self.ids or key.split("/")[-2] != command.serial:
            log.warning("%s: dropped a command of %s on %s", self.name, command.serial, key)
            return
        with self._cond:
            last = self._commands.get(command.serial)
            if last is not None and command.tick < last.tick and command.tick != 0:
                log.warning("%s: dropped a command of %s for old tick %d", self.name,
                            command.serial, command.tick)
                return
            self._commands[command.serial] = command
            clock = self._clock
            if clock is not None and command.tick == clock.tick:
                self._suspended.discard(command.serial)
            self._cond.notify_all()

    # ================================================================ realtime
    def _run_realtime(self, stop: threading.Event) -> StepResult:
        cfg = self.config
        period = cfg.dt / cfg.speedup
        result = self.world.reset(cfg.seed)
        self._publish_tick(result, step=False)
        next_wall = time.monotonic() + period
        next_progress = _PROGRESS_S
        # a command answers the observation of its tick; older than this many ticks, it is
        # stale (a tolerance of 1e-9 so that 0.5 s at 0.1 s is 5 ticks, not 4)
        stale_after = math.floor(cfg.command_timeout_s / cfg.dt + 1e-9)
        stale_steps = 0
        while result.t < cfg.duration_s - 1e-9 and not stop.is_set():
            stop.wait(max(next_wall - time.monotonic(), 0.0))
            now = time.monotonic()
            # fall behind by at most one period: a slow step is not made up for later
            next_wall = max(next_wall + period, now)
            with self._cond:
                alive = {s: c for s, c in self._commands.items() if self._agent_alive(s)}
                busy = [bool(self._commands[s].busy) if s in self._commands else False
                        for s in self.ids]
            held = {s: (c.v, c.w) for s, c in alive.items()
                    if result.tick - c.tick <= stale_after}
            stale_steps += len(alive) - len(held)
            result = self.world.step(held)
            self._integrate(result)
            self.ledger.count_busy(busy)
            self._take_releases(result)
            self._publish_tick(result, step=True)
            if result.t >= next_progress - 1e-9:
                next_progress += _PROGRESS_S
                self._progress(result)
        if stale_steps:
            log.info("%s: %d vehicle steps braked on a command older than %g s (an agent late)",
                     self.name, stale_steps, cfg.command_timeout_s)
        return result

    # ================================================================ each tick
    def _integrate(self, result: StepResult) -> None:
        with self._cond:
            last = [self._commands.get(s) for s in self.ids]
        load = np.array([c.load_kg if c is not None else 0.0 for c in last])
        charging = np.array([bool(c.charging) if c is not None else False for c in last])
        self.ledger.integrate(result.state, load, charging)

    def _take_releases(self, result: StepResult) -> None:
        if self.config.releases:
            self.ledger.released += len(result.releases)
            self._pending.extend(result.releases)
        self._submit_pending()

    def _submit_pending(self) -> None:
        """Submit the releases not yet accepted or refused (only with a dispatcher there)."""
        if not self._pending or not self._dispatcher_alive():
            return
        key = jobs_submit_key(self.site.name)
        while self._pending:
            release = self._pending[0]
            spec = JobSubmit.model_validate(release_spec(release).model_dump())
            try:
                reply = query_json(self.session, key, JobSubmitReply, request=spec.to_json(),
                                   timeout_s=_QUERY_S, service="the dispatcher")
            except QueryError as exc:
                log.warning("%s: job %s not submitted yet: %s", self.name, release.client_id,
                            exc)
                return
            self._pending.pop(0)
            if reply.error is not None:
                if reply.error.code.value in _REJECT_CODES:
                    self.ledger.rejected += 1
                log.warning("%s: job %s refused: %s", self.name, release.client_id,
                            reply.error.message)

    def _publish_tick(self, result: StepResult, *, step: bool) -> tuple[str, ...]:
        """Publish the clock and the observations of ``result``; the tick's roster."""
        cfg = self.config
        alive = [s for s in self.ids if self._agent_alive(s)]
        roster = tuple(s for s in alive if s not in self._suspended)
        clock = SimClock(tick=result.tick, t=result.t, next_t=(result.tick + 1) * cfg.dt,
                         dt=cfg.dt, mode=cfg.mode,
                         speedup=cfg.speedup if cfg.mode == "realtime" else None,
                         roster=roster if cfg.mode == "lockstep" else tuple(alive),
                         dispatcher=self._dispatcher_alive() and cfg.mode == "lockstep",
                         step_agents=step)
        with self._cond:
            self._clock = clock
        self._put(clock_key(self.site.name), clock.to_json())
        self._put(world_key(self.site.name), world_message(result).to_json())
        for k, serial in enumerate(self.ids):
            if serial not in alive:
                continue
            obs = result.agvs[serial]
            message = SimObservation(
                tick=result.tick, t=result.t, serial=serial, pose=obs.pose,
                velocity=obs.velocity, battery_wh=self.ledger.energy_wh(k),
                sensed=sensed_message(obs.sensed), bumper=obs.bumper, mode=cfg.mode,
                roster=clock.roster, dispatcher=clock.dispatcher, step=step)
            self._put(obs_key(self.site.name, serial), message.to_json())
        return roster

    def _put(self, key: str, payload: bytes) -> None:
        self.session.put(key, payload, encoding=JSON,
                         congestion_control=zenoh.CongestionControl.BLOCK)

    def _clock_query(self, key: str, payload: bytes, parameters: Mapping[str, str]) -> bytes:
        with self._cond:
            clock = self._clock
        if clock is None:
            raise BadRequestError("the world has not started yet")
        return clock.to_json()

    def _progress(self, result: StepResult) -> None:
        with self._cond:
            roster = self._clock.roster if self._clock is not None else ()
        log.info("%s: t = %.0f s (tick %d), %d agent(s) taking part%s", self.name, result.t,
                 result.tick, len(roster),
                 f", {len(self._pending)} release(s) waiting" if self._pending else "")

    # ================================================================== the end
    def _finish(self, last: StepResult, wall: float) -> Kpis:
        statuses, counters = self._dispatcher_books()
        jobs: list[Job] = list(statuses)
        cfg = self.config
        labels = RunLabels(seed=cfg.seed, policy=cfg.policy, coordination=cfg.coordination)
        kpis = self.ledger.kpis(labels, world=self.world, jobs=jobs, counters=counters,
                                end=last.t if last.t < cfg.duration_s - 1e-9 else
                                cfg.duration_s, wall=wall)
        if "deadlocks_detected" in counters:   # the traffic desk's figures, as the runner's
            kpis = replace(kpis, deadlocks_resolved=counters["deadlocks_resolved"],
                           yields=counters.get("yields", 0), extra=traffic_extra(counters))
        self.kpis = kpis
        self.digest = self.ledger.digest(kpis)
        self._put(kpis_key(self.site.name), json.dumps(kpis.as_dict()).encode())
        log.info("%s: done at %.1f s: %d released, %d completed, %d in backlog, %.0f m driven, "
                 "%d collisions (%.1fx real time)", self.name, last.t, kpis.jobs_released,
                 kpis.jobs_completed, kpis.backlog, kpis.distance_m, kpis.collisions,
                 kpis.real_time_factor)
        return kpis

    def _dispatcher_books(self) -> tuple[list[JobStatus], dict[str, int]]:
        """Every stored job and the dispatcher's counters (empty if it does not answer)."""
        jobs: list[JobStatus] = []
        counters: dict[str, int] = {}
        if not self.config.dispatcher:
            return jobs, counters
        offset = 0
        key = report_key(self.site.name)
        for _ in range(10_000):  # bounded: 200 jobs a page
            try:
                page = query_json(self.session, key, DispatcherReport,
                                  request=DispatcherReportRequest(offset=offset).to_json(),
                                  timeout_s=_QUERY_S, service="the dispatcher")
            except QueryError as exc:
                log.warning("%s: no report from the dispatcher: %s; its figures are missing",
                            self.name, exc)
                break
            counters = page.counters
            jobs.extend(page.jobs)
            offset += len(page.jobs)
            if not page.jobs or offset >= page.total:
                break
        return jobs, counters
