"""DWA: corridor driving, unknown and moving obstacles, stops, bad input, the loop oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.dwa import DwaConfig, DwaInputError, DwaMap, Obstacles, dwa_step, dynamic_window
from planner.dwa_reference import dwa_step_loop
from planner.grid import GridMap
from planner.kinematics import arc_pose

DT = 0.1


def drive(grid: GridMap | None, pose: tuple[float, float, float], target: tuple[float, float],
          obstacles_at: object = None, *, config: DwaConfig, max_steps: int = 600,
          tolerance: float = 0.5) -> tuple[np.ndarray, np.ndarray, bool]:
    """Run DWA in closed loop; returns driven poses, the obstacle tracks and whether reached."""
    local = DwaMap.from_grid(grid) if grid is not None else None
    v = w = 0.0
    poses = [pose]
    tracks = []
    for step in range(max_steps):
        obs = obstacles_at(step * DT) if callable(obstacles_at) else None
        tracks.append(obs.xy.copy() if obs is not None else np.zeros((0, 2)))
        res = dwa_step(local, pose, (v, w), target, obs, config=config)
        v, w = res.v, res.w
        pose = arc_pose(*pose, v, w, DT)
        poses.append(pose)
        if math.hypot(pose[0] - target[0], pose[1] - target[1]) < tolerance:
            return np.array(poses), np.array(tracks, dtype=object), True
    return np.array(poses), np.array(tracks, dtype=object), False


def corridor() -> GridMap:
    blocked = np.zeros((5, 30), bool)
    blocked[0, :] = blocked[4, :] = True  # walls: free rows 1..3, 3 m wide
    return GridMap.from_blocked(blocked)


@pytest.mark.parametrize("mode", ["classic", "improved"])
def test_straight_corridor_is_driven_to_its_end_without_touching_a_wall(mode: str) -> None:
    grid = corridor()
    cfg = DwaConfig(mode=mode)  # type: ignore[arg-type]
    poses, _, reached = drive(grid, (1.5, 2.5, 0.0), (27.5, 2.5), config=cfg)
    assert reached
    clear = [grid.clearance_at(x, y) for x, y, _ in poses]
    assert min(clear) > cfg.robot_radius
    # it drove, it did not crawl: the paper's top speed is reached on a 26 m run
    speeds = np.hypot(*np.diff(poses[:, :2], axis=0).T) / DT
    assert speeds.max() > 1.9


def test_an_unknown_obstacle_on_the_straight_line_is_avoided() -> None:
    cfg = DwaConfig()
    box = Obstacles.from_points([[8.0, 0.0]], radii=0.5)
    poses, _, reached = drive(None, (0.0, 0.0, 0.0), (16.0, 0.0), lambda t: box, config=cfg)
    assert reached
    gap = np.hypot(poses[:, 0] - 8.0, poses[:, 1]) - 0.5 - cfg.robot_radius
    assert gap.min() > 0.0
    # it went round, not through: the path left the line near the obstacle
    assert np.abs(poses[:, 1]).max() > 0.5


def test_a_moving_obstacle_crossing_the_path_is_avoided_by_improved_dwa() -> None:
    cfg = DwaConfig()
    # a person walks up across the AGV's straight line, timed to meet it at x = 8
    start, speed = np.array([8.0, -5.0]), np.array([0.0, 1.0])

    def walker(t: float) -> Obstacles:
        return Obstacles.from_points([start + speed * t], velocities=[speed], radii=0.3)

    poses, _, reached = drive(None, (0.0, 0.0, 0.0), (16.0, 0.0), walker, config=cfg)
    assert reached
    t = np.arange(len(poses)) * DT
    wx, wy = start[0] + speed[0] * t, start[1] + speed[1] * t
    gap = np.hypot(poses[:, 0] - wx, poses[:, 1] - wy) - 0.3 - cfg.robot_radius
    assert gap.min() > 0.0


def test_no_admissible_trajectory_gives_a_braking_stop_with_a_reason() -> None:
    blocked = np.zeros((10, 10), bool)
    blocked[:, 5] = True  # a wall at x in [5, 6) m
    grid = GridMap.from_blocked(blocked)
    # 1 m/s towards the wall with 0.25 m of free space: braking needs 1.25 m
    res = dwa_step(grid, (4.45, 5.0, 0.0), (1.0, 0.0), (9.0, 5.0))
    assert res.stopped
    assert "no admissible trajectory" in (res.stop_reason or "")
    assert res.v == pytest.approx(0.96)  # the hardest braking one period allows
    # facing the wall square on, turning as hard as it can keeps the most room
    assert abs(res.w) == pytest.approx(0.17)
    assert res.admissible == 0
    assert res.trajectory.shape == (DwaConfig().rollout_steps + 1, 3)


def test_a_speed_cap_lowers_the_top_of_the_window_but_keeps_braking_reachable() -> None:
    cfg = DwaConfig()
    assert dynamic_window(1.0, 0.0, cfg, speed_cap=0.5)[:2] == pytest.approx((0.96, 0.96))
    assert dynamic_window(0.3, 0.0, cfg, speed_cap=0.5)[:2] == pytest.approx((0.26, 0.34))
    res = dwa_step(None, (0.0, 0.0, 0.0), (0.3, 0.0), (10.0, 0.0), speed_cap=0.31)
    assert res.v <= 0.31 + 1e-12


def test_candidates_report_every_sample_and_the_winner_has_the_top_score() -> None:
    grid = corridor()
    obs = Obstacles.from_points([[5.0, 2.5]], velocities=[[-0.5, 0.0]], radii=0.3)
    res = dwa_step(grid, (1.5, 2.5, 0.1), (1.0, 0.0), (27.5, 2.5), obs, with_candidates=True)
    c = res.candidates
    assert c is not None
    cfg = DwaConfig()
    assert len(c.v) == cfg.samples == res.samples
    assert c.trajectories.shape == (cfg.samples, cfg.rollout_steps + 1, 3)
    best = int(np.argmax(c.score))
    assert (c.v[best], c.w[best]) == (res.v, res.w)
    np.testing.assert_allclose(c.trajectories[best], res.trajectory, atol=1e-9)
    assert np.all(np.isneginf(c.score[~c.admissible]))
    assert c.admissible.sum() == res.admissible


def test_the_compiled_pass_and_the_per_trajectory_loop_choose_the_same_command() -> None:
    rng = np.random.default_rng(7)
    for trial in range(40):
        blocked = rng.random((20, 20)) < 0.15
        grid = GridMap.from_blocked(blocked)
        free = np.argwhere(~blocked)
        y, x = free[rng.integers(len(free))]
        pose = (x + 0.5 + rng.uniform(-0.2, 0.2), y + 0.5 + rng.uniform(-0.2, 0.2),
                rng.uniform(-3, 3))
        vel = (rng.uniform(0, 2), rng.uniform(-0.7, 0.7))
        n = int(rng.integers(0, 8))
        obs = Obstacles.from_points(rng.uniform(0, 20, (n, 2)),
                                    velocities=rng.uniform(-1, 1, (n, 2)),
                                    radii=rng.uniform(0, 0.5, n))
        cfg = DwaConfig(mode="classic" if trial % 2 else "improved")
        target = (float(rng.uniform(0, 20)), float(rng.uniform(0, 20)))
        fast = dwa_step(grid, pose, vel, target, obs, config=cfg)
        slow = dwa_step_loop(grid, pose, vel, target, obs, config=cfg)
        assert fast.stopped == (slow.v is None)
        if not fast.stopped:
            assert (fast.v, fast.w) == (slow.v, slow.w)
            assert fast.score == pytest.approx(slow.score, rel=1e-9)
            assert fast.admissible == slow.admissible


def test_prediction_is_what_separates_improved_from_classic_for_a_moving_obstacle() -> None:
    # an obstacle 4 m to the left moving right at 1 m/s crosses the AGV's line
    obs = Obstacles.from_points([[3.0, 2.5]], velocities=[[0.0, -1.0]], radii=0.3)
    improved = dwa_step(None, (0.0, 0.0, 0.0), (1.0, 0.0), (10.0, 0.0), obs,
                        with_candidates=True)
    classic = dwa_step(None, (0.0, 0.0, 0.0), (1.0, 0.0), (10.0, 0.0), obs,
                       config=DwaConfig(mode="classic"), with_candidates=True)
    assert improved.candidates is not None and classic.candidates is not None
    # the predicted crossing brings the obstacle within reach; its present place does not
    assert improved.candidates.dist_dyna.min() < classic.candidates.dist_sta.min()


@pytest.mark.parametrize(("pose", "velocity", "target", "match"), [
    ((math.nan, 0.0, 0.0), (0.0, 0.0), (1.0, 1.0), "pose must be 3 finite numbers"),
    ((0.0, 0.0, math.inf), (0.0, 0.0), (1.0, 1.0), "pose must be 3 finite numbers"),
    ((0.0, 0.0), (0.0, 0.0), (1.0, 1.0), "pose must be 3 finite numbers"),
    ((0.0, 0.0, 0.0), (math.nan, 0.0), (1.0, 1.0), "velocity must be 2 finite numbers"),
    ((0.0, 0.0, 0.0), (0.0, 0.0), (None, 1.0), "target must be 2"),
    ((0.0, 0.0, 0.0), (3.0, 0.0), (1.0, 1.0), "empty dynamic window"),
    ((0.0, 0.0, 0.0), (0.0, 1.5), (1.0, 1.0), "empty dynamic window"),
])
def test_bad_input_is_a_clear_dwa_input_error(pose: object, velocity: object, target: object,
                                              match: str) -> None:
    with pytest.raises(DwaInputError, match=match):
        dwa_step(None, pose, velocity, target)  # type: ignore[arg-type]


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"max_speed": -1.0}, "max_speed must be >= 0"),
    ({"max_accel": -0.4}, "max_accel must be >= 0"),
    ({"robot_radius": math.nan}, "robot_radius must be a finite number"),
    ({"min_speed": 3.0}, "min_speed 3.0 exceeds max_speed"),
    ({"v_samples": 0}, "v_samples must be an integer >= 1"),
    ({"predict_time": 0.0}, "predict_time must be > 0"),
    ({"mode": "fancy"}, "mode must be 'classic' or 'improved'"),
])
def test_negative_or_nonsense_limits_are_clear_errors(kwargs: dict[str, object],
                                                      match: str) -> None:
    with pytest.raises(DwaInputError, match=match):
        DwaConfig(**kwargs)  # type: ignore[arg-type]


def test_bad_obstacles_name_the_obstacle() -> None:
    with pytest.raises(DwaInputError, match="obstacle 1: positions must be finite"):
        Obstacles.from_points([[0.0, 0.0], [math.nan, 1.0]])
    with pytest.raises(DwaInputError, match="obstacle 0: radius < 0"):
        Obstacles.from_points([[0.0, 0.0]], radii=-0.1)
    with pytest.raises(DwaInputError, match="velocities must be"):
        Obstacles.from_points([[0.0, 0.0]], velocities=[[1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(DwaInputError, match="speed_cap"):
        dwa_step(None, (0.0, 0.0, 0.0), (0.0, 0.0), (1.0, 0.0), speed_cap=-1.0)


def _lane(width_m: float = 1.75, length_m: float = 30.0, res: float = 0.25) -> GridMap:
    """A one-lane aisle along x, ``width_m`` of free cells between walls, y = 0 on its axis."""
    rows = round(width_m / res) + 2
    blocked = np.zeros((rows, round(length_m / res)), bool)
    blocked[0, :] = blocked[-1, :] = True
    return GridMap.from_blocked(blocked, resolution=res, origin=(0.0, -rows * res / 2, 0.0))


def test_braking_keeps_the_present_circle_and_is_always_a_candidate() -> None:
    from planner.dwa_kernel import braking_yaw_rate

    assert braking_yaw_rate(1.0, 0.5, 0.96) == pytest.approx(0.48)
    assert braking_yaw_rate(0.0, 0.3, 0.0) == 0.3  # turning on the spot stays so
    res = dwa_step(None, (0.0, 0.0, 0.0), (1.0, 0.37), (10.0, 0.0), with_candidates=True)
    assert res.candidates is not None
    w_brake = 0.37 * res.window[0] / 1.0
    slowest = res.candidates.v == res.window[0]
    assert np.any(res.candidates.w[slowest] == w_brake)


def _close_in(grid: GridMap, pose: tuple[float, float, float], v0: float,
              walker: np.ndarray, walk: np.ndarray, *, cap: float | None = None,
              yields: bool = True, seconds: float = 8.0) -> tuple[float, float, float]:
    """Drive the DWA down the lane towards a target while a person walks; the person stops
    when the AGV is ahead of them within 0.5 m (as the simulator's people do) unless
    ``yields`` is False. Returns the smallest AGV-person gap, the smallest wall gap and
    the AGV's speed at the smallest person gap (m, m, m/s)."""
    cfg = DwaConfig(max_speed=1.5, robot_radius=0.5)  # the printing factory's AGVs
    local = DwaMap.from_grid(grid)
    v, w = v0, 0.0
    p = walker.astype(float).copy()
    best = (math.inf, math.inf, 0.0)
    wall = math.inf
    for _ in range(round(seconds / DT)):
        ahead = np.dot(np.array(pose[:2]) - p, walk) > 0.0
        gap = math.hypot(pose[0] - p[0], pose[1] - p[1]) - 0.8
        moving = not (yields and ahead and gap < 0.5)
        vel = walk if moving else np.zeros(2)
        obs = Obstacles.from_points([p], velocities=[vel], radii=0.3 + 0.1)
        res = dwa_step(local, pose, (v, w), (29.0, 0.0), obs, config=cfg, speed_cap=cap)
        v, w = res.v, res.w
        pose = arc_pose(*pose, v, w, DT)
        if moving:
            p = p + walk * DT
        gap = math.hypot(pose[0] - p[0], pose[1] - p[1]) - 0.8
        wall = min(wall, grid.clearance_at(pose[0], pose[1]) - 0.5)
        if gap < best[0]:
            best = (gap, wall, v)
    return best[0], wall, best[2]


def test_a_person_stepping_into_the_lane_is_braked_for_straight_not_swerved_into() -> None:
    # the AGV drives the lane at 0.9 m/s; a person steps in from the side 1 m ahead:
    # no trajectory is admissible, and the stop must neither turn into the person (who
    # stops at the lane's edge) nor into a wall
    gap, wall, _ = _close_in(_lane(), (5.0, 0.0, 0.0), 0.9, np.array([6.2, -1.5]),
                             np.array([0.0, 1.25]))
    assert gap > 0.0
    assert wall > 0.0


def test_a_walker_met_head_on_is_stood_for_at_the_sight_speed() -> None:
    # a person walks down the lane at the AGV at 1.3 m/s and never yields, first seen at
    # the edge of a 5 m sensor: at the sight speed the AGV stands before they meet
    from planner.fusion import sight_speed

    cap = sight_speed(5.0 - 0.5 - 0.3, 1.3, 0.4, 0.1)
    gap, _, v_at = _close_in(_lane(), (2.0, 0.0, 0.0), cap, np.array([2.0 + 5.3, 0.0]),
                             np.array([-1.3, 0.0]), cap=cap, yields=False, seconds=6.0)
    assert v_at == 0.0 or gap > 0.0  # any contact is the person walking into a standing AGV
    # while at the site's 1.5 m/s it could not
    gap_fast, _, v_fast = _close_in(_lane(), (2.0, 0.0, 0.0), 1.5, np.array([2.0 + 5.3, 0.0]),
                                    np.array([-1.3, 0.0]), yields=False, seconds=6.0)
    assert gap_fast <= 0.0 and v_fast > 0.0


def _walked_at(pose: tuple[float, float, float], v0: float, w0: float,
               mover_from: tuple[float, float], mover_vel: tuple[float, float], *,
               target: tuple[float, float], grid: GridMap | None = None,
               seconds: float = 4.0) -> tuple[float, float, float]:
    """Drive the DWA towards ``target`` while a mover that does not avoid walks at
    ``mover_vel``; returns the smallest gap between them (m), the AGV's top speed and its
    speed at that smallest gap (m/s)."""
    local = DwaMap.from_grid(grid) if grid is not None else None
    v, w = v0, w0
    m = np.array(mover_from, float)
    vel = np.array(mover_vel, float)
    gap, top, v_at = math.inf, v0, v0
    for _ in range(round(seconds / DT)):
        obs = Obstacles.from_points([m], velocities=[vel], radii=0.3)
        res = dwa_step(local, pose, (v, w), target, obs)
        v, w = res.v, res.w
        pose, m, top = arc_pose(*pose, v, w, DT), m + vel * DT, max(top, v)
        now = math.hypot(pose[0] - m[0], pose[1] - m[1]) - 0.6
        if now < gap:
            gap, v_at = now, v
    return gap, top, v_at


def test_an_agv_slowing_in_a_movers_way_speeds_out_of_it_instead() -> None:
    # a mover that does not avoid walks at 0.42 m/s diagonally into the way of an AGV
    # turning at 0.36 m/s: every braking manoeuvre ends where the mover walks, and
    # braking on (the rule elsewhere) leaves the AGV standing there to be walked into;
    # speeding out of the mover's way keeps clear of it
    for dy in (1.0, 1.2):
        gap, top, _ = _walked_at((0.0, 0.0, 0.72), 0.36, -0.24, (-0.33, dy),
                                 (0.29, -0.31), target=(9.55, 2.96))
        assert gap > 0.0
        assert top > 1.0


def test_with_no_way_out_of_a_movers_way_the_agv_still_brakes_to_stand_before_it() -> None:
    # head-on in a one-lane aisle: every way out meets the mover or a wall, so the
    # braking rule stands, and the AGV is at rest by the time the mover (who does not
    # avoid) walks into it, or keeps clear
    for start in (2.0, 3.0, 4.0):
        gap, _, v_at = _walked_at((0.0, 0.0, 0.0), 0.5, 0.0, (start, 0.0), (-0.8, 0.0),
                                  target=(20.0, 0.0), grid=_lane(width_m=1.25), seconds=4.0)
        assert gap > 0.0 or v_at == 0.0


def test_the_way_out_of_a_movers_way_is_the_compiled_and_the_loop_dwas_alike() -> None:
    rng = np.random.default_rng(11)
    in_way = 0
    for _ in range(30):
        blocked = rng.random((16, 16)) < 0.1
        blocked[6:10, 6:10] = False
        grid = GridMap.from_blocked(blocked)
        pose = (8.0, 8.0, float(rng.uniform(-3, 3)))
        vel = (float(rng.uniform(0.0, 0.6)), float(rng.uniform(-0.3, 0.3)))
        # a mover 1.5 to 3 m off, walking at the AGV (give or take 0.3 rad)
        bearing = rng.uniform(-math.pi, math.pi)
        dist = rng.uniform(1.5, 3.0)
        at = (pose[0] + dist * math.cos(bearing), pose[1] + dist * math.sin(bearing))
        head = bearing + math.pi + rng.uniform(-0.3, 0.3)
        speed = rng.uniform(0.4, 1.2)
        obs = Obstacles.from_points([at], velocities=[[speed * math.cos(head),
                                                       speed * math.sin(head)]], radii=0.3)
        fast = dwa_step(grid, pose, vel, (15.0, 15.0), obs)
        slow = dwa_step_loop(grid, pose, vel, (15.0, 15.0), obs)
        assert fast.stopped == (slow.v is None)
        if not fast.stopped:
            assert (fast.v, fast.w) == (slow.v, slow.w)
            assert fast.admissible == slow.admissible
        # the mover's stretch over the 3 s horizon reaches the AGV where it stands
        ux, uy = obs.velocity[0] * 3.0
        ax, ay = pose[0] - at[0], pose[1] - at[1]
        u = min(max((ax * ux + ay * uy) / (ux * ux + uy * uy), 0.0), 1.0)
        in_way += math.hypot(ax - u * ux, ay - u * uy) < 0.3 + DwaConfig().guard_radius
    assert in_way >= 15  # most cases drawn are in the mover's way, where the rule applies
