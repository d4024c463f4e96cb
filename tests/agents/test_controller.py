"""The controller's other duties: hold and release, pause, state requests, state events, the
view and the visualization message, construction from a site's AgvConfig, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agents.controller import AgentController, ControllerConfig
from agents.errors import AgentInputError
from agents.known_map import KnownMap
from agents.observation import Observation
from fleet.energy import EnergyModel
from fleet.protocol import (
    ActionStatus,
    HeaderCounter,
    Subtopic,
    Waypoint,
    site_timestamp,
)
from fleet.site import AgvConfig
from tests.agents.loop import Trace, drive, instant, open_room, order
from tests.fleet.protocol.schemas import schema_errors

START = (2.0, 8.0, 0.0)


def _controller(**kw: object) -> AgentController:
    return AgentController(serial="agv01", grid=open_room(), start_pose=START,  # type: ignore[arg-type]
                           radius_m=0.4, **kw)  # type: ignore[arg-type]




def _long_order(ctl: AgentController, t: float = 0.0) -> None:
    ctl.on_order(order("o1", [Waypoint("a", *START[:2]), Waypoint("b", 26.0, 8.0)]), t)


def test_hold_stops_where_the_agv_is_reports_it_and_release_goes_on() -> None:
    ctl = _controller()
    _long_order(ctl)
    tr = drive(ctl, Trace(pose=START), seconds=6.0)
    assert abs(tr.velocity[0]) > 0.5
    ctl.hold("yield to agv07 at the door")
    assert ctl.state_event_pending
    drive(ctl, tr, seconds=6.0)
    assert tr.velocity == (0.0, 0.0)
    stopped_at = tr.pose
    drive(ctl, tr, seconds=10.0)
    assert tr.pose == stopped_at
    state = ctl.state()
    assert [(i.info_type, i.info_description) for i in state.information or ()] == [
        ("holding", "yield to agv07 at the door")]
    assert ctl.view().status == "yielding" and not state.driving
    assert [n.node_id for n in state.node_states] == ["b"]
    ctl.release()
    drive(ctl, tr, seconds=60.0, until=lambda c: not c.order_context.executing)
    assert ctl.order_context.last_node_id == "b"
    assert ctl.state().information is None
    assert ctl.stuck_events == 0  # a long hold is not mistaken for being stuck


def test_pause_stops_driving_and_stop_pause_resumes() -> None:
    ctl = _controller()
    _long_order(ctl)
    tr = drive(ctl, Trace(pose=START), seconds=5.0)
    assert instant(ctl, "startPause", "p1", tr.now) is ActionStatus.FINISHED
    assert ctl.state().paused is True
    drive(ctl, tr, seconds=8.0)
    assert tr.velocity == (0.0, 0.0)
    assert instant(ctl, "stopPause", "p2", tr.now) is ActionStatus.FINISHED
    assert ctl.state().paused is False
    drive(ctl, tr, seconds=60.0, until=lambda c: not c.order_context.executing)
    assert ctl.order_context.last_node_id == "b"


def test_state_requests_and_events() -> None:
    ctl = _controller()
    assert ctl.state_event_pending  # a new AGV announces itself
    ctl.state(0.0)
    assert not ctl.state_event_pending
    drive(ctl, Trace(pose=START), seconds=1.0)
    assert not ctl.state_event_pending  # standing idle is no event
    assert instant(ctl, "stateRequest", "s1", 1.0) is ActionStatus.FINISHED
    assert ctl.state_event_pending
    assert instant(ctl, "factsheetRequest", "f1", 1.0) is ActionStatus.FINISHED
    assert ctl.factsheet_requested
    ctl.state(1.0)
    _long_order(ctl, 1.0)
    assert ctl.state_event_pending  # order accepted
    ctl.state(1.0)
    tr = drive(ctl, Trace(pose=START, now=1.0), seconds=0.5)
    assert tr.states and tr.states[0].driving  # driving began


def test_headers_count_per_topic_and_messages_validate() -> None:
    ctl = _controller()
    _long_order(ctl)
    tr = drive(ctl, Trace(pose=START), seconds=4.0)
    s1, s2 = ctl.state(tr.now), ctl.state(tr.now)
    viz = ctl.visualization(tr.now)
    assert (s1.header_id + 1, viz.header_id) == (s2.header_id, 0)
    assert schema_errors("visualization", json.loads(viz.to_json())) == []
    assert schema_errors("state", json.loads(s2.to_json())) == []
    assert viz.agv_position is not None and viz.velocity is not None
    # the pose and velocity of the last observation (the loop has integrated one more period)
    assert (viz.agv_position.x, viz.agv_position.y) == pytest.approx(tr.poses[-2][:2])
    assert viz.velocity.vx == pytest.approx(tr.commands[-2][0]) and viz.velocity.vy == 0.0


def test_the_view_shows_path_trajectory_and_job() -> None:
    ctl = _controller()
    _long_order(ctl)
    tr = drive(ctl, Trace(pose=START), seconds=3.0)
    view = ctl.view()
    assert (view.id, view.job_id, view.status, view.loaded) == ("agv01", "o1", "parking", False)
    seen = tr.poses[-2]  # the pose of the last observation
    assert view.path is not None and view.path[0].tolist() == pytest.approx(list(seen[:2]))
    assert view.path[-1].tolist() == pytest.approx([26.0, 8.0])
    assert ctl.remaining_m() == pytest.approx(26.0 - seen[0], abs=0.3)
    assert view.trajectory is not None and view.trajectory.shape[1] == 2
    assert view.battery == pytest.approx(100.0)


def test_built_from_a_site_agv_config() -> None:
    agv = AgvConfig(id="agv05", start=(3.0, 3.0, 0.0), radius_m=0.45, max_speed_mps=1.2,
                    max_reverse_mps=0.0, max_yaw_rate_radps=0.6, max_accel_mps2=0.3,
                    max_yaw_accel_radps2=1.5, payload_kg=800.0, sensor_range_m=5.0,
                    battery_wh=1600.0, battery_soc=0.5)
    ctl = AgentController(grid=open_room(), agv=agv)
    assert (ctl.serial, ctl.pose, ctl.radius_m) == ("agv05", (3.0, 3.0, 0.0), 0.45)
    assert ctl.fusion.dwa.max_speed == 1.2 and ctl.fusion.dwa.max_accel == 0.3
    assert ctl.battery_percent() == pytest.approx(50.0)
    ctl.on_order(order("o1", [Waypoint("a", 3.0, 3.0), Waypoint("b", 20.0, 3.0)],
                       serial="agv05"), 0.0)
    tr = drive(ctl, Trace(pose=(3.0, 3.0, 0.0)), seconds=40.0)
    assert max(abs(v) for v, _ in tr.commands) <= 1.2 + 1e-9
    with pytest.raises(AgentInputError, match="energy model"):
        AgentController(grid=open_room(), agv=agv, energy=EnergyModel(capacity_wh=4800.0))


def test_an_edge_max_speed_caps_the_drive() -> None:
    ctl = _controller()
    points = [Waypoint("a", *START[:2]), Waypoint("b", 26.0, 8.0)]
    header = HeaderCounter().header("agvfleet", "agv01", Subtopic.ORDER, site_timestamp(0.0))
    from fleet.protocol import build_order
    ctl.on_order(build_order(header, order_id="o1", waypoints=points, map_id="room",
                             max_speed=0.8), 0.0)
    tr = drive(ctl, Trace(pose=START), seconds=30.0)
    assert 0.7 < max(abs(v) for v, _ in tr.commands) <= 0.8 + 1e-9


def test_a_shared_known_map_must_fit() -> None:
    grid = open_room()
    known = KnownMap.build(grid, radius_m=0.4)
    ctl = AgentController(serial="a", grid=grid, start_pose=START, radius_m=0.4,
                          known_map=known)
    assert ctl.known is known
    with pytest.raises(AgentInputError, match=r"inflated by 0\.4 m"):
        AgentController(serial="b", grid=grid, start_pose=START, radius_m=0.5, known_map=known)
    with pytest.raises(AgentInputError, match="another grid"):
        AgentController(serial="c", grid=open_room(20.0, 10.0), start_pose=START, radius_m=0.4,
                        known_map=known)


@pytest.mark.parametrize(("kwargs", "word"), [
    ({"pick_time_s": -1.0}, "pick_time_s"),
    ({"drop_time_s": math.inf}, "drop_time_s"),
    ({"station_dwell_s": {"P": -2.0}}, "station_dwell_s"),
    ({"battery_wh": -5.0}, "battery_wh"),
    ({"start_pose": (math.nan, 0.0, 0.0)}, "start_pose"),
    ({"radius_m": 0.0}, "radius_m"),
    ({"config": "x"}, None),
])
def test_bad_construction_is_a_named_error(kwargs: dict[str, object], word: str | None) -> None:
    args: dict[str, object] = {"serial": "agv01", "grid": open_room(), "start_pose": START,
                               "radius_m": 0.4}
    args.update(kwargs)
    if word is None:
        with pytest.raises(AgentInputError, match="load_capacity"):
            ControllerConfig(load_capacity=0)
        with pytest.raises(AgentInputError, match="node_tolerance_m"):
            ControllerConfig(node_tolerance_m=-0.1)
        return
    with pytest.raises(AgentInputError, match=word):
        AgentController(**args)  # type: ignore[arg-type]


def test_bad_step_input_is_a_named_error() -> None:
    ctl = _controller()
    with pytest.raises(AgentInputError, match="finite"):
        ctl.step(0.1, Observation((math.nan, 8.0, 0.0)))
    with pytest.raises(AgentInputError, match="battery_wh"):
        ctl.step(0.1, Observation(START), battery_wh=-1.0)
    ctl.step(0.2, Observation(START))
    with pytest.raises(AgentInputError, match="backwards"):
        ctl.step(0.1, Observation(START))
    with pytest.raises(AgentInputError, match="reason"):
        ctl.hold("")
    with pytest.raises(AgentInputError, match="cancelOrder"):
        ctl.add_instant_handler("cancelOrder", lambda a, t: (ActionStatus.FINISHED, None))


def test_a_custom_instant_handler_is_called() -> None:
    ctl = _controller()
    calls: list[str] = []

    def go_to_refuge(action: object, t: float) -> tuple[ActionStatus, str | None]:
        calls.append(f"{t:.1f}")
        ctl.hold("going to refuge")
        return ActionStatus.RUNNING, None

    ctl.add_instant_handler("goToRefuge", go_to_refuge)  # type: ignore[arg-type]
    assert instant(ctl, "goToRefuge", "r1", 2.0) is ActionStatus.RUNNING
    assert calls == ["2.0"] and ctl.held == "going to refuge"
    assert ctl.order_context.action_status("r1") is ActionStatus.RUNNING
    assert np.isfinite(ctl.battery_percent())


def test_a_hold_in_a_bend_brakes_along_the_arc_the_agv_drives() -> None:
    ctl = _controller()
    _long_order(ctl)
    ctl.step(0.1, Observation(START))
    ctl.hold("an order cancelled in the turn")
    v, w = 1.0, -0.5                                # driving a right-hand bend
    dwa = ctl.fusion.dwa
    cmd = ctl.step(0.2, Observation(START, (v, w)))
    assert cmd[0] == pytest.approx(v - dwa.max_accel * dwa.control_period)
    assert cmd[1] / cmd[0] == pytest.approx(w / v)  # the same curvature, slower
    # turning on the spot has no arc: the turn is stopped
    assert ctl.step(0.3, Observation(START, (0.0, 0.4)))[1] < 0.4


def test_a_refuge_behind_a_fast_agv_is_driven_to_after_braking_not_by_arcing() -> None:
    ctl = _controller()
    _long_order(ctl)
    ctl.step(0.1, Observation(START))
    x, y, _ = START
    ctl.detour(x + 0.2, y - 1.0, "yielding to agv02")    # behind on the right, 1 m away
    dwa = ctl.fusion.dwa
    v = 1.0
    cmd = ctl.step(0.2, Observation(START, (v, 0.0)))
    assert cmd == pytest.approx((v - dwa.max_accel * dwa.control_period, 0.0))  # brakes straight
    # at a creep it turns towards the refuge (on the spot, the short way: to the right)
    creep = ctl.fusion.creep_speed_mps
    cmd = ctl.step(0.3, Observation(START, (0.5 * creep, 0.0)))
    assert cmd[1] < 0.0 and ctl.status() == "yielding"
