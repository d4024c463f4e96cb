"""The dispatcher as a zenoh service (``agvfleet dispatcher SITE``).

One :class:`DispatcherService` wraps one transport-free
:class:`~fleet.dispatch.dispatcher.Dispatcher`:

- it subscribes to every agent's VDA 5050 ``state`` (validated; a bad one is dropped with a
  log line, so is one whose headerId does not follow the last one of that AGV's connection,
  and one stamped far ahead of the site clock) and ``connection`` messages,
  and watches the agents' liveliness tokens on their ``connection`` topic: a token gone
  (while this node itself has its router) is an agent lost;
- it serves the job API on ``fleet/{site}/jobs/*`` (submit, cancel, list, and a job id for
  its status), the AGV API on ``fleet/{site}/agvs/*`` (list, a serial number for its
  status, and the operators' commands: :mod:`fleet.protocol.agvs_api`) and
  ``fleet/{site}/dispatcher/report``, publishes each job's state on
  ``fleet/{site}/jobs/{jobId}`` when it changes (after each call into the dispatcher: the
  steps of one state report, say PICKING then TO_DROPOFF, come as the last of them),
  sends the orders and instant actions of the outbox, and holds the token
  ``fleet/{site}/dispatcher/alive``;
- with traffic coordination on, it serves the agents' zone leases and takes their wait
  reports (:class:`fleet.dispatch.traffic_service.TrafficDesk`: ``fleet/{site}/traffic/*/lease`` and
  ``.../waits``), and breaks the deadlocks of the wait-for graph with ``goToRefuge``;
- its clock is the wall clock, or the world's (``fleet/{site}/sim/clock``). In a lockstep
  simulation it ticks only when the world's barrier says so (:meth:`_try_tick`); otherwise
  every ``tick_period_s`` of wall time, and at once after a submission, with a round then
  however recent the last one (``round_period_s`` bounds the rounds the states call for; a
  submission's own round runs at most every ``prompt_round_s``, else at the next tick).

zenoh calls back on its own threads; here every callback only parses and puts an item on
one queue, and one worker (the thread that calls :meth:`run`) owns the Dispatcher and its
SQLite store. Queries wait (bounded) for the worker's answer: their work goes ahead of the
states queued (a lane of its own, in arrival order), so that a submission is not served
behind a second of 1000 AGV states and its round follows it at once.

Example::

    with open_session(make_config(connect=[endpoint])) as session:
        service = DispatcherService(session, build_dispatcher(site, store), SiteClock("wall"),
                                    config=ServiceConfig(site=site.name))
        service.run(stop_event)
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from datetime import datetime
from typing import Any, TypeVar

import zenoh

from fleet.dispatch.assignment import Policy
from fleet.dispatch.dispatcher import Dispatcher, DispatcherConfig, Outgoing
from fleet.dispatch.store import JobStore
from fleet.dispatch.traffic_service import PendingLease, TrafficDesk
from fleet.errors import AgvCommandRejected, FleetError, JobRejected, UnknownJobError
from fleet.jobs import JobState
from fleet.protocol import (
    JobCancel,
    JobCancelReply,
    JobList,
    JobListReply,
    JobRecover,
    JobRecoverReply,
    JobStatus,
    JobStatusReply,
    JobSubmit,
    JobSubmitReply,
    ProtocolError,
    Subtopic,
    agv_topic,
    agv_topic_pattern,
    api_error,
    dispatcher_alive_key,
    job_key,
    jobs_status_pattern,
    parse_agv_topic,
)
from fleet.protocol.agvs_api import (
    AgvCommand,
    AgvCommandReply,
    AgvListReply,
    AgvStatusReply,
)
from fleet.protocol.jobs_api import unprintable
from fleet.protocol.topics import RESERVED_AGV_WORDS, agvs_pattern
from fleet.protocol.traffic import WaitReport
from fleet.protocol.vda5050 import Connection, ConnectionState, Factsheet, State
from fleet.protocol.wire import site_timestamp
from fleet.runtime.clock import SiteClock
from fleet.runtime.simwire import (
    Delivery,
    DispatcherReport,
    DispatcherReportRequest,
    SimClock,
    SimDispatched,
    SimStepped,
    clock_key,
    dispatched_key,
    report_key,
    sim_dispatcher_key,
    stepped_pattern,
)
from fleet.runtime.tokens import RouterLink, TokenTracker
from fleet.site import AgvConfig, Site
from fleet.transport import BadRequestError, serve_bytes, subscribe_json, undeclare

__all__ = ["READY_MESSAGE", "DispatcherService", "ServiceConfig", "SiteTakenError",
           "build_dispatcher"]

log = logging.getLogger("fleet.dispatch.service")

READY_MESSAGE = "ready: dispatcher"
"""The start of the line logged once the service serves (supervisors wait for it)."""

T = TypeVar("T")
JSON = zenoh.Encoding.APPLICATION_JSON


def build_dispatcher(site: Site, store: JobStore, *, agvs: Iterable[AgvConfig] | None = None,
                     policy: Policy = Policy.HUNGARIAN, round_period_s: float | None = None,
                     coordination: bool = True, start_time: float = 0.0,
                     timestamp: Callable[[float], datetime] = site_timestamp) -> Dispatcher:
    """The Dispatcher of a site as :class:`sim.runner.FleetRunner` builds it.

    ``coordination``: traffic coordination (zone leases, deadlock resolution); off, the
    purely reactive fleet (the agents then run without their traffic layer too).
    """
    config = DispatcherConfig(policy=policy, coordination=coordination)
    if round_period_s is not None:
        config = replace(config, round_period_s=round_period_s)
    fleet = tuple(agvs) if agvs is not None else site.agvs
    return Dispatcher(site, store, config=config, energy=site.energy, agvs=fleet,
                      timestamp=timestamp, start_time=start_time)


@dataclass(frozen=True)
class ServiceConfig:
    """How the service runs (wall seconds unless said otherwise).

    site: the site's name (the ``{site}`` of the keys). manufacturer: of the AGVs' topics.
    tick_period_s: wall time between two ticks when no lockstep world drives them.
    lockstep_wait_s: how long a lockstep tick waits for a live agent's step and state (an
        agent whose token is gone is not waited for; a live one may be compiling kernels).
    loss_grace_s: how long a token must stay gone before its agent counts as lost.
    reconnect_grace_s: and how long this node must have had its router by then (a router
        that restarts takes every token away for a moment).
    query_timeout_s: bound of a query's wait for the worker.
    prompt_round_s: least wall time between two rounds run for a submission at once.
    future_tolerance_s: how far (s of site time) a state's timestamp may be ahead of this
        node's site clock (clocks of different hosts, a world's tick on its way); a state
        stamped further ahead is dropped, not taken as the newest.
    site_taken_after_s: how long another dispatcher's token must stay live at start for this
        one to refuse the site (a dispatcher just killed keeps its token for a lease).
    """

    site: str
    manufacturer: str = "agvfleet"
    tick_period_s: float = 0.1
    lockstep_wait_s: float = 30.0
    loss_grace_s: float = 0.25
    reconnect_grace_s: float = 3.0
    query_timeout_s: float = 5.0
    prompt_round_s: float = 0.05
    future_tolerance_s: float = 300.0
    site_taken_after_s: float = 3.0
    name: str = "dispatcher"


@dataclass
class _Tick:
    """A lockstep tick the world announced and the dispatcher has not done yet."""

    clock: SimClock
    deadline: float  # monotonic s
    waited_for: set[str] = field(default_factory=set)


# headerIds are uint32 and wrap to 0 (VDA 5050 §6.4): "after" is within half the circle
_HEADER_MOD = 2 ** 32
# States in a row, each after the one before, all below the mark, that start the count anew
_RESTART_RUN = 3


@dataclass
class _Sequence:
    """The headerIds of one agent's states since it connected: a state is taken in when its
    headerId comes after the highest one taken (modulo the uint32 wrap), whatever its
    timestamp says (an AGV whose clock is stepped back is still in order). An agent that
    restarts counts from 0 again: its new connection starts a new sequence (the caller's
    business), and so do :data:`_RESTART_RUN` states in a row that each follow the last
    below the mark (a restart unseen, or a mark set by a stray message), so that no single
    message blinds the dispatcher to an AGV for good."""

    last: int
    run: list[int] = field(default_factory=list)

    def take(self, header_id: int) -> str:
        """'' to take the state in, 'restarted' to take it in as the start of a new count,
        'dropped' to drop it."""
        step = (header_id - self.last) % _HEADER_MOD
        if 0 < step < _HEADER_MOD // 2:
            self.last, self.run = header_id, []
            return ""
        if step == 0:
            return "dropped"                       # the same state again
        if self.run and 0 < (header_id - self.run[-1]) % _HEADER_MOD < _HEADER_MOD // 2:
            self.run.append(header_id)
        else:
            self.run = [header_id]
        if len(self.run) >= _RESTART_RUN:
            self.last, self.run = header_id, []
            return "restarted"
        return "dropped"


def _loggable(text: str) -> str:
    """``text`` with every character that would break or disguise a log line (a newline,
    NUL, a bidirectional override) written as its escape: what clients send is logged, never
    obeyed by the terminal."""
    if unprintable(text) is None:
        return text
    return "".join(c if unprintable(c) is None else c.encode("unicode_escape").decode()
                   for c in text)


# Bound of one look for another dispatcher's token, s.
_SITE_QUERY_S = 1.0


class SiteTakenError(FleetError):
    """Another dispatcher serves the site: its liveliness token is live on the router."""

    def __init__(self, site: str) -> None:
        self.site = site
        super().__init__(f"another dispatcher already serves site {site!r} (its token "
                         f"{dispatcher_alive_key(site)} is live): one dispatcher per site")


# How many states of one AGV are held for a lockstep tick (only the newest few can be named).
_HELD_STATES = 8
# Period of the worker's own chores (losses, deadlines), s.
_CHORES_S = 0.02


class DispatcherService:
    """See the module docstring."""

    def __init__(self, session: zenoh.Session, dispatcher: Dispatcher, clock: SiteClock, *,
                 config: ServiceConfig) -> None:
        self.session = session
        self.dispatcher = dispatcher
        self.clock = clock
        self.config = config
        self.name = config.name
        self._queue: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        # the work of queries waiting for their answer, done before the next queued item
        self._asked: queue.SimpleQueue[tuple[Callable[[], Any], Future[Any]]] = \
            queue.SimpleQueue()
        self._known = frozenset(dispatcher.agv_ids)
        self._link = RouterLink(session)
        self._tokens: TokenTracker | None = None
        self._gone: dict[str, float] = {}
        self._sequences: dict[str, _Sequence] = {}
        self._held: dict[str, dict[int, State]] = {}
        self._stepped: dict[int, dict[str, SimStepped]] = {}
        self._tick: _Tick | None = None
        self._next_tick = 0.0
        self._prompt_due = False                # a submission waits for its round
        self._last_prompt = -math.inf           # monotonic s of the last round run for one
        self._warned: set[str] = set()
        self.desk = TrafficDesk(dispatcher, site=config.site, name=config.name)
        self._routes: dict[str, Callable[[Outgoing], None]] = {}
        self.states_ingested = 0
        self.states_dropped = 0
        self.states_superseded = 0   # by another transport's batching (the MQTT link)
        # the dispatcher's ticks and the wall time spent in them (round time), us
        self.ticks = 0
        self.tick_us = 0

    # ================================================================= running
    def run(self, stop: threading.Event) -> None:
        """Serve until ``stop`` is set (the worker loop runs in the calling thread).

        Raises :class:`SiteTakenError` if another dispatcher serves the site already."""
        site, man = self.config.site, self.config.manufacturer
        self._check_alone()
        with contextlib.ExitStack() as stack:
            enter = stack.enter_context
            enter(subscribe_json(self.session, agv_topic_pattern(Subtopic.STATE), State,
                                 lambda k, m: self._put("state", m), name=self.name))
            enter(subscribe_json(self.session, agv_topic_pattern(Subtopic.CONNECTION),
                                 Connection, lambda k, m: self._put("connection", m),
                                 name=self.name))
            enter(subscribe_json(self.session, agv_topic_pattern(Subtopic.FACTSHEET),
                                 Factsheet, self._on_factsheet, name=self.name))
            if self.clock.kind == "sim":
                enter(subscribe_json(self.session, clock_key(site), SimClock,
                                     lambda k, m: self._put("clock", m), name=self.name))
                enter(subscribe_json(self.session, stepped_pattern(site), SimStepped,
                                     lambda k, m: self._put("stepped", m), name=self.name))
            self._tokens = enter(TokenTracker(
                self.session, agv_topic_pattern(Subtopic.CONNECTION),
                on_change=lambda key, alive: self._put("token", (key, alive))))
            enter(serve_bytes(self.session, jobs_status_pattern(site), self._jobs_query,
                              name=self.name))
            enter(serve_bytes(self.session, report_key(site), self._report_query,
                              name=self.name))
            enter(serve_bytes(self.session, agvs_pattern(site), self._agvs_query,
                              name=self.name))
            if self.dispatcher.config.coordination:
                enter(self.desk.serve_on(self.session, self._put))
            token = self.session.liveliness().declare_token(dispatcher_alive_key(site))
            stack.callback(undeclare, token)
            if self.clock.kind == "sim":
                # the world's barrier waits for this one: a wall-clock dispatcher has none
                sim_token = self.session.liveliness().declare_token(sim_dispatcher_key(site))
                stack.callback(undeclare, sim_token)
            open_jobs = len(self.dispatcher.store.open_jobs())
            log.info("%s for %s: %d AGVs of %s, %s clock, store %s, %d open job(s) recovered",
                     READY_MESSAGE, site, len(self._known), man, self.clock.kind,
                     self.dispatcher.store.path, open_jobs)
            self._loop(stop)
            log.info("stopping: %d states taken in, %d dropped", self.states_ingested,
                     self.states_dropped)

    def _check_alone(self) -> None:
        """Refuse to serve a site whose dispatcher token is live: two dispatchers would both
        answer the job API and both send orders. A token that goes within
        ``site_taken_after_s`` is that of a dispatcher just gone (killed, or stopped for
        this one), whose router has not dropped it yet."""
        key = dispatcher_alive_key(self.config.site)
        deadline = time.monotonic() + self.config.site_taken_after_s
        while True:
            replies = self.session.liveliness().get(key, timeout=_SITE_QUERY_S)
            if not any(reply.ok is not None for reply in replies):
                return
            if time.monotonic() >= deadline:
                raise SiteTakenError(self.config.site)
            time.sleep(_SITE_QUERY_S / 4)

    def _put(self, kind: str, item: object) -> None:
        self._queue.put((kind, item))

    def _loop(self, stop: threading.Event) -> None:
        handlers: dict[str, Callable[[Any], None]] = {
            "state": self._on_state, "connection": self._on_connection,
            "token": self._on_token, "clock": self._on_clock, "stepped": self._on_stepped,
            "call": self._on_call, "lease": self._on_lease, "waits": self._on_waits,
            "asked": lambda _: self._answer_asked(),
        }
        last_chores = 0.0
        while not stop.is_set():
            self._answer_asked()
            try:
                kind, item = self._queue.get(timeout=_CHORES_S)
            except queue.Empty:
                pass
            else:
                handlers[kind](item)
                self._publish_job_changes()
            now = time.monotonic()
            if now - last_chores >= _CHORES_S:
                last_chores = now
                self._chores(now)

    def _chores(self, now: float) -> None:
        self._confirm_losses(now)
        if self._tick is not None:
            self._try_tick()
        elif self._free_running() and now >= self._next_tick:
            self._next_tick = now + self.config.tick_period_s
            self._tick_now(round_now=self._prompt_due)
        self._publish_job_changes()

    def _free_running(self) -> bool:
        """Whether the dispatcher ticks on its own (no lockstep world drives it)."""
        return self.clock.kind == "wall" or self.clock.mode == "realtime"

    def _call(self, fn: Callable[[], T]) -> T:
        """Run ``fn`` on the worker, ahead of the queued states, and wait for its result
        (from a zenoh thread)."""
        future: Future[T] = Future()
        self._asked.put((fn, future))
        self._put("asked", None)              # wakes an idle worker; a busy one looks first
        return future.result(timeout=self.config.query_timeout_s)

    def _answer_asked(self) -> None:
        """Do the work of the queries waiting now, in arrival order (not those that come
        meanwhile: a flood of queries must leave the states and the rounds their turn)."""
        for _ in range(self._asked.qsize()):
            try:
                item = self._asked.get_nowait()
            except queue.Empty:
                return
            self._on_call(item)
            self._publish_job_changes()

    def _on_call(self, item: tuple[Callable[[], Any], Future[Any]]) -> None:
        fn, future = item
        try:
            future.set_result(fn())
        except Exception as exc:
            future.set_exception(exc)

    # ================================================================== states
    def _on_state(self, state: State) -> None:
        serial = state.serial_number
        if serial not in self._known:
            self.states_dropped += 1
            if serial not in self._warned:
                self._warned.add(serial)
                log.warning("%s: dropped states of %r, which is not an AGV of this fleet",
                            self.name, serial)
            return
        why = self._out_of_order(state)
        if why:
            self.states_dropped += 1
            log.warning("%s: dropped a state of %s %s", self.name, serial, why)
            return
        if self.clock.lockstep:
            held = self._held.setdefault(serial, {})
            held[state.header_id] = state
            while len(held) > _HELD_STATES:
                del held[next(iter(held))]
            self._try_tick()
            return
        self.states_ingested += 1
        self.dispatcher.on_state(state, at=self.clock.now())
        self._flush()

    def _out_of_order(self, state: State) -> str:
        """Why a state is not taken in ('' if it is): stamped far ahead of the site clock,
        or not after the last one of its agent's sequence (see :class:`_Sequence`)."""
        serial = state.serial_number
        now = self.clock.now()
        if (self.clock.kind == "wall" or self.clock.tick >= 0) and math.isfinite(now):
            ahead = (state.timestamp - site_timestamp(now)).total_seconds()
            if ahead > self.config.future_tolerance_s:
                return (f"from the future (headerId {state.header_id} stamped "
                        f"{state.timestamp:%Y-%m-%dT%H:%M:%S}Z, {ahead:.0f} s ahead of the "
                        "site clock)")
        sequence = self._sequences.get(serial)
        if sequence is None:
            self._sequences[serial] = _Sequence(state.header_id)
            return ""
        last = sequence.last
        verdict = sequence.take(state.header_id)
        if verdict == "restarted":
            log.info("%s: the states of %s count again from headerId %d (after %d)",
                     self.name, serial, state.header_id, last)
        elif verdict:
            return f"out of order (headerId {state.header_id} after {last})"
        return ""

    def _new_sequence(self, serial: str) -> None:
        """The agent connected anew: its headerIds may start again from 0."""
        self._sequences.pop(serial, None)

    def _on_factsheet(self, key: str, factsheet: Factsheet) -> None:
        log.debug("%s: factsheet of %s", self.name, factsheet.serial_number)

    # ========================================================= agents and tokens
    def _serial_of(self, key: str) -> str | None:
        try:
            return parse_agv_topic(key).serial_number
        except ProtocolError:
            return None

    def _agent_alive(self, serial: str) -> bool:
        tokens = self._tokens
        key = agv_topic(self.config.manufacturer, serial, Subtopic.CONNECTION)
        return tokens is not None and tokens.is_alive(key)

    def _agent_gone(self, serial: str) -> bool:
        tokens = self._tokens
        key = agv_topic(self.config.manufacturer, serial, Subtopic.CONNECTION)
        return tokens is not None and tokens.gone(key)

    def _on_token(self, item: tuple[str, bool]) -> None:
        key, alive = item
        serial = self._serial_of(key)
        if serial is None or serial not in self._known:
            return
        if alive:
            self._new_sequence(serial)
            if self._gone.pop(serial, None) is not None:
                log.info("%s: %s is back (liveliness token)", self.name, serial)
            else:
                log.info("%s: %s is connected", self.name, serial)
        else:
            self._gone.setdefault(serial, time.monotonic())
        self._try_tick()

    def _on_connection(self, message: Connection) -> None:
        serial = message.serial_number
        if serial not in self._known:
            return
        log.info("%s: %s reports %s", self.name, serial, message.connection_state.value)
        if message.connection_state is ConnectionState.ONLINE:
            self._new_sequence(serial)
        if message.connection_state is not ConnectionState.ONLINE:
            self._gone.setdefault(serial, time.monotonic())

    def _confirm_losses(self, now: float) -> None:
        """A token gone long enough, while this node has its router, is an agent lost."""
        connected = self._link.connected_for()   # polled always, to see every break
        if not self._gone:
            return
        for serial, since in list(self._gone.items()):
            if self._agent_alive(serial):
                del self._gone[serial]
                continue
            gone_for = now - since
            if gone_for >= self.config.loss_grace_s and connected >= min(
                    self.config.reconnect_grace_s, gone_for):
                del self._gone[serial]
                log.warning("%s: agent %s lost (no liveliness token for %.2f s)", self.name,
                            serial, gone_for)
                self.dispatcher.on_agent_lost(serial, at=self.clock.now())
                self.desk.forget(serial)
                self._flush()

    # ================================================================= traffic
    def _on_lease(self, pending: PendingLease) -> None:
        self.desk.on_lease(pending, lockstep=self.clock.lockstep, now=self.clock.now())
        self._try_tick()

    def _on_waits(self, report: WaitReport) -> None:
        self.desk.on_report(report, lockstep=self.clock.lockstep)
        self._try_tick()

    # ================================================================ lockstep
    def _on_clock(self, clock: SimClock) -> None:
        if not self.clock.update(clock):
            log.warning("%s: dropped a clock going backwards (tick %d, %.3f s)", self.name,
                        clock.tick, clock.t)
            return
        if clock.mode != "lockstep":
            return
        if self._tick is not None:
            if clock.tick <= self._tick.clock.tick:
                return                                   # the same tick again
            self._do_tick(self._tick, late=True)
        self._tick = _Tick(clock, time.monotonic() + self.config.lockstep_wait_s)
        self._try_tick()

    def _on_stepped(self, message: SimStepped) -> None:
        current = self.clock.tick
        if message.tick < current - 1:
            log.warning("%s: dropped a stepped message of %s for old tick %d", self.name,
                        message.serial, message.tick)
            return
        self._stepped.setdefault(message.tick, {})[message.serial] = message
        self._try_tick()

    def _try_tick(self) -> None:
        """Do the pending lockstep tick once every live agent of its roster has stepped and
        every state named is here, or once its wait is up."""
        pending = self._tick
        if pending is None:
            return
        clock = pending.clock
        in_time = time.monotonic() < pending.deadline
        # the tick's lease queries, in the fleet's order, once everyone has asked or stepped
        self.desk.serve_tick(clock, self._stepped.get(clock.tick, {}), self._agent_gone,
                             force=not in_time)
        if clock.step_agents and in_time:
            if not self.desk.reports_in(clock.tick, self._agent_gone):
                return
            stepped = self._stepped.get(clock.tick, {})
            for serial in clock.roster:
                if serial not in self._known:
                    continue
                got = stepped.get(serial)
                if got is None:
                    # the world's roster says it takes part: wait unless its token went away
                    if not self._agent_gone(serial):
                        return
                    continue
                if got.state_header_id is not None and \
                        got.state_header_id not in self._held.get(serial, {}):
                    return
        self._do_tick(pending, late=False)

    def _do_tick(self, pending: _Tick, *, late: bool) -> None:
        clock = pending.clock
        t = clock.t
        stepped = self._stepped.pop(clock.tick, {})
        # as in sim.runner: the traffic period (leases, then whom each waits for) comes
        # before the agents' states and the dispatcher's tick
        self.desk.finish_tick(clock, self._agent_gone)
        for serial in clock.roster:
            if serial not in self._known:
                continue
            got = stepped.get(serial)
            if got is None:
                if clock.step_agents:
                    log.warning("%s: tick %d went on without %s (no step heard within %.1f s)",
                                self.name, clock.tick, serial, self.config.lockstep_wait_s)
                continue
            if got.state_header_id is None:
                continue
            state = self._held.get(serial, {}).pop(got.state_header_id, None)
            if state is None:
                log.warning("%s: tick %d: the state %d of %s never came", self.name,
                            clock.tick, got.state_header_id, serial)
                continue
            self.states_ingested += 1
            self.dispatcher.on_state(state, at=t)
            self._publish_job_changes()
        if late:
            log.warning("%s: tick %d was overtaken by the next one", self.name, clock.tick)
        deliveries = self._send(self._timed_tick(t))
        self._publish_job_changes()
        message = SimDispatched(tick=clock.tick, t=t, deliveries=deliveries)
        self.session.put(dispatched_key(self.config.site), message.to_json(), encoding=JSON,
                         congestion_control=zenoh.CongestionControl.BLOCK)
        self.clock.finish_tick(clock)
        self._tick = None
        for old in [k for k in self._stepped if k <= clock.tick]:
            del self._stepped[old]

    # ============================================================ free running
    def _tick_now(self, *, round_now: bool = False) -> None:
        self._send(self._timed_tick(self.clock.now(), round_now=round_now))
        self._publish_job_changes()

    def _prompt_round(self) -> None:
        """A job was submitted: its round now, or at the next tick if one ran for a
        submission within ``prompt_round_s`` (a burst of submissions shares its rounds)."""
        now = time.monotonic()
        if now - self._last_prompt < self.config.prompt_round_s:
            self._prompt_due = True
            return
        self._last_prompt = now
        self._tick_now(round_now=True)

    def _timed_tick(self, t: float, *, round_now: bool = False) -> list[Outgoing]:
        """The dispatcher's tick at site time ``t``, its wall time counted."""
        if round_now:
            self._prompt_due = False
        start = time.perf_counter_ns()
        outgoing = self.dispatcher.tick(t, round_now=round_now)
        self.ticks += 1
        self.tick_us += (time.perf_counter_ns() - start) // 1000
        return outgoing

    def _flush(self) -> None:
        """After each call into the dispatcher: publish the jobs it changed, and send what it
        queued (at once, unless in lockstep, where the next tick sends it and names it)."""
        self._publish_job_changes()
        if not self.clock.lockstep:
            self._send(self.dispatcher.take_outgoing())

    def _send(self, outgoing: list[Outgoing]) -> dict[str, tuple[Delivery, ...]]:
        sent: dict[str, list[Delivery]] = {}
        man = self.config.manufacturer
        for out in outgoing:
            route = self._routes.get(out.serial)
            if route is not None:
                route(out)
                continue
            key = agv_topic(man, out.serial, out.subtopic)
            self.session.put(key, out.message.to_json(), encoding=JSON,
                             congestion_control=zenoh.CongestionControl.BLOCK)
            sent.setdefault(out.serial, []).append(
                Delivery(subtopic="order" if out.subtopic is Subtopic.ORDER else "instantActions",
                         header_id=out.message.header_id))
            log.debug("%s: sent %s %d to %s", self.name, out.subtopic.value,
                      out.message.header_id, out.serial)
        return {serial: tuple(items) for serial, items in sent.items()}

    def _publish_job_changes(self) -> None:
        events = self.dispatcher.take_events()
        changed = dict.fromkeys(e.job_id for e in events if e.job_id)
        for job_id in changed:
            assert job_id is not None
            try:
                job = self.dispatcher.store.get(job_id)
            except UnknownJobError:
                continue
            self.session.put(job_key(self.config.site, job.id),
                             JobStatus.from_job(job).to_json(), encoding=JSON,
                             congestion_control=zenoh.CongestionControl.BLOCK)

    # ===================================================== other transports
    # Another transport (the MQTT link of vendor AGVs, fleet.dispatch.vendor.service) feeds
    # the same worker: its callbacks post work, which then runs where the Dispatcher lives.
    def route(self, serial: str, send: Callable[[Outgoing], None]) -> None:
        """Send the messages for ``serial`` through ``send`` (called on the worker) instead
        of zenoh."""
        self._routes[serial] = send

    def post(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the worker, without waiting for it (from any thread)."""
        self._put("call", (fn, Future()))

    def ingest_state(self, state: State) -> None:
        """Take in a state heard on another transport (on the worker), as one from zenoh."""
        self._on_state(state)

    def answer_state(self, state: State) -> None:
        """Follow a state made in an AGV's name (on the worker: a rejection decided by the
        transport), bypassing the headerId sequence of the AGV's own states."""
        self.dispatcher.on_state(state, at=self.clock.now())
        self._flush()

    def reconnected(self, serial: str) -> None:
        """An AGV of another transport connected anew: its headerIds may start from 0."""
        self._new_sequence(serial)

    def lose(self, serial: str, why: str) -> None:
        """An AGV of another transport is lost (on the worker), as an agent whose token is
        gone."""
        log.warning("%s: agent %s lost (%s)", self.name, serial, why)
        self._new_sequence(serial)
        self.dispatcher.on_agent_lost(serial, at=self.clock.now())
        self.desk.forget(serial)
        self._flush()

    # ================================================================== the API
    def _jobs_query(self, key: str, payload: bytes, parameters: Mapping[str, str]) -> bytes:
        what = key.rsplit("/", 1)[-1]
        if what == "submit":
            return self._submit(payload).to_json()
        if what == "cancel":
            return self._cancel(payload).to_json()
        if what == "list":
            return self._list(payload).to_json()
        if what == "recover":
            return self._recover(payload).to_json()
        return self._status(what).to_json()

    def _submit(self, payload: bytes) -> JobSubmitReply:
        try:
            request = JobSubmit.from_json(payload)
        except ProtocolError as exc:
            log.warning("%s: refused a submission: %s", self.name, _loggable(str(exc)))
            return JobSubmitReply(error=api_error(exc))

        def work() -> JobSubmitReply:
            at = self.clock.submit_time()
            try:
                submission = self.dispatcher.submit(request, at=at)
            except JobRejected as exc:
                log.info("%s: rejected a job %r -> %r: %s", self.name, request.pickup,
                         request.dropoff, _loggable(exc.reason))
                return JobSubmitReply(error=api_error(exc))
            if submission.duplicate:
                log.info("%s: %s submitted again (client id %r)", self.name,
                         submission.job.id, request.client_id)
            self._publish_job_changes()
            if self._free_running():
                self._prompt_round()             # assign at once
            return JobSubmitReply(job_id=submission.job.id, duplicate=submission.duplicate)

        return self._call(work)

    def _cancel(self, payload: bytes) -> JobCancelReply:
        try:
            request = JobCancel.from_json(payload)
        except ProtocolError as exc:
            log.warning("%s: refused a cancellation: %s", self.name, _loggable(str(exc)))
            return JobCancelReply(job_id="?", error=api_error(exc))

        def work() -> JobCancelReply:
            try:
                job = self.dispatcher.cancel(request.job_id, at=self.clock.now())
            except (JobRejected, UnknownJobError) as exc:
                log.info("%s: did not cancel %r: %s", self.name, request.job_id,
                         _loggable(str(exc)))
                return JobCancelReply(job_id=request.job_id, error=api_error(exc))
            self._flush()
            return JobCancelReply(job_id=job.id, job=JobStatus.from_job(job))

        return self._call(work)

    def _recover(self, payload: bytes) -> JobRecoverReply:
        try:
            request = JobRecover.from_json(payload)
        except ProtocolError as exc:
            log.warning("%s: refused a recovery decision: %s", self.name, _loggable(str(exc)))
            return JobRecoverReply(job_id="?", error=api_error(exc))

        def work() -> JobRecoverReply:
            try:
                job = self.dispatcher.resolve_recovery(
                    request.job_id, request.outcome, actor=request.by, note=request.note or "",
                    at=self.clock.now())
            except (JobRejected, UnknownJobError) as exc:
                log.info("%s: took no recovery decision on %r: %s", self.name, request.job_id,
                         _loggable(str(exc)))
                return JobRecoverReply(job_id=request.job_id, error=api_error(exc))
            log.warning("%s: %s %s by %s", self.name, job.id, request.outcome,
                        _loggable(request.by))
            self._flush()
            if self._free_running():
                self._tick_now()                 # its AGV may take a job at once
            return JobRecoverReply(job_id=job.id, job=JobStatus.from_job(job))

        return self._call(work)

    def _list(self, payload: bytes) -> JobListReply:
        try:
            request = JobList.from_json(payload)
        except ProtocolError as exc:
            log.warning("%s: refused a job list: %s", self.name, _loggable(str(exc)))
            return JobListReply(error=api_error(exc))

        def work() -> JobListReply:
            states = None if request.states is None else [JobState(s) for s in request.states]
            jobs = self.dispatcher.store.jobs(states)
            if request.agv is not None:
                jobs = [j for j in jobs if j.assigned_agv == request.agv]
            if request.station is not None:
                jobs = [j for j in jobs if request.station in (j.pickup, j.dropoff)]
            if request.since is not None:
                since = request.since
                jobs = [j for j in jobs if j.created_at >= since]
            return JobListReply(jobs=tuple(JobStatus.from_job(j) for j in jobs[:request.limit]),
                                total=len(jobs))

        return self._call(work)

    def _status(self, job_id: str) -> JobStatusReply:
        def work() -> JobStatusReply:
            try:
                job = self.dispatcher.store.get(job_id)
            except UnknownJobError as exc:
                return JobStatusReply(error=api_error(exc))
            return JobStatusReply(job=JobStatus.from_job(job))

        if "*" in job_id or not job_id:
            return JobStatusReply(error=api_error(UnknownJobError(job_id or "(empty)")))
        return self._call(work)

    # ============================================================ the AGV API
    def _agvs_query(self, key: str, payload: bytes, parameters: Mapping[str, str]) -> bytes:
        what = key.rsplit("/", 1)[-1]
        if what == "list":
            def listing() -> AgvListReply:
                t = self.clock.now()
                return AgvListReply(t=t if math.isfinite(t) else 0.0,
                                    agvs=self.dispatcher.agv_statuses())
            return self._call(listing).to_json()
        if what == "command":
            return self._command(payload).to_json()

        def one() -> AgvStatusReply:
            try:
                return AgvStatusReply(agv=self.dispatcher.agv_status(what))
            except AgvCommandRejected as exc:
                return AgvStatusReply(error=api_error(exc))

        if "*" in what or what in RESERVED_AGV_WORDS:
            return AgvStatusReply(error=api_error(AgvCommandRejected(
                "unknown_agv", f"no AGV {what!r} in this fleet"))).to_json()
        return self._call(one).to_json()

    def _command(self, payload: bytes) -> AgvCommandReply:
        try:
            request = AgvCommand.from_json(payload)
        except ProtocolError as exc:
            log.warning("%s: refused an AGV command: %s", self.name, _loggable(str(exc)))
            return AgvCommandReply(error=api_error(exc))

        def work() -> AgvCommandReply:
            try:
                status = self.dispatcher.command(request.agv, request.command, by=request.by,
                                                 at=self.clock.now(), reason=request.reason)
            except AgvCommandRejected as exc:
                log.info("%s: did not %s %r for %s: %s", self.name, request.command.value,
                         request.agv, _loggable(request.by), _loggable(exc.reason))
                return AgvCommandReply(error=api_error(exc))
            log.info("%s: %s %s by %s", self.name, request.agv, request.command.value,
                     _loggable(request.by))
            self._flush()
            return AgvCommandReply(agv=status)

        return self._call(work)

    def _counters(self) -> dict[str, int]:
        """The dispatcher's counters, with its traffic desk's figures and its ticks (how
        many, and the wall time spent in them, us)."""
        return {**self.dispatcher.counters, **self.desk.counters(), "ticks": self.ticks,
                "tick_us": self.tick_us}

    def _report_query(self, key: str, payload: bytes, parameters: Mapping[str, str]) -> bytes:
        try:
            request = (DispatcherReportRequest.from_json(payload) if payload.strip()
                       else DispatcherReportRequest())
        except ProtocolError as exc:
            log.warning("%s: refused a report request: %s", self.name, _loggable(str(exc)))
            raise BadRequestError(str(exc)) from exc

        def work() -> DispatcherReport:
            jobs = self.dispatcher.store.jobs()
            page = jobs[request.offset:request.offset + request.limit]
            t = self.clock.now()
            return DispatcherReport(
                t=t if math.isfinite(t) else 0.0, counters=self._counters(),
                states_ingested=self.states_ingested, states_dropped=self.states_dropped,
                states_superseded=self.states_superseded,
                jobs=tuple(JobStatus.from_job(j) for j in page), offset=request.offset,
                total=len(jobs))

        return self._call(work).to_json()
