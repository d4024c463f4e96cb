"""The API process's side of zenoh: queries to the dispatcher, bounded, and the events.

:class:`DispatcherLink` asks the dispatcher what the command line asks it (the job API,
the AGV API, the report), at most ``max_in_flight`` queries at a time: a request that
finds them all taken waits ``queue_wait_s`` at most, then is refused as :class:`BusyError`
(HTTP 503), so that a flood of HTTP requests never becomes a flood of queries on the
dispatcher's worker.

:class:`EventHub` makes the event stream: job transitions as the dispatcher publishes them
(``fleet/{site}/jobs/{jobId}``), the AGVs' states as one AGV-list query every
``agv_period_s`` (however many clients listen, so the rate at the dispatcher is bounded)
of which only the AGVs that changed (more than the time of their last state) are sent,
and alerts it derives from them (an AGV lost, stuck, with a new error; a job to RECOVERY
or FAILED). Each event is serialised once, into the bytes every client is sent. Each
client has a queue of at most ``client_queue`` events; a client that falls behind loses
its oldest events (and is told how many), never slows the others.

The hub also keeps each AGV's current order path, from the orders the dispatcher sends
(``uagv/v2/*/{serial}/order``, every manufacturer): the nodes of the base (released) and of
the horizon, as points (m); each order or order update replaces the AGV's path and is a
``path`` event (:meth:`EventHub.paths`). Only AGVs of the fleet's AGV list are kept, at
most ``max_path_points`` points each.

The hub also keeps the latest status of the jobs it heard of (:meth:`EventHub.job`): from
their transitions as published, and from the dispatcher's replies. ``GET /jobs/{id}`` is
answered from there while the entry is younger than ``job_fresh_s`` (the newest
publication renews it): a read lags the dispatcher's store by a publication's way over the
router, or by ``job_fresh_s`` at most should a publication be lost. At most ``max_jobs``
are kept (the least recently heard go first). None is answered while the dispatcher's
liveliness token (``fleet/{site}/dispatcher/alive``) is not live, and they are all
forgotten when it goes, or when the dispatcher does not answer the AGV-list query.

Wall seconds unless said otherwise.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import pydantic
import zenoh

from fleet.jobs import JobState
from fleet.protocol import (
    JobStatus,
    Order,
    Subtopic,
    agv_topic_pattern,
    dispatcher_alive_key,
    jobs_status_pattern,
)
from fleet.protocol.agvs_api import AgvListReply, AgvStatus
from fleet.protocol.topics import RESERVED_JOB_WORDS, agvs_list_key
from fleet.runtime.tokens import TokenTracker
from fleet.transport import JsonSubscriber, QueryError, query_json, subscribe_json

__all__ = ["BusyError", "DispatcherLink", "EventHub", "HubConfig", "UnavailableError"]

log = logging.getLogger("fleet.api")

R = TypeVar("R", bound=pydantic.BaseModel)


class BusyError(Exception):
    """Every query slot to the dispatcher is taken: try again shortly."""


class UnavailableError(Exception):
    """The dispatcher did not answer (not running, or unreachable)."""


class DispatcherLink:
    """Bounded queries to one site's dispatcher (see the module docstring)."""

    def __init__(self, session: zenoh.Session, *, max_in_flight: int = 8,
                 queue_wait_s: float = 0.5, timeout_s: float = 5.0) -> None:
        self.session = session
        self.timeout_s = timeout_s
        self.queue_wait_s = queue_wait_s
        self._slots = threading.BoundedSemaphore(max_in_flight)
        self.refused = 0

    def query(self, selector: str, model: type[R], request: pydantic.BaseModel | bytes | None
              = None) -> R:
        """One query; BusyError if no slot frees within ``queue_wait_s``, UnavailableError if the
        dispatcher does not answer within ``timeout_s``."""
        if not self._slots.acquire(timeout=self.queue_wait_s):
            self.refused += 1
            raise BusyError("the dispatcher link is busy")
        try:
            return query_json(self.session, selector, model, request=request,
                              timeout_s=self.timeout_s, service="the dispatcher")
        except QueryError as exc:
            raise UnavailableError(str(exc)) from None
        finally:
            self._slots.release()


