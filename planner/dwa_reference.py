"""A straightforward DWA: one Python loop per trajectory, the way textbooks write it.

The same algorithm as :func:`planner.dwa.dwa_step` (window, sampling, exact
arcs, braking-distance admissibility, terms, normalisation, tie-break), written
plainly with ``math`` and Python floats. It exists as the benchmark's peer
(``agvfleet bench dwa``) and as the tests' oracle: both must choose the same
command. Never use it to drive a vehicle; it is two to three orders of
magnitude slower.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.dwa import DwaConfig, Obstacles, dynamic_window, refine_grid
from planner.dwa_kernel import braking_yaw_rate, contact_distance, static_guard
from planner.grid import GridMap

__all__ = ["ReferenceChoice", "dwa_step_loop"]


@dataclass(frozen=True)
class ReferenceChoice:
    """The loop version's pick: command (m/s, rad/s) and score; ``v is None`` = stop."""

    v: float | None
    w: float | None
    score: float
    admissible: int


def _clearance_at(grid: GridMap | None, x: float, y: float) -> float:
    """Bilinear clearance (m) at a map-frame point; 0 off the map. ``inf`` without a map."""
    if grid is None:
        return math.inf
    fx, fy = grid.world_to_cell_float(x, y)
    field_ = grid.clearance
    h, w = field_.shape
    if fx < -0.5 or fx > w - 0.5 or fy < -0.5 or fy > h - 0.5:
        return 0.0
    x0, y0 = math.floor(fx), math.floor(fy)
    tx, ty = fx - x0, fy - y0

    def at(ix: int, iy: int) -> float:
        return float(field_[iy, ix]) if 0 <= ix < w and 0 <= iy < h else 0.0

    lo = at(x0, y0) + tx * (at(x0 + 1, y0) - at(x0, y0))
    hi = at(x0, y0 + 1) + tx * (at(x0 + 1, y0 + 1) - at(x0, y0 + 1))
    return lo + ty * (hi - lo)


def _predict(pose: tuple[float, float, float], v: float, w: float,
             cfg: DwaConfig) -> list[tuple[float, float, float]]:
    x, y, th = pose
    traj = [(x, y, th)]
    for k in range(1, cfg.rollout_steps + 1):
        t = k * cfg.rollout_dt
        half = 0.5 * w * t
        sinc = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
        chord = v * t * sinc
        traj.append((x + chord * math.cos(th + half), y + chord * math.sin(th + half),
                     th + w * t))
    return traj


def _to_stretch(px: float, py: float, ox: float, oy: float, vx: float, vy: float,
                t: float) -> float:
    """Distance (m) from (px, py) to the segment from (ox, oy) to (ox, oy) + (vx, vy) t."""
    sx, sy = vx * t, vy * t
    ss = sx * sx + sy * sy
    inv = 1.0 / ss if ss > 0 else 0.0
    u = min(max(((px - ox) * sx + (py - oy) * sy) * inv, 0.0), 1.0)
    return math.hypot(px - ox - u * sx, py - oy - u * sy)


def _braking_meets(traj: list[tuple[float, float, float]], v: float, cfg: DwaConfig,
                   ox: float, oy: float, vx: float, vy: float, rj: float) -> bool:
    """Whether braking from ``v`` on the rollout's circle (after one control period of
    reaction) comes within ``rj`` of a moving obstacle's stretch before the AGV stands.

    The manoeuvre's place at each time is read off the constant-speed rollout, between
    its samples linearly, as the kernel does."""
    speed, dt, steps = abs(v), cfg.rollout_dt, cfg.rollout_steps
    if speed <= 1e-9:
        return False
    a, reaction = cfg.max_accel, cfg.control_period
    t_stop = reaction + (speed / a if a > 0 else math.inf)
    last = min(2 * steps + 1, math.ceil(t_stop / dt - 1e-9))
    for k in range(1, last + 1):
        t = k * dt
        if t <= reaction or a <= 0:
            s = speed * t
        else:
            tb = min(t - reaction, speed / a)
            s = speed * reaction + speed * tb - 0.5 * a * tb * tb
        q = min(s / (speed * dt), steps)
        n = min(int(q), steps - 1)
        f = q - n
        px = traj[n][0] + f * (traj[n + 1][0] - traj[n][0])
        py = traj[n][1] + f * (traj[n + 1][1] - traj[n][1])
        if _to_stretch(px, py, ox, oy, vx, vy, t) ** 2 < rj * rj:
            return True
    return False


