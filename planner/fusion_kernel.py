"""Compiled geometry of the fusion planner's control period: path, clearance and obstacles.

Called only through :mod:`planner.fusion` (and :mod:`planner.obstacle_memory`), which
validate their inputs: these run every period for every AGV, where numpy's call
overhead on arrays of a few elements would cost more than the arithmetic.

Layouts: a path is (M, 2) float64 waypoints (m); obstacles are the DWA's (N, 5) rows
x, y, vx, vy, radius (m, m/s); discs are (D, 3) rows x, y, radius (m); a clearance
field is the DWA's padded field (:class:`planner.dwa.DwaMap`) with its geometry
(origin x, y m, cos and sin of its yaw, resolution m).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from planner.dwa_kernel import bilinear_padded
from planner.kinematics import wrap_angle_jit

__all__ = [
    "agile_speed",
    "clearance_at",
    "crossing_speed",
    "curve_point",
    "curve_point_from",
    "curve_speed",
    "first_blocking",
    "gap_when_standing",
    "nearest_gap",
    "nearest_hidden",
    "nearest_on_curve",
    "polyline_distance",
    "segment_clear",
    "speed_profile",
    "stamp_discs",
    "stand_speed",
    "suffix_lengths",
    "threatened",
    "visible",
    "yielding_stand_speed",
]

FloatArray = npt.NDArray[np.float64]

# a straight segment's clearance is sampled this often (m)
_SEGMENT_STEP_M = 0.1


@numba.njit(cache=True, error_model="numpy")
def clearance_at(padded: FloatArray, ox: float, oy: float, c: float, s: float, res: float,
                 x: float, y: float) -> float:
    """Bilinear clearance (m) at a map-frame point from a padded field; 0 off the map.

    The same sample as :meth:`planner.grid.GridMap.clearance_at` on the unpadded field.
    """
    dx = x - ox
    dy = y - oy
    out: float = bilinear_padded(padded, (c * dx + s * dy) / res - 0.5,
                                 (-s * dx + c * dy) / res - 0.5)
    return out


@numba.njit(cache=True, error_model="numpy")
def segment_clear(padded: FloatArray, ox: float, oy: float, c: float, s: float, res: float,
                  ax: float, ay: float, bx: float, by: float, need: float,
                  discs: FloatArray) -> bool:
    """Whether the straight way a -> b keeps ``need`` metres from the walls (the field,
    sampled every 0.1 m, ends included) and from every disc's edge."""
    length = math.hypot(bx - ax, by - ay)
    n = max(2, math.ceil(length / _SEGMENT_STEP_M) + 1)
    for i in range(n):
        u = i / (n - 1)
        x = ax + (bx - ax) * u
        y = ay + (by - ay) * u
        if clearance_at(padded, ox, oy, c, s, res, x, y) < need:
            return False
        for d in range(discs.shape[0]):
            if math.hypot(x - discs[d, 0], y - discs[d, 1]) - discs[d, 2] < need:
                return False
    return True


@numba.njit(cache=True, error_model="numpy")
def suffix_lengths(path: FloatArray) -> FloatArray:
    """``out[i]``: length (m) along the path from waypoint i to the last."""
    m = path.shape[0]
    out = np.zeros(m)
    for i in range(m - 2, -1, -1):
        out[i] = out[i + 1] + math.hypot(path[i + 1, 0] - path[i, 0],
                                         path[i + 1, 1] - path[i, 1])
    return out


@numba.njit(cache=True, error_model="numpy", inline="always")
def _to_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    abx = bx - ax
    aby = by - ay
    den = max(abx * abx + aby * aby, 1e-12)
    u = min(max(((px - ax) * abx + (py - ay) * aby) / den, 0.0), 1.0)
    return math.hypot(px - ax - u * abx, py - ay - u * aby)


