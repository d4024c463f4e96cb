"""Wait for zenoh events with a bound instead of sleeping.

    wait_for_router(session, timeout_s=5)
    wait_for_subscriber(session, "uagv/v2/acme/agv-001/order", timeout_s=5)
    with LivelinessWatch(session, "uagv/v2/*/*/connection") as watch:
        watch.wait_alive("uagv/v2/acme/agv-001/connection", timeout_s=5)
        watch.wait_gone("uagv/v2/acme/agv-001/connection", timeout_s=3)

Every wait returns as soon as the event happens and raises :class:`WaitTimeoutError` saying
what did not happen when the bound runs out. Times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Literal

import zenoh

from fleet.transport.entities import undeclare
from fleet.transport.errors import WaitTimeoutError

__all__ = [
    "LivelinessEvent",
    "LivelinessWatch",
    "wait_for_queryable",
    "wait_for_router",
    "wait_for_subscriber",
    "wait_until",
]

# Poll period of wait_until, s: for states zenoh reports no event for (router links).
_POLL_S = 0.02


def wait_until(predicate: Callable[[], bool], *, timeout_s: float, what: str) -> None:
    """Poll ``predicate`` until it holds; :class:`WaitTimeoutError` naming ``what`` if not."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() >= deadline:
            raise WaitTimeoutError(f"{what}: not within {timeout_s:g} s")
        time.sleep(_POLL_S)


def wait_for_router(session: zenoh.Session, *, timeout_s: float) -> str:
    """Wait until the session is connected to a router; returns the router's zenoh id."""
    routers: list[zenoh.ZenohId] = []

    def connected() -> bool:
        routers[:] = session.info.routers_zid()
        return bool(routers)

    wait_until(connected, timeout_s=timeout_s, what="connection to a zenoh router")
    return str(routers[0])


def _is_matching(status: object) -> bool:
    # zenoh-python 1.10 types ``matching_status`` as bool but returns a MatchingStatus object,
    # which is always truthy: read its ``matching`` field, and accept a plain bool too.
    return bool(getattr(status, "matching", status))


def _wait_matching(entity: zenoh.Publisher | zenoh.Querier, *, timeout_s: float, what: str) -> None:
    """Wait until ``entity`` (a publisher or a querier) has a match, then undeclare it."""
    matched = threading.Event()

    def on_status(change: zenoh.MatchingStatus) -> None:
        if _is_matching(change):
            matched.set()

    try:
        listener = entity.declare_matching_listener(on_status)
        try:
            # The status may have been matching before the listener existed.
            if not _is_matching(entity.matching_status) and not matched.wait(timeout_s):
                raise WaitTimeoutError(f"{what}: none within {timeout_s:g} s")
        finally:
            undeclare(listener)
    finally:
        undeclare(entity)


def wait_for_subscriber(session: zenoh.Session, key_expr: str, *, timeout_s: float,
                        remote: bool = False) -> None:
    """Wait until some subscriber matches ``key_expr``: in any session, or with ``remote``
    in another one only (a session that subscribes to what it waits for would otherwise
    match itself at once, before the router has heard of the others)."""
    where = zenoh.Locality.REMOTE if remote else zenoh.Locality.ANY
    _wait_matching(
        session.declare_publisher(key_expr, allowed_destination=where), timeout_s=timeout_s,
        what=f"a{' remote' if remote else ''} subscriber matching {key_expr}",
    )


def wait_for_queryable(session: zenoh.Session, key_expr: str, *, timeout_s: float) -> None:
    """Wait until some queryable (in any session) matches ``key_expr``."""
    _wait_matching(
        session.declare_querier(key_expr), timeout_s=timeout_s,
        what=f"a queryable matching {key_expr}",
    )


@dataclass(frozen=True)
class LivelinessEvent:
    """A liveliness token appeared ("alive") or disappeared ("gone") at ``at`` (monotonic s)."""

    key: str
    kind: Literal["alive", "gone"]
    at: float


class LivelinessWatch:
    """Track the liveliness tokens matching a key expression (those present at start too).

    Use it as a context manager; ``alive`` is the set of keys alive now, ``events`` every
    change seen, in order.
    """

    def __init__(self, session: zenoh.Session, key_expr: str) -> None:
        self._session = session
        self.key_expr = key_expr
        self._changed = threading.Condition()
        self.alive: set[str] = set()
        self.events: list[LivelinessEvent] = []
        self._subscriber: zenoh.Subscriber[None] | None = None

    def __enter__(self) -> LivelinessWatch:
        self._subscriber = self._session.liveliness().declare_subscriber(
            self.key_expr, self._on_sample, history=True
        )
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._subscriber is not None:
            undeclare(self._subscriber)
            self._subscriber = None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        kind: Literal["alive", "gone"] = (
            "alive" if sample.kind == zenoh.SampleKind.PUT else "gone"
        )
        with self._changed:
            if kind == "alive":
                self.alive.add(key)
            else:
                self.alive.discard(key)
            self.events.append(LivelinessEvent(key, kind, time.monotonic()))
            self._changed.notify_all()

    def _wait(self, key: str, kind: Literal["alive", "gone"], timeout_s: float) -> float:
        def reached() -> bool:
            return (key in self.alive) == (kind == "alive")

        with self._changed:
            if not self._changed.wait_for(reached, timeout_s):
                what = f"liveliness token {key}" if kind == "alive" else f"loss of token {key}"
                raise WaitTimeoutError(f"{what}: not within {timeout_s:g} s")
            for event in reversed(self.events):
                if event.key == key and event.kind == kind:
                    return event.at
            return time.monotonic()  # "gone" for a token that was never seen

    def wait_alive(self, key: str, *, timeout_s: float) -> float:
        """Wait until the token ``key`` is alive; returns when it was seen (monotonic s)."""
        return self._wait(key, "alive", timeout_s)

    def wait_gone(self, key: str, *, timeout_s: float) -> float:
        """Wait until the token ``key`` is gone; returns when that was seen (monotonic s)."""
        return self._wait(key, "gone", timeout_s)
