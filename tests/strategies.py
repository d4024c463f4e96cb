"""Shared Hypothesis strategies. Each section belongs to one part of the project; append
new sections rather than rewriting the file.
"""

from __future__ import annotations

# ==========================================================================================
# VDA 5050 messages and job-API requests (fleet.protocol)
#
# Every strategy here draws messages the project may build: they must validate against
# the official JSON schemas. They stay inside the places where the schemas and the
# specification text agree: no actionStatus PAUSED, no factsheet blockingTypes, no
# envelopes3d description (see fleet/protocol/vda5050.py).
# ==========================================================================================
import math
import string
from datetime import UTC, datetime
from typing import Any

from hypothesis import strategies as st

from fleet.jobs import JobState
from fleet.jobs import Load as JobLoad
from fleet.kinds import JobKind
from fleet.protocol import vda5050 as v
from fleet.protocol.jobs_api import JobCancel, JobList, JobSubmit
from fleet.protocol.wire import PROTOCOL_VERSION

ID_ALPHABET = string.ascii_letters + string.digits + "_-.:"

ids = st.text(alphabet=ID_ALPHABET, min_size=1, max_size=12)
"""Identifiers usable in key expressions."""
texts = st.text(max_size=12)
"""Free text: any Unicode but surrogates."""
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
non_negative = st.floats(min_value=0.0, max_value=1e6, allow_nan=False)
angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
uint32 = st.integers(min_value=0, max_value=2**32 - 1)
small_uint = st.integers(min_value=0, max_value=10_000)
timestamps = st.datetimes(
    min_value=datetime(2000, 1, 1), max_value=datetime(2099, 12, 31), timezones=st.just(UTC)
)