@numba.njit(cache=True, error_model="numpy")
def polyline_distance(px: float, py: float, path: FloatArray, first: int, last: int) -> float:
    """Distance (m) from (px, py) to the segments path[i] -> path[i + 1], first <= i < last;
    inf if there are none."""
    best = np.inf
    for i in range(max(first, 0), min(last, path.shape[0] - 1)):
        best = min(best, _to_segment(px, py, path[i, 0], path[i, 1], path[i + 1, 0],
                                     path[i + 1, 1]))
    return best


@numba.njit(cache=True, error_model="numpy")
def first_blocking(x: float, y: float, path: FloatArray, index: int, obstacles: FloatArray,
                   slow_mps: float, lookahead_m: float, own_radius: float,
                   known: FloatArray, known_m: float) -> int:
    """The first obstacle (row index) no faster than ``slow_mps`` whose disc plus
    ``own_radius`` overlaps the way ahead, or -1.

    The way ahead runs from (x, y) through path[index], path[index + 1], ...: every
    segment that starts within ``lookahead_m`` of (x, y) along it (at least one).
    An obstacle within ``known_m`` of one of the ``known`` discs (x, y, radius rows:
    what the path was planned round already) does not count.
    """
    m = path.shape[0]
    for o in range(obstacles.shape[0]):
        if math.hypot(obstacles[o, 2], obstacles[o, 3]) > slow_mps:
            continue
        planned_round = False
        for k in range(known.shape[0]):
            if math.hypot(obstacles[o, 0] - known[k, 0], obstacles[o, 1] - known[k, 1]) \
                    <= known_m:
                planned_round = True
                break
        if planned_round:
            continue
        ox = obstacles[o, 0]
        oy = obstacles[o, 1]
        reach = obstacles[o, 4] + own_radius
        ax = x
        ay = y
        along = 0.0
        for i in range(index, m):
            bx = path[i, 0]
            by = path[i, 1]
            if _to_segment(ox, oy, ax, ay, bx, by) < reach:
                return o
            along += math.hypot(bx - ax, by - ay)
            if along >= lookahead_m:
                break
            ax = bx
            ay = by
    return -1


@numba.njit(cache=True, error_model="numpy")
def threatened(x: float, y: float, obstacles: FloatArray, horizon_s: float,
               reach_m: float, still_mps: float) -> bool:
    """Whether a moving obstacle, on its present velocity, comes within ``reach_m`` of its
    own edge of (x, y) over ``horizon_s``.

    Obstacles slower than ``still_mps`` do not count: what stands cannot come closer while
    an AGV turns on the spot (its footprint is a disc), and a person at rest beside an AGV
    by a wall would otherwise keep it from turning out of the wall's margin for good.
    """
    for o in range(obstacles.shape[0]):
        rx = obstacles[o, 0] - x
        ry = obstacles[o, 1] - y
        vx = obstacles[o, 2]
        vy = obstacles[o, 3]
        vv = vx * vx + vy * vy
        if vv < still_mps * still_mps:
            continue
        t = min(max(-(rx * vx + ry * vy) / vv, 0.0), horizon_s)
        if math.hypot(rx + vx * t, ry + vy * t) < obstacles[o, 4] + reach_m:
            return True
    return False


@numba.njit(cache=True, error_model="numpy")
def nearest_gap(x: float, y: float, obstacles: FloatArray) -> float:
    """Smallest distance (m) from (x, y) to an obstacle's edge; inf without obstacles."""
    best = np.inf
    for o in range(obstacles.shape[0]):
        best = min(best, math.hypot(obstacles[o, 0] - x, obstacles[o, 1] - y)
                   - obstacles[o, 4])
    return best


