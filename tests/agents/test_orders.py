"""Orders end to end: accepted and driven, pick and drop dwell, nodes in order, the VDA 5050
order rules (deprecated, equal, busy, stitching updates), cancellation, goals the map forbids."""

from __future__ import annotations

import json
import math

import pytest

from agents.controller import AgentController
from agents.errors import AgentErrorType
from fleet.protocol import (
    ActionStatus,
    ErrorType,
    HeaderCounter,
    InstantActions,
    Outcome,
    State,
    Subtopic,
    Waypoint,
    drop_action,
    instant_action,
    pick_action,
    site_timestamp,
    transport_order,
)
from tests.agents.loop import DT, Trace, cancel, drive, open_room, order, room_with_walls
from tests.fleet.protocol.schemas import schema_errors

START = (2.0, 2.0, 0.0)
PICK = pick_action("j1:pick", station_name="P", station_type="press_feed", load_type="pallet",
                   load_id="L7")
DROP = drop_action("j1:drop", station_name="D", station_type="cutter", load_type="pallet",
                   load_id="L7")


def _controller(**kw: object) -> AgentController:
    grid = kw.pop("grid", None) or open_room()
    return AgentController(serial="agv01", grid=grid, start_pose=START,  # type: ignore[arg-type]
                           radius_m=0.4, **kw)  # type: ignore[arg-type]


def _job(order_id: str = "j1", pickup: tuple[float, float] = (20.0, 10.0),
         dropoff: tuple[float, float] = (6.0, 12.0)) -> object:
    header = HeaderCounter().header("agvfleet", "agv01", Subtopic.ORDER, site_timestamp(0.0))
    return transport_order(
        header, order_id=order_id, start=Waypoint("here", *START[:2]),
        pickup=Waypoint("P", *pickup), pickup_kind="press_feed",
        dropoff=Waypoint("D", *dropoff), dropoff_kind="cutter", map_id="room",
        load_type="pallet", load_id="L7")


def _status(state: State, action_id: str) -> ActionStatus | None:
    return next((a.action_status for a in state.action_states if a.action_id == action_id), None)


def _valid(state: State) -> None:
    assert schema_errors("state", json.loads(state.to_json())) == []




def test_a_transport_order_is_driven_with_pick_and_drop_dwelling_their_times() -> None:
    ctl = _controller(pick_time_s=4.0, drop_time_s=6.0)
    decision = ctl.on_order(_job(), 0.0)  # type: ignore[arg-type]
    assert decision.outcome is Outcome.ACCEPTED
    first = ctl.state(0.0)
    assert first.last_node_id == "here"  # the start node is where the AGV stands
    assert [n.node_id for n in first.node_states] == ["P", "D"]
    _valid(first)
    tr = drive(ctl, Trace(pose=START), seconds=200.0,
               until=lambda c: not c.order_context.executing)
    assert not ctl.order_context.executing
    # nodes in order, each once
    seen = [s.last_node_id for s in tr.states]
    assert [n for i, n in enumerate(seen) if i == 0 or seen[i - 1] != n] == ["here", "P", "D"]
    # the dwell: RUNNING for exactly the configured time, standing still
    for action_id, dwell in (("j1:pick", 4.0), ("j1:drop", 6.0)):
        t_on = min(s.timestamp for s in tr.states if _status(s, action_id) is ActionStatus.RUNNING)
        t_off = min(s.timestamp for s in tr.states
                    if _status(s, action_id) is ActionStatus.FINISHED)
        assert (t_off - t_on).total_seconds() == pytest.approx(dwell, abs=1e-3)
    picking = [k for k, s in enumerate(tr.status) if s == "picking"]
    xy = tr.xy()[picking]
    assert math.dist(xy[0], xy[-1]) < 1e-6
    assert math.dist(xy[0], (20.0, 10.0)) <= 0.25
    # the load is on board exactly between the end of the pick and the end of the drop
    for s in tr.states:
        between = (_status(s, "j1:pick") is ActionStatus.FINISHED
                   and _status(s, "j1:drop") is not ActionStatus.FINISHED)
        assert [ld.load_id for ld in s.loads or ()] == (["L7"] if between else [])
    final = tr.states[-1]
    assert final.loads == ()
    assert final.node_states == () and final.edge_states == ()
    assert {a.action_id: a.action_status for a in final.action_states} == {
        "j1:pick": ActionStatus.FINISHED, "j1:drop": ActionStatus.FINISHED}
    assert final.errors == ()
    assert final.agv_position is not None and final.agv_position.position_initialized
    assert math.dist((final.agv_position.x, final.agv_position.y), (6.0, 12.0)) <= 0.25
    _valid(final)


