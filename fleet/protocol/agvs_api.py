"""The AGV API on ``fleet/{site}/agvs/...``: what the dispatcher knows of each AGV, and the
operators' commands for one AGV. JSON, snake_case, like the job API.

==============================  ==============  ==================
key                             request         reply
==============================  ==============  ==================
``fleet/{site}/agvs/list``      (empty)         AgvListReply
``fleet/{site}/agvs/{serial}``  (empty)         AgvStatusReply
``fleet/{site}/agvs/command``   AgvCommand      AgvCommandReply
==============================  ==============  ==================

A command names the AGV, what to do (:class:`AgvCommandKind`) and who asked (``by``: an
operator's or a system's name, recorded with the command). Refusals carry an
:class:`~fleet.protocol.jobs_api.ApiError`: ``unknown_agv`` (field ``agv``) or
``command_refused`` with the reason. Times are seconds of site time, poses m and rad,
the battery in percent.

Example::

    request = AgvCommand(agv="agv03", command=AgvCommandKind.PAUSE, by="shift-lead")
    reply = query_json(session, agvs_command_key(site), AgvCommandReply,
                       request=request.to_json())
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Literal, Self

from pydantic import Field, model_validator

from fleet.protocol.jobs_api import ApiError
from fleet.protocol.wire import ApiModel

__all__ = [
    "AgvCommand",
    "AgvCommandKind",
    "AgvCommandRecord",
    "AgvCommandReply",
    "AgvListReply",
    "AgvStatus",
    "AgvStatusReply",
]

_Name = Annotated[str, Field(min_length=1, max_length=128)]


class AgvCommandKind(StrEnum):
    """What an operator asks of one AGV."""

    PAUSE = "pause"                    # instant action startPause: it stops where it is
    RESUME = "resume"                  # instant action stopPause: it goes on
    OUT_OF_SERVICE = "out_of_service"  # assign it nothing, send it to park
    IN_SERVICE = "in_service"          # back in service: rounds may assign it again
    CHARGE = "charge"                  # to the nearest free charger now (idle AGVs only)


class AgvCommandRecord(ApiModel):
    """A command carried out: when (s of site time), what, and who asked."""

    message_type = "AgvCommandRecord"

    t: float
    command: AgvCommandKind
    by: str
    reason: str | None = None


class AgvStatus(ApiModel):
    """One AGV as the dispatcher knows it.

    mode: what the dispatcher has it doing (``idle``, ``job``, ``charging``, ``parking``,
    ``moving``, ``lost``, ``unknown``). connection: ``online`` (states heard), ``lost``
    (its liveliness token went away) or ``unknown`` (no state since the start). x, y (m),
    theta (rad): its last pose, None before the first state. battery_percent: the
    dispatcher's estimate, 0..100. job_id: the job of its running order; order_id: the
    order last sent to it. last_state_at: site time (s) of its last state. paused: an
    operator asked it to pause (and not to resume since); reported_paused: what its last
    state said (VDA 5050 ``paused``), None if it said nothing.
    """

    message_type = "AgvStatus"

    serial: str
    mode: str
    connection: Literal["online", "lost", "unknown"]
    x: float | None = None
    y: float | None = None
    theta: float | None = None
    battery_percent: float
    charging: bool = False
    driving: bool = False
    loaded: bool = False
    paused: bool = False
    reported_paused: bool | None = None
    out_of_service: bool = False
    stuck: bool = False
    errors: tuple[str, ...] = ()
    job_id: str | None = None
    pending_job_id: str | None = None
    order_id: str | None = None
    last_state_at: float | None = None
    commands: tuple[AgvCommandRecord, ...] = ()


class AgvListReply(ApiModel):
    """Every AGV of the fleet in site order, at site time ``t`` (s); or an error."""

    message_type = "AgvListReply"

    t: float = 0.0
    agvs: tuple[AgvStatus, ...] = ()
    error: ApiError | None = None

    @model_validator(mode="after")
    def _result_or_error(self) -> Self:
        if self.error is not None and self.agvs:
            raise ValueError("a reply with an error carries no AGVs")
        return self


class AgvStatusReply(ApiModel):
    """One AGV, or an error (``unknown_agv``)."""

    message_type = "AgvStatusReply"

    agv: AgvStatus | None = None
    error: ApiError | None = None

    @model_validator(mode="after")
    def _result_or_error(self) -> Self:
        if (self.agv is None) == (self.error is None):
            raise ValueError("a reply holds either agv or error, not both and not neither")
        return self


class AgvCommand(ApiModel):
    """Do ``command`` with AGV ``agv``; ``by`` says who asked, ``reason`` why."""

    message_type = "AgvCommand"

    agv: _Name
    command: AgvCommandKind
    by: _Name
    reason: Annotated[str, Field(max_length=500)] | None = None


class AgvCommandReply(AgvStatusReply):
    """The AGV after the command, or why it was not carried out."""

    message_type = "AgvCommandReply"
