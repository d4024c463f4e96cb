"""Refuges: where a yielding AGV waits out of the others' way (m).

A refuge is the nearest reachable free point, by path length on the planning grid,
clear of the routes and positions of the AGVs it makes way for, outside zones and
away from where people stop (:func:`find_refuge`). The traffic layer
(:class:`~agents.traffic.TrafficAgent`) sends its controller there.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from agents.traffic_kernel import far_from_polyline
from fleet.polygon_kernel import points_in_polygon
from planner.distance_field import distance_field
from planner.grid import GridMap

if TYPE_CHECKING:
    from agents.traffic_model import Intent, TrafficConfig, TrafficMap

__all__ = ["find_refuge"]


def find_refuge(tmap: TrafficMap, config: TrafficConfig, me: Intent,
                away: list[Intent]) -> tuple[float, float] | None:
    """The nearest reachable free point (by path length, within ``refuge_radius_m``)
    clear of every ``away`` AGV's route and position, outside zones and at least
    ``people_stop_m`` from where people stop; a point in a passage too narrow for others
    to pass counts ``narrow_penalty_m`` farther."""
    grid = tmap.plan_grid
    res = grid.resolution
    start = grid.world_to_cell(me.x, me.y)
    if not grid.in_bounds(*start):
        return None
    # work in a window around the AGV: a refuge is never farther than the radius
    span = math.ceil((config.refuge_radius_m + 1.0) / res)
    x0, y0 = max(start[0] - span, 0), max(start[1] - span, 0)
    x1, y1 = min(start[0] + span + 1, grid.width), min(start[1] + span + 1, grid.height)
    blocked = np.array(grid.blocked[y0:y1, x0:x1], copy=True)
    ys, xs = np.indices(blocked.shape)
    cx = np.asarray((xs + x0 + 0.5) * res + grid.origin[0], dtype=np.float64)
    cy = np.asarray((ys + y0 + 0.5) * res + grid.origin[1], dtype=np.float64)
    # the others' footprints are walls for the way there
    for peer in away:
        blocked |= np.hypot(cx - peer.x, cy - peer.y) < me.radius + peer.radius
    blocked[start[1] - y0, start[0] - x0] = False
    window = GridMap.from_blocked(blocked, resolution=res, origin=(0.0, 0.0, 0.0))
    dist = distance_field(window, (start[0] - x0, start[1] - y0))
    ok = np.isfinite(dist) & (dist <= config.refuge_radius_m)
    # the clearance tests only for the cells within reach (a fraction of the window)
    candidates = np.flatnonzero(ok)
    px, py = cx.ravel()[candidates], cy.ravel()[candidates]
    keep = np.ones(len(candidates), dtype=bool)
    room = me.radius + config.gap_m
    for peer in away:
        pts = peer.route if len(peer.route) >= 2 else np.array([[peer.x, peer.y]])
        keep &= far_from_polyline(px, py, pts, room + peer.radius)
    for sx, sy in tmap.people_stops:
        keep &= np.hypot(px - sx, py - sy) >= config.people_stop_m
    for zone in tmap.zones:
        box = (keep & (px >= zone.lo[0] - me.radius) & (px <= zone.hi[0] + me.radius)
               & (py >= zone.lo[1] - me.radius) & (py <= zone.hi[1] + me.radius))
        if box.any():
            idx = np.flatnonzero(box)
            inside = points_in_polygon(np.column_stack((px[idx], py[idx])),
                                       zone.polygon, me.radius)
            keep[idx[inside]] = False
    ok.ravel()[candidates[~keep]] = False
    if not keep.any():
        return None
    narrow = tmap.width[y0:y1, x0:x1] < 2 * me.radius + config.gap_m / 2
    cost = np.where(ok, dist + np.where(narrow, config.narrow_penalty_m, 0.0), np.inf)
    k = int(np.argmin(cost))
    gy, gx = divmod(k, x1 - x0)
    return grid.cell_to_world(gx + x0, gy + y0)
