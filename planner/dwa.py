"""The dynamic window approach (DWA): classic, and improved as in Sang et al. (2024).

One call, :func:`dwa_step`, is one control period: it builds the dynamic window
(velocity limits intersected with what the accelerations reach in one period),
samples it evenly (the present yaw rate always among the samples), rolls every
candidate ``(v, w)`` out over the prediction horizon on its exact unicycle arc,
drops those that could not brake before the first contact, scores the rest and
returns the best, all in one compiled pass (:mod:`planner.dwa_kernel`).

Admissibility is the braking-distance rule of Fox et al. (1997) with one
control period ``T`` of reaction: the distance to stop, ``|v| T + v^2 / (2 a)``,
must fit before the first contact along the rollout. With the reaction term
the rule is recursively feasible: braking on the present arc is always sampled,
and it stays admissible next period, so an AGV that starts admissible is never
left without a safe command by the known map (a newly seen obstacle still can).
A moving obstacle adds that the braking manoeuvre itself keep clear of it
(improved mode). Where the AGV, standing where it is, would be in a moving
obstacle's way within the horizon, braking keeps nothing clear: if some
candidates, holding their yaw rate and speeding up to the speed cap, keep clear
of the walls and of every sensed obstacle over the horizon, those (that can
stop before a wall) are the admissible ones instead; if none does, the rule
above stands.

Scores (each term divided by its sum over the admissible candidates, as in
Fox et al. and the paper's sources, then weighted):

- classic (the paper's equation 12): ``heading`` to the target, ``velocity``,
  ``dist`` to the nearest obstacle of any kind (map and sensed points, all
  taken where they are now);
- improved (the paper's section 3.2): ``heading`` to the target (the fusion
  planner passes the current global path node), ``velocity``, ``dist_sta`` to
  the known obstacles (the map's clearance field) and ``dist_dyna`` to the
  sensed unknown and moving obstacles, each moving one predicted along its
  velocity over the horizon.

``heading`` is ``(pi - |angle to target at the trajectory's end|) / pi`` (for a
rollout that reaches the target, see ``target_reach`` in :func:`dwa_step`),
``velocity`` is ``max(v, 0) / v_max``; the distances are surface gaps (m)
between the circular footprint and the obstacle, capped at a range beyond
which an obstacle does not matter.

Example::

    result = dwa_step(grid, (1.5, 1.5, 0.0), (0.0, 0.0), (10.0, 1.5))
    v, w = result.v, result.w
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from planner.dwa_kernel import (
    C_ADM,
    C_BRAKE_GAP,
    C_DYN,
    C_FREE,
    C_FREE_STA,
    C_HEAD,
    C_SCORE,
    C_STA,
    C_VEL,
    MODE_CLASSIC,
    MODE_IMPROVED,
    N_COLS,
    N_PARAMS,
    P_BRAKE,
    P_CTRL_DT,
    P_DT,
    P_DYN_RANGE,
    P_GY,
    P_HAS_NEXT,
    P_MAP_OX,
    P_MAP_RES,
    P_MARGIN,
    P_RADIUS,
    P_REACH,
    P_STA_RANGE,
    P_V0,
    P_V_CAP,
    P_V_MAX,
    P_W0,
    P_W_DYN,
    P_W_HEAD,
    P_W_STA,
    P_W_VEL,
    P_X,
    braking_yaw_rate,
    dwa_kernel,
)
from planner.errors import PlannerError
from planner.grid import GridMap
from planner.kinematics import rollouts

__all__ = [
    "DwaCandidates",
    "DwaConfig",
    "DwaInputError",
    "DwaMap",
    "DwaResult",
    "DwaWorkspace",
    "Obstacles",
    "dwa_step",
    "dynamic_window",
    "finite_numbers",
    "refine_grid",
]

DwaMode = Literal["classic", "improved"]


class DwaInputError(PlannerError, ValueError):
    """Bad input to the DWA: a non-finite pose, a negative limit, an empty window."""


@dataclass(frozen=True)
class DwaConfig:
    """Limits, horizon, sampling and weights of the DWA; defaults from the paper's Table 2.

    Attributes (SI units):
        max_speed, min_speed: forward speed limits, m/s (``min_speed < 0`` allows reversing).
        max_yaw_rate: |w| limit, rad/s.
        max_accel: linear acceleration and braking, m/s^2.
        max_yaw_accel: angular acceleration, rad/s^2.
        control_period: one control step, s (the window is what the accelerations
            reach in this time).
        predict_time: prediction horizon, s.
        rollout_dt: time between the poses checked along a rollout, s.
        v_samples, w_samples: evenly spaced samples across the window. The window is
            only +-0.04 m/s by +-0.17 rad/s at the paper's dynamics; 5 x 15 samples
            resolve it in 0.02 m/s and 0.024 rad/s steps.
        heading_weight, velocity_weight, static_weight, dynamic_weight: the paper's
            0.2 / 0.4 / 0.2 / 0.35 (improved mode).
        classic_distance_weight: the weight of the one distance term in classic mode;
            the paper gives none, the known-obstacle weight 0.2 is used.
        robot_radius: radius of the circular footprint, m.
        safety_margin: added to the footprint radius in every distance and contact
            test, m: it covers the error of the clearance samples (a few cm on the
            refined field near corners) and the motion between rollout samples.
        static_range, dynamic_range: distance terms are capped here, m: an obstacle
            farther than this from the footprint does not change a score.
        mode: ``"improved"`` or ``"classic"``.
    """

    max_speed: float = 2.0
    min_speed: float = 0.0
    max_yaw_rate: float = 0.7
    max_accel: float = 0.4
    max_yaw_accel: float = 1.7
    control_period: float = 0.1
    predict_time: float = 3.0
    rollout_dt: float = 0.1
    v_samples: int = 5
    w_samples: int = 15
    heading_weight: float = 0.2
    velocity_weight: float = 0.4
    static_weight: float = 0.2
    dynamic_weight: float = 0.35
    classic_distance_weight: float = 0.2
    robot_radius: float = 0.3
    safety_margin: float = 0.05
    static_range: float = 0.5
    dynamic_range: float = 2.0
    mode: DwaMode = "improved"

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_yaw_rate", "max_accel", "max_yaw_accel",
                     "control_period", "predict_time", "rollout_dt", "heading_weight",
                     "velocity_weight", "static_weight", "dynamic_weight",
                     "classic_distance_weight", "robot_radius", "safety_margin",
                     "static_range", "dynamic_range", "min_speed"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise DwaInputError(f"DwaConfig.{name} must be a finite number, got {value!r}")
            if name != "min_speed" and value < 0:
                raise DwaInputError(f"DwaConfig.{name} must be >= 0, got {value}")
        for name in ("max_speed", "control_period", "predict_time", "rollout_dt"):
            if getattr(self, name) <= 0:
                raise DwaInputError(f"DwaConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.min_speed > self.max_speed:
            raise DwaInputError(f"DwaConfig.min_speed {self.min_speed} exceeds "
                                f"max_speed {self.max_speed}")
        for name in ("v_samples", "w_samples"):
            n = getattr(self, name)
            if not isinstance(n, int) or n < 1:
                raise DwaInputError(f"DwaConfig.{name} must be an integer >= 1, got {n!r}")
        if self.mode not in ("classic", "improved"):
            raise DwaInputError(f"DwaConfig.mode must be 'classic' or 'improved', "
                                f"got {self.mode!r}")
        if self.rollout_steps < 1:
            raise DwaInputError("DwaConfig.predict_time must hold at least one rollout_dt")

    @property
    def guard_radius(self) -> float:
        """The radius every distance and contact test uses: footprint plus margin, m."""
        return self.robot_radius + self.safety_margin

    @property
    def rollout_steps(self) -> int:
        """Number of poses checked along each rollout (after the start)."""
        return round(self.predict_time / self.rollout_dt)

    @property
    def samples(self) -> int:
        """Number of (v, w) candidates per step."""
        return self.v_samples * self.w_samples


@dataclass(frozen=True, eq=False)
class Obstacles:
    """Sensed obstacles as discs: centres (N, 2) m, velocities (N, 2) m/s, radii (N,) m.

    ``rows``, when given, is the same data as one C-contiguous (N, 5) array of x, y, vx,
    vy, radius whose columns ``xy``, ``velocity`` and ``radius`` view (what
    :meth:`packed` hands the kernel without a copy); build with :meth:`from_rows`.
    ``agility``, when given, is (N,) m/s: how fast each obstacle may set off in any
    direction, whatever its velocity now (a person, who may turn or step out: about
    1.3 m/s; 0 for a pallet, or an AGV that follows the same rules as this one). The DWA
    predicts along the velocity; the fusion planner keeps a speed from which it stands
    before an agile obstacle could reach it. ``fleet``, when given, is (N,) bool: whether
    each obstacle is an AGV of this AGV's own fleet, whose way across this one's the
    fleet's traffic rules settle (the fusion planner does not give way to it as to an
    unknown mover crossing its path).

    Example: ``Obstacles.from_points([[3.0, 1.0]], velocities=[[0.0, 0.5]], radii=0.3)``.
    """

    xy: npt.NDArray[np.float64]
    velocity: npt.NDArray[np.float64]
    radius: npt.NDArray[np.float64]
    rows: npt.NDArray[np.float64] | None = field(default=None, repr=False)
    agility: npt.NDArray[np.float64] | None = field(default=None, repr=False)
    fleet: npt.NDArray[np.bool_] | None = field(default=None, repr=False)

    @classmethod
    def none(cls) -> Obstacles:
        """No sensed obstacle."""
        return cls.from_points(np.zeros((0, 2)))

    @classmethod
    def from_points(cls, xy: npt.ArrayLike, *, velocities: npt.ArrayLike | None = None,
                    radii: npt.ArrayLike | float = 0.0,
                    agility: npt.ArrayLike | float | None = None) -> Obstacles:
        """Validated obstacles; velocities default to 0 (static), radii to points, agility
        to none."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        n = len(pts)
        vel = (np.zeros((n, 2)) if velocities is None
               else np.asarray(velocities, dtype=np.float64).reshape(-1, 2))
        rad = np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,)).copy()
        agile = None if agility is None else \
            np.broadcast_to(np.asarray(agility, dtype=np.float64), (n,)).copy()
        if vel.shape != (n, 2):
            raise DwaInputError(f"obstacle velocities must be ({n}, 2), got {vel.shape}")
        for name, arr in (("positions", pts), ("velocities", vel), ("radii", rad),
                          ("agility", np.zeros(n) if agile is None else agile)):
            if not np.isfinite(arr).all():
                bad = int(np.flatnonzero(~np.isfinite(arr).reshape(n, -1).all(axis=1))[0])
                raise DwaInputError(f"obstacle {bad}: {name} must be finite")
        if (rad < 0).any():
            raise DwaInputError(f"obstacle {int(np.flatnonzero(rad < 0)[0])}: radius < 0")
        if agile is not None and (agile < 0).any():
            raise DwaInputError(f"obstacle {int(np.flatnonzero(agile < 0)[0])}: agility < 0")
        return cls(pts, vel, rad, None, agile)

    @classmethod
    def from_rows(cls, rows: npt.NDArray[np.float64],
                  agility: npt.NDArray[np.float64] | None = None,
                  fleet: npt.NDArray[np.bool_] | None = None) -> Obstacles:
        """Obstacles viewing a C-contiguous float64 (N, 5) array of x, y, vx, vy, radius
        (m, m/s), an (N,) agility (m/s) and an (N,) fleet mask if any, trusted to be
        finite with radii and agility >= 0 (a merger that built them checked)."""
        if rows.ndim != 2 or rows.shape[1] != 5 or rows.dtype != np.float64 \
                or not rows.flags.c_contiguous:
            raise DwaInputError(f"obstacle rows must be a C-contiguous float64 (N, 5) array, "
                                f"got {rows.dtype} {rows.shape}")
        if agility is not None and agility.shape != (len(rows),):
            raise DwaInputError(f"obstacle agility must be ({len(rows)},), got {agility.shape}")
        if fleet is not None and (fleet.shape != (len(rows),) or fleet.dtype != np.bool_):
            raise DwaInputError(f"the obstacles' fleet mask must be ({len(rows)},) bool, got "
                                f"{fleet.dtype} {fleet.shape}")
        return cls(rows[:, 0:2], rows[:, 2:4], rows[:, 4], rows, agility, fleet)

    def __len__(self) -> int:
        return len(self.xy)

    def packed(self) -> npt.NDArray[np.float64]:
        """The kernel's ``(N, 5)`` layout: x, y, vx, vy, obstacle radius (``rows`` if set)."""
        if self.rows is not None:
            return self.rows
        out = np.empty((len(self.xy), 5))
        out[:, 0:2] = self.xy
        out[:, 2:4] = self.velocity
        out[:, 4] = self.radius
        return out


