"""Path smoothing after Sang et al. (2024, section 2.4): prune, shortcut, cut corners.

Three steps on the cells an A* search returned (continuous cell coordinates,
cell centres at integers):

1. drop collinear nodes: only the start, the goal and the turning points stay;
2. shortcut by line of sight: from each kept node, jump to the farthest
   following node it sees (a corner-safe trace, :mod:`planner.line_of_sight`);
3. midpoint refinement (S-C-G): for each corner C between its neighbours S
   and G, replace C by the midpoints of SC and CG when the segment joining
   them is clear. Waypoints may so leave cell centres.

Every replacement swaps a polyline for a chord of it (triangle inequality), so
the result is never longer than the input; the first and last points are kept
exactly. A new segment is accepted only with line of sight, and the pieces of
old segments that remain were clear already, so a path whose own steps touch
no obstacle (a ``strict``-corner A* path) gives a smoothed path that touches
none either. Steps of an ``allow``-corner path that graze an obstacle vertex
may remain where no shortcut replaces them.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np
import numpy.typing as npt

from planner.grid import GridMap
from planner.line_of_sight import segment_checker

__all__ = ["drop_collinear", "smooth_path"]

_Clear = Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64]], bool]


def drop_collinear(points: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The points without those that lie on the straight line through their neighbours
    (and without repeats); first and last kept. Returns (M, 2) float64."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    if len(pts) <= 2:
        return pts.copy()
    kept: npt.NDArray[np.float64] = _drop_collinear(pts)
    return kept


@numba.njit(cache=True)
def _drop_collinear(pts: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """:func:`drop_collinear` of three or more points (compiled: it runs over every cell
    of every path an agent plans)."""
    n = pts.shape[0]
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    m = 1
    for k in range(1, n - 1):
        last = keep[m - 1]
        d1x, d1y = pts[k, 0] - pts[last, 0], pts[k, 1] - pts[last, 1]
        d2x, d2y = pts[k + 1, 0] - pts[k, 0], pts[k + 1, 1] - pts[k, 1]
        if d1x == 0.0 and d1y == 0.0:
            continue                               # a repeat of the last kept point
        cross = d1x * d2y - d1y * d2x
        # collinear and onward (a reversal is a turn): scale-free test on the cross product
        if (abs(cross) <= 1e-12 * np.hypot(d1x, d1y) * max(np.hypot(d2x, d2y), 1e-300)
                and d1x * d2x + d1y * d2y >= 0.0):
            continue
        keep[m] = k
        m += 1
    end = n - 1
    if m > 1 and pts[end, 0] == pts[keep[m - 1], 0] and pts[end, 1] == pts[keep[m - 1], 1]:
        m -= 1
    keep[m] = end
    return pts[keep[:m + 1]]


def smooth_path(grid: GridMap, cells: npt.ArrayLike, *, shortcut: bool = True,
                refine: bool = True) -> npt.NDArray[np.float64]:
    """Smoothed waypoints (M, 2) float64 in cell coordinates, start and goal kept.

    ``cells`` is (N, 2) cells (x, y) from start to goal, e.g.
    ``astar(...).cells``. ``shortcut`` and ``refine`` switch steps 2 and 3 off
    (step 1 always runs).

    Example: ``waypoints = smooth_path(grid, astar(grid, a, b).cells)``.
    """
    pts = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("a path needs at least one point")
    if not np.isfinite(pts).all():
        raise ValueError("path points must be finite")
    pts = drop_collinear(pts)
    if len(pts) <= 2:
        return pts
    clear = segment_checker(grid.blocked)
    if shortcut:
        pts = _shortcut(pts, clear)
    if refine:
        pts = _refine_corners(pts, clear)
    return pts


def _shortcut(pts: npt.NDArray[np.float64], clear: _Clear) -> npt.NDArray[np.float64]:
    out = [pts[0]]
    anchor = 0
    last = len(pts) - 1
    while anchor < last:
        j = anchor + 1
        # the farthest node in an unbroken run of visible ones
        while j < last and clear(pts[anchor], pts[j + 1]):
            j += 1
        out.append(pts[j])
        anchor = j
    return np.array(out)


def _refine_corners(pts: npt.NDArray[np.float64], clear: _Clear) -> npt.NDArray[np.float64]:
    out = [pts[0]]
    for k in range(1, len(pts) - 1):
        s, c, g = out[-1], pts[k], pts[k + 1]
        m1, m2 = (s + c) / 2.0, (c + g) / 2.0
        if clear(m1, m2):
            out.extend((m1, m2))          # S-M1 and M2-G lie on old, clear segments
        else:
            out.append(c)
    out.append(pts[-1])
    return drop_collinear(np.array(out))
