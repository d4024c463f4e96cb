"""The factsheet of the project's simulated printing-factory AGV (VDA 5050 §6.15).

A differential-drive load carrier with a lifting deck, free navigation on natural
landmarks, the limits of Sang et al. (2024) as defaults (2 m/s, 0.7 rad/s,
0.4 m/s^2), and the loads of a print shop: paper reels, pallets
of printed sheets and finished goods, plate carts, ink containers, waste cages.

The figures that are not in the paper are assumptions of a mid-size carrier:
1.0 m x 1.3 m, 0.35 m high (0.45 m with the deck raised), 1500 kg payload (a
large web-offset reel weighs 1 to 1.5 t), 10 s to pick or drop.

Example: ``sheet = printing_factory_factsheet(counter.header(man, serial, Subtopic.FACTSHEET, t))``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata

from fleet.protocol.header import HeaderFields
from fleet.protocol.vda5050 import (
    ActionScope,
    AgvAction,
    AgvActionParameter,
    AgvClass,
    AgvGeometry,
    AgvKinematic,
    Envelope2d,
    Factsheet,
    LoadDimensions,
    LoadSet,
    LoadSpecification,
    LocalizationType,
    MaxArrayLens,
    MaxStringLens,
    NavigationType,
    OptionalParameter,
    PhysicalParameters,
    PolygonPoint,
    ProtocolFeatures,
    ProtocolLimits,
    Support,
    Timing,
    TypeSpecification,
    ValueDataType,
    VehicleConfig,
    VersionInfo,
    WheelDefinition,
    WheelPosition,
    WheelType,
)
from fleet.protocol.wire import MAX_ID_LENGTH, MAX_PAYLOAD_BYTES

__all__ = ["PRINTING_LOADS", "SUPPORTED_ACTIONS", "LoadKind", "printing_factory_factsheet"]


@dataclass(frozen=True)
class LoadKind:
    """A load type the carrier takes: mass limit in kg, footprint in m."""

    load_type: str
    max_weight_kg: float
    length_m: float
    width_m: float
    height_m: float
    description: str


PRINTING_LOADS: tuple[LoadKind, ...] = (
    LoadKind("paper_roll", 1500.0, 1.0, 1.0, 1.4, "paper reel on a cradle"),
    LoadKind("pallet", 1200.0, 1.2, 0.8, 1.2, "EUR pallet: printed sheets, finished goods"),
    LoadKind("plate_cart", 250.0, 1.1, 0.7, 1.3, "cart of printing plates"),
    LoadKind("ink_container", 1000.0, 1.2, 1.0, 1.2, "IBC ink container"),
    LoadKind("waste_cage", 600.0, 1.2, 0.8, 1.5, "cage of paper waste and trimmings"),
)

SUPPORTED_ACTIONS: frozenset[str] = frozenset(
    {"pick", "drop", "cancelOrder", "stateRequest", "factsheetRequest",
     "startCharging", "stopCharging"}
)
"""The action types the project's agents carry out (§6.8.1)."""


def _load_action_parameters() -> tuple[AgvActionParameter, ...]:
    def param(key: str, optional: bool, what: str) -> AgvActionParameter:
        return AgvActionParameter(
            key=key, value_data_type=ValueDataType.STRING, description=what, is_optional=optional
        )

    return (
        param("stationType", False, "station kind (fleet.kinds.StationKind)"),
        param("stationName", True, "station name in the site file"),
        param("loadType", False, "one of the load sets' loadType"),
        param("loadId", True, "the job's load identifier"),
    )


def _actions() -> tuple[AgvAction, ...]:
    load_params = _load_action_parameters()
    return (
        AgvAction(
            action_type="pick",
            action_description="lift a load at a station",
            action_scopes=(ActionScope.NODE,),
            action_parameters=load_params,
        ),
        AgvAction(
            action_type="drop",
            action_description="set the load down at a station",
            action_scopes=(ActionScope.NODE,),
            action_parameters=load_params,
        ),
        AgvAction(
            action_type="cancelOrder",
            action_description="stop where it is and delete the order",
            action_scopes=(ActionScope.INSTANT,),
        ),
        AgvAction(action_type="stateRequest", action_scopes=(ActionScope.INSTANT,)),
        AgvAction(action_type="factsheetRequest", action_scopes=(ActionScope.INSTANT,)),
        AgvAction(
            action_type="startCharging", action_scopes=(ActionScope.INSTANT, ActionScope.NODE)
        ),
        AgvAction(
            action_type="stopCharging", action_scopes=(ActionScope.INSTANT, ActionScope.NODE)
        ),
    )


