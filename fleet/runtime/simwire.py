"""Messages between the world, the agents and the dispatcher of a simulated site, and their keys.

Everything here travels under ``fleet/{site}/sim/**``, as JSON of
:class:`fleet.protocol.wire.ApiModel` models: strict, frozen, unknown fields refused, NaN
refused, floats written in their shortest exact form (a float survives the trip bit for bit,
which the lockstep's determinism relies on). Units: m, s, rad, m/s, rad/s, Wh, kg.

=============================================  ==========  ==============================
key                                            from        message
=============================================  ==========  ==============================
``fleet/{site}/sim/clock``                     world       :class:`SimClock` (+ queryable)
``fleet/{site}/sim/agv/{serial}/obs``          world       :class:`SimObservation`
``fleet/{site}/sim/agv/{serial}/stepped``      agent       :class:`SimStepped` (lockstep)
``fleet/{site}/sim/dispatched``                dispatcher  :class:`SimDispatched` (lockstep)
``fleet/{site}/sim/agv/{serial}/command``      agent       :class:`SimCommand`
``fleet/{site}/sim/kpis``                      world       the run's KPIs (JSON object)
``fleet/{site}/sim/world``                     world       :class:`SimWorld` (for viewers)
``fleet/{site}/sim/dispatcher``                dispatcher  liveliness token: it follows the
                                                           world's clock (lockstep-capable)
``fleet/{site}/agents/{serial}/path``          agent       :class:`AgentPath`
``fleet/{site}/dispatcher/report``             dispatcher  queryable: :class:`DispatcherReport`
=============================================  ==========  ==============================

The lockstep barrier (tick k; see ``docs/runtime.md``, "Lockstep"): the world
publishes :class:`SimClock` k and each agent's :class:`SimObservation` k; each agent publishes
its visualization, waits for its peers' of tick k, steps, publishes its state if one is due
and :class:`SimStepped` k naming it; the dispatcher, holding every named state, feeds them in
the world's AGV order, ticks, publishes its orders and :class:`SimDispatched` k naming them per
AGV; each agent applies those in that order and publishes :class:`SimCommand` k with what it
now has on board; the world, holding every command, steps to k + 1.
"""

from __future__ import annotations

from typing import Annotated, Literal, Self

from pydantic import Field, model_validator

from fleet.protocol.jobs_api import JobStatus
from fleet.protocol.topics import sim_key
from fleet.protocol.wire import ApiModel, Identifier, UInt32, check_identifier

__all__ = [
    "AgentPath",
    "Delivery",
    "DispatcherReport",
    "DispatcherReportRequest",
    "SimClock",
    "SimCommand",
    "SimDispatched",
    "SimMode",
    "SimObservation",
    "SimSensed",
    "SimStepped",
    "SimWorld",
    "agent_path_key",
    "agent_path_pattern",
    "clock_key",
    "command_key",
    "command_pattern",
    "dispatched_key",
    "kpis_key",
    "obs_key",
    "report_key",
    "sim_dispatcher_key",
    "stepped_key",
    "stepped_pattern",
    "world_key",
]

SimMode = Literal["lockstep", "realtime"]

Tick = Annotated[int, Field(ge=0)]
Seconds = Annotated[float, Field(ge=0.0)]
Positive = Annotated[float, Field(gt=0.0)]
# Largest fleet a clock's roster names (keeps a clock far below the payload limit).
MAX_ROSTER = 1000
# Most sensed discs one observation carries (a 5 m sensor sees far fewer).
MAX_SENSED = 4096


class SimClock(ApiModel):
    """The world's clock at one tick: ``t`` = tick x dt (s), ``next_t`` the next tick's time.

    ``roster``: the AGVs taking part in this tick (lockstep), in the world's order.
    ``dispatcher``: whether the world saw the dispatcher's token when it published this
    (agents wait for its :class:`SimDispatched` only then). ``step_agents``: False at tick 0,
    when the agents report and receive but do not drive (as in :mod:`sim.runner`).
    """

    message_type = "SimClock"

    tick: Tick
    t: Seconds
    next_t: Seconds
    dt: Positive
    mode: SimMode
    speedup: Positive | None = None
    roster: Annotated[tuple[Identifier, ...], Field(max_length=MAX_ROSTER)] = ()
    dispatcher: bool = False
    step_agents: bool = True

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.next_t < self.t:
            raise ValueError(f"next_t {self.next_t} s is before t {self.t} s")
        if len(set(self.roster)) != len(self.roster):
            raise ValueError("roster names an AGV twice")
        return self