@dataclass(frozen=True, eq=False)
class DwaCandidates:
    """Every candidate of one step, for viewers and tests. Arrays of length K.

    ``heading``, ``velocity``: raw terms in [0, 1]; ``dist_sta``, ``dist_dyna``:
    capped gaps (m; classic mode puts its one distance in ``dist_sta``);
    ``free_distance``: arc length (m) before the first contact (inf if none);
    ``score``: the weighted normalised sum, ``-inf`` where not admissible;
    ``trajectories``: (K, steps + 1, 3) poses.
    """

    v: npt.NDArray[np.float64]
    w: npt.NDArray[np.float64]
    heading: npt.NDArray[np.float64]
    velocity: npt.NDArray[np.float64]
    dist_sta: npt.NDArray[np.float64]
    dist_dyna: npt.NDArray[np.float64]
    free_distance: npt.NDArray[np.float64]
    admissible: npt.NDArray[np.bool_]
    score: npt.NDArray[np.float64]
    trajectories: npt.NDArray[np.float64]


class DwaResult(NamedTuple):
    """The command of one DWA step (a NamedTuple: one is built every control period).

    ``v`` m/s and ``w`` rad/s are the command; ``trajectory`` (steps + 1, 3) the
    chosen rollout (for a stop, the braking command's rollout); ``stop_reason``
    says why the DWA had to stop (no admissible candidate), None otherwise.
    """

    v: float
    w: float
    trajectory: npt.NDArray[np.float64]
    score: float
    admissible: int
    samples: int
    window: tuple[float, float, float, float]
    stop_reason: str | None = None
    candidates: DwaCandidates | None = None

    @property
    def stopped(self) -> bool:
        """Whether no admissible candidate was found and the command is a stop."""
        return self.stop_reason is not None


