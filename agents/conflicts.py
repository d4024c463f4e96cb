"""Conflicts between two AGVs' shared paths, and who goes first (m, s).

Another AGV's path coming within both footprints plus ``gap_m`` of one's own, at a
place too narrow for the two to pass (and not simply one following the other), is
a conflict. Rank decides it once, at its onset, for both sides alike
(:func:`fleet.traffic_rules.rank_key`), except where leases or goals decide it:
whoever holds a zone the other waits for goes first, then one standing on the
other's goal. :class:`ConflictRules` is mixed into
:class:`~agents.traffic.TrafficAgent`; it also says who blocks a standing AGV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from agents.traffic_kernel import closest_approach

if TYPE_CHECKING:
    from agents.traffic_model import FloatArray, Intent, TrafficConfig, TrafficMap

__all__ = ["ConflictRules", "Episode"]


@dataclass
class Episode:
    """One conflict with another AGV: who has the way, since when, when its geometry was
    last seen (s)."""

    winner: str
    since: float
    last_seen: float


class ConflictRules:
    """The conflict part of :class:`~agents.traffic.TrafficAgent` (a mixin: the agent's
    config, map, zones and conflict episodes)."""

    if TYPE_CHECKING:
        # what this part reads (and, for the episodes, sets) of the agent
        config: TrafficConfig
        tmap: TrafficMap
        _episodes: dict[str, Episode]
        _held: set[str]
        _wanted: frozenset[str]

        @property
        def id(self) -> str: ...

    def _conflict(self, me: Intent, peer: Intent, t: float
                  ) -> tuple[Literal["hold", "refuge"], float] | None:
        """None when ``peer`` is no conflict or I have the way; otherwise what I must do
        (hold short, or clear its way) and how far along my path the conflict is (m).

        A conflict ends ``clear_after_s`` after its geometry has gone, so that a yielding
        AGV does not start again the moment the winner's path moves off its own."""
        episode = self._episodes.get(peer.id)
        found = self._geometry(me, peer)
        if found is None:
            if episode is None or t - episode.last_seen >= self.config.clear_after_s:
                self._episodes.pop(peer.id, None)
                return None
            where_s = math.inf
        else:
            where_s = found
        if episode is None:
            episode = self._episodes[peer.id] = Episode(self._first(me, peer), t, t)
        if found is not None:
            episode.last_seen = t
        # rank decides once, but leases always: whoever holds a zone the other waits for
        # goes first; then one standing on the other's goal leaves first, busy or idle (a
        # drop makes it idle while it still dwells there: the other coming on meanwhile
        # wedges both in the station's bay); an idle AGV otherwise always gives way
        if peer.zones_held & self._wanted:
            episode.winner = peer.id
        elif self._held & peer.zones_wanted:
            episode.winner = self.id
        elif (on_goal := self._goal_stander(me, peer)) is not None:
            episode.winner = on_goal
        elif not peer.active:
            episode.winner = self.id
        if episode.winner == self.id and peer.no_refuge and peer.yielding_to == self.id and \
                peer.active:
            episode.winner = peer.id           # it cannot clear my way: I give way instead
        elif episode.winner == peer.id and peer.yielding_to == self.id and not (
                peer.zones_held & self._wanted):
            # each yields to the other (their episodes began at different times, with other
            # ranks): decide again from this period's intents, which both sides see alike
            episode.winner = self._first(me, peer)
        if episode.winner == self.id:
            return None
        if self._in_route_of(me, peer) or (peer.active and len(peer.path) < 2
                                           and self._near(me, peer)):
            # (it finds no way out while I stand close around it: make room)
            return "refuge", 0.0
        if self._on_goal_of(peer, me):
            # hold back far enough for it to come out past me: held only 1 m short of it,
            # the next AGV for a station's bay stands in the bay's mouth and walls it in
            where_s -= 2.0 * (me.radius + peer.radius) + self.config.gap_m
        return "hold", where_s

    def _first(self, me: Intent, peer: Intent) -> str:
        """Who of the two goes first: the one that stands on the other's goal (it has to
        leave before the other can arrive: a docked AGV and the next one for its dock),
        otherwise the higher rank. Both sides decide alike from the same two intents."""
        on_goal = self._goal_stander(me, peer)
        if on_goal is not None:
            return on_goal
        return me.id if me.rank < peer.rank else peer.id

    def _goal_stander(self, me: Intent, peer: Intent) -> str | None:
        """The one of the two that stands on the other's goal, or None: neither, or each
        on the other's (two AGVs swapping places; rank decides that)."""
        peer_on_mine, me_on_peers = self._on_goal_of(peer, me), self._on_goal_of(me, peer)
        if peer_on_mine == me_on_peers:
            return None
        return peer.id if peer_on_mine else me.id

    def _on_goal_of(self, stander: Intent, mover: Intent) -> bool:
        """Whether ``stander`` stands where ``mover``'s route ends, that route ending at its
        goal (shorter than ``route_m``): so close that the two footprints would overlap
        with the mover there. (With the traffic gap on top, a neighbour parked a little
        off its own spot, along an overflow strip, would count as standing on the next
        spot.)"""
        route = mover.route
        if len(route) < 2:
            return False
        end = route[-1]
        if math.hypot(stander.x - end[0], stander.y - end[1]) >= (
                stander.radius + mover.radius):
            return False
        return float(np.hypot(*np.diff(route, axis=0).T).sum()) < self.config.route_m - 1e-6

    def _in_route_of(self, me: Intent, peer: Intent) -> bool:
        """Whether I stand where ``peer`` is about to drive."""
        theirs = peer.route if len(peer.route) >= 2 else np.array([[peer.x, peer.y]])
        close = closest_approach(np.array([[me.x, me.y]]), theirs)
        return close is not None and close[0] < me.radius + peer.radius + self.config.gap_m

    def _geometry(self, me: Intent, peer: Intent) -> float | None:
        """How far along my path (m) the peer's path conflicts with mine, or None: too far
        apart, room to pass there, or one following the other."""
        reach = self.config.lookahead_m * 2 + me.radius + peer.radius + 2.0
        if math.hypot(peer.x - me.x, peer.y - me.y) > reach:
            return None
        if self._on_goal_of(peer, me):
            # it stands where I am to stop: no room to pass there, however wide the floor
            # (a station's bay takes two AGVs side by side, but not two on one spot)
            at = closest_approach(me.path, np.array([[peer.x, peer.y]]))
            return at[1] if at is not None else 0.0
        room = me.radius + peer.radius + self.config.gap_m
        a, b = me.box, peer.box
        if (a[0] - b[2] >= room or b[0] - a[2] >= room or a[1] - b[3] >= room
                or b[1] - a[3] >= room):
            return None     # the boxes are this far apart: so are the paths
        theirs = peer.path if len(peer.path) >= 2 else np.array([[peer.x, peer.y]])
        close = closest_approach(me.path, theirs)
        if close is None or close[0] >= room or not self._narrow(close[3], me, peer) or (
                len(peer.path) >= 2 and _following(close[4], close[5])):
            return None
        return close[1]

    def _narrow(self, point: FloatArray, me: Intent, peer: Intent) -> bool:
        """Whether two AGVs could not pass each other side by side at ``point``."""
        return self.tmap.half_width_at(float(point[0]), float(point[1])) < (
            me.radius + peer.radius + self.config.gap_m / 2)

    def _blocking_whom(self, me: Intent, others: list[Intent]) -> Intent | None:
        """The active AGV whose route I (without an order) block where it cannot pass me:
        where the floor is too narrow, or at its end (I stand on its goal)."""
        here = np.array([[me.x, me.y]])
        for peer in others:
            if not peer.active or len(peer.route) < 2 or math.hypot(
                    peer.x - me.x, peer.y - me.y) > self.config.route_m + 2 * me.radius:
                continue
            close = closest_approach(here, peer.route)
            if (close is not None and close[0] < me.radius + peer.radius + self.config.gap_m
                    and (self._narrow(close[3], me, peer) or self._on_goal_of(me, peer))):
                return peer
        return None

    def _near(self, me: Intent, peer: Intent) -> bool:
        """Whether ``peer``'s footprint is within ``ring_m`` of mine."""
        return math.hypot(peer.x - me.x, peer.y - me.y) < (
            me.radius + peer.radius + self.config.ring_m)

    def _around(self, me: Intent, others: list[Intent]) -> set[str]:
        """The AGVs within ``ring_m`` of my footprint."""
        return {peer.id for peer in others if self._near(me, peer)}

    def _just_ahead(self, me: Intent, others: list[Intent]) -> set[str]:
        """The AGVs that block a standing AGV: those just ahead along its path; with no
        path at all (its planner finds none: the others wall it in, or stand on its goal)
        every AGV close around it, so that the wait-for graph sees the ring."""
        near = self._around(me, others)
        if len(me.path) < 2:
            return near
        heading = me.path[1] - me.path[0]
        norm = float(np.hypot(*heading))
        if norm < 1e-9:
            return near
        hx, hy = heading / norm
        return {peer.id for peer in others if peer.id in near
                and math.hypot(peer.x - me.x, peer.y - me.y) < me.radius + peer.radius + 1.0
                and (peer.x - me.x) * hx + (peer.y - me.y) * hy > 0}


def _following(da: FloatArray, db: FloatArray) -> bool:
    """Two AGVs going the same way (one behind the other) are no conflict."""
    return float(da @ db) > 0.7
