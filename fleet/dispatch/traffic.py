"""Traffic coordination on the dispatcher's side: zone leases and deadlock resolution.

Zones (from the site file) are narrow places: a one-lane aisle where two AGVs
cannot pass (``same_direction``: any number of AGVs, all going the same way),
a dead-end corridor or a crossing (``single_vehicle``: one AGV at a time). An
agent enters a zone only with a lease and gives it back once its footprint has
left. It asks for every zone of a *chain* at once (zones that follow each
other on its path with no room to wait between them), and the chain is
granted whole or not at all, so that nobody waits inside a zone for the next.
Requests wait in a queue per zone, served in order of rank (job priority, then
how long the AGV has waited, then id), and a request may be granted only if
no higher-ranked waiting request needs the same zone in a conflicting way: a
stream of same-direction traffic cannot starve the other direction.

Deadlocks: each agent reports whom it waits for (the AGV it yields to, the
holders of a zone it waits for, the AGV physically in its way). Those reports
are the edges of a wait-for graph (networkx). A cycle is a deadlock; the
dispatcher resolves it by telling the lowest-ranked AGV of the cycle to move
to a nearby refuge and then plan again.

Units: metres, seconds of site time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import networkx as nx

from fleet.site import Zone, ZoneKind
from fleet.traffic_rules import Rank, ZoneGeometry, rank_key

__all__ = [
    "Evacuation",
    "FleetTraffic",
    "LeaseRequest",
    "Rank",
    "WaitForGraph",
    "ZoneGeometry",
    "ZoneManager",
    "rank_key",
]

@dataclass(frozen=True)
class LeaseRequest:
    """An AGV asking for a chain of zones, each with its direction of travel (+1/-1/0)."""

    agv_id: str
    zones: tuple[tuple[str, int], ...]
    rank: Rank
    at: float


@dataclass
class _ZoneState:
    geometry: ZoneGeometry
    holders: dict[str, int] = field(default_factory=dict)  # agv -> direction


class ZoneManager:
    """Leases on the site's zones (see the module docstring).

    Example::

        zones = ZoneManager(site.spec.zones)
        zones.request("agv03", [("lane-P1-P2", +1)], rank=rank_key(50, None, "agv03"), at=t)
        zones.release("agv03", "lane-P1-P2")
    """

    def __init__(self, zones: Iterable[Zone]) -> None:
        self._zones = {z.name: _ZoneState(ZoneGeometry.of(z)) for z in zones}
        self._waiting: dict[str, LeaseRequest] = {}
        self.granted_count = 0

    @property
    def names(self) -> frozenset[str]:
        """The names of the site's zones."""
        return frozenset(self._zones)

    @property
    def geometries(self) -> tuple[ZoneGeometry, ...]:
        """Every zone's geometry, in site order."""
        return tuple(s.geometry for s in self._zones.values())

    def holders(self, zone: str) -> Mapping[str, int]:
        """Who holds ``zone`` now, with their directions."""
        return dict(self._zones[zone].holders)

    def held_by(self, agv_id: str) -> tuple[str, ...]:
        """The zones ``agv_id`` holds."""
        return tuple(n for n, s in self._zones.items() if agv_id in s.holders)

    def waiting(self) -> Mapping[str, LeaseRequest]:
        """The requests not granted yet, by AGV."""
        return dict(self._waiting)

    def _compatible(self, agv_id: str, zone: str, direction: int) -> bool:
        state = self._zones[zone]
        others = {a: d for a, d in state.holders.items() if a != agv_id}
        if not others or agv_id in state.holders:
            # a holder keeps its lease whichever way it now turns (a refuge may send it back):
            # it is in there and must get out; until it does, the zone's mixed directions
            # keep every newcomer out
            return True
        if state.geometry.kind is ZoneKind.SINGLE_VEHICLE:
            return False
        return direction != 0 and all(d == direction for d in others.values())

    def request(self, agv_id: str, zones: Sequence[tuple[str, int]], *, rank: Rank,
                at: float) -> bool:
        """Ask for every zone of a chain at once; True if all are now leased to ``agv_id``.

        A request that cannot be granted waits (and is re-examined when asked
        again or when a lease is released); a request for a zone that does not
        exist raises KeyError naming it.
        """
        for name, _ in zones:
            if name not in self._zones:
                raise KeyError(f"no zone {name!r}")
        wanted = tuple((n, int(d)) for n, d in zones)
        if all(self._zones[n].holders.get(agv_id) == d for n, d in wanted):
            self._waiting.pop(agv_id, None)
            return True
        previous = self._waiting.get(agv_id)
        since = previous.at if previous is not None and previous.zones == wanted else at
        req = LeaseRequest(agv_id, wanted, rank, since)
        self._waiting[agv_id] = req
        if not self._grantable(req):
            return False
        for name, direction in wanted:
            self._zones[name].holders[agv_id] = direction
        del self._waiting[agv_id]
        self.granted_count += 1
        return True

    def _grantable(self, req: LeaseRequest) -> bool:
        if not all(self._compatible(req.agv_id, n, d) for n, d in req.zones):
            return False
        # no higher-ranked waiter may be overtaken on a zone it needs the other way; but a
        # requester already inside part of its chain goes first: it has to get out
        if any(req.agv_id in self._zones[name].holders for name, _ in req.zones):
            return True
        for other in self._waiting.values():
            if other.agv_id == req.agv_id or other.rank >= req.rank:
                continue
            for name, direction in req.zones:
                for oname, odir in other.zones:
                    if oname != name:
                        continue
                    kind = self._zones[name].geometry.kind
                    if kind is ZoneKind.SINGLE_VEHICLE or odir != direction or odir == 0:
                        return False
        return True

    def release(self, agv_id: str, zone: str) -> None:
        """Give ``zone`` back (a no-op if ``agv_id`` does not hold it)."""
        state = self._zones.get(zone)
        if state is not None:
            state.holders.pop(agv_id, None)

    def withdraw(self, agv_id: str) -> None:
        """Drop the waiting request of ``agv_id`` (it wants no zone now); leases stay."""
        self._waiting.pop(agv_id, None)

    def release_all(self, agv_id: str) -> None:
        """Drop every lease and request of ``agv_id`` (it is lost, or its order ended)."""
        for state in self._zones.values():
            state.holders.pop(agv_id, None)
        self._waiting.pop(agv_id, None)

    def blockers(self, agv_id: str) -> tuple[str, ...]:
        """Whom a waiting request of ``agv_id`` waits for: the holders of the zones it needs."""
        req = self._waiting.get(agv_id)
        if req is None:
            return ()
        out: set[str] = set()
        for name, direction in req.zones:
            if not self._compatible(agv_id, name, direction):
                out.update(a for a in self._zones[name].holders if a != agv_id)
        return tuple(sorted(out))


