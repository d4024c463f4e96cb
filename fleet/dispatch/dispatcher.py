"""The dispatcher core: jobs in, VDA 5050 orders out, states in. No transport inside.

One :class:`Dispatcher` serves one site. It is driven from outside, in site
time (s): the simulator's runner calls it in lockstep; the zenoh service calls
it from its callbacks and a timer.

- :meth:`submit` checks a job (known, reachable stations; an AGV that can carry
  it), stores it durably and queues it. Bad input raises
  :class:`~fleet.errors.JobRejected` with a code and a reason; nothing is stored.
- :meth:`tick` runs what is due: a dispatch round (Hungarian or greedy over the
  available and soon-free AGVs x the open jobs, see :mod:`fleet.dispatch.assignment`),
  sending pending orders to AGVs that became free, charging, parking, the
  progress watchdog.
- :meth:`on_state` follows an agent's VDA 5050 state: order accepted or
  rejected, pick and drop started and finished, the order done; each job
  transition is written to the store *before* anything acts on it.
- :meth:`on_agent_lost` handles a vanished agent: a job not yet picked up goes
  back to the queue; a job whose load may be on board goes to RECOVERY (never
  lost, never silently redone).

Outgoing messages collect in an outbox (:meth:`take_outgoing`), events for
logs and viewers in :meth:`take_events`.

Reassignment is allowed until pickup. A job assigned to a *soon-free* AGV (one
still finishing its previous drop) waits as that AGV's pending job, and later
rounds may move it to an AGV that becomes free sooner; an AGV driving to a
parking spot is pre-empted (cancelOrder, then the job's order). An order
already sent is taken back only when its AGV is lost or rejects it.

Restart: a dispatcher built on an existing store re-binds every open job to
its AGV and resynchronises from the first state each agent sends: an agent
working on the job's order (``{jobId}-{attempt}``) moves the job forward to
where the agent is (each step recorded); an ASSIGNED job whose order the
agent never got is sent again; a job whose load may be on board but whose AGV
reports another order goes to RECOVERY.

Example::

    dispatcher = Dispatcher(site, JobStore(path))
    dispatcher.submit(JobSpec(pickup="roll-store", dropoff="press-1-feed",
                              load=Load(mass_kg=900)), at=0.0)
    dispatcher.tick(0.0)
    for out in dispatcher.take_outgoing(): send(out)
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime

import numpy as np

from fleet.dispatch.admission import check_job
from fleet.dispatch.assignment import (
    AgvSnapshot,
    CostWeights,
    OpenJob,
    Policy,
    build_costs,
    greedy,
    hungarian,
)
from fleet.dispatch.fleet_view import AgvMode, AgvRecord, OrderKind, agent_is_free
from fleet.dispatch.order_factory import OrderFactory, job_order_id
from fleet.dispatch.store import JobStore, Submission
from fleet.dispatch.traffic import FleetTraffic
from fleet.dispatch.travel import Cell, TravelCache
from fleet.energy import EnergyModel
from fleet.errors import JobRejected, RejectCode
from fleet.jobs import ASSIGNABLE_STATES, LOAD_MAY_BE_ON_BOARD, Job, JobSpec, JobState
from fleet.kinds import StationKind
from fleet.protocol.topics import Subtopic
from fleet.protocol.vda5050 import ActionStatus, InstantActions, Order, State
from fleet.protocol.wire import site_timestamp
from fleet.site import AgvConfig, Site, Station
from fleet.telemetry.frames import FleetEvent
from planner.grid import GridMap

__all__ = ["Dispatcher", "DispatcherConfig", "Outgoing"]

log = logging.getLogger("agvfleet.dispatcher")

Pose = tuple[float, float, float]

# errorTypes with which an agent refuses an order (fleet.protocol.order_rules.ErrorType)
_REJECTIONS = frozenset({"validationError", "orderError", "orderUpdateError"})
_NO_ROUTE = "noRouteError"      # the agent's planner finds no way to the node it drives to
_RUNNING = frozenset({ActionStatus.INITIALIZING, ActionStatus.RUNNING, ActionStatus.PAUSED})


@dataclass(frozen=True)
class DispatcherConfig:
    """Policy and timers of a dispatcher (site time in s, distances in m).

    round_period_s: least time between two dispatch rounds; a round runs only
        when something changed (a job queued, an AGV freed).
    lookahead_s: jobs released up to this far ahead are assigned already.
    park_after_s: an idle AGV goes to a free parking spot after this long (one that
        needs a charge too, while every charger is taken; it is sent on from there).
    stuck_after_s: an AGV with a job and no progress (moved less than
        ``progress_m``, no job transition) for this long is flagged; an AGV on its
        way to a parking spot with no progress for this long has its order cancelled
        (and is sent to the nearest spot free then).
    resend_after_s: an order not yet reflected in the agent's state is sent
        again after this long (the agent ignores an identical re-send).
    stickiness_s: bonus in a round for keeping a pending job on its AGV, so
        that reassignment happens only for a real gain.
    chores_period_s: how often idle, charging, resend and watchdog checks run.
    coordination: resolve deadlocks of the wait-for graph (see :mod:`fleet.dispatch.traffic`);
        off, the fleet is purely reactive (the baseline).
    one_per_station: a round assigns no job whose pickup station another AGV is bound
        for (to pick up or drop off there, or with a job assigned to it there), and at
        most one job per pickup station: a station is one docking spot, and AGVs sent to
        it together queue up in front of it, where in a dead-end pocket (a reel store at
        the end of a corridor) the one inside cannot get out.
    dropoff_queue: with ``one_per_station``, a round assigns no job whose drop-off
        station this many AGVs with jobs are bound for already, to drop off there or to
        pick up there first (one at the dock, the rest waiting before it); 0: no limit.
        Nine AGVs sent to one folder infeed walled each other in, the one at the dock
        among them; two sent to drop off at the finished-goods store while a third picked
        up there walled that one in.
    occupied_m: a charger or parking spot with another AGV's last reported position
        closer than this is taken, whether or not an order holds it (an AGV that has
        parked keeps its spot after its order ends; sending a second one there leaves it
        backing off in front of the first for ever).
    spot_retry_s: a parking spot whose way an AGV gave up (``parking_abandoned``) is
        not chosen for that AGV again for this long (one AGV walled off from its spot
        behind a held crossing was sent back to the same spot nine times in 20 minutes).
    no_route_after_s: an AGV on its way to a pickup (nothing on board) whose agent has
        reported ``noRouteError`` for this long gives the job back: its order is
        cancelled, the job queued again (``way_blocked``). A pallet left across the only
        aisle to a reel store makes the store unreachable for as long as it stands; the
        AGV is free meanwhile for work it can reach. With ``coordination``, an AGV with
        a job (loaded or not) that has reported no route for this long is also sent to a
        refuge clear of the AGVs waiting for it (``goToRefuge``; counted as
        ``no_route_refuges``), again every as long while it lasts: people it stamped into
        its map may wall it in, standing there waiting for it, and other AGVs may wait
        for the zone it holds; the refuge's fresh plan takes it out, off their way. None:
        never.
    blocked_retry_s: after a ``way_blocked``, no job is assigned to pick up at that
        station for this long (the next AGV sent would find the same way blocked).
    """

    policy: Policy = Policy.HUNGARIAN
    manufacturer: str = "agvfleet"
    round_period_s: float = 2.0
    lookahead_s: float = 60.0
    park_after_s: float = 10.0
    stuck_after_s: float = 120.0
    progress_m: float = 0.5
    resend_after_s: float = 5.0
    stickiness_s: float = 60.0
    chores_period_s: float = 1.0
    coordination: bool = True
    one_per_station: bool = True
    dropoff_queue: int = 2
    occupied_m: float = 0.75
    spot_retry_s: float = 600.0
    no_route_after_s: float | None = 45.0
    blocked_retry_s: float = 120.0
    weights: CostWeights = field(default_factory=CostWeights)

    def __post_init__(self) -> None:
        if self.dropoff_queue < 0:
            raise ValueError(f"dropoff_queue must be >= 0 (0: no limit), got "
                             f"{self.dropoff_queue}")
        if not self.occupied_m >= 0:
            raise ValueError(f"occupied_m must be >= 0 m, got {self.occupied_m}")
        if not self.spot_retry_s >= 0:
            raise ValueError(f"spot_retry_s must be >= 0 s, got {self.spot_retry_s}")
        if self.no_route_after_s is not None and not self.no_route_after_s > 0:
            raise ValueError(f"no_route_after_s must be > 0 s or None, got "
                             f"{self.no_route_after_s}")
        if not self.blocked_retry_s >= 0:
            raise ValueError(f"blocked_retry_s must be >= 0 s, got {self.blocked_retry_s}")


@dataclass(frozen=True)
class Outgoing:
    """A message for one AGV: its serial number, the subtopic and the message."""

    serial: str
    subtopic: Subtopic
    message: Order | InstantActions


class Dispatcher:
    """The transport-free dispatcher of one site (see the module docstring)."""

    def __init__(self, site: Site, store: JobStore, *,
                 config: DispatcherConfig | None = None,
                 energy: EnergyModel | None = None,
                 agvs: Sequence[AgvConfig] | None = None,
                 travel_grid: GridMap | None = None,
                 timestamp: Callable[[float], datetime] = site_timestamp,
                 start_time: float = 0.0) -> None:
        self.site = site
        self.store = store
        self.config = config or DispatcherConfig()
        self.energy = energy or EnergyModel()
        fleet = tuple(agvs) if agvs is not None else site.agvs
        radius = max((a.radius_m for a in fleet), default=0.0)
        self.grid = travel_grid or site.grid.inflate(radius)
        self.travel = TravelCache(self.grid)
        self.orders = OrderFactory(site, manufacturer=self.config.manufacturer,
                                   timestamp=timestamp)
        self._cells = {s.name: self._cell(s.pose.x, s.pose.y) for s in site.stations}
        self.travel.precompute(set(self._cells.values()))
        self._chargers = site.stations_of(StationKind.CHARGER)
        self._parking = site.stations_of(StationKind.PARKING)
        self._parking_xy = np.array([(s.pose.x, s.pose.y) for s in self._parking]).reshape(-1, 2)
        self._agvs: dict[str, AgvRecord] = {
            a.id: AgvRecord(config=a, energy_wh=self.energy.from_percent(100.0 * a.battery_soc),
                            idle_since=start_time, progress_at=start_time)
            for a in fleet}
        self.traffic = FleetTraffic(site.spec.zones)
        self._outbox: list[Outgoing] = []
        self._events: list[FleetEvent] = []
        self._round_needed = True
        self._last_round = -math.inf
        self._last_chores = -math.inf
        self.now = start_time
        self.counters = {"rounds": 0, "assignments": 0, "reassignments": 0, "stuck_events": 0,
                         "agents_lost": 0, "recoveries": 0, "orders_rejected": 0,
                         "evacuations": 0, "parking_abandoned": 0, "ways_blocked": 0,
                         "no_route_refuges": 0}
        # pickup station -> site time (s) until which no job is assigned to pick up there
        self._blocked_until: dict[str, float] = {}
        self._recover_from_store()

    # ================================================================ job API
    def submit(self, spec: JobSpec, *, at: float) -> Submission:
        """Check, store and queue a job; JobRejected (and nothing stored) if it cannot be done."""
        existing = spec.client_id and self.store.find_client_id(spec.client_id)
        if not existing:
            check_job(spec, station_cells=self._cells, travel=self.travel,
                      capacities_kg=[r.config.payload_kg for r in self._agvs.values()],
                      chargers=[self._cells[c.name] for c in self._chargers],
                      energy=self.energy)
        sub = self.store.submit(spec, at=at)
        if not sub.duplicate:
            self._round_needed = True
            self._event(at, "job_submitted", f"{sub.job.id} {spec.kind} "
                        f"{spec.pickup} -> {spec.dropoff}", job_id=sub.job.id)
        return sub

    def cancel(self, job_id: str, *, at: float) -> Job:
        """Cancel a job not yet picked up; raises JobRejected(not_cancellable) otherwise."""
        job = self.store.get(job_id)
        if job.state in LOAD_MAY_BE_ON_BOARD:
            raise JobRejected(RejectCode.NOT_CANCELLABLE,
                              f"job {job_id} is {job.state}: its load may be on board")
        if not job.is_open:
            raise JobRejected(RejectCode.NOT_CANCELLABLE, f"job {job_id} is already {job.state}")
        record = self._agvs.get(job.assigned_agv or "")
        job = self.store.transition(job_id, JobState.CANCELLED, at=at, reason="cancelled")
        if record is not None:
            if record.pending_job_id == job_id:
                record.pending_job_id = None
            if record.job_id == job_id:
                self._send_cancel(record, at)
        self._event(at, "job_transition", f"{job_id} cancelled", job_id=job_id)
        return job

    def job(self, job_id: str) -> Job:
        """The stored job (UnknownJobError if there is none)."""
        return self.store.get(job_id)

    # ============================================================= AGV views
    @property
    def agv_ids(self) -> tuple[str, ...]:
        """The serial numbers of the fleet, in site order."""
        return tuple(self._agvs)

    def agv(self, serial: str) -> AgvRecord:
        """The dispatcher's record of one AGV (read it, do not change it)."""
        return self._agvs[serial]

    def take_outgoing(self) -> list[Outgoing]:
        """The messages to send, oldest first; the outbox is emptied."""
        out, self._outbox = self._outbox, []
        return out

    def take_events(self) -> list[FleetEvent]:
        """Events since the last call, oldest first."""
        out, self._events = self._events, []
        return out

    # ================================================================ states
    def on_state(self, state: State, *, at: float) -> None:
        """Follow one agent's state: job transitions (stored first), freed AGVs, errors."""
        record = self._agvs.get(state.serial_number)
        if record is None:
            log.warning("state from unknown AGV %r dropped", state.serial_number)
            return
        self.now = max(self.now, at)
        came_back = record.mode in (AgvMode.LOST, AgvMode.UNKNOWN)
        self._absorb(record, state, at)
        if came_back:
            self._resynchronise(record, state, at)
        if record.order_kind is OrderKind.JOB and record.job_id is not None:
            self._follow_job(record, state, at)
        self._check_order_end(record, state, at)
        if record.agent_free and record.pending_job_id is not None:
            self._send_pending(record, at)

    def on_agent_lost(self, serial: str, *, at: float) -> None:
        """The agent's liveliness token is gone: requeue or flag its job, free what it held."""
        record = self._agvs.get(serial)
        if record is None or record.mode is AgvMode.LOST:
            return
        self.counters["agents_lost"] += 1
        self._event(at, "agent_lost", f"{serial} lost", level="warn", agv_id=serial)
        record.mode = AgvMode.LOST
        record.reserved = None
        self.traffic.forget(serial)
        for job_id in (record.pending_job_id, record.job_id):
            if job_id is None:
                continue
            job = self.store.get(job_id)
            if job.state in ASSIGNABLE_STATES and job.assigned_agv == serial:
                self._transition(job_id, JobState.QUEUED, at, reason=f"{serial} lost")
            elif job.state in LOAD_MAY_BE_ON_BOARD and job.state is not JobState.RECOVERY:
                self.counters["recoveries"] += 1
                self._transition(job_id, JobState.RECOVERY, at,
                                 reason=f"{serial} lost with the load possibly on board")
        record.pending_job_id = None
        self._round_needed = True

    # ================================================================= ticks
    def tick(self, now: float) -> list[Outgoing]:
        """Run what is due at site time ``now`` (s) and return the outbox."""
        self.now = now
        if self._round_needed and now - self._last_round >= self.config.round_period_s:
            self._round(now)
        # the per-AGV chores need no finer grain than the states that feed them
        if now - self._last_chores < self.config.chores_period_s:
            return self.take_outgoing()
        self._last_chores = now
        for station, until in list(self._blocked_until.items()):
            if until <= now:                  # its jobs may be assigned again
                del self._blocked_until[station]
                self._round_needed = True
        if self.config.coordination:
            self._break_deadlocks(now)
        for record in self._agvs.values():
            if record.mode is AgvMode.IDLE and record.pending_job_id is None:
                self._care_for_idle(record, now)
            elif record.mode is AgvMode.CHARGING:
                self._care_for_charging(record, now)
            self._resend_if_unheard(record, now)
            self._watch_progress(record, now)
        return self.take_outgoing()

    def _break_deadlocks(self, now: float) -> None:
        for ev in self.traffic.resolve(now):
            self.counters["evacuations"] += 1
            self._send_refuge(ev.agv_id, ev.away_from, now)
            self._event(now, "deadlock_resolved", f"deadlock {' '.join(ev.cycle)}: "
                        f"{ev.agv_id} to a refuge", level="warn", agv_id=ev.agv_id)

    # ------------------------------------------------------------ the round
    def _round(self, now: float) -> None:
        self._last_round = now
        self._round_needed = False
        self.counters["rounds"] += 1
        horizon = now + self.config.lookahead_s
        pending = {r.pending_job_id: r.id for r in self._agvs.values()
                   if r.pending_job_id is not None}
        jobs = [j for j in self.store.by_state(JobState.QUEUED) if j.release_time <= horizon
                and self._blocked_until.get(j.pickup, -math.inf) <= now]
        jobs += [self.store.get(job_id) for job_id in pending]
        if self.config.one_per_station:
            jobs = self._one_per_station(jobs, pending)
        snapshots = [s for r in self._agvs.values() if (s := self._snapshot(r, now)) is not None]
        if not jobs or not snapshots:
            return
        open_jobs = [OpenJob.from_job(j, self._cells) for j in jobs]
        table = build_costs(snapshots, open_jobs, self.travel, now=now, energy=self.energy,
                            chargers=[self._cells[c.name] for c in self._chargers],
                            weights=self.config.weights)
        # keeping a pending job on its AGV earns a bonus: reassign only for a real gain
        cost = table.cost.copy()
        rows = {a: i for i, a in enumerate(table.agv_ids)}
        for k, job_id in enumerate(table.job_ids):
            owner = pending.get(job_id)
            if owner in rows and math.isfinite(cost[rows[owner], k]):
                cost[rows[owner], k] -= self.config.stickiness_s
        table = replace(table, cost=cost)
        solver = hungarian if Policy(self.config.policy) is Policy.HUNGARIAN else greedy
        given = {a.agv_id: a.job_id for a in solver(table)}
        # a pending job stays put unless the round gives it, or its AGV, to another
        for agv_id, job_id in sorted(given.items()):
            record = self._agvs[agv_id]
            previous_owner = pending.get(job_id)
            if previous_owner == agv_id:
                continue
            if record.pending_job_id is not None:    # its old pending job goes back
                self._transition(record.pending_job_id, JobState.QUEUED, now,
                                 reason=f"{agv_id} took {job_id} instead")
                record.pending_job_id = None
            if previous_owner is not None:
                self._agvs[previous_owner].pending_job_id = None
                self.counters["reassignments"] += 1
            self._transition(job_id, JobState.ASSIGNED, now, agv=agv_id)
            self.counters["assignments"] += 1
            self._event(now, "assignment", f"{job_id} -> {agv_id}", agv_id=agv_id,
                        job_id=job_id)
            record.pending_job_id = job_id
            if record.mode is AgvMode.PARKING:
                self._send_cancel(record, now)      # pre-empt: the job's order follows
            elif record.mode is AgvMode.IDLE and record.agent_free:
                self._send_pending(record, now)

    def _one_per_station(self, jobs: list[Job], pending: dict[str, str]) -> list[Job]:
        """The round's jobs (in their order) less those whose pickup station is taken (see
        :attr:`DispatcherConfig.one_per_station`) by an AGV driving a job there, and those
        whose drop-off station has ``dropoff_queue`` AGVs bound for it already; of several
        jobs for one free station, the pending ones (their AGVs are about to drive there),
        else the most urgent (priority, release time, id)."""
        busy: set[str] = set()
        bound: dict[str, int] = {}
        for record in self._agvs.values():
            if record.mode is not AgvMode.JOB or record.job_id is None:
                continue
            job = self.store.get(record.job_id)
            if job.state in (JobState.TO_DROPOFF, JobState.DROPPING):
                busy.add(job.dropoff)
            elif job.state in (JobState.ASSIGNED, JobState.TO_PICKUP, JobState.PICKING):
                busy.add(job.pickup)
                # it takes the station's dock first: one more in the queue before it
                bound[job.pickup] = bound.get(job.pickup, 0) + 1
            if job.is_open:
                bound[job.dropoff] = bound.get(job.dropoff, 0) + 1
        by_station: dict[str, list[Job]] = {}
        for job in jobs:
            if job.pickup not in busy:
                by_station.setdefault(job.pickup, []).append(job)
        kept: set[str] = set()
        for station_jobs in by_station.values():
            # a pending job keeps its station: its AGV is about to drive there
            held = {j.id for j in station_jobs if j.id in pending}
            kept |= held or {min(station_jobs, key=self._urgency).id}
        queue = self.config.dropoff_queue
        if queue > 0:
            # pending jobs first, then by urgency: each takes a place at its drop-off
            for job in sorted((j for j in jobs if j.id in kept),
                              key=lambda j: (j.id not in pending, *self._urgency(j))):
                if bound.get(job.dropoff, 0) >= queue:
                    kept.discard(job.id)
                else:
                    bound[job.dropoff] = bound.get(job.dropoff, 0) + 1
        return [j for j in jobs if j.id in kept]

    @staticmethod
    def _urgency(job: Job) -> tuple[int, float, str]:
        """Which of two jobs goes first: higher priority, then released earlier, then id."""
        return (-job.priority, job.release_time, job.id)

    def _snapshot(self, record: AgvRecord, now: float) -> AgvSnapshot | None:
        """The AGV as a round sees it, or None if it cannot take a job."""
        if record.pose is None:
            return None
        cap = record.config.payload_kg
        if record.mode in (AgvMode.IDLE, AgvMode.PARKING):
            if record.pending_job_id is None and self.energy.needs_charge(record.energy_wh):
                return None
            return AgvSnapshot(record.id, self._cell(*record.pose[:2]), record.energy_wh, cap,
                               available_at=now)
        if record.mode is AgvMode.JOB and record.job_id is not None:
            job = self.store.get(record.job_id)
            if job.state not in (JobState.TO_DROPOFF, JobState.DROPPING):
                return None
            dropoff = self._cells[job.dropoff]
            dist, secs = self.travel.leg(self._cell(*record.pose[:2]), dropoff)
            if not math.isfinite(secs):
                return None
            left = self.energy.consume(record.energy_wh,
                                       self.energy.drive_wh(dist, job.load.mass_kg))
            if self.energy.needs_charge(left):
                return None
            return AgvSnapshot(record.id, dropoff, left, cap,
                               available_at=now + secs + self.config.weights.drop_s)
        return None

    # ------------------------------------------------------- idle and energy
    def _care_for_idle(self, record: AgvRecord, now: float) -> None:
        if record.pose is None or not record.agent_free:
            return
        if self.energy.needs_charge(record.energy_wh):
            charger = self._free_station(self._chargers, record)
            if charger is not None:
                self._send_order(record, OrderKind.CHARGE, now, station=charger)
                self._event(now, "charging", f"{record.id} to {charger.name} at "
                            f"{self.energy.percent(record.energy_wh):.0f} %", agv_id=record.id)
                return
            # every charger taken: wait on a parking spot, not where the last drop-off left
            # it (in front of a dock, an AGV waiting there walled two others in for 15 min)
        if now - record.idle_since < self.config.park_after_s or self._at_parking(record):
            return
        if record.given_up:
            retry = self.config.spot_retry_s
            record.given_up = {n: t for n, t in record.given_up.items() if now - t < retry}
        spot = self._free_station(self._parking, record, avoid=record.given_up)
        if spot is not None:
            self._send_order(record, OrderKind.PARK, now, station=spot)

    def _care_for_charging(self, record: AgvRecord, now: float) -> None:
        if (record.charging and self.energy.charged_enough(record.energy_wh)
                and now - record.cancel_sent_at > self.config.resend_after_s):
            record.cancel_sent_at = now
            self._outbox.append(Outgoing(record.id, Subtopic.INSTANT_ACTIONS,
                                         self.orders.stop_charging(record.id, at=now)))
            self._event(now, "charging", f"{record.id} charged to "
                        f"{self.energy.percent(record.energy_wh):.0f} %", agv_id=record.id)

    def _at_parking(self, record: AgvRecord) -> bool:
        assert record.pose is not None
        x, y = record.pose[:2]
        if len(self._parking_xy) == 0:
            return False
        return bool((np.hypot(self._parking_xy[:, 0] - x, self._parking_xy[:, 1] - y)
                     < 0.5).any())

    def _free_station(self, stations: Iterable[Station], record: AgvRecord, *,
                      avoid: Collection[str] = ()) -> Station | None:
        """The nearest station of a kind that no other AGV holds or stands on, by grid
        travel, other than those named in ``avoid``."""
        others = [r for r in self._agvs.values() if r.id != record.id]
        held = {r.reserved for r in others}
        taken = [r.pose[:2] for r in others if r.pose is not None]
        assert record.pose is not None
        here = self._cell(*record.pose[:2])
        best: tuple[float, str, Station] | None = None
        near = self.config.occupied_m
        for station in stations:
            sx, sy = station.pose.x, station.pose.y
            if station.name in held or station.name in avoid or any(
                    math.hypot(x - sx, y - sy) < near for x, y in taken):
                continue
            dist = self.travel.distance_m(here, self._cells[station.name])
            if math.isfinite(dist) and (best is None or (dist, station.name) < best[:2]):
                best = (dist, station.name, station)
        return None if best is None else best[2]

    # ------------------------------------------------------------- sending
    def _send_pending(self, record: AgvRecord, now: float) -> None:
        job_id = record.pending_job_id
        assert job_id is not None
        job = self.store.get(job_id)
        record.pending_job_id = None
        if job.state is not JobState.ASSIGNED or job.assigned_agv != record.id:
            return                                  # cancelled or moved meanwhile
        self._send_order(record, OrderKind.JOB, now, job=job)

    def _send_order(self, record: AgvRecord, kind: OrderKind, now: float, *,
                    job: Job | None = None, station: Station | None = None) -> None:
        assert record.pose is not None
        if kind is OrderKind.JOB:
            assert job is not None
            order = self.orders.job_order(record.id, job, start=record.pose, at=now)
            record.job_id = job.id
            record.priority = job.priority
            record.reserved = None
        else:
            assert station is not None
            build = self.orders.charge_order if kind is OrderKind.CHARGE else self.orders.park_order
            order = build(record.id, station, start=record.pose, at=now)
            record.job_id = None
            record.priority = 0
            record.reserved = station.name
        record.order_id = order.order_id
        record.order_kind = kind
        record.order_sent_at = now
        record.mode = {OrderKind.JOB: AgvMode.JOB, OrderKind.CHARGE: AgvMode.CHARGING,
                       OrderKind.PARK: AgvMode.PARKING, OrderKind.MOVE: AgvMode.MOVING}[kind]
        record.agent_free = False
        record.progress_at, record.progress_pose, record.stuck_flagged = now, record.pose, False
        record.best_left_m = math.inf
        self._outbox.append(Outgoing(record.id, Subtopic.ORDER, order))

    def send_move(self, serial: str, goals: Sequence[tuple[str, float, float]], *,
                  at: float) -> None:
        """Send an AGV with no job through (node id, x m, y m) goals (a manual move)."""
        record = self._agvs[serial]
        if record.pose is None:
            raise ValueError(f"{serial} has not reported a position yet")
        order = self.orders.go_to_order(serial, goals=goals, start=record.pose, at=at)
        record.order_id, record.order_kind = order.order_id, OrderKind.MOVE
        record.order_sent_at = at
        record.mode, record.agent_free, record.job_id = AgvMode.MOVING, False, None
        self._outbox.append(Outgoing(serial, Subtopic.ORDER, order))

    def send_instant(self, serial: str, message: InstantActions) -> None:
        """Queue an instant-actions message built elsewhere (traffic coordination)."""
        self._outbox.append(Outgoing(serial, Subtopic.INSTANT_ACTIONS, message))

    def _send_cancel(self, record: AgvRecord, now: float) -> None:
        record.cancel_sent_at = now
        self._outbox.append(Outgoing(record.id, Subtopic.INSTANT_ACTIONS,
                                     self.orders.cancel(record.id, at=now)))

    def _resend_if_unheard(self, record: AgvRecord, now: float) -> None:
        """An order the agent's states do not show yet is sent again (lost on the way)."""
        if (record.order_id and record.agent_order_id != record.order_id
                and record.mode not in (AgvMode.LOST, AgvMode.UNKNOWN, AgvMode.IDLE)
                and now - record.order_sent_at >= self.config.resend_after_s
                and record.agent_free and record.pose is not None):
            if record.order_kind is OrderKind.JOB and record.job_id is not None:
                job = self.store.get(record.job_id)
                if job.state is JobState.ASSIGNED and job.assigned_agv == record.id:
                    self._send_order(record, OrderKind.JOB, now, job=job)
            elif record.order_kind in (OrderKind.CHARGE, OrderKind.PARK) and record.reserved:
                self._send_order(record, record.order_kind, now,
                                 station=self.site.station(record.reserved))

    # ------------------------------------------------------- following states
    def _absorb(self, record: AgvRecord, state: State, at: float) -> None:
        pos = state.agv_position
        if pos is not None and pos.position_initialized:
            record.pose = (pos.x, pos.y, pos.theta)
        record.energy_wh = self.energy.from_percent(state.battery_state.battery_charge)
        record.charging = state.battery_state.charging
        record.driving = state.driving
        record.loaded = bool(state.loads)
        record.agent_order_id = state.order_id
        record.agent_free = agent_is_free(state)
        record.last_state_at = at
        record.errors = tuple(e.error_type for e in state.errors)
        if record.order_id and state.order_id == record.order_id and _NO_ROUTE in record.errors:
            if record.no_route_since is None:
                record.no_route_since = at
        else:
            record.no_route_since = None
        if record.order_id and state.order_id == record.order_id:
            for err in state.errors:
                refs = {r.reference_key: r.reference_value for r in err.error_references or ()}
                if err.error_type in _REJECTIONS and refs.get("orderId") == record.order_id:
                    self._order_rejected(record, err.error_description or err.error_type, at)
                    break

    def _resynchronise(self, record: AgvRecord, state: State, at: float) -> None:
        """First state after a restart or a reconnection: agree with the agent."""
        self._event(at, "recovery", f"{record.id} resynchronised (reports order "
                    f"{state.order_id or 'none'})", agv_id=record.id)
        record.mode = AgvMode.IDLE if record.agent_free else AgvMode.MOVING
        for job in self.store.by_agv(record.id):
            expected = job_order_id(job)
            if state.order_id == expected and job.state is not JobState.QUEUED:
                record.order_id, record.order_kind, record.job_id = expected, OrderKind.JOB, job.id
                record.mode = AgvMode.JOB
                if job.state is JobState.RECOVERY:
                    self._event(at, "recovery", f"{job.id} resumes on {record.id}",
                                agv_id=record.id, job_id=job.id)
            elif job.state is JobState.ASSIGNED:
                record.pending_job_id = job.id      # never reached the agent: send again
            elif job.state in LOAD_MAY_BE_ON_BOARD and job.state is not JobState.RECOVERY:
                self.counters["recoveries"] += 1
                self._transition(job.id, JobState.RECOVERY, at,
                                 reason=f"{record.id} reports order {state.order_id!r}, "
                                        f"not {expected!r}")
            elif job.state is JobState.TO_PICKUP:
                self._transition(job.id, JobState.QUEUED, at,
                                 reason=f"{record.id} no longer runs its order")
        if record.mode is AgvMode.MOVING and not record.order_id:
            # an order of a previous life, of no job of ours: stop it
            self._send_cancel(record, at)
        if record.mode is AgvMode.IDLE:
            record.idle_since = at
        self._round_needed = True

    def _follow_job(self, record: AgvRecord, state: State, at: float) -> None:
        job_id = record.job_id
        assert job_id is not None
        if state.order_id != record.order_id:
            return
        job = self.store.get(job_id)
        if not job.is_open or job.assigned_agv != record.id:
            return
        statuses = {a.action_id: a.action_status for a in state.action_states}
        pick = statuses.get(f"{record.order_id}:pick")
        drop = statuses.get(f"{record.order_id}:drop")
        if pick is ActionStatus.FAILED or drop is ActionStatus.FAILED:
            self._action_failed(record, job, "pick" if pick is ActionStatus.FAILED else "drop",
                                at)
            return
        if drop is ActionStatus.FINISHED:
            target = JobState.DONE
        elif drop in _RUNNING:
            target = JobState.DROPPING
        elif pick is ActionStatus.FINISHED:
            target = JobState.TO_DROPOFF
        elif pick in _RUNNING:
            target = JobState.PICKING
        else:
            target = JobState.TO_PICKUP
        if job.state is JobState.RECOVERY or _ORDER.index(target) > _ORDER.index(job.state):
            if job.state is JobState.RECOVERY and target in (JobState.TO_PICKUP,
                                                              JobState.PICKING):
                return                          # only a loaded AGV resumes a recovery
            self.store.advance_to(job_id, target, at=at, agv=record.id)
            record.progress_at, record.stuck_flagged = at, False
            self._event(at, "job_transition", f"{job_id} {job.state} -> {target}",
                        agv_id=record.id, job_id=job_id)

    def _action_failed(self, record: AgvRecord, job: Job, which: str, at: float) -> None:
        if job.state in (JobState.ASSIGNED, JobState.TO_PICKUP):
            self._transition(job.id, JobState.QUEUED, at, reason=f"{which} failed on {record.id}")
        elif job.state in LOAD_MAY_BE_ON_BOARD and job.state is not JobState.RECOVERY:
            self.counters["recoveries"] += 1
            self._transition(job.id, JobState.RECOVERY, at,
                             reason=f"{which} failed on {record.id}")
        self._round_needed = True

    def _order_rejected(self, record: AgvRecord, why: str, at: float) -> None:
        self.counters["orders_rejected"] += 1
        self._event(at, "order_rejected", f"{record.id} rejected {record.order_id}: {why}",
                    level="warn", agv_id=record.id)
        if record.order_kind is OrderKind.JOB and record.job_id is not None:
            job = self.store.get(record.job_id)
            if job.state in ASSIGNABLE_STATES and job.assigned_agv == record.id:
                self._transition(job.id, JobState.QUEUED, at,
                                 reason=f"{record.id} rejected the order: {why}")
        record.order_id, record.order_kind, record.job_id, record.reserved = "", None, None, None
        record.mode = AgvMode.IDLE
        record.idle_since = at
        self._round_needed = True

    def _check_order_end(self, record: AgvRecord, state: State, at: float) -> None:
        """Our order is over (done, failed or cancelled): the AGV is free for the next."""
        if not record.agent_free or record.mode in (AgvMode.IDLE, AgvMode.UNKNOWN):
            return
        ours = state.order_id == record.order_id
        if not ours and at - record.order_sent_at < self.config.resend_after_s:
            return                                  # our order is still on its way
        if record.mode is AgvMode.CHARGING and ours and record.charging:
            return                                  # arrived and charging: stays put
        if record.order_kind is OrderKind.JOB and record.job_id is not None:
            job = self.store.get(record.job_id)
            if job.is_open and job.assigned_agv == record.id and ours:
                if job.state in (JobState.ASSIGNED, JobState.TO_PICKUP):
                    self._transition(job.id, JobState.QUEUED, at,
                                     reason=f"{record.id} ended its order before the pickup")
                elif job.state is not JobState.RECOVERY:
                    self.counters["recoveries"] += 1
                    self._transition(job.id, JobState.RECOVERY, at,
                                     reason=f"{record.id} ended its order with the job "
                                            f"{job.state}")
            elif job.is_open and job.assigned_agv == record.id and not ours:
                return                              # resend handles it
        record.mode = AgvMode.IDLE
        record.order_kind, record.job_id, record.reserved = None, None, None
        record.idle_since = at
        self._round_needed = True

    # ------------------------------------------------------------ watchdog
    def _watch_progress(self, record: AgvRecord, now: float) -> None:
        if record.mode is AgvMode.PARKING:
            self._watch_parking(record, now)
            return
        if record.mode is not AgvMode.JOB or record.pose is None:
            return
        if self.config.coordination:
            self._refuge_if_no_route(record, now)
        if self._give_back_blocked(record, now):
            return
        last = record.progress_pose
        if last is None or math.hypot(record.pose[0] - last[0],
                                      record.pose[1] - last[1]) >= self.config.progress_m:
            record.progress_pose, record.progress_at = record.pose, now
            record.stuck_flagged = False
            return
        if record.driving is False and record.agent_order_id == record.order_id:
            job = self.store.get(record.job_id) if record.job_id else None
            if job is not None and job.state in (JobState.PICKING, JobState.DROPPING):
                record.progress_at = now            # dwelling for an action is progress
                return
        if not record.stuck_flagged and now - record.progress_at > self.config.stuck_after_s:
            record.stuck_flagged = True
            self.counters["stuck_events"] += 1
            self._event(now, "stuck", f"{record.id} made no progress for "
                        f"{now - record.progress_at:.0f} s on {record.job_id}", level="warn",
                        agv_id=record.id, job_id=record.job_id)

    def _send_refuge(self, agv_id: str, away_from: Sequence[str], now: float) -> None:
        """A ``goToRefuge`` instant action: leave for a refuge clear of ``away_from``."""
        self._outbox.append(Outgoing(agv_id, Subtopic.INSTANT_ACTIONS, self.orders.instant(
            agv_id, "goToRefuge", at=now, parameters={"awayFrom": ",".join(away_from)})))

    def _refuge_if_no_route(self, record: AgvRecord, now: float) -> None:
        """An AGV with a job whose agent has reported no route for ``no_route_after_s`` is
        sent to a refuge clear of those waiting for it (see
        :attr:`DispatcherConfig.no_route_after_s`)."""
        limit, since = self.config.no_route_after_s, record.no_route_since
        if (limit is None or since is None or now - since < limit
                or now - record.refuge_sent_at < limit):
            return
        record.refuge_sent_at = now
        graph = self.traffic.waits.graph()
        waiting = sorted(graph.predecessors(record.id)) if record.id in graph else []
        self.counters["no_route_refuges"] += 1
        self._send_refuge(record.id, waiting, now)
        self._event(now, "no_route_refuge", f"{record.id} has found no route for "
                    f"{now - since:.0f} s: sent to a refuge"
                    + (f" clear of {', '.join(waiting)}" if waiting else ""), level="warn",
                    agv_id=record.id, job_id=record.job_id)

    def _give_back_blocked(self, record: AgvRecord, now: float) -> bool:
        """An AGV bound for a pickup whose way has stayed blocked for ``no_route_after_s``
        (the agent reports no route) gives its job back (see
        :attr:`DispatcherConfig.no_route_after_s`); whether it did, or is doing so."""
        limit, since = self.config.no_route_after_s, record.no_route_since
        if limit is None or since is None or now - since < limit or record.job_id is None:
            return False
        if record.cancel_sent_at >= since:            # given back already: not heard yet
            if now - record.cancel_sent_at > self.config.resend_after_s:
                self._send_cancel(record, now)
            return True
        job = self.store.get(record.job_id)
        if job.state not in (JobState.ASSIGNED, JobState.TO_PICKUP) or record.loaded:
            return False                              # a load on board goes nowhere else
        self._blocked_until[job.pickup] = now + self.config.blocked_retry_s
        self.counters["ways_blocked"] += 1
        self._event(now, "way_blocked", f"{record.id} has found no way to {job.pickup} for "
                    f"{now - since:.0f} s: {job.id} queued again, none sent to "
                    f"{job.pickup} for {self.config.blocked_retry_s:.0f} s", level="warn",
                    agv_id=record.id, job_id=job.id)
        self._send_cancel(record, now)
        record.progress_at = now                      # the cancel is no lack of progress
        return True

    def _watch_parking(self, record: AgvRecord, now: float) -> None:
        """A way to a parking spot that stays blocked (a person, a pallet, an AGV in the
        way) is given up: progress is the way left (grid travel) falling by
        ``progress_m``, which backing off and coming again does not fake. The AGV, idle
        again, is sent to the nearest spot free then."""
        if record.pose is None or record.reserved is None:
            return
        x, y = record.pose[:2]
        left = self.travel.distance_m(self._cell(x, y), self._cells[record.reserved])
        if not math.isfinite(left):                 # off the travel grid (hugging a wall)
            spot = self.site.station(record.reserved).pose
            left = math.hypot(spot.x - x, spot.y - y)
        if left < record.best_left_m - self.config.progress_m:
            record.best_left_m, record.progress_at = left, now
            return
        if (now - record.progress_at > self.config.stuck_after_s
                and now - record.cancel_sent_at > self.config.resend_after_s):
            self.counters["parking_abandoned"] += 1
            self._event(now, "parking_abandoned", f"{record.id} made no progress to "
                        f"{record.reserved} for {now - record.progress_at:.0f} s: order "
                        "cancelled", level="warn", agv_id=record.id)
            record.given_up[record.reserved] = now
            self._send_cancel(record, now)
            record.progress_at = now

    # ------------------------------------------------------------ recovery
    def _recover_from_store(self) -> None:
        """Bind each open, assigned job to its AGV; the agents' first states settle the rest."""
        for job in self.store.open_jobs():
            if job.assigned_agv is None:
                continue
            record = self._agvs.get(job.assigned_agv)
            if record is None:
                self._event(self.now, "recovery", f"{job.id} is assigned to unknown AGV "
                            f"{job.assigned_agv}", level="warn", job_id=job.id)
                continue
            if job.state is JobState.ASSIGNED:
                record.pending_job_id = job.id
            else:
                record.job_id, record.order_kind = job.id, OrderKind.JOB
                record.order_id = job_order_id(job)

    # -------------------------------------------------------------- helpers
    def _cell(self, x: float, y: float) -> Cell:
        return self.grid.world_to_cell(x, y)

    def _transition(self, job_id: str, to: JobState, at: float, *, agv: str | None = None,
                    reason: str | None = None) -> Job:
        job = self.store.transition(job_id, to, at=at, agv=agv, reason=reason)
        self._event(at, "job_transition", f"{job_id} -> {to}" + (f" ({reason})" if reason else ""),
                    level="warn" if to in (JobState.RECOVERY, JobState.FAILED) else "info",
                    agv_id=job.assigned_agv, job_id=job_id)
        if to is JobState.QUEUED:
            self._round_needed = True
        return job

    def _event(self, t: float, kind: str, text: str, *, level: str = "info",
               agv_id: str | None = None, job_id: str | None = None) -> None:
        self._events.append(FleetEvent(t=t, kind=kind, text=text, level=level, agv_id=agv_id,
                                       job_id=job_id))
        if log.isEnabledFor(logging.INFO):
            log.log(logging.WARNING if level != "info" else logging.INFO, "%s: %s", kind, text)


_ORDER = (JobState.QUEUED, JobState.ASSIGNED, JobState.TO_PICKUP, JobState.PICKING,
          JobState.TO_DROPOFF, JobState.DROPPING, JobState.DONE)