@dataclass(frozen=True)
class HubConfig:
    """agv_period_s: between two AGV-list queries. client_queue: events held per client.
    max_clients: event-stream clients at once. job_fresh_s: how long a job's status heard
    is answered without asking the dispatcher. max_jobs: job statuses kept."""

    agv_period_s: float = 0.5
    client_queue: int = 256
    max_clients: int = 64
    job_fresh_s: float = 10.0
    max_jobs: int = 10_000
    max_path_points: int = 2_000


@dataclass(frozen=True)
class Event:
    """One event of the stream: its sequence number, kind and JSON data, and the
    server-sent-event bytes of it (made once, sent to every client)."""

    seq: int
    kind: str          # "job", "agvs", "path", "alert", "dropped"
    data: str
    sse: bytes = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        text = f"id: {self.seq}\nevent: {self.kind}\ndata: {self.data}\n\n"
        object.__setattr__(self, "sse", text.encode())


class _Client:
    def __init__(self, size: int) -> None:
        self.queue: asyncio.Queue[Event] = asyncio.Queue(maxsize=size)
        self.dropped = 0


class EventHub:
    """The event stream's source (see the module docstring). ``job_view`` turns a job
    status into the stream's JSON object, ``agv_view`` an AGV status."""

    def __init__(self, session: zenoh.Session, link: DispatcherLink, *, site: str,
                 job_view: Callable[[JobStatus, float], dict[str, Any]],
                 agv_view: Callable[[AgvStatus], dict[str, Any]],
                 config: HubConfig | None = None) -> None:
        self.session = session
        self.link = link
        self.site = site
        self.config = config or HubConfig()
        self._job_view = job_view
        self._agv_view = agv_view
        self._loop: asyncio.AbstractEventLoop | None = None
        self._clients: set[_Client] = set()
        self._seq = itertools.count(1)
        self._lock = threading.Lock()
        self._agvs: dict[str, AgvStatus] = {}
        self._list_json: bytes | None = None
        self.t = 0.0                                  # site time of the last AGV list, s
        self.first_t = 0.0                            # and of the first one (the shift's start)
        self.polled = threading.Event()               # set once an AGV list came
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sub: JsonSubscriber[JobStatus] | None = None
        self._order_sub: JsonSubscriber[Order] | None = None
        self._alive_key = dispatcher_alive_key(site)
        self._dispatcher: TokenTracker | None = None
        self._paths: dict[str, dict[str, Any]] = {}   # serial -> its order path (JSON-ready)
        # job id -> (its latest status heard, monotonic s when heard), least recent first
        self._jobs: OrderedDict[str, tuple[JobStatus, float]] = OrderedDict()

    # ----------------------------------------------------------------- lifecycle
    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Subscribe to the job states and start polling the AGVs; events go to ``loop``."""
        self._loop = loop
        self._sub = subscribe_json(self.session, jobs_status_pattern(self.site), JobStatus,
                                   self._on_job, name="api")
        self._order_sub = subscribe_json(self.session, agv_topic_pattern(Subtopic.ORDER), Order,
                                         self._on_order, name="api")
        self._dispatcher = TokenTracker(self.session, self._alive_key,
                                        on_change=self._on_dispatcher).__enter__()
        self._thread = threading.Thread(target=self._poll, name="api-agvs", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop polling and unsubscribe."""
        self._stop.set()
        for sub in (self._sub, self._order_sub):
            if sub is not None:
                with contextlib.suppress(Exception):
                    sub.undeclare()
        if self._dispatcher is not None:
            with contextlib.suppress(Exception):
                self._dispatcher.__exit__(None, None, None)
        if self._thread is not None:
            self._thread.join(timeout=self.link.timeout_s + 1.0)

    # ------------------------------------------------------------------ the AGVs
    def agvs(self) -> tuple[float, list[AgvStatus]]:
        """The latest AGV list: site time (s) and every AGV, in site order."""
        with self._lock:
            return self.t, list(self._agvs.values())

    def agvs_json(self) -> bytes:
        """The latest AGV list as the JSON array the API answers with (made once per
        list, however many clients ask)."""
        with self._lock:
            cached = self._list_json
            agvs = list(self._agvs.values())
        if cached is None:
            cached = json.dumps([self._agv_view(a) for a in agvs]).encode()
            with self._lock:
                self._list_json = cached
        return cached

    def agv(self, serial: str) -> AgvStatus | None:
        """The latest status of one AGV (None: not in the fleet)."""
        with self._lock:
            return self._agvs.get(serial)

    def update_agv(self, status: AgvStatus) -> None:
        """A fresher status of one AGV (a command's reply)."""
        with self._lock:
            self._agvs[status.serial] = status
            self._list_json = None
        self._emit("agvs", json.dumps({"t": self.t, "agvs": [self._agv_view(status)]}))

    def refresh(self) -> None:
        """Ask for the AGV list now (BusyError / UnavailableError as the link raises them)."""
        reply = self.link.query(agvs_list_key(self.site), AgvListReply)
        if reply.error is not None:
            raise UnavailableError(reply.error.message)
        self._take(reply)

    def _poll(self) -> None:
        while not self._stop.is_set():
            try:
                self.refresh()
            except BusyError as exc:
                log.debug("api: no AGV list this period: %s", exc)
            except UnavailableError as exc:
                log.debug("api: no AGV list this period: %s", exc)
                with self._lock:
                    self._jobs.clear()        # what it published meanwhile may be lost
            self._stop.wait(self.config.agv_period_s)

    def _take(self, reply: AgvListReply) -> None:
        changed: list[AgvStatus] = []
        alerts: list[dict[str, Any]] = []
        with self._lock:
            if not self.polled.is_set():
                self.first_t = reply.t
            self.t = reply.t
            for agv in reply.agvs:
                before = self._agvs.get(agv.serial)
                if before is None or _seen(before) != _seen(agv):
                    changed.append(agv)
                    alerts += _agv_alerts(before, agv, reply.t)
                self._agvs[agv.serial] = agv
            self._list_json = None
        self.polled.set()
        if changed:
            self._emit("agvs", json.dumps({"t": reply.t,
                                           "agvs": [self._agv_view(a) for a in changed]}))
        for alert in alerts:
            self._emit("alert", json.dumps(alert))

    # ----------------------------------------------------------------- the paths
    def paths(self) -> list[dict[str, Any]]:
        """Each AGV's current order path (serial, order_id, order_update_id, base and
        horizon as [x, y] points in m; the horizon starts at the base's last node)."""
        with self._lock:
            return list(self._paths.values())

    def _on_order(self, key: str, order: Order) -> None:
        serial = order.serial_number
        limit = self.config.max_path_points
        base = [[n.node_position.x, n.node_position.y] for n in order.nodes
                if n.released and n.node_position is not None][:limit]
        horizon = base[-1:] + [[n.node_position.x, n.node_position.y] for n in order.nodes
                               if not n.released and n.node_position is not None]
        path = {"serial": serial, "order_id": order.order_id,
                "order_update_id": order.order_update_id, "base": base,
                "horizon": horizon[:limit] if len(horizon) > 1 else []}
        with self._lock:
            if serial not in self._agvs:
                return                       # not an AGV of this fleet (or none listed yet)
            kept = self._paths.get(serial)
            if (kept is not None and kept["order_id"] == order.order_id
                    and kept["order_update_id"] > order.order_update_id):
                return                       # an older update overtaken on the way
            self._paths[serial] = path
        self._emit("path", json.dumps(path))

    # ------------------------------------------------------------------ the jobs
    def job(self, job_id: str) -> JobStatus | None:
        """The latest status heard of a job, if heard within ``job_fresh_s`` (None: ask
        the dispatcher)."""
        tracker = self._dispatcher
        if tracker is None or not tracker.is_alive(self._alive_key):
            return None
        with self._lock:
            entry = self._jobs.get(job_id)
        if entry is None or time.monotonic() - entry[1] > self.config.job_fresh_s:
            return None
        return entry[0]

    def _on_dispatcher(self, key: str, alive: bool) -> None:
        if not alive:
            with self._lock:
                self._jobs.clear()        # what it said may be undone by its restart

    def remember_job(self, job: JobStatus) -> None:
        """A job's status as the dispatcher told it (a publication or a reply); an older
        version than the one kept is ignored."""
        now = time.monotonic()
        with self._lock:
            kept = self._jobs.get(job.id)
            if kept is not None and kept[0].version > job.version:
                return
            self._jobs[job.id] = (job, now)
            self._jobs.move_to_end(job.id)
            while len(self._jobs) > self.config.max_jobs:
                self._jobs.popitem(last=False)

    def _on_job(self, key: str, job: JobStatus) -> None:
        if key.rsplit("/", 1)[-1] in RESERVED_JOB_WORDS:
            return
        self.remember_job(job)
        view = self._job_view(job, self.t)
        self._emit("job", json.dumps(view))
        if job.state in (JobState.RECOVERY, JobState.FAILED):
            self._emit("alert", json.dumps({
                "kind": f"job_{job.state.value.lower()}", "level": "error",
                "job_id": job.id, "agv": job.assigned_agv,
                "text": f"{job.id} {job.state.value}: {job.failure_reason or ''}".strip()}))

    # --------------------------------------------------------------- the clients
    def subscribe(self) -> _Client | None:
        """A new client's queue (on the event loop), None if ``max_clients`` listen."""
        with self._lock:
            if len(self._clients) >= self.config.max_clients:
                return None
            client = _Client(self.config.client_queue)
            self._clients.add(client)
            return client

    def unsubscribe(self, client: _Client) -> None:
        with self._lock:
            self._clients.discard(client)

    @property
    def clients(self) -> int:
        """Event-stream clients connected now."""
        with self._lock:
            return len(self._clients)

    def snapshot(self) -> bytes:
        """What a new client starts with: every AGV as one ``agvs`` event, then each AGV's
        order path as a ``path`` event."""
        t, agvs = self.agvs()
        events = [Event(0, "agvs", json.dumps({"t": t, "agvs": [self._agv_view(a)
                                                                for a in agvs]}))]
        events += [Event(0, "path", json.dumps(path)) for path in self.paths()]
        return b"".join(e.sse for e in events)

    def _emit(self, kind: str, data: str) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        event = Event(next(self._seq), kind, data)
        with contextlib.suppress(RuntimeError):       # the loop closed meanwhile
            loop.call_soon_threadsafe(self._fan_out, event)

    def _fan_out(self, event: Event) -> None:
        with self._lock:
            clients = list(self._clients)
        for client in clients:
            queue = client.queue
            if queue.full():
                queue.get_nowait()                   # the oldest goes: never block the rest
                client.dropped += 1
            queue.put_nowait(event)


def _seen(agv: AgvStatus) -> AgvStatus:
    """What a change of an AGV is judged on: all but the time of its last state (an AGV
    standing still reports the same state over and over)."""
    return agv.model_copy(update={"last_state_at": None})


def _agv_alerts(before: AgvStatus | None, now: AgvStatus, t: float) -> list[dict[str, Any]]:
    """What changed for the worse between two statuses of one AGV."""
    alerts: list[dict[str, Any]] = []

    def alert(kind: str, level: str, text: str) -> None:
        alerts.append({"kind": kind, "level": level, "agv": now.serial, "t": t,
                       "job_id": now.job_id, "text": text})

    if now.connection == "lost" and (before is None or before.connection != "lost"):
        alert("agv_lost", "error", f"{now.serial} lost (no liveliness token)")
    if now.stuck and (before is None or not before.stuck):
        alert("agv_stuck", "warn", f"{now.serial} stuck (no progress)")
    new_errors = set(now.errors) - set(before.errors if before is not None else ())
    for error in sorted(new_errors):
        alert("agv_error", "warn", f"{now.serial}: {error}")
    return alerts
