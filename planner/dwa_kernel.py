"""The compiled DWA pass: every (v, w) candidate of one control step in one call.

Called only through :func:`planner.dwa.dwa_step`, which validates the inputs and
packs them. The layout of ``params`` is given by the ``P_*`` indices below; the
obstacle array is ``(N, 5)``: x m, y m, vx m/s, vy m/s, the obstacle's radius m
(the kernel adds the guarded footprint radius ``params[P_RADIUS]``).

No Python objects inside. The arcs are advanced by a rotation recurrence once
per sampled w (exact for a constant (v, w); a position on the arc is linear in
v, so the five speeds share it), the clearance field is sampled bilinearly like
:func:`planner.grid.sample_bilinear`. The loops run over all candidates at
once for each time (and obstacle), element-wise, as the compiler vectorises;
a time at which every candidate is out of an obstacle's reach is skipped (a
circle round all candidates at each time bounds them).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from planner.kinematics import sinc_half

__all__ = [
    "INSIDE_CREEP_M",
    "MARGIN_DIP_FRACTION",
    "MODE_CLASSIC",
    "MODE_IMPROVED",
    "N_COLS",
    "N_PARAMS",
    "bilinear_padded",
    "braking_yaw_rate",
    "contact_distance",
    "dwa_kernel",
    "snap_present_yaw_rate",
    "static_guard",
]

MODE_CLASSIC = 0
MODE_IMPROVED = 1

# indices into the float parameter vector
P_X, P_Y, P_TH = 0, 1, 2
P_V_LO, P_V_HI, P_W_LO, P_W_HI = 3, 4, 5, 6
P_GX, P_GY = 7, 8
P_DT = 9
P_RADIUS = 10
P_BRAKE = 11
P_STA_RANGE, P_DYN_RANGE = 12, 13
P_W_HEAD, P_W_VEL, P_W_STA, P_W_DYN = 14, 15, 16, 17
P_MAP_OX, P_MAP_OY, P_MAP_COS, P_MAP_SIN, P_MAP_RES = 18, 19, 20, 21, 22
P_V_MAX = 23
P_REACH = 24
P_NX, P_NY, P_HAS_NEXT = 25, 26, 27
P_CTRL_DT = 28
P_W0 = 29
P_V0 = 30
P_MARGIN = 31
P_V_CAP = 32
N_PARAMS = 33

# Inside a margin already (pushed there, or a person stepped up): the margin shrinks to
# the present distance less this (m), so that moving away, or turning on the spot, stays
# admissible while closing in does not.
INSIDE_CREEP_M = 1e-9

# At a wall's margin (within this fraction of the safety margin of it, either side) arcs may
# dip this far below the margin: an AGV at rest right at it, its heading a hair towards the
# wall, would have no admissible forward arc (each starts along the heading and closes in),
# and the heading term does not turn it away; it would stand until its recovery gave up, and
# for good at a lane's corner. Deeper than the floor so made, nothing may close in at all.
MARGIN_DIP_FRACTION = 0.4


@numba.njit(cache=True, inline="always")
def contact_distance(x: float, y: float, ox: float, oy: float, obstacle_radius: float,
                     radius: float) -> float:
    """The centre distance (m) under which a footprint of ``radius`` at (x, y) counts as
    in contact with an obstacle at (ox, oy): the radii summed, or, already closer than
    that, the present distance less ``INSIDE_CREEP_M``."""
    d0 = math.hypot(x - ox, y - oy)
    r_sum = obstacle_radius + radius
    return r_sum if d0 >= r_sum else d0 - INSIDE_CREEP_M


@numba.njit(cache=True)
def static_guard(c0: float, radius: float, margin: float) -> float:
    """The distance (m) from the walls that no arc may come under, for an AGV ``c0`` m from
    them, of guarded radius ``radius`` of which ``margin`` is safety margin (see
    ``MARGIN_DIP_FRACTION``)."""
    dip = MARGIN_DIP_FRACTION * margin
    if c0 >= radius + dip:
        return radius
    if c0 > radius - dip:
        return radius - dip
    return c0 - INSIDE_CREEP_M

# columns of the per-candidate output table: the command, the raw terms, the room before
# the first contact of any kind / with the known map / with a sensed obstacle (m, inf if
# none), admissibility, the score, and (filled only when nothing is admissible, for the
# slowest speed) the nearest a braking manoeuvre comes to a sensed obstacle (m, inf if none)
(C_V, C_W, C_HEAD, C_VEL, C_STA, C_DYN, C_FREE, C_ADM, C_SCORE, C_FREE_STA, C_FREE_DYN,
 C_BRAKE_GAP) = range(12)
N_COLS = 12


@numba.njit(cache=True, inline="always")
def bilinear_padded(padded: npt.NDArray[np.float64], fx: float, fy: float) -> float:
    """One bilinear sample at continuous cell coordinates; 0 off the map (a wall).

    ``padded`` is the field with a one-cell border of zeros, so that the four
    neighbours of any point on the map are in range without a test each.
    """
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    if fx < -0.5 or fx > w - 0.5 or fy < -0.5 or fy > h - 0.5:
        return 0.0
    gx = fx + 1.0
    gy = fy + 1.0
    # gx, gy >= 0.5 here, so truncation is floor
    ix = int(gx)
    iy = int(gy)
    tx = gx - ix
    ty = gy - iy
    v00 = padded[iy, ix]
    v10 = padded[iy, ix + 1]
    v01 = padded[iy + 1, ix]
    v11 = padded[iy + 1, ix + 1]
    sample: float = ((1 - tx) * (1 - ty) * v00 + tx * (1 - ty) * v10
                     + (1 - tx) * ty * v01 + tx * ty * v11)
    return sample


@numba.njit(cache=True, inline="always")
def _clearance(padded: npt.NDArray[np.float64], p: npt.NDArray[np.float64],
               x: float, y: float) -> float:
    """Clearance (m) at a map-frame point, from the padded field and the map geometry."""
    dx = x - p[P_MAP_OX]
    dy = y - p[P_MAP_OY]
    c = p[P_MAP_COS]
    s = p[P_MAP_SIN]
    res = p[P_MAP_RES]
    return bilinear_padded(padded, (c * dx + s * dy) / res - 0.5,
                           (-s * dx + c * dy) / res - 0.5)


@numba.njit(cache=True, error_model="numpy")
def braking_yaw_rate(v0: float, w0: float, v_lo: float) -> float:
    """The yaw rate that brakes from ``(v0, w0)`` to ``v_lo`` on the same circle.

    A circle of curvature ``w0 / v0`` is the present arc; braking on it keeps the
    curvature, not the yaw rate (with the yaw rate kept, the circle tightens as the
    speed falls, and a braking AGV turns into the wall beside it). At a standstill
    (or reversing through zero) the present yaw rate is kept: turning on the spot
    sweeps nothing with a circular footprint.
    """
    if v0 > 1e-9 and v_lo > 0.0:
        return w0 * (v_lo / v0)
    if v0 < -1e-9 and v_lo < 0.0:
        return w0 * (v_lo / v0)
    return w0


@numba.njit(cache=True, error_model="numpy")
def snap_present_yaw_rate(ws: npt.NDArray[np.float64], w0: float) -> None:
    """Make the sample nearest ``w0`` exactly ``w0`` (if in range).

    Braking on the present arc must always be a candidate: that is what makes the
    braking-distance rule recursively feasible. The kernel snaps the yaw rate of
    :func:`braking_yaw_rate` at the window's slowest speed. A window clipped at the
    yaw-rate limit is not centred on it, so its even grid would miss it.
    """
    if len(ws) == 0 or w0 < ws[0] or w0 > ws[-1]:
        return
    best = 0
    for j in range(1, len(ws)):
        if abs(ws[j] - w0) < abs(ws[best] - w0):
            best = j
    ws[best] = w0


@numba.njit(cache=True, error_model="numpy")
def _rollouts(p: npt.NDArray[np.float64], vs: npt.NDArray[np.float64],
              ws: npt.NDArray[np.float64], dt: float, xs: npt.NDArray[np.float64],
              ys: npt.NDArray[np.float64]) -> None:
    """Every candidate's positions at times ``0, dt, ..., steps dt``: ``xs[k, c]``.

    Over a period the arc advances by the chord ``v dt sinc(w dt / 2)`` along the heading
    at mid-period; the headings of successive periods turn by ``w dt``, a rotation
    applied as a recurrence once per sampled w. A position is ``start + v P(w, t)``.
    """
    n_v = vs.shape[0]
    n_w = ws.shape[0]
    steps = xs.shape[0] - 1
    x0 = p[P_X]
    y0 = p[P_Y]
    th0 = p[P_TH]
    ch = np.empty(n_w)
    co = np.empty(n_w)
    si = np.empty(n_w)
    cr = np.empty(n_w)
    sr = np.empty(n_w)
    px = np.zeros(n_w)
    py = np.zeros(n_w)
    for j in range(n_w):
        w = ws[j]
        half = 0.5 * w * dt
        ch[j] = dt * sinc_half(half)
        co[j] = math.cos(th0 + half)
        si[j] = math.sin(th0 + half)
        cr[j] = math.cos(w * dt)
        sr[j] = math.sin(w * dt)
    for c in range(n_v * n_w):
        xs[0, c] = x0
        ys[0, c] = y0
    for k in range(1, steps + 1):
        for j in range(n_w):
            px[j] += ch[j] * co[j]
            py[j] += ch[j] * si[j]
            cn = co[j] * cr[j] - si[j] * sr[j]
            si[j] = si[j] * cr[j] + co[j] * sr[j]
            co[j] = cn
        xk = xs[k]
        yk = ys[k]
        for i in range(n_v):
            v = vs[i]
            for j in range(n_w):
                xk[i * n_w + j] = x0 + v * px[j]
                yk[i * n_w + j] = y0 + v * py[j]


@numba.njit(cache=True, error_model="numpy")
def _flee_rollouts(p: npt.NDArray[np.float64], vs: npt.NDArray[np.float64],
                   ws: npt.NDArray[np.float64], dt: float, accel: float, v_max: float,
                   xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64]) -> None:
    """Every candidate's positions (``xs[k, c]`` at time ``k dt``) when it holds its yaw
    rate and speeds up from its speed at ``accel`` to ``v_max``: the way out of a mover's
    way that the constant-speed rollouts of a crawling AGV do not show."""
    n_v = vs.shape[0]
    n_w = ws.shape[0]
    steps = xs.shape[0] - 1
    for i in range(n_v):
        for j in range(n_w):
            c = i * n_w + j
            x = p[P_X]
            y = p[P_Y]
            xs[0, c] = x
            ys[0, c] = y
            v = max(vs[i], 0.0)
            for k in range(1, steps + 1):
                th = p[P_TH] + ws[j] * ((k - 0.5) * dt)
                v_next = min(v + accel * dt, v_max)
                d = 0.5 * (v + v_next) * dt
                x += d * math.cos(th)
                y += d * math.sin(th)
                v = v_next
                xs[k, c] = x
                ys[k, c] = y


@numba.njit(cache=True, error_model="numpy")
def _spread(xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64],
            cx: npt.NDArray[np.float64], cy: npt.NDArray[np.float64],
            spread: npt.NDArray[np.float64]) -> None:
    """A circle round every candidate's position at each time: the centre and half the
    diagonal of their bounding box. An obstacle farther than its range from the circle
    cannot change a gap or a contact at that time."""
    for k in range(xs.shape[0]):
        xk = xs[k]
        yk = ys[k]
        lo_x = hi_x = xk[0]
        lo_y = hi_y = yk[0]
        for c in range(1, xk.shape[0]):
            lo_x = min(lo_x, xk[c])
            hi_x = max(hi_x, xk[c])
            lo_y = min(lo_y, yk[c])
            hi_y = max(hi_y, yk[c])
        cx[k] = 0.5 * (lo_x + hi_x)
        cy[k] = 0.5 * (lo_y + hi_y)
        spread[k] = 0.5 * math.hypot(hi_x - lo_x, hi_y - lo_y)


@numba.njit(cache=True, error_model="numpy")
def _static_pass(padded: npt.NDArray[np.float64], p: npt.NDArray[np.float64],
                 xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64], sta_radius: float,
                 sta_range: float, cx: npt.NDArray[np.float64], cy: npt.NDArray[np.float64],
                 spread: npt.NDArray[np.float64], upto: npt.NDArray[np.int64],
                 sta_gap: npt.NDArray[np.float64], first_hit: npt.NDArray[np.int64]) -> None:
    """Nearest clearance gap (up to step ``upto[c]``) and first contact (any step) of
    every rollout against the known map.

    The same bilinear sample as :func:`bilinear_padded`, written over a time row of all
    candidates with unsigned flat indices so that the loop carries no sign checks. A
    time at which the candidates' circle (:func:`_spread`) lies farther from every wall
    than the range is skipped: the samples are at most sqrt(2)-Lipschitz, so none of
    them could be in range.
    """
    h = padded.shape[0] - 2
    w = padded.shape[1] - 2
    row = np.uint64(padded.shape[1])
    flat = padded.ravel()
    inv = 1.0 / p[P_MAP_RES]
    cos_ = p[P_MAP_COS] * inv
    sin_ = p[P_MAP_SIN] * inv
    ox = p[P_MAP_OX]
    oy = p[P_MAP_OY]
    K = xs.shape[1]
    far = sta_radius + sta_range
    for k in range(1, xs.shape[0]):
        if _clearance(padded, p, cx[k], cy[k]) - math.sqrt(2.0) * spread[k] > far:
            continue
        xk = xs[k]
        yk = ys[k]
        for c in range(K):
            dx = xk[c] - ox
            dy = yk[c] - oy
            # padded cell coordinates: +1 for the border, -0.5 because centres are integers
            gx = cos_ * dx + sin_ * dy + 0.5
            gy = -sin_ * dx + cos_ * dy + 0.5
            if gx < 0.5 or gx > w + 0.5 or gy < 0.5 or gy > h + 0.5:
                g = 0.0
            else:
                ix = np.uint64(gx)
                iy = np.uint64(gy)
                tx = gx - ix
                ty = gy - iy
                base = iy * row + ix
                v00 = flat[base]
                v10 = flat[base + np.uint64(1)]
                v01 = flat[base + row]
                v11 = flat[base + row + np.uint64(1)]
                lo = v00 + tx * (v10 - v00)
                hi = v01 + tx * (v11 - v01)
                g = lo + ty * (hi - lo)
            gap = g - sta_radius
            if gap < 0.0 and k < first_hit[c]:
                first_hit[c] = k
            if k <= upto[c]:
                sta_gap[c] = min(sta_gap[c], gap)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _to_stretch2(ax: float, ay: float, sx: float, sy: float, inv: float) -> float:
    """Squared distance from (ax, ay) (relative to an obstacle) to the stretch from the
    obstacle to (sx, sy); ``inv`` is ``1 / (sx^2 + sy^2)``, 0 for a still obstacle."""
    u = min(max((ax * sx + ay * sy) * inv, 0.0), 1.0)
    ex = ax - u * sx
    ey = ay - u * sy
    return ex * ex + ey * ey


@numba.njit(cache=True, error_model="numpy")
def _obstacle_pass(xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64],
                   cx: npt.NDArray[np.float64], cy: npt.NDArray[np.float64],
                   spread: npt.NDArray[np.float64], ox: float, oy: float, ovx: float,
                   ovy: float, rj: float, cap: float, dt: float,
                   dyn_gap: npt.NDArray[np.float64], first_hit: npt.NDArray[np.int64],
                   d2min: npt.NDArray[np.float64]) -> None:
    """Nearest gap and first contact of every rollout with one sensed obstacle.

    The obstacle may stop at any moment or go on at its velocity: at time ``t`` it is
    somewhere on the stretch from where it is now to where its velocity takes it by
    then. A rollout is measured against that whole stretch (a capsule), so that
    neither passing behind a person who then stops nor following an AGV that brakes
    closely is admissible. A static obstacle's stretch is its place. A time at which
    the candidates' circle lies out of reach of the stretch is skipped.
    """
    K = xs.shape[1]
    steps = xs.shape[0] - 1
    d2min[:] = np.inf
    reach = rj + cap
    r2 = rj * rj
    for k in range(1, steps + 1):
        sx = ovx * (k * dt)
        sy = ovy * (k * dt)
        ss = sx * sx + sy * sy
        inv = 1.0 / ss if ss > 0.0 else 0.0
        ax = cx[k] - ox
        ay = cy[k] - oy
        u = min(max((ax * sx + ay * sy) * inv, 0.0), 1.0)
        if math.hypot(ax - u * sx, ay - u * sy) - spread[k] > reach:
            continue
        xk = xs[k]
        yk = ys[k]
        hit = False
        for c in range(K):
            d2 = _to_stretch2(xk[c] - ox, yk[c] - oy, sx, sy, inv)
            hit |= d2 < r2
            d2min[c] = min(d2min[c], d2)
        if hit:
            # the first contact needs the time order: marked only at times with a contact
            for c in range(K):
                if k < first_hit[c] and _to_stretch2(xk[c] - ox, yk[c] - oy, sx, sy,
                                                     inv) < r2:
                    first_hit[c] = k
    for c in range(K):
        dyn_gap[c] = min(dyn_gap[c], math.sqrt(d2min[c]) - rj)


@numba.njit(cache=True, error_model="numpy")
def _braking_profile(vs: npt.NDArray[np.float64], steps: int, dt: float, reaction: float,
                     brake: float, at: npt.NDArray[np.float64],
                     until: npt.NDArray[np.int64]) -> None:
    """Where each speed's braking manoeuvre is at each time, as a fractional index into its
    constant-speed rollout: ``at[i, k]`` at time ``k dt``; ``until[i]`` the first time step
    at which it stands (at most the last column of ``at``; it may outlast the rollout's
    horizon, its distance never does for speeds up to ``2 brake (steps dt - reaction)``).

    The manoeuvre holds ``v`` for the reaction time, then brakes at ``brake`` on the same
    circle (see :func:`braking_yaw_rate`): a rollout sample ``n`` lies ``|v| n dt`` along it.
    """
    for i in range(vs.shape[0]):
        v = abs(vs[i])
        if v <= 1e-9:
            until[i] = 0
            at[i, :] = 0.0
            continue
        t_stop = reaction + (v / brake if brake > 0.0 else np.inf)
        until[i] = min(at.shape[1] - 1, math.ceil(t_stop / dt - 1e-9))
        for k in range(at.shape[1]):
            t = k * dt
            if t <= reaction or brake <= 0.0:
                s = v * t
            else:
                tb = min(t - reaction, v / brake)
                s = v * reaction + v * tb - 0.5 * brake * tb * tb
            at[i, k] = min(s / (v * dt), steps)


@numba.njit(cache=True, error_model="numpy")
def _braking_pass(xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64],
                  vs: npt.NDArray[np.float64], n_w: int, at: npt.NDArray[np.float64],
                  until: npt.NDArray[np.int64], cx: npt.NDArray[np.float64],
                  cy: npt.NDArray[np.float64], spread: npt.NDArray[np.float64], ox: float,
                  oy: float, ovx: float, ovy: float, rj: float, dt: float,
                  brake_hit: npt.NDArray[np.bool_]) -> None:
    """Mark the candidates whose braking manoeuvre (:func:`_braking_profile`) comes into
    contact with a moving obstacle's stretch (it may stop or go on, see
    :func:`_obstacle_pass`) before the AGV stands.

    Holding a speed until the first contact with a moving obstacle is not the test:
    braking, the AGV is there later, and an oncoming obstacle nearer. What matters is
    that the AGV can stand before the obstacle could be where it is.
    """
    steps = xs.shape[0] - 1
    r2 = rj * rj
    n_v = until.shape[0]
    x0 = xs[0, 0]
    y0 = ys[0, 0]
    # out of reach of every manoeuvre: no braking distance comes near the stretch
    longest = 0
    for i in range(n_v):
        longest = max(longest, until[i])
    if longest == 0:
        return
    sx = ovx * (longest * dt)
    sy = ovy * (longest * dt)
    ss = sx * sx + sy * sy
    inv = 1.0 / ss if ss > 0.0 else 0.0
    u = min(max(((x0 - ox) * sx + (y0 - oy) * sy) * inv, 0.0), 1.0)
    # every point of a manoeuvre lies within its arc length of the start
    reach_max = 0.0
    for i in range(n_v):
        reach_max = max(reach_max, at[i, until[i]] * abs(vs[i]) * dt)
    if math.hypot(x0 - ox - u * sx, y0 - oy - u * sy) - rj > reach_max:
        return
    # times at which no manoeuvre can be near the stretch: every manoeuvre is then between
    # two rollout samples whose candidates' circles (see _spread) are out of its reach by
    # more than half a sample's step (the distance to the stretch is 1-Lipschitz)
    half_step = 0.0
    for i in range(n_v):
        half_step = max(half_step, 0.5 * abs(vs[i]) * dt)
    near = np.zeros(longest + 1, np.bool_)
    for k in range(1, longest + 1):
        lo = steps
        hi = 0
        for i in range(n_v):
            if k <= until[i]:
                lo = min(lo, int(at[i, k]))
                hi = max(hi, min(int(at[i, k]) + 1, steps))
        ex = ovx * (k * dt)
        ey = ovy * (k * dt)
        ee = ex * ex + ey * ey
        inv_k = 1.0 / ee if ee > 0.0 else 0.0
        for n in range(lo, hi + 1):
            if math.sqrt(_to_stretch2(cx[n] - ox, cy[n] - oy, ex, ey, inv_k)) - spread[n] \
                    <= rj + half_step:
                near[k] = True
                break
    for i in range(n_v):
        for j in range(n_w):
            c = i * n_w + j
            if brake_hit[c]:
                continue
            for k in range(1, until[i] + 1):
                if not near[k]:
                    continue
                q = at[i, k]
                n = min(int(q), steps - 1)
                f = q - n
                px = xs[n, c] + f * (xs[n + 1, c] - xs[n, c])
                py = ys[n, c] + f * (ys[n + 1, c] - ys[n, c])
                ex = ovx * (k * dt)
                ey = ovy * (k * dt)
                ee = ex * ex + ey * ey
                if _to_stretch2(px - ox, py - oy, ex, ey, 1.0 / ee if ee > 0.0 else 0.0) < r2:
                    brake_hit[c] = True
                    break


@numba.njit(cache=True, error_model="numpy")
def _braking_gap(xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64], c: int,
                 at: npt.NDArray[np.float64], until: int, obstacles: npt.NDArray[np.float64],
                 radius: float, dt: float, predict: bool) -> float:
    """The smallest gap (m) between candidate c's braking manoeuvre (until it stands) and
    the obstacles' stretches (see :func:`_braking_pass`); inf if there are none."""
    steps = xs.shape[0] - 1
    best = np.inf
    for k in range(0, until + 1):
        q = at[k]
        n = min(int(q), steps - 1)
        f = q - n
        px = xs[n, c] + f * (xs[n + 1, c] - xs[n, c])
        py = ys[n, c] + f * (ys[n + 1, c] - ys[n, c])
        for o in range(obstacles.shape[0]):
            ex = obstacles[o, 2] * (k * dt) if predict else 0.0
            ey = obstacles[o, 3] * (k * dt) if predict else 0.0
            ee = ex * ex + ey * ey
            d2 = _to_stretch2(px - obstacles[o, 0], py - obstacles[o, 1], ex, ey,
                              1.0 / ee if ee > 0.0 else 0.0)
            best = min(best, math.sqrt(d2) - obstacles[o, 4] - radius)
    return best


