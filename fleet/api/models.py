"""The HTTP API's request and reply bodies, and their conversion from the zenoh APIs.

At the HTTP boundary every time is an ISO 8601 UTC timestamp and a job's priority is an
integer 0..10 (higher is more urgent), the one scale of site files, the zenoh job API and
the command line. The zenoh job API carries site time in seconds since
:data:`fleet.protocol.wire.SITE_EPOCH`; :func:`iso` / :func:`site_seconds` are the only
places that convert. Errors are :class:`Problem` bodies
(``application/problem+json``, RFC 9457) with the project's stable ``code`` and the
``field`` at fault.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from fleet.jobs import JobState
from fleet.kinds import JobKind, StationKind
from fleet.protocol import JobStatus
from fleet.protocol.agvs_api import AgvCommandKind, AgvStatus
from fleet.protocol.jobs_api import unprintable
from fleet.protocol.wire import SITE_EPOCH, site_timestamp
from fleet.site import Site

__all__ = [
    "PRIORITY_MAX",
    "AgvCommandBody",
    "AgvCommandOut",
    "AgvOut",
    "CommandOut",
    "JobIn",
    "JobOut",
    "JobPage",
    "JobRecoverIn",
    "JobSubmitted",
    "Kpis",
    "LoadIn",
    "PathOut",
    "Problem",
    "SiteOut",
    "StationOut",
    "ZoneOut",
    "agv_out",
    "iso",
    "job_out",
    "site_out",
    "site_seconds",
]

PRIORITY_MAX = 10
"""The top of the API's priority scale (0 routine .. 10 most urgent)."""


def iso(seconds: float) -> str:
    """Site time (s) as an ISO 8601 UTC timestamp, milliseconds, ``Z``."""
    return site_timestamp(seconds).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def site_seconds(when: datetime) -> float:
    """A timestamp as site time (s); a timestamp without a zone is taken as UTC."""
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return (when - SITE_EPOCH).total_seconds()


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Problem(_Body):
    """An error (``application/problem+json``): ``code`` is stable, ``field`` names the
    part of the request at fault when there is one."""

    type: str = Field(description="urn:agvfleet:problem:{code}")
    title: str
    status: int
    detail: str
    code: str
    field: str | None = None


class LoadIn(_Body):
    """What is carried: mass (kg) and a free-form type."""

    mass_kg: Annotated[float, Field(gt=0.0, allow_inf_nan=False, examples=[900.0])]
    type: Annotated[str, Field(min_length=1, max_length=64)] = "pallet"


class JobIn(_Body):
    """A transport job from the MES: from ``pickup`` to ``dropoff``. ``client_id`` (or the
    ``Idempotency-Key`` header) makes a resubmission safe: the same key answers with the
    job already stored. ``release_time``: when the load is ready (default now);
    ``deadline``: when it should be dropped."""

    client_id: Annotated[str, Field(min_length=1, max_length=128)] | None = None
    kind: JobKind = JobKind.GENERIC
    pickup: Annotated[str, Field(min_length=1, max_length=128, examples=["RS1"])]
    dropoff: Annotated[str, Field(min_length=1, max_length=128, examples=["PR1-in"])]
    priority: Annotated[int, Field(ge=0, le=PRIORITY_MAX, strict=True)] = 5
    release_time: datetime | None = None
    deadline: datetime | None = None
    load: LoadIn

    @field_validator("release_time", "deadline")
    @classmethod
    def _utc(cls, value: datetime | None) -> datetime | None:
        if value is not None and value.tzinfo is None:
            raise ValueError("give the time zone (an ISO 8601 UTC time ends with Z)")
        return value


class JobSubmitted(_Body):
    """The job's id (``duplicate``: it was stored before under the same client id)."""

    id: str
    duplicate: bool
    href: str


class JobOut(_Body):
    """A job as the dispatcher stores it. ``late``: its deadline has passed while open,
    or it was done after it."""

    id: str
    client_id: str | None
    kind: JobKind
    pickup: str
    dropoff: str
    priority: int
    state: JobState
    assigned_agv: str | None
    load: LoadIn
    release_time: str
    deadline: str | None
    created_at: str
    updated_at: str
    timestamps: dict[str, str]
    failure_reason: str | None
    late: bool


class JobPage(_Body):
    """The jobs that match, oldest first; ``total`` counts every match before ``limit``."""

    jobs: list[JobOut]
    total: int


def job_out(job: JobStatus, *, now: float) -> JobOut:
    """The HTTP form of a zenoh job status, ``now`` the site time (s) for ``late``."""
    done_at = job.timestamps.get(JobState.DONE)
    late = job.deadline is not None and (
        done_at > job.deadline if done_at is not None
        else job.is_open and now > job.deadline)
    return JobOut(
        id=job.id, client_id=job.client_id, kind=job.kind, pickup=job.pickup,
        dropoff=job.dropoff, priority=job.priority, state=job.state,
        assigned_agv=job.assigned_agv,
        load=LoadIn(mass_kg=job.load.mass_kg, type=job.load.type),
        release_time=iso(job.release_time),
        deadline=None if job.deadline is None else iso(job.deadline),
        created_at=iso(job.created_at), updated_at=iso(job.updated_at),
        timestamps={state.value: iso(t) for state, t in job.timestamps.items()},
        failure_reason=job.failure_reason, late=late)


