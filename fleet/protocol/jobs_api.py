"""The job API on ``fleet/{site}/jobs/...``: requests and replies, JSON, snake_case.

=============================  ==============  ===================
key                            request         reply
=============================  ==============  ===================
``fleet/{site}/jobs/submit``   JobSubmit       JobSubmitReply
``fleet/{site}/jobs/{jobId}``  (empty)         JobStatusReply
``fleet/{site}/jobs/cancel``   JobCancel       JobCancelReply
``fleet/{site}/jobs/list``     JobList         JobListReply
=============================  ==============  ===================

``fleet/{site}/jobs/{jobId}`` also carries a :class:`JobStatus` published on every
change of that job.

The request and status models *are* the dispatcher's models with the wire codec:
:class:`JobSubmit` is a :class:`fleet.jobs.JobSpec` and :class:`JobStatus` a
:class:`fleet.jobs.Job`, so a parsed submission goes to ``JobStore.submit`` as it is
and a stored job is published with ``JobStatus.from_job(job).to_json()``. Times are
seconds (float) of site time; masses in kg.

Every reply holds either its result or an :class:`ApiError`: a stable ``code``
(:class:`ApiErrorCode`, the dispatcher's :class:`fleet.errors.RejectCode` values plus
``invalid_message``, ``illegal_transition`` and ``internal_error``), a ``message``
that says what was wrong, and the ``field`` at fault when there is one.
:func:`api_error` turns the fleet's exceptions into that.

A repeated submission with a ``client_id`` already stored is not an error: the reply
carries the existing ``job_id`` with ``duplicate: true``. The same ``client_id`` with
different contents is ``client_id_conflict``.

Example::

    request = JobSubmit.from_json(query.payload)          # ProtocolError if malformed
    submission = store.submit(request, at=clock())
    reply = JobSubmitReply(job_id=submission.job.id, duplicate=submission.duplicate)
"""

from __future__ import annotations

import unicodedata
from enum import StrEnum
from typing import Annotated, Literal, Self

from pydantic import Field, model_validator

from fleet.errors import (
    AgvCommandRejected,
    IllegalTransitionError,
    JobRejected,
    StoreError,
    UnknownJobError,
)
from fleet.jobs import Job, JobSpec, JobState
from fleet.protocol.errors import ProtocolError
from fleet.protocol.wire import ApiModel

__all__ = [
    "MAX_LIST_LIMIT",
    "ApiError",
    "ApiErrorCode",
    "JobCancel",
    "JobCancelReply",
    "JobList",
    "JobListReply",
    "JobRecover",
    "JobRecoverReply",
    "JobStatus",
    "JobStatusReply",
    "JobSubmit",
    "JobSubmitReply",
    "api_error",
    "unprintable",
]

# Unicode categories that act on a line rather than show: controls (Cc), formats (Cf, the
# bidirectional overrides among them), line and paragraph separators, lone surrogates
_UNPRINTABLE = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})

MAX_LIST_LIMIT = 1000
"""Most jobs one JobListReply carries (keeps a reply well under the payload limit)."""


class ApiErrorCode(StrEnum):
    """Why a request failed. The first eight are :class:`fleet.errors.RejectCode`'s values."""

    INVALID_JOB = "invalid_job"                  # the dispatcher refuses the job's contents
    UNKNOWN_STATION = "unknown_station"          # a station the site does not have
    UNREACHABLE_STATION = "unreachable_station"  # no path between the stations
    NO_CAPABLE_AGV = "no_capable_agv"            # no AGV can carry the load
    CLIENT_ID_CONFLICT = "client_id_conflict"    # same client_id, different contents
    UNKNOWN_JOB = "unknown_job"                  # no job with that id
    NOT_CANCELLABLE = "not_cancellable"          # load on board, or the job is over
    NOT_IN_RECOVERY = "not_in_recovery"          # a recovery decision on another state
    INVALID_MESSAGE = "invalid_message"          # the request is not a valid message
    ILLEGAL_TRANSITION = "illegal_transition"    # the lifecycle does not allow it
    INTERNAL_ERROR = "internal_error"            # the dispatcher failed; retry later
    UNKNOWN_AGV = "unknown_agv"                  # no AGV with that serial number
    COMMAND_REFUSED = "command_refused"          # the AGV cannot carry out the command now


