"""Telemetry frames from a simulated run: the world's objects and the agents' views.

Plain data only (:mod:`fleet.telemetry.frames`); the recorder that turns them
into Rerun log calls lives at the edge, in :mod:`fleet.viewer.rerun_log`.

:class:`FrameBuilder` keeps what it needs between two frames, so that a frame
costs little when nothing but the poses changed: the open jobs and the job
counts are read from the SQLite store only after the dispatcher reported a job
event (every store write of the dispatcher comes with one; the zenoh service
relies on the same rule to publish job states), and collisions and yields are
reported once, in the first frame after they happened, whatever ``frame_every``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from agents.controller import AgentController
from agents.traffic import TrafficAgent
from fleet.dispatch.store import JobStore
from fleet.jobs import JobState
from fleet.site import Site
from fleet.telemetry.frames import (
    FleetEvent,
    JobLine,
    PalletView,
    PersonView,
    TelemetryFrame,
)
from fleet.telemetry.site_view import site_view_of
from sim.collisions import CollisionEvent, CollisionMonitor
from sim.world import StepResult, World

__all__ = ["FrameBuilder", "frame_of", "site_view_of"]


def frame_of(result: StepResult, controllers: Mapping[str, AgentController], *,
             jobs: tuple[JobLine, ...] = (), events: tuple[FleetEvent, ...] = (),
             kpis: dict[str, float] | None = None) -> TelemetryFrame:
    """One frame of the run at ``result``'s tick: AGVs as their agents see themselves
    (pose, status, paths), people and pallets as the world has them."""
    state = result.state
    agvs = tuple(ctl.view() for ctl in controllers.values())
    people = tuple(PersonView(pid, float(xy[0]), float(xy[1]), float(r), float(v[0]),
                              float(v[1]))
                   for pid, xy, r, v in zip(state.person_ids, state.person_xy,
                                            state.person_radius, state.person_vel, strict=True))
    pallets = tuple(PalletView(pid, *map(float, rect))
                    for pid, rect in zip(state.pallet_ids, state.pallet_rects, strict=True))
    return TelemetryFrame(tick=result.tick, t=result.t, agvs=agvs, people=people,
                          pallets=pallets, jobs=jobs, kpis=dict(kpis or {}), events=events)


def collision_event(c: CollisionEvent) -> FleetEvent:
    """The event-log line of one contact."""
    return FleetEvent(t=c.t, kind="collision", level="error", agv_id=c.agv_id,
                      text=f"{c.agv_id} hit {c.other} ({c.kind}) at ({c.x:.1f}, {c.y:.1f}) m")


class FrameBuilder:
    """Frames of one run (see the module docstring).

    ``world``: its contacts are read from ``world.monitor`` (made anew by each reset);
    ``traffic``: the coordination layer's agents (empty: a reactive fleet).
    """

    def __init__(self, site: Site, store: JobStore, controllers: Mapping[str, AgentController],
                 *, world: World, traffic: Mapping[str, TrafficAgent] | None = None) -> None:
        self.site = site
        self.store = store
        self.controllers = controllers
        self.traffic = traffic or {}
        self.world = world
        self._monitor: CollisionMonitor | None = None
        self._collisions_seen = 0
        self._yields = {agv_id: agent.yields for agv_id, agent in self.traffic.items()}
        self._where = {s.name: (s.pose.x, s.pose.y) for s in site.stations}
        self._jobs: tuple[JobLine, ...] = ()
        self._done = 0
        self._queued = 0
        self._stale = True

    def frame(self, result: StepResult, events: Iterable[FleetEvent]) -> TelemetryFrame:
        """The frame at ``result``'s tick; ``events``: the dispatcher's and the runner's since
        the last frame."""
        t = result.t
        out = list(events)
        if any(e.job_id is not None for e in out):
            self._stale = True
        if self._stale:
            self._read_jobs()
        out.extend(self._new_collisions())
        out.extend(self._new_yields(t))
        hours = max(t / 3600.0, 1e-9)
        kpis = {"throughput_per_h": self._done / hours, "queue_length": float(self._queued),
                "jobs_done": float(self._done), "collisions": float(self._collisions_seen)}
        return frame_of(result, self.controllers, jobs=self._jobs, events=tuple(out), kpis=kpis)

    def _read_jobs(self) -> None:
        where = self._where
        self._jobs = tuple(
            JobLine(job.id, str(job.kind), str(job.state), where[job.pickup],
                    where[job.dropoff], job.assigned_agv)
            for job in self.store.open_jobs())
        counts = self.store.counts()
        self._done = counts.get(JobState.DONE, 0)
        self._queued = counts.get(JobState.QUEUED, 0)
        self._stale = False

    def _new_collisions(self) -> list[FleetEvent]:
        monitor = self.world.monitor
        if monitor is not self._monitor:     # a reset: a new run's contacts
            self._monitor, self._collisions_seen = monitor, 0
        new = monitor.events[self._collisions_seen:]
        self._collisions_seen += len(new)
        return [collision_event(c) for c in new]

    def _new_yields(self, t: float) -> list[FleetEvent]:
        out = []
        for agv_id, agent in self.traffic.items():
            if agent.yields != self._yields[agv_id]:
                self._yields[agv_id] = agent.yields
                to = ", ".join(agent.waits_for) or "a zone's holder"
                out.append(FleetEvent(t=t, kind="yield", level="info", agv_id=agv_id,
                                      text=f"{agv_id} yields ({agent.mode}) to {to}"))
        return out