@numba.njit(cache=True, error_model="numpy")
def _escapes(p: npt.NDArray[np.float64], vs: npt.NDArray[np.float64],
             ws: npt.NDArray[np.float64], dt: float, steps: int, has_map: bool,
             padded_clearance: npt.NDArray[np.float64], obstacles: npt.NDArray[np.float64],
             radius: float, out: npt.NDArray[np.bool_]) -> None:
    """Which candidates, holding their yaw rate and speeding up to the speed cap
    (:func:`_flee_rollouts`), keep clear of the walls and of every sensed obstacle (each
    on its stretch, as in :func:`_obstacle_pass`) over the horizon."""
    K = vs.shape[0] * ws.shape[0]
    fx = np.empty((steps + 1, K))
    fy = np.empty((steps + 1, K))
    _flee_rollouts(p, vs, ws, dt, p[P_BRAKE], p[P_V_CAP], fx, fy)
    cx = np.empty(steps + 1)
    cy = np.empty(steps + 1)
    spread = np.empty(steps + 1)
    _spread(fx, fy, cx, cy, spread)
    hit = np.full(K, steps + 1, np.int64)
    gap = np.full(K, np.inf)
    if has_map:
        c0 = _clearance(padded_clearance, p, p[P_X], p[P_Y])
        _static_pass(padded_clearance, p, fx, fy, static_guard(c0, radius, p[P_MARGIN]),
                     0.0, cx, cy, spread, np.full(K, -1, np.int64), gap, hit)
    d2 = np.empty(K)
    for o in range(obstacles.shape[0]):
        ox = obstacles[o, 0]
        oy = obstacles[o, 1]
        rj = contact_distance(p[P_X], p[P_Y], ox, oy, obstacles[o, 4], radius)
        _obstacle_pass(fx, fy, cx, cy, spread, ox, oy, obstacles[o, 2], obstacles[o, 3], rj,
                       0.0, dt, gap, hit, d2)
    for c in range(K):
        out[c] = hit[c] > steps


