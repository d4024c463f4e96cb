"""The fleet as the wire shows it, folded into telemetry frames; free of zenoh and rerun.

:class:`FleetPicture` takes the parsed messages a viewer hears (VDA 5050 state,
visualization and connection, the agents' planned paths, job states, liveliness
tokens, the simulated world's people and pallets) and makes a
:class:`~fleet.telemetry.frames.TelemetryFrame` whenever asked: the AGVs as last
heard, the open jobs as lines, KPIs, and the events that happened since the
previous frame. The zenoh side (:mod:`fleet.viewer.bridge`) feeds it from its
callbacks; every method is thread-safe.

Events are derived from changes, as nobody publishes them: a job first heard of
(``job_submitted``), a job given to an AGV (``assignment``), any other job state
change (``job_transition``, a warning into RECOVERY or FAILED), an order refused
by its AGV (``order_rejected``: a new orderError / orderUpdateError /
validationError in its state), an AGV that reports being stuck (``stuck``) or
holding for the traffic rules (``yield``), an agent whose liveliness token went
(``agent_lost``; ``agent_offline`` after an orderly goodbye) or came back
(``agent_online``), and contacts the simulated world reports (``collision``).

Example::

    picture = FleetPicture(site)
    picture.on_state("agv01", state)            # from uagv/v2/+/agv01/state
    frame = picture.frame(tick=12, t=1.2)
"""

from __future__ import annotations

import logging
import re
import threading
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from fleet.jobs import JobState
from fleet.protocol.jobs_api import JobStatus
from fleet.protocol.vda5050 import (
    ActionStatus,
    Connection,
    ConnectionState,
    ErrorLevel,
    State,
    Visualization,
)
from fleet.runtime.simwire import AgentPath, SimWorld
from fleet.site import Site
from fleet.telemetry.frames import (
    AgvView,
    FleetEvent,
    JobLine,
    PalletView,
    PersonView,
    TelemetryFrame,
)

__all__ = ["DEFAULT_RADIUS_M", "FleetPicture", "safe_id", "status_of"]

log = logging.getLogger(__name__)

# Footprint radius of an AGV the site file does not list, m.
DEFAULT_RADIUS_M = 0.5
_UNSAFE = re.compile(r"[^A-Za-z0-9_.\-]")
_ORDER_ERRORS = frozenset({"orderError", "orderUpdateError", "validationError"})
_STUCK_ERRORS = frozenset({"noRouteError", "navigationError"})
_TERMINAL = frozenset({JobState.DONE, JobState.FAILED, JobState.CANCELLED})


def safe_id(serial: str) -> str:
    """A serial number as an entity-path part: VDA 5050 allows ':', Rerun paths do not."""
    return _UNSAFE.sub("_", serial)


def status_of(state: State | None, *, lost: bool = False) -> str:
    """The colour word of an AGV (see :class:`~fleet.telemetry.frames.AgvView`) from its last
    VDA 5050 state, by the rules of ``AgentController.status``."""
    if lost:
        return "lost"
    if state is None:
        return "idle"
    if any(e.error_level is ErrorLevel.FATAL for e in state.errors):
        return "error"
    if state.paused or any(i.info_type == "holding" for i in state.information or ()):
        return "yielding"
    if any(e.error_type in _STUCK_ERRORS for e in state.errors):
        return "stuck"
    running = {a.action_type for a in state.action_states
               if a.action_status in (ActionStatus.RUNNING, ActionStatus.INITIALIZING)}
    if "pick" in running:
        return "picking"
    if "drop" in running:
        return "dropping"
    if state.battery_state.charging:
        return "charging"
    if not state.node_states and not state.driving:
        return "idle"
    waiting = {a.action_type for a in state.action_states
               if a.action_status is ActionStatus.WAITING}
    if "pick" in waiting:
        return "to_pickup"
    if state.loads or "drop" in waiting:
        return "to_dropoff"
    return "parking"


@dataclass
class _Agv:
    """What is known of one AGV (mutable, under the picture's lock)."""

    id: str
    radius: float
    pose: tuple[float, float, float] | None = None
    velocity: tuple[float, float] = (0.0, 0.0)
    state: State | None = None
    path: npt.NDArray[np.float64] | None = None
    alive: bool = False
    lost: bool = False               # its token went (and has not come back)
    offline: bool = False            # said OFFLINE before its token went
    errors: frozenset[tuple[str, str]] = frozenset()
    holding: bool = False


@dataclass
class _Pending:
    """An event waiting for the next frame, which gives it its time."""

    kind: str
    text: str
    level: str = "info"
    agv_id: str | None = None
    job_id: str | None = None


@dataclass
class _World:
    people: tuple[PersonView, ...] = ()
    pallets: tuple[PalletView, ...] = ()
    contacts: int = 0


