"""The whole fleet in one process, in lockstep: World + Dispatcher + one AgentController per AGV.

Each tick of ``dt`` seconds (0.1 by default):

1. the world advances with the commands of the previous tick and reports
   what each AGV observes, the contacts, and the jobs the production plan
   released;
2. the batteries are integrated (:class:`sim.battery.BatteryBank`);
3. released jobs are submitted to the dispatcher (a rejected one is counted);
4. every controller steps (pose, velocity, sensed points, the other AGVs as
   their states show them) and returns its next command; a controller with
   something to report, or whose steady-rate period is up, hands its VDA 5050
   state to the dispatcher;
5. the dispatcher ticks (rounds, charging, parking, watchdog) and its orders
   and instant actions are delivered to the controllers at once.

Messages cross between dispatcher and agents as the same pydantic objects
the zenoh runtime serialises, so the two runtimes share every rule; only the
wire is missing here. The job store is a real SQLite file (a temporary one
unless a path is given).

Determinism: the world's seed fixes people, pallets and releases; every other
part is deterministic given its inputs, so one seed gives the same run, bit
for bit (:func:`run_digest` over trajectories and KPIs checks it).

Example::

    result = FleetRunner(load_site("printing-factory"), RunConfig(agvs=8, hours=1, seed=1)).run()
    result.kpis.jobs_completed
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from agents.cadence import AgentCadence, load_kg
from agents.chargers import ChargerSpots
from agents.controller import AgentController
from agents.known_map import KnownMap
from agents.observation import Peers
from agents.traffic import (
    REFUGE_ACTION,
    Intent,
    LeaseOps,
    TrafficAgent,
    TrafficMap,
    refuge_handler,
)
from fleet.dispatch.assignment import Policy
from fleet.dispatch.dispatcher import Dispatcher, DispatcherConfig, Outgoing
from fleet.dispatch.store import JobStore
from fleet.errors import JobRejected
from fleet.kinds import StationKind
from fleet.protocol.vda5050 import Order
from fleet.site import Site
from fleet.telemetry.frames import FleetEvent, SiteView, TelemetryFrame
from sim.kpi import Kpis
from sim.lockstep import FleetLedger, RunLabels, release_spec, traffic_extra
from sim.production import JobRelease
from sim.telemetry import FrameBuilder, site_view_of
from sim.world import StepResult, World, WorldConfig

__all__ = ["FleetRunner", "RunConfig", "RunResult", "run_digest"]


@dataclass(frozen=True)
class RunConfig:
    """What to simulate.

    agvs: how many of the site's AGVs (the first N); hours: simulated time;
    seed: the world's seed; policy: ``hungarian`` or ``greedy``;
    state_period_s: the steady rate of each agent's state (events come on
    top); store_path: the job store file (None: a temporary file);
    coordination: traffic coordination on (intents and zone leases) or the purely reactive
    fleet; frame_every: build a telemetry frame every this many ticks (only
    when a frame sink is given).
    """

    agvs: int = 8
    hours: float = 1.0
    seed: int = 1
    policy: Policy = Policy.HUNGARIAN
    dt: float = 0.1
    state_period_s: float = 1.0
    store_path: Path | None = None
    coordination: bool = True
    frame_every: int = 1
    dispatcher: DispatcherConfig = field(default_factory=DispatcherConfig)

    def __post_init__(self) -> None:
        if self.agvs < 1:
            raise ValueError(f"a run needs at least one AGV, got {self.agvs}")
        if not (math.isfinite(self.hours) and self.hours > 0):
            raise ValueError(f"hours must be a positive number, got {self.hours}")
        if self.frame_every < 1:
            raise ValueError(f"frame_every must be >= 1, got {self.frame_every}")


@dataclass(frozen=True)
class RunResult:
    """A finished run: the KPIs and a digest of every AGV's trajectory (sha256 hex);
    ``partial`` when it was stopped before its end (the KPIs are those of the site time
    simulated until then)."""

    kpis: Kpis
    trajectory_digest: str
    partial: bool = False


class FleetRunner:
    """One simulated run of a site (see the module docstring)."""

    def __init__(self, site: Site, config: RunConfig | None = None) -> None:
        self.site = site
        self.config = cfg = config or RunConfig()
        if cfg.agvs > len(site.agvs):
            raise ValueError(f"site {site.name!r} has {len(site.agvs)} AGVs, "
                             f"asked for {cfg.agvs}")
        self._stack = ExitStack()
        self.agv_configs = site.agvs[:cfg.agvs]
        ids = [a.id for a in self.agv_configs]
        self.world = World(site, agvs=ids, config=WorldConfig(dt=cfg.dt))
        store_path = cfg.store_path
        if store_path is None:
            tmp = self._stack.enter_context(tempfile.TemporaryDirectory(prefix="agvfleet-"))
            store_path = Path(tmp) / "jobs.db"
        self.store = JobStore(store_path, durability="normal")
        self._stack.callback(self.store.close)
        energy = site.energy
        radius = max(a.radius_m for a in self.agv_configs)
        known = KnownMap.build(site.grid, radius_m=radius, walkways=site.walkway_lines())
        self.dispatcher = Dispatcher(site, self.store, energy=energy, agvs=self.agv_configs,
                                     config=replace(cfg.dispatcher,
                                                    coordination=cfg.coordination),
                                     travel_grid=known.plan_grid)
        chargers = ChargerSpots.of([(s.pose.x, s.pose.y)
                                    for s in site.stations_of(StationKind.CHARGER)])
        dwell = {s.name: s.service_s for s in site.stations if s.service_s is not None}
        self.controllers = {
            a.id: AgentController(grid=site.grid, agv=a, map_id=site.name, energy=energy,
                                  chargers=chargers, known_map=known, station_dwell_s=dwell)
            for a in self.agv_configs}
        self.traffic: dict[str, TrafficAgent] = {}
        if cfg.coordination:
            tmap = TrafficMap.of_site(site, known.plan_grid)
            for agv_id, ctl in self.controllers.items():
                agent = self.traffic[agv_id] = TrafficAgent(ctl, tmap)
                ctl.add_instant_handler(REFUGE_ACTION,
                                        refuge_handler(agent, lambda: self._intents))
        self._intents: dict[str, Intent] = {}
        # AGVs whose link to the dispatcher is cut (a fault test): no state goes out,
        # no order comes in, while the vehicle goes on doing what it was doing
        self.offline: set[str] = set()
        # the world's books and the agents' period: the world node's own (sim.lockstep,
        # agents.cadence), so that a lockstep run over zenoh gives these very KPIs
        self.ledger = FleetLedger(site, self.agv_configs, dt=cfg.dt)
        self.battery = self.ledger.battery
        self._cadence = {i: AgentCadence(ctl, state_period_s=cfg.state_period_s)
                         for i, ctl in self.controllers.items()}
        self._ids = ids
        self._commands: dict[str, tuple[float, float]] = {i: (0.0, 0.0) for i in ids}
        self._events: list[FleetEvent] = []
        self._telemetry = FrameBuilder(site, self.store, self.controllers,
                                       world=self.world,
                                       traffic=self.traffic)

    # ------------------------------------------------------------------ run
    def run(self, *, progress: Callable[[float, float], None] | None = None,
            frames: Callable[[TelemetryFrame], None] | None = None,
            events: Callable[[StepResult, list[FleetEvent]], None] | None = None,
            stop: Callable[[], bool] | None = None,
            ) -> RunResult:
        """Simulate ``hours``; ``progress(t, end)`` is called about once per simulated minute,
        ``frames`` receives a telemetry frame every ``frame_every`` ticks, ``events`` the
        dispatcher's events of each tick that has any, with that tick's result (while the
        world is as they found it: a stuck AGV is where it stands). ``stop()``, asked after
        every tick, ends the run early when true: a partial result, up to that tick."""
        with self._stack:
            wall0 = time.perf_counter()
            end = self.config.hours * 3600.0
            partial = False
            for result in self._ticks(end):
                if events is not None:
                    fresh = self.dispatcher.take_events()
                    if fresh:
                        events(result, fresh)
                        if frames is not None:
                            self._events.extend(fresh)   # the next frame shows them too
                if frames is not None and result.tick % self.config.frame_every == 0:
                    frames(self._frame(result))
                if progress is not None and result.tick % 600 == 0:
                    progress(result.t, end)
                if stop is not None and stop():
                    partial, end = True, result.t
                    break
            wall = time.perf_counter() - wall0
            kpis = self._kpis(end, wall)
            return RunResult(kpis=kpis, trajectory_digest=self.ledger.digest(kpis),
                             partial=partial)

    def site_view(self) -> SiteView:
        """The static picture of the site, for a recorder."""
        return site_view_of(self.site)

    def _ticks(self, end: float) -> Iterator[StepResult]:
        result = self.start()
        while result.t < end - 1e-9:
            result = self.step()
            yield result

    def start(self) -> StepResult:
        """Reset the world to the run's seed and let the dispatcher begin (tick 0)."""
        result = self.world.reset(self.config.seed)
        self.dispatcher.tick(result.t)
        self._deliver(self.dispatcher.take_outgoing(), result.t)
        self.last = result
        return result

    def step(self) -> StepResult:
        """One tick (after :meth:`start`): world, batteries, jobs, agents, dispatcher."""
        result = self.world.step(self._commands)
        self._tick(result)
        self.last = result
        return result

    def close(self) -> None:
        """Close the job store (and its temporary folder); :meth:`run` does it itself."""
        self._stack.close()

    def _tick(self, result: StepResult) -> None:
        t = result.t
        state = result.state
        loads = np.array([load_kg(self.controllers[i]) for i in self._ids])
        charging = np.array([self.controllers[i].charging for i in self._ids])
        self.ledger.integrate(state, loads, charging)
        for release in result.releases:
            self._submit(release, t)
        peers = Peers.from_arrays(state.agv_ids, state.agv_pose, state.agv_vel,
                                  state.agv_radius)
        dispatcher = self.dispatcher
        if self.traffic:
            self._coordinate(t)
        busy = np.zeros(len(self._ids), dtype=bool)
        for k, agv_id in enumerate(self._ids):
            out = self._cadence[agv_id].step(t, result.agvs[agv_id], peers,
                                             battery_wh=self.ledger.energy_wh(k))
            self._commands[agv_id] = out.command
            busy[k] = out.busy
            if out.state is not None and agv_id not in self.offline:
                dispatcher.on_state(out.state, at=t)
        self.ledger.count_busy(busy)
        self._deliver(dispatcher.tick(t), t)

    def _coordinate(self, t: float) -> None:
        """The traffic layer's period, as the zenoh nodes run it in lockstep (see
        :mod:`agents.traffic`): every agent's lease operations served in AGV order, the
        intents built, each agent's decision, its report of whom it waits for."""
        agents = self.traffic
        first = next(iter(agents.values()))
        if not first.due(t):
            return
        desk = self.dispatcher.traffic
        served: dict[str, tuple[LeaseOps, bool, int]] = {}
        for agv_id, agent in agents.items():
            agent.due(t)
            ops = agent.lease_ops(t)
            priority = self.dispatcher.agv(agv_id).priority
            granted = desk.serve(agv_id, ops.releases, ops.chain, priority=priority,
                                 waiting_since=ops.waiting_since, at=t)
            served[agv_id] = (ops, granted, priority)
        self._intents = {agv_id: a.begin(t, served[agv_id][2]) for agv_id, a in agents.items()}
        for agv_id, agent in agents.items():
            ops, granted, _ = served[agv_id]
            agent.update(t, self._intents, (ops, granted))
            desk.report(agv_id, agent.waits_for, agent.rank())

    def _submit(self, release: JobRelease, t: float) -> None:
        self.ledger.released += 1
        try:
            self.dispatcher.submit(release_spec(release), at=t)
        except JobRejected as exc:
            self.ledger.rejected += 1
            self._events.append(FleetEvent(t=t, kind="job_rejected", text=str(exc),
                                           level="warn"))

    def _deliver(self, outgoing: list[Outgoing], t: float) -> None:
        for out in outgoing:
            ctl = self.controllers.get(out.serial)
            if ctl is None or out.serial in self.offline:
                continue
            if isinstance(out.message, Order):
                ctl.on_order(out.message, t)
            else:
                ctl.on_instant_actions(out.message, t)

    # ------------------------------------------------------------- telemetry
    def _frame(self, result: StepResult) -> TelemetryFrame:
        events = self._events + self.dispatcher.take_events()
        self._events = []
        return self._telemetry.frame(result, events)

    # ------------------------------------------------------------------ KPIs
    def _kpis(self, end: float, wall: float) -> Kpis:
        c = self.dispatcher.counters
        cfg = self.config
        kpis = self.ledger.kpis(RunLabels(cfg.seed, str(cfg.policy), cfg.coordination),
                                world=self.world, jobs=self.store.jobs(), counters=c,
                                end=end, wall=wall)
        desk = self.dispatcher.traffic
        return replace(
            kpis, yields=sum(a.yields for a in self.traffic.values()),
            deadlocks_resolved=desk.deadlocks_resolved,
            extra=traffic_extra({**c, "deadlocks_detected": desk.deadlocks_detected,
                                 "zone_leases": desk.zones.granted_count}))

def run_digest(site: Site, config: RunConfig) -> str:
    """The trajectory-and-KPI digest of one run, for determinism checks."""
    return FleetRunner(site, config).run().trajectory_digest
