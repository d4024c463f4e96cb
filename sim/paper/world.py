"""A tiny discrete-time world for the paper's experiments: one AGV, unknown obstacles, movers.

Not the fleet simulator: one unicycle AGV stepped every ``dt`` seconds, the
known map, unknown static discs (not on the map, seen only by the sensor) and
moving discs that ping-pong along a segment at constant speed (they pass
through walls: they stand for people and forklifts on their own routes). The
sensor reports every unknown or moving disc whose centre lies within
``sensor_range`` of the AGV, with its true velocity; 8 m by default, because at
2 m/s the paper's AGV needs 4.4 m to stop and must see farther than that.

A collision is the onset of contact: the footprint overlapping a wall (the
exact distance to the blocked cells' squares) or a disc; the AGV is kinematic and drives on, so each
episode counts every contact it starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from planner.dwa import Obstacles
from planner.grid import GridMap
from planner.kinematics import arc_pose, limit_command

__all__ = [
    "Controller",
    "Episode",
    "Mover",
    "Scenario",
    "run_episode",
    "wall_distance",
]


@dataclass(frozen=True)
class Mover:
    """A disc moving back and forth between ``a`` and ``b`` (m) at ``speed`` m/s.

    ``phase`` (s) shifts where on its beat it starts.
    """

    a: tuple[float, float]
    b: tuple[float, float]
    speed: float
    radius: float = 0.3
    phase: float = 0.0

    def state(self, t: float) -> tuple[float, float, float, float]:
        """(x, y, vx, vy) at time ``t`` s."""
        ax, ay = self.a
        dx, dy = self.b[0] - ax, self.b[1] - ay
        length = math.hypot(dx, dy)
        if length == 0 or self.speed == 0:
            return (ax, ay, 0.0, 0.0)
        s = ((t + self.phase) * self.speed) % (2 * length)
        sign = 1.0 if s <= length else -1.0
        s = s if s <= length else 2 * length - s
        ux, uy = dx / length, dy / length
        return (ax + ux * s, ay + uy * s, sign * ux * self.speed, sign * uy * self.speed)


@dataclass(frozen=True, eq=False)
class Scenario:
    """The world of one episode. ``unknown``: (N, 3) x, y, radius (m) of static discs."""

    grid: GridMap
    start: tuple[float, float, float]
    goal: tuple[float, float, float | None]
    unknown: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    movers: tuple[Mover, ...] = ()
    sensor_range: float = 8.0
    name: str = ""


class Controller(Protocol):
    """What drives the AGV: one command per period; whether it has stopped for good
    (``done``) and whether that was at the goal (``reached``)."""

    def step(self, pose: tuple[float, float, float], velocity: tuple[float, float],
             obstacles: Obstacles, t: float) -> tuple[float, float]: ...

    @property
    def done(self) -> bool: ...

    @property
    def reached(self) -> bool: ...


@dataclass(frozen=True, eq=False)
class Episode:
    """What happened: the driven poses (T, 3), times (T,), mover tracks (T, M, 2), and KPIs.

    ``reached``: the controller stopped within the goal tolerance; ``collisions``:
    contact onsets, ``contacts`` what each was with (wall, unknown, mover) and
    ``contact_speeds`` the AGV's speed then (m/s) and ``contact_points`` where it
    stood (x, y m); ``min_gap_m``: the smallest gap
    between the footprint and any wall or disc; ``length_m``: distance driven;
    ``time_s``: until done or timeout.
    """

    poses: npt.NDArray[np.float64]
    times: npt.NDArray[np.float64]
    mover_tracks: npt.NDArray[np.float64]
    reached: bool
    collisions: int
    min_gap_m: float
    length_m: float
    time_s: float
    contacts: tuple[str, ...] = ()
    contact_speeds: tuple[float, ...] = ()
    contact_points: tuple[tuple[float, float], ...] = ()


_KINDS = ("wall", "unknown", "mover")
_RELEASE_M = 0.01


def wall_distance(grid: GridMap, x: float, y: float, *, reach_cells: int = 3) -> float:
    """Exact distance (m) from a map-frame point to the nearest blocked cell's square or
    the map's edge, looked for within ``reach_cells`` cells (beyond: that far at least).

    The grid's clearance field, sampled between cell centres, rounds obstacle
    corners off by up to 0.4 m on a 1 m grid; contacts are judged exactly here.
    """
    fx, fy = grid.world_to_cell_float(x, y)
    res = grid.resolution
    # distance to the map's edge, which counts as a wall
    edge = min(fx + 0.5, grid.width - 0.5 - fx, fy + 0.5, grid.height - 0.5 - fy) * res
    if edge <= 0:
        return 0.0
    cx, cy = round(fx), round(fy)
    x0, x1 = max(cx - reach_cells, 0), min(cx + reach_cells, grid.width - 1)
    y0, y1 = max(cy - reach_cells, 0), min(cy + reach_cells, grid.height - 1)
    block = grid.blocked[y0:y1 + 1, x0:x1 + 1]
    best = min(edge, (reach_cells + 0.5) * res)
    if block.any():
        ys, xs = np.nonzero(block)
        gx = np.maximum(np.abs(xs + x0 - fx) - 0.5, 0.0)
        gy = np.maximum(np.abs(ys + y0 - fy) - 0.5, 0.0)
        best = min(best, float(np.hypot(gx, gy).min()) * res)
    return best


def _gaps(scn: Scenario, x: float, y: float, movers: npt.NDArray[np.float64],
          radius: float) -> tuple[float, float, float]:
    """Gaps (m) between the footprint and the walls, the unknown discs, the movers."""
    wall = wall_distance(scn.grid, x, y) - radius
    unknown = mover = math.inf
    if len(scn.unknown):
        d = np.hypot(scn.unknown[:, 0] - x, scn.unknown[:, 1] - y) - scn.unknown[:, 2]
        unknown = float(d.min()) - radius
    if len(movers):
        d = np.hypot(movers[:, 0] - x, movers[:, 1] - y) - movers[:, 4]
        mover = float(d.min()) - radius
    return (wall, unknown, mover)


def _sensed(scn: Scenario, x: float, y: float, movers: npt.NDArray[np.float64]) -> Obstacles:
    rows = [np.column_stack([scn.unknown[:, :2], np.zeros((len(scn.unknown), 2)),
                             scn.unknown[:, 2]]), movers]
    allx = np.vstack(rows)
    near = np.hypot(allx[:, 0] - x, allx[:, 1] - y) <= scn.sensor_range
    sel = allx[near]
    return Obstacles.from_points(sel[:, :2], velocities=sel[:, 2:4], radii=sel[:, 4])


def run_episode(scn: Scenario, controller: Controller, *, radius: float, dt: float = 0.1,
                max_time_s: float = 120.0, limits: dict[str, float] | None = None) -> Episode:
    """Step ``controller`` in ``scn`` every ``dt`` s until it is done or ``max_time_s``.

    ``limits`` (max_accel, max_yaw_accel, max_speed, min_speed, max_yaw_rate) clip
    every command as a vehicle would; defaults are the paper's.
    """
    lim = {"max_accel": 0.4, "max_yaw_accel": 1.7, "max_speed": 2.0, "min_speed": -0.5,
           "max_yaw_rate": 0.7} | (limits or {})
    pose = scn.start
    vel = (0.0, 0.0)
    poses, times, tracks = [pose], [0.0], []
    collisions, in_contact, min_gap = 0, False, math.inf
    contacts: list[str] = []
    contact_speeds: list[float] = []
    contact_points: list[tuple[float, float]] = []
    steps = round(max_time_s / dt)
    t = 0.0
    for k in range(steps + 1):
        t = k * dt
        movers = np.array([(*m.state(t), m.radius) for m in scn.movers]).reshape(-1, 5)
        tracks.append(movers[:, :2].copy())
        gaps = _gaps(scn, pose[0], pose[1], movers, radius)
        gap = min(gaps)
        min_gap = min(min_gap, gap)
        if gap < 0 and not in_contact:
            collisions += 1
            contacts.append(_KINDS[int(np.argmin(gaps))])
            contact_speeds.append(abs(vel[0]))
            contact_points.append((pose[0], pose[1]))
            in_contact = True
        elif gap > _RELEASE_M:
            # a contact ends only with a clear gap: grazing along a wall is one contact
            in_contact = False
        if controller.done or k == steps:
            break
        v_cmd, w_cmd = controller.step(pose, vel, _sensed(scn, pose[0], pose[1], movers), t)
        vel = limit_command(v_cmd, w_cmd, *vel, dt=dt, max_accel=lim["max_accel"],
                            max_yaw_accel=lim["max_yaw_accel"],
                            v_range=(lim["min_speed"], lim["max_speed"]),
                            max_yaw_rate=lim["max_yaw_rate"])
        pose = arc_pose(*pose, vel[0], vel[1], dt)
        poses.append(pose)
        times.append(t + dt)
    arr = np.array(poses)
    length = float(np.hypot(*np.diff(arr[:, :2], axis=0).T).sum()) if len(arr) > 1 else 0.0
    m = len(scn.movers)
    track_arr = np.array(tracks[:len(arr)]).reshape(len(arr), m, 2) if m else \
        np.zeros((len(arr), 0, 2))
    return Episode(arr, np.array(times), track_arr, bool(controller.reached), collisions,
                   min_gap, length, float(times[-1]), tuple(contacts),
                   tuple(contact_speeds), tuple(contact_points))