class DwaWorkspace:
    """What :func:`dwa_step` reuses from step to step for one config: the rollouts
    (steps + 1, K), the candidate table (K, columns) and the kernel's parameter vector
    with the config's constants filled in. One per controller; a step's result never
    refers to them.
    """

    def __init__(self, config: DwaConfig | None = None) -> None:
        cfg = config if config is not None else _DEFAULT
        steps, k = cfg.rollout_steps, cfg.samples
        self.config = cfg
        self.shape = (steps, k)
        self.xs = np.empty((steps + 1, k))
        self.ys = np.empty((steps + 1, k))
        self.table = np.empty((k, N_COLS))
        improved = cfg.mode == "improved"
        self.mode = MODE_IMPROVED if improved else MODE_CLASSIC
        p = np.zeros(N_PARAMS)
        p[P_DT], p[P_RADIUS], p[P_BRAKE] = cfg.rollout_dt, cfg.guard_radius, cfg.max_accel
        p[P_MARGIN] = cfg.safety_margin
        p[P_STA_RANGE], p[P_DYN_RANGE] = cfg.static_range, cfg.dynamic_range
        p[P_W_HEAD], p[P_W_VEL] = cfg.heading_weight, cfg.velocity_weight
        p[P_W_STA] = cfg.static_weight if improved else cfg.classic_distance_weight
        p[P_W_DYN], p[P_V_MAX], p[P_CTRL_DT] = cfg.dynamic_weight, cfg.max_speed, \
            cfg.control_period
        self.params = p
        # the dynamic window's constants (see dynamic_window)
        self.window_limits = (cfg.max_accel * cfg.control_period,
                              cfg.max_yaw_accel * cfg.control_period, cfg.min_speed,
                              cfg.max_speed, cfg.max_yaw_rate)
        self._map: DwaMap | None = None
        self._set_map(None)

    def _set_map(self, local: DwaMap | None) -> None:
        self._map = local
        geometry = local.geometry if local is not None else (0.0, 0.0, 1.0, 0.0, 1.0)
        self.params[P_MAP_OX:P_MAP_RES + 1] = geometry

    def prepare(self, local: DwaMap | None) -> npt.NDArray[np.float64]:
        """The parameter vector, with ``local``'s geometry (set again only on a new map)."""
        if local is not self._map:
            self._set_map(local)
        return self.params