class WaitForGraph:
    """Who waits for whom, from the agents' reports; cycles are deadlocks."""

    def __init__(self) -> None:
        self._edges: dict[str, tuple[str, ...]] = {}

    def report(self, agv_id: str, waits_for: Iterable[str]) -> None:
        """Replace what ``agv_id`` waits for (an empty iterable: nobody)."""
        targets = tuple(sorted({w for w in waits_for if w != agv_id}))
        if targets:
            self._edges[agv_id] = targets
        else:
            self._edges.pop(agv_id, None)

    def forget(self, agv_id: str) -> None:
        """Drop ``agv_id`` and every edge to it."""
        self._edges.pop(agv_id, None)
        for a, ws in list(self._edges.items()):
            if agv_id in ws:
                self.report(a, (w for w in ws if w != agv_id))

    def graph(self) -> nx.DiGraph:
        """The current graph (a copy)."""
        g = nx.DiGraph()
        for a, ws in self._edges.items():
            g.add_edges_from((a, w) for w in ws)
        return g

    def cycles(self) -> list[list[str]]:
        """Each deadlock once: the strongly connected groups with a cycle, sorted."""
        g = self.graph()
        out = []
        for comp in nx.strongly_connected_components(g):
            if len(comp) > 1:
                out.append(sorted(comp))
        return sorted(out)


@dataclass(frozen=True)
class Evacuation:
    """A dispatcher's instruction: ``agv_id`` leaves for a refuge clear of ``away_from``."""

    agv_id: str
    away_from: tuple[str, ...]
    cycle: tuple[str, ...]


