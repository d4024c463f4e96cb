"""The dispatcher's traffic desk on zenoh: zone-lease queries and the agents' wait reports.

Part of :class:`fleet.dispatch.service.DispatcherService`: zenoh threads only parse and queue (a bad
query is answered with an error at once, a bad report dropped with a log line), and the
service's one worker thread calls the rest, which owns :class:`fleet.dispatch.traffic.FleetTraffic`:

- a lease query (``fleet/{site}/traffic/{serial}/lease``, :class:`LeaseQuery`) is served
  with :meth:`fleet.dispatch.traffic.FleetTraffic.serve` at the AGV's priority (the dispatcher's:
  that of the job it drives) and answered with :class:`LeaseReply`. A free-running fleet's
  queries are served as they come. In lockstep, a tick's queries are held until each AGV of
  the tick's roster has asked or stepped without asking (its period did not fall on this
  tick), then served in the fleet's order: the order of :mod:`sim.runner`;
- a wait report (``fleet/{site}/traffic/{serial}/waits``, :class:`WaitReport`) goes to
  :meth:`fleet.dispatch.traffic.FleetTraffic.report`; in lockstep the tick's reports are applied in
  the fleet's order before the tick's states and the dispatcher's tick (which looks for
  deadlocks), and the tick waits for the report of every AGV served in it. A report for a
  tick already done (the AGV gave way to a ``goToRefuge`` after its report) only updates
  its count of yields.

Example (inside the service)::

    desk = TrafficDesk(dispatcher, site="plant", name="dispatcher")
    stack.enter_context(desk.serve_on(session, put))     # put(kind, item) queues for the worker
    desk.on_lease(item, lockstep=True, now=t)            # on the worker
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar, cast

import zenoh

from fleet.dispatch.dispatcher import Dispatcher
from fleet.dispatch.traffic import rank_key
from fleet.protocol import ApiError, ApiErrorCode, ProtocolError
from fleet.protocol.traffic import (
    LeaseQuery,
    LeaseReply,
    WaitReport,
    misaddressed,
    serial_of_traffic_key,
    traffic_lease_key,
    traffic_lease_pattern,
    traffic_waits_pattern,
)
from fleet.runtime.simwire import SimClock, SimStepped
from fleet.transport import ErrorReply, encode, subscribe_json, undeclare

__all__ = ["PendingLease", "TrafficDesk"]

log = logging.getLogger("fleet.dispatch.traffic_service")

JSON = zenoh.Encoding.APPLICATION_JSON
_T = TypeVar("_T")
# Ticks of held queries and reports kept behind the newest (older ones are stale).
_KEEP_TICKS = 16


@dataclass(frozen=True)
class PendingLease:
    """A valid lease query waiting for the worker, and the zenoh query to answer."""

    request: LeaseQuery
    query: zenoh.Query


def _finalize(query: zenoh.Query) -> None:
    """Tell the querier that no more replies come (zenoh's ``drop`` is untyped)."""
    cast(Any, query).drop()


def _refusal(serial: str, tick: int, code: ApiErrorCode, message: str) -> LeaseReply:
    return LeaseReply(serial=serial, tick=tick, error=ApiError(code=code, message=message))


class TrafficDesk:
    """See the module docstring."""

    def __init__(self, dispatcher: Dispatcher, *, site: str, name: str) -> None:
        self.dispatcher = dispatcher
        self.traffic = dispatcher.traffic
        self.site = site
        self.name = name
        self._order = {serial: k for k, serial in enumerate(dispatcher.agv_ids)}
        self._held: dict[int, dict[str, PendingLease]] = {}
        self._served: dict[int, set[str]] = {}
        self._reports: dict[int, dict[str, WaitReport]] = {}
        self._batch_done = -1
        self._done = -1
        self.yields: dict[str, int] = {}
        self.refused = 0

    # ============================================================ zenoh side
    @contextlib.contextmanager
    def serve_on(self, session: zenoh.Session,
                 put: Callable[[str, object], None]) -> Iterator[None]:
        """Declare the lease queryable and the reports' subscriber; ``put(kind, item)`` hands
        ``("lease", PendingLease)`` and ``("waits", WaitReport)`` to the worker."""
        def on_query(query: zenoh.Query) -> None:
            pending = self._parse(query)
            if pending is not None:
                put("lease", pending)

        def on_report(key: str, report: WaitReport) -> None:
            wrong = misaddressed(key, report.serial)
            if wrong is not None:
                log.warning("%s: dropped a wait report of %s: %s", self.name, report.serial,
                            wrong)
                return
            put("waits", report)

        queryable = session.declare_queryable(traffic_lease_pattern(self.site), on_query)
        try:
            with subscribe_json(session, traffic_waits_pattern(self.site), WaitReport,
                                on_report, name=self.name):
                yield
        finally:
            undeclare(queryable)

    def _parse(self, query: zenoh.Query) -> PendingLease | None:
        """A valid query for the worker, or None (answered here with what was wrong)."""
        key = str(query.key_expr)
        try:
            serial = serial_of_traffic_key(key)
        except ProtocolError as exc:
            self._refuse_raw(query, f"{key}: {exc}")
            return None
        if serial is None:      # fleet/{site}/traffic/** and the like: no one AGV's key
            self._refuse_raw(query, f"{key} is not the lease key of one AGV "
                                    f"({traffic_lease_key(self.site, 'SERIAL')})")
            return None
        try:
            payload = b"" if query.payload is None else query.payload.to_bytes()
            request = LeaseQuery.from_json(payload)
        except ProtocolError as exc:
            self._answer(query, _refusal(serial, 0, ApiErrorCode.INVALID_MESSAGE, str(exc)),
                         f"refused a lease query on {key}: {str(exc)[:200]}")
            return None
        if request.serial != serial:
            self._answer(query, _refusal(serial, request.tick, ApiErrorCode.INVALID_MESSAGE,
                                         f"the query names {request.serial}, its key {serial}"),
                         f"refused a lease query of {request.serial} on {key}")
            return None
        return PendingLease(request, query)

    def _refuse_raw(self, query: zenoh.Query, reason: str) -> None:
        self.refused += 1
        log.warning("%s: refused a lease query: %s", self.name, reason)
        with contextlib.suppress(zenoh.ZError):
            query.reply_err(encode(ErrorReply(error=reason)), encoding=JSON)
        _finalize(query)

    def _answer(self, query: zenoh.Query, reply: LeaseReply, refusal: str | None = None) -> None:
        if refusal is not None:
            self.refused += 1
            log.warning("%s: %s", self.name, refusal)
        try:
            query.reply(str(query.key_expr), reply.to_json(), encoding=JSON)
        except zenoh.ZError as exc:
            log.warning("%s: could not answer a lease query of %s: %s", self.name,
                        reply.serial, exc)
        finally:
            _finalize(query)

    # ============================================================ worker side
    def on_lease(self, pending: PendingLease, *, lockstep: bool, now: float) -> None:
        """A lease query: served now (free running, or a tick already served), or held for
        its lockstep tick."""
        request = pending.request
        if request.serial not in self._order:
            self._answer(pending.query, _refusal(
                request.serial, request.tick, ApiErrorCode.INVALID_MESSAGE,
                f"{request.serial} is not an AGV of this fleet"),
                f"refused a lease query of {request.serial}: not an AGV of this fleet")
            return
        if not lockstep:
            self._serve(pending, at=now)
            return
        if request.tick <= self._batch_done:
            self._serve(pending, at=request.t)       # late: its tick went on without it
            return
        held = self._held.setdefault(request.tick, {})
        old = held.get(request.serial)
        if old is not None:
            self._answer(old.query, _refusal(request.serial, request.tick,
                                             ApiErrorCode.INVALID_MESSAGE,
                                             "superseded by a later query of the same tick"),
                         f"refused a repeated lease query of {request.serial} for tick "
                         f"{request.tick}")
        held[request.serial] = pending

    def on_report(self, report: WaitReport, *, lockstep: bool) -> None:
        """A wait report: applied now (free running), held for its tick (lockstep), or, for
        a tick already done, its count of yields only."""
        if report.serial not in self._order:
            log.warning("%s: dropped a wait report of %r, not an AGV of this fleet", self.name,
                        report.serial)
            return
        if not lockstep:
            self._apply(report)
        elif report.tick <= self._done:
            self.yields[report.serial] = report.yields
        else:
            self._reports.setdefault(report.tick, {})[report.serial] = report

    def serve_tick(self, clock: SimClock, stepped: Mapping[str, SimStepped],
                   gone: Callable[[str], bool], *, force: bool = False) -> None:
        """Serve the lockstep tick's queries in the fleet's order once each AGV of its
        roster has asked or stepped (or ``force``)."""
        tick = clock.tick
        if tick <= self._batch_done:
            return
        held = self._held.get(tick, {})
        if not force:
            for serial in clock.roster:
                if serial in self._order and serial not in held and serial not in stepped \
                        and not gone(serial):
                    return
        self._batch_done = tick
        served = self._served.setdefault(tick, set())
        for old in sorted(t for t in self._held if t <= tick):
            for pending in self._in_order(self._held.pop(old)):
                self._serve(pending, at=pending.request.t)
                if old == tick:
                    served.add(pending.request.serial)

    def reports_in(self, tick: int, gone: Callable[[str], bool]) -> bool:
        """Whether every live AGV served in lockstep tick ``tick`` has reported whom it
        waits for."""
        if tick > self._batch_done:
            return not self._held.get(tick)
        got = self._reports.get(tick, {})
        return all(s in got or gone(s) for s in self._served.get(tick, ()))

    def finish_tick(self, clock: SimClock, gone: Callable[[str], bool]) -> None:
        """Before the tick's states: serve what is still held of it, apply its reports in the
        fleet's order."""
        self.serve_tick(clock, {}, gone, force=True)
        tick = clock.tick
        for report in self._in_order(self._reports.pop(tick, {})):
            self._apply(report)
        self._done = max(self._done, tick)
        for book in (self._served, self._reports):
            for old in [t for t in book if t <= tick - _KEEP_TICKS]:
                del book[old]

    def forget(self, serial: str) -> None:
        """An agent lost: its held queries go unanswered (nobody waits for them)."""
        for held in self._held.values():
            pending = held.pop(serial, None)
            if pending is not None:
                _finalize(pending.query)

    def counters(self) -> dict[str, int]:
        """The desk's figures for the dispatcher's report."""
        traffic = self.traffic
        return {"deadlocks_resolved": int(traffic.deadlocks_resolved),
                "deadlocks_detected": int(traffic.deadlocks_detected),
                "zone_leases": int(traffic.zones.granted_count),
                "yields": sum(self.yields.values())}

    # ============================================================ serving
    def _in_order(self, items: Mapping[str, _T]) -> list[_T]:
        """``items`` by AGV, in the fleet's order."""
        last = len(self._order)
        return [items[s] for s in sorted(items, key=lambda s: self._order.get(s, last))]

    def _serve(self, pending: PendingLease, *, at: float) -> None:
        request = pending.request
        serial = request.serial
        chain = [(c.zone, c.direction) for c in request.chain]
        try:
            granted = self.traffic.serve(
                serial, request.releases, chain, priority=self.dispatcher.agv(serial).priority,
                waiting_since=request.waiting_since, at=at)
        except KeyError as exc:
            self._answer(pending.query, _refusal(serial, request.tick,
                                                 ApiErrorCode.INVALID_MESSAGE, str(exc.args[0])),
                         f"refused a lease query of {serial}: {exc.args[0]}")
            return
        self._answer(pending.query, LeaseReply(
            serial=serial, tick=request.tick, granted=granted,
            priority=self.dispatcher.agv(serial).priority))

    def _apply(self, report: WaitReport) -> None:
        serial = report.serial
        self.yields[serial] = report.yields
        self.traffic.report(serial, report.waits_for,
                            rank_key(report.priority, report.waiting_since, serial))