class SimSensed(ApiModel):
    """Sensed discs, flattened: ``xy`` and ``vel`` hold 2K numbers (x0, y0, x1, y1, ...),
    ``radius`` and ``kind`` K (``kind`` is :class:`sim.sensor.SensedKind`'s code)."""

    message_type = "SimSensed"

    xy: Annotated[tuple[float, ...], Field(max_length=2 * MAX_SENSED)] = ()
    vel: Annotated[tuple[float, ...], Field(max_length=2 * MAX_SENSED)] = ()
    radius: Annotated[tuple[Annotated[float, Field(ge=0.0)], ...],
                      Field(max_length=MAX_SENSED)] = ()
    kind: Annotated[tuple[Annotated[int, Field(ge=-128, le=127)], ...],
                    Field(max_length=MAX_SENSED)] = ()

    @model_validator(mode="after")
    def _shapes(self) -> Self:
        k = len(self.radius)
        if len(self.xy) != 2 * k or len(self.vel) != 2 * k or len(self.kind) != k:
            raise ValueError(f"{k} discs need 2K xy, 2K vel and K kind values, got "
                             f"{len(self.xy)}, {len(self.vel)} and {len(self.kind)}")
        return self


class SimObservation(ApiModel):
    """What one simulated vehicle reports at a tick: pose (x m, y m, theta rad), velocity
    (v m/s, w rad/s), charge (Wh), sensed discs, bumper; and the tick's lockstep facts
    (``mode``, ``roster``, ``dispatcher``, ``step`` as in :class:`SimClock`)."""

    message_type = "SimObservation"

    tick: Tick
    t: Seconds
    serial: Identifier
    pose: tuple[float, float, float]
    velocity: tuple[float, float]
    battery_wh: Seconds
    sensed: SimSensed = SimSensed()
    bumper: bool = False
    mode: SimMode = "lockstep"
    roster: Annotated[tuple[Identifier, ...], Field(max_length=MAX_ROSTER)] = ()
    dispatcher: bool = False
    step: bool = True


class SimStepped(ApiModel):
    """An agent has stepped at ``tick``; ``state_header_id`` names the state it published in
    this tick (None: none was due)."""

    message_type = "SimStepped"

    tick: Tick
    serial: Identifier
    state_header_id: UInt32 | None = None


class Delivery(ApiModel):
    """One message the dispatcher sent an AGV: its topic and headerId."""

    message_type = "Delivery"

    subtopic: Literal["order", "instantActions"]
    header_id: UInt32


class SimDispatched(ApiModel):
    """The dispatcher has ticked at ``tick`` (``t`` s) and sent, per AGV, these messages in
    this order."""

    message_type = "SimDispatched"

    tick: Tick
    t: Seconds
    deliveries: dict[Identifier, tuple[Delivery, ...]] = Field(default_factory=dict)


class SimCommand(ApiModel):
    """An agent's command for the next step (v m/s, w rad/s), what it has on board (kg),
    whether it charges and whether it was busy at ``tick``."""

    message_type = "SimCommand"

    tick: Tick
    serial: Identifier
    v: float
    w: float
    load_kg: Seconds = 0.0
    charging: bool = False
    busy: bool = False


class AgentPath(ApiModel):
    """An agent's planned path at ``t`` s, flattened (x0, y0, x1, y1, ...) in m."""

    message_type = "AgentPath"

    serial: Identifier
    t: Seconds
    points: Annotated[tuple[float, ...], Field(max_length=20000)] = ()

    @model_validator(mode="after")
    def _pairs(self) -> Self:
        if len(self.points) % 2:
            raise ValueError(f"points must hold x, y pairs, got {len(self.points)} numbers")
        return self