def _in_way(pose: tuple[float, float, float], obs: Obstacles, cfg: DwaConfig) -> bool:
    """Whether the AGV, standing where it is, is in a moving obstacle's way (its stretch
    over the horizon comes within the contact distance)."""
    x0, y0, _ = pose
    horizon = cfg.rollout_steps * cfg.rollout_dt
    for o in range(len(obs)):
        ox, oy = float(obs.xy[o, 0]), float(obs.xy[o, 1])
        vx, vy = float(obs.velocity[o, 0]), float(obs.velocity[o, 1])
        if (vx, vy) == (0.0, 0.0):
            continue
        rj = contact_distance(x0, y0, ox, oy, float(obs.radius[o]), cfg.guard_radius)
        if _to_stretch(x0, y0, ox, oy, vx, vy, horizon) < rj:
            return True
    return False


def _escapes(grid: GridMap | None, pose: tuple[float, float, float], v: float, w: float,
             obs: Obstacles, cfg: DwaConfig, cap: float, sta_radius: float) -> bool:
    """Whether holding ``w`` and speeding up from ``v`` at the braking rate to ``cap``
    keeps clear of the walls and every obstacle's stretch over the horizon."""
    x, y, th0 = pose
    dt = cfg.rollout_dt
    speed = max(v, 0.0)
    others = [(float(obs.xy[o, 0]), float(obs.xy[o, 1]), float(obs.velocity[o, 0]),
               float(obs.velocity[o, 1]),
               contact_distance(x, y, float(obs.xy[o, 0]), float(obs.xy[o, 1]),
                                float(obs.radius[o]), cfg.guard_radius))
              for o in range(len(obs))]
    for k in range(1, cfg.rollout_steps + 1):
        th = th0 + w * ((k - 0.5) * dt)
        nxt = min(speed + cfg.max_accel * dt, cap)
        step = 0.5 * (speed + nxt) * dt
        x, y, speed = x + step * math.cos(th), y + step * math.sin(th), nxt
        if grid is not None and _clearance_at(grid, x, y) - sta_radius < 0:
            return False
        for ox, oy, vx, vy, rj in others:
            if _to_stretch(x, y, ox, oy, vx, vy, k * dt) < rj:
                return False
    return True


def _stop_distance(v: float, cfg: DwaConfig) -> float:
    """Metres to stop from ``v`` after one control period of reaction."""
    if cfg.max_accel == 0:
        return 0.0 if v == 0 else math.inf
    return abs(v) * cfg.control_period + v * v / (2.0 * cfg.max_accel)