@dataclass(frozen=True, eq=False)
class DwaMap:
    """A known map prepared for the kernel: its clearance field (m) with a one-cell
    border of zeros, and its geometry. Build it once per map and pass it to every
    :func:`dwa_step` (a :class:`GridMap` passed instead is prepared on each call).
    """

    padded_clearance: npt.NDArray[np.float64]
    geometry: tuple[float, float, float, float, float]

    @classmethod
    def from_grid(cls, grid: GridMap, *, max_cell_m: float = 0.1) -> DwaMap:
        """Prepare ``grid``: refine it to cells of at most ``max_cell_m`` (m), pad its
        clearance field, keep origin, yaw and resolution.

        Bilinear samples of a clearance field between coarse cell centres are far off
        near obstacle corners (up to 0.4 m on a 1 m grid); on the refined field the
        error is below ``max_cell_m``.
        """
        fine = refine_grid(grid, max_cell_m=max_cell_m)
        ox, oy, yaw = fine.origin
        padded = np.ascontiguousarray(np.pad(fine.clearance, 1, constant_values=0.0))
        padded.setflags(write=False)
        return cls(padded, (ox, oy, math.cos(yaw), math.sin(yaw), fine.resolution))


def refine_grid(grid: GridMap, *, max_cell_m: float = 0.1) -> GridMap:
    """The same map with each cell split into k x k cells of at most ``max_cell_m`` (m).

    Its clearance field then gives the distance to the obstacles' squares to within a
    fine cell, where the coarse one, sampled between centres, rounds corners off.
    """
    if not (math.isfinite(max_cell_m) and max_cell_m > 0):
        raise DwaInputError(f"max_cell_m must be positive metres, got {max_cell_m}")
    k = max(1, math.ceil(grid.resolution / max_cell_m - 1e-9))
    if k == 1:
        return grid
    cells = np.repeat(np.repeat(grid.cells, k, axis=0), k, axis=1)
    return GridMap(cells, resolution=grid.resolution / k, origin=grid.origin,
                   name=grid.name, unknown_is_obstacle=grid.unknown_is_obstacle)


