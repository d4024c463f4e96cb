"""An agent's traffic layer over zenoh: its intent out, the peers' in, zone leases, wait reports.

The :class:`agents.traffic.TrafficAgent` of one AGV decides as it does in the in-process
simulator; this module carries what it shares and asks for (:mod:`fleet.protocol.traffic`):

- :class:`IntentBoard` holds the newest :class:`~fleet.protocol.traffic.TrafficIntent` of
  every other AGV (validated on receipt; a bad one is dropped with a log line, so is one
  whose key names another AGV than its payload);
- :class:`ZenohLeaseClient` asks the dispatcher's queryable
  ``fleet/{site}/traffic/{serial}/lease``: :meth:`ZenohLeaseClient.ask` waits for the
  answer (lockstep), :meth:`ZenohLeaseClient.request` is the
  :class:`~agents.traffic.LeaseClient` of a free-running fleet: it sends and answers at once
  with the last answer heard for that chain (none yet: not granted, so the AGV holds before
  the zone);
- :class:`TrafficLink` runs one traffic period either way.

A lockstep period at tick k runs the steps of :mod:`agents.traffic` with the barrier in
between: ask for this period's leases and wait for the answer (the dispatcher answers the
whole fleet in its order once everyone has asked), publish the intent with the priority the
answer gave, wait for every taking-part peer's intent of tick k, decide, publish whom it
waits for. Every wait is bounded; a peer whose token is gone is not waited for.

Example::

    with TrafficLink(session, agent, site="printing-factory", name="agent agv01") as link:
        link.lockstep_period(t, tick, roster, alive=lambda serial: True)
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Self

import numpy as np
import zenoh

from agents.traffic import Intent, LeaseOps, TrafficAgent
from fleet.protocol import ProtocolError
from fleet.protocol.traffic import (
    ChainZone,
    LeaseQuery,
    LeaseReply,
    TrafficIntent,
    WaitReport,
    misaddressed,
    traffic_intent_key,
    traffic_intent_pattern,
    traffic_lease_key,
    traffic_waits_key,
)
from fleet.traffic_rules import Rank, rank_key
from fleet.transport import JsonSubscriber, subscribe_json

__all__ = [
    "IntentBoard",
    "LinkConfig",
    "TrafficLink",
    "ZenohLeaseClient",
    "intent_message",
    "intent_of",
    "lockstep_due",
]

log = logging.getLogger("agents.traffic_link")

JSON = zenoh.Encoding.APPLICATION_JSON
Chain = tuple[tuple[str, int], ...]


@dataclass(frozen=True)
class LinkConfig:
    """Bounds of the link (wall seconds, except ``stale_s``: site seconds).

    peer_wait_s: a lockstep period's wait for the peers' intents. lease_wait_s: its wait for
    the dispatcher's lease answer (longer than the dispatcher's own wait for a slow agent).
    query_timeout_s: a free-running lease query's bound. stale_s: a free-running fleet
    leaves out a peer's intent older than this.
    """

    peer_wait_s: float = 10.0
    lease_wait_s: float = 45.0
    query_timeout_s: float = 2.0
    stale_s: float = 3.0


# ------------------------------------------------------------------ conversions
def _flat(points: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(points, dtype=np.float64).reshape(-1))


def _points(flat: Sequence[float]) -> np.ndarray:
    return np.array(flat, dtype=np.float64).reshape(-1, 2)


def _since(rank: Rank) -> float | None:
    return None if math.isinf(rank[1]) else rank[1]


def intent_message(intent: Intent, *, tick: int, t: float) -> TrafficIntent:
    """The wire form of ``intent`` at world tick ``tick``, site time ``t`` s."""
    return TrafficIntent(
        serial=intent.id, tick=tick, t=t, x=float(intent.x), y=float(intent.y),
        radius=float(intent.radius), path=_flat(intent.path), route=_flat(intent.route),
        priority=-intent.rank[0], waiting_since=_since(intent.rank), active=intent.active,
        yielding_to=intent.yielding_to, no_refuge=intent.no_refuge,
        zones_held=tuple(sorted(intent.zones_held)),
        zones_wanted=tuple(sorted(intent.zones_wanted)))


def intent_of(message: TrafficIntent) -> Intent:
    """The :class:`~agents.traffic.Intent` a message carries (floats bit for bit)."""
    return Intent(message.serial, message.x, message.y, message.radius,
                  _points(message.path), _points(message.route),
                  rank_key(message.priority, message.waiting_since, message.serial),
                  message.active, message.yielding_to, message.no_refuge,
                  frozenset(message.zones_held), frozenset(message.zones_wanted))


def lockstep_due(agent: TrafficAgent, t: float, tick: int) -> bool:
    """Whether a lockstep tick is ``agent``'s traffic period: the whole fleet's periods fall
    on the same ticks (1, 1 + n, 1 + 2n, ... for a period of n ticks, as in
    :mod:`sim.runner`, where the first is the first tick the agents step), so an agent that
    joins later keeps in step with the others. Clears the cached intent when due."""
    if tick < 1 or t <= 0:
        return False
    dt = t / tick
    every = max(1, round(agent.config.period_s / dt))
    return (tick - 1) % every == 0 and agent.due(t)


# ------------------------------------------------------------------ the peers
class IntentBoard:
    """The newest intent of every other AGV; thread-safe."""

    def __init__(self, me: str, *, name: str) -> None:
        self.me = me
        self.name = name
        self._cond = threading.Condition()
        self._latest: dict[str, TrafficIntent] = {}

    def update(self, key: str, message: TrafficIntent) -> None:
        """Take a message (from a zenoh thread); an older one than the last is ignored."""
        wrong = misaddressed(key, message.serial)
        if wrong is not None:
            log.warning("%s: dropped an intent of %s: %s", self.name, message.serial, wrong)
            return
        if message.serial == self.me:
            return
        with self._cond:
            last = self._latest.get(message.serial)
            if last is not None and (message.tick, message.t) < (last.tick, last.t):
                return
            self._latest[message.serial] = message
            self._cond.notify_all()

    def forget(self, serial: str) -> None:
        """Drop an AGV (its token is gone), and wake whoever waits for it: the token tracker
        has marked it gone, so a wait for it ends now rather than at its bound."""
        with self._cond:
            self._latest.pop(serial, None)
            self._cond.notify_all()

    def gather(self, roster: Sequence[str], me: Intent, *, tick: int, timeout_s: float,
               alive: Callable[[str], bool]) -> tuple[dict[str, Intent], list[str]]:
        """Wait (bounded) until each live peer of ``roster`` has shared its intent of
        ``tick``; every intent in roster order (``me`` at its place; a peer not heard of
        left out, a late one with its newest), and the peers that were late."""
        peers = [s for s in roster if s != self.me]

        def late() -> list[str]:
            return [s for s in peers if alive(s) and (
                s not in self._latest or self._latest[s].tick < tick)]

        with self._cond:
            self._cond.wait_for(lambda: not late(), timeout_s)
            missing = late()
            got = dict(self._latest)
        out: dict[str, Intent] = {}
        for serial in roster:
            if serial == self.me:
                out[serial] = me
            elif serial in got:
                out[serial] = intent_of(got[serial])
        if self.me not in out:
            out[self.me] = me
        return out, missing

    def fresh(self, me: Intent, *, t: float, stale_s: float) -> dict[str, Intent]:
        """Every peer's intent not older than ``stale_s`` (site s) at ``t``, by serial, and
        ``me``."""
        with self._cond:
            got = [m for m in self._latest.values() if m.t >= t - stale_s]
        out = {m.serial: intent_of(m) for m in sorted(got, key=lambda m: m.serial)}
        out[self.me] = me
        return dict(sorted(out.items()))


# ------------------------------------------------------------------ the leases
class ZenohLeaseClient:
    """The dispatcher's zone leases over zenoh, for one AGV (see the module docstring)."""

    def __init__(self, session: zenoh.Session, *, site: str, serial: str, name: str,
                 timeout_s: float = 2.0) -> None:
        self.session = session
        self.serial = serial
        self.name = name
        self.timeout_s = timeout_s
        self.priority = 0            # the dispatcher's word, from its last answer
        self.tick = 0                # of the period under way, for the queries
        self.t = 0.0
        self._key = traffic_lease_key(site, serial)
        self._lock = threading.Lock()
        self._releases: list[str] = []
        self._answers: dict[Chain, bool] = {}
        self._arrived: list[tuple[Chain, LeaseReply]] = []
        self._current: Chain = ()

    def _query(self, ops: LeaseOps, tick: int, t: float) -> LeaseQuery:
        return LeaseQuery(serial=self.serial, tick=tick, t=max(t, 0.0),
                          releases=ops.releases,
                          chain=tuple(ChainZone(zone=n, direction=d)
                                      for n, d in ops.chain),
                          waiting_since=ops.waiting_since)

    def _parse(self, reply: zenoh.Reply) -> LeaseReply | None:
        if reply.ok is None:
            assert reply.err is not None
            log.warning("%s: a lease query was refused: %s", self.name,
                        reply.err.payload.to_bytes()[:200].decode("utf-8", "replace"))
            return None
        try:
            answer = LeaseReply.from_json(reply.ok.payload.to_bytes())
        except ProtocolError as exc:
            log.warning("%s: dropped a lease answer: %s", self.name, exc)
            return None
        if answer.error is not None:
            log.warning("%s: lease query refused: %s", self.name, answer.error.message)
            return None
        return answer

    # ---------------------------------------------------------- lockstep
    def ask(self, ops: LeaseOps, *, tick: int, t: float, timeout_s: float) -> LeaseReply | None:
        """Send ``ops`` and wait (bounded) for the answer; None without one (no dispatcher,
        a refusal: the chain counts as not granted)."""
        payload = self._query(ops, tick, t).to_json()
        replies = self.session.get(self._key, payload=payload, encoding=JSON, timeout=timeout_s)
        for reply in replies:
            answer = self._parse(reply)
            if answer is not None:
                self.priority = answer.priority
            return answer
        log.warning("%s: tick %d: no lease answer within %.1f s", self.name, tick, timeout_s)
        return None

    # ---------------------------------------------------------- free running
    def release(self, agv_id: str, zone: str) -> None:
        """Give ``zone`` back with the next query."""
        self._releases.append(zone)
        self._answers = {c: g for c, g in self._answers.items() if all(n != zone for n, _ in c)}

    def request(self, agv_id: str, zones: Sequence[tuple[str, int]], *, rank: Rank,
                at: float) -> bool:
        """Ask for the chain (and give back what was released); the last answer heard for
        it, False if none yet."""
        chain = tuple((n, int(d)) for n, d in zones)
        self._current = chain
        self._send(LeaseOps(tuple(self._releases), chain, _since(rank)), at)
        self._releases = []
        return self._answers.get(chain, False)

    def flush(self, at: float) -> None:
        """Send the releases no request took along (an AGV with nothing to ask for)."""
        if self._releases:
            self._send(LeaseOps(tuple(self._releases), (), None), at)
            self._releases = []

    def settle(self, held: Collection[str]) -> None:
        """Take the answers that came since the last period (on the node's thread): a
        chain granted that the AGV no longer asks for nor holds is given back."""
        with self._lock:
            arrived, self._arrived = self._arrived, []
        wanted = {n for n, _ in self._current}
        for chain, answer in arrived:
            self.priority = answer.priority
            if chain == self._current:
                self._answers = {chain: answer.granted}
            elif answer.granted:
                self._releases.extend(n for n, _ in chain if n not in wanted and n not in held)

    def _send(self, ops: LeaseOps, at: float) -> None:
        chain = ops.chain
        payload = self._query(ops, self.tick, at).to_json()

        def on_reply(reply: zenoh.Reply) -> None:
            answer = self._parse(reply)
            if answer is not None:
                with self._lock:
                    self._arrived.append((chain, answer))

        try:
            self.session.get(self._key, on_reply, payload=payload, encoding=JSON,
                             timeout=self.timeout_s)
        except zenoh.ZError as exc:
            log.warning("%s: could not ask for leases: %s", self.name, exc)