def dwa_step_loop(grid: GridMap | None, pose: tuple[float, float, float],
                  velocity: tuple[float, float], target: tuple[float, float],
                  obstacles: Obstacles | None = None, *, config: DwaConfig | None = None,
                  speed_cap: float | None = None, target_reach: float = 0.0,
                  next_target: tuple[float, float] | None = None) -> ReferenceChoice:
    """The command :func:`planner.dwa.dwa_step` would give, computed one trajectory at a time."""
    cfg = config if config is not None else DwaConfig()
    # the same refined clearance field as DwaMap.from_grid (a no-op on a fine map)
    grid = refine_grid(grid) if grid is not None else None
    v_lo, v_hi, w_lo, w_hi = dynamic_window(velocity[0], velocity[1], cfg, speed_cap=speed_cap)
    improved = cfg.mode == "improved"
    steps = cfg.rollout_steps
    radius = cfg.guard_radius
    obs = obstacles if obstacles is not None else Obstacles.from_points(np.zeros((0, 2)))
    x0, y0, _ = pose
    c0 = _clearance_at(grid, x0, y0)
    sta_radius = static_guard(c0, radius, cfg.safety_margin)
    rows: list[tuple[float, float, float, float, float, float, bool, bool, bool]] = []
    in_way = improved and _in_way(pose, obs, cfg)
    cap = cfg.max_speed if speed_cap is None else min(cfg.max_speed, speed_cap)
    n_v, n_w = cfg.v_samples, cfg.w_samples
    ws = [w_lo if n_w == 1 else w_lo + (w_hi - w_lo) * j / (n_w - 1) for j in range(n_w)]
    # braking on the present circle is always a sample (see snap_present_yaw_rate)
    w_brake = braking_yaw_rate(float(velocity[0]), float(velocity[1]), v_lo)
    if ws[0] <= w_brake <= ws[-1]:
        nearest = min(range(n_w), key=lambda j: (abs(ws[j] - w_brake), j))
        ws[nearest] = w_brake
    for i in range(n_v):
        v = v_lo if n_v == 1 else v_lo + (v_hi - v_lo) * i / (n_v - 1)
        for w in ws:
            traj = _predict(pose, v, w, cfg)
            reached = [k for k, (px, py, _) in enumerate(traj)
                       if (px - target[0]) ** 2 + (py - target[1]) ** 2 <= target_reach ** 2]
            upto = reached[0] if reached else steps
            hit_sta = hit_still = steps + 1
            brakes_into = False
            sta_gap = cfg.static_range
            if grid is not None:
                for k in range(1, steps + 1):
                    gap = _clearance_at(grid, traj[k][0], traj[k][1]) - sta_radius
                    if gap < 0 and hit_sta > steps:
                        hit_sta = k
                    if k <= upto:
                        sta_gap = min(sta_gap, gap)
            dyn_gap = cfg.dynamic_range if improved else cfg.static_range
            for o in range(len(obs)):
                ox, oy = float(obs.xy[o, 0]), float(obs.xy[o, 1])
                vx, vy = (float(obs.velocity[o, 0]), float(obs.velocity[o, 1])) if improved \
                    else (0.0, 0.0)
                rj = contact_distance(x0, y0, ox, oy, float(obs.radius[o]), radius)
                for k in range(1, steps + 1):
                    # anywhere from here to where its velocity takes it (it may stop)
                    d = _to_stretch(traj[k][0], traj[k][1], ox, oy, vx, vy,
                                    k * cfg.rollout_dt)
                    if d < rj and k < hit_still and vx == 0.0 and vy == 0.0:
                        hit_still = k
                    dyn_gap = min(dyn_gap, d - rj)
                if (vx, vy) != (0.0, 0.0) and not brakes_into:
                    brakes_into = _braking_meets(traj, v, cfg, ox, oy, vx, vy, rj)
            if not improved:
                sta_gap, dyn_gap = min(sta_gap, dyn_gap), 0.0
            if not reached:
                xe, ye, the = traj[-1]
                err = math.atan2(target[1] - ye, target[0] - xe) - the
            elif next_target is not None:
                xe, ye, the = traj[reached[0]]
                err = math.atan2(next_target[1] - ye, next_target[0] - xe) - the
            else:
                err = 0.0
            err = (err + math.pi) % (2 * math.pi) - math.pi
            free = min(math.inf if h > steps else abs(v) * (h - 1) * cfg.rollout_dt
                       for h in (hit_sta, hit_still))
            free_sta = math.inf if hit_sta > steps else abs(v) * (hit_sta - 1) * cfg.rollout_dt
            heading = (math.pi - abs(err)) / math.pi
            escapes = in_way and _escapes(grid, pose, v, w, obs, cfg, cap, sta_radius)
            rows.append((v, w, heading, max(v, 0.0) / cfg.max_speed,
                         max(sta_gap, 0.0), max(dyn_gap, 0.0),
                         _stop_distance(v, cfg) <= free and not brakes_into,
                         escapes, _stop_distance(v, cfg) <= free_sta))
    if any(r[7] for r in rows):
        # in a mover's way: the candidates that speed out of it are the admissible ones
        rows = [(*r[:6], r[7] and r[8], r[7], r[8]) for r in rows]
    ok = [r for r in rows if r[6]]
    sums = [sum(r[q] for r in ok) for q in (2, 3, 4, 5)]
    weights = (cfg.heading_weight, cfg.velocity_weight,
               cfg.static_weight if improved else cfg.classic_distance_weight,
               cfg.dynamic_weight)
    best: tuple[float, float] | None = None
    best_score = -math.inf
    for r in rows:
        if not r[6]:
            continue
        score = sum(wq * r[q] / s for wq, q, s in zip(weights, (2, 3, 4, 5), sums, strict=True)
                    if s > 0)
        if score > best_score:
            best_score, best = score, (r[0], r[1])
    if best is None:
        return ReferenceChoice(None, None, -math.inf, 0)
    return ReferenceChoice(best[0], best[1], best_score, len(ok))
