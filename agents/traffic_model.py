"""What the traffic layer of an agent works with: its configuration, the site's traffic map
on the planning grid, and an AGV's intent as it shares it with the others. Apart from
:mod:`agents.traffic` so that the conflict rules and the refuge search take these types
without importing the traffic agent (:mod:`agents.traffic` exports them as before).

Units: metres, seconds of site time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Protocol

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from fleet.site import Site
from fleet.traffic_rules import Rank, ZoneGeometry
from planner.grid import GridMap

__all__ = ["FloatArray", "Intent", "LeaseClient", "TrafficConfig", "TrafficMap"]

FloatArray = npt.NDArray[np.float64]



@dataclass(frozen=True)
class TrafficConfig:
    """The traffic layer's distances (m) and times (s)."""

    period_s: float = 0.5          # how often an agent re-evaluates
    lookahead_m: float = 8.0       # how far ahead along its path an agent looks
    route_m: float = 25.0          # how much of its path it shares for others to keep clear of
    gap_m: float = 0.3             # extra room between two footprints
    chain_gap_m: float = 2.0       # zones closer than this along a path form one chain
    stop_margin_m: float = 1.0     # stop this far before a zone or a conflict
    blocked_after_s: float = 5.0   # standing this long with somewhere to go is being blocked
    refuge_radius_m: float = 15.0  # how far a refuge may be (path length)
    narrow_penalty_m: float = 10.0  # a refuge where others cannot pass counts this much farther
    decel_mps2: float = 0.4        # to know when to stop (the AGVs' braking)
    clear_after_s: float = 2.0     # a conflict ends this long after its geometry has gone
    ring_m: float = 1.5            # a pathless AGV is blocked by those this close (gap)
    evacuation_s: float = 20.0     # a deadlock's refuge is kept this long, whatever else
    # no refuge this close to a walkway's end, where people stop: they wait there for an
    # AGV in their way, and the AGV, its way out full of people, walls itself in
    people_stop_m: float = 1.5

    def __post_init__(self) -> None:
        if not 0.0 < self.lookahead_m <= self.route_m:
            raise ValueError(f"TrafficConfig: need 0 < lookahead_m <= route_m (the route "
                             f"shared holds the path looked along), got lookahead_m "
                             f"{self.lookahead_m}, route_m {self.route_m}")


class LeaseClient(Protocol):
    """The zone manager as an agent reaches it (in process: the manager itself)."""

    def request(self, agv_id: str, zones: Sequence[tuple[str, int]], *, rank: Rank,
                at: float) -> bool: ...

    def release(self, agv_id: str, zone: str) -> None: ...


@dataclass(frozen=True, eq=False)
class TrafficMap:
    """What every agent of a site shares for traffic: the planning grid (inflated by the
    footprint), a corridor half-width field (m: how far the nearest wall is from the
    middle of the passage around each cell) and the zones."""

    plan_grid: GridMap
    width: FloatArray
    zones: tuple[ZoneGeometry, ...]
    people_stops: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))

    @classmethod
    def build(cls, static_grid: GridMap, plan_grid: GridMap,
              zones: Sequence[ZoneGeometry] = (), *, window_m: float = 1.0,
              people_stops: npt.ArrayLike = ()) -> TrafficMap:
        """Half-widths from the static map's clearance, maximised over ``window_m`` around;
        ``people_stops`` (M, 2) m are where people stop (no refuge near them)."""
        size = max(1, round(2 * window_m / static_grid.resolution) | 1)
        width = ndimage.maximum_filter(np.asarray(static_grid.clearance), size=size,
                                       mode="constant", cval=0.0)
        width.setflags(write=False)
        stops = np.array(people_stops, dtype=np.float64).reshape(-1, 2)
        stops.setflags(write=False)
        return cls(plan_grid, width, tuple(zones), stops)

    @classmethod
    def of_site(cls, site: Site, plan_grid: GridMap) -> TrafficMap:
        """The traffic map of ``site`` for AGVs that plan on ``plan_grid`` (the known map's
        inflated grid), with the site's zones in site order and its walkways' ends (where
        people pause) as the people's stops."""
        ends = [line[i] for line in site.walkway_lines() for i in (0, -1)]
        return cls.build(site.grid, plan_grid, [ZoneGeometry.of(z) for z in site.spec.zones],
                         people_stops=np.unique(np.array(ends).reshape(-1, 2), axis=0))

    def half_width_at(self, x: float, y: float) -> float:
        """The corridor half-width (m) around a point; 0 off the map."""
        cx, cy = self.plan_grid.world_to_cell(x, y)
        if not self.plan_grid.in_bounds(cx, cy):
            return 0.0
        return float(self.width[cy, cx])


@dataclass(frozen=True)
class Intent:
    """What one AGV shares of itself for traffic.

    ``path`` (K, 2) m starts at the AGV and runs ``lookahead_m`` along its plan
    (empty: it drives nowhere), ``route`` the same for ``route_m`` (what a
    yielding AGV keeps clear of); ``rank`` as :func:`fleet.traffic_rules.rank_key`;
    ``active`` whether it has an order to drive; ``no_refuge`` that it must
    yield but cannot clear the way.
    """

    id: str
    x: float
    y: float
    radius: float
    path: FloatArray
    route: FloatArray
    rank: Rank
    active: bool
    yielding_to: str | None = None
    no_refuge: bool = False
    zones_held: frozenset[str] = frozenset()
    zones_wanted: frozenset[str] = frozenset()

    @cached_property
    def box(self) -> tuple[float, float, float, float]:
        """The bounding box of ``path`` (of the position without one: what a conflict check
        takes for a path of fewer than two points): x0, y0, x1, y1 m."""
        if len(self.path) < 2:
            return (self.x, self.y, self.x, self.y)
        lo, hi = self.path.min(axis=0), self.path.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
