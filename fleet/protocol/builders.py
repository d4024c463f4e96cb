"""Valid VDA 5050 messages from a few values: state, visualization, connection, instant
actions and orders, with the sensible defaults an AGV or a dispatcher needs.

The state schema requires many fields (orderId, lastNodeId, nodeStates, edgeStates,
actionStates, batteryState, operatingMode, errors, safetyState...). :func:`build_state`
takes the order part from an :class:`~fleet.protocol.order_rules.OrderContext` and
fills the rest: AUTOMATIC, no e-stop, no field violation, 100 % battery unless told.

Example::

    header = counter.header("acme", "agv-07", Subtopic.STATE, site_timestamp(t))
    state = build_state(header, order=ctx, position=agv_position(x, y, theta, "plant"),
                        battery=battery_state(82.5), driving=True)
    publish(state.to_json())

Orders: :func:`build_order` lays waypoints out as node, edge, node... with sequenceIds
0, 1, 2... (or from ``first_sequence_id`` for an update, which starts at the
decision point); :func:`transport_order` is the dispatcher's one job: from where the
AGV stands to the pickup station (``pick``) and on to the drop-off station (``drop``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from fleet.kinds import StationKind
from fleet.protocol.header import HeaderFields
from fleet.protocol.order_rules import IDLE, OrderContext
from fleet.protocol.vda5050 import (
    Action,
    ActionParameter,
    AgvPosition,
    BatteryState,
    BlockingType,
    Connection,
    ConnectionState,
    Edge,
    Error,
    EStop,
    Info,
    InstantActions,
    Load,
    Map,
    Node,
    NodePosition,
    OperatingMode,
    Order,
    SafetyState,
    State,
    Velocity,
    Visualization,
)

# headings on the wire: [-Pi, Pi], the range VDA 5050 allows (§6.7)
from planner.angles import wrap_angle_closed as wrap_angle

__all__ = [
    "SAFE",
    "Waypoint",
    "agv_position",
    "battery_state",
    "build_connection",
    "build_instant_actions",
    "build_order",
    "build_state",
    "build_visualization",
    "cancel_order_action",
    "drop_action",
    "instant_action",
    "pick_action",
    "restamp_state",
    "transport_order",
    "wrap_angle",
]

SAFE = SafetyState(e_stop=EStop.NONE, field_violation=False)
"""No e-stop, no protective-field violation."""


def agv_position(
    x: float,
    y: float,
    theta: float,
    map_id: str,
    *,
    initialized: bool = True,
    localization_score: float | None = None,
) -> AgvPosition:
    """The AGV's pose (m, m, rad) on ``map_id``; theta is wrapped into [-Pi, Pi]."""
    return AgvPosition(
        x=x,
        y=y,
        theta=wrap_angle(theta),
        map_id=map_id,
        position_initialized=initialized,
        localization_score=localization_score,
    )


def battery_state(
    charge_percent: float,
    *,
    charging: bool = False,
    reach_m: float | None = None,
    voltage_v: float | None = None,
) -> BatteryState:
    """Battery state; the charge (%) is clamped into [0, 100] because a battery model's
    integration may step a hair past either end, and the wire allows only that range."""
    return BatteryState(
        battery_charge=min(100.0, max(0.0, charge_percent)),
        charging=charging,
        reach=None if reach_m is None else max(0, int(reach_m)),
        battery_voltage=voltage_v,
    )