# ------------------------------------------------------------------ the period
class TrafficLink:
    """One AGV's traffic layer on zenoh (see the module docstring); a context manager."""

    def __init__(self, session: zenoh.Session, agent: TrafficAgent, *, site: str, name: str,
                 config: LinkConfig | None = None) -> None:
        self.session = session
        self.agent = agent
        self.site = site
        self.name = name
        self.config = cfg = config or LinkConfig()
        self.serial = agent.id
        self.board = IntentBoard(self.serial, name=name)
        self.leases = ZenohLeaseClient(session, site=site, serial=self.serial, name=name,
                                       timeout_s=cfg.query_timeout_s)
        self._intents: dict[str, Intent] = {}
        self._reported_yields = 0
        self._sub: JsonSubscriber[TrafficIntent] | None = None

    def __enter__(self) -> Self:
        self._sub = subscribe_json(self.session, traffic_intent_pattern(self.site),
                                   TrafficIntent, self.board.update, name=self.name)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None

    def intents(self) -> Mapping[str, Intent]:
        """The intents of the last period (this AGV's included): what a ``goToRefuge``
        keeps clear of."""
        return self._intents

    def forget(self, serial: str) -> None:
        """A peer's token is gone."""
        self.board.forget(serial)

    def _put(self, key: str, payload: bytes) -> None:
        self.session.put(key, payload, encoding=JSON,
                         congestion_control=zenoh.CongestionControl.BLOCK)

    def lockstep_period(self, t: float, tick: int, roster: Sequence[str], *,
                        alive: Callable[[str], bool]) -> None:
        """The period at lockstep tick ``tick`` (after :func:`lockstep_due`)."""
        agent, cfg = self.agent, self.config
        ops = agent.lease_ops(t)
        answer = self.leases.ask(ops, tick=tick, t=t, timeout_s=cfg.lease_wait_s)
        granted = answer is not None and answer.granted
        me = agent.begin(t, answer.priority if answer is not None else agent.priority)
        self._put(traffic_intent_key(self.site, self.serial),
                  intent_message(me, tick=tick, t=t).to_json())
        peers, late = self.board.gather(roster, me, tick=tick, timeout_s=cfg.peer_wait_s,
                                        alive=alive)
        if late:
            log.warning("%s: tick %d: no intent of %s within %.1f s; using the last", self.name,
                        tick, ", ".join(late), cfg.peer_wait_s)
        self._intents = peers
        agent.update(t, peers, (ops, granted))
        self._report(tick, t)

    def realtime_period(self, t: float, tick: int) -> None:
        """A free-running period (after ``agent.due(t)``): decide from the newest intents,
        with the lease answers heard so far."""
        agent, leases = self.agent, self.leases
        leases.settle(agent.held_zones)
        leases.tick, leases.t = tick, t
        agent.leases = leases
        me = agent.begin(t, leases.priority)
        self._put(traffic_intent_key(self.site, self.serial),
                  intent_message(me, tick=tick, t=t).to_json())
        self._intents = self.board.fresh(me, t=t, stale_s=self.config.stale_s)
        agent.update(t, self._intents)
        leases.flush(t)
        self._report(tick, t)

    def after_instant_actions(self, t: float, tick: int) -> None:
        """Say so when an instant action (``goToRefuge``) made the AGV give way after its
        report of the period: the fleet's count of yields stays whole."""
        if self.agent.yields != self._reported_yields:
            self._report(tick, t)

    def _report(self, tick: int, t: float) -> None:
        agent = self.agent
        rank = agent.rank()
        self._reported_yields = agent.yields
        report = WaitReport(serial=self.serial, tick=tick, t=max(t, 0.0),
                            waits_for=agent.waits_for, priority=-rank[0],
                            waiting_since=_since(rank), yields=agent.yields)
        with contextlib.suppress(zenoh.ZError):
            self._put(traffic_waits_key(self.site, self.serial), report.to_json())
