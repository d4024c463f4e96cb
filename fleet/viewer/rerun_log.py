"""FleetRecorder: telemetry frames into a Rerun recording (file, live viewer, or both).

Example::

    with FleetRecorder(save="run.rrd", recording_id=recording_id_for(seed, "demo")) as rec:
        rec.log_site(site_view)
        for frame in frames:
            rec.log_frame(frame)

Recordings are deterministic: no wall-clock timelines (``log_time``/``log_tick``
are off), no recording properties with a start time, a recording id given by
the caller (see :func:`fleet.viewer.entities.recording_id_for`), and rows
buffered per tick count, never per wall-clock interval. Two runs that log the
same frames therefore give the same content (row ids and chunk ids still differ:
they are Rerun's own time-ordered identifiers).

Cost: rows are buffered and sent as columns every ``flush_ticks`` ticks
(see :mod:`fleet.viewer.rerun_log_columns`); paths, pallets and job lines are
logged only when they change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr

from fleet.telemetry.frames import (
    AgvView,
    FleetEvent,
    JobLine,
    PalletView,
    SiteView,
    TelemetryFrame,
)
from fleet.viewer.entities import (
    AGV_CANDIDATES,
    AGV_FOOTPRINT,
    AGV_HEADING,
    AGV_PATH,
    AGV_TRAJECTORY,
    APPLICATION_ID,
    BATTERY,
    EVENT_LEVELS,
    EVENTS,
    JOBS,
    KPI,
    PALLETS,
    PEOPLE,
    check_path_part,
    status_colors,
)
from fleet.viewer.errors import TelemetryError
from fleet.viewer.rerun_log_columns import RowBuffer, SeriesBuffer, StripBuffer, nanos
from fleet.viewer.rerun_log_site import (
    default_blueprint,
    log_path_style,
    log_site,
    log_styles,
)

__all__ = ["FleetRecorder", "RecorderConfig"]

_JOB_OPEN_RGBA = np.array([255, 150, 0, 200], dtype=np.uint8)      # waiting for an AGV
_JOB_ASSIGNED_RGBA = np.array([60, 130, 255, 200], dtype=np.uint8)
_HEADING_LENGTH = 1.6      # heading arrow length in footprint radii
# How far (m) a path's first point may lag behind its AGV before the path is logged again:
# about one footprint, so the line never visibly trails; the DWA trajectory fills the gap.
_PATH_SLACK_M = 0.5


@dataclass(frozen=True)
class RecorderConfig:
    """How much and how often the recorder logs.

    every: log the spatial picture of every ``every``-th tick (``tick % every == 0``);
        events are never dropped.
    series_every: log KPIs and batteries every ``series_every``-th tick: they change
        slowly, and one scalar row per AGV per tick would be most of the file
        (each row carries a 16-byte row id and both time stamps).
    path_every: look at the remaining paths at ticks that are multiples of
        ``path_every`` (and logged), 5 by default (0.5 s at 0.1 s ticks): comparing 20
        paths every tick was a third of the recorder's time, while a path changes only
        when a waypoint is passed or a new plan is made (the zenoh agents publish
        theirs once a second).
    flush_ticks: frames buffered before the rows are sent. 200 ticks (20 s simulated,
        0.33 s of wall time at 60x) keeps the per-entity cost of a send small; a
        viewer fed in real time wants a few ticks (:meth:`for_live_viewer`).
    candidates: also log the DWA's candidate trajectories (many strips per AGV).
    """

    every: int = 1
    series_every: int = 10
    path_every: int = 5
    flush_ticks: int = 200
    candidates: bool = False

    @classmethod
    def for_live_viewer(cls, *, flush_ticks: int = 5, candidates: bool = False) -> RecorderConfig:
        """Frames arrive in real time (zenoh bridge): send every few ticks, not every 200."""
        return cls(every=1, series_every=1, path_every=1, flush_ticks=flush_ticks,
                   candidates=candidates)

    def __post_init__(self) -> None:
        if self.every < 1:
            raise TelemetryError(f"RecorderConfig.every must be >= 1 tick, got {self.every}")
        if self.series_every < 1:
            raise TelemetryError(
                f"RecorderConfig.series_every must be >= 1 tick, got {self.series_every}")
        if self.path_every < 1:
            raise TelemetryError(
                f"RecorderConfig.path_every must be >= 1 tick, got {self.path_every}")
        if self.flush_ticks < 1:
            raise TelemetryError(
                f"RecorderConfig.flush_ticks must be >= 1 tick, got {self.flush_ticks}")


class FleetRecorder:
    """Logs a SiteView once and TelemetryFrames per tick to Rerun sinks.

    Sinks: ``save`` (an .rrd path) and/or ``connect`` (a viewer's gRPC URL such as
    ``rerun+http://127.0.0.1:9876/proxy``, see :mod:`fleet.viewer.rerun_viewer`).
    Each sink gets the default blueprint. Call :meth:`close` (or use ``with``) so
    the last rows are sent and the file's footer is written.
    """

    def __init__(
        self,
        *,
        recording_id: str,
        save: str | Path | None = None,
        connect: str | None = None,
        config: RecorderConfig | None = None,
        name: str | None = None,
        application_id: str = APPLICATION_ID,
    ) -> None:
        if save is None and connect is None:
            raise TelemetryError("FleetRecorder needs a sink: save=PATH and/or connect=URL")
        if save is not None and not Path(save).resolve().parent.is_dir():
            raise TelemetryError(f"{save}: cannot record there, its directory does not exist")
        self.config = config or RecorderConfig()
        self._rec = rr.RecordingStream(application_id, recording_id=recording_id,
                                       send_properties=False)
        # Wall-clock timelines would make two recordings of one run differ.
        self._rec.set_log_time_enabled(False)
        self._rec.set_log_tick_enabled(False)
        try:
            sinks: list[Any] = []
            if save is not None:
                sinks.append(rr.FileSink(str(save)))
            if connect is not None:
                sinks.append(rr.GrpcSink(connect))
            rr.set_sinks(*sinks, default_blueprint=default_blueprint(), recording=self._rec)
        except (RuntimeError, ValueError) as exc:     # the SDK's own words, e.g. a bad URL
            raise TelemetryError(f"cannot open the recording's sinks: {exc}") from exc
        self._rec.send_recording_name(name or recording_id)
        log_styles(self._rec)
        self._closed = False
        self._last_tick: int | None = None
        self._pending = 0
        # Per AGV: (the array if read-only, the bytes of its points ahead, its first point),
        # or None once cleared.
        self._last_paths: dict[str, tuple[npt.NDArray[np.float64] | None, bytes,
                                          tuple[float, float]] | None] = {}
        self._last_pallets: tuple[PalletView, ...] | None = None
        self._last_jobs: tuple[JobLine, ...] | None = None
        self._footprint = RowBuffer(AGV_FOOTPRINT)
        self._heading = RowBuffer(AGV_HEADING)
        self._paths: dict[str, StripBuffer] = {}
        self._trajectories = StripBuffer(AGV_TRAJECTORY)
        self._trajectories_shown = True      # so that the first frame is logged
        self._battery = SeriesBuffer(BATTERY)
        self._last_ids: tuple[str, ...] | None = None
        self._last_statuses: tuple[str, ...] | None = None
        self._colors = np.zeros((0, 4), dtype=np.uint8)
        self._candidates = StripBuffer(AGV_CANDIDATES)
        self._people = RowBuffer(PEOPLE)
        self._pallets = RowBuffer(PALLETS)
        self._jobs = RowBuffer(JOBS)
        self._kpis = SeriesBuffer(KPI)
        self._last_kpis: tuple[str, ...] | None = None
        self._events: dict[str, RowBuffer] = {}

    # --------------------------------------------------------------- lifecycle
    def __enter__(self) -> FleetRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    @property
    def recording_id(self) -> str:
        """The recording id this recorder writes."""
        return self._rec.get_recording_id()

    def close(self) -> None:
        """Send buffered rows, flush and close every sink (writes the .rrd footer)."""
        if self._closed:
            return
        self.flush()
        self._rec.flush()
        self._rec.disconnect()
        self._closed = True

    # ---------------------------------------------------------------- logging
    def log_site(self, site: SiteView) -> None:
        """Log the static site (map image, stations, walkways, zones)."""
        self._check_open()
        log_site(self._rec, site)

    def log_frame(self, frame: TelemetryFrame) -> None:
        """Buffer one tick; rows are sent every ``config.flush_ticks`` frames."""
        self._check_open()
        tick = frame.tick
        if self._last_tick is not None and tick < self._last_tick:
            raise TelemetryError(
                f"frame tick {tick} comes after tick {self._last_tick}: ticks must not go back")
        if not (math.isfinite(frame.t) and frame.t >= 0.0):
            raise TelemetryError(f"frame tick {tick}: time {frame.t} s is not finite and >= 0")
        self._last_tick = tick
        t_ns = nanos(frame.t)
        for event in frame.events:
            self._add_event(tick, event)
        ids = tuple(a.id for a in frame.agvs)
        if ids != self._last_ids:
            self._check_ids(tick, ids)
        if tick % self.config.every == 0:
            self._add_agvs(tick, t_ns, ids, frame.agvs)
            self._add_people(tick, t_ns, frame)
            if frame.pallets != self._last_pallets:
                self._add_pallets(tick, t_ns, frame.pallets)
            if frame.jobs != self._last_jobs:
                self._add_jobs(tick, t_ns, frame.jobs)
        if tick % self.config.series_every == 0:
            self._add_series(tick, t_ns, ids, frame)
        self._pending += 1
        if self._pending >= self.config.flush_ticks:
            self.flush()

    def flush(self) -> None:
        """Send every buffered row now."""
        rec = self._rec
        self._footprint.send(rec, rr.Ellipses2D)
        self._heading.send(rec, rr.Arrows2D)
        for paths in self._paths.values():
            paths.send_strips(rec)
        self._trajectories.send_strips(rec)
        self._battery.send(rec)
        self._candidates.send_strips(rec)
        self._people.send(rec, rr.Points2D)
        self._pallets.send(rec, rr.Boxes2D)
        self._jobs.send(rec, rr.Arrows2D)
        self._kpis.send(rec)
        for buffer in self._events.values():
            buffer.send(rec, rr.TextLog)
        self._pending = 0

    # ---------------------------------------------------------------- helpers
    def _check_open(self) -> None:
        if self._closed:
            raise TelemetryError("FleetRecorder is closed: no more frames can be logged")

    def _add_event(self, tick: int, event: FleetEvent) -> None:
        level = EVENT_LEVELS.get(event.level)
        if level is None:
            raise TelemetryError(
                f"event {event.kind!r} at t={event.t} s: level {event.level!r} is not one of "
                f"{', '.join(EVENT_LEVELS)}")
        if not math.isfinite(event.t):
            raise TelemetryError(f"event {event.kind!r}: time {event.t} s is not finite")
        entity = f"{EVENTS}/{check_path_part('event kind', event.kind)}"
        buffer = self._events.get(entity)
        if buffer is None:
            buffer = self._events[entity] = RowBuffer(entity)
        buffer.add(tick, nanos(event.t), 1, text=[event.text], level=[level])

    def _add_series(self, tick: int, t_ns: int, ids: tuple[str, ...],
                    frame: TelemetryFrame) -> None:
        """KPIs and battery per AGV: one scalar row each."""
        if frame.agvs:
            battery = np.fromiter((a.battery for a in frame.agvs), dtype=np.float64,
                                  count=len(ids))
            if not np.isfinite(battery).all():
                bad = ids[int(np.flatnonzero(~np.isfinite(battery))[0])]
                raise TelemetryError(f"AGV {bad!r} at tick {tick}: battery not finite")
            self._battery.add(tick, t_ns, ids, battery)
        if frame.kpis:
            names = tuple(frame.kpis)
            if names != self._last_kpis:
                for name in names:
                    check_path_part("KPI", name)
                self._last_kpis = names
            values = np.fromiter(frame.kpis.values(), dtype=np.float64, count=len(names))
            self._kpis.add(tick, t_ns, names, values)

    def _add_agvs(self, tick: int, t_ns: int, ids: tuple[str, ...],
                  agvs: tuple[AgvView, ...]) -> None:
        n = len(agvs)
        state = np.array([(a.x, a.y, a.theta, a.radius, a.battery) for a in agvs],
                         dtype=np.float64).reshape(n, 5)
        if not np.isfinite(state).all():
            bad = ids[int(np.flatnonzero(~np.isfinite(state).all(axis=1))[0])]
            raise TelemetryError(f"AGV {bad!r} at tick {tick}: pose, radius or battery not finite")
        statuses = tuple(a.status for a in agvs)
        if statuses != self._last_statuses:
            self._colors = status_colors(list(statuses), list(ids))
            self._last_statuses = statuses
        colors = self._colors
        centers = state[:, :2].astype(np.float32)
        radius = state[:, 3:4].astype(np.float32)
        heading = np.column_stack([np.cos(state[:, 2]), np.sin(state[:, 2])]).astype(np.float32)
        self._footprint.add(tick, t_ns, n, centers=centers, half_sizes=np.hstack([radius, radius]),
                            colors=colors)
        # The ids ride on the heading arrows: rerun 0.41 draws Ellipses2D labels off their
        # ellipses under the world's y-flip, arrow labels stay beside their arrows.
        self._heading.add(tick, t_ns, n, origins=centers,
                          vectors=heading * (radius * _HEADING_LENGTH), colors=colors,
                          labels=list(ids))
        if tick % self.config.path_every == 0:
            self._add_paths(tick, t_ns, agvs)
        with_traj = [i for i, a in enumerate(agvs) if a.trajectory is not None]
        # An empty row clears the view; a second one in a row would say nothing new.
        if with_traj or self._trajectories_shown:
            self._trajectories.add_strips(
                tick, t_ns, [_strip(agvs[i], "trajectory", agvs[i].trajectory)
                             for i in with_traj], colors=colors[with_traj])
            self._trajectories_shown = bool(with_traj)
        if self.config.candidates:
            strips = [c for a in agvs if a.candidates is not None
                      for c in _candidates(a, a.candidates)]
            self._candidates.add_strips(tick, t_ns, strips)

    def _check_ids(self, tick: int, ids: tuple[str, ...]) -> None:
        """AGV ids must be unique and usable in entity paths; checked when the fleet changes."""
        for agv_id in ids:
            check_path_part("AGV id", agv_id)
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise TelemetryError(f"frame tick {tick}: AGV id {dup!r} appears more than once")
        self._last_ids = ids

    def _add_paths(self, tick: int, t_ns: int, agvs: tuple[AgvView, ...]) -> None:
        """Log each AGV's remaining path on its own entity, only when it changed.

        A remaining path starts where its AGV is (``AgentController.remaining_path``), so
        its first point moves every tick; only the points ahead count as a change, and
        the first one once it is ``_PATH_SLACK_M`` off the one logged. A path that
        disappears (None, or its AGV gone) is logged as an empty row so the viewer
        stops drawing it.
        """
        last_paths = self._last_paths
        for agv in agvs:
            last = last_paths.get(agv.id)
            path = agv.path
            if path is None:
                if last is not None:
                    self._path_buffer(agv.id).add_strips(tick, t_ns, [])
                    last_paths[agv.id] = None
                continue
            # A read-only array cannot have changed in place: identity is enough.
            if last is not None and path is last[0]:
                continue
            points = _strip(agv, "path", path)
            raw = points[1:].tobytes()   # cheaper than np.array_equal for short paths
            start = (float(points[0, 0]), float(points[0, 1])) if len(points) else (0.0, 0.0)
            if last is not None and raw == last[1] and math.hypot(
                    start[0] - last[2][0], start[1] - last[2][1]) <= _PATH_SLACK_M:
                continue
            self._path_buffer(agv.id).add_strips(tick, t_ns, [points])
            last_paths[agv.id] = (None if points.flags.writeable else points, raw, start)
        if len(last_paths) > len(agvs):
            present = {a.id for a in agvs}
            for agv_id in [i for i, p in last_paths.items() if p is not None and i not in present]:
                self._path_buffer(agv_id).add_strips(tick, t_ns, [])
                last_paths[agv_id] = None

    def _path_buffer(self, agv_id: str) -> StripBuffer:
        buffer = self._paths.get(agv_id)
        if buffer is None:
            entity = f"{AGV_PATH}/{check_path_part('AGV id', agv_id)}"
            buffer = self._paths[agv_id] = StripBuffer(entity)
            log_path_style(self._rec, entity, agv_id)
        return buffer

    def _add_people(self, tick: int, t_ns: int, frame: TelemetryFrame) -> None:
        people = frame.people
        xyr = np.array([(p.x, p.y, p.radius) for p in people], dtype=np.float32).reshape(-1, 3)
        if not np.isfinite(xyr).all():
            raise TelemetryError(f"a person at tick {tick} has a non-finite position or radius")
        self._people.add(tick, t_ns, len(people), positions=xyr[:, :2], radii=xyr[:, 2],
                         labels=[p.id for p in people])

    def _add_pallets(self, tick: int, t_ns: int, pallets: tuple[PalletView, ...]) -> None:
        self._last_pallets = pallets
        box = np.array([(p.x0, p.y0, p.x1, p.y1) for p in pallets],
                       dtype=np.float32).reshape(-1, 4)
        sizes = box[:, 2:] - box[:, :2]
        if not (np.isfinite(box).all() and (sizes >= 0).all()):
            bad = next(p.id for p, s in zip(pallets, sizes, strict=True)
                       if not (np.isfinite(s).all() and (s >= 0).all()))
            raise TelemetryError(f"pallet {bad!r} at tick {tick}: needs finite x0 <= x1, y0 <= y1")
        self._pallets.add(tick, t_ns, len(pallets), centers=box[:, :2] + sizes / 2,
                          half_sizes=sizes / 2, labels=[p.id for p in pallets])

    def _add_jobs(self, tick: int, t_ns: int, jobs: tuple[JobLine, ...]) -> None:
        self._last_jobs = jobs
        ends = np.array([(*j.pickup, *j.dropoff) for j in jobs], dtype=np.float32).reshape(-1, 4)
        if not np.isfinite(ends).all():
            raise TelemetryError(f"a job line at tick {tick} has non-finite pickup or drop-off")
        colors = np.array([_JOB_OPEN_RGBA if j.agv_id is None else _JOB_ASSIGNED_RGBA
                           for j in jobs], dtype=np.uint8).reshape(-1, 4)
        self._jobs.add(tick, t_ns, len(jobs), origins=ends[:, :2],
                       vectors=ends[:, 2:] - ends[:, :2], colors=colors,
                       labels=[j.job_id for j in jobs])


def _strip(agv: AgvView, what: str, points: npt.NDArray[np.float64] | None
           ) -> npt.NDArray[np.float64]:
    """``points`` as a (K, 2) array, or a TelemetryError naming the AGV."""
    arr = points if type(points) is np.ndarray else np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise TelemetryError(f"AGV {agv.id!r}: {what} must be a (K, 2) array, got {arr.shape}")
    return arr


def _candidates(agv: AgvView, cands: npt.NDArray[np.float64]) -> list[npt.NDArray[np.float64]]:
    arr = np.asarray(cands, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] != 2:
        raise TelemetryError(f"AGV {agv.id!r}: candidates must be a (C, K, 2) array, "
                             f"got {arr.shape}")
    return list(arr)
