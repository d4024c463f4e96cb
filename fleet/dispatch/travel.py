"""Travel distances and times over the real grid, from cached per-station distance fields.

The dispatcher asks "how long from this AGV to that station" many times per
round. Every destination is a station, so one Dijkstra field per station
cell (:func:`planner.distance_field.distance_field`) answers every such
question by a lookup; fields are computed on first use and kept.

Travel time. A vehicle accelerating at ``a`` to a cruise speed ``v`` and
braking at ``a`` covers ``d`` metres in ``d / v + v / a`` seconds when
``d >= v^2 / a``, and in ``2 sqrt(d / a)`` when it never reaches ``v``. The
default cruise speed is 1.2 m/s, 0.6 x an AGV's vmax of 2 m/s: AGVs
slow down for the turns of a grid path (wmax 0.7 rad/s), in one-lane aisles,
near people and other AGVs (DWA), so the mean speed over a route is well
below vmax. The default acceleration is the AGVs' linear acceleration limit,
0.4 m/s^2. Both are
keyword arguments so that a site (or a calibration from the simulator) can
set them.

Cells are (x, y) = (column, row) on the grid the fields are computed on;
give the dispatcher's map inflated by the AGV radius so that distances are
ones an AGV can drive.

Example::

    travel = TravelCache(grid.inflate(0.45))
    seconds = travel.travel_time_s(agv_cell, station_cell)   # inf if unreachable
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable, Sequence
from typing import Protocol

import numpy as np
import numpy.typing as npt

from planner.distance_field import distance_field
from planner.grid import GridMap

__all__ = [
    "DEFAULT_ACCELERATION",
    "DEFAULT_CRUISE_SPEED",
    "Cell",
    "TravelCache",
    "TravelModel",
    "travel_time_for_distance",
    "travel_times_for_distances",
]

Cell = tuple[int, int]
_F64 = npt.NDArray[np.float64]

DEFAULT_CRUISE_SPEED = 1.2   # m/s: 0.6 x vmax (2 m/s), for turns, narrow aisles and DWA
DEFAULT_ACCELERATION = 0.4   # m/s^2: the AGVs' linear acceleration limit


class TravelModel(Protocol):
    """What assignment needs to know about travel; :class:`TravelCache` is one.

    ``station`` is always a station cell (a destination whose field may be
    cached); ``src`` is any cell.
    """

    def leg(self, src: Cell, station: Cell) -> tuple[float, float]:
        """(grid path length m, expected driving time s) from ``src`` to ``station``;
        both ``inf`` when no path exists."""
        ...

    def legs(self, srcs: Sequence[Cell] | npt.NDArray[np.int64],
             station: Cell) -> tuple[_F64, _F64]:
        """:meth:`leg` from many cells (or an (N, 2) array of them) to one station:
        (metres, seconds) arrays."""
        ...


def travel_time_for_distance(distance_m: float, *, cruise_speed: float = DEFAULT_CRUISE_SPEED,
                             acceleration: float = DEFAULT_ACCELERATION) -> float:
    """Seconds to drive ``distance_m`` from rest to rest (trapezoidal speed profile)."""
    if not distance_m > 0.0:
        return 0.0
    if math.isinf(distance_m):
        return math.inf
    if distance_m >= cruise_speed * cruise_speed / acceleration:
        return distance_m / cruise_speed + cruise_speed / acceleration
    return 2.0 * math.sqrt(distance_m / acceleration)


def travel_times_for_distances(distances_m: npt.ArrayLike, *,
                               cruise_speed: float = DEFAULT_CRUISE_SPEED,
                               acceleration: float = DEFAULT_ACCELERATION) -> _F64:
    """:func:`travel_time_for_distance` over an array (inf stays inf)."""
    d = np.maximum(np.asarray(distances_m, dtype=np.float64), 0.0)
    with np.errstate(invalid="ignore"):
        cruise = d / cruise_speed + cruise_speed / acceleration
        short = 2.0 * np.sqrt(d / acceleration)
    out: _F64 = np.where(d >= cruise_speed * cruise_speed / acceleration, cruise, short)
    out[d == 0.0] = 0.0
    return out


class TravelCache:
    """Distance fields per station cell, computed once, and travel times from them.

    Thread-safe: a field is computed under a lock the first time it is asked
    for; lookups of a cached field take no lock. Fields are read-only arrays
    of ``grid.width x grid.height`` float64 (about 0.5 MB for the 80 x 50 m
    site at 0.25 m).

    Args:
        grid: the map travel is over (inflated for the AGV footprint).
        cruise_speed: mean speed over a route, m/s.
        acceleration: for the start and stop, m/s^2.
        snap_radius_cells: a source cell that is blocked on ``grid`` (an AGV
            whose centre drifted into the inflated margin) is measured from
            the best free cell within this many cells, plus the straight
            offset to it.
    """

    def __init__(self, grid: GridMap, *, cruise_speed: float = DEFAULT_CRUISE_SPEED,
                 acceleration: float = DEFAULT_ACCELERATION, snap_radius_cells: int = 2) -> None:
        if not (math.isfinite(cruise_speed) and cruise_speed > 0):
            raise ValueError(f"cruise_speed must be a positive speed in m/s, got {cruise_speed}")
        if not (math.isfinite(acceleration) and acceleration > 0):
            raise ValueError(f"acceleration must be positive m/s^2, got {acceleration}")
        if snap_radius_cells < 0:
            raise ValueError(f"snap_radius_cells must be >= 0, got {snap_radius_cells}")
        self.grid = grid
        self.cruise_speed = float(cruise_speed)
        self.acceleration = float(acceleration)
        self.snap_radius_cells = int(snap_radius_cells)
        self._fields: dict[Cell, npt.NDArray[np.float64]] = {}
        self._lock = threading.Lock()

    def field(self, station: Cell) -> npt.NDArray[np.float64]:
        """The distance field (m) from ``station``; raises InvalidEndpointError if it is
        off the map or blocked (a site whose station is inside a wall)."""
        key = (int(station[0]), int(station[1]))
        cached = self._fields.get(key)
        if cached is not None:
            return cached
        with self._lock:
            cached = self._fields.get(key)
            if cached is None:
                cached = distance_field(self.grid, key)
                self._fields[key] = cached
            return cached

    def precompute(self, stations: Iterable[Cell]) -> None:
        """Compute the fields of ``stations`` now (at start-up, not in the first round)."""
        for station in stations:
            self.field(station)

    def __len__(self) -> int:
        return len(self._fields)

    def distance_m(self, src: Cell, station: Cell) -> float:
        """Grid path length (m) from ``src`` to ``station``; inf if unreachable."""
        field_ = self.field(station)
        x, y = int(src[0]), int(src[1])
        if self.grid.in_bounds(x, y) and math.isfinite(field_[y, x]):
            return float(field_[y, x])
        return self._snapped(field_, x, y)

    def _snapped(self, field_: npt.NDArray[np.float64], x: int, y: int) -> float:
        r = self.snap_radius_cells
        x0, x1 = max(x - r, 0), min(x + r + 1, self.grid.width)
        y0, y1 = max(y - r, 0), min(y + r + 1, self.grid.height)
        if x0 >= x1 or y0 >= y1:
            return math.inf
        window = field_[y0:y1, x0:x1]
        ys, xs = np.mgrid[y0:y1, x0:x1]
        offset = np.hypot(xs - x, ys - y) * self.grid.resolution
        best = float(np.min(window + offset))
        return best

    def travel_time_s(self, src: Cell, station: Cell) -> float:
        """Expected driving time (s) from ``src`` to ``station``; inf if unreachable."""
        return self.leg(src, station)[1]

    def leg(self, src: Cell, station: Cell) -> tuple[float, float]:
        """(distance m, travel time s) from ``src`` to ``station``: :class:`TravelModel`."""
        d = self.distance_m(src, station)
        return d, travel_time_for_distance(d, cruise_speed=self.cruise_speed,
                                           acceleration=self.acceleration)

    def legs(self, srcs: Sequence[Cell] | npt.NDArray[np.int64],
             station: Cell) -> tuple[_F64, _F64]:
        """(metres, seconds) arrays from each of ``srcs`` to ``station``, in one lookup."""
        field_ = self.field(station)
        xy = np.asarray(srcs, dtype=np.int64).reshape(-1, 2)
        xs, ys = xy[:, 0], xy[:, 1]
        inside = (xs >= 0) & (xs < self.grid.width) & (ys >= 0) & (ys < self.grid.height)
        dist = np.full(len(xy), np.inf)
        dist[inside] = field_[ys[inside], xs[inside]]
        for i in np.flatnonzero(~np.isfinite(dist)):
            dist[i] = self._snapped(field_, int(xs[i]), int(ys[i]))
        return dist, travel_times_for_distances(dist, cruise_speed=self.cruise_speed,
                                                acceleration=self.acceleration)

    def nearest(self, src: Cell, candidates: Iterable[Cell]) -> tuple[Cell, float] | None:
        """The reachable candidate station nearest to ``src`` and its distance (m).

        Ties go to the first candidate given; None if none is reachable. For
        "the nearest free charger" or "the nearest parking place".
        """
        best: tuple[Cell, float] | None = None
        for cand in candidates:
            d = self.distance_m(src, cand)
            if math.isfinite(d) and (best is None or d < best[1]):
                best = (cand, d)
        return best