def opt(strategy: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """The strategy, or None (an optional field left out)."""
    return st.none() | strategy


def build(model: Any, **fields: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """``model(**drawn fields)``. Not ``st.builds``: pydantic's signature names the wire
    aliases, so ``st.builds`` would add a camelCase twin of every required field."""
    return st.fixed_dictionaries(fields).map(lambda kwargs: model(**kwargs))


def tuples(strategy: st.SearchStrategy[Any], max_size: int = 3) -> st.SearchStrategy[Any]:
    return st.lists(strategy, max_size=max_size).map(tuple)


def headers(
    manufacturer: st.SearchStrategy[str] = ids, serial_number: st.SearchStrategy[str] = ids
) -> st.SearchStrategy[dict[str, Any]]:
    """Keyword arguments of a protocol header."""
    return st.fixed_dictionaries(
        {
            "header_id": uint32,
            "timestamp": timestamps,
            "version": st.just(PROTOCOL_VERSION),
            "manufacturer": manufacturer,
            "serial_number": serial_number,
        }
    )


json_values = st.recursive(
    st.booleans() | st.integers(-(2**53), 2**53) | finite | texts,
    lambda inner: st.lists(inner | st.none(), max_size=3)
    | st.dictionaries(texts, inner | st.none(), max_size=3),
    max_leaves=6,
)
"""Action-parameter values: any JSON value but a top-level null."""

action_parameters = build(v.ActionParameter, key=texts, value=json_values)
actions = build(
    v.Action,
    action_type=texts,
    action_id=texts,
    action_description=opt(texts),
    blocking_type=st.sampled_from(v.BlockingType),
    action_parameters=opt(tuples(action_parameters)),
)
node_positions = build(
    v.NodePosition,
    x=finite,
    y=finite,
    theta=opt(angles),
    allowed_deviation_xy=opt(non_negative),
    allowed_deviation_theta=opt(st.floats(min_value=0.0, max_value=math.pi)),
    map_id=texts,
    map_description=opt(texts),
)
control_points = build(v.ControlPoint, x=finite, y=finite, weight=opt(non_negative))
trajectories = build(
    v.Trajectory,
    degree=st.integers(1, 5),
    knot_vector=tuples(st.floats(min_value=0.0, max_value=1.0), max_size=6),
    control_points=tuples(control_points, max_size=4),
)
corridors = build(
    v.Corridor,
    left_width=non_negative,
    right_width=non_negative,
    corridor_ref_point=opt(st.sampled_from(v.CorridorRefPoint)),
)


def _node(node_id: str, seq: int, released: bool, draw: st.DrawFn) -> v.Node:
    return v.Node(
        node_id=node_id,
        sequence_id=seq,
        node_description=draw(opt(texts)),
        released=released,
        node_position=draw(opt(node_positions)),
        actions=draw(tuples(actions, max_size=2)),
    )


def _edge(edge_id: str, seq: int, released: bool, start: str, end: str, draw: st.DrawFn) -> v.Edge:
    return v.Edge(
        edge_id=edge_id,
        sequence_id=seq,
        edge_description=draw(opt(texts)),
        released=released,
        start_node_id=start,
        end_node_id=end,
        max_speed=draw(opt(non_negative)),
        max_height=draw(opt(non_negative)),
        min_height=draw(opt(non_negative)),
        orientation=draw(opt(angles)),
        orientation_type=draw(opt(st.sampled_from(v.OrientationType))),
        direction=draw(opt(texts)),
        rotation_allowed=draw(opt(st.booleans())),
        max_rotation_speed=draw(opt(non_negative)),
        length=draw(opt(non_negative)),
        trajectory=draw(opt(trajectories)),
        corridor=draw(opt(corridors)),
        actions=draw(tuples(actions, max_size=2)),
    )


@st.composite
def orders(draw: st.DrawFn) -> v.Order:
    """Orders of any content the schema allows, laid out as the spec requires: node, edge,
    node... with sequenceIds counting up by one and a released prefix."""
    count = draw(st.integers(1, 5))
    node_ids = draw(st.lists(ids, min_size=count, max_size=count))
    first = draw(st.integers(0, 100)) * 2
    base = draw(st.integers(1, count))
    nodes = [_node(nid, first + 2 * i, i < base, draw) for i, nid in enumerate(node_ids)]
    edges = [
        _edge(f"e{i}", first + 2 * i + 1, i + 1 < base, node_ids[i], node_ids[i + 1], draw)
        for i in range(count - 1)
    ]
    return v.Order(
        **draw(headers()),
        order_id=draw(ids),
        order_update_id=draw(uint32),
        zone_set_id=draw(opt(texts)),
        nodes=tuple(nodes),
        edges=tuple(edges),
    )


@st.composite
def instant_action_messages(draw: st.DrawFn) -> v.InstantActions:
    return v.InstantActions(**draw(headers()), actions=draw(tuples(actions, max_size=4)))


agv_positions = build(
    v.AgvPosition,
    x=finite,
    y=finite,
    theta=angles,
    map_id=texts,
    map_description=opt(texts),
    position_initialized=st.booleans(),
    localization_score=opt(st.floats(min_value=0.0, max_value=1.0)),
    deviation_range=opt(non_negative),
)
velocities = build(v.Velocity, vx=opt(finite), vy=opt(finite), omega=opt(finite))
node_states = build(
    v.NodeState,
    node_id=texts,
    sequence_id=uint32,
    node_description=opt(texts),
    released=st.booleans(),
    node_position=opt(node_positions),
)
edge_states = build(
    v.EdgeState,
    edge_id=texts,
    sequence_id=uint32,
    edge_description=opt(texts),
    released=st.booleans(),
    trajectory=opt(trajectories),
)
bounding_boxes = build(
    v.BoundingBoxReference, x=finite, y=finite, z=finite, theta=opt(finite)
)
load_dimensions = build(
    v.LoadDimensions, length=non_negative, width=non_negative, height=opt(non_negative)
)
loads = build(
    v.Load,
    load_id=opt(texts),
    load_type=opt(texts),
    load_position=opt(texts),
    bounding_box_reference=opt(bounding_boxes),
    load_dimensions=opt(load_dimensions),
    weight=opt(non_negative),
)
sendable_statuses = st.sampled_from([s for s in v.ActionStatus if s is not v.ActionStatus.PAUSED])
action_states = build(
    v.ActionState,
    action_id=texts,
    action_type=opt(texts),
    action_description=opt(texts),
    action_status=sendable_statuses,
    result_description=opt(texts),
)
battery_states = build(
    v.BatteryState,
    battery_charge=st.floats(min_value=0.0, max_value=100.0),
    battery_voltage=opt(non_negative),
    battery_health=opt(st.integers(0, 100)),
    charging=st.booleans(),
    reach=opt(uint32),
)
references = build(v.ErrorReference, reference_key=texts, reference_value=texts)
errors = build(
    v.Error,
    error_type=texts,
    error_references=opt(tuples(references)),
    error_description=opt(texts),
    error_hint=opt(texts),
    error_level=st.sampled_from(v.ErrorLevel),
)
infos = build(
    v.Info,
    info_type=texts,
    info_references=opt(
        tuples(build(v.InfoReference, reference_key=texts, reference_value=texts))
    ),
    info_description=opt(texts),
    info_level=st.sampled_from(v.InfoLevel),
)
maps = build(
    v.Map,
    map_id=texts,
    map_version=texts,
    map_description=opt(texts),
    map_status=st.sampled_from(v.MapStatus),
)
safety_states = build(
    v.SafetyState, e_stop=st.sampled_from(v.EStop), field_violation=st.booleans()
)


@st.composite
def states(draw: st.DrawFn) -> v.State:
    return v.State(
        **draw(headers()),
        maps=draw(opt(tuples(maps))),
        order_id=draw(texts),
        order_update_id=draw(uint32),
        zone_set_id=draw(opt(texts)),
        last_node_id=draw(texts),
        last_node_sequence_id=draw(uint32),
        driving=draw(st.booleans()),
        paused=draw(opt(st.booleans())),
        new_base_request=draw(opt(st.booleans())),
        distance_since_last_node=draw(opt(non_negative)),
        operating_mode=draw(st.sampled_from(v.OperatingMode)),
        node_states=draw(tuples(node_states)),
        edge_states=draw(tuples(edge_states)),
        agv_position=draw(opt(agv_positions)),
        velocity=draw(opt(velocities)),
        loads=draw(opt(tuples(loads))),
        action_states=draw(tuples(action_states)),
        battery_state=draw(battery_states),
        errors=draw(tuples(errors)),
        information=draw(opt(tuples(infos))),
        safety_state=draw(safety_states),
    )


@st.composite
def visualizations(draw: st.DrawFn) -> v.Visualization:
    return v.Visualization(
        **draw(headers()), agv_position=draw(opt(agv_positions)), velocity=draw(opt(velocities))
    )


@st.composite
def connections(draw: st.DrawFn) -> v.Connection:
    return v.Connection(
        **draw(headers()), connection_state=draw(st.sampled_from(v.ConnectionState))
    )


type_specifications = build(
    v.TypeSpecification,
    series_name=texts,
    series_description=opt(texts),
    agv_kinematic=st.sampled_from(v.AgvKinematic),
    agv_class=st.sampled_from(v.AgvClass),
    max_load_mass=non_negative,
    localization_types=tuples(st.sampled_from(v.LocalizationType)),
    navigation_types=tuples(st.sampled_from(v.NavigationType)),
)
physical_parameters = build(
    v.PhysicalParameters,
    speed_min=non_negative,
    speed_max=non_negative,
    angular_speed_min=opt(non_negative),
    angular_speed_max=opt(non_negative),
    acceleration_max=non_negative,
    deceleration_max=non_negative,
    height_min=non_negative,
    height_max=non_negative,
    width=non_negative,
    length=non_negative,
)
_opt_lens = opt(small_uint)
max_string_lens = build(
    v.MaxStringLens,
    msg_len=_opt_lens,
    topic_serial_len=_opt_lens,
    topic_elem_len=_opt_lens,
    id_len=_opt_lens,
    id_numerical_only=opt(st.booleans()),
    enum_len=_opt_lens,
    load_id_len=_opt_lens,
)
max_array_lens = build(
    v.MaxArrayLens, **{name: _opt_lens for name in v.MaxArrayLens.model_fields}
)
timings = build(
    v.Timing,
    min_order_interval=non_negative,
    min_state_interval=non_negative,
    default_state_interval=opt(non_negative),
    visualization_interval=opt(non_negative),
)
protocol_limits = build(
    v.ProtocolLimits,
    max_string_lens=max_string_lens,
    max_array_lens=max_array_lens,
    timing=timings,
)
agv_actions = build(
    v.AgvAction,
    action_type=texts,
    action_description=opt(texts),
    action_scopes=tuples(st.sampled_from(v.ActionScope)),
    action_parameters=opt(
        tuples(
            build(
                v.AgvActionParameter,
                key=texts,
                value_data_type=st.sampled_from(v.ValueDataType),
                description=opt(texts),
                is_optional=opt(st.booleans()),
            )
        )
    ),
    result_description=opt(texts),
    blocking_types=st.none(),  # the official schema accepts no value here
)
protocol_features = build(
    v.ProtocolFeatures,
    optional_parameters=tuples(
        build(
            v.OptionalParameter,
            parameter=texts,
            support=st.sampled_from(v.Support),
            description=opt(texts),
        )
    ),
    agv_actions=tuples(agv_actions),
)
wheel_definitions = build(
    v.WheelDefinition,
    type=st.sampled_from(v.WheelType),
    is_active_driven=st.booleans(),
    is_active_steered=st.booleans(),
    position=build(v.WheelPosition, x=finite, y=finite, theta=opt(finite)),
    diameter=non_negative,
    width=non_negative,
    center_displacement=opt(finite),
    constraints=opt(texts),
)
agv_geometries = build(
    v.AgvGeometry,
    wheel_definitions=opt(tuples(wheel_definitions)),
    envelopes2d=opt(
        tuples(
            build(
                v.Envelope2d,
                set=texts,
                polygon_points=tuples(build(v.PolygonPoint, x=finite, y=finite), 5),
                description=opt(texts),
            )
        )
    ),
    envelopes3d=opt(
        tuples(
            build(
                v.Envelope3d,
                set=texts,
                format=texts,
                data=opt(st.dictionaries(texts, json_values, max_size=2)),
                url=opt(texts),
                description=st.none(),  # a string in the text, an integer in the schema
            )
        )
    ),
)
load_sets = build(
    v.LoadSet,
    set_name=texts,
    load_type=texts,
    load_positions=opt(tuples(texts)),
    bounding_box_reference=opt(bounding_boxes),
    load_dimensions=opt(load_dimensions),
    max_weight=opt(non_negative),
    pick_time=opt(non_negative),
    drop_time=opt(non_negative),
    agv_speed_limit=opt(non_negative),
    description=opt(texts),
)
vehicle_configs = build(
    v.VehicleConfig,
    versions=opt(tuples(build(v.VersionInfo, key=texts, value=texts))),
    network=opt(
        build(
            v.Network,
            dns_servers=opt(tuples(texts)),
            ntp_servers=opt(tuples(texts)),
            local_ip_address=opt(texts),
            netmask=opt(texts),
            default_gateway=opt(texts),
        )
    ),
)


@st.composite
def factsheets(draw: st.DrawFn) -> v.Factsheet:
    return v.Factsheet(
        **draw(headers()),
        type_specification=draw(type_specifications),
        physical_parameters=draw(physical_parameters),
        protocol_limits=draw(protocol_limits),
        protocol_features=draw(protocol_features),
        agv_geometry=draw(agv_geometries),
        load_specification=draw(
            build(
                v.LoadSpecification,
                load_positions=opt(tuples(texts)),
                load_sets=opt(tuples(load_sets, 2)),
            )
        ),
        vehicle_config=draw(opt(vehicle_configs)),
    )


VDA5050_MESSAGES: dict[str, st.SearchStrategy[Any]] = {
    "order": orders(),
    "instantActions": instant_action_messages(),
    "state": states(),
    "visualization": visualizations(),
    "connection": connections(),
    "factsheet": factsheets(),
}
"""A strategy of valid messages for each VDA 5050 topic, keyed by the schema's name."""

site_times = st.floats(min_value=0.0, max_value=1e7, allow_nan=False)
station_names = st.text(min_size=1, max_size=24).filter(lambda s: s.strip() == s)


@st.composite
def job_submits(draw: st.DrawFn) -> JobSubmit:
    """Valid job submissions (distinct stations, deadline after release)."""
    pickup = draw(station_names)
    dropoff = draw(station_names.filter(lambda s: s != pickup))
    release = draw(site_times)
    deadline = draw(opt(st.floats(min_value=release + 1.0, max_value=2e7)))
    return JobSubmit(
        client_id=draw(opt(st.text(min_size=1, max_size=32))),
        kind=draw(st.sampled_from(JobKind)),
        pickup=pickup,
        dropoff=dropoff,
        priority=draw(st.integers(0, 10)),
        release_time=release,
        deadline=deadline,
        load=JobLoad(
            mass_kg=draw(st.floats(min_value=0.1, max_value=5000.0)),
            type=draw(st.text(min_size=1, max_size=16)),
        ),
    )


job_cancels = build(
    JobCancel,
    job_id=st.text(min_size=1, max_size=32),
    reason=opt(st.text(max_size=40)),
)
job_lists = build(
    JobList,
    states=opt(tuples(st.sampled_from(JobState), 4)),
    agv=opt(st.text(min_size=1, max_size=12)),
    limit=st.integers(1, 1000),
)


# ==========================================================================================
# Occupancy grids and endpoints (planner: A*, smoothing, line of sight)
#
# Small random grids, blocked cells drawn at a random density, and endpoint pairs that a
# strict-corner 8-connected path joins (the cells of one 4-connected region).
# ==========================================================================================
import numpy as np  # noqa: E402
from scipy import ndimage  # noqa: E402

from planner.grid import GridMap  # noqa: E402


@st.composite
def blocked_arrays(draw: st.DrawFn, *, min_side: int = 1, max_side: int = 12,
                   max_density: float = 0.45) -> np.ndarray:
    """A boolean ``blocked[y, x]`` array of random shape and obstacle density."""
    h = draw(st.integers(min_side, max_side))
    w = draw(st.integers(min_side, max_side))
    density = draw(st.floats(0.0, max_density))
    bits = draw(st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=h * w,
                         max_size=h * w))
    return np.array(bits).reshape(h, w) < density


@st.composite
def grids(draw: st.DrawFn, *, max_side: int = 12, max_density: float = 0.45) -> GridMap:
    """A random GridMap (1 m cells)."""
    return GridMap.from_blocked(draw(blocked_arrays(max_side=max_side,
                                                    max_density=max_density)))


@st.composite
def connected_endpoints(draw: st.DrawFn, *, max_side: int = 12, max_density: float = 0.45,
                        distinct: bool = True
                        ) -> tuple[GridMap, tuple[int, int], tuple[int, int]]:
    """A grid and two free cells joined by a strict-corner path (the start is freed)."""
    blocked = draw(blocked_arrays(min_side=2 if distinct else 1, max_side=max_side,
                                  max_density=max_density))
    h, w = blocked.shape
    sx, sy = draw(st.integers(0, w - 1)), draw(st.integers(0, h - 1))
    blocked[sy, sx] = False
    labels, _ = ndimage.label(~blocked)          # 4-connected: what strict corners allow
    ys, xs = np.nonzero(labels == labels[sy, sx])
    region = [(int(x), int(y)) for x, y in zip(xs, ys, strict=True) if (x, y) != (sx, sy)]
    if distinct and not region:
        nx_, ny_ = (sx + 1, sy) if sx + 1 < w else (sx - 1, sy)
        blocked[ny_, nx_] = False
        region = [(nx_, ny_)]
    goal = draw(st.sampled_from(region)) if distinct else (sx, sy)
    return GridMap.from_blocked(blocked), (sx, sy), goal
