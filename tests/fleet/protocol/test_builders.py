"""Builders give schema-valid messages from a few values; the factsheet of the simulated AGV."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fleet.kinds import StationKind
from fleet.protocol import (
    IDLE,
    SUPPORTED_ACTIONS,
    ActionStatus,
    AgvCapabilities,
    ConnectionState,
    HeaderCounter,
    Outcome,
    State,
    Subtopic,
    Waypoint,
    agv_position,
    battery_state,
    build_connection,
    build_instant_actions,
    build_order,
    build_state,
    build_visualization,
    cancel_order_action,
    decide_order,
    order_structure_problems,
    printing_factory_factsheet,
    restamp_state,
    set_action_status,
    site_timestamp,
    transport_order,
    traverse_node,
    wrap_angle,
)
from fleet.protocol import vda5050 as v
from tests.fleet.protocol.schemas import schema_errors

COUNTER = HeaderCounter()


def _valid(name: str, message: v.Message) -> dict[str, object]:
    data: dict[str, object] = json.loads(message.to_json())
    assert schema_errors(name, data) == []
    return data


def test_an_idle_state_from_a_header_alone_validates() -> None:
    data = _valid("state", build_state(COUNTER.header("acme", "agv-1", "state", site_timestamp(1))))
    assert data["orderId"] == "" and data["lastNodeId"] == "" and data["nodeStates"] == []
    assert data["operatingMode"] == "AUTOMATIC"
    assert data["safetyState"] == {"eStop": "NONE", "fieldViolation": False}
    assert data["batteryState"] == {"batteryCharge": 100.0, "charging": False}
    assert "loads" not in data  # None: cannot tell; [] would mean empty


def _job_order(order_id: str = "job-1") -> v.Order:
    return transport_order(
        COUNTER.header("acme", "agv-1", Subtopic.ORDER, site_timestamp(5.0)),
        order_id=order_id,
        start=Waypoint("agv-1-start", 1.0, 2.0),
        pickup=Waypoint("roll-store", 20.0, 2.0, theta=math.pi / 2),
        pickup_kind=StationKind.PAPER_ROLL_STORE,
        dropoff=Waypoint("press-1-feed", 40.0, 10.0),
        dropoff_kind=StationKind.PRESS_FEED,
        map_id="plant",
        load_type="paper_roll",
        load_id="reel-77",
    )


def test_a_transport_order_is_valid_and_accepted_by_an_agv_at_its_start() -> None:
    order = _job_order()
    _valid("order", order)
    assert order_structure_problems(order) == []
    assert [n.node_id for n in order.nodes] == ["agv-1-start", "roll-store", "press-1-feed"]
    pick = order.nodes[1].actions[0]
    drop = order.nodes[2].actions[0]
    assert (pick.action_type, pick.action_id, drop.action_type) == ("pick", "job-1:pick", "drop")
    assert pick.parameter("stationType") == "paper_roll_store"
    assert pick.parameter("loadId") == "reel-77" and pick.parameter("missing") is None
    able = AgvCapabilities(action_types=SUPPORTED_ACTIONS, map_ids=frozenset({"plant"}))
    decision = decide_order(IDLE, order, position=agv_position(1.2, 2.0, 0.0, "plant"),
                            capabilities=able)
    assert decision.outcome is Outcome.ACCEPTED


def test_a_state_of_an_order_in_progress_and_of_a_rejection_validates() -> None:
    ctx = decide_order(IDLE, _job_order(), position=agv_position(1.0, 2.0, 0.0, "plant")).context
    ctx = set_action_status(traverse_node(traverse_node(ctx)), "job-1:pick", ActionStatus.RUNNING)
    rejected = decide_order(ctx, _job_order("job-2"), position=agv_position(20, 2, 0, "plant"))
    assert rejected.outcome is Outcome.REJECTED
    own_error = v.Error(error_type="batteryLow", error_level=v.ErrorLevel.WARNING)
    state = build_state(
        COUNTER.header("acme", "agv-1", Subtopic.STATE, site_timestamp(9.0)),
        order=rejected.context,
        position=agv_position(20.0, 2.0, 7.0, "plant"),
        velocity=v.Velocity(vx=0.0, vy=0.0, omega=0.0),
        battery=battery_state(55.5, reach_m=1234.7),
        loads=[],
        errors=[own_error],
        driving=False,
    )
    data = _valid("state", state)
    assert data["lastNodeId"] == "roll-store" and data["lastNodeSequenceId"] == 2
    assert [n["nodeId"] for n in data["nodeStates"]] == ["press-1-feed"]  # type: ignore[index]
    assert [e["errorType"] for e in data["errors"]] == ["orderError", "batteryLow"]  # type: ignore[index]
    assert data["batteryState"] == {"batteryCharge": 55.5, "charging": False, "reach": 1234}
    assert data["loads"] == []
    assert State.from_json(state.to_json()) == state


def test_a_restamped_state_is_the_state_built_with_its_new_parts() -> None:
    ctx = decide_order(IDLE, _job_order(), position=agv_position(1.0, 2.0, 0.0, "plant")).context
    parts = {"order": traverse_node(ctx), "loads": [], "driving": True, "paused": False}
    first = build_state(COUNTER.header("acme", "agv-1", Subtopic.STATE, site_timestamp(1.0)),
                        position=agv_position(1.0, 2.0, 0.0, "plant"),
                        velocity=v.Velocity(vx=0.0, vy=0.0, omega=0.0),
                        battery=battery_state(80.0), new_base_request=False, **parts)
    header = COUNTER.header("acme", "agv-1", Subtopic.STATE, site_timestamp(2.0))
    moved = {"position": agv_position(2.5, 2.0, 0.1, "plant"),
             "velocity": v.Velocity(vx=1.0, vy=0.0, omega=0.1),
             "battery": battery_state(79.5, charging=False), "new_base_request": True}
    again = restamp_state(first, header, **moved)
    assert again == build_state(header, **parts, **moved)
    assert again.to_json() == build_state(header, **parts, **moved).to_json()
    assert _valid("state", again)["headerId"] == header["header_id"] == first.header_id + 1
    assert first.agv_position is not None and first.agv_position.x == 1.0  # left as it was


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_angles_are_wrapped_into_the_allowed_range(theta: float) -> None:
    wrapped = wrap_angle(theta)
    assert -math.pi <= wrapped <= math.pi
    assert math.isclose(math.cos(wrapped), math.cos(theta), abs_tol=1e-6)
    assert math.isclose(math.sin(wrapped), math.sin(theta), abs_tol=1e-6)
    agv_position(0.0, 0.0, theta, "plant")  # never out of range


@pytest.mark.parametrize(
    ("given_charge", "sent"), [(-0.001, 0.0), (100.0000001, 100.0), (42.0, 42.0)]
)
def test_battery_charge_is_clamped_into_percent(given_charge: float, sent: float) -> None:
    assert battery_state(given_charge).battery_charge == sent


def test_build_order_releases_a_prefix_and_counts_sequence_ids_from_the_decision_point() -> None:
    points = [Waypoint(n, float(i), 0.0) for i, n in enumerate("BCDE")]
    order = build_order(COUNTER.header("acme", "agv-1", "order", site_timestamp(0)),
                        order_id="o", waypoints=points, map_id="m", order_update_id=3,
                        first_sequence_id=6, released=2, max_speed=1.5)
    assert [(n.sequence_id, n.released) for n in order.nodes] == [
        (6, True), (8, True), (10, False), (12, False)]
    assert [(e.sequence_id, e.released, e.max_speed) for e in order.edges] == [
        (7, True, 1.5), (9, False, 1.5), (11, False, 1.5)]
    assert order_structure_problems(order) == []
    with pytest.raises(ValueError, match="released must be between 1 and 4"):
        build_order(COUNTER.header("acme", "agv-1", "order", site_timestamp(0)),
                    order_id="o", waypoints=points, map_id="m", released=0)
    with pytest.raises(ValueError, match="at least one waypoint"):
        build_order(COUNTER.header("acme", "agv-1", "order", site_timestamp(0)),
                    order_id="o", waypoints=[], map_id="m")


def test_connection_visualization_and_instant_actions_validate() -> None:
    header = COUNTER.header
    for state in ConnectionState:
        _valid("connection", build_connection(header("acme", "agv-1", "connection",
                                                      site_timestamp(0)), state))
    _valid("visualization", build_visualization(
        header("acme", "agv-1", "visualization", site_timestamp(0)),
        position=agv_position(1, 2, 3, "plant"), velocity=v.Velocity(vx=1.0)))
    message = build_instant_actions(header("acme", "agv-1", "instantActions", site_timestamp(0)),
                                    [cancel_order_action("cancel-1")])
    data = _valid("instantActions", message)
    assert data["actions"] == [{"actionType": "cancelOrder", "actionId": "cancel-1",
                                "blockingType": "HARD"}]


def test_the_printing_factory_factsheet_validates_and_says_what_the_agv_is() -> None:
    sheet = printing_factory_factsheet(COUNTER.header("acme", "agv-1", Subtopic.FACTSHEET,
                                                      site_timestamp(0)))
    data = _valid("factsheet", sheet)
    physical = sheet.physical_parameters
    assert (physical.speed_max, physical.angular_speed_max) == (2.0, 0.7)
    assert (physical.acceleration_max, physical.deceleration_max) == (0.4, 0.4)
    spec = sheet.type_specification
    assert (spec.agv_kinematic, spec.agv_class) == (v.AgvKinematic.DIFF, v.AgvClass.CARRIER)
    assert spec.navigation_types == (v.NavigationType.AUTONOMOUS,)
    assert {a.action_type for a in sheet.protocol_features.agv_actions} == SUPPORTED_ACTIONS
    assert all(a.blocking_types is None for a in sheet.protocol_features.agv_actions)
    sets = sheet.load_specification.load_sets or ()
    assert {s.load_type for s in sets} >= {"paper_roll", "pallet"}
    assert all((s.max_weight or 0) <= spec.max_load_mass for s in sets)
    assert "envelopes2d" in data["agvGeometry"]  # type: ignore[operator]
    assert v.Factsheet.from_json(sheet.to_json()) == sheet
    slow = printing_factory_factsheet(
        COUNTER.header("acme", "agv-2", Subtopic.FACTSHEET, site_timestamp(0)),
        speed_max=1.2, max_load_mass=500.0)
    assert slow.physical_parameters.speed_max == 1.2
    assert all((s.max_weight or 0) <= 500.0 for s in slow.load_specification.load_sets or ())