class SimWorld(ApiModel):
    """What a viewer draws of the world at ``tick`` (``t`` s) besides the AGVs: people
    (ids, ``person_xy`` 2P numbers x0, y0, ..., radii, m), pallets (ids, ``pallet_rects`` 4M
    numbers x0, y0, x1, y1 per pallet, m), and the contacts that began in this tick (one
    ``"kind agv other x y"`` line each, m)."""

    message_type = "SimWorld"

    tick: Tick
    t: Seconds
    person_ids: Annotated[tuple[Identifier, ...], Field(max_length=MAX_SENSED)] = ()
    person_xy: Annotated[tuple[float, ...], Field(max_length=2 * MAX_SENSED)] = ()
    person_radius: Annotated[tuple[Annotated[float, Field(ge=0.0)], ...],
                             Field(max_length=MAX_SENSED)] = ()
    pallet_ids: Annotated[tuple[Identifier, ...], Field(max_length=MAX_SENSED)] = ()
    pallet_rects: Annotated[tuple[float, ...], Field(max_length=4 * MAX_SENSED)] = ()
    contacts: Annotated[tuple[Annotated[str, Field(max_length=200)], ...],
                        Field(max_length=MAX_ROSTER)] = ()

    @model_validator(mode="after")
    def _shapes(self) -> Self:
        p, m = len(self.person_ids), len(self.pallet_ids)
        if len(self.person_xy) != 2 * p or len(self.person_radius) != p:
            raise ValueError(f"{p} people need 2P xy and P radius values, got "
                             f"{len(self.person_xy)} and {len(self.person_radius)}")
        if len(self.pallet_rects) != 4 * m:
            raise ValueError(f"{m} pallets need 4M rect values, got {len(self.pallet_rects)}")
        return self


class DispatcherReportRequest(ApiModel):
    """Which page of the jobs a report carries (oldest first)."""

    message_type = "DispatcherReportRequest"

    offset: Annotated[int, Field(ge=0)] = 0
    limit: Annotated[int, Field(ge=1, le=500)] = 200


class DispatcherReport(ApiModel):
    """The dispatcher now: site time, its counters, states taken in and dropped, and one
    page of every job it has stored (``total`` of them). ``states_superseded``: states of a
    vendor AGV received but not processed since a later one of that AGV says all they said
    (taken in, not lost)."""

    message_type = "DispatcherReport"

    t: float
    counters: dict[str, int] = Field(default_factory=dict)
    states_ingested: Annotated[int, Field(ge=0)] = 0
    states_dropped: Annotated[int, Field(ge=0)] = 0
    states_superseded: Annotated[int, Field(ge=0)] = 0
    jobs: tuple[JobStatus, ...] = ()
    offset: Annotated[int, Field(ge=0)] = 0
    total: Annotated[int, Field(ge=0)] = 0


# -- keys -----------------------------------------------------------------------------------


def clock_key(site: str) -> str:
    """``fleet/{site}/sim/clock``."""
    return sim_key(site, "clock")


def obs_key(site: str, serial: str) -> str:
    """``fleet/{site}/sim/agv/{serial}/obs``."""
    return sim_key(site, "agv", serial, "obs")


def command_key(site: str, serial: str) -> str:
    """``fleet/{site}/sim/agv/{serial}/command``."""
    return sim_key(site, "agv", serial, "command")


def command_pattern(site: str) -> str:
    """Every agent's commands: ``fleet/{site}/sim/agv/*/command``."""
    return sim_key(site, "agv", "x", "command").replace("/agv/x/", "/agv/*/")


def stepped_key(site: str, serial: str) -> str:
    """``fleet/{site}/sim/agv/{serial}/stepped``."""
    return sim_key(site, "agv", serial, "stepped")


def stepped_pattern(site: str) -> str:
    """Every agent's stepped messages: ``fleet/{site}/sim/agv/*/stepped``."""
    return sim_key(site, "agv", "x", "stepped").replace("/agv/x/", "/agv/*/")


def dispatched_key(site: str) -> str:
    """``fleet/{site}/sim/dispatched``."""
    return sim_key(site, "dispatched")


def sim_dispatcher_key(site: str) -> str:
    """The token of a dispatcher that follows the world's clock: ``fleet/{site}/sim/dispatcher``."""
    return sim_key(site, "dispatcher")


def kpis_key(site: str) -> str:
    """``fleet/{site}/sim/kpis``."""
    return sim_key(site, "kpis")


def world_key(site: str) -> str:
    """``fleet/{site}/sim/world``."""
    return sim_key(site, "world")


def agent_path_key(site: str, serial: str) -> str:
    """``fleet/{site}/agents/{serial}/path``."""
    check_identifier("serialNumber", serial)
    return f"fleet/{check_identifier('site', site)}/agents/{serial}/path"


def agent_path_pattern(site: str) -> str:
    """Every agent's path: ``fleet/{site}/agents/*/path``."""
    return f"fleet/{check_identifier('site', site)}/agents/*/path"


def report_key(site: str) -> str:
    """``fleet/{site}/dispatcher/report``."""
    return f"fleet/{check_identifier('site', site)}/dispatcher/report"