@numba.njit(cache=True, error_model="numpy")
def stamp_discs(blocked: npt.NDArray[np.bool_], discs: FloatArray) -> None:
    """Mark every cell whose centre lies inside a disc, in a window round each disc only.

    ``discs`` are in cell coordinates (cell centres at integers): x, y, radius in cells.
    """
    h = blocked.shape[0]
    w = blocked.shape[1]
    for d in range(discs.shape[0]):
        cx = discs[d, 0]
        cy = discs[d, 1]
        reach = discs[d, 2]
        x0 = max(math.floor(cx - reach), 0)
        x1 = min(math.ceil(cx + reach), w - 1)
        y0 = max(math.floor(cy - reach), 0)
        y1 = min(math.ceil(cy + reach), h - 1)
        for iy in range(y0, y1 + 1):
            for ix in range(x0, x1 + 1):
                if math.hypot(ix - cx, iy - cy) < reach:
                    blocked[iy, ix] = True


@numba.njit(cache=True, error_model="numpy")
def stand_speed(gap_m: float, oncoming_mps: float, brake_mps2: float,
                reaction_s: float) -> float:
    """The speed v (m/s) from which a vehicle stands within ``gap_m`` of an obstacle that
    comes at ``oncoming_mps`` meanwhile: ``v T + v^2 / 2a + u (T + v / a) = gap``; 0 when
    not even the reaction time fits, or without brakes (``brake_mps2`` <= 0)."""
    if gap_m <= oncoming_mps * reaction_s or brake_mps2 <= 0.0:
        return 0.0
    a = 1.0 / (2.0 * brake_mps2)
    b = reaction_s + oncoming_mps / brake_mps2
    c = oncoming_mps * reaction_s - gap_m
    return (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)


@numba.njit(cache=True, error_model="numpy")
def gap_when_standing(v0: float, gap_m: float, oncoming_mps: float, yield_m: float,
                      brake_mps2: float, reaction_s: float) -> float:
    """The gap (m) between an AGV and an obstacle when the AGV, braking from ``v0`` after
    ``reaction_s``, stands: the obstacle comes at ``oncoming_mps`` until the gap is
    ``yield_m``, then stops (a person who gives way to an AGV ahead; 0: never stops).

    The AGV's braking distance by time t is s(t); the gap closes by s(t) + u t until it
    is the yield gap (at t1), then by s(t) alone.
    """
    if brake_mps2 <= 0.0:
        return -np.inf if v0 > 0.0 else gap_m - oncoming_mps * 1e9
    tb = v0 / brake_mps2
    t_stop = reaction_s + tb
    d_stop = v0 * reaction_s + 0.5 * v0 * tb
    closing = gap_m - yield_m
    if closing <= 0.0:
        return gap_m - d_stop  # already within its yield gap: the obstacle stands
    if d_stop + oncoming_mps * t_stop < closing:
        return gap_m - d_stop - oncoming_mps * t_stop  # stands before it gives way
    rate = v0 + oncoming_mps
    if rate * reaction_s >= closing:
        s1 = v0 * closing / rate
    else:
        # (a / 2) tau^2 - rate tau + (closing - rate T) = 0, the smaller root
        disc = rate * rate - 2.0 * brake_mps2 * (closing - rate * reaction_s)
        tau = min((rate - math.sqrt(max(disc, 0.0))) / brake_mps2, tb)
        s1 = v0 * reaction_s + v0 * tau - 0.5 * brake_mps2 * tau * tau
    return yield_m - (d_stop - s1)


@numba.njit(cache=True, error_model="numpy")
def yielding_stand_speed(gap_m: float, oncoming_mps: float, yield_m: float, margin_m: float,
                         brake_mps2: float, reaction_s: float, top: float) -> float:
    """The largest speed (m/s, at most ``top``) from which the AGV stands at least
    ``margin_m`` from the obstacle of :func:`gap_when_standing` (by bisection: the gap at
    standing falls as the speed rises)."""
    if gap_when_standing(top, gap_m, oncoming_mps, yield_m, brake_mps2,
                         reaction_s) >= margin_m:
        return top
    if gap_when_standing(0.0, gap_m, oncoming_mps, yield_m, brake_mps2,
                         reaction_s) < margin_m:
        return 0.0
    lo = 0.0
    hi = top
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if gap_when_standing(mid, gap_m, oncoming_mps, yield_m, brake_mps2,
                             reaction_s) >= margin_m:
            lo = mid
        else:
            hi = mid
    return lo


