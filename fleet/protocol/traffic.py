"""Traffic coordination on the wire: the agents' intents, zone leases, wait-for reports.

The in-process simulator hands these between the agents' traffic layers
(:mod:`agents.traffic`) and the dispatcher's traffic desk (:mod:`fleet.dispatch.traffic`) as
objects; over zenoh they are these :class:`~fleet.protocol.wire.ApiModel` messages (strict,
frozen, unknown fields and NaN refused; floats written in their shortest exact form, so
that a path survives the trip bit for bit, which the lockstep's determinism relies on).
Units: m, s.

=============================================  ==========  ====================================
key                                            from        message
=============================================  ==========  ====================================
``fleet/{site}/traffic/{serial}/intent``       agent       :class:`TrafficIntent`, each period
``fleet/{site}/traffic/{serial}/lease``        dispatcher  queryable: :class:`LeaseQuery` in,
                                                           :class:`LeaseReply` out
``fleet/{site}/traffic/{serial}/waits``        agent       :class:`WaitReport`, each period
=============================================  ==========  ====================================

An agent asks for leases on its own key only (the site's access control lets it query no
other), and the dispatcher answers a query whose payload names another AGV with an error.
In a lockstep run the dispatcher holds a tick's queries until every AGV taking part has
asked (or stepped without asking) and answers them in the fleet's order; in real time it
answers each at once.
"""

from __future__ import annotations

from typing import Annotated, Self

from pydantic import Field, model_validator

from fleet.protocol.errors import KeyExprError
from fleet.protocol.jobs_api import ApiError
from fleet.protocol.wire import ApiModel, Identifier, check_identifier

__all__ = [
    "MAX_PATH_POINTS",
    "ChainZone",
    "LeaseQuery",
    "LeaseReply",
    "TrafficIntent",
    "WaitReport",
    "misaddressed",
    "serial_of_traffic_key",
    "traffic_intent_key",
    "traffic_intent_pattern",
    "traffic_lease_key",
    "traffic_lease_pattern",
    "traffic_waits_key",
    "traffic_waits_pattern",
]

MAX_PATH_POINTS = 4096
"""Most points a shared path or route carries (25 m of plan is a few hundred)."""
# Most zones one message names (a site has tens).
MAX_ZONES = 256
# Most AGVs one report names.
MAX_AGVS = 1000

Tick = Annotated[int, Field(ge=0)]
Seconds = Annotated[float, Field(ge=0.0)]
ZoneName = Annotated[str, Field(min_length=1, max_length=128)]
Flat = Annotated[tuple[float, ...], Field(max_length=2 * MAX_PATH_POINTS)]
Zones = Annotated[tuple[ZoneName, ...], Field(max_length=MAX_ZONES)]
Priority = Annotated[int, Field(ge=-1_000_000, le=1_000_000)]


def _pairs(name: str, values: tuple[float, ...]) -> None:
    if len(values) % 2:
        raise ValueError(f"{name} must hold x, y pairs, got {len(values)} numbers")


class TrafficIntent(ApiModel):
    """What one AGV shares of itself at a traffic period (:class:`agents.traffic.Intent`).

    ``tick``/``t``: the period's world tick and site time (s). ``x``, ``y``: where it is (m);
    ``radius``: its footprint (m). ``path`` and ``route``: flattened (x0, y0, x1, y1, ...) m,
    the first metres of its plan (empty: it drives nowhere). ``priority`` and
    ``waiting_since`` (s; None: not waiting) make its rank with its serial number
    (:func:`fleet.traffic_rules.rank_key`). ``active``: it has an order to drive. ``yielding_to``:
    the AGV it gives way to; ``no_refuge``: it must yield but cannot clear the way.
    """

    message_type = "TrafficIntent"

    serial: Identifier
    tick: Tick
    t: Seconds
    x: float
    y: float
    radius: Annotated[float, Field(gt=0.0, le=100.0)]
    path: Flat = ()
    route: Flat = ()
    priority: Priority = 0
    waiting_since: Seconds | None = None
    active: bool = False
    yielding_to: Identifier | None = None
    no_refuge: bool = False
    zones_held: Zones = ()
    zones_wanted: Zones = ()

    @model_validator(mode="after")
    def _shapes(self) -> Self:
        _pairs("path", self.path)
        _pairs("route", self.route)
        if self.yielding_to == self.serial:
            raise ValueError(f"{self.serial} cannot yield to itself")
        return self


class ChainZone(ApiModel):
    """One zone of a chain asked for, and which way along its axis the AGV goes (+1, -1; 0:
    across)."""

    message_type = "ChainZone"

    zone: ZoneName
    # strict: JSON's 1.0 or true is no direction (lax validation would take either as 1)
    direction: Annotated[int, Field(strict=True, ge=-1, le=1)]