def test_statuses_follow_the_job() -> None:
    ctl = _controller(pick_time_s=2.0, drop_time_s=2.0)
    ctl.on_order(_job(), 0.0)  # type: ignore[arg-type]
    tr = drive(ctl, Trace(pose=START), seconds=200.0,
               until=lambda c: not c.order_context.executing)
    order_of = [s for i, s in enumerate(tr.status) if i == 0 or tr.status[i - 1] != s]
    assert order_of == ["to_pickup", "picking", "to_dropoff", "dropping", "idle"]
    assert ctl.view().status == "idle" and not ctl.view().loaded


def test_a_lower_order_update_id_is_rejected_with_a_warning_in_the_state() -> None:
    ctl = _controller()
    ctl.on_order(order("o1", [Waypoint("a", 2.0, 2.0), Waypoint("b", 10.0, 2.0)], update=3), 0.0)
    late = order("o1", [Waypoint("b", 10.0, 2.0), Waypoint("c", 12.0, 8.0)], update=2, first=2)
    decision = ctl.on_order(late, 0.1)
    assert decision.outcome is Outcome.REJECTED
    state = ctl.state(0.1)
    assert [e.error_type for e in state.errors] == [ErrorType.ORDER_UPDATE.value]
    assert state.order_update_id == 3
    assert [n.node_id for n in state.node_states] == ["b"]
    _valid(state)


def test_the_same_order_update_again_is_ignored() -> None:
    ctl = _controller()
    first = order("o1", [Waypoint("a", 2.0, 2.0), Waypoint("b", 10.0, 2.0)])
    ctl.on_order(first, 0.0)
    before = ctl.order_context
    again = ctl.on_order(order("o1", [Waypoint("a", 2.0, 2.0), Waypoint("x", 3.0, 9.0)]), 0.1)
    assert again.outcome is Outcome.IGNORED
    assert ctl.order_context is before
    assert ctl.state(0.1).errors == ()


def test_a_new_order_while_busy_is_rejected() -> None:
    ctl = _controller()
    ctl.on_order(_job(), 0.0)  # type: ignore[arg-type]
    drive(ctl, Trace(pose=START), seconds=2.0)
    other = ctl.on_order(_job("j2"), 2.0)  # type: ignore[arg-type]
    assert other.outcome is Outcome.REJECTED
    state = ctl.state(2.0)
    assert state.order_id == "j1"
    assert [e.error_type for e in state.errors] == [ErrorType.ORDER.value]


def test_the_horizon_is_not_entered_and_a_stitching_update_is_driven() -> None:
    ctl = _controller()
    points = [Waypoint("a", 2.0, 2.0), Waypoint("b", 12.0, 4.0), Waypoint("c", 22.0, 10.0)]
    ctl.on_order(order("o1", points, released=2), 0.0)
    tr = drive(ctl, Trace(pose=START), seconds=60.0)
    state = ctl.state(tr.now)
    assert state.last_node_id == "b"
    assert [(n.node_id, n.released) for n in state.node_states] == [("c", False)]
    assert not state.driving
    assert state.new_base_request is True
    assert max(x for x, _ in tr.xy()) < 12.0 + 0.5  # stopped at the decision point
    update = order("o1", points[1:], update=1, first=2)
    assert ctl.on_order(update, tr.now).outcome is Outcome.UPDATED
    drive(ctl, tr, seconds=60.0, until=lambda c: not c.order_context.executing)
    state = ctl.state(tr.now)
    assert (state.last_node_id, state.last_node_sequence_id, state.order_update_id) == ("c", 4, 1)
    assert state.node_states == () and state.errors == ()
    assert state.agv_position is not None
    assert math.dist((state.agv_position.x, state.agv_position.y), (22.0, 10.0)) <= 0.25


def test_an_update_that_does_not_stitch_is_rejected() -> None:
    ctl = _controller()
    ctl.on_order(order("o1", [Waypoint("a", 2.0, 2.0), Waypoint("b", 12.0, 4.0)]), 0.0)
    bad = order("o1", [Waypoint("z", 5.0, 5.0), Waypoint("c", 20.0, 4.0)], update=1, first=2)
    assert ctl.on_order(bad, 0.1).outcome is Outcome.REJECTED
    assert [e.error_type for e in ctl.state(0.1).errors] == [ErrorType.ORDER_UPDATE.value]