def dynamic_window(v: float, w: float, config: DwaConfig, *,
                   speed_cap: float | None = None) -> tuple[float, float, float, float]:
    """``(v_lo, v_hi, w_lo, w_hi)``: the velocities reachable in one control period.

    ``speed_cap`` (m/s) lowers the top speed for this step (an approach to the goal);
    when the cap is below what braking reaches, the window keeps its braking edge.
    Raises :class:`DwaInputError` when the window is empty (the present velocity
    lies farther outside the limits than one period of acceleration).
    """
    dv = config.max_accel * config.control_period
    dw = config.max_yaw_accel * config.control_period
    v_top = config.max_speed
    if speed_cap is not None:
        if not math.isfinite(speed_cap) or speed_cap < 0:
            raise DwaInputError(f"speed_cap must be >= 0 m/s, got {speed_cap}")
        v_top = min(v_top, max(speed_cap, v - dv, config.min_speed))
    v_lo, v_hi = max(config.min_speed, v - dv), min(v_top, v + dv)
    w_lo, w_hi = max(-config.max_yaw_rate, w - dw), min(config.max_yaw_rate, w + dw)
    if v_lo > v_hi or w_lo > w_hi:
        raise DwaInputError(
            f"empty dynamic window: velocity ({v:.3f} m/s, {w:.3f} rad/s) is more than one "
            f"period of acceleration outside the limits [{config.min_speed}, {v_top}] m/s, "
            f"[-{config.max_yaw_rate}, {config.max_yaw_rate}] rad/s")
    return (v_lo, v_hi, w_lo, w_hi)


def _window(v: float, w: float, limits: tuple[float, float, float, float, float],
            speed_cap: float | None, cfg: DwaConfig) -> tuple[float, float, float, float]:
    """:func:`dynamic_window` from a workspace's constants (dv, dw, v_min, v_max, w_max);
    the full function for its errors."""
    dv, dw, v_min, v_max, w_max = limits
    v_top = v_max
    if speed_cap is not None:
        if not speed_cap >= 0 or speed_cap == math.inf:
            return dynamic_window(v, w, cfg, speed_cap=speed_cap)
        v_top = min(v_top, max(speed_cap, v - dv, v_min))
    v_lo, v_hi = max(v_min, v - dv), min(v_top, v + dv)
    w_lo, w_hi = max(-w_max, w - dw), min(w_max, w + dw)
    if v_lo > v_hi or w_lo > w_hi:
        return dynamic_window(v, w, cfg, speed_cap=speed_cap)
    return (v_lo, v_hi, w_lo, w_hi)