class FleetTraffic:
    """The dispatcher's traffic desk: zone leases and the wait-for graph, with counters.

    ``resolve(now)`` looks for deadlocks (cycles of the wait-for graph) and
    returns one :class:`Evacuation` per new deadlock: its lowest-ranked AGV
    goes to a refuge. One still there ``resolve_within_s / 4`` later is
    instructed again, with the next AGV of the cycle in turn, and counts as
    unresolved if it outlives ``give_up_s``. A deadlock counts as resolved once
    its cycle has stayed gone for ``recur_s``: a cycle that forms again sooner
    (the AGV sent away came back to the same place) is the same deadlock, and
    its next instruction goes to the next AGV, not to the same one again.
    """

    def __init__(self, zones: Iterable[Zone], *, resolve_within_s: float = 60.0,
                 settle_s: float = 3.0, give_up_s: float = 120.0,
                 recur_s: float = 60.0) -> None:
        self.zones = ZoneManager(zones)
        self.waits = WaitForGraph()
        self.ranks: dict[str, Rank] = {}
        self.resolve_within_s = resolve_within_s
        self.settle_s = settle_s
        self.give_up_s = give_up_s
        self.recur_s = recur_s
        self.deadlocks_detected = 0
        self.deadlocks_resolved = 0
        self.deadlocks_unresolved = 0
        self._open: dict[tuple[str, ...], tuple[float, float, int]] = {}  # first, last, tries
        self._seen: dict[tuple[str, ...], float] = {}
        # cycles gone, not yet for recur_s: their entry and when they went
        self._gone: dict[tuple[str, ...], tuple[tuple[float, float, int], float]] = {}
        self._given_up: set[tuple[str, ...]] = set()   # counted as unresolved already
        self._blockers: dict[str, tuple[str, ...]] = {}

    def serve(self, agv_id: str, releases: Iterable[str], chain: Sequence[tuple[str, int]], *,
              priority: int, waiting_since: float | None, at: float) -> bool:
        """One AGV's lease operations of a period (:class:`agents.traffic.LeaseOps`): give
        back ``releases``, then ask for ``chain`` with the rank of ``priority`` (the
        dispatcher's for the AGV) and ``waiting_since``; True if the chain is leased (or
        empty). Whom a waiting request waits for is taken now, for the AGV's report of the
        period: the fleet's requests are served one AGV after the other, and that report
        must see the leases as they were right after this AGV's turn. KeyError names a zone
        that does not exist (nothing is changed then)."""
        for name, _ in chain:
            if name not in self.zones.names:
                raise KeyError(f"no zone {name!r}")
        for name in releases:
            self.zones.release(agv_id, name)
        granted = True
        if chain:
            granted = self.zones.request(agv_id, chain, rank=rank_key(priority, waiting_since,
                                                                      agv_id), at=at)
        else:
            # nothing ahead to ask for: a request left waiting from an earlier period (the
            # AGV was sent elsewhere, or its order ended) would keep every lower-ranked
            # AGV out of the zone for ever, free as it is
            self.zones.withdraw(agv_id)
        self._blockers[agv_id] = self.zones.blockers(agv_id)
        return granted

    def report(self, agv_id: str, waits_for: Iterable[str], rank: Rank) -> None:
        """An agent's report: whom it waits for (zone holders are added here: those taken
        when its lease operations of the period were served, or now) and its rank."""
        self.ranks[agv_id] = rank
        blockers = self._blockers.pop(agv_id, None)
        if blockers is None:
            blockers = self.zones.blockers(agv_id)
        self.waits.report(agv_id, (*waits_for, *blockers))

    def forget(self, agv_id: str) -> None:
        """An AGV left the fleet (lost): its leases, requests and edges go."""
        self.zones.release_all(agv_id)
        self.waits.forget(agv_id)
        self.ranks.pop(agv_id, None)
        self._blockers.pop(agv_id, None)

    def resolve(self, now: float) -> list[Evacuation]:
        """Instructions for the deadlocks standing now (see the class docstring)."""
        out: list[Evacuation] = []
        current = {tuple(c) for c in self.waits.cycles()}
        for cycle in list(self._open):
            if cycle not in current:
                self._gone[cycle] = (self._open.pop(cycle), now)
        for cycle, (kept, went) in list(self._gone.items()):
            if cycle in current:               # back again: the same deadlock goes on
                self._open[cycle] = kept
                del self._gone[cycle]
            elif now - went >= self.recur_s:
                del self._gone[cycle]
                self.deadlocks_resolved += 1
        for cycle in sorted(current):
            # a cycle must stand for settle_s before it is a deadlock (waits come and go)
            seen = self._seen.setdefault(cycle, now)
            if now - seen < self.settle_s and cycle not in self._open:
                continue
            entry = self._open.get(cycle)
            if entry is None:
                self.deadlocks_detected += 1
                entry = (now, -math.inf, 0)
            first, last, tries = entry
            if now - first > self.give_up_s and cycle not in self._given_up:
                self.deadlocks_unresolved += 1     # counted once; keep trying all the same
                self._given_up.add(cycle)
            if now - last >= self.resolve_within_s / 4:
                ranked = sorted(cycle, key=lambda a: self.ranks.get(a, (0, math.inf, a)),
                                reverse=True)
                who = ranked[tries % len(ranked)]
                out.append(Evacuation(who, tuple(a for a in cycle if a != who), cycle))
                entry = (first, now, tries + 1)
            self._open[cycle] = entry
        self._seen = {c: t for c, t in self._seen.items() if c in current}
        self._given_up &= set(self._open) | set(self._gone)
        return out