@numba.njit(cache=True, error_model="numpy")
def agile_speed(x: float, y: float, th: float, obstacles: FloatArray, agility: FloatArray,
                own_radius: float, margin_m: float, yield_m: float, brake_mps2: float,
                reaction_s: float, top: float) -> float:
    """The top speed (m/s, at most ``top``) from which the AGV at (x, y) heading ``th``
    (rad) stands at least ``margin_m`` from every agile obstacle ahead of it setting off
    straight at it at its agility and stopping by itself ``yield_m`` from it
    (:func:`yielding_stand_speed` over the gap between the footprints).

    An agile obstacle whose centre lies behind the AGV's centre line across its heading
    sets no cap: driving forward only takes the AGV away from it (the distance between
    the centres grows), and a person standing close behind an AGV that the cap holds still
    waits for it to go (in a dead-end bay the two would stand face to face for good)."""
    c = math.cos(th)
    s = math.sin(th)
    cap = top
    for o in range(obstacles.shape[0]):
        if agility[o] <= 0.0:
            continue
        dx = obstacles[o, 0] - x
        dy = obstacles[o, 1] - y
        if dx * c + dy * s <= 0.0:
            continue
        gap = math.hypot(dx, dy) - obstacles[o, 4] - own_radius
        cap = min(cap, yielding_stand_speed(gap, agility[o], yield_m, margin_m, brake_mps2,
                                            reaction_s, cap))
    return cap


@numba.njit(cache=True, error_model="numpy")
def visible(blocked: npt.NDArray[np.bool_], ox: float, oy: float, res: float, ax: float,
            ay: float, bx: float, by: float) -> bool:
    """Whether the straight line a -> b (m) crosses no blocked cell of a yaw-free grid with
    origin (ox, oy) m, sampled every quarter cell (the end cells themselves excluded)."""
    n = max(1, math.ceil(4.0 * math.hypot(bx - ax, by - ay) / res))
    h = blocked.shape[0]
    w = blocked.shape[1]
    for i in range(1, n):
        u = i / n
        cx = math.floor((ax + (bx - ax) * u - ox) / res)
        cy = math.floor((ay + (by - ay) * u - oy) / res)
        if cx < 0 or cy < 0 or cx >= w or cy >= h or blocked[cy, cx]:
            return False
    return True


@numba.njit(cache=True, error_model="numpy")
def nearest_hidden(x: float, y: float, points: FloatArray, blocked: npt.NDArray[np.bool_],
                   ox: float, oy: float, res: float, range_m: float) -> float:
    """Distance (m) from (x, y) to the nearest of ``points`` within ``range_m`` that a wall
    hides from it (inf if none): where an unseen person could step out from."""
    best = np.inf
    r2 = range_m * range_m
    for i in range(points.shape[0]):
        dx = points[i, 0] - x
        dy = points[i, 1] - y
        d2 = dx * dx + dy * dy
        if d2 > r2 or d2 >= best * best:
            continue
        if not visible(blocked, ox, oy, res, x, y, points[i, 0], points[i, 1]):
            best = math.sqrt(d2)
    return best


