"""An agent's messages in its VDA 5050 version: 2.0 and 2.1 written and read as each
official schema says, and refused in the other's field names."""

from __future__ import annotations

import json

import pytest

from agents.controller import AgentController
from agents.wire_versions import read_instant_actions, read_order, render, version_of
from fleet.protocol import (
    HeaderCounter,
    ProtocolError,
    Subtopic,
    Waypoint,
    build_order,
    site_timestamp,
)
from tests.agents.loop import open_room
from tests.fleet.dispatch.vendor.schemas import schema_errors

VERSIONS = ("2.0.0", "2.1.0")


def _agent_with_an_order() -> AgentController:
    """A controller holding an order whose nodes have no theta and a deviation, and an
    error in its state (a rejected second order)."""
    ctl = AgentController(serial="agv01", grid=open_room(), start_pose=(2.0, 2.0, 0.0),
                          radius_m=0.4)
    header = HeaderCounter().header("agvfleet", "agv01", Subtopic.ORDER, site_timestamp(0.0))
    order = build_order(header, order_id="o1", map_id="room", waypoints=[
        Waypoint("n0", 2.0, 2.0, allowed_deviation_xy=0.5),
        Waypoint("n1", 8.0, 2.0, allowed_deviation_xy=0.5),
        Waypoint("n2", 12.0, 6.0, allowed_deviation_xy=0.5)], released=2)
    assert ctl.on_order(order, 0.0).accepted
    off_map = build_order(header, order_id="o2", map_id="room", waypoints=[
        Waypoint("m0", 2.0, 2.0), Waypoint("m1", 500.0, 2.0)])
    assert not ctl.on_order(off_map, 0.1).accepted
    return ctl


@pytest.mark.parametrize("version", VERSIONS)
def test_states_validate_against_the_schema_of_their_version(version: str) -> None:
    state = _agent_with_an_order().state(0.2)
    assert state.errors and state.node_states
    data = json.loads(render(state, version=version))
    assert data["version"] == version
    assert schema_errors(version, "state", data) == []


def test_a_2_1_state_relabelled_2_0_fails_the_2_0_schema() -> None:
    # what render changes is what 2.0 needs: the check above can fail
    data = json.loads(_agent_with_an_order().state(0.2).to_json())
    data["version"] = "2.0.0"
    assert schema_errors("2.0.0", "state", data) != []


def _order_json(deviation_key: str) -> bytes:
    return json.dumps({
        "headerId": 3, "timestamp": "2026-01-01T00:00:00.000Z", "version": "2.0.0",
        "manufacturer": "acme", "serialNumber": "agv01", "orderId": "o1",
        "orderUpdateId": 0, "edges": [],
        "nodes": [{"nodeId": "n0", "sequenceId": 0, "released": True, "actions": [],
                   "nodePosition": {"x": 1.0, "y": 2.0, "mapId": "m", deviation_key: 0.3}}],
    }).encode()


def test_a_2_0_order_is_read_with_its_2_0_names_and_a_2_1_one_is_not() -> None:
    payload = _order_json("allowedDeviationXy")
    assert schema_errors("2.0.0", "order", json.loads(payload)) == []
    order = read_order(payload, version="2.0.0")
    position = order.nodes[0].node_position
    assert position is not None and position.allowed_deviation_xy == 0.3
    with pytest.raises(ProtocolError, match="allowedDeviationXy"):
        read_order(payload, version="2.1.0")


def test_instant_actions_of_2_0_carry_action_name() -> None:
    body = {"headerId": 0, "timestamp": "2026-01-01T00:00:00.000Z", "version": "2.0.0",
            "manufacturer": "acme", "serialNumber": "agv01",
            "actions": [{"actionName": "cancelOrder", "actionId": "c1", "blockingType": "HARD"}]}
    assert schema_errors("2.0.0", "instantActions", body) == []
    actions = read_instant_actions(json.dumps(body).encode(), version="2.0.0")
    assert actions.actions[0].action_type == "cancelOrder"
    with pytest.raises(ProtocolError):
        read_instant_actions(json.dumps(body).encode(), version="2.1.0")


@pytest.mark.parametrize("payload", [b"", b"{", b"[]", b'{"headerId": -1}', b"x" * (2 << 20)])
@pytest.mark.parametrize("version", VERSIONS)
def test_malformed_payloads_are_protocol_errors(payload: bytes, version: str) -> None:
    with pytest.raises(ProtocolError):
        read_order(payload, version=version)
    with pytest.raises(ProtocolError):
        read_instant_actions(payload, version=version)


def test_versions_by_name() -> None:
    assert version_of("2.0") == "2.0.0" and version_of("2.1") == "2.1.0"
    assert version_of("2.0.0") == "2.0.0"
    with pytest.raises(ValueError, match=r"2\.0 or 2\.1"):
        version_of("1.1")