def test_intermediate_nodes_are_passed_without_stopping() -> None:
    ctl = _controller()
    points = [Waypoint("a", 2.0, 2.0), Waypoint("via", 12.0, 6.0), Waypoint("end", 24.0, 6.0)]
    ctl.on_order(order("o1", points), 0.0)
    tr = drive(ctl, Trace(pose=START), seconds=80.0,
               until=lambda c: not c.order_context.executing)
    at_via = next(k for k, s in enumerate(tr.states) if s.last_node_id == "via")
    assert tr.states[at_via].driving
    speeds = [abs(v) for v, _ in tr.commands]
    near_via = [abs(v) for (v, _), p in zip(tr.commands, tr.poses, strict=True)
                if math.dist(p[:2], (12.0, 6.0)) < 0.5]
    assert min(near_via) > 0.2 and max(speeds) > 1.0
    assert ctl.order_context.last_node_id == "end"


def test_cancel_while_driving_stops_and_fails_the_actions() -> None:
    ctl = _controller()
    ctl.on_order(_job(), 0.0)  # type: ignore[arg-type]
    tr = drive(ctl, Trace(pose=START), seconds=8.0)
    assert abs(tr.velocity[0]) > 0.5
    cancel(ctl, tr.now)
    right_after = ctl.state(tr.now)
    assert _status(right_after, "c1") is ActionStatus.RUNNING  # still stopping
    assert right_after.node_states == () and right_after.edge_states == ()
    assert _status(right_after, "j1:pick") is ActionStatus.FAILED
    assert _status(right_after, "j1:drop") is ActionStatus.FAILED
    drive(ctl, tr, seconds=10.0)
    assert tr.velocity == (0.0, 0.0)
    final = ctl.state(tr.now)
    assert _status(final, "c1") is ActionStatus.FINISHED
    assert (final.order_id, final.driving) == ("j1", False)
    _valid(final)
    # and the AGV takes a new order from where it stands
    here = Waypoint("here", tr.pose[0], tr.pose[1])
    again = ctl.on_order(order("j2", [here, Waypoint("b", 4.0, 12.0)]), tr.now)
    assert again.outcome is Outcome.ACCEPTED


def test_cancel_during_a_pick_lets_the_pick_finish_then_finishes() -> None:
    ctl = _controller(pick_time_s=5.0)
    ctl.on_order(_job(), 0.0)  # type: ignore[arg-type]
    tr = drive(ctl, Trace(pose=START), seconds=120.0, until=lambda c: c.status() == "picking")
    cancel(ctl, tr.now)
    state = ctl.state(tr.now)
    assert _status(state, "j1:pick") is ActionStatus.RUNNING  # a lift is not left half way
    assert _status(state, "j1:drop") is ActionStatus.FAILED
    assert _status(state, "c1") is ActionStatus.RUNNING
    drive(ctl, tr, seconds=6.0)
    final = ctl.state(tr.now)
    assert _status(final, "j1:pick") is ActionStatus.FINISHED
    assert _status(final, "c1") is ActionStatus.FINISHED
    assert [ld.load_id for ld in final.loads or ()] == ["L7"]


def test_cancel_without_an_order_fails_with_no_order_tocancel() -> None:
    ctl = _controller()
    cancel(ctl, 0.0)
    state = ctl.state(0.0)
    assert _status(state, "c1") is ActionStatus.FAILED
    assert [e.error_type for e in state.errors] == [ErrorType.NO_ORDER_TO_CANCEL.value]