@numba.njit(cache=True, error_model="numpy")
def speed_profile(step: FloatArray, radius: FloatArray, top: float, yaw_rate: float,
                  accel: float, creep: float) -> FloatArray:
    """The top speed (m/s) at each sample of a curve: ``v(s) = min(top, yaw_rate r(s))``
    (``r`` the radius of curvature, m; inf on a straight), then lowered by a backward
    pass so that the vehicle can brake at ``accel`` from each sample to the next:
    ``v(s) <= sqrt(v(s + ds)^2 + 2 accel ds)``. ``step[i]`` is the distance (m) from
    sample i to sample i + 1. Never below ``creep``. (The forward pass, accelerating
    from the present speed, is the DWA's dynamic window, every control period.)"""
    n = radius.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = min(top, max(yaw_rate * radius[i], creep))
    for i in range(n - 2, -1, -1):
        out[i] = min(out[i], math.sqrt(out[i + 1] * out[i + 1] + 2.0 * accel * step[i]))
    return out


@numba.njit(cache=True, error_model="numpy")
def nearest_on_curve(curve: FloatArray, segment: npt.NDArray[np.int64], lo: int, hi: int,
                     x: float, y: float) -> int:
    """The sample of ``curve`` (K, 2) nearest to (x, y) among those whose ``segment``
    (the path node the sample leads to) is in [lo, hi]; the first such sample if none is
    nearer; -1 if there is none."""
    best = -1
    best_d = np.inf
    for i in range(curve.shape[0]):
        if segment[i] < lo or segment[i] > hi:
            continue
        d = (curve[i, 0] - x) ** 2 + (curve[i, 1] - y) ** 2
        if d < best_d:
            best_d = d
            best = i
    return best


@numba.njit(cache=True, error_model="numpy")
def curve_point(along: FloatArray, start: int, ahead_m: float) -> int:
    """The first sample at least ``ahead_m`` (m) along the curve past sample ``start``
    (``along`` the cumulative length of each sample), or the last."""
    goal = along[start] + ahead_m
    last: int = along.shape[0] - 1
    for i in range(start, last):
        if along[i] >= goal:
            return i
    return last


@numba.njit(cache=True, error_model="numpy")
def curve_point_from(curve: FloatArray, start: int, x: float, y: float,
                     distance_m: float) -> int:
    """The first sample of ``curve`` (K, 2) from sample ``start`` on that lies at least
    ``distance_m`` (m) from (x, y), or the last: where a circle round (x, y) leaves the
    curve (pure pursuit's look-ahead point)."""
    last: int = curve.shape[0] - 1
    d2 = distance_m * distance_m
    for i in range(start, last):
        if (curve[i, 0] - x) ** 2 + (curve[i, 1] - y) ** 2 >= d2:
            return i
    return last


@numba.njit(cache=True, error_model="numpy")
def curve_speed(profile_mps: float, tx: float, ty: float, x: float, y: float,
                th: float, remaining: float, goal_tolerance: float, creep: float,
                accel: float, yaw_rate: float, top: float) -> float:
    """The fusion planner's speed cap (m/s, at most ``top``) on its smoothed path: the
    path's speed profile where the AGV is (``profile_mps``, see :func:`speed_profile`),
    braking to stop within half the goal tolerance, and slow enough to turn onto the
    target (tx, ty) (the arc through it tangent to the heading; a target behind gets the
    creep speed); never below ``creep``."""
    cap = max(math.sqrt(2.0 * accel * max(remaining - 0.5 * goal_tolerance, 0.0)), creep)
    cap = min(cap, max(profile_mps, creep))
    d = math.hypot(tx - x, ty - y)
    bearing = abs(wrap_angle_jit(math.atan2(ty - y, tx - x) - th))
    if bearing > 1e-3:
        arc = yaw_rate * d / (2.0 * math.sin(bearing)) if bearing < math.pi / 2 else 0.0
        cap = min(cap, max(0.8 * arc, creep))
    return min(cap, top)


@numba.njit(cache=True, error_model="numpy")
def _track_within(rx: float, ry: float, ux: float, uy: float, speed2: float,
                  reach: float) -> bool:
    """Whether an obstacle at -(rx, ry) from a point, moving at (ux, uy), is within
    ``reach`` of it now or comes within it (m, m/s; ``speed2`` = ux^2 + uy^2 > 0)."""
    tc = max((rx * ux + ry * uy) / speed2, 0.0)
    return (rx - ux * tc) ** 2 + (ry - uy * tc) ** 2 < reach * reach