def finite_numbers(name: str, value: object, n: int) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats, or a :class:`DwaInputError` naming ``name``."""
    # the common case first, cheaply (called several times per AGV per period): a tuple of
    # n floats whose sum is finite (one that overflows is checked the long way below)
    if type(value) is tuple and len(value) == n:
        if n == 2:
            a, b = value
            if type(a) is float and type(b) is float and math.isfinite(a + b):
                return value
        elif n == 3:
            a, b, c = value
            if type(a) is float and type(b) is float and type(c) is float \
                    and math.isfinite(a + b + c):
                return value
    try:
        vals = tuple(map(float, value))  # type: ignore[call-overload]
    except (TypeError, ValueError):
        raise DwaInputError(f"{name} must be {n} numbers, got {value!r}") from None
    if len(vals) != n or not all(map(math.isfinite, vals)):
        raise DwaInputError(f"{name} must be {n} finite numbers, got {value!r}")
    return vals


def dwa_step(grid: GridMap | DwaMap | None, pose: tuple[float, float, float],
             velocity: tuple[float, float], target: tuple[float, float],
             obstacles: Obstacles | None = None, *, config: DwaConfig | None = None,
             speed_cap: float | None = None, target_reach: float = 0.0,
             next_target: tuple[float, float] | None = None,
             with_candidates: bool = False, workspace: DwaWorkspace | None = None) -> DwaResult:
    """One DWA control step.

    Args:
        grid: the known map (its clearance field gives ``dist_sta`` and the static
            collisions), best prepared once as a :class:`DwaMap`; None for open space.
        pose: (x m, y m, theta rad) in the map frame.
        velocity: the present (v m/s, w rad/s).
        target: (x m, y m) the heading term aims at: the goal (classic) or the current
            global path node (improved, from the fusion planner).
        obstacles: sensed discs, moving ones with their velocities.
        config: limits, weights and mode; :class:`DwaConfig` defaults if None.
        speed_cap: lower top speed for this step, m/s (braking to a goal).
        target_reach: a rollout that comes within this distance (m) of the target
            has reached it: its heading is scored where it gets there, against the
            direction to ``next_target`` (or as perfect, without one). 0, the paper's
            DWA, scores only the final heading, which makes every rollout that would
            overshoot a near target look bad, so the DWA crawls up to each target;
            the fusion planner passes its waypoint tolerance and the next path node.
        next_target: (x m, y m), the target after this one.
        with_candidates: also return every candidate with its terms and rollout.
        workspace: scratch arrays for this config, reused from step to step (a controller
            keeps one); None allocates them for this call.

    Returns:
        A :class:`DwaResult`. With no admissible candidate it is a stop: the hardest
        braking the window allows, on the sampled yaw rate that keeps the most room
        before the first contact, with ``stop_reason`` set; it never raises for that.

    Raises:
        DwaInputError: a non-finite pose, velocity or target, or an empty window.
    """
    cfg = config if config is not None else _DEFAULT
    x, y, th = finite_numbers("pose", pose, 3)
    v0, w0 = finite_numbers("velocity", velocity, 2)
    gx, gy = finite_numbers("target", target, 2)
    ws = workspace if workspace is not None else DwaWorkspace(cfg)
    if ws.config is not cfg and ws.config != cfg:
        raise DwaInputError("the DWA workspace was made for another DwaConfig")
    v_lo, v_hi, w_lo, w_hi = _window(v0, w0, ws.window_limits, speed_cap, cfg)
    if not (math.isfinite(target_reach) and target_reach >= 0):
        raise DwaInputError(f"target_reach must be >= 0 m, got {target_reach}")
    nx, ny = (0.0, 0.0) if next_target is None else finite_numbers("next_target",
                                                                    next_target, 2)
    local = DwaMap.from_grid(grid) if isinstance(grid, GridMap) else grid
    field_ = local.padded_clearance if local is not None else _NO_FIELD
    p = ws.prepare(local)
    p[P_X:P_GY + 1] = (x, y, th, v_lo, v_hi, w_lo, w_hi, gx, gy)
    p[P_REACH:P_HAS_NEXT + 1] = (target_reach, nx, ny, 0.0 if next_target is None else 1.0)
    p[P_W0], p[P_V0] = w0, v0
    p[P_V_CAP] = cfg.max_speed if speed_cap is None else min(cfg.max_speed, speed_cap)
    packed = obstacles.packed() if obstacles is not None and len(obstacles) else _NO_OBSTACLES
    steps = ws.shape[0]
    table, traj = ws.table, np.empty((steps + 1, 3))
    best, admissible = dwa_kernel(p, cfg.v_samples, cfg.w_samples, steps, ws.mode, field_,
                                  local is not None, packed, ws.xs, ws.ys, table, traj)
    candidates = _candidates(table, (x, y, th), cfg) if with_candidates else None
    window = (v_lo, v_hi, w_lo, w_hi)
    if best < 0:
        v_stop, w_stop = _braking_command(table, cfg, (v0, w0))
        stop_traj = rollouts((x, y, th), [v_stop], [w_stop], dt=cfg.rollout_dt,
                             steps=steps)[0]
        reason = (f"no admissible trajectory: all {cfg.samples} candidates in the window "
                  f"v [{v_lo:.2f}, {v_hi:.2f}] m/s, w [{w_lo:.2f}, {w_hi:.2f}] rad/s "
                  f"hit an obstacle within their braking distance")
        return DwaResult(v_stop, w_stop, stop_traj, -math.inf, 0, cfg.samples, window,
                         reason, candidates)
    return DwaResult(float(table[best, 0]), float(table[best, 1]), traj,
                     float(table[best, C_SCORE]), admissible, cfg.samples, window, None,
                     candidates)


def _braking_command(table: npt.NDArray[np.float64], cfg: DwaConfig,
                     velocity: tuple[float, float]) -> tuple[float, float]:
    """The stop when nothing is admissible: the hardest braking the window allows, on the
    present circle (:func:`planner.dwa_kernel.braking_yaw_rate`) when the known map
    leaves it its braking distance (it had a period ago), else on the sampled yaw rate
    whose braking manoeuvre keeps farthest from the sensed obstacles among those the map
    leaves room, else (the map leaves none) the one that keeps the most room before any
    contact.

    An obstacle that came too near (a person stepping into the lane) makes every
    candidate inadmissible. Braking on the way it was going is what the others around
    expect; a swerve at a creep hardly moves the footprint aside, and may turn it into
    the person, who stops at the lane's edge, or into a wall.
    """
    n_w = cfg.w_samples
    speeds = table[::n_w, 0]
    i = int(np.argmin(np.abs(speeds)))
    rows = table[i * n_w:(i + 1) * n_w]
    v = float(speeds[i])
    stop = abs(v) * cfg.control_period + (v * v / (2.0 * cfg.max_accel) if cfg.max_accel > 0
                                          else (0.0 if v == 0.0 else math.inf))
    safe = rows[:, C_FREE_STA] >= stop
    on_circle = int(np.argmin(np.abs(rows[:, 1] - braking_yaw_rate(*velocity, v))))
    if safe[on_circle]:
        return v, float(rows[on_circle, 1])
    if safe.any():
        j = int(np.argmax(np.where(safe, rows[:, C_BRAKE_GAP], -math.inf)))
    else:
        j = int(np.argmax(rows[:, C_FREE]))
    return v, float(rows[j, 1])


def _candidates(table: npt.NDArray[np.float64], pose: tuple[float, float, float],
                cfg: DwaConfig) -> DwaCandidates:
    trajs = rollouts(pose, table[:, 0], table[:, 1], dt=cfg.rollout_dt,
                     steps=cfg.rollout_steps)
    return DwaCandidates(
        v=table[:, 0].copy(), w=table[:, 1].copy(), heading=table[:, C_HEAD].copy(),
        velocity=table[:, C_VEL].copy(), dist_sta=table[:, C_STA].copy(),
        dist_dyna=table[:, C_DYN].copy(), free_distance=table[:, C_FREE].copy(),
        admissible=table[:, C_ADM] > 0, score=table[:, C_SCORE].copy(), trajectories=trajs)


_DEFAULT = DwaConfig()
_NO_FIELD = np.zeros((3, 3))
_NO_OBSTACLES = np.zeros((0, 5))