@pytest.mark.parametrize(("goal", "why"), [
    ((10.0, 8.0), "in a wall"),          # inside the block
    ((40.0, 8.0), "off the map"),
    ((9.3, 8.0), "closer than the footprint"),   # 0.3 m from the block's face
    ((25.0, 13.5), "cannot be reached"),  # the closed room
])
def test_a_goal_the_map_forbids_is_rejected(goal: tuple[float, float], why: str) -> None:
    grid = room_with_walls([(9.5, 6.0, 12.0, 10.0),            # a machine
                            (22.0, 12.0, 22.5, 16.0), (22.0, 12.0, 30.0, 12.5)])  # a closed room
    ctl = _controller(grid=grid)
    decision = ctl.on_order(order("o1", [Waypoint("a", 2.0, 2.0), Waypoint("g", *goal)]), 0.0)
    assert decision.outcome is Outcome.REJECTED
    assert why in decision.reason
    state = ctl.state(0.0)
    assert [e.error_type for e in state.errors] == [ErrorType.ORDER.value]
    refs = {(r.reference_key, r.reference_value) for r in state.errors[0].error_references or ()}
    assert ("nodeId", "g") in refs and ("orderId", "o1") in refs
    assert state.order_id == "" and state.node_states == ()
    _valid(state)


def test_an_unsupported_node_action_is_rejected_and_an_unknown_instant_action_fails() -> None:
    ctl = _controller()
    odd = Waypoint("b", 10.0, 2.0, actions=(instant_action("liftFork", "x1"),))
    decision = ctl.on_order(order("o1", [Waypoint("a", 2.0, 2.0), odd]), 0.0)
    assert decision.outcome is Outcome.REJECTED
    assert "liftFork" in decision.reason
    header = HeaderCounter().header("agvfleet", "agv01", Subtopic.INSTANT_ACTIONS,
                                    site_timestamp(0.1))
    msg = InstantActions(**header, actions=(instant_action("honk", "h1"),))
    (outcome,) = ctl.on_instant_actions(msg, 0.1)
    assert outcome.status is ActionStatus.FAILED
    state = ctl.state(0.1)
    assert _status(state, "h1") is ActionStatus.FAILED
    assert AgentErrorType.INSTANT_ACTION.value in {e.error_type for e in state.errors}


def test_a_pick_with_the_deck_full_fails_with_an_error() -> None:
    ctl = _controller(pick_time_s=1.0)
    second = pick_action("p2", station_name="Q", station_type="press_feed", load_type="pallet")
    points = [Waypoint("a", 2.0, 2.0, actions=(PICK,)), Waypoint("b", 8.0, 2.0,
                                                                actions=(second,))]
    ctl.on_order(order("o1", points), 0.0)
    drive(ctl, Trace(pose=START), seconds=60.0, until=lambda c: not c.order_context.executing)
    state = ctl.state()
    assert _status(state, "j1:pick") is ActionStatus.FINISHED
    assert _status(state, "p2") is ActionStatus.FAILED
    assert AgentErrorType.LOAD_HANDLING.value in {e.error_type for e in state.errors}
    assert len(state.loads or ()) == 1


def test_dwell_times_come_from_the_station_where_known() -> None:
    ctl = _controller(pick_time_s=9.0, station_dwell_s={"P": 3.0})
    ctl.on_order(_job(), 0.0)  # type: ignore[arg-type]
    tr = drive(ctl, Trace(pose=START), seconds=120.0, until=lambda c: c.status() == "picking")
    start = tr.now
    drive(ctl, tr, seconds=20.0, until=lambda c: c.status() != "picking")
    assert tr.now - start == pytest.approx(3.0, abs=DT + 1e-6)


def test_every_state_reported_is_the_state_built_afresh() -> None:
    """A state is the last one restamped while the order, loads, errors and flags stay
    (AgentController.state): through a whole job, with a hold and a pause on the way,
    each state reported equals one built in full from the controller at that moment."""
    ctl = _controller(pick_time_s=2.0, drop_time_s=2.0)
    ctl.on_order(_job(), 0.0)  # type: ignore[arg-type]
    tr = Trace(pose=START)
    compared = restamped = 0
    for second in range(200):
        drive(ctl, tr, seconds=1.0)
        if second == 5:
            ctl.hold("yield to agv07")
        elif second == 9:
            ctl.release()
        state = ctl.state(tr.now)
        reused = ctl._last_state is not None and ctl._last_state[2] is not state
        ctl._last_state = None                # the next one is built in full
        fresh = ctl.state(tr.now)
        assert state.header_id + 1 == fresh.header_id
        assert state.model_copy(update={"header_id": fresh.header_id}) == fresh
        assert json.loads(state.to_json()) | {"headerId": fresh.header_id} == json.loads(
            fresh.to_json())
        compared += 1
        restamped += reused
        if not ctl.order_context.executing:
            break
    assert ctl.order_context.last_node_id == "D" and compared > 20
    assert 0 < restamped < compared           # both paths were taken