def build_state(
    header: HeaderFields,
    *,
    order: OrderContext = IDLE,
    position: AgvPosition | None = None,
    velocity: Velocity | None = None,
    battery: BatteryState | None = None,
    driving: bool = False,
    loads: Sequence[Load] | None = None,
    errors: Sequence[Error] = (),
    information: Sequence[Info] | None = None,
    operating_mode: OperatingMode = OperatingMode.AUTOMATIC,
    safety: SafetyState = SAFE,
    paused: bool | None = None,
    new_base_request: bool | None = None,
    maps: Sequence[Map] | None = None,
    zone_set_id: str | None = None,
) -> State:
    """A state message: the order part from ``order``, the rest from the arguments.

    ``errors`` are the AGV's own errors (low battery, a blocked path); the order-related
    warnings of ``order`` come first. ``loads`` None means "cannot tell" (left out);
    an empty sequence means "carries nothing" (§6.10.6).
    """
    return State(
        **header,
        maps=None if maps is None else tuple(maps),
        order_id=order.order_id,
        order_update_id=order.order_update_id,
        zone_set_id=zone_set_id,
        last_node_id=order.last_node_id,
        last_node_sequence_id=order.last_node_sequence_id,
        driving=driving,
        paused=paused,
        new_base_request=new_base_request,
        operating_mode=operating_mode,
        node_states=order.node_states,
        edge_states=order.edge_states,
        agv_position=position,
        velocity=velocity,
        loads=None if loads is None else tuple(loads),
        action_states=order.action_states,
        battery_state=battery if battery is not None else battery_state(100.0),
        errors=(*order.errors, *errors),
        information=None if information is None else tuple(information),
        safety_state=safety,
    )


def restamp_state(
    template: State,
    header: HeaderFields,
    *,
    position: AgvPosition | None,
    velocity: Velocity | None,
    battery: BatteryState,
    new_base_request: bool | None,
) -> State:
    """``template`` (a state from :func:`build_state`) with a new header, pose, velocity,
    battery and newBaseRequest, the rest kept: the next state of an AGV whose order,
    loads, errors and flags have not changed since ``template``.

    Copied, not validated again (a tenth of the cost of :func:`build_state`, which an
    agent pays once a second): ``template`` was validated, and so was every part given
    here, each a model of its own, but for ``header``, which comes from a
    :class:`fleet.protocol.header.HeaderCounter`.
    """
    return template.model_copy(update={
        **header, "agv_position": position, "velocity": velocity, "battery_state": battery,
        "new_base_request": new_base_request})


def build_visualization(
    header: HeaderFields, *, position: AgvPosition | None = None, velocity: Velocity | None = None
) -> Visualization:
    """A visualization message (pose and velocity only)."""
    return Visualization(**header, agv_position=position, velocity=velocity)


def build_connection(header: HeaderFields, state: ConnectionState) -> Connection:
    """A connection message: ONLINE on start, OFFLINE on an orderly stop (§6.14)."""
    return Connection(**header, connection_state=state)


# -- actions --------------------------------------------------------------------------------


def _parameters(values: Mapping[str, Any]) -> tuple[ActionParameter, ...] | None:
    params = tuple(
        ActionParameter(key=key, value=value) for key, value in values.items() if value is not None
    )
    return params or None


def instant_action(
    action_type: str,
    action_id: str,
    *,
    blocking: BlockingType = BlockingType.NONE,
    parameters: Mapping[str, Any] | None = None,
) -> Action:
    """An action; parameters whose value is None are left out."""
    return Action(
        action_type=action_type,
        action_id=action_id,
        blocking_type=blocking,
        action_parameters=_parameters(parameters or {}),
    )


def cancel_order_action(action_id: str) -> Action:
    """The ``cancelOrder`` instant action (§6.6.3); HARD, since the AGV stops for it."""
    return instant_action("cancelOrder", action_id, blocking=BlockingType.HARD)


def _load_action(
    action_type: str,
    action_id: str,
    station_name: str,
    station_type: StationKind | str,
    load_type: str | None,
    load_id: str | None,
) -> Action:
    return instant_action(
        action_type,
        action_id,
        blocking=BlockingType.HARD,
        parameters={
            "stationType": str(station_type),
            "stationName": station_name,
            "loadType": load_type,
            "loadId": load_id,
        },
    )


def pick_action(
    action_id: str,
    *,
    station_name: str,
    station_type: StationKind | str,
    load_type: str,
    load_id: str | None = None,
) -> Action:
    """The ``pick`` node action (§6.8.1): stationType and loadType are required there."""
    return _load_action("pick", action_id, station_name, station_type, load_type, load_id)


