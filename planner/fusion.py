"""The fusion planner of Sang et al. (2024): improved A* for the way, improved DWA for the road.

One :class:`FusionPlanner` per AGV and per goal. Each control period it takes the
AGV's pose and velocity and what its sensors see (discs, with velocities where
known) and returns a command ``(v m/s, w rad/s)`` with a :class:`Decision` that
says what it did and why, for a viewer or a log.

What it does, in order:

1. Plans the global path (improved A*, smoothed) on the known map inflated by
   the footprint radius, and takes the path's key inflection points (the
   smoothed waypoints) as successive DWA targets; a target is passed when the
   AGV comes within ``waypoint_tolerance_m`` of it and the next one is in sight
   (within 0.3 m, always). Where a smoothed segment
   passes a corner closer than the footprint radius plus ``footprint_margin_m``
   (on a 1 m grid inflation by 0.3 m blocks nothing), the key points are pulled
   again over the searched cells with that clearance as the test.
2. Rounds each key point with the widest circular arc that keeps the path's
   clearance, samples the result every 0.1 m and gives it a speed profile:
   ``v(s) = min(v_max, w_max r(s))`` (``r`` the arc's radius), lowered by a backward
   pass so that the AGV brakes in time for the next arc (the forward pass is the
   DWA's window). Drives each period with the improved DWA: its heading term aims at
   a point ahead on the smoothed path (``carrot_min_m``, or ``carrot_time_s`` at the
   present speed, at most ``carrot_max_m``, and at least twice the AGV's distance
   from the path), scored where a rollout reaches it against the curve 1 m beyond;
   where the straight way there leaves the guarded footprint no room, it aims at the
   key point instead, scored against the next key point (the paper's DWA scores the
   heading at the end of a 3 s rollout, which overshoots a near target and makes the
   AGV crawl). Speed caps that the paper does not have keep its 2 m/s dynamics on a
   1 m grid: the profile, the braking distance to the final goal, a turn-onto-target
   speed (the arc through the path node the AGV heads for, tangent to the heading;
   not through the look-ahead point, which from beside the path would hold the AGV
   at a crawl until it is back on it), and a speed to stand before the sweep of a
   mover crossing the path ahead unless the AGV is through 1 s before it comes (not
   for an AGV of the fleet, ``Obstacles.fleet``: the traffic rules settle that). A
   slow obstacle blocking the way ahead sets no cap of its own: the DWA brakes for
   it, and the replan sets off round it.
3. Stops at the final goal within ``goal_tolerance_m``, then turns in place to
   the goal heading (if one is given) within ``heading_tolerance_rad``. The last
   ``approach_radius_m`` are driven by a plain turn-and-roll controller when no
   obstacle is near: a DWA, scoring the heading at the end of its rollouts,
   tends to orbit a goal it approaches slowly at an angle. For the same reason
   a target more than ``turn_in_place_rad`` off the heading is first faced by
   turning on the spot (the speed cap has slowed the AGV to a creep by then); in
   a tight spot (walls within 0.25 m of the guarded footprint) already one more
   than ``tight_turn_rad`` off, since creeping forward there only closes in.
   Setting off towards a goal, the AGV aims at the path node (the paper's way)
   until it first faces the look-ahead point within ``start_turn_rad``: aimed at
   a point 1 m ahead on the smoothed path from a station with its way 1 rad
   aside, the DWA swings it past the path's first arc until it faces away from
   the next key point and has to turn round.
   An AGV at rest inside its safety margin by a wall or an obstacle at rest,
   whose DWA would have it stand, first backs out of the margin; one that the
   people cap holds at rest beside a person at rest first turns past them
   (:mod:`planner.escapes`).
4. Replans when an obstacle that has stayed (slower than ``static_speed_mps``)
   has blocked the path ahead for ``blocked_after_s``, stamping it into its own
   copy of the map (:class:`~planner.obstacle_memory.ObstacleMemory`, which
   forgets a stamp once the obstacle has gone), or when the AGV is more than
   ``off_path_m`` from the path. Replans are at least ``replan_retry_s`` apart.
   The way round keeps ``stamp_berth_m`` more room from the stamped obstacles than
   the footprint needs, where that costs little length (``berth_detour``,
   ``berth_detour_m``): a path that grazes an unknown obstacle has the DWA slow
   down past it (its unknown-obstacle term scores the gap up to 2 m). A blocked
   way with no way round is kept: the DWA stops short of the obstacle and the
   watchdog takes over. An obstacle within 0.3 m of one stamped already
   does not count as blocking: the path in force was planned round it, and planning
   again would find the same way (the DWA passes it).
5. Watches progress and recovers when stuck (:mod:`planner.fusion_watchdog`):
   a blocked AGV waits and replans, it does not give up on a way that may
   clear. A replan that finds no way at all stops the AGV (``no-path``) and is
   retried every ``replan_retry_s``.

Example::

    fp = FusionPlanner(grid, goal=(18.5, 18.5, None))
    cmd = fp.step((1.5, 1.5, 0.0), (0.0, 0.0), Obstacles.none(), t=0.0)
    cmd.v, cmd.w, cmd.decision.mode
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from planner.angles import wrap_angle
from planner.astar import SearchWorkspace, astar, improved_astar
from planner.dwa import (
    DwaInputError,
    DwaMap,
    DwaResult,
    DwaWorkspace,
    Obstacles,
    dwa_step,
    finite_numbers,
    refine_grid,
)
from planner.errors import InvalidEndpointError, NoPathError, PlannerError
from planner.escapes import ESCAPE_WHAT, PAST_PEOPLE_TURN_RAD, PAST_PEOPLE_WHAT, Escapes
from planner.fusion_kernel import (
    agile_speed,
    clearance_at,
    crossing_speed,
    curve_point,
    curve_point_from,
    curve_speed,
    first_blocking,
    nearest_gap,
    nearest_hidden,
    nearest_on_curve,
    polyline_distance,
    segment_clear,
    speed_profile,
    suffix_lengths,
    threatened,
    yielding_stand_speed,
)
from planner.fusion_types import (
    RECOVERING_MODES,
    Decision,
    FusionCommand,
    FusionConfig,
    Mode,
    sight_speed,
)
from planner.fusion_watchdog import Watchdog
from planner.global_planner import snap_to_free
from planner.grid import GridMap
from planner.obstacle_memory import ObstacleMemory
from planner.smoothing import smooth_path

__all__ = [
    "Decision",
    "FusionCommand",
    "FusionConfig",
    "FusionPlanner",
    "Mode",
    "sight_speed",
]

# a target this close (m) is passed whether or not the next one is in sight
_PASS_ANYWAY_M = 0.3
# a new path that runs into a slow sensed obstacle is planned again round it this often
_RESTAMPS = 3
_NO_ROWS = np.zeros((0, 5))
_NO_ROWS.setflags(write=False)
_NO_OBSTACLES = Obstacles.none()
_NO_AGILITY = np.zeros(0)
_NO_AGILITY.setflags(write=False)
_NO_FLEET = np.zeros(0, dtype=np.bool_)
_NO_FLEET.setflags(write=False)
# give way to a mover unless through this long (s) before it comes
_CROSSING_SPARE_S = 1.0
# and stand this far (m) short of its way
_CROSSING_SHORT_M = 0.25
# the smoothed path is sampled this often (m)
_CURVE_STEP_M = 0.1
# a corner's arc is tried this many times, each time with 3/4 of the tangent length before
_FILLET_TRIES = 6
# a sensed obstacle this close (m) to a stamped one is the one the path was planned round
_PLANNED_ROUND_M = 0.3



class FusionPlanner(Watchdog, Escapes):
    """A stateful controller for one AGV driving to one goal; see the module docstring.

    Args:
        grid: the known map (walls, machines).
        goal: (x m, y m, heading rad or None) in the map frame.
        config: tolerances and timers.
        plan_grid: ``grid`` already inflated by the planning inflation, to share one
            among the planners of many AGVs and goals on one map; None inflates here.
        local_map: ``DwaMap.from_grid(grid)``, to share likewise; None prepares it here.
        fine_grid: ``refine_grid(grid)``, to prepare ``local_map`` from when it is None.
        search: an A* workspace for ``plan_grid``'s shape, to share likewise (one
            thread at a time); None makes one here.
        walkways: (N, 2) m, points along where people walk (a site's walkways, densely
            sampled), or None. A person a wall hides may step out from any of them, so
            near one the AGV cannot see it keeps a speed it stands from before such a
            person reaches it (as for a person it sees: ``agile_*``, within the sight
            range).
        memory: the obstacle memory to stamp into and plan on, made for ``plan_grid``
            (:meth:`new_memory`), to share among one AGV's planners one after the other;
            None makes one here.
    """

    def __init__(self, grid: GridMap, goal: tuple[float, float, float | None], *,
                 config: FusionConfig | None = None, plan_grid: GridMap | None = None,
                 local_map: DwaMap | None = None, fine_grid: GridMap | None = None,
                 search: SearchWorkspace | None = None,
                 walkways: npt.NDArray[np.float64] | None = None,
                 memory: ObstacleMemory | None = None) -> None:
        self.config = cfg = config if config is not None else FusionConfig()
        gx, gy, gth = goal
        if not (math.isfinite(gx) and math.isfinite(gy)) or (
                gth is not None and not math.isfinite(gth)):
            raise DwaInputError(f"goal must be finite (x, y[, heading]), got {goal}")
        self.grid = grid
        self.goal = (float(gx), float(gy))
        self.goal_heading = None if gth is None else float(gth)
        radius = cfg.dwa.robot_radius
        inflation = radius if cfg.inflation_m is None else cfg.inflation_m
        if plan_grid is not None and (plan_grid.cells.shape != grid.cells.shape
                                      or plan_grid.resolution != grid.resolution
                                      or plan_grid.origin != grid.origin):
            raise DwaInputError("plan_grid must be an inflated copy of grid: same shape, "
                                "resolution and origin")
        plan = plan_grid if plan_grid is not None else grid.inflate(inflation)
        if search is not None and (search.height, search.width) != grid.cells.shape:
            raise DwaInputError(f"the search workspace is for {search.width} x "
                                f"{search.height} cells, the grid has {grid.width} x "
                                f"{grid.height}")
        self._search_ws = search if search is not None else SearchWorkspace.for_grid(grid)
        # clearance to the obstacles' squares to within 0.1 m (see planner.dwa.refine_grid)
        if local_map is None:
            local_map = DwaMap.from_grid(fine_grid if fine_grid is not None
                                         else refine_grid(grid))
        self._local = local_map
        self._field = local_map.padded_clearance
        self._geom = local_map.geometry
        self._dwa_ws = DwaWorkspace(cfg.dwa)
        if memory is not None and memory.base is not plan:
            raise DwaInputError("memory must stamp the planner's own plan grid (give the "
                                "plan_grid the memory was made for)")
        self._memory = memory if memory is not None else self.new_memory(plan, cfg)
        self._top_speed = cfg.sight_speed
        self._walkways = self._in_grid_frame(walkways)
        d = cfg.dwa
        self._limits = (d.max_accel * d.control_period, d.max_yaw_accel * d.control_period,
                        min(d.min_speed, -cfg.back_off_speed_mps), d.max_speed,
                        d.max_yaw_rate)
        self._path = np.zeros((0, 2))
        self._suffix = np.zeros(0)
        # the smoothed path: samples (K, 2) m, the path node each leads to, the length
        # along it to each (m) and the top speed there (m/s)
        self._curve = np.zeros((0, 2))
        self._curve_node = np.zeros(0, dtype=np.int64)
        self._curve_along = np.zeros(0)
        self._curve_speed = np.zeros(0)
        self._index = 0
        # whether the AGV has set off towards this goal: faced the look-ahead point
        # within start_turn_rad, passed the first key point, or turned past people by the
        # people rule (until then the DWA aims at the path node)
        self._rolled = False
        self._mode: Mode = "tracking"
        self._replans = -1
        self._recoveries = 0
        self._streak = 0
        self._blocked_since: float | None = None
        self._best_remaining = math.inf
        self._best_time = 0.0
        self._progress_time = 0.0
        self._phase_start = 0.0
        self._back_from: tuple[float, float] | None = None
        # out of a margin: the point driven to, from where, since when
        self._escape: tuple[float, float, float, float, float] | None = None
        self._last_plan_try = -math.inf
        self._failed_search: tuple[GridMap, tuple[int, int], tuple[int, int],
                                   PlannerError] | None = None
        self._failed_reason = ""

    # ------------------------------------------------------------------ public
    @staticmethod
    def new_memory(plan_grid: GridMap, config: FusionConfig) -> ObstacleMemory:
        """An empty obstacle memory on ``plan_grid`` with ``config``'s footprint and
        forgetting rules: what a planner makes for itself unless it is given one (an agent
        gives all the planners of its legs one, so that a fresh plan does not forget the
        pallet the last one went round)."""
        return ObstacleMemory(plan_grid, footprint_m=config.dwa.robot_radius,
                              forget_after_s=config.forget_after_s,
                              clear_range_m=config.forget_near_m)

    @property
    def mode(self) -> Mode:
        """The present mode."""
        return self._mode

    @property
    def replans(self) -> int:
        """Global plans made after the first."""
        return max(self._replans, 0)

    @property
    def recoveries(self) -> int:
        """Times the progress watchdog found the AGV stuck."""
        return self._recoveries

    @property
    def path(self) -> npt.NDArray[np.float64]:
        """(M, 2) world waypoints of the global path in force (read-only)."""
        return self._path

    @property
    def memory(self) -> ObstacleMemory:
        """The obstacles stamped into this planner's map."""
        return self._memory

    def step(self, pose: tuple[float, float, float], velocity: tuple[float, float],
             obstacles: Obstacles | None, *, t: float) -> FusionCommand:
        """One control period at time ``t`` (s): the command and the decision."""
        x, y, th = finite_numbers("pose", pose, 3)
        v, w = finite_numbers("velocity", velocity, 2)
        if not math.isfinite(t):
            raise DwaInputError(f"time must be finite seconds, got {t}")
        obs = obstacles if obstacles is not None else _NO_OBSTACLES
        rows = obs.packed() if len(obs) else _NO_ROWS
        cfg = self.config
        events: list[str] = []
        here = (x, y, th)
        vel = (v, w)
        if self._mode in ("arrived", "failed"):
            return self._brake(here, vel, self._mode, self._failed_reason or "at the goal",
                               events)
        if len(self._memory) and self._memory.update(x, y, rows,
                                                     slow_mps=cfg.static_speed_mps, t=t):
            events.append(f"forgot obstacles gone from the map ({len(self._memory)} kept)")
        if (self._replans < 0 or self._mode == "no-path") \
                and t - self._last_plan_try >= cfg.replan_retry_s:
            self._replan((x, y), rows, t, events, "initial plan" if self._replans < 0
                         else "retry")
        if self._mode == "no-path":
            if self._gave_up(t, len(self._path) and self._remaining(x, y), events):
                return self._brake(here, vel, "failed", self._failed_reason, events)
            return self._brake(here, vel, "no-path", self._failed_reason, events)

        self._advance(x, y)
        self._check_path(x, y, rows, t, events)
        remaining = self._remaining(x, y)

        if self._mode in RECOVERING_MODES:
            return self._recover(here, vel, rows, t, remaining, events)

        goal = self.goal
        d_goal = math.hypot(goal[0] - x, goal[1] - y)
        path = self._path
        final = self._index >= len(path) - 1
        if self._mode == "aligning" and d_goal > cfg.goal_tolerance_m:
            # braked out of the tolerance circle: approach again
            self._mode = "tracking"
            events.append(f"left the goal tolerance ({d_goal:.2f} m): approaching again")
        if self._mode == "aligning" or (final and d_goal <= cfg.goal_tolerance_m):
            return self._align(here, vel, t, remaining, events)

        verdict = self._watchdog(remaining, t, events)
        if verdict == "stuck":
            self._mode = "waiting"
            self._phase_start = t
            return self._recover(here, vel, rows, t, remaining, events)
        if verdict == "failed":
            return self._brake(here, vel, "failed", self._failed_reason, events)

        # the DWA's heading term aims at the path node, at its reach, against the next
        # node; or at a point ahead on the smoothed path, against the curve beyond it
        carrot, profile, on_curve = self._carrot(x, y, v)
        # (the look-ahead may have moved the current key point on)
        final = self._index >= len(path) - 1
        node = (float(path[self._index, 0]), float(path[self._index, 1]))
        tx, ty = node
        reach = cfg.goal_tolerance_m if final else cfg.node_reach_m
        nxt = None if final else (float(path[self._index + 1, 0]),
                                  float(path[self._index + 1, 1]))
        if carrot is not None and not self._rolled and (
                self._index > 1 or abs(wrap_angle(math.atan2(carrot[0][1] - y,
                                                             carrot[0][0] - x) - th))
                <= cfg.start_turn_rad):
            self._rolled = True
        if carrot is not None and self._rolled:
            (tx, ty), nxt = carrot
            reach = cfg.node_reach_m if nxt is not None else cfg.goal_tolerance_m
        escape = self._escape_point(x, y, rows, t)
        if escape is not None:
            tx, ty = escape
            reach, nxt = 0.0, None
        target = (tx, ty)
        dwa = cfg.dwa
        if v < dwa.min_speed:
            # still reversing (a back-off cut short by a fresh plan): the DWA's window holds
            # no reverse speeds; come to rest first
            return self._brake(here, vel, "tracking", "stopping the back-off before driving",
                               events)
        # the turn onto the target is capped towards the path node, not the look-ahead
        # point: that lies 1 to 3.5 m ahead, and from beside the path (a disc passed) the
        # arc onto it is tight enough to hold the AGV at a crawl until it is back on it
        turn_to = target if escape is not None else node
        cap = self._people_cap(x, y, th, obs, rows,
                               self._speed_cap(here, turn_to, profile, remaining))
        if len(rows) and on_curve >= 0:
            cap = self._crossing_cap(on_curve, x, y, v, obs, rows, cap)
        if final and d_goal <= cfg.approach_radius_m and self._clear_around(x, y, rows):
            return self._approach(here, vel, cap, remaining, events)
        bearing = wrap_angle(math.atan2(ty - y, tx - x) - th)
        tight = self._clearance(x, y) < dwa.guard_radius + 0.25
        limit = cfg.tight_turn_rad if tight else cfg.turn_in_place_rad
        if cap <= cfg.creep_speed_mps and abs(v) <= cfg.creep_speed_mps and escape is None \
                and obs.agility is not None and not self._moving_near(x, y, rows):
            aside = self._heading_past_people(x, y, th, th + bearing, rows, obs.agility,
                                              limit)
            if aside is not None and abs(wrap_angle(aside - th)) > PAST_PEOPLE_TURN_RAD:
                # the people rule has set the heading to leave by: facing the target
                # first would turn the AGV back
                self._rolled = True
                return self._turn_towards(here, vel, wrap_angle(aside - th), remaining, events,
                                          towards=PAST_PEOPLE_WHAT)
        if (abs(bearing) > limit and abs(v) <= cfg.creep_speed_mps
                and not self._moving_near(x, y, rows)):
            # a DWA scores the heading at the end of its rollouts and, with the yaw rate it
            # has now, may go the long way round; a circle turns on the spot, the short way
            return self._turn_towards(here, vel, bearing, remaining, events,
                                      towards=None if escape is None else ESCAPE_WHAT)
        # a rollout that comes within ``reach`` of the target has done its job: its heading
        # there is scored against the next target (not so far out that it cuts the corner
        # the target stands at)
        res = dwa_step(self._local, here, vel, target, obs, config=dwa, target_reach=reach,
                       next_target=nxt, speed_cap=cap, with_candidates=cfg.with_candidates,
                       workspace=self._dwa_ws)
        if escape is None and res.v == 0.0 and abs(v) <= cfg.creep_speed_mps \
                and cap > cfg.creep_speed_mps and self._in_a_margin(x, y, rows) \
                and not self._moving_near(x, y, rows):
            escape = self._begin_escape(x, y, target, rows, t, events)
            if escape is not None:
                bearing = wrap_angle(math.atan2(escape[1] - y, escape[0] - x) - th)
                return self._turn_towards(here, vel, bearing, remaining, events,
                                          towards=ESCAPE_WHAT)
        if escape is not None:
            reason = res.stop_reason or f"DWA {ESCAPE_WHAT}"
        else:
            reason = res.stop_reason or f"DWA towards path node {self._index}"
        return FusionCommand(res.v, res.w, self._decision("tracking", reason, target,
                                                          remaining, events, cap, res))

    def _moving_near(self, x: float, y: float, rows: npt.NDArray[np.float64]) -> bool:
        """Whether a moving obstacle comes within half a metre of the footprint over the
        DWA's horizon: no time to turn on the spot (what stands is no threat to a turn)."""
        dwa = self.config.dwa
        return threatened(x, y, rows, dwa.predict_time, dwa.robot_radius + 0.5,
                          self.config.static_speed_mps)

    def _in_grid_frame(self, points: npt.NDArray[np.float64] | None
                       ) -> npt.NDArray[np.float64] | None:
        """``points`` (m) in the grid's own frame (origin at its corner, no yaw), or None."""
        if points is None or len(points) == 0 or self.config.sight_range_m is None:
            return None
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not np.isfinite(pts).all():
            raise DwaInputError("walkway points must be finite")
        ox, oy, yaw = self.grid.origin
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = pts[:, 0] - ox, pts[:, 1] - oy
        return np.ascontiguousarray(np.column_stack([c * dx + s * dy, -s * dx + c * dy]))

    def _people_cap(self, x: float, y: float, th: float, obs: Obstacles,
                    rows: npt.NDArray[np.float64], cap: float) -> float:
        """The speed cap from the people seen (agile obstacles) and from the walkways a wall
        hides (see the config's ``agile_*`` and the ``walkways`` argument)."""
        cfg = self.config
        dwa = cfg.dwa
        if obs.agility is not None:
            cap = agile_speed(x, y, th, rows, obs.agility, dwa.robot_radius,
                              cfg.agile_margin_m, cfg.agile_yield_m, dwa.max_accel,
                              dwa.control_period, cap)
        walk = self._walkways
        if walk is not None and cfg.sight_range_m is not None:
            ox, oy, yaw = self.grid.origin
            c, s = math.cos(yaw), math.sin(yaw)
            lx, ly = c * (x - ox) + s * (y - oy), -s * (x - ox) + c * (y - oy)
            d = nearest_hidden(lx, ly, walk, self.grid.blocked, 0.0, 0.0, self.grid.resolution,
                               cfg.sight_range_m)
            if d < math.inf:
                cap = yielding_stand_speed(d - cfg.walker_radius_m - dwa.robot_radius,
                                           cfg.oncoming_speed_mps, cfg.agile_yield_m,
                                           cfg.agile_margin_m, dwa.max_accel,
                                           dwa.control_period, cap)
        return float(cap)

    # ---------------------------------------------------------------- planning
    def _clearance(self, x: float, y: float) -> float:
        """Clearance (m) of the refined known map at (x, y)."""
        ox, oy, c, s, res = self._geom
        return float(clearance_at(self._field, ox, oy, c, s, res, x, y))

    def _replan(self, xy: tuple[float, float], rows: npt.NDArray[np.float64], t: float,
                events: list[str], why: str, blocker: int = -1) -> bool:
        """Plan from ``xy`` to the goal on the inflated map plus stamped obstacles.

        A slow sensed obstacle on the way is stamped, with every slow obstacle within
        ``stamp_radius_m`` of it (the rest of a pallet's outline, a group standing
        together): ``blocker`` (a row of ``rows``) at once, and one that the new path
        runs into (up to ``_RESTAMPS`` times, planning again each time). Nothing else
        is: an AGV parked beside the way is no reason to plan round it. A plan that
        finds no way keeps the path in force (the DWA stops short of what blocks it),
        except for the first plan, the retries of ``no-path`` and the plan after a
        recovery.
        """
        cfg = self.config
        self._last_plan_try = t
        self._blocked_since = None
        start = self.grid.world_to_cell(*xy)
        start = (min(max(start[0], 0), self.grid.width - 1),
                 min(max(start[1], 0), self.grid.height - 1))
        goal = self.grid.world_to_cell(*self.goal)
        here = np.array(xy)
        for attempt in range(_RESTAMPS + 1):
            if blocker >= 0:
                near = np.hypot(rows[:, 0] - rows[blocker, 0],
                                rows[:, 1] - rows[blocker, 1]) <= cfg.stamp_radius_m
                self._memory.stamp(rows[near], slow_mps=cfg.static_speed_mps, t=t)
            grid = self._memory.grid()
            berth = 0.0
            try:
                cells = self._search(grid, start, goal)
                wide = self._wide_way(start, goal, cells)
                if wide is not None:
                    grid, cells = wide
                    berth = cfg.stamp_berth_m
            except (NoPathError, InvalidEndpointError) as exc:
                self._failed_reason = f"no global path ({why}): {exc}"
                events.append(self._failed_reason)
                if self._replans < 0 or len(self._path) == 0 or why in ("retry",
                                                                        "after recovery"):
                    self._mode = "no-path"
                return False
            except PlannerError as exc:  # a search budget: keep what we had
                events.append(f"planning failed ({why}): {exc}")
                return False
            path = self._path_from(grid, cells, here, events, berth)
            blocker = -1 if len(rows) == 0 or attempt == _RESTAMPS else first_blocking(
                xy[0], xy[1], path, 1, rows, cfg.static_speed_mps, math.inf,
                cfg.dwa.robot_radius, self._memory.discs, _PLANNED_ROUND_M)
            if blocker < 0:
                break
        self._path = path
        self._suffix = suffix_lengths(path)
        self._smooth(path, berth)
        self._index = 1
        self._replans += 1
        first = self._replans == 0
        # a new window for the watchdog only at the first plan: a replan that finds a
        # longer way round is no progress, and one that keeps replanning is stuck
        self._best_remaining = self._remaining(*xy)
        if first:
            self._best_time = self._progress_time = t
        if self._mode == "no-path":
            self._mode = "tracking"
        events.append(f"planned ({why}): {len(path) - 1} waypoints, {self._suffix[0]:.1f} m")
        return True

    def _search(self, grid: GridMap, start: tuple[int, int],
                goal: tuple[int, int]) -> npt.NDArray[np.int64]:
        """:meth:`_search_cells`, or at once the answer of the last search that found no
        way, if the map and the endpoints are the same (a search that finds none visits
        every reachable cell)."""
        failed = self._failed_search
        if failed is not None and failed[0] is grid and failed[1:3] == (start, goal):
            raise type(failed[3])(str(failed[3]))
        try:
            return self._search_cells(grid, start, goal)
        except (NoPathError, InvalidEndpointError) as exc:
            self._failed_search = (grid, start, goal, exc)
            raise

    def _wide_way(self, start: tuple[int, int], goal: tuple[int, int],
                  tight: npt.NDArray[np.int64]) -> tuple[GridMap, npt.NDArray[np.int64]] | None:
        """The stamped grid with ``stamp_berth_m`` round each stamp and the A* cells over
        it, if that way is no longer than ``tight`` (the cells found without the berth)
        allows (``berth_detour``, ``berth_detour_m``); None where there is no stamp, the
        berth covers an endpoint, or it leaves no such way."""
        cfg = self.config
        if cfg.stamp_berth_m <= 0.0 or not len(self._memory):
            return None
        grid = self._memory.grid(cfg.stamp_berth_m)
        blocked = grid.blocked
        if blocked[start[1], start[0]] or blocked[goal[1], goal[0]]:
            return None  # snapped out of the berth, the way would start or end elsewhere
        try:
            cells = self._search(grid, start, goal)
        except (NoPathError, InvalidEndpointError):
            return None
        # lengths in cells
        limit = (1.0 + cfg.berth_detour) * suffix_lengths(tight.astype(np.float64))[0] \
            + cfg.berth_detour_m / grid.resolution
        return (grid, cells) if suffix_lengths(cells.astype(np.float64))[0] <= limit else None

    def _path_from(self, grid: GridMap, cells: npt.NDArray[np.int64],
                   here: npt.NDArray[np.float64], events: list[str],
                   berth: float) -> npt.NDArray[np.float64]:
        """The path (read-only (M, 2) m) from ``here`` over the smoothed searched cells to
        the exact goal, keeping the footprint's clearance from the walls and that plus
        ``berth`` (m) from the stamped obstacles."""
        world = self.grid.cells_to_world(smooth_path(grid, cells))
        need = self.config.dwa.guard_radius + self.config.footprint_margin_m
        discs = self._plan_discs(berth)
        if not all(self._segment_clear(world[i], world[i + 1], need, discs)
                   for i in range(1, len(world) - 1)):
            # The smoothed path may pass an obstacle corner closer than the footprint
            # allows (smoothing only keeps off the vertex itself): pull the string again
            # over the searched cells, with the footprint's clearance as the test.
            world = self._keypoints(self.grid.cells_to_world(cells), need, discs)
            events.append("smoothed path too close for the footprint: key points re-pulled")
        # the first waypoint is the start cell; the goal is the exact goal point
        pts = world[1:] if len(world) > 1 else world
        pts = np.vstack([pts[:-1], np.array(self.goal)]) if len(pts) else np.array([self.goal])
        path = np.ascontiguousarray(np.vstack([here, pts]))
        path.setflags(write=False)
        return path

    def _search_cells(self, grid: GridMap, start: tuple[int, int],
                      goal: tuple[int, int]) -> npt.NDArray[np.int64]:
        """The A* cells from ``start`` to ``goal`` on ``grid``, endpoints snapped to the
        nearest free cell within the snap tolerance (as :func:`plan_path` does; its path
        metrics are not needed here, and each would compute the stamped grid's
        clearance field)."""
        tol = self.config.snap_tolerance_m
        s = snap_to_free(grid, start, tol, "start")
        g = snap_to_free(grid, goal, tol, "goal")
        search = improved_astar if self.config.method == "improved" else astar
        return search(grid, s, g, workspace=self._search_ws).cells

    def _segment_clear(self, a: npt.NDArray[np.float64], b: npt.NDArray[np.float64],
                       need: float, discs: npt.NDArray[np.float64] | None = None) -> bool:
        """Whether the known map and the stamped obstacles (or ``discs``, (D, 3) x, y,
        radius m, in their place) leave ``need`` metres of clearance all along a -> b (the
        search kept off the stamps; a straight segment must too)."""
        ox, oy, c, s, res = self._geom
        return bool(segment_clear(self._field, ox, oy, c, s, res, float(a[0]), float(a[1]),
                                  float(b[0]), float(b[1]), need,
                                  self._memory.discs if discs is None else discs))

    def _plan_discs(self, berth: float) -> npt.NDArray[np.float64]:
        """The stamped obstacles as a path being made keeps off them: radii grown by
        ``berth`` (m)."""
        discs = self._memory.discs
        if berth <= 0.0 or not len(discs):
            return discs
        grown = discs.copy()
        grown[:, 2] += berth
        return grown

    def _keypoints(self, cells: npt.NDArray[np.float64], need: float,
                   discs: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Greedy string pulling over cell centres: from each key point, the farthest
        following cell reachable by a segment with ``need`` metres of clearance from the
        walls and from ``discs``."""
        keys = [0]
        i = 0
        while i < len(cells) - 1:
            j = i + 1
            while j + 1 < len(cells) and self._segment_clear(cells[i], cells[j + 1], need,
                                                             discs):
                j += 1
            keys.append(j)
            i = j
        return cells[keys]

    def _advance(self, x: float, y: float) -> None:
        """Pass every intermediate target within tolerance whose successor is in sight.

        In sight: the straight way there leaves the guarded footprint room. Passing a
        corner target 1 m early in a 1 m aisle would aim the AGV at the wall. A target
        within 0.3 m is passed unless it still leads on (:meth:`_leads_on`) and the
        successor is not in sight from the AGV: an AGV pushed aside into a bay (by
        people, by another AGV) stands off the free cells, its plan's first target is
        the free cell beside it, and the straight way on from where it stands grazes
        the bay's corner. Aimed past that target, the DWA finds every forward arc
        closing in on the corner and the AGV stands for good.
        """
        path = self._path
        need = self.config.dwa.guard_radius
        tol = self.config.waypoint_tolerance_m
        while self._index < len(path) - 1:
            target, successor = path[self._index], path[self._index + 1]
            d = math.hypot(target[0] - x, target[1] - y)
            if d >= tol:
                return
            # (the way from the AGV is traced only when its answer matters, as before the
            # close-target rule: for a target farther than 0.3 m, or one that leads on)
            if (d > _PASS_ANYWAY_M or self._leads_on(x, y, target, successor, need)) and \
                    not self._segment_clear(np.array((x, y)), successor, need):
                return
            self._index += 1

    def _leads_on(self, x: float, y: float, target: npt.NDArray[np.float64],
                  successor: npt.NDArray[np.float64], need: float) -> bool:
        """Whether a close target still helps: the successor is in sight from it, and it
        lies ahead of the AGV on the way there (one the AGV has overshot lies behind:
        kept, the AGV would turn back to it, the DWA on to the successor, and the two
        dither at a lane's end)."""
        ahead = ((target[0] - x) * (successor[0] - target[0])
                 + (target[1] - y) * (successor[1] - target[1])) > 0.0
        return ahead and self._segment_clear(target, successor, need)

    def _remaining(self, x: float, y: float) -> float:
        """Path length (m) from (x, y) via the current target to the goal."""
        if len(self._path) == 0:
            return math.inf
        i = self._index
        px, py = self._path[i]
        return math.hypot(px - x, py - y) + float(self._suffix[i])

    def _check_path(self, x: float, y: float, rows: npt.NDArray[np.float64], t: float,
                    events: list[str]) -> None:
        """Replan if off the path, or if an obstacle that stays has blocked it for long."""
        cfg = self.config
        settled = t - self._last_plan_try >= cfg.replan_retry_s
        if settled and polyline_distance(x, y, self._path, self._index - 1,
                                         len(self._path) - 1) > cfg.off_path_m:
            self._replan((x, y), rows, t, events, "left the path")
            return
        # an obstacle the path was planned round already (stamped) is the DWA's to pass:
        # planning again round it would find the same way
        blocked = -1 if len(rows) == 0 else first_blocking(
            x, y, self._path, self._index, rows, cfg.static_speed_mps,
            cfg.blocked_lookahead_m, cfg.dwa.robot_radius, self._memory.discs,
            _PLANNED_ROUND_M)
        if blocked < 0:
            self._blocked_since = None
            return
        if self._blocked_since is None:
            self._blocked_since = t
        elif t - self._blocked_since >= cfg.blocked_after_s and settled:
            ox, oy = float(rows[blocked, 0]), float(rows[blocked, 1])
            self._replan((x, y), rows, t, events,
                         f"path blocked by an obstacle at ({ox:.1f}, {oy:.1f}) for "
                         f"{t - self._blocked_since:.1f} s", blocker=blocked)

    # ------------------------------------------------------------ smoothed path
    def _carrot(self, x: float, y: float, v: float) -> tuple[
            tuple[tuple[float, float], tuple[float, float] | None] | None, float, int]:
        """The point ahead on the smoothed path for the DWA's heading term, with the point
        1 m beyond it (None if it is the goal), or None where the straight way there does
        not leave the guarded footprint room; the path's top speed where the AGV is
        (m/s, :func:`~planner.fusion_kernel.speed_profile`); and the sample of the smoothed
        path nearest to the AGV (-1 without one). An AGV nearest to a sample that leads to
        a later key point than the current one has passed the current one: the current
        key point moves on to that one.

        The point is ``carrot_min_m`` ahead, or as far as the AGV drives in
        ``carrot_time_s`` at its present speed if that is farther (at most
        ``carrot_max_m``): near it while slow, so that it does not cut a corner, far
        while fast, so that the DWA turns in time for the curve."""
        curve = self._curve
        if len(curve) == 0:
            return None, self._top_speed, -1
        cfg = self.config
        here = nearest_on_curve(curve, self._curve_node, self._index - 1, self._index + 1,
                                x, y)
        if here < 0:
            return None, self._top_speed, -1
        # on the curve beyond the current key point (round the corner's arc, outside the
        # key point's tolerance), that key point lies behind the AGV: aimed at, the turn
        # cap would hold it at a crawl until the watchdog found it stuck
        node = int(self._curve_node[here])
        if node > self._index:
            self._index = min(node, len(self._path) - 1)
        off = math.hypot(curve[here, 0] - x, curve[here, 1] - y)
        ahead = min(max(cfg.carrot_min_m, cfg.carrot_time_s * max(v, 0.0), 2.0 * off),
                    cfg.carrot_max_m)
        along = self._curve_along
        i = curve_point_from(curve, here, x, y, ahead)
        profile = float(self._curve_speed[here])
        point = (float(curve[i, 0]), float(curve[i, 1]))
        if not self._segment_clear(np.array((x, y)), curve[i], cfg.dwa.guard_radius):
            return None, profile, here
        if i == len(curve) - 1:
            return (point, None), profile, here
        j = curve_point(along, i, 1.0)
        return (point, (float(curve[j, 0]), float(curve[j, 1]))), profile, here

    def _crossing_cap(self, here: int, x: float, y: float, v: float, obs: Obstacles,
                      rows: npt.NDArray[np.float64], cap: float) -> float:
        """The speed that gives way to the movers crossing the smoothed path ahead, from
        its sample ``here`` (:func:`~planner.fusion_kernel.crossing_speed`): within the
        distance the AGV needs to stand from its top speed, plus a metre."""
        cfg = self.config
        dwa = cfg.dwa
        top = self._top_speed
        ahead = top * dwa.control_period + top * top / (2.0 * max(dwa.max_accel, 1e-6)) + 1.0
        agility = obs.agility if obs.agility is not None else _NO_AGILITY
        fleet = obs.fleet if obs.fleet is not None else _NO_FLEET
        return float(crossing_speed(self._curve, self._curve_along, here, x, y, v, rows,
                                    agility, fleet,
                                    cfg.static_speed_mps, dwa.guard_radius, ahead,
                                    _CROSSING_SPARE_S, _CROSSING_SHORT_M,
                                    dwa.max_accel,
                                    dwa.control_period, cap))

    def _smooth(self, path: npt.NDArray[np.float64], berth: float) -> None:
        """Round each inner node of ``path`` with the widest circular arc that keeps the
        path's clearance (the footprint radius plus ``footprint_margin_m``, from the walls
        and, ``berth`` farther, the stamped obstacles) and takes at most half of each
        segment it joins (all of the first and of the last), and sample the result every
        0.1 m with the top speed the AGV can drive there: ``yaw_rate * radius`` on an arc,
        braking in time for the next one (:func:`~planner.fusion_kernel.speed_profile`).
        A corner with no room for an arc keeps its point, driven as fast as an arc that
        rounds it within ``corner_error_m`` allows (the AGV swings out by that much at most)."""
        cfg = self.config
        dwa = cfg.dwa
        need = dwa.guard_radius + cfg.footprint_margin_m
        discs = self._plan_discs(berth)
        m = len(path)
        pts: list[npt.NDArray[np.float64]] = [path[0]]
        node: list[int] = [1]
        radius: list[float] = [math.inf]

        def straight(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64], k: int) -> None:
            n = math.ceil(math.hypot(*(b - a)) / _CURVE_STEP_M)
            for u in range(1, n + 1):
                pts.append(a + (b - a) * (u / n))
                node.append(k)
                radius.append(math.inf)

        for k in range(1, m - 1):
            arc = self._fillet(path, k, need, discs)
            if arc is None:
                straight(pts[-1], path[k], k)
                radius[-1] = self._corner_radius(path, k)
                continue
            samples, r = arc
            straight(pts[-1], samples[0], k)
            radius[-1] = r
            half = len(samples) // 2
            for u in range(1, len(samples)):
                pts.append(samples[u])
                node.append(k if u <= half else k + 1)
                radius.append(r)
        straight(pts[-1], path[m - 1], m - 1)
        curve = np.ascontiguousarray(np.array(pts, dtype=np.float64).reshape(-1, 2))
        step = np.hypot(*np.diff(curve, axis=0).T) if len(curve) > 1 else np.zeros(0)
        self._curve = curve
        self._curve_node = np.array(node, dtype=np.int64)
        self._curve_along = np.concatenate([[0.0], np.cumsum(step)])
        self._curve_speed = speed_profile(np.ascontiguousarray(step), np.array(radius),
                                          self._top_speed, dwa.max_yaw_rate, dwa.max_accel,
                                          cfg.creep_speed_mps)

    def _corner_radius(self, path: npt.NDArray[np.float64], k: int) -> float:
        """The radius (m) of the arc that rounds node k of ``path`` passing at most
        ``corner_error_m`` outside it: ``e / (1 / cos(turn / 2) - 1)``, inf where the path
        runs straight on."""
        a, p, b = path[k - 1], path[k], path[k + 1]
        turn = abs(wrap_angle(math.atan2(b[1] - p[1], b[0] - p[0])
                              - math.atan2(p[1] - a[1], p[0] - a[0])))
        excess = 1.0 / math.cos(min(turn, 3.0) / 2.0) - 1.0
        return math.inf if excess <= 1e-12 else self.config.corner_error_m / excess

    def _fillet(self, path: npt.NDArray[np.float64], k: int, need: float,
                discs: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], float] | None:
        """The arc rounding node k of ``path``: its samples (from where it leaves the
        incoming segment to where it joins the outgoing one) and radius (m), or None if
        no arc keeps ``need`` metres of clearance from the walls and ``discs`` (or the
        node is no corner)."""
        a, p, b = path[k - 1], path[k], path[k + 1]
        d_in, d_out = p - a, b - p
        l_in, l_out = math.hypot(*d_in), math.hypot(*d_out)
        if l_in < 1e-9 or l_out < 1e-9:
            return None
        u1, u2 = d_in / l_in, d_out / l_out
        cross = float(u1[0] * u2[1] - u1[1] * u2[0])
        turn = math.atan2(abs(cross), float(u1 @ u2))
        if turn < 1e-3 or turn > math.pi - 1e-3:
            return None
        room = min(l_in if k == 1 else 0.5 * l_in, l_out if k == len(path) - 2 else 0.5 * l_out)
        side = 1.0 if cross > 0 else -1.0
        normal = side * np.array((-u1[1], u1[0]))
        for attempt in range(_FILLET_TRIES):
            tangent = room * 0.75 ** attempt
            r = tangent / math.tan(0.5 * turn)
            start = p - tangent * u1
            centre = start + r * normal
            n = max(2, math.ceil(r * turn / _CURVE_STEP_M) + 1)
            phi0 = math.atan2(start[1] - centre[1], start[0] - centre[0])
            phis = phi0 + side * turn * np.linspace(0.0, 1.0, n)
            samples = centre + r * np.column_stack([np.cos(phis), np.sin(phis)])
            if all(self._segment_clear(samples[i], samples[i + 1], need, discs)
                   for i in range(n - 1)):
                return samples, r
        return None

    # ------------------------------------------------------------ speed caps
    def _speed_cap(self, pose: tuple[float, float, float], target: tuple[float, float],
                   profile: float, remaining: float) -> float:
        """The speed caps the paper does not have (see the module docstring, step 2):
        the smoothed path's speed profile, braking to the goal and turning onto
        ``target``."""
        cfg = self.config
        dwa = cfg.dwa
        return float(curve_speed(profile, target[0], target[1], pose[0], pose[1], pose[2],
                                 remaining, cfg.goal_tolerance_m, cfg.creep_speed_mps,
                                 dwa.max_accel, dwa.max_yaw_rate, self._top_speed))

    # ------------------------------------------------------------ goal
    def _clear_around(self, x: float, y: float, rows: npt.NDArray[np.float64]) -> bool:
        """Nothing sensed near and the walls not close: the last metre needs no DWA."""
        r = self.config.dwa.guard_radius
        if self._clearance(x, y) < r + 0.1:
            return False
        return len(rows) == 0 or nearest_gap(x, y, rows) - r > self.config.approach_radius_m \
            + 1.0

    def _turn_towards(self, pose: tuple[float, float, float], vel: tuple[float, float],
                      bearing: float, remaining: float, events: list[str], *,
                      towards: str | None = None) -> FusionCommand:
        """Turn on the spot, the short way, towards the current target (``towards`` says
        what it is when not the path node)."""
        d = self.config.dwa
        w_stop = math.sqrt(2.0 * d.max_yaw_accel * abs(bearing))
        w_cmd = math.copysign(min(w_stop, d.max_yaw_rate), bearing)
        what = towards or f"towards path node {self._index}"
        return self._command(pose, vel, (0.0, w_cmd), "tracking",
                             f"turning on the spot {what} ({bearing:+.2f} rad)", events)

    def _approach(self, pose: tuple[float, float, float], vel: tuple[float, float], cap: float,
                  remaining: float, events: list[str]) -> FusionCommand:
        """The last metre: turn towards the goal and roll in (a DWA orbits near goals)."""
        x, y, th = pose
        bearing = wrap_angle(math.atan2(self.goal[1] - y, self.goal[0] - x) - th)
        v_cmd = cap * max(0.0, math.cos(bearing))
        w_cmd = max(-self.config.dwa.max_yaw_rate, min(self.config.dwa.max_yaw_rate,
                                                       2.0 * bearing))
        return self._command(pose, vel, (v_cmd, w_cmd), "tracking",
                             f"final approach, {remaining:.2f} m to go", events)

    def _align(self, pose: tuple[float, float, float], vel: tuple[float, float], t: float,
               remaining: float, events: list[str]) -> FusionCommand:
        cfg = self.config
        self._mode = "aligning"
        err = 0.0 if self.goal_heading is None else wrap_angle(self.goal_heading - pose[2])
        still = abs(vel[0]) <= cfg.arrive_speed_mps
        if abs(err) <= cfg.heading_tolerance_rad and still:
            self._mode = "arrived"
            off = math.hypot(pose[0] - self.goal[0], pose[1] - self.goal[1])
            events.append(f"arrived: {off:.2f} m from the goal, heading error {abs(err):.2f} rad")
            return self._brake(pose, vel, "arrived", "at the goal", events)
        # brake first, then turn: a proportional turn that can stop in time
        w_stop = math.sqrt(2.0 * cfg.dwa.max_yaw_accel * abs(err))
        w_cmd = math.copysign(min(w_stop, cfg.dwa.max_yaw_rate, 2.0 * abs(err)), err) \
            if still else 0.0
        return self._command(pose, vel, (0.0, w_cmd), "aligning",
                             f"at the goal, turning to its heading (error {err:.2f} rad)", events)

    # ------------------------------------------------------------ helpers
    def _command(self, pose: tuple[float, float, float], vel: tuple[float, float],
                 want: tuple[float, float], mode: Mode, reason: str,
                 events: list[str]) -> FusionCommand:
        # planner.kinematics.limit_command, with this planner's limits checked once
        dv, dw, v_lo, v_hi, w_max = self._limits
        v = min(max(min(max(want[0], vel[0] - dv), vel[0] + dv), v_lo), v_hi)
        w = min(max(min(max(want[1], vel[1] - dw), vel[1] + dw), -w_max), w_max)
        target = None if len(self._path) == 0 else (float(self._path[self._index, 0]),
                                                    float(self._path[self._index, 1]))
        return FusionCommand(v, w, self._decision(mode, reason, target,
                                                  self._remaining(pose[0], pose[1]), events))

    def _brake(self, pose: tuple[float, float, float], vel: tuple[float, float], mode: Mode,
               reason: str, events: list[str]) -> FusionCommand:
        return self._command(pose, vel, (0.0, 0.0), mode, reason, events)

    def _decision(self, mode: Mode, reason: str, target: tuple[float, float] | None,
                  remaining: float, events: list[str], cap: float | None = None,
                  dwa: DwaResult | None = None) -> Decision:
        return Decision(mode, reason, self._path, target, self._index, remaining,
                        tuple(events), max(self._replans, 0), self._recoveries, cap, dwa)
