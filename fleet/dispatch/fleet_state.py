"""What a dispatcher knows and has decided, shared by its policies.

One :class:`FleetState` per :class:`~fleet.dispatch.dispatcher.Dispatcher`: the site and
its travel model, the job store, one :class:`~fleet.dispatch.fleet_view.AgvRecord` per
AGV, the round and chore timers, the counters, and the outbox and event list the
policies (:mod:`~fleet.dispatch.rounds`, :mod:`~fleet.dispatch.chores`,
:mod:`~fleet.dispatch.following`, :mod:`~fleet.dispatch.watchdog`,
:mod:`~fleet.dispatch.refuges`) write to. The policies are functions of it; none keeps
state of its own, so that what the dispatcher knows is in one place.

Site time in s, distances in m.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime

import numpy as np

from fleet.dispatch.config import DispatcherConfig
from fleet.dispatch.fleet_view import AgvRecord
from fleet.dispatch.order_factory import OrderFactory
from fleet.dispatch.store import JobStore
from fleet.dispatch.traffic import FleetTraffic
from fleet.dispatch.travel import Cell, TravelCache
from fleet.energy import EnergyModel
from fleet.jobs import Job, JobState
from fleet.kinds import StationKind
from fleet.protocol.topics import Subtopic
from fleet.protocol.vda5050 import InstantActions, Order
from fleet.protocol.wire import site_timestamp
from fleet.site import AgvConfig, Site
from fleet.telemetry.frames import FleetEvent
from planner.grid import GridMap

__all__ = ["FleetState", "Outgoing", "log"]

log = logging.getLogger("agvfleet.dispatcher")

@dataclass(frozen=True)
class Outgoing:
    """A message for one AGV: its serial number, the subtopic and the message."""

    serial: str
    subtopic: Subtopic
    message: Order | InstantActions


class FleetState:
    """The state a dispatcher's policies share (see the module docstring).

    ``agvs`` defaults to the site's fleet; ``travel_grid`` to the site's map inflated by
    the largest AGV radius (m), so that travel estimates are ways an AGV can drive.
    """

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
        self.cells = {s.name: self.cell(s.pose.x, s.pose.y) for s in site.stations}
        self.travel.precompute(set(self.cells.values()))
        self.chargers = site.stations_of(StationKind.CHARGER)
        self.parking = site.stations_of(StationKind.PARKING)
        self.parking_xy = np.array([(s.pose.x, s.pose.y) for s in self.parking]).reshape(-1, 2)
        self.agvs: dict[str, AgvRecord] = {
            a.id: AgvRecord(config=a, energy_wh=self.energy.from_percent(100.0 * a.battery_soc),
                            idle_since=start_time, progress_at=start_time)
            for a in fleet}
        self.traffic = FleetTraffic(site.spec.zones)
        # per AGV of another transport: why it cannot do an instant action (None: it can)
        self.instant_limits: dict[str, Callable[[str], str | None]] = {}
        self.outbox: list[Outgoing] = []
        self.events: list[FleetEvent] = []
        self.round_needed = True        # something changed since the last round
        self.last_round = -math.inf
        self.last_chores = -math.inf
        self.now = start_time
        self.counters = {"rounds": 0, "assignments": 0, "reassignments": 0, "stuck_events": 0,
                         "agents_lost": 0, "recoveries": 0, "orders_rejected": 0,
                         "evacuations": 0, "parking_abandoned": 0, "ways_blocked": 0,
                         "no_route_refuges": 0}
        # pickup station -> site time (s) until which no job is assigned to pick up there
        self.blocked_until: dict[str, float] = {}

    def cell(self, x: float, y: float) -> Cell:
        """The travel grid's cell of a point (m)."""
        return self.grid.world_to_cell(x, y)

    def transition(self, job_id: str, to: JobState, at: float, *, agv: str | None = None,
                   reason: str | None = None) -> Job:
        """Move a job to ``to`` in the store (first), then tell the logs; a job queued again
        calls for a round."""
        job = self.store.transition(job_id, to, at=at, agv=agv, reason=reason)
        self.event(at, "job_transition", f"{job_id} -> {to}" + (f" ({reason})" if reason else ""),
                   level="warn" if to in (JobState.RECOVERY, JobState.FAILED) else "info",
                   agv_id=job.assigned_agv, job_id=job_id)
        if to is JobState.QUEUED:
            self.round_needed = True
        return job

    def event(self, t: float, kind: str, text: str, *, level: str = "info",
              agv_id: str | None = None, job_id: str | None = None) -> None:
        """An event for logs and viewers at site time ``t`` (s)."""
        self.events.append(FleetEvent(t=t, kind=kind, text=text, level=level, agv_id=agv_id,
                                      job_id=job_id))
        if log.isEnabledFor(logging.INFO):
            log.log(logging.WARNING if level != "info" else logging.INFO, "%s: %s", kind, text)