class LeaseQuery(ApiModel):
    """An AGV's lease operations of one traffic period (:class:`agents.traffic.LeaseOps`):
    give back ``releases``, then ask for ``chain`` (empty: nothing). ``waiting_since``
    (s; None: not waiting) is its part of the rank; the priority is the dispatcher's.
    ``tick``/``t``: the period's world tick and site time (s)."""

    message_type = "LeaseQuery"

    serial: Identifier
    tick: Tick
    t: Seconds
    releases: Zones = ()
    chain: Annotated[tuple[ChainZone, ...], Field(max_length=MAX_ZONES)] = ()
    waiting_since: Seconds | None = None

    @model_validator(mode="after")
    def _distinct(self) -> Self:
        names = [c.zone for c in self.chain]
        if len(set(names)) != len(names):
            raise ValueError("chain names a zone twice")
        return self


class LeaseReply(ApiModel):
    """The dispatcher's answer: whether the whole chain is leased to the AGV (an empty chain
    is), and the AGV's priority now (that of the job it drives; it ranks with it). With
    ``error`` the query was refused and nothing changed."""

    message_type = "LeaseReply"

    serial: Identifier
    tick: Tick
    granted: bool = False
    priority: Priority = 0
    error: ApiError | None = None


class WaitReport(ApiModel):
    """Whom an AGV waits for after its decision of one period (the AGV it yields to, those
    physically in its way; the dispatcher adds the holders of the zones it waits for), with
    its rank (``priority``, ``waiting_since`` s) and how often it has given way so far."""

    message_type = "WaitReport"

    serial: Identifier
    tick: Tick
    t: Seconds
    waits_for: Annotated[tuple[Identifier, ...], Field(max_length=MAX_AGVS)] = ()
    priority: Priority = 0
    waiting_since: Seconds | None = None
    yields: Annotated[int, Field(ge=0)] = 0


# -- keys -----------------------------------------------------------------------------------


def _traffic(site: str, serial: str | None, what: str) -> str:
    """The key of one AGV (``serial``), or every AGV's pattern (None): a serial ``*`` is
    refused, so that a key built for one AGV never reaches them all."""
    site = check_identifier("site", site)
    level = "*" if serial is None else check_identifier("serialNumber", serial)
    return f"fleet/{site}/traffic/{level}/{what}"


def traffic_intent_key(site: str, serial: str) -> str:
    """``fleet/{site}/traffic/{serial}/intent``."""
    return _traffic(site, serial, "intent")


def traffic_intent_pattern(site: str) -> str:
    """Every AGV's intent: ``fleet/{site}/traffic/*/intent``."""
    return _traffic(site, None, "intent")


def traffic_lease_key(site: str, serial: str) -> str:
    """``fleet/{site}/traffic/{serial}/lease`` (the dispatcher's queryable)."""
    return _traffic(site, serial, "lease")


def traffic_lease_pattern(site: str) -> str:
    """What the dispatcher serves: ``fleet/{site}/traffic/*/lease``."""
    return _traffic(site, None, "lease")


def traffic_waits_key(site: str, serial: str) -> str:
    """``fleet/{site}/traffic/{serial}/waits``."""
    return _traffic(site, serial, "waits")


def traffic_waits_pattern(site: str) -> str:
    """Every AGV's wait report: ``fleet/{site}/traffic/*/waits``."""
    return _traffic(site, None, "waits")


_TRAFFIC_TOPICS = frozenset({"intent", "lease", "waits"})


def serial_of_traffic_key(key: str) -> str | None:
    """The serial number of a traffic key ``fleet/{site}/traffic/{serial}/{what}`` (``what``:
    intent, lease or waits); None if the key is not of that shape. A key of that shape whose
    site or serial is not an identifier (a wildcard, an empty level, a space) raises
    :class:`~fleet.protocol.errors.KeyExprError` naming the level: such a key names no one
    AGV of one site (a query ``fleet/*/traffic/agv01/lease`` must not be served as agv01's).
    """
    parts = key.split("/")
    if len(parts) != 5 or parts[0] != "fleet" or parts[2] != "traffic" \
            or parts[4] not in _TRAFFIC_TOPICS:
        return None
    check_identifier("site", parts[1])
    return check_identifier("serialNumber", parts[3])


def misaddressed(key: str, serial: str) -> str | None:
    """Why a message of AGV ``serial`` received on ``key`` must be dropped (the key is not a
    traffic key, or names another AGV or no one AGV); None if it is that AGV's own key."""
    try:
        owner = serial_of_traffic_key(key)
    except KeyExprError as exc:
        return f"{key}: {exc}"
    if owner != serial:
        return f"{key} is not a traffic key of {serial}"
    return None