class AgvCommandBody(_Body):
    """Why (optional, recorded with the command)."""

    reason: Annotated[str, Field(max_length=500)] | None = None


class JobRecoverIn(_Body):
    """An operator's decision on a job in RECOVERY: what was found of its load
    (``delivered``: the job is DONE; ``returned``: taken back by hand, CANCELLED; ``lost``:
    FAILED) and, optionally, what they saw. Who decided is the token's holder."""

    outcome: Literal["delivered", "returned", "lost"]
    note: Annotated[str, Field(max_length=500)] | None = None

    @field_validator("note")
    @classmethod
    def _printable(cls, note: str | None) -> str | None:
        bad = None if note is None else unprintable(note)
        if bad is not None:
            raise ValueError(f"the note holds the control or format character {bad}")
        return note


class CommandOut(_Body):
    """One operator's command carried out on an AGV."""

    at: str
    command: AgvCommandKind
    by: str
    reason: str | None


class AgvOut(_Body):
    """One AGV: pose (m, rad), what the dispatcher has it doing, battery (%), errors, its
    job and order, its connection, and the latest operators' commands. ``paused`` is what
    the AGV reports (VDA 5050 state ``paused``; what was asked if it reports nothing);
    ``pause_asked`` is what the operators asked, given only while the two differ (a pause
    on its way, or one the AGV did not carry out)."""

    serial: str
    mode: str
    connection: Literal["online", "lost", "unknown"]
    x: float | None
    y: float | None
    theta: float | None
    battery_percent: float
    charging: bool
    driving: bool
    loaded: bool
    paused: bool
    pause_asked: bool | None = None
    out_of_service: bool
    stuck: bool
    errors: list[str]
    job_id: str | None
    pending_job_id: str | None
    order_id: str | None
    last_state_at: str | None
    commands: list[CommandOut]


class AgvCommandOut(_Body):
    """The AGV after the command."""

    agv: AgvOut


def agv_out(agv: AgvStatus) -> AgvOut:
    """The HTTP form of the AGV API's status."""
    reported = agv.paused if agv.reported_paused is None else agv.reported_paused
    return AgvOut(
        serial=agv.serial, mode=agv.mode, connection=agv.connection, x=agv.x, y=agv.y,
        theta=agv.theta, battery_percent=agv.battery_percent, charging=agv.charging,
        driving=agv.driving, loaded=agv.loaded, paused=reported,
        pause_asked=None if reported == agv.paused else agv.paused,
        out_of_service=agv.out_of_service, stuck=agv.stuck, errors=list(agv.errors),
        job_id=agv.job_id, pending_job_id=agv.pending_job_id, order_id=agv.order_id,
        last_state_at=None if agv.last_state_at is None else iso(agv.last_state_at),
        commands=[CommandOut(at=iso(c.t), command=c.command, by=c.by, reason=c.reason)
                  for c in agv.commands])


class PathOut(_Body):
    """An AGV's current order path: the order (id and update), the base (the released
    nodes) and the horizon (from the base's last node on, the nodes not released yet), as
    [x, y] points in m."""

    serial: str
    order_id: str
    order_update_id: int
    base: list[tuple[float, float]]
    horizon: list[tuple[float, float]]


class StationOut(_Body):
    """A station: where (m, rad) and what for."""

    name: str
    kind: StationKind
    x: float
    y: float
    theta: float


class ZoneOut(_Body):
    """A traffic zone's outline (m) and how traffic treats it."""

    name: str
    kind: str
    polygon: list[tuple[float, float]]


class SiteOut(_Body):
    """The site: the map's size and placement (m; the image at ``map_image``, one pixel a
    cell, top row the highest y), stations and zones."""

    name: str
    description: str
    resolution_m: float
    origin: tuple[float, float]
    size_m: tuple[float, float]
    width_cells: int
    height_cells: int
    map_image: str
    stations: list[StationOut]
    zones: list[ZoneOut]


def site_out(site: Site, *, map_image: str) -> SiteOut:
    """The HTTP form of a site."""
    grid = site.grid
    return SiteOut(
        name=site.name, description=site.spec.description, resolution_m=grid.resolution,
        origin=(grid.origin[0], grid.origin[1]), size_m=grid.size_m, width_cells=grid.width,
        height_cells=grid.height, map_image=map_image,
        stations=[StationOut(name=s.name, kind=s.kind, x=s.pose.x, y=s.pose.y,
                             theta=s.pose.theta) for s in site.stations],
        zones=[ZoneOut(name=z.name, kind=z.kind.value,
                       polygon=[(float(x), float(y)) for x, y in z.vertices()])
               for z in site.spec.zones])


class Kpis(_Body):
    """The running shift (jobs created since ``since``) and the fleet now."""

    at: str
    since: str
    jobs_submitted: int
    jobs_done: int
    jobs_open: int
    jobs_failed: int
    jobs_cancelled: int
    jobs_late: int
    on_time_percent: float | None
    mean_lead_time_s: float | None
    agvs: int
    agvs_online: int
    agvs_working: int
    agvs_driving: int
    agvs_paused: int
    agvs_out_of_service: int
    agvs_lost: int
    mean_battery_percent: float | None
    counters: dict[str, int]

    @model_validator(mode="after")
    def _counts(self) -> Self:
        if self.agvs_online > self.agvs:
            raise ValueError("more AGVs online than in the fleet")
        return self