@dataclass
class FleetPicture:
    """See the module docstring. ``site`` gives station positions and AGV radii."""

    site: Site
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _agvs: dict[str, _Agv] = field(default_factory=dict)
    _jobs: dict[str, JobStatus] = field(default_factory=dict)   # open jobs
    _versions: dict[str, int] = field(default_factory=dict)     # every job heard of
    _done: int = 0
    _events: list[_Pending] = field(default_factory=list)
    _world: _World = field(default_factory=_World)
    _first_t: float | None = None
    _unknown_stations: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self._radius = {a.id: a.radius_m for a in self.site.agvs}
        self._where = {s.name: (s.pose.x, s.pose.y) for s in self.site.stations}

    # ------------------------------------------------------------ the AGVs
    def _agv(self, serial: str) -> _Agv:
        agv = self._agvs.get(serial)
        if agv is None:
            agv = self._agvs[serial] = _Agv(safe_id(serial),
                                            self._radius.get(serial, DEFAULT_RADIUS_M))
        return agv

    def on_visualization(self, serial: str, vis: Visualization) -> None:
        """Pose and velocity, at the agent's period."""
        with self._lock:
            agv = self._agv(serial)
            if vis.agv_position is not None:
                p = vis.agv_position
                agv.pose = (p.x, p.y, p.theta)
            if vis.velocity is not None:
                agv.velocity = (vis.velocity.vx or 0.0, vis.velocity.omega or 0.0)

    def on_state(self, serial: str, state: State) -> None:
        """Status, battery, errors; the pose too until a visualization is heard."""
        with self._lock:
            agv = self._agv(serial)
            if agv.state is not None and state.header_id < agv.state.header_id:
                return                                     # an older state overtaken
            agv.state = state
            if agv.pose is None and state.agv_position is not None:
                p = state.agv_position
                agv.pose = (p.x, p.y, p.theta)
            errors = frozenset((e.error_type, e.error_description or "") for e in state.errors)
            for kind, text in sorted(errors - agv.errors):
                if kind in _ORDER_ERRORS:
                    self._note("order_rejected", f"{serial} rejected order "
                               f"{state.order_id or '-'}: {text or kind}", "warn", serial)
                elif kind in _STUCK_ERRORS:
                    self._note("stuck", f"{serial}: {text or kind}", "warn", serial)
                else:
                    self._note("agent_error", f"{serial}: {kind}: {text}", "warn", serial)
            agv.errors = errors
            holds = [i.info_description or "" for i in state.information or ()
                     if i.info_type == "holding"]
            if holds and not agv.holding:
                self._note("yield", f"{serial} holds: {holds[0]}", "info", serial)
            agv.holding = bool(holds)

    def on_path(self, path: AgentPath) -> None:
        """The planned path (x0, y0, x1, y1, ...) m; none (empty) once the order is done."""
        points = np.asarray(path.points, dtype=np.float64).reshape(-1, 2)
        points.setflags(write=False)        # the recorder then compares it by identity
        with self._lock:
            self._agv(path.serial).path = points if len(points) >= 2 else None

    def on_connection(self, serial: str, message: Connection) -> None:
        """ONLINE / OFFLINE / CONNECTIONBROKEN as the agent says it."""
        with self._lock:
            self._agv(serial).offline = message.connection_state is not ConnectionState.ONLINE

    def on_token(self, serial: str, alive: bool) -> None:
        """The agent's liveliness token appeared or went."""
        with self._lock:
            agv = self._agv(serial)
            if alive == agv.alive:
                return
            agv.alive, agv.lost = alive, not alive
            if alive:
                agv.offline = False
                self._note("agent_online", f"{serial} online", "info", serial)
            elif agv.offline:
                self._note("agent_offline", f"{serial} went offline", "info", serial)
            else:
                self._note("agent_lost", f"{serial} lost (its connection token is gone)",
                           "warn", serial)

    # -------------------------------------------------------------- the jobs
    def on_job(self, job: JobStatus) -> None:
        """A job's state as the dispatcher publishes it (on every change)."""
        with self._lock:
            before = self._versions.get(job.id)
            if before is not None and job.version <= before:
                return                                    # a repeat or an older one
            old = self._jobs.get(job.id)
            self._versions[job.id] = job.version
            if before is None and job.state is JobState.QUEUED:
                self._note("job_submitted", f"{job.id} {job.kind} {job.pickup} -> "
                           f"{job.dropoff}", job_id=job.id)
            elif job.state is JobState.ASSIGNED and job.assigned_agv is not None:
                self._note("assignment", f"{job.id} -> {job.assigned_agv}",
                           agv_id=job.assigned_agv, job_id=job.id)
            else:
                was = f"{old.state} " if old is not None else ""
                why = f" ({job.failure_reason})" if job.failure_reason and job.state in (
                    JobState.RECOVERY, JobState.FAILED, JobState.CANCELLED) else ""
                level = "warn" if job.state in (JobState.RECOVERY, JobState.FAILED) else "info"
                self._note("job_transition", f"{job.id} {was}-> {job.state}{why}", level,
                           job.assigned_agv, job.id)
            if job.state in _TERMINAL:
                self._jobs.pop(job.id, None)
                self._done += job.state is JobState.DONE
            else:
                self._jobs[job.id] = job

    def seed_jobs(self, jobs: list[JobStatus]) -> None:
        """Jobs listed at start (open ones before the viewer came): no events for them."""
        with self._lock:
            for job in jobs:
                if job.id not in self._versions:
                    self._versions[job.id] = job.version
                    if job.state not in _TERMINAL:
                        self._jobs[job.id] = job

    # ------------------------------------------------------------- the world
    def on_world(self, world: SimWorld) -> None:
        """People, pallets and contacts of a simulated world's tick."""
        xy = np.asarray(world.person_xy, dtype=np.float64).reshape(-1, 2)
        rects = np.asarray(world.pallet_rects, dtype=np.float64).reshape(-1, 4)
        people = tuple(PersonView(pid, float(x), float(y), float(r))
                       for pid, (x, y), r in zip(world.person_ids, xy, world.person_radius,
                                                 strict=True))
        pallets = tuple(PalletView(pid, *map(float, rect))
                        for pid, rect in zip(world.pallet_ids, rects, strict=True))
        with self._lock:
            # Unchanged pallets keep their tuple: the recorder logs pallets only on change.
            same = pallets == self._world.pallets
            self._world = _World(people, self._world.pallets if same else pallets,
                                 self._world.contacts + len(world.contacts))
            for line in world.contacts:
                parts = line.split()
                agv = parts[1] if len(parts) > 1 else None
                self._note("collision", _contact_text(parts) or line, "error", agv)

    def last_pose(self, serial: str) -> tuple[float, float, float] | None:
        """The last pose (m, m, rad) heard of AGV ``serial``, or None."""
        with self._lock:
            agv = self._agvs.get(serial)
            return None if agv is None else agv.pose

    # ------------------------------------------------------------ the frame
    def _note(self, kind: str, text: str, level: str = "info", agv_id: str | None = None,
              job_id: str | None = None) -> None:
        self._events.append(_Pending(kind, text, level, agv_id, job_id))

    def frame(self, tick: int, t: float) -> TelemetryFrame:
        """The fleet now, stamped ``tick`` and ``t`` s; takes the events since the last one."""
        with self._lock:
            if self._first_t is None:
                self._first_t = t
            events = tuple(FleetEvent(t, e.kind, e.text, e.level, e.agv_id, e.job_id)
                           for e in self._events)
            self._events = []
            agvs = tuple(self._view(agv) for _serial, agv in sorted(self._agvs.items())
                         if agv.pose is not None)
            jobs = tuple(line for job in self._jobs.values()
                         if (line := self._job_line(job)) is not None)
            states = Counter(job.state for job in self._jobs.values())
            hours = max((t - self._first_t) / 3600.0, 1e-9)
            kpis = {"throughput_per_h": self._done / hours,
                    "queue_length": float(states[JobState.QUEUED]),
                    "jobs_done": float(self._done),
                    "agents_online": float(sum(a.alive for a in self._agvs.values())),
                    "collisions": float(self._world.contacts)}
            world = self._world
        return TelemetryFrame(tick=tick, t=t, agvs=agvs, people=world.people,
                              pallets=world.pallets, jobs=jobs, kpis=kpis, events=events)

    def _view(self, agv: _Agv) -> AgvView:
        assert agv.pose is not None
        x, y, theta = agv.pose
        state = agv.state
        battery = state.battery_state.battery_charge if state is not None else 100.0
        return AgvView(id=agv.id, x=x, y=y, theta=theta, radius=agv.radius,
                       v=agv.velocity[0], w=agv.velocity[1],
                       status=status_of(state, lost=agv.lost), battery=float(battery),
                       job_id=(state.order_id or None) if state is not None else None,
                       loaded=bool(state is not None and state.loads),
                       path=None if agv.lost else agv.path)

    def _job_line(self, job: JobStatus) -> JobLine | None:
        pickup, dropoff = self._where.get(job.pickup), self._where.get(job.dropoff)
        if pickup is None or dropoff is None:
            missing = job.pickup if pickup is None else job.dropoff
            if missing not in self._unknown_stations:
                self._unknown_stations.add(missing)
                log.warning("job %s names station %r, which site %r does not have: not drawn",
                            job.id, missing, self.site.name)
            return None
        return JobLine(job.id, str(job.kind), str(job.state), pickup, dropoff, job.assigned_agv)


def _contact_text(parts: list[str]) -> str | None:
    """``kind agv other x y`` as the simulator's own collision line, or None if malformed."""
    if len(parts) != 5:
        return None
    kind, agv, other, x, y = parts
    return f"{agv} hit {other} ({kind}) at ({x}, {y}) m"
