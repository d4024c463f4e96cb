"""The zenoh bridge: a running fleet heard over zenoh, as a stream of telemetry frames.

:class:`FleetBridge` subscribes to what the fleet publishes and folds it into a
:class:`~fleet.viewer.live.FleetPicture`:

- ``uagv/v2/{manufacturer}/*/state``, ``.../visualization``, ``.../connection`` (VDA 5050)
  and the agents' liveliness tokens on ``.../connection``;
- ``fleet/{site}/agents/*/path``: the planned paths;
- ``fleet/{site}/jobs/*``: every job's state (and one ``jobs/list`` query at start for the
  jobs open before the viewer came);
- in simulation, ``fleet/{site}/sim/clock``, ``fleet/{site}/sim/world`` (people, pallets,
  contacts) and ``fleet/{site}/sim/kpis`` (the world's run is over).

:meth:`FleetBridge.frames` yields the :class:`~fleet.telemetry.frames.SiteView` once, then a
:class:`~fleet.telemetry.frames.TelemetryFrame` per tick of the site clock: with the world's
clock (``clock="sim"``) one per world tick, stamped with its tick and simulated time, built
when the next tick is announced (so the agents' visualizations of the tick are in); with the
wall clock (a real site) one every ``period_s``, stamped with the wall seconds since the
bridge started. ``auto`` takes the world's clock if it answers, or a dispatcher follows it,
within ``probe_s``.

The stream ends on ``stop``, after ``duration_s`` of site time, when the world publishes its
KPIs (its run is over), or when the world's clock goes back (a new run: a new recording).

Example::

    bridge = FleetBridge(session, load_site("printing-factory"), BridgeConfig(clock="sim"))
    with FleetRecorder(save="live.rrd", recording_id=rid) as rec:
        for item in bridge.frames(stop):
            rec.log_site(item) if isinstance(item, SiteView) else rec.log_frame(item)
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Literal, TypeVar

import zenoh

from fleet.protocol import (
    MAX_LIST_LIMIT,
    JobList,
    JobListReply,
    JobStatus,
    Subtopic,
    agv_topic_pattern,
    jobs_list_key,
    jobs_status_pattern,
    parse_agv_topic,
)
from fleet.protocol.errors import KeyExprError
from fleet.protocol.vda5050 import Connection, State, Visualization
from fleet.runtime.simwire import (
    AgentPath,
    SimClock,
    SimWorld,
    agent_path_pattern,
    clock_key,
    kpis_key,
    sim_dispatcher_key,
    world_key,
)
from fleet.runtime.tokens import TokenTracker
from fleet.site import Site
from fleet.telemetry.frames import SiteView, TelemetryFrame
from fleet.telemetry.site_view import site_view_of
from fleet.transport import QueryError, RemoteError, query_json, subscribe_json, undeclare
from fleet.viewer.errors import TelemetryError
from fleet.viewer.live import FleetPicture

__all__ = ["READY_MESSAGE", "BridgeConfig", "ClockChoice", "FleetBridge"]

log = logging.getLogger("fleet.viewer.bridge")

READY_MESSAGE = "ready: viewer"
"""The start of the line logged once the bridge listens and knows its clock."""

ClockChoice = Literal["auto", "sim", "wall"]
M = TypeVar("M")
# How long the start-up job list may take, s.
_LIST_S = 2.0
# How often a waiting loop looks at ``stop``, s.
_POLL_S = 0.1


@dataclass(frozen=True)
class BridgeConfig:
    """How the bridge listens (site seconds unless said otherwise).

    manufacturer: of the AGVs' VDA 5050 topics (None: any). clock: auto, sim or wall.
    period_s: wall clock only, the time between two frames. duration_s: end after this much
    site time from the first frame (None: no limit). probe_s: ``auto``'s wall-second wait for
    a sign of the world's clock. stop_at_end: end when the world publishes its KPIs.
    """

    manufacturer: str | None = None
    clock: ClockChoice = "auto"
    period_s: float = 0.1
    duration_s: float | None = None
    probe_s: float = 2.0
    stop_at_end: bool = True

    def __post_init__(self) -> None:
        if self.clock not in ("auto", "sim", "wall"):
            raise TelemetryError(f"BridgeConfig.clock {self.clock!r} is not auto, sim or wall")
        for name in ("period_s", "probe_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise TelemetryError(f"BridgeConfig.{name} must be a positive number of "
                                     f"seconds, got {value}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s)
                                                and self.duration_s > 0):
            raise TelemetryError(f"BridgeConfig.duration_s must be a positive number of "
                                 f"seconds, got {self.duration_s}")


class FleetBridge:
    """See the module docstring; one :meth:`frames` stream per bridge."""

    def __init__(self, session: zenoh.Session, site: Site, config: BridgeConfig | None = None
                 ) -> None:
        self.session = session
        self.site = site
        self.config = config or BridgeConfig()
        self.picture = FleetPicture(site)
        self.ended: str | None = None          # why the stream ended
        self._lock = threading.Lock()
        self._use_sim = self.config.clock == "sim"
        self._heard_clock = threading.Event()
        self._last_clock: SimClock | None = None
        self._queue: queue.Queue[TelemetryFrame] = queue.Queue()
        self._done = threading.Event()

    # ================================================================= the stream
    def frames(self, stop: threading.Event) -> Iterator[SiteView | TelemetryFrame]:
        """The site view, then a frame per site-clock tick until the stream ends."""
        with contextlib.ExitStack() as stack:
            self._subscribe(stack)
            self._seed_jobs()
            clock = self._choose_clock(stop)
            log.info("%s %s: %s clock%s", READY_MESSAGE, self.site.name, clock,
                     f", {self.config.duration_s:g} s" if self.config.duration_s else "")
            yield site_view_of(self.site)
            frames = self._sim_frames(stop) if clock == "sim" else self._wall_frames(stop)
            first_t: float | None = None
            for frame in frames:
                first_t = frame.t if first_t is None else first_t
                yield frame
                duration = self.config.duration_s
                if duration is not None and frame.t - first_t >= duration - 1e-9:
                    self._end(f"{duration:g} s of site time recorded")
                    break
            log.info("viewer: stream ended: %s", self.ended or "stopped")

    def _end(self, why: str) -> None:
        with self._lock:
            if self.ended is None:
                self.ended = why
        self._done.set()

    def _sim_frames(self, stop: threading.Event) -> Iterator[TelemetryFrame]:
        while True:
            try:
                yield self._queue.get(timeout=_POLL_S)
                continue
            except queue.Empty:
                pass
            if stop.is_set():
                self._end("stopped")
            if self._done.is_set() and self._queue.empty():
                return

    def _wall_frames(self, stop: threading.Event) -> Iterator[TelemetryFrame]:
        period = self.config.period_s
        start = time.monotonic()
        tick = 0
        while not (stop.is_set() or self._done.is_set()):
            wait = start + tick * period - time.monotonic()
            if wait > 0:
                stop.wait(wait)
                continue
            now = time.monotonic() - start
            # a late frame takes the tick of its time: ticks and times stay in step
            tick = max(tick, int(now / period))
            yield self.picture.frame(tick, tick * period)
            tick += 1
        if stop.is_set():
            self._end("stopped")

    # ============================================================ subscriptions
    def _subscribe(self, stack: contextlib.ExitStack) -> None:
        enter, session, site = stack.enter_context, self.session, self.site.name
        man = self.config.manufacturer
        name = "viewer"
        picture = self.picture
        enter(subscribe_json(session, agv_topic_pattern(Subtopic.STATE, man), State,
                             lambda k, m: self._by_serial(k, picture.on_state, m), name=name))
        enter(subscribe_json(session, agv_topic_pattern(Subtopic.VISUALIZATION, man),
                             Visualization,
                             lambda k, m: self._by_serial(k, picture.on_visualization, m),
                             name=name))
        enter(subscribe_json(session, agv_topic_pattern(Subtopic.CONNECTION, man), Connection,
                             lambda k, m: self._by_serial(k, picture.on_connection, m),
                             name=name))
        enter(subscribe_json(session, agent_path_pattern(site), AgentPath,
                             lambda k, m: picture.on_path(m), name=name))
        enter(subscribe_json(session, jobs_status_pattern(site), JobStatus,
                             lambda k, m: picture.on_job(m), name=name))
        enter(subscribe_json(session, world_key(site), SimWorld,
                             lambda k, m: picture.on_world(m), name=name))
        enter(subscribe_json(session, clock_key(site), SimClock, self._on_clock, name=name))
        kpis = session.declare_subscriber(kpis_key(site), self._on_kpis)
        stack.callback(undeclare, kpis)
        enter(TokenTracker(session, agv_topic_pattern(Subtopic.CONNECTION, man),
                           on_change=self._on_token))
        self._sim_dispatcher = enter(TokenTracker(session, sim_dispatcher_key(site)))

    @staticmethod
    def _by_serial(key: str, handler: Callable[[str, M], None], message: M) -> None:
        try:
            serial = parse_agv_topic(key).serial_number
        except KeyExprError as exc:
            log.warning("viewer: dropped a message on %s: %s", key, exc)
            return
        handler(serial, message)

    def _on_token(self, key: str, alive: bool) -> None:
        try:
            serial = parse_agv_topic(key).serial_number
        except KeyExprError:
            return
        if not alive and not self.session.info.routers_zid():
            # this node lost the router: every token goes at once, no agent is lost
            log.warning("viewer: no router; %s's token is gone with it", serial)
            return
        self.picture.on_token(serial, alive)

    def _seed_jobs(self) -> None:
        """The jobs already open, from the dispatcher's job list (if one answers)."""
        request = JobList(limit=MAX_LIST_LIMIT)
        try:
            reply = query_json(self.session, jobs_list_key(self.site.name), JobListReply,
                               request=request.to_json(), timeout_s=_LIST_S,
                               service="the dispatcher")
        except QueryError as exc:
            log.info("viewer: no job list (%s); jobs show as they change", exc)
            return
        self.picture.seed_jobs(list(reply.jobs))

    # ================================================================ the clock
    def _choose_clock(self, stop: threading.Event) -> Literal["sim", "wall"]:
        if self.config.clock != "auto":
            return self.config.clock
        if not self._world_is_there(stop):
            return "wall"
        with self._lock:
            self._use_sim = True
        return "sim"

    def _world_is_there(self, stop: threading.Event) -> bool:
        """Whether a simulated world's clock (or a dispatcher that follows one) shows up
        within ``probe_s``."""
        deadline = time.monotonic() + self.config.probe_s
        while time.monotonic() < deadline and not stop.is_set():
            if self._heard_clock.is_set() or self._sim_dispatcher.alive():
                return True
            try:
                query_json(self.session, clock_key(self.site.name), SimClock, timeout_s=0.5,
                           service="the world")
                return True
            except RemoteError:
                return True          # a world that has not started yet
            except QueryError:
                stop.wait(_POLL_S)
        return False

    def _on_clock(self, key: str, clock: SimClock) -> None:
        self._heard_clock.set()
        with self._lock:
            if not self._use_sim or self.ended is not None:
                return
            last = self._last_clock
            if last is not None and clock.tick < last.tick:
                self.ended = f"the world's clock went back from tick {last.tick} to " \
                             f"{clock.tick} (a new run)"
                self._flush_last()
                self._done.set()
                return
            if last is not None and clock.tick == last.tick:
                return
            # the previous tick is complete now: its visualizations came before this clock
            self._flush_last()
            self._last_clock = clock

    def _flush_last(self) -> None:
        last = self._last_clock
        if last is not None:
            self._queue.put(self.picture.frame(last.tick, last.t))
            self._last_clock = None

    def _on_kpis(self, sample: zenoh.Sample) -> None:
        if not self.config.stop_at_end:
            return
        with self._lock:
            if not self._use_sim or self.ended is not None:
                return
            self._flush_last()
            self.ended = "the world's run is over (it published its KPIs)"
        self._done.set()