def _software_version() -> str:
    try:
        return metadata.version("agvfleet")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def printing_factory_factsheet(
    header: HeaderFields,
    *,
    series_name: str = "agvfleet print carrier",
    speed_max: float = 2.0,
    angular_speed_max: float = 0.7,
    acceleration_max: float = 0.4,
    deceleration_max: float = 0.4,
    width: float = 1.0,
    length: float = 1.3,
    height_min: float = 0.35,
    height_max: float = 0.45,
    max_load_mass: float = 1500.0,
    pick_time: float = 10.0,
    drop_time: float = 10.0,
    state_interval: float = 0.1,
    loads: tuple[LoadKind, ...] = PRINTING_LOADS,
) -> Factsheet:
    """The factsheet of one simulated AGV: speeds in m/s and rad/s, accelerations in
    m/s^2, sizes in m, masses in kg, times in s; ``state_interval`` is the steady state
    period (s)."""
    half_l, half_w = length / 2.0, width / 2.0
    outline = tuple(
        PolygonPoint(x=x, y=y)
        for x, y in ((half_l, half_w), (-half_l, half_w), (-half_l, -half_w), (half_l, -half_w))
    )
    wheels = (
        WheelDefinition(
            type=WheelType.DRIVE, is_active_driven=True, is_active_steered=False,
            position=WheelPosition(x=0.0, y=side * (half_w - 0.08)), diameter=0.2, width=0.08,
        )
        for side in (1.0, -1.0)
    )
    casters = (
        WheelDefinition(
            type=WheelType.CASTER, is_active_driven=False, is_active_steered=False,
            position=WheelPosition(x=end * (half_l - 0.12), y=0.0), diameter=0.1, width=0.05,
            center_displacement=0.03,
        )
        for end in (1.0, -1.0)
    )
    return Factsheet(
        **header,
        type_specification=TypeSpecification(
            series_name=series_name,
            series_description="simulated differential-drive carrier for printing plants",
            agv_kinematic=AgvKinematic.DIFF,
            agv_class=AgvClass.CARRIER,
            max_load_mass=max_load_mass,
            localization_types=(LocalizationType.NATURAL,),
            navigation_types=(NavigationType.AUTONOMOUS,),
        ),
        physical_parameters=PhysicalParameters(
            speed_min=0.01,
            speed_max=speed_max,
            angular_speed_min=0.01,
            angular_speed_max=angular_speed_max,
            acceleration_max=acceleration_max,
            deceleration_max=deceleration_max,
            height_min=height_min,
            height_max=height_max,
            width=width,
            length=length,
        ),
        protocol_limits=ProtocolLimits(
            max_string_lens=MaxStringLens(
                msg_len=MAX_PAYLOAD_BYTES,
                topic_serial_len=MAX_ID_LENGTH,
                topic_elem_len=MAX_ID_LENGTH,
            ),
            max_array_lens=MaxArrayLens(),
            timing=Timing(
                min_order_interval=0.1,
                min_state_interval=state_interval,
                default_state_interval=1.0,
                visualization_interval=state_interval,
            ),
        ),
        protocol_features=ProtocolFeatures(
            optional_parameters=(
                OptionalParameter(
                    parameter="order.nodes.nodePosition",
                    support=Support.REQUIRED,
                    description="the AGV plans its own path to each node's position",
                ),
                OptionalParameter(
                    parameter="order.nodes.nodePosition.allowedDeviationXY",
                    support=Support.SUPPORTED,
                ),
            ),
            agv_actions=_actions(),
        ),
        agv_geometry=AgvGeometry(
            wheel_definitions=(*wheels, *casters),
            envelopes2d=(
                Envelope2d(set="mechanical", polygon_points=outline, description="chassis"),
            ),
        ),
        load_specification=LoadSpecification(
            load_positions=("deck",),
            load_sets=tuple(
                LoadSet(
                    set_name=kind.load_type.upper(),
                    load_type=kind.load_type,
                    load_positions=("deck",),
                    load_dimensions=LoadDimensions(
                        length=kind.length_m, width=kind.width_m, height=kind.height_m
                    ),
                    max_weight=min(kind.max_weight_kg, max_load_mass),
                    pick_time=pick_time,
                    drop_time=drop_time,
                    description=kind.description,
                )
                for kind in loads
            ),
        ),
        vehicle_config=VehicleConfig(
            versions=(VersionInfo(key="softwareVersion", value=_software_version()),)
        ),
    )
