"""Traffic coordination on the agent's side: share the plan, see conflicts, yield by rank.

Every AGV shares an :class:`Intent` (as VDA 5050 v3 shares ``plannedPath``):
where it is, the path it is about to drive, its rank and whom it yields to.
Each :class:`TrafficAgent` looks a few metres ahead along its own path, every
``period_s`` seconds, and decides what its controller does:

- **Zones.** The zones its path enters next (a *chain*: zones with less than
  ``chain_gap_m`` between them) are asked for all at once from the zone
  manager (:class:`fleet.dispatch.traffic.ZoneManager`). Without the lease it stops
  before the first zone of the chain; zones it has left are given back.
- **Conflicts.** Another AGV's path coming within both footprints plus
  ``gap_m`` of its own, at a place too narrow for the two to pass (and not
  simply one following the other), is a conflict. Rank decides it once, at its
  onset, for both sides alike (:func:`fleet.traffic_rules.rank_key`: job priority,
  then the AGV that has waited longest, then id): the lower one yields. A
  yielding AGV that stands clear of the winner's path waits where it is
  (stopping short of the conflict); one that stands in the winner's way
  leaves it for a refuge nearby and waits there. One that finds no refuge
  says so in its intent, and the winner yields instead. The conflict rules are
  in :mod:`agents.conflicts`, the search for a refuge in :mod:`agents.refuges`.
- **Being blocked.** An AGV that should drive but has not moved for
  ``blocked_after_s`` reports the AGVs just ahead of it as blocking it.

Whom it waits for (the AGV it yields to, the holders of the zones it waits
for, the AGVs physically in its way) is reported for the dispatcher's
wait-for graph; a deadlock there ends with :meth:`TrafficAgent.evacuate`
(the ``goToRefuge`` instant action, :func:`refuge_handler`).

One period, as both runtimes run it (the in-process :mod:`sim.runner` and the zenoh
agent node in lockstep), so that they agree to the bit:

1. :meth:`TrafficAgent.due`, then :meth:`TrafficAgent.lease_ops`: the zones the AGV gives
   back and the chain it asks for. They depend only on the AGV's own state at the
   period's start, never on the others' decisions of the period.
2. The zone manager serves every AGV's ops in the fleet's order
   (:meth:`fleet.dispatch.traffic.FleetTraffic.serve`) and answers each with granted or not and
   the AGV's priority (the dispatcher's, that of the job it drives).
3. :meth:`TrafficAgent.begin` with that priority: the intent every AGV shares.
4. :meth:`TrafficAgent.update` with every intent and the lease answer: the decision; then
   the report of whom it waits for (:meth:`fleet.dispatch.traffic.FleetTraffic.report`).

Without an answer from outside, :meth:`TrafficAgent.update` serves its ops itself through
its :class:`LeaseClient` (a zone manager in process, or a remote one that answers later:
until then the chain counts as not granted and the AGV holds before it).

Units: metres, seconds of site time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from agents.conflicts import ConflictRules, Episode
from agents.controller import AgentController
from agents.refuges import find_refuge
from agents.traffic_kernel import polyline_prefix
from agents.traffic_model import FloatArray, Intent, LeaseClient, TrafficConfig, TrafficMap
from fleet.polygon_kernel import points_in_polygon
from fleet.protocol.vda5050 import Action, ActionStatus
from fleet.traffic_rules import Rank, ZoneGeometry, rank_key

__all__ = [
    "REFUGE_ACTION",
    "Intent",
    "LeaseClient",
    "LeaseOps",
    "TrafficAgent",
    "TrafficConfig",
    "TrafficMap",
    "refuge_handler",
]

REFUGE_ACTION = "goToRefuge"
"""The instant action with which the dispatcher breaks a deadlock (parameter ``awayFrom``:
the other AGVs of the cycle, comma-separated), or takes an AGV that finds no route out of
where it stands (``awayFrom``: the AGVs waiting for it, maybe none)."""

_DWELLING = frozenset({"picking", "dropping", "charging"})
"""Controller statuses of an AGV that stands still on purpose."""


Decision = Literal["go", "hold", "refuge"]


@dataclass(frozen=True)
class LeaseOps:
    """What an AGV asks of the zone manager in one period, in this order: give back
    ``releases`` (zones its footprint has left), then ask for ``chain`` (zone, direction
    +1/-1/0; empty: nothing to ask). ``waiting_since`` (s, None: not waiting) is the part
    of its rank that is its own (the priority is the dispatcher's); ``entry_m`` how far
    along its path the chain begins (m; inf without a chain)."""

    releases: tuple[str, ...]
    chain: tuple[tuple[str, int], ...]
    waiting_since: float | None
    entry_m: float = math.inf


@dataclass
class TrafficAgent(ConflictRules):
    """The traffic layer of one AGV, around its controller (see the module docstring)."""

    controller: AgentController
    tmap: TrafficMap
    leases: LeaseClient | None = None
    config: TrafficConfig = field(default_factory=TrafficConfig)
    priority: int = 0
    yields: int = 0
    waits_for: tuple[str, ...] = ()
    _order_id: str = ""
    _waiting_since: float | None = None
    _episodes: dict[str, Episode] = field(default_factory=dict)
    _held: set[str] = field(default_factory=set)
    _last_eval: float = -math.inf
    _still_since: float = math.inf
    _mode: Decision = "go"
    _reason: str = ""
    _no_refuge: bool = False
    _wanted: frozenset[str] = frozenset()
    _intent: Intent | None = None
    _evacuating_until: float = -math.inf

    @property
    def id(self) -> str:
        """The AGV's serial number."""
        return self.controller.serial

    @property
    def mode(self) -> Decision:
        """What the layer has the controller doing: go, hold or refuge."""
        return self._mode

    @property
    def held_zones(self) -> frozenset[str]:
        """The zones this AGV holds."""
        return frozenset(self._held)

    def rank(self) -> Rank:
        """This AGV's rank now."""
        return rank_key(self.priority, self._waiting_since, self.id)

    # ---------------------------------------------------------------- intent
    def intent(self, t: float) -> Intent:
        """What this AGV shares now (built once per evaluation and cached)."""
        if self._intent is None:
            ctl = self.controller
            x, y, _ = ctl.pose
            leg = ctl.planned_leg()
            route = polyline_prefix(leg, self.config.route_m)
            # the first metres of the route are the first metres of the leg (the cut at
            # route_m lies at or beyond lookahead_m: TrafficConfig checks it)
            path = polyline_prefix(route, self.config.lookahead_m)
            active = bool(ctl.order_context.nodes)
            yielding = next((p for p, e in self._episodes.items() if e.winner != self.id), None)
            self._intent = Intent(self.id, x, y, ctl.radius_m, path, route, self.rank(), active,
                                  yielding, self._no_refuge, frozenset(self._held),
                                  self._wanted)
        return self._intent

    def due(self, t: float) -> bool:
        """Whether this period's evaluation is due (clears the cached intent if so)."""
        if t - self._last_eval >= self.config.period_s - 1e-9:
            self._intent = None
            return True
        return False

    def begin(self, t: float, priority: int) -> Intent:
        """The period's intent with the dispatcher's ``priority`` for this AGV (after
        :meth:`due` and :meth:`lease_ops`, before :meth:`update`)."""
        if priority != self.priority:
            self.priority = priority
            self._intent = None
        return self.intent(t)

    def lease_ops(self, t: float) -> LeaseOps:
        """The zones to give back and the chain to ask for this period (see
        :class:`LeaseOps`); nothing changes until :meth:`update`."""
        me = self.intent(t)
        # update() starts afresh on a new order: so does the rank it asks with
        fresh = self.controller.order_context.order_id != self._order_id
        since = None if fresh else self._waiting_since
        if not me.active:
            return LeaseOps(self._left_zones(me, set()), (), since)
        chain, entry = self._chain_ahead(me)
        return LeaseOps(self._left_zones(me, {n for n, _ in chain}), tuple(chain), since,
                        entry)

    # ---------------------------------------------------------------- update
    def update(self, t: float, peers: Mapping[str, Intent],
               lease: tuple[LeaseOps, bool] | None = None) -> Decision:
        """Decide this period from the others' intents (``peers`` may include this AGV).

        ``lease``: this period's :meth:`lease_ops` and whether the zone manager granted its
        chain, when it was served from outside (see the module docstring); None: serve
        them here through :attr:`leases`."""
        self._last_eval = t
        ctl = self.controller
        order_id = ctl.order_context.order_id
        if order_id != self._order_id:
            self._order_id = order_id
            self._waiting_since = None
            self._episodes.clear()
        me = self.intent(t)
        ops = lease[0] if lease is not None else self.lease_ops(t)
        mine = me.id
        others = [p for k, p in peers.items() if k != mine]
        waits: set[str] = set()
        decision: Decision = "go"
        reason = ""
        if not me.active:
            # no order: stay out of the others' way, nothing else
            self._give_back(ops.releases, served=lease is not None)
            if self._evacuating(t):
                self.waits_for = ()
                return self._mode
            blocked = self._blocking_whom(me, others)
            if blocked is None and self._mode != "go":
                self._start(t, "go", "", None)
            elif blocked is not None and self._mode != "refuge":
                spot = self._refuge(me, [blocked])
                if spot is not None:
                    self._start(t, "refuge", f"clearing the way for {blocked.id}", spot)
            self.waits_for = ()
            return self._mode
        goal: tuple[float, float] | None = None
        # zones ahead
        chain, entry_s = list(ops.chain), ops.entry_m
        self._give_back(ops.releases, served=lease is not None)
        self._wanted = frozenset()
        granted: bool | None = None
        if lease is not None:
            granted = lease[1]
        elif chain and self.leases is not None:
            granted = self.leases.request(self.id, chain, rank=self.rank(), at=t)
        if chain and granted is not None:
            if granted:
                self._held.update(n for n, _ in chain)
            else:
                self._wanted = frozenset(n for n, _ in chain)
                if entry_s <= self._stopping_distance() + self.config.stop_margin_m:
                    decision, reason = "hold", "waiting for zone " + ", ".join(self._wanted)
                    # who is in there will come out this way: wait clear of their routes
                    holders = [p for p in others if p.zones_held & self._wanted]
                    if any(self._in_route_of(me, p) for p in holders):
                        clear = reason + " clear of " + ", ".join(p.id for p in holders)
                        goal = None if self._going(clear) else self._refuge(me, holders)
                        if goal is not None or self._going(clear):
                            decision, reason = "refuge", clear
        if self._evacuating(t):
            # the dispatcher's way out of a deadlock: kept for evacuation_s, or the next
            # period's rules (which saw no way out) would call the AGV straight back; it
            # waits for nobody meanwhile, so the cycle is gone from the graph
            self.waits_for = ()
            return self._mode
        # conflicts with other AGVs
        for peer in others:
            if decision == "refuge":
                break
            verdict = self._conflict(me, peer, t)
            if verdict is None:
                continue
            kind, where_s = verdict
            waits.add(peer.id)
            if kind == "refuge":
                why = f"yielding to {peer.id}"
                found = None if self._going(why) else self._refuge(me, [peer])
                if found is not None or self._going(why):
                    decision, reason, goal = "refuge", why, found
                    self._no_refuge = False
                    break
                self._no_refuge = True
                decision, reason = "hold", f"yielding to {peer.id} (no refuge)"
            elif decision == "go" and where_s <= (self._stopping_distance()
                                                 + self.config.stop_margin_m):
                decision, reason = "hold", f"yielding to {peer.id}"
        if decision == "go":
            self._no_refuge = False
        # standing with somewhere to go: whoever is just ahead blocks it; on the way to a
        # refuge, whoever stands close around it (the queue behind it, when it must back
        # out of a dock), so that the graph's cycle takes in the ones that can move
        to_refuge = decision == "refuge" and self._mode == "refuge"
        if (abs(ctl.velocity[0]) > 0.02 or not (decision == "go" or to_refuge)
                or ctl.status() in _DWELLING):
            # (one picking or dropping is not blocked: its queue would make a false cycle)
            self._still_since = math.inf
        elif self._still_since == math.inf:
            self._still_since = t
        elif t - self._still_since >= self.config.blocked_after_s:
            waits.update(self._around(me, others) if to_refuge
                         else self._just_ahead(me, others))
        if decision != "go" and self._waiting_since is None:
            self._waiting_since = t
        self.waits_for = tuple(sorted(waits))
        if decision != self._mode or (decision == "refuge" and reason != self._reason):
            self._start(t, decision, reason, goal)
        return self._mode

    def evacuate(self, t: float, away_from: Mapping[str, Intent]) -> bool:
        """Go to a refuge clear of ``away_from``'s paths (the dispatcher breaks a deadlock,
        or moves an AGV that finds no route); False if none is within reach."""
        me = self.intent(t)
        goal = self._refuge(me, list(away_from.values()))
        if goal is None:
            return False
        self._start(t, "refuge", "sent to a refuge clear of " + ", ".join(sorted(away_from))
                    if away_from else "sent to a refuge", goal)
        self._evacuating_until = t + self.config.evacuation_s
        return True

    def _evacuating(self, t: float) -> bool:
        """Whether the AGV keeps to the refuge :meth:`evacuate` sent it to (not once it
        finds no way there: then the cycle must stay in the graph, so that the dispatcher
        sends another AGV of it)."""
        return (self._mode == "refuge" and t < self._evacuating_until
                and not self.controller.detour_failed)

    # ----------------------------------------------------------- the control
    def _going(self, reason: str) -> bool:
        """Whether the AGV is on its way to (or at) a refuge for ``reason`` already: it keeps
        that refuge (:meth:`update` starts a new one only for a new reason), and a search
        for another would be wasted."""
        return self._mode == "refuge" and self._reason == reason

    def _start(self, t: float, mode: Decision, reason: str,
               goal: tuple[float, float] | None) -> None:
        ctl = self.controller
        if mode != "go" and self._mode == "go":
            self.yields += 1
        self._mode, self._reason = mode, reason
        if mode == "go":
            ctl.release()
        elif mode == "hold":
            ctl.hold(reason)
        else:
            assert goal is not None
            ctl.detour(goal[0], goal[1], reason)

    def _refuge(self, me: Intent, away: list[Intent]) -> tuple[float, float] | None:
        """:func:`~agents.refuges.find_refuge` on this agent's map, clear of ``away``."""
        return find_refuge(self.tmap, self.config, me, away)

    def _stopping_distance(self) -> float:
        v = abs(self.controller.velocity[0])
        return v * v / (2 * self.config.decel_mps2) + v * self.config.period_s

    # ---------------------------------------------------------------- zones
    def _chain_ahead(self, me: Intent) -> tuple[list[tuple[str, int]], float]:
        """The first chain of zones along the path ahead, with directions, and how far
        (m along the path) its first zone begins."""
        if not self.tmap.zones or len(me.route) < 2:
            return [], math.inf
        lo = me.route.min(axis=0) - me.radius
        hi = me.route.max(axis=0) + me.radius
        near = [z for z in self.tmap.zones
                if (z.lo[0] <= hi[0] and lo[0] <= z.hi[0] and z.lo[1] <= hi[1]
                    and lo[1] <= z.hi[1])]
        if not near:
            return [], math.inf
        pts, s = _sample(me.route, 0.25)
        entries: list[tuple[float, float, ZoneGeometry, int]] = []
        for zone in near:
            inside = points_in_polygon(pts, zone.polygon, me.radius)
            if not inside.any():
                continue
            idx = np.flatnonzero(inside)
            a, b = idx[0], idx[-1]
            d = pts[b] - pts[a] if b > a else pts[min(b + 1, len(pts) - 1)] - pts[a]
            entries.append((float(s[a]), float(s[b]), zone, zone.direction_of(d[0], d[1])))
        entries.sort(key=lambda e: (e[0], e[2].name))
        chain: list[tuple[str, int]] = []
        end = -math.inf
        start = math.inf
        for s0, s1, zone, direction in entries:
            if chain and s0 - end > self.config.chain_gap_m:
                break
            if not chain:
                start = s0
            chain.append((zone.name, direction))
            end = max(end, s1)
        return chain, start

    def _left_zones(self, me: Intent, keep: set[str]) -> tuple[str, ...]:
        """The held zones (in site order) that ``me``'s footprint has left, but ``keep``."""
        if not self._held:
            return ()
        here = np.array([[me.x, me.y]])
        return tuple(zone.name for zone in self.tmap.zones
                     if zone.name in self._held and zone.name not in keep
                     and not points_in_polygon(here, zone.polygon, me.radius)[0])

    def _give_back(self, zones: Sequence[str], *, served: bool) -> None:
        """Forget ``zones``; tell the zone manager unless it was told already."""
        for name in zones:
            self._held.discard(name)
            if not served and self.leases is not None:
                self.leases.release(self.id, name)



def refuge_handler(agent: TrafficAgent, intents: Callable[[], Mapping[str, Intent]]
                   ) -> Callable[[Action, float], tuple[ActionStatus, str | None]]:
    """The ``goToRefuge`` instant action for ``agent``'s controller: leave for a refuge
    clear of the AGVs named by ``awayFrom``, as ``intents()`` (the last period's) shows
    them; FAILED when no refuge is within reach. Register it with
    ``controller.add_instant_handler(REFUGE_ACTION, ...)``."""
    def handle(action: Action, t: float) -> tuple[ActionStatus, str | None]:
        names = next((str(p.value) for p in action.action_parameters or ()
                      if p.key == "awayFrom"), "")
        known = intents()
        away = {n: known[n] for n in names.split(",") if n in known}
        if agent.evacuate(t, away):
            return ActionStatus.FINISHED, None
        return ActionStatus.FAILED, "no refuge within reach"
    return handle


# ------------------------------------------------------------------ geometry
def _sample(path: FloatArray, step: float) -> tuple[FloatArray, FloatArray]:
    """Points every ``step`` m along a polyline, with their arc lengths."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    s = np.arange(0.0, cum[-1] + 1e-9, step)
    x = np.interp(s, cum, path[:, 0])
    y = np.interp(s, cum, path[:, 1])
    return np.column_stack((x, y)), s