def drop_action(
    action_id: str,
    *,
    station_name: str,
    station_type: StationKind | str,
    load_type: str | None = None,
    load_id: str | None = None,
) -> Action:
    """The ``drop`` node action (§6.8.1); HARD like pick: the AGV stands still for both."""
    return _load_action("drop", action_id, station_name, station_type, load_type, load_id)


def build_instant_actions(header: HeaderFields, actions: Sequence[Action]) -> InstantActions:
    """An instantActions message."""
    return InstantActions(**header, actions=tuple(actions))


# -- orders ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Waypoint:
    """A node to be: id, position (m, m, rad or None), and its actions.

    ``allowed_deviation_xy`` (m) is how close the AGV must come for the node to count
    as traversed; None leaves it to the AGV's own tolerance.
    """

    node_id: str
    x: float
    y: float
    theta: float | None = None
    actions: tuple[Action, ...] = ()
    allowed_deviation_xy: float | None = None
    description: str | None = None


def build_order(
    header: HeaderFields,
    *,
    order_id: str,
    waypoints: Sequence[Waypoint],
    map_id: str,
    order_update_id: int = 0,
    first_sequence_id: int = 0,
    released: int | None = None,
    max_speed: float | None = None,
) -> Order:
    """An order through ``waypoints``: node, edge, node..., sequenceIds counting up by one.

    ``released`` is how many nodes belong to the base (None: all); the edges between
    them are released too, the rest is horizon. ``first_sequence_id`` is 0 for a new
    order and the decision point's sequenceId for an update. ``max_speed`` (m/s), if
    given, is set on every edge.
    """
    if not waypoints:
        raise ValueError("an order needs at least one waypoint")
    base = len(waypoints) if released is None else released
    if not 1 <= base <= len(waypoints):
        raise ValueError(f"released must be between 1 and {len(waypoints)}, got {released}")
    nodes: list[Node] = []
    edges: list[Edge] = []
    for i, point in enumerate(waypoints):
        seq = first_sequence_id + 2 * i
        if i > 0:
            before = waypoints[i - 1]
            edges.append(
                Edge(
                    edge_id=f"{before.node_id}--{point.node_id}",
                    sequence_id=seq - 1,
                    released=i < base,
                    start_node_id=before.node_id,
                    end_node_id=point.node_id,
                    max_speed=max_speed,
                    actions=(),
                )
            )
        nodes.append(
            Node(
                node_id=point.node_id,
                sequence_id=seq,
                node_description=point.description,
                released=i < base,
                node_position=NodePosition(
                    x=point.x,
                    y=point.y,
                    theta=None if point.theta is None else wrap_angle(point.theta),
                    allowed_deviation_xy=point.allowed_deviation_xy,
                    map_id=map_id,
                ),
                actions=point.actions,
            )
        )
    return Order(
        **header,
        order_id=order_id,
        order_update_id=order_update_id,
        nodes=tuple(nodes),
        edges=tuple(edges),
    )


def transport_order(
    header: HeaderFields,
    *,
    order_id: str,
    start: Waypoint,
    pickup: Waypoint,
    pickup_kind: StationKind | str,
    dropoff: Waypoint,
    dropoff_kind: StationKind | str,
    map_id: str,
    load_type: str,
    load_id: str | None = None,
) -> Order:
    """One transport job as an order: ``start`` (where the AGV stands, so that the first
    node is trivially reachable, §6.6.1), ``pickup`` with a pick action, ``dropoff`` with
    a drop action. The action ids are ``{order_id}:pick`` and ``{order_id}:drop``."""
    pick = pick_action(
        f"{order_id}:pick",
        station_name=pickup.node_id,
        station_type=pickup_kind,
        load_type=load_type,
        load_id=load_id,
    )
    drop = drop_action(
        f"{order_id}:drop",
        station_name=dropoff.node_id,
        station_type=dropoff_kind,
        load_type=load_type,
        load_id=load_id,
    )
    return build_order(
        header,
        order_id=order_id,
        waypoints=[
            start,
            replace(pickup, actions=(*pickup.actions, pick)),
            replace(dropoff, actions=(*dropoff.actions, drop)),
        ],
        map_id=map_id,
    )