class ApiError(ApiModel):
    """A failed request: a stable code, what was wrong, and the field at fault."""

    message_type = "ApiError"

    code: ApiErrorCode
    message: Annotated[str, Field(min_length=1)]
    field: str | None = None


def api_error(exc: Exception) -> ApiError:
    """The ApiError for a fleet exception; anything unexpected is ``internal_error``.

    Example: ``except JobRejected as exc: reply = JobSubmitReply(error=api_error(exc))``.
    """
    if isinstance(exc, JobRejected):
        return ApiError(code=ApiErrorCode(exc.code.value), message=exc.reason)
    if isinstance(exc, AgvCommandRejected):
        return ApiError(code=ApiErrorCode(exc.code), message=exc.reason, field="agv"
                        if exc.code == "unknown_agv" else None)
    if isinstance(exc, ProtocolError):
        return ApiError(
            code=ApiErrorCode.INVALID_MESSAGE, message=str(exc), field=exc.field or None
        )
    if isinstance(exc, UnknownJobError):
        # the bare id: where the store lives is the dispatcher's business, not the client's
        return ApiError(code=ApiErrorCode.UNKNOWN_JOB, message=f"no job {exc.job_id!r}")
    if isinstance(exc, IllegalTransitionError):
        return ApiError(code=ApiErrorCode.ILLEGAL_TRANSITION, message=str(exc))
    if isinstance(exc, StoreError):
        return ApiError(code=ApiErrorCode.INTERNAL_ERROR,
                        message="the job store failed (the dispatcher's log says why)")
    return ApiError(
        code=ApiErrorCode.INTERNAL_ERROR, message=f"{type(exc).__name__}: {exc}"[:500]
    )


def unprintable(text: str) -> str | None:
    """The first character of ``text`` that would change a log line or a display rather
    than show (a control character such as a newline or NUL, a format character such as a
    bidirectional override, a line or paragraph separator), written as an escape; None if
    there is none."""
    for char in text:
        if unicodedata.category(char) in _UNPRINTABLE:
            return char.encode("unicode_escape").decode("ascii")
    return None


def _one_of(result: object, error: ApiError | None, what: str) -> None:
    if (result is None) == (error is None):
        raise ValueError(f"a reply holds either {what} or error, not both and not neither")


# -- submit ---------------------------------------------------------------------------------


class JobSubmit(ApiModel, JobSpec):
    """A new job: ``client_id`` (idempotency key), ``kind``, ``pickup`` and ``dropoff``
    station names, ``priority`` 0..10 (higher is more urgent, default 5, the site file's
    scale), ``release_time`` and ``deadline`` (s of site time), ``load`` (``mass_kg``,
    ``type``). Pickup and dropoff must differ; the deadline must be after the release time.
    The dispatcher also refuses names holding a control or format character (a newline,
    NUL, a bidirectional override: see :func:`unprintable`), a release time too far ahead
    and a deadline already past (:func:`fleet.dispatch.admission.check_submission`)."""

    message_type = "JobSubmit"


class JobSubmitReply(ApiModel):
    """The new (or, with ``duplicate``, the already stored) job's id, or an error."""

    message_type = "JobSubmitReply"

    job_id: str | None = None
    duplicate: bool = False
    error: ApiError | None = None

    @model_validator(mode="after")
    def _result_or_error(self) -> Self:
        _one_of(self.job_id, self.error, "job_id")
        return self


# -- status ---------------------------------------------------------------------------------


