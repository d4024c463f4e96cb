"""Other AGVs as dynamic obstacles: merged with the sensed points without counting one twice,
carried forward when stale, and avoided in closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.controller import AgentController
from agents.errors import AgentErrorType, AgentInputError
from agents.observation import AGV_KIND, Observation, Peer, Peers, Sensed
from agents.obstacles import PERSON_KIND, MergeConfig, ObstacleMerger, merge_obstacles
from fleet.protocol import Waypoint
from fleet.telemetry.frames import AgvView
from planner.kinematics import arc_pose
from sim.sensor import SensedKind
from tests.agents.loop import Trace, drive, open_room, order, room_with_walls


def _sensed(xy: list[tuple[float, float]], kind: list[int] | None,
            radius: float = 0.4) -> Sensed:
    n = len(xy)
    return Sensed(np.array(xy, dtype=np.float64).reshape(-1, 2), np.zeros((n, 2)),
                  np.full(n, radius), None if kind is None else np.array(kind, np.int8))


def test_the_agv_kind_code_is_the_simulators() -> None:
    assert AGV_KIND == SensedKind.AGV


def test_a_peer_the_sensor_sees_is_counted_once() -> None:
    peers = Peers.of([Peer("b", 5.0, 5.0, 0.0, 1.0, 0.0, 0.5), Peer("c", 8.0, 5.0, 0.0, 0.0, 0.0,
                                                                   0.5)])
    seen_b = _sensed([(5.05, 5.0)], [AGV_KIND])
    obs = merge_obstacles(seen_b, peers, me=(4.0, 5.0))
    assert len(obs) == 2  # b once (as sensed), c from its report
    assert obs.xy.tolist() == [[5.05, 5.0], [8.0, 5.0]]
    # a person standing where b is reported does not hide b
    person = _sensed([(5.05, 5.0)], [int(SensedKind.PERSON)], radius=0.3)
    assert len(merge_obstacles(person, peers, me=(4.0, 5.0))) == 3
    # without kinds any sensed disc that close is taken for b; a pallet point (radius 0) is not
    assert len(merge_obstacles(_sensed([(5.05, 5.0)], None), peers, me=(4.0, 5.0))) == 2
    assert len(merge_obstacles(_sensed([(5.05, 5.0)], None, radius=0.0), peers,
                               me=(4.0, 5.0))) == 3


def test_self_far_peers_and_velocities() -> None:
    peers = Peers.of([Peer("me", 0.0, 0.0, 0.0, 2.0, 0.0, 0.5),
                      Peer("near", 3.0, 0.0, math.pi / 2, 1.5, 0.0, 0.6),
                      Peer("far", 30.0, 0.0, 0.0, 1.0, 0.0, 0.5)])
    obs = merge_obstacles(None, peers, me=(0.0, 0.0), skip="me",
                          config=MergeConfig(margin_m=0.15), horizon_s=3.0, speed_mps=2.0)
    assert obs.xy.tolist() == [[3.0, 0.0]]
    assert obs.velocity[0] == pytest.approx([0.0, 1.5])
    assert obs.radius.tolist() == pytest.approx([0.75])  # the footprint plus the margin
    # what can come into contact within the horizon: a standing AGV 8 m off cannot, a
    # moving one can (3 s x (2 + 0) m/s + radii 1.1 m = 7.1 m < 8 m < 11.6 m)
    standing = Peers.of([Peer("s", 8.0, 0.0, math.pi, 0.0, 0.0, 0.5),
                         Peer("m", 0.0, 8.0, 0.0, 1.5, 0.0, 0.5)])
    near = merge_obstacles(None, standing, me=(0.0, 0.0), horizon_s=3.0, speed_mps=2.0,
                           radius_m=0.5)
    assert near.xy.tolist() == [[0.0, 8.0]]
    sensed = merge_obstacles(_sensed([(1.0, 1.0)], None, radius=0.3), Peers.none(),
                             me=(0.0, 0.0), config=MergeConfig(margin_m=0.15))
    assert sensed.radius.tolist() == pytest.approx([0.45])


def test_a_stale_report_is_carried_forward_on_its_arc() -> None:
    peers = Peers.of([Peer("b", 2.0, 0.0, 0.0, 1.0, 0.5, 0.5, stamp=9.6)])
    obs = merge_obstacles(None, peers, me=(0.0, 0.0), t=10.0)
    x, y, th = arc_pose(2.0, 0.0, 0.0, 1.0, 0.5, 0.4)
    assert obs.xy[0] == pytest.approx([x, y])
    assert obs.velocity[0] == pytest.approx([math.cos(th), math.sin(th)])
    # never more than max_extrapolation_s
    old = Peers.of([Peer("b", 2.0, 0.0, 0.0, 1.0, 0.0, 0.5, stamp=0.0)])
    far = merge_obstacles(None, old, me=(0.0, 0.0), t=10.0,
                          config=MergeConfig(max_extrapolation_s=1.0))
    assert far.xy[0] == pytest.approx([3.0, 0.0])


def test_a_merger_reuses_its_buffer_and_grows_it() -> None:
    merger = ObstacleMerger(horizon_s=10.0)
    many = Peers.of([Peer(f"p{k}", float(k % 9), float(k // 9), 0.0, 0.0, 0.0, 0.3)
                     for k in range(80)])
    assert len(merger.merge(None, many, me=(0.0, 0.0))) == 80
    again = merger.merge(_sensed([(1.0, 1.0)], [int(SensedKind.PERSON)]), many, me=(0.0, 0.0))
    assert len(again) == 81 and again.xy[0].tolist() == [1.0, 1.0]


def test_views_are_peers() -> None:
    view = AgvView(id="b", x=1.0, y=2.0, theta=0.5, radius=0.45, v=0.3, w=0.1)
    peers = Peers.of([view], stamp=4.0)
    assert peers.ids == ("b",)
    assert peers.packed.tolist() == [[1.0, 2.0, 0.5, 0.3, 0.1, 0.45, 4.0]]


@pytest.mark.parametrize(("kwargs", "word"), [
    ({"ids": ["a", "a"]}, "distinct"),
    ({"pose": [[0.0, math.nan, 0.0], [1.0, 1.0, 0.0]]}, "finite"),
    ({"radius": [-1.0, 0.5]}, "radius"),
    ({"twist": [[0.0, 0.0]]}, "twist"),
    ({"stamp": [math.inf, 0.0]}, "stamp"),
])
def test_bad_peer_arrays_are_named_errors(kwargs: dict[str, object], word: str) -> None:
    args: dict[str, object] = {"ids": ["a", "b"], "pose": [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
                               "twist": [[0.0, 0.0], [0.0, 0.0]], "radius": [0.5, 0.5],
                               "stamp": None}
    args.update(kwargs)
    with pytest.raises(AgentInputError, match=word):
        Peers.from_arrays(**args)  # type: ignore[arg-type]


def test_an_agv_standing_on_the_path_is_driven_around_without_contact() -> None:
    radius, other_r = 0.4, 0.5
    ctl = AgentController(serial="agv01", grid=open_room(), start_pose=(2.0, 8.0, 0.0),
                          radius_m=radius)
    ctl.on_order(order("o1", [Waypoint("a", 2.0, 8.0), Waypoint("b", 26.0, 8.0)]), 0.0)
    # the other AGV is reported only (no sensor here), standing on the straight line
    parked = Peers.of([Peer("agv02", 14.0, 8.0, 0.0, 0.0, 0.0, other_r),
                       Peer("agv01", 2.0, 8.0, 0.0, 0.0, 0.0, radius)])
    tr = drive(ctl, Trace(pose=(2.0, 8.0, 0.0)), seconds=120.0, peers=lambda t: parked,
               until=lambda c: not c.order_context.executing)
    gaps = np.hypot(tr.xy()[:, 0] - 14.0, tr.xy()[:, 1] - 8.0) - radius - other_r
    assert gaps.min() > 0.05
    assert ctl.order_context.last_node_id == "b"
    # without the report it would have driven straight through it
    blind = AgentController(serial="agv01", grid=open_room(), start_pose=(2.0, 8.0, 0.0),
                            radius_m=radius)
    blind.on_order(order("o1", [Waypoint("a", 2.0, 8.0), Waypoint("b", 26.0, 8.0)]), 0.0)
    straight = drive(blind, Trace(pose=(2.0, 8.0, 0.0)), seconds=120.0,
                     until=lambda c: not c.order_context.executing)
    assert (np.hypot(straight.xy()[:, 0] - 14.0, straight.xy()[:, 1] - 8.0)
            - radius - other_r).min() < 0.0


def test_an_oncoming_agv_is_avoided_by_both_controllers() -> None:
    radius = 0.4
    grid = open_room()
    a = AgentController(serial="a", grid=grid, start_pose=(3.0, 8.0, 0.0), radius_m=radius)
    b = AgentController(serial="b", grid=grid, start_pose=(27.0, 8.2, math.pi), radius_m=radius,
                        known_map=a.known)
    a.on_order(order("oa", [Waypoint("s", 3.0, 8.0), Waypoint("g", 27.0, 8.0)], serial="a"), 0.0)
    b.on_order(order("ob", [Waypoint("s", 27.0, 8.2), Waypoint("g", 3.0, 8.2)], serial="b"), 0.0)
    pose = {"a": (3.0, 8.0, 0.0), "b": (27.0, 8.2, math.pi)}
    vel = {"a": (0.0, 0.0), "b": (0.0, 0.0)}
    closest = math.inf
    for k in range(1, 1200):
        t = round(k * 0.1, 9)
        peers = Peers.of([Peer(n, *pose[n], *vel[n], radius) for n in ("a", "b")])
        for name, ctl in (("a", a), ("b", b)):
            vel[name] = ctl.step(t, Observation(pose[name], vel[name]), peers)
        for name in ("a", "b"):
            pose[name] = arc_pose(*pose[name], *vel[name], 0.1)
        closest = min(closest, math.dist(pose["a"][:2], pose["b"][:2]) - 2 * radius)
        if not (a.order_context.executing or b.order_context.executing):
            break
    assert closest > 0.0
    assert a.order_context.last_node_id == "g" and b.order_context.last_node_id == "g"


def test_a_head_on_meeting_in_a_one_lane_aisle_is_reported_without_contact() -> None:
    radius = 0.4
    # a 1.5 m aisle (y 7.25 .. 8.75) between two blocks: no room to pass
    grid = room_with_walls([(0.0, 0.0, 30.0, 7.25), (0.0, 8.75, 30.0, 16.0)])
    a = AgentController(serial="a", grid=grid, start_pose=(3.0, 8.0, 0.0), radius_m=radius)
    b = AgentController(serial="b", grid=grid, start_pose=(27.0, 8.0, math.pi),
                        radius_m=radius, known_map=a.known)
    a.on_order(order("oa", [Waypoint("s", 3.0, 8.0), Waypoint("g", 27.0, 8.0)], serial="a"), 0.0)
    b.on_order(order("ob", [Waypoint("s", 27.0, 8.0), Waypoint("g", 3.0, 8.0)], serial="b"), 0.0)
    pose = {"a": (3.0, 8.0, 0.0), "b": (27.0, 8.0, math.pi)}
    vel = {"a": (0.0, 0.0), "b": (0.0, 0.0)}
    closest = math.inf
    seen: set[str] = set()
    for k in range(1, 1500):
        t = round(k * 0.1, 9)
        peers = Peers.of([Peer(n, *pose[n], *vel[n], radius) for n in ("a", "b")])
        for name, ctl in (("a", a), ("b", b)):
            vel[name] = ctl.step(t, Observation(pose[name], vel[name]), peers)
            seen |= {f"{name}:{e.error_type}" for e in ctl.errors}
        for name in ("a", "b"):
            pose[name] = arc_pose(*pose[name], *vel[name], 0.1)
        closest = min(closest, math.dist(pose["a"][:2], pose["b"][:2]) - 2 * radius)
    assert closest > 0.0
    nav = AgentErrorType.NAVIGATION.value
    assert {f"a:{nav}", f"b:{nav}"} <= seen  # both tell master control they are stuck
    assert a.stuck_events >= 1 and b.stuck_events >= 1
    assert a.order_context.nodes and b.order_context.nodes  # and neither drops its order


def test_a_sensed_person_is_agile_and_nothing_else_is() -> None:
    assert PERSON_KIND == SensedKind.PERSON
    sensed = _sensed([(5.0, 5.0), (7.0, 5.0), (9.0, 5.0)],
                     [PERSON_KIND, int(SensedKind.PALLET), AGV_KIND], radius=0.3)
    peers = Peers.of([Peer("b", 12.0, 5.0, 0.0, 1.0, 0.0, 0.5)])
    obs = ObstacleMerger(MergeConfig(person_speed_mps=1.4)).merge(sensed, peers,
                                                                  me=(4.0, 5.0))
    assert obs.agility is not None
    np.testing.assert_array_equal(obs.agility, [1.4, 0.0, 0.0, 0.0])
    # the sensed AGV and the reported one are the fleet's; person and pallet are not
    assert obs.fleet is not None
    np.testing.assert_array_equal(obs.fleet, [False, False, True, True])
    # without kinds nothing sensed is known to be an AGV of the fleet
    plain = ObstacleMerger().merge(_sensed([(5.0, 5.0)], None), peers, me=(4.0, 5.0))
    assert plain.fleet is not None
    np.testing.assert_array_equal(plain.fleet, [False, True])


def test_a_fresh_plan_after_a_hold_remembers_the_pallet_the_last_plan_went_round() -> None:
    # an island splits the room into a south and a north corridor; a pallet fills the
    # south one, which is the short way, and the sensor sees it only from 6 m
    radius = 0.4
    grid = room_with_walls([(8.0, 4.0, 22.0, 12.0)])
    pallet = [(15.0, y) for y in np.arange(0.5, 4.0, 0.25)]

    def sensed(t: float, pose: tuple[float, float, float]) -> Sensed | None:
        seen = [p for p in pallet if math.hypot(p[0] - pose[0], p[1] - pose[1]) <= 6.0]
        return _sensed(seen, None, radius=0.2) if seen else None

    ctl = AgentController(serial="agv01", grid=grid, start_pose=(3.0, 2.0, 0.0),
                          radius_m=radius)
    ctl.on_order(order("o1", [Waypoint("a", 3.0, 2.0), Waypoint("b", 27.0, 2.0)]), 0.0)
    # round the north corridor, out of the pallet's sight, the traffic layer holds it
    tr = drive(ctl, Trace(pose=(3.0, 2.0, 0.0)), seconds=60.0, sensed=sensed,
               until=lambda c: c.pose[1] > 6.5)
    assert ctl.pose[1] > 6.5 and len(ctl.obstacle_memory) >= 1
    ctl.hold("yielding to agv02")
    tr = drive(ctl, tr, seconds=2.0, sensed=sensed)
    ctl.release()
    back = len(tr.poses)
    tr = drive(ctl, tr, seconds=120.0, sensed=sensed,
               until=lambda c: not c.order_context.executing)
    assert ctl.order_context.last_node_id == "b"
    # the fresh plan went on round the north: it did not drive back south to the pallet
    after = tr.xy()[back:]
    assert not ((after[:, 1] < 4.0) & (after[:, 0] < 22.0)).any()
    gaps = [math.hypot(x - px, y - py) for x, y in tr.xy() for px, py in pallet]
    assert min(gaps) > radius