@numba.njit(cache=True, error_model="numpy")
def _travel_time(distance: float, v: float, top: float, accel: float) -> float:
    """The time (s) to drive ``distance`` (m) from ``v`` (m/s), accelerating at ``accel``
    up to ``top`` (no faster than ``v`` if that is above ``top``)."""
    top = max(top, v)
    if top <= 0.0:
        return np.inf
    if accel <= 0.0:
        return distance / v if v > 0.0 else np.inf
    ramp = (top * top - v * v) / (2.0 * accel)
    if distance <= ramp:
        return (math.sqrt(v * v + 2.0 * accel * distance) - v) / accel
    return (top - v) / accel + (distance - ramp) / top


@numba.njit(cache=True, error_model="numpy")
def crossing_speed(curve: FloatArray, along: FloatArray, here: int, x: float, y: float,
                   v: float,
                   obstacles: FloatArray, agility: FloatArray,
                   fleet: npt.NDArray[np.bool_], slow_mps: float,
                   own_reach: float, lookahead_m: float, spare_s: float, short_m: float,
                   accel: float,
                   reaction_s: float, top: float) -> float:
    """The top speed (m/s, at most ``top``) that gives way to the moving obstacles that
    cross the smoothed path ahead: the speed from which the AGV stands before the stretch
    of the path that an obstacle, on its present velocity, comes within its radius plus
    ``own_reach`` of, unless the AGV (at ``v`` now, accelerating at ``accel``) leaves that
    stretch ``spare_s`` before the obstacle gets to it.

    The path is the samples ``curve`` (K, 2) from sample ``here``, ``along`` their
    lengths along it, as far as ``lookahead_m``. Obstacles no faster than ``slow_mps``
    stand (the DWA and the replanning go round them), an agile one (``agility`` > 0,
    a person) has its own cap (:func:`agile_speed`), and for an AGV of the fleet
    (``fleet``) the traffic rules settle who goes first; ``agility`` and ``fleet`` may be
    empty."""
    cap = top
    n = curve.shape[0]
    s0 = along[here]
    for o in range(obstacles.shape[0]):
        ux = obstacles[o, 2]
        uy = obstacles[o, 3]
        speed2 = ux * ux + uy * uy
        if speed2 <= slow_mps * slow_mps:
            continue
        if o < agility.shape[0] and agility[o] > 0.0:
            continue
        if o < fleet.shape[0] and fleet[o]:
            continue
        reach = obstacles[o, 4] + own_reach
        if _track_within(x - obstacles[o, 0], y - obstacles[o, 1], ux, uy, speed2, reach):
            continue  # the AGV is in its way already: out of it, not stood in it
        entry = -1
        leave = -1
        arrive = np.inf
        for i in range(here, n):
            if along[i] - s0 > lookahead_m:
                break
            rx = curve[i, 0] - obstacles[o, 0]
            ry = curve[i, 1] - obstacles[o, 1]
            tc = (rx * ux + ry * uy) / speed2
            d2 = (rx - ux * tc) ** 2 + (ry - uy * tc) ** 2
            if d2 >= reach * reach:
                if entry >= 0:
                    break
                continue
            half = math.sqrt(reach * reach - d2) / math.sqrt(speed2)
            if tc + half < 0.0:  # it has passed this point already
                if entry >= 0:
                    break
                continue
            if entry < 0:
                entry = i
            leave = i
            arrive = min(arrive, tc - half)
        if entry < 0:
            continue
        clear = _travel_time(along[leave] - s0, v, top, accel)
        if clear + spare_s < max(arrive, 0.0):
            continue  # through before it comes
        cap = min(cap, stand_speed(along[entry] - s0 - short_m, 0.0, accel, reaction_s))
    return cap