class JobStatus(ApiModel, Job):
    """A job as stored: its spec, ``id``, ``state``, ``assigned_agv``, times (s) and
    ``failure_reason``; published on ``fleet/{site}/jobs/{jobId}`` on every change."""

    message_type = "JobStatus"

    @classmethod
    def from_job(cls, job: Job) -> JobStatus:
        """The wire form of a stored job."""
        return cls.model_validate(job.model_dump())


class _JobReply(ApiModel):
    job: JobStatus | None = None
    error: ApiError | None = None

    @model_validator(mode="after")
    def _result_or_error(self) -> Self:
        _one_of(self.job, self.error, "job")
        return self


class JobStatusReply(_JobReply):
    """Answer to a query on ``fleet/{site}/jobs/{jobId}``: the job, or an error."""

    message_type = "JobStatusReply"


# -- cancel ---------------------------------------------------------------------------------


class JobCancel(ApiModel):
    """Cancel job ``job_id``; ``reason`` is recorded with the transition."""

    message_type = "JobCancel"

    job_id: Annotated[str, Field(min_length=1, max_length=128)]
    reason: Annotated[str, Field(max_length=500)] | None = None


class JobCancelReply(_JobReply):
    """The job after the cancellation, or why it was not cancelled."""

    message_type = "JobCancelReply"

    job_id: str


# -- recovery decisions ---------------------------------------------------------------------


class JobRecover(ApiModel):
    """An operator's decision on job ``job_id`` in RECOVERY: ``outcome`` is what was found
    (``delivered``: DONE, ``returned``: taken back by hand, CANCELLED; ``lost``: FAILED),
    ``by`` who decided (recorded with the transition), ``note`` what they saw."""

    message_type = "JobRecover"

    job_id: Annotated[str, Field(min_length=1, max_length=128)]
    outcome: Literal["delivered", "returned", "lost"]
    by: Annotated[str, Field(min_length=1, max_length=64)]
    note: Annotated[str, Field(max_length=500)] | None = None

    @model_validator(mode="after")
    def _printable(self) -> Self:
        for name, text in (("by", self.by), ("note", self.note or "")):
            bad = unprintable(text)
            if bad is not None:
                raise ValueError(f"{name} holds the control or format character {bad}")
        return self


class JobRecoverReply(_JobReply):
    """The job after the decision, or why none was taken."""

    message_type = "JobRecoverReply"

    job_id: str


# -- list -----------------------------------------------------------------------------------


class JobList(ApiModel):
    """Which jobs to list: ``states`` (None: all), one ``agv``'s only, those picking up or
    dropping off at ``station`` only, those created at or after ``since`` (s of site time)
    only; at most ``limit``.

    An empty payload is a JobList with the defaults.
    """

    message_type = "JobList"

    states: tuple[JobState, ...] | None = None
    agv: Annotated[str, Field(min_length=1, max_length=128)] | None = None
    station: Annotated[str, Field(min_length=1, max_length=128)] | None = None
    since: Annotated[float, Field(allow_inf_nan=False)] | None = None
    limit: Annotated[int, Field(ge=1, le=MAX_LIST_LIMIT)] = 100

    @classmethod
    def from_json(cls, payload: bytes | bytearray | memoryview | str) -> Self:
        """As :meth:`ApiModel.from_json`, with an empty payload meaning the defaults."""
        if not (payload.strip() if isinstance(payload, str) else bytes(payload).strip()):
            return cls()
        return super().from_json(payload)


class JobListReply(ApiModel):
    """The jobs that match, oldest first; ``total`` counts all matches before ``limit``."""

    message_type = "JobListReply"

    jobs: tuple[JobStatus, ...] = ()
    total: Annotated[int, Field(ge=0)] = 0
    error: ApiError | None = None

    @model_validator(mode="after")
    def _result_or_error(self) -> Self:
        if self.error is not None and self.jobs:
            raise ValueError("a reply with an error carries no jobs")
        if self.total < len(self.jobs):
            raise ValueError(f"total {self.total} is less than the {len(self.jobs)} jobs listed")
        return self
