"""The fusion planner: goals reached, obstacles avoided, replanning, stuck recovery, bad input."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from planner.dwa import DwaInputError, Obstacles
from planner.dwa_kernel import MARGIN_DIP_FRACTION
from planner.fusion import FusionConfig, FusionPlanner
from planner.fusion_kernel import polyline_distance
from planner.grid import GridMap
from sim.paper.controllers import FusionController
from sim.paper.maps import paper_map_a, paper_map_b
from sim.paper.world import Mover, Scenario, run_episode

RADIUS = FusionConfig().dwa.robot_radius


@pytest.mark.parametrize("make", [paper_map_a, paper_map_b])
def test_the_goal_is_reached_on_the_paper_style_maps_without_collision(make: object) -> None:
    grid = make()  # type: ignore[operator]
    scn = Scenario(grid, (0.5, 0.5, 0.0), (19.5, 19.5, math.pi / 2))
    ctl = FusionController(grid, scn.goal)
    ep = run_episode(scn, ctl, radius=RADIUS, max_time_s=150.0)
    assert ep.reached
    assert ep.collisions == 0
    end = ep.poses[-1]
    assert math.hypot(end[0] - 19.5, end[1] - 19.5) <= FusionConfig().goal_tolerance_m
    heading_error = abs((end[2] - math.pi / 2 + math.pi) % (2 * math.pi) - math.pi)
    assert heading_error <= FusionConfig().heading_tolerance_rad
    assert ctl.planner.mode == "arrived"


def _open_room(w: int = 20, h: int = 12) -> GridMap:
    blocked = np.zeros((h, w), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    return GridMap.from_blocked(blocked)


def test_an_unknown_obstacle_on_the_global_path_is_avoided() -> None:
    grid = _open_room()
    start, goal = (2.5, 6.0, 0.0), (17.5, 6.0, None)
    probe = FusionPlanner(grid, goal)
    probe.step(start, (0.0, 0.0), None, t=0.0)
    path = probe.path
    # a pallet nobody mapped, right on the straight global path
    assert np.all(np.abs(path[:, 1] - 6.0) < 0.6)
    scn = Scenario(grid, start, goal, unknown=np.array([[10.0, 6.0, 0.5]]))
    ep = run_episode(scn, FusionController(grid, goal), radius=RADIUS, max_time_s=60.0)
    assert ep.reached
    assert ep.collisions == 0
    gap = np.hypot(ep.poses[:, 0] - 10.0, ep.poses[:, 1] - 6.0) - 0.5 - RADIUS
    assert gap.min() > 0.0
    # the blind path follower (improved A* alone) drives into it
    blind = run_episode(scn, FusionController(grid, goal, blind=True), radius=RADIUS,
                        max_time_s=60.0)
    assert blind.collisions >= 1


def test_a_moving_obstacle_crossing_the_path_is_avoided() -> None:
    grid = _open_room()
    start, goal = (2.5, 6.0, 0.0), (17.5, 6.0, None)
    # a forklift crossing the aisle at x = 9, timed to meet the AGV there
    mover = Mover(a=(9.0, 1.5), b=(9.0, 10.5), speed=0.8, radius=0.4, phase=0.0)
    scn = Scenario(grid, start, goal, movers=(mover,))
    ep = run_episode(scn, FusionController(grid, goal), radius=RADIUS, max_time_s=60.0)
    assert ep.reached
    assert ep.collisions == 0
    gap = np.hypot(ep.poses[:, 0] - ep.mover_tracks[:, 0, 0],
                   ep.poses[:, 1] - ep.mover_tracks[:, 0, 1]) - 0.4 - RADIUS
    assert gap.min() > 0.0
    # without its sensor the same run hits the forklift: the crossing really is in the way
    blind = run_episode(scn, FusionController(grid, goal, blind=True), radius=RADIUS,
                        max_time_s=60.0)
    assert blind.collisions >= 1


def test_a_path_blocked_by_an_obstacle_that_stays_is_replanned_round_it() -> None:
    # two aisles joined at both ends; a pallet blocks the lower one completely
    blocked = np.zeros((9, 20), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    blocked[4, 3:17] = True  # the rack between the aisles
    grid = GridMap.from_blocked(blocked)
    start, goal = (1.5, 2.5, 0.0), (18.5, 2.5, None)
    scn = Scenario(grid, start, goal, unknown=np.array([[10.5, 2.0, 0.6], [10.5, 3.0, 0.6]]))
    ctl = FusionController(grid, goal)
    ep = run_episode(scn, ctl, radius=RADIUS, max_time_s=120.0)
    events = [e for d in ctl.decisions for e in d.events]
    assert any(e.startswith("planned (path blocked by an obstacle") for e in events), events
    assert ep.reached
    assert ep.collisions == 0
    assert ep.poses[:, 1].max() > 5.0  # it went round by the upper aisle


def test_stuck_detection_fires_in_a_dead_end_and_gives_up_with_a_reason() -> None:
    # one aisle, closed by an unknown pallet: no way round, so replanning cannot help
    blocked = np.zeros((5, 20), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    grid = GridMap.from_blocked(blocked)
    start, goal = (1.5, 2.5, 0.0), (18.5, 2.5, None)
    scn = Scenario(grid, start, goal, unknown=np.array([[10.5, 1.5, 0.6], [10.5, 2.5, 0.6],
                                                        [10.5, 3.5, 0.6]]))
    ctl = FusionController(grid, goal)
    ep = run_episode(scn, ctl, radius=RADIUS, max_time_s=150.0)
    assert not ep.reached
    assert ep.collisions == 0
    events = [e for d in ctl.decisions for e in d.events]
    assert any(e.startswith("stuck:") for e in events), events
    assert any(e.startswith("recovery: backing off") for e in events), events
    assert ctl.planner.mode in ("failed", "no-path")
    last = ctl.decisions[-1]
    assert last.reason.startswith(("gave up", "no global path")), last.reason


def test_leaving_the_path_far_triggers_a_replan() -> None:
    grid = _open_room()
    fp = FusionPlanner(grid, (17.5, 6.0, None))
    first = fp.step((2.5, 6.0, 0.0), (0.0, 0.0), None, t=0.0)
    assert first.decision.events[0].startswith("planned (initial plan)")
    # pushed 3.5 m aside, once the last plan has settled (replan_retry_s)
    moved = fp.step((6.0, 9.5, 0.0), (0.0, 0.0), None, t=FusionConfig().replan_retry_s)
    assert any(e.startswith("planned (left the path)") for e in moved.decision.events)
    assert moved.decision.path[0] == pytest.approx([6.0, 9.5])


def test_an_enclosed_goal_gives_no_path_and_a_stop_with_the_reason() -> None:
    blocked = np.zeros((10, 10), bool)
    blocked[5:8, 5] = blocked[5:8, 7] = blocked[5, 5:8] = blocked[7, 5:8] = True
    grid = GridMap.from_blocked(blocked)
    fp = FusionPlanner(grid, (6.5, 6.5, None))
    cmd = fp.step((1.5, 1.5, 0.0), (0.5, 0.0), None, t=0.0)
    assert cmd.decision.mode == "no-path"
    assert cmd.decision.reason.startswith("no global path")
    assert cmd.v == pytest.approx(0.46)  # braking, at the acceleration limit


def test_the_decision_carries_what_a_viewer_shows() -> None:
    grid = _open_room()
    fp = FusionPlanner(grid, (17.5, 6.0, None), config=FusionConfig(with_candidates=True))
    obs = Obstacles.from_points([[8.0, 7.0]], velocities=[[0.0, -0.5]], radii=0.3)
    cmd = fp.step((2.5, 6.0, 0.0), (0.5, 0.0), obs, t=0.0)
    d = cmd.decision
    assert d.mode == "tracking"
    assert d.path.shape[1] == 2 and len(d.path) >= 2
    assert d.target is not None and d.dwa is not None and d.dwa.candidates is not None
    assert (cmd.v, cmd.w) == (d.dwa.v, d.dwa.w)
    assert d.remaining_m == pytest.approx(15.0, abs=0.1)
    assert d.speed_cap is not None and d.speed_cap > 0


@pytest.mark.parametrize(("pose", "velocity", "match"), [
    ((math.nan, 1.0, 0.0), (0.0, 0.0), "pose must be 3 finite numbers"),
    ((1.0, 1.0, 0.0), (0.0, math.inf), "velocity must be 2 finite numbers"),
])
def test_bad_input_is_a_clear_error(pose: tuple[float, ...], velocity: tuple[float, ...],
                                    match: str) -> None:
    fp = FusionPlanner(_open_room(), (17.5, 6.0, None))
    with pytest.raises(DwaInputError, match=match):
        fp.step(pose, velocity, None, t=0.0)  # type: ignore[arg-type]
    with pytest.raises(DwaInputError, match="time must be finite"):
        fp.step((2.5, 6.0, 0.0), (0.0, 0.0), None, t=math.nan)


def test_bad_goal_and_config_are_clear_errors() -> None:
    with pytest.raises(DwaInputError, match="goal must be finite"):
        FusionPlanner(_open_room(), (math.nan, 1.0, None))
    with pytest.raises(DwaInputError, match=r"FusionConfig\.stuck_after_s must be"):
        FusionConfig(stuck_after_s=-1.0)


Pose = tuple[float, float, float]


def _drive(fp: FusionPlanner, pose: Pose, seconds: float, obstacles: object = None,
           gap: Callable[[Pose], float] = lambda pose: math.inf,
           ) -> tuple[Pose, list[str], float]:
    """Step ``fp`` from rest on exact unicycle arcs until it arrives or ``seconds`` are up;
    ``obstacles(t, pose)`` gives what it senses. The last pose, every event, and the
    smallest ``gap(pose)`` met on the way."""
    from planner.kinematics import arc_pose

    vel = (0.0, 0.0)
    closest = math.inf
    events: list[str] = []
    for k in range(round(seconds / 0.1)):
        t = k * 0.1
        obs = obstacles(t, pose) if callable(obstacles) else None
        cmd = fp.step(pose, vel, obs, t=t)
        events += list(cmd.decision.events)
        vel = (cmd.v, cmd.w)
        pose = arc_pose(*pose, cmd.v, cmd.w, 0.1)
        closest = min(closest, gap(pose))
        if fp.mode == "arrived":
            break
    return pose, events, closest


def test_sight_speed_solves_the_stopping_sight_distance() -> None:
    from planner.fusion import sight_speed

    v = sight_speed(4.2, 1.3, 0.4, 0.1)
    assert v == pytest.approx(0.908, abs=1e-3)
    assert v * 0.1 + v * v / 0.8 + 1.3 * (0.1 + v / 0.4) == pytest.approx(4.2)
    assert sight_speed(0.1, 1.3, 0.4, 0.1) == 0.0  # not even the reaction time fits
    dwa = replace(FusionConfig().dwa, robot_radius=0.5, max_speed=1.5)
    rude = FusionConfig(dwa=dwa, sight_range_m=5.0, agile_yield_m=0.0)
    assert rude.sight_speed == pytest.approx(v)  # nobody gives way: the formula above
    # people who stop 0.5 m short of an AGV ahead let it go faster, not as fast as 1.5 m/s
    polite = FusionConfig(dwa=dwa, sight_range_m=5.0)
    assert v < polite.sight_speed < 1.5
    assert FusionConfig().sight_speed == FusionConfig().dwa.max_speed


def test_near_a_person_the_agv_keeps_a_speed_it_can_stand_from_before_they_reach_it() -> None:
    from planner.fusion_kernel import gap_when_standing, stand_speed

    grid = _open_room()
    fp = FusionPlanner(grid, (17.5, 6.0, None))
    person = Obstacles.from_points([[6.0, 7.6]], radii=0.4, agility=1.3)  # 1.6 m aside
    pallet = Obstacles.from_points([[6.0, 7.6]], radii=0.4)
    cap_person = fp.step((5.0, 6.0, 0.0), (0.8, 0.0), person, t=0.0).decision.speed_cap
    cap_pallet = fp.step((5.0, 6.0, 0.0), (0.8, 0.0), pallet, t=0.1).decision.speed_cap
    cfg = FusionConfig()
    gap = math.hypot(1.0, 1.6) - 0.4 - RADIUS
    assert cap_person is not None
    # from it the AGV stands the margin short of the person walking at it until they give
    # way, 0.5 m short of it; a little faster, it would not
    assert gap_when_standing(cap_person, gap, 1.3, cfg.agile_yield_m, 0.4, 0.1) \
        == pytest.approx(cfg.agile_margin_m, abs=1e-6)
    assert gap_when_standing(cap_person + 0.01, gap, 1.3, cfg.agile_yield_m, 0.4, 0.1) \
        < cfg.agile_margin_m
    # and faster than if nobody gave way
    assert cap_person > stand_speed(gap - cfg.agile_margin_m, 1.3, 0.4, 0.1)
    assert cap_pallet is not None and cap_person is not None and cap_pallet > cap_person


def test_a_blocked_dead_end_is_waited_for_and_driven_once_the_pallet_has_gone() -> None:
    # one aisle with no way round; a pallet is put in it once the AGV is on its way and
    # taken away at t = 50 s
    blocked = np.zeros((5, 20), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    grid = GridMap.from_blocked(blocked)
    pallet = Obstacles.from_points([[10.5, 1.5], [10.5, 2.5], [10.5, 3.5]], radii=0.6)
    fp = FusionPlanner(grid, (18.5, 2.5, None))
    pose, events, _ = _drive(fp, (1.5, 2.5, 0.0), 120.0,
                          lambda t, pose: pallet if 2.0 < t < 50.0 else None)
    assert any(e.startswith("stuck:") for e in events), events
    assert fp.mode == "arrived"  # it waited, it did not give up
    assert math.hypot(pose[0] - 18.5, pose[1] - 2.5) <= FusionConfig().goal_tolerance_m
    assert any(e.startswith("forgot obstacles") for e in events), events


def test_replanning_in_place_does_not_hide_being_stuck() -> None:
    # a standing obstacle on the way that moves a little every few seconds keeps the
    # planner replanning round it; the AGV is held still: the watchdog must fire anyway
    grid = _open_room()
    fp = FusionPlanner(grid, (17.5, 6.0, None))
    pose = (2.5, 6.0, 0.0)
    modes = []
    for k in range(300):
        t = k * 0.1
        y = 6.0 + 0.8 * ((k // 25) % 2)  # it shifts every 2.5 s
        obs = Obstacles.from_points([[4.0, y]], radii=0.6)
        fp.step(pose, (0.0, 0.0), obs, t=t)
        modes.append(fp.mode)
    assert fp.replans >= 2
    assert "waiting" in modes or "rotating" in modes


def test_near_a_walkway_a_wall_hides_the_agv_slows_for_whoever_may_step_out() -> None:
    # an aisle along y = 2.5 with a wall beside it (y 4-5, x 5-8); a walkway runs behind the
    # wall and comes out at its end: someone on it is hidden until the AGV is past the wall
    blocked = np.zeros((10, 20), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    blocked[4, 5:8] = True
    grid = GridMap.from_blocked(blocked)
    walkway = np.column_stack([np.linspace(5.5, 9.0, 15), np.full(15, 5.5)])
    cfg = FusionConfig(sight_range_m=5.0)
    open_eyes = FusionPlanner(grid, (17.5, 2.5, None), config=cfg)
    wary = FusionPlanner(grid, (17.5, 2.5, None), config=cfg, walkways=walkway)
    pose, vel = (4.0, 2.5, 0.0), (1.0, 0.0)
    cap_open = open_eyes.step(pose, vel, None, t=0.0).decision.speed_cap
    cap_wary = wary.step(pose, vel, None, t=0.0).decision.speed_cap
    assert cap_open is not None and cap_wary is not None
    assert cap_wary < cap_open
    # the walkway in plain sight (no wall): nobody hides there, and the AGV keeps its speed
    no_wall = blocked.copy()
    no_wall[4, 5:8] = False
    plain = GridMap.from_blocked(no_wall)
    seen = FusionPlanner(plain, (17.5, 2.5, None), config=cfg, walkways=walkway)
    assert seen.step(pose, vel, None, t=0.0).decision.speed_cap == pytest.approx(cap_open)


def test_lines_of_sight_stop_at_walls() -> None:
    from planner.fusion_kernel import nearest_hidden, visible

    blocked = np.zeros((8, 8), bool)
    blocked[2:6, 4] = True  # a wall at x in [4, 5) m
    assert visible(blocked, 0.0, 0.0, 1.0, 1.5, 3.5, 3.5, 3.5)
    assert not visible(blocked, 0.0, 0.0, 1.0, 1.5, 3.5, 6.5, 3.5)
    assert visible(blocked, 0.0, 0.0, 1.0, 1.5, 7.5, 6.5, 7.5)  # round the wall's end
    points = np.array([[6.5, 3.5], [3.5, 3.5], [6.5, 7.5]])
    assert nearest_hidden(1.5, 3.5, points, blocked, 0.0, 0.0, 1.0, 10.0) == pytest.approx(5.0)
    assert nearest_hidden(1.5, 3.5, points, blocked, 0.0, 0.0, 1.0, 4.0) == math.inf


def test_a_person_close_behind_the_agv_does_not_hold_it_still() -> None:
    # a person standing 0.25 m behind an AGV in a dead-end bay waits for it to go; were
    # the AGV held still for them too, neither would ever move
    grid = _open_room()
    close = 0.25 + 0.3 + RADIUS            # centres apart: a 0.25 m gap between them
    behind = Obstacles.from_points([[5.0 - close, 6.0]], radii=0.3, agility=1.2)
    ahead = Obstacles.from_points([[5.0 + close, 6.0]], radii=0.3, agility=1.2)
    caps = []
    for k, person in enumerate((None, behind, ahead)):
        fp = FusionPlanner(grid, (17.5, 6.0, None))
        caps.append(fp.step((5.0, 6.0, 0.0), (0.2, 0.0), person, t=0.1 * k).decision.speed_cap)
    alone, with_behind, with_ahead = caps
    assert alone is not None and alone > 0.5
    assert with_behind == alone                    # behind: the path's own cap
    assert with_ahead is not None and with_ahead <= 0.1   # ahead, that close: a creep


@pytest.mark.parametrize("start", [(4.65, 8.08), (4.61, 8.12), (4.65, 8.15), (4.61, 8.2)])
def test_an_agv_pushed_into_a_bay_beside_a_one_lane_aisle_drives_out_of_it(
        start: tuple[float, float]) -> None:
    # The printing factory's lane between presses 1 and 2 (1.75 m, 0.25 m cells) with the
    # bay where a walkway ends; an AGV of 0.5 m radius stands in the bay's mouth, pushed
    # there by people, facing up the aisle. Its plan's first target is the free cell beside
    # it, within 0.3 m; the straight way on up the aisle grazes the bay's corner. Aimed past
    # that target, every forward arc of the DWA closes in on the corner and the AGV never
    # moves again: it must take the target beside it and drive out of the bay.
    res = 0.25
    free = np.zeros((64, 40), bool)
    free[round(0.5 / res):round(15.5 / res), round(4.25 / res):round(6.0 / res)] = True
    free[round(7.0 / res):round(8.5 / res), round(3.0 / res):round(6.0 / res)] = True
    grid = GridMap.from_blocked(~free, resolution=res)
    base = FusionConfig()
    config = replace(base, dwa=replace(base.dwa, robot_radius=0.5))
    probe = FusionPlanner(grid, (5.125, 14.5, None), config=config)
    probe.step((*start, 1.54), (0.0, 0.0), None, t=0.0)
    assert math.dist(probe.path[0], probe.path[1]) < 0.3  # the first target: beside it
    fp = FusionPlanner(grid, (5.125, 14.5, None), config=config)
    pose, _, _ = _drive(fp, (*start, 1.54), 60.0)
    assert fp.mode == "arrived"
    assert math.hypot(pose[0] - 5.125, pose[1] - 14.5) <= config.goal_tolerance_m


def test_a_close_target_is_kept_only_while_it_leads_on() -> None:
    # the printing factory's lane between presses 1 and 2 where it opens north into the
    # aisle: the target is the lane's end (35.375, 39.375), the next one up the aisle to
    # the north-east, out of sight from the AGV round the lane's east corner
    from fleet.site import load_site
    from planner.fusion_kernel import suffix_lengths

    grid = load_site("printing-factory").grid
    base = FusionConfig()
    fp = FusionPlanner(grid, (43.0, 40.5, None),
                       config=replace(base, dwa=replace(base.dwa, robot_radius=0.5)))
    here = np.array([35.2, 39.0])
    path = np.array([here, [35.375, 39.375], [36.375, 40.25], [43.0, 40.5]])

    def index_after(x: float, y: float) -> int:
        fp._path, fp._suffix, fp._index = path, suffix_lengths(path), 1
        fp._advance(x, y)
        return fp._index

    # short of it (0.24 m), the next out of sight: kept, it leads on round the corner
    assert index_after(35.45, 39.15) == 1
    # past it (0.18 m, by the corner, where turning back to it makes the AGV dither): passed,
    # it lies behind the AGV on the way to the next
    assert index_after(35.53, 39.28) == 2
    # the next in sight: passed, as always
    assert index_after(35.25, 39.22) == 2


def _factory_planner(goal: tuple[float, float]) -> FusionPlanner:
    """A planner for the bundled fleet's AGV (0.5 m, 1.2 m/s) on the printing factory's map."""
    from fleet.site import load_site

    base = FusionConfig()
    config = replace(base, dwa=replace(base.dwa, robot_radius=0.5, max_speed=1.2))
    return FusionPlanner(load_site("printing-factory").grid, (*goal, None), config=config)


@pytest.mark.parametrize(("start", "goal"), [
    ((35.52, 39.27, 0.73), (39.625, 41.375)),     # lane-P1-P2's exit, its north-east corner
    ((35.52, 39.27, 0.81), (43.0, 40.5)),
    ((36.69, 23.45, 3.12), (22.0, 22.5)),         # along the wall south of the lane's entrance
    ((34.624, 23.623, -3.023), (30.0, 25.25)),    # under the entrance's south-west corner
])
def test_an_agv_at_rest_right_at_its_margin_by_a_wall_drives_on(
        start: tuple[float, float, float], goal: tuple[float, float]) -> None:
    # The printing factory's own map; 0.552 m from the lane exit's corner, 0.55 m from the
    # wall, the guarded radius 0.55 m. With no arc allowed under the margin, every forward
    # arc closes in on the corner (each starts along the heading) and the AGV at the lane's
    # exit stands through recovery after recovery: it must turn away and drive on, dipping
    # under its margin by no more than the fraction allowed.
    fp = _factory_planner(goal)
    config = fp.config
    pose, events, closest = _drive(fp, start, 30.0, gap=lambda p: fp._clearance(p[0], p[1]))
    assert fp.mode == "arrived", (pose, events)
    assert not any(e.startswith("stuck") for e in events)
    dwa = config.dwa
    # it may dip under its margin by the fraction allowed, never nearer the wall than that
    assert closest >= dwa.robot_radius + (1 - MARGIN_DIP_FRACTION) * dwa.safety_margin - 0.01



@pytest.mark.parametrize("bearing_deg", [0, 90, 270, 300])
def test_a_person_at_rest_beside_the_agv_does_not_keep_it_inside_its_margin_by_a_wall(
        bearing_deg: int) -> None:
    # An AGV at rest inside its 0.55 m margin from a wall, a person at rest 1.17 m away: a
    # veto on backing out of the margin while anyone stands within reach, moving or not,
    # holds it there for good, so a person at rest must not veto it. The place: under the
    # entrance's south-west corner of lane-P1-P2, where the AGV must back out (see the test
    # above), the person at four bearings.
    fp = _factory_planner((30.0, 25.25))
    start = (34.624, 23.623, -3.023)
    a = math.radians(bearing_deg)
    person = Obstacles.from_points([[start[0] + 1.17 * math.cos(a),
                                     start[1] + 1.17 * math.sin(a)]], radii=0.3, agility=1.3)
    pose, events, _ = _drive(fp, start, 60.0, lambda t, p: person)
    assert fp.mode == "arrived", (pose, events)
    assert not any(e.startswith("stuck") for e in events), events
    assert any(e.startswith("inside the margin by a wall") for e in events), events


def _pallet_outline(x0: float, y0: float, x1: float, y1: float) -> Obstacles:
    """A pallet at rest as the simulated lidar reports it: 0.1 m discs round its outline."""
    xs, ys = np.linspace(x0, x1, 8), np.linspace(y0, y1, 6)
    edge = np.concatenate([np.column_stack([xs, np.full(8, y0)]),
                           np.column_stack([np.full(6, x1), ys]),
                           np.column_stack([xs, np.full(8, y1)]),
                           np.column_stack([np.full(6, x0), ys])])
    return Obstacles.from_points(np.unique(edge, axis=0), radii=0.1, agility=0.0)


@pytest.mark.parametrize("heading", [-0.891, -0.5, 0.0, 0.3])
def test_an_agv_at_rest_at_the_margin_of_a_pallet_backs_out_and_drives_on(
        heading: float) -> None:
    # An AGV bound for FG1 at rest 0.011 m outside the guarded radius of a pallet's corner,
    # the walls more than a metre away: every arc towards its target closes in on the corner
    # by a hair and standing keeps the gap (the distance term is normalised over the
    # candidates), so it must back out and drive on. The pallet's outline is as the lidar
    # senses it.
    fp = _factory_planner((58.0, 7.75))
    pallet = _pallet_outline(56.479, 11.106, 57.679, 11.906)
    rows = pallet.packed()

    def gap(p: Pose) -> float:
        return float(np.min(np.hypot(rows[:, 0] - p[0], rows[:, 1] - p[1]) - rows[:, 4]))

    start = (55.8296, 10.9818, heading)
    guard = fp.config.dwa.guard_radius
    assert guard <= gap(start) < guard + 0.02
    pose, events, closest = _drive(fp, start, 60.0, lambda t, p: pallet, gap)
    assert fp.mode == "arrived", (pose, events)
    assert not any(e.startswith("stuck") for e in events), events
    assert closest > fp.config.dwa.robot_radius   # it never touched the pallet


@pytest.mark.parametrize("heading", [0.48, 0.8, 1.713, 2.5])
def test_an_agv_at_its_margin_from_a_person_at_rest_it_passes_abeam_drives_on(
        heading: float) -> None:
    # An AGV bound for P3-delivery at (51.46, 15.55), its path passing a person at rest
    # abeam (the pause spot at a walkway's end, where people stop one after another), the
    # AGV at its margin from them (0.15 m between the footprints), the person 0.006 rad
    # ahead of square: a people cap taken from the heading of the moment holds it still,
    # and the target's bearing is no better; it must drive on without closing in.
    fp = _factory_planner((50.0, 25.25))
    person_xy = (51.0, 16.5)
    person = Obstacles.from_points([person_xy], radii=0.4, agility=1.3)

    def gap(p: Pose) -> float:
        return math.hypot(p[0] - person_xy[0], p[1] - person_xy[1])

    start = (51.456, 15.554, heading)
    pose, events, closest = _drive(fp, start, 60.0, lambda t, p: person, gap)
    assert fp.mode == "arrived", (pose, events)
    assert not any(e.startswith("stuck") for e in events), events
    assert closest >= gap(start) - 0.01   # it never closed in on the person


def test_an_obstacle_planned_round_once_is_not_planned_round_again() -> None:
    # The paper's reconstruction (map R) with its three unknown discs on the path: the DWA
    # passes a disc the path was planned round; planning again round it would find the
    # same way and brake for the new path.
    from sim.paper.experiments import RADIUS as PAPER_RADIUS
    from sim.paper.experiments import layouts, paper_scenario

    scn = paper_scenario(layouts()["R"], unknown=True, mover=False)
    ctl = FusionController(scn.grid, scn.goal)
    ep = run_episode(scn, ctl, radius=PAPER_RADIUS, max_time_s=120.0)
    assert ep.reached
    assert ep.collisions == 0
    blocked = [e.split(" for ")[0] for d in ctl.decisions for e in d.events
               if e.startswith("planned (path blocked by an obstacle")]
    assert blocked, "the discs block the first path"
    assert len(blocked) == len(set(blocked)), blocked


def test_beside_a_straight_path_the_turn_cap_is_set_by_the_path_node_not_the_look_ahead() -> None:
    # an AGV 0.8 m beside a 15 m straight path, heading along it at 0.6 m/s: the arc onto
    # the look-ahead point 1.6 m away would cap it below 1 m/s; the arc onto the path node
    # 14 m ahead leaves it its top speed
    grid = _open_room()
    goal = (17.5, 6.0, None)
    fp = FusionPlanner(grid, goal)
    fp.step((2.5, 6.0, 0.0), (0.0, 0.0), None, t=0.0)
    assert len(fp.path) == 2
    cmd = fp.step((3.5, 6.8, 0.0), (0.6, 0.0), None, t=0.1)
    assert cmd.decision.mode == "tracking"
    assert cmd.decision.speed_cap is not None
    target = cmd.decision.target
    assert target is not None and math.hypot(target[0] - 3.5, target[1] - 6.8) < 2.0
    bearing = math.atan2(target[1] - 6.8, target[0] - 3.5)
    look_ahead_arc = 0.8 * fp.config.dwa.max_yaw_rate * math.hypot(
        target[0] - 3.5, target[1] - 6.8) / (2.0 * math.sin(abs(bearing)))
    assert look_ahead_arc < 1.2
    assert cmd.decision.speed_cap >= 1.9


def test_a_blocking_obstacle_sets_no_cap_before_the_replan() -> None:
    # a disc at rest on the path 4.5 m ahead blocks it; until the replan the AGV keeps the
    # speed its path allows (the DWA brakes for the disc, the replan goes round it)
    grid = _open_room()
    goal = (17.5, 6.0, None)
    fp = FusionPlanner(grid, goal)
    fp.step((2.5, 6.0, 0.0), (0.0, 0.0), None, t=0.0)
    disc = Obstacles.from_points([[8.5, 6.0]], radii=0.4)
    cmd = fp.step((4.0, 6.0, 0.0), (1.8, 0.0), disc, t=0.1)
    free = FusionPlanner(grid, goal)
    free.step((2.5, 6.0, 0.0), (0.0, 0.0), None, t=0.0)
    alone = free.step((4.0, 6.0, 0.0), (1.8, 0.0), None, t=0.1)
    assert fp.replans == 0
    assert cmd.decision.speed_cap == pytest.approx(alone.decision.speed_cap)
    assert cmd.decision.speed_cap is not None and cmd.decision.speed_cap > 1.9


def test_a_corner_no_arc_can_round_is_driven_at_the_corner_speed_not_a_creep() -> None:
    # a 1 m corridor turning 90 degrees: inside the footprint's clearance no arc rounds
    # the corner, so the AGV brakes for the speed of an arc that swings out 0.15 m at most
    blocked = np.ones((12, 12), bool)
    blocked[2, 2:10] = False
    blocked[2:10, 9] = False
    grid = GridMap.from_blocked(blocked)
    fp = FusionPlanner(grid, (9.5, 9.5, None))
    fp.step((2.5, 2.5, 0.0), (0.0, 0.0), None, t=0.0)
    assert np.allclose(fp.path, [[2.5, 2.5], [9.5, 2.5], [9.5, 9.5]])
    cfg = fp.config
    corner = cfg.dwa.max_yaw_rate * cfg.corner_error_m / (1.0 / math.cos(math.pi / 4) - 1.0)
    cmd = fp.step((9.3, 2.5, 0.0), (0.4, 0.0), None, t=0.1)
    assert cmd.decision.speed_cap == pytest.approx(
        math.sqrt(corner ** 2 + 2.0 * cfg.dwa.max_accel * 0.2), abs=0.02)
    assert cmd.decision.speed_cap > math.sqrt(cfg.creep_speed_mps ** 2
                                              + 2.0 * cfg.dwa.max_accel * 0.2) + 0.04


def test_an_agv_round_a_corner_outside_its_key_points_tolerance_heads_for_the_next() -> None:
    # a wall across the room's lower part puts one wide corner into the path; an AGV on
    # the corner's arc beyond its middle, more than the waypoint tolerance from the key
    # point, has passed that key point: it heads for the next one at the speed of its
    # path, not back to the one behind it at a crawl
    blocked = np.zeros((14, 24), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    blocked[:9, 12] = True
    grid = GridMap.from_blocked(blocked)
    fp = FusionPlanner(grid, (20.5, 2.5, None))
    fp.step((3.5, 2.5, 0.0), (0.0, 0.0), None, t=0.0)
    assert len(fp.path) >= 3
    curve, node = fp._curve, fp._curve_node
    key = fp.path[1]
    beyond = [i for i in range(1, len(curve) - 1) if node[i] == 2
              and math.hypot(*(curve[i] - key)) > fp.config.waypoint_tolerance_m]
    assert beyond, "the first corner's arc reaches beyond the waypoint tolerance"
    i = beyond[0]
    heading = math.atan2(*(curve[i + 1] - curve[i])[::-1])
    cmd = fp.step((float(curve[i, 0]), float(curve[i, 1]), heading), (0.8, 0.0), None,
                  t=0.1)
    assert cmd.decision.target_index == 2
    assert cmd.decision.speed_cap is not None
    assert cmd.decision.speed_cap > 0.5


def test_an_agv_setting_off_aims_at_its_key_point_until_it_faces_the_smoothed_path() -> None:
    # at rest with its way 0.8 rad aside (less than turn_in_place_rad), an AGV that has not
    # set off yet drives at once, aiming at the path node as the paper's DWA does: aimed at
    # the look-ahead point 1 m ahead, it would swing past the path's first arc and have to
    # turn round. Once it faces the look-ahead point within start_turn_rad it aims there
    grid = _open_room()
    goal = (17.5, 6.0, None)
    planner = FusionPlanner(grid, goal)
    cmd = planner.step((2.5, 6.0, 0.8), (0.0, 0.0), None, t=0.0)
    assert cmd.decision.reason.startswith("DWA"), cmd.decision.reason
    assert cmd.decision.target == pytest.approx(tuple(planner.path[cmd.decision.target_index]))
    cmd = planner.step((2.6, 6.0, 0.1), (0.2, 0.0), None, t=0.1)
    assert cmd.decision.target is not None
    assert cmd.decision.target[0] < 6.0  # the look-ahead point, not the goal 15 m away
    # and it keeps aiming there when it turns aside again (a person passed)
    cmd = planner.step((2.7, 6.0, 0.8), (0.2, 0.0), None, t=0.2)
    assert cmd.decision.target is not None and cmd.decision.target[0] < 6.0


def test_planners_given_one_memory_share_what_they_stamped() -> None:
    # a pallet (slow discs) across the room's middle, seen from the start: the first
    # planner stamps it; a second one, made later for the same AGV with the same memory,
    # plans round it although it senses nothing (the pallet is out of its sight)
    grid = _open_room(30, 12)
    plan = grid.inflate(FusionConfig().dwa.robot_radius)
    memory = FusionPlanner.new_memory(plan, FusionConfig())
    pallet = Obstacles.from_points([[6.0, y] for y in np.arange(1.5, 10.6, 0.5)], radii=0.3)
    first = FusionPlanner(grid, (12.5, 6.0, None), plan_grid=plan, memory=memory)
    for k in range(40):
        first.step((2.5, 6.0, 0.0), (0.0, 0.0), pallet, t=0.1 * k)
    assert len(memory) > 0 and first.memory is memory
    second = FusionPlanner(grid, (12.5, 6.0, None), plan_grid=plan, memory=memory)
    cmd = second.step((2.5, 6.0, 0.0), (0.0, 0.0), None, t=4.1)
    assert cmd.decision.mode == "no-path"  # the stamped wall of discs closes the room
    alone = FusionPlanner(grid, (12.5, 6.0, None), plan_grid=plan)
    assert alone.step((2.5, 6.0, 0.0), (0.0, 0.0), None, t=4.1).decision.mode != "no-path"
    # a memory made for another plan grid is refused, with a one-line reason
    with pytest.raises(DwaInputError, match="memory must stamp the planner's own plan grid"):
        FusionPlanner(grid, (12.5, 6.0, None), memory=memory)


def _driven_round(cfg: FusionConfig, grid: GridMap, goal: tuple[float, float, None],
                  scn: Scenario) -> np.ndarray:
    """The poses driven to the goal, which the run must reach without contact after at
    least one replan round what blocks its way."""
    ctl = FusionController(grid, goal, config=cfg)
    ep = run_episode(scn, ctl, radius=RADIUS, max_time_s=90.0)
    assert ep.reached and ep.collisions == 0
    assert ctl.planner.replans >= 1, "the pallet blocks the first path"
    return ep.poses


def test_a_plan_round_a_pallet_leaves_it_a_berth_where_there_is_room() -> None:
    grid = _open_room()
    start, goal = (2.5, 6.0, 0.0), (17.5, 6.0, None)
    pallet = Obstacles.from_points([[10.0, 6.0]], radii=0.5)  # on the straight way
    cfg = FusionConfig()
    need = cfg.dwa.guard_radius + cfg.footprint_margin_m
    gaps = {}
    for berth in (cfg.stamp_berth_m, 0.0):
        planner = FusionPlanner(grid, goal, config=replace(cfg, stamp_berth_m=berth))
        planner.step(start, (0.0, 0.0), pallet, t=0.0)
        assert len(planner.memory) == 1  # the first plan ran into it and went round
        path = planner.path
        gaps[berth] = polyline_distance(10.0, 6.0, path, 0, len(path)) - 0.5 - need
    assert gaps[cfg.stamp_berth_m] >= cfg.stamp_berth_m
    assert 0.0 <= gaps[0.0] < cfg.stamp_berth_m


def test_the_berth_is_not_bought_with_a_long_way_round() -> None:
    # two aisles joined at both ends; a pallet in the lower one leaves room to pass it,
    # but not with the berth: the way round by the upper aisle is 6 m longer
    blocked = np.zeros((9, 20), bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    blocked[4, 3:17] = True
    grid = GridMap.from_blocked(blocked)
    start, goal = (1.5, 2.5, 0.0), (18.5, 2.5, None)
    scn = Scenario(grid, start, goal, unknown=np.array([[10.5, 1.8, 0.5]]))
    cfg = FusionConfig()
    poses = _driven_round(cfg, grid, goal, scn)
    assert poses[:, 1].max() < 4.0  # it passed the pallet in the lower aisle
    # allowed twice the length for the berth, it goes round by the upper aisle
    poses = _driven_round(replace(cfg, berth_detour=1.0), grid, goal, scn)
    assert poses[:, 1].max() > 5.0