@numba.njit(cache=True, error_model="numpy")
def dwa_kernel(p: npt.NDArray[np.float64], n_v: int, n_w: int, steps: int, mode: int,
               padded_clearance: npt.NDArray[np.float64], has_map: bool,
               obstacles: npt.NDArray[np.float64], xs: npt.NDArray[np.float64],
               ys: npt.NDArray[np.float64], out: npt.NDArray[np.float64],
               traj: npt.NDArray[np.float64]) -> tuple[int, int]:
    """Score every candidate into ``out`` (K, N_COLS) and the best rollout into ``traj``
    (steps + 1, 3); returns the best index (-1 if none is admissible) and how many are.

    ``xs``, ``ys`` (steps + 1, K) are the caller's scratch for the rollouts, reused from
    step to step. Candidate ``i * n_w + j`` is ``(v_i, w_j)`` on the evenly spaced
    window grid (endpoints included). Ties go to the lowest index.
    """
    K = n_v * n_w
    dt = p[P_DT]
    horizon = steps * dt
    radius = p[P_RADIUS]
    sta_range = p[P_STA_RANGE]
    dyn_range = p[P_DYN_RANGE]
    predict = mode == MODE_IMPROVED
    th0 = p[P_TH]

    # ---- the window grid; braking on the present circle is always a sample
    vs = np.empty(n_v)
    for i in range(n_v):
        vs[i] = p[P_V_LO] if n_v == 1 else p[P_V_LO] + (p[P_V_HI] - p[P_V_LO]) * i / (n_v - 1)
    ws = np.empty(n_w)
    for j in range(n_w):
        ws[j] = p[P_W_LO] if n_w == 1 else p[P_W_LO] + (p[P_W_HI] - p[P_W_LO]) * j / (n_w - 1)
    snap_present_yaw_rate(ws, braking_yaw_rate(p[P_V0], p[P_W0], vs[0]))
    _rollouts(p, vs, ws, dt, xs, ys)
    ce_w = np.empty(n_w)
    se_w = np.empty(n_w)
    for j in range(n_w):
        ce_w[j] = math.cos(th0 + ws[j] * horizon)
        se_w[j] = math.sin(th0 + ws[j] * horizon)

    # the first step at which a rollout comes within P_REACH of the target (-1: never)
    reach2 = p[P_REACH] * p[P_REACH]
    gx = p[P_GX]
    gy = p[P_GY]
    passes = np.full(K, -1, np.int64)
    for k in range(steps, -1, -1):
        xk = xs[k]
        yk = ys[k]
        for c in range(K):
            if (xk[c] - gx) ** 2 + (yk[c] - gy) ** 2 <= reach2:
                passes[c] = k
    # a circle round all candidates at each time, to skip what is out of range
    cx = np.empty(steps + 1)
    cy = np.empty(steps + 1)
    spread = np.empty(steps + 1)
    _spread(xs, ys, cx, cy, spread)

    # first step in contact (steps + 1 = none) with the map, with any sensed obstacle and
    # with a still one; braking manoeuvres that meet a moving one
    hit_sta = np.full(K, steps + 1, np.int64)
    hit_dyn = np.full(K, steps + 1, np.int64)
    hit_still = np.full(K, steps + 1, np.int64)
    brake_hit = np.zeros(K, np.bool_)
    sta_gap = np.full(K, sta_range)
    dyn_gap = np.full(K, dyn_range if predict else sta_range)

    # ---- known obstacles: the clearance field
    if has_map:
        c0 = _clearance(padded_clearance, p, p[P_X], p[P_Y])
        sta_radius = static_guard(c0, radius, p[P_MARGIN])
        reach = max(abs(p[P_V_LO]), abs(p[P_V_HI])) * horizon
        # clearance is 1-Lipschitz, its bilinear samples at most sqrt(2)-Lipschitz: far from
        # every wall no sample can be in range, and the loop is skipped
        if c0 - math.sqrt(2.0) * reach <= radius + sta_range:
            # the known-obstacle distance counts up to where a rollout reaches its target:
            # walls beyond it are the next leg's business
            upto = np.where(passes >= 0, passes, steps)
            _static_pass(padded_clearance, p, xs, ys, sta_radius, sta_range, cx, cy, spread,
                         upto, sta_gap, hit_sta)

    # ---- sensed obstacles, moving ones along their velocity (improved mode)
    n_obs = obstacles.shape[0]
    in_way = False
    if n_obs > 0:
        reach_all = max(abs(p[P_V_LO]), abs(p[P_V_HI])) * horizon
        cap = dyn_range if predict else sta_range
        d2min = np.empty(K)
        at = np.empty((n_v, 2 * steps + 2))
        until = np.empty(n_v, np.int64)
        profiled = False
        for o in range(n_obs):
            ox = obstacles[o, 0]
            oy = obstacles[o, 1]
            ovx = obstacles[o, 2] if predict else 0.0
            ovy = obstacles[o, 3] if predict else 0.0
            d0 = math.hypot(p[P_X] - ox, p[P_Y] - oy)
            rj = contact_distance(p[P_X], p[P_Y], ox, oy, obstacles[o, 4], radius)
            travel = math.hypot(ovx, ovy) * horizon
            if d0 - reach_all - travel > rj + cap:
                continue  # never within range of any candidate
            if ovx == 0.0 and ovy == 0.0:
                # a still obstacle: the braking distance must fit before its first contact
                _obstacle_pass(xs, ys, cx, cy, spread, ox, oy, ovx, ovy, rj, cap, dt,
                               dyn_gap, hit_still, d2min)
            else:
                # a moving one: its first contact is the room left (for the stop), and
                # the braking manoeuvre must stay clear of it
                _obstacle_pass(xs, ys, cx, cy, spread, ox, oy, ovx, ovy, rj, cap, dt,
                               dyn_gap, hit_dyn, d2min)
                if not profiled:
                    _braking_profile(vs, steps, dt, p[P_CTRL_DT], p[P_BRAKE], at, until)
                    profiled = True
                _braking_pass(xs, ys, vs, n_w, at, until, cx, cy, spread, ox, oy, ovx, ovy,
                              rj, dt, brake_hit)
                # where it stands, the AGV is in this one's way within the horizon
                sx = ovx * horizon
                sy = ovy * horizon
                in_way |= _to_stretch2(p[P_X] - ox, p[P_Y] - oy, sx, sy,
                                       1.0 / (sx * sx + sy * sy)) < rj * rj

    # ---- in a mover's way, no braking keeps clear of it: the candidates that speed out
    # of every sensed obstacle's way and the walls' over the horizon, if any
    escapes = np.zeros(K, np.bool_)
    if in_way:
        _escapes(p, vs, ws, dt, steps, has_map, padded_clearance, obstacles, radius,
                 escapes)
    escaping = escapes.any()

    # ---- raw terms and admissibility
    for i in range(n_v):
        v = vs[i]
        for j in range(n_w):
            c = i * n_w + j
            kp = passes[c]
            if kp < 0:
                ex = gx - xs[steps, c]
                ey = gy - ys[steps, c]
                # signed angle from the final heading to the target, in (-pi, pi]
                err = math.atan2(ce_w[j] * ey - se_w[j] * ex, ce_w[j] * ex + se_w[j] * ey)
            elif p[P_HAS_NEXT] > 0.0:
                # it reaches the target: score its heading there against the next target
                ex = p[P_NX] - xs[kp, c]
                ey = p[P_NY] - ys[kp, c]
                thk = th0 + ws[j] * (kp * dt)
                ck = math.cos(thk)
                sk = math.sin(thk)
                err = math.atan2(ck * ey - sk * ex, ck * ex + sk * ey)
            else:
                err = 0.0  # it reaches the final target
            sg = sta_gap[c]
            dg = dyn_gap[c]
            if not predict:
                # classic DWA: one distance to the nearest obstacle of any kind
                sg = min(sg, dg)
                dg = 0.0
            free_sta = np.inf if hit_sta[c] > steps else abs(v) * (hit_sta[c] - 1) * dt
            free_still = np.inf if hit_still[c] > steps else \
                abs(v) * (hit_still[c] - 1) * dt
            free_dyn = min(free_still, np.inf if hit_dyn[c] > steps else
                           abs(v) * (hit_dyn[c] - 1) * dt)
            free = min(free_sta, free_dyn)
            out[c, C_V] = v
            out[c, C_W] = ws[j]
            out[c, C_HEAD] = (math.pi - abs(err)) / math.pi
            out[c, C_VEL] = max(v, 0.0) / p[P_V_MAX]
            out[c, C_STA] = max(sg, 0.0)
            out[c, C_DYN] = max(dg, 0.0)
            out[c, C_FREE] = free
            out[c, C_FREE_STA] = free_sta
            out[c, C_FREE_DYN] = free_dyn
            # braking-distance admissibility (Fox et al. 1997), with one control period of
            # reaction: what is admissible now still has an admissible successor next period
            stop = abs(v) * p[P_CTRL_DT] + v * v / (2.0 * p[P_BRAKE]) if p[P_BRAKE] > 0 else \
                (0.0 if v == 0.0 else np.inf)
            if escaping:
                # in a mover's way no braking keeps clear of it: a candidate that speeds
                # out of its way does
                out[c, C_ADM] = 1.0 if stop <= free_sta and escapes[c] else 0.0
            else:
                # moving obstacles: the braking manoeuvre itself must keep clear of them
                out[c, C_ADM] = 1.0 if (stop <= free_sta and stop <= free_still
                                        and not brake_hit[c]) else 0.0


    # ---- normalise each term by its sum over the admissible candidates, weight, pick
    s_head = 0.0
    s_vel = 0.0
    s_sta = 0.0
    s_dyn = 0.0
    for r in range(K):
        if out[r, C_ADM] > 0.0:
            s_head += out[r, C_HEAD]
            s_vel += out[r, C_VEL]
            s_sta += out[r, C_STA]
            s_dyn += out[r, C_DYN]
    best = -1
    best_score = -np.inf
    admissible = 0
    for r in range(K):
        if out[r, C_ADM] == 0.0:
            out[r, C_SCORE] = -np.inf
            continue
        score = 0.0
        if s_head > 0.0:
            score += p[P_W_HEAD] * out[r, C_HEAD] / s_head
        if s_vel > 0.0:
            score += p[P_W_VEL] * out[r, C_VEL] / s_vel
        if s_sta > 0.0:
            score += p[P_W_STA] * out[r, C_STA] / s_sta
        if s_dyn > 0.0:
            score += p[P_W_DYN] * out[r, C_DYN] / s_dyn
        out[r, C_SCORE] = score
        admissible += 1
        if score > best_score:
            best_score = score
            best = r

    for r in range(K):
        out[r, C_BRAKE_GAP] = np.inf
    if best < 0 and n_obs > 0:
        # nothing admissible: how near each braking manoeuvre at the slowest speed comes to
        # the obstacles, for the stop to choose its yaw rate by
        i_min = 0
        for i in range(1, n_v):
            if abs(vs[i]) < abs(vs[i_min]):
                i_min = i
        at_min = np.empty((1, 2 * steps + 2))
        until_min = np.empty(1, np.int64)
        _braking_profile(vs[i_min:i_min + 1], steps, dt, p[P_CTRL_DT], p[P_BRAKE], at_min,
                         until_min)
        for j in range(n_w):
            c = i_min * n_w + j
            out[c, C_BRAKE_GAP] = _braking_gap(xs, ys, c, at_min[0], until_min[0], obstacles,
                                               radius, dt, predict)

    if best >= 0:
        wb = out[best, C_W]
        for k in range(steps + 1):
            traj[k, 0] = xs[k, best]
            traj[k, 1] = ys[k, best]
            traj[k, 2] = th0 + wb * (k * dt)
    return best, admissible
