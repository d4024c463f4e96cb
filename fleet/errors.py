"""Errors the dispatcher core raises: each names what was wrong and where.

``RejectCode`` is the vocabulary of job rejections shared with the job API
(``fleet/protocol/jobs_api.py``): a rejection on the wire carries one of these
codes and the human-readable reason.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

__all__ = [
    "AgvCommandRejected",
    "FleetError",
    "IllegalTransitionError",
    "JobRejected",
    "RejectCode",
    "StoreError",
    "UnknownJobError",
]


class RejectCode(StrEnum):
    """Why a job was refused (at submission, or later when the fleet changes)."""

    INVALID_JOB = "invalid_job"                  # malformed fields, pickup == dropoff, ...
    UNKNOWN_STATION = "unknown_station"          # a station name the site does not have
    UNREACHABLE_STATION = "unreachable_station"  # no path over the grid between the stations
    NO_CAPABLE_AGV = "no_capable_agv"            # too heavy for every AGV, or no battery suffices
    CLIENT_ID_CONFLICT = "client_id_conflict"    # same client_id, different job contents
    UNKNOWN_JOB = "unknown_job"                  # status / cancel of an id never stored
    NOT_CANCELLABLE = "not_cancellable"          # the load is already on board, or job is over
    NOT_IN_RECOVERY = "not_in_recovery"          # a recovery decision on a job not in RECOVERY


class FleetError(Exception):
    """Base class of every error the fleet package raises on purpose."""


class JobRejected(FleetError, ValueError):  # noqa: N818 - a verdict, the name the API uses
    """A job the dispatcher will not take, with a machine-readable code.

    Example: ``raise JobRejected(RejectCode.UNKNOWN_STATION, "no station 'press-9'")``.
    """

    def __init__(self, code: RejectCode | str, reason: str) -> None:
        self.code = RejectCode(code)
        self.reason = reason
        super().__init__(f"{self.code.value}: {reason}")


class AgvCommandRejected(FleetError, ValueError):  # noqa: N818 - a verdict, like JobRejected
    """An operator's command for one AGV that the dispatcher will not carry out: ``code``
    is ``unknown_agv`` (no such AGV in the fleet) or ``command_refused`` (the AGV cannot do
    it now: lost, busy, already out of service...), ``reason`` says why.

    Example: ``raise AgvCommandRejected("command_refused", "agv03 is lost")``.
    """

    CODES = frozenset({"unknown_agv", "command_refused"})

    def __init__(self, code: str, reason: str) -> None:
        if code not in self.CODES:
            raise ValueError(f"AgvCommandRejected code must be one of {sorted(self.CODES)}")
        self.code = code
        self.reason = reason
        super().__init__(f"{code}: {reason}")


class IllegalTransitionError(FleetError, ValueError):
    """A lifecycle transition the job state machine does not allow.

    Attributes ``job_id``, ``from_state`` and ``to_state`` name the attempt;
    ``detail`` says why when the pair itself is legal but its arguments are not
    (a missing AGV, a reassignment to the same AGV, a missing reason).
    """

    def __init__(self, job_id: str, from_state: str, to_state: str, detail: str = "") -> None:
        self.job_id = job_id
        self.from_state = str(from_state)
        self.to_state = str(to_state)
        self.detail = detail
        text = f"job {job_id!r}: illegal transition {self.from_state} -> {self.to_state}"
        super().__init__(f"{text}: {detail}" if detail else text)


class UnknownJobError(FleetError, KeyError):
    """A job id that the store does not hold."""

    def __init__(self, job_id: str, where: str = "") -> None:
        self.job_id = job_id
        super().__init__(f"no job {job_id!r}" + (f" in {where}" if where else ""))

    def __str__(self) -> str:
        # KeyError's str() quotes its argument; keep the plain sentence
        return str(self.args[0])


class StoreError(FleetError):
    """The job store file cannot be used: corrupt, foreign, or of an unknown schema.

    The message starts with the file's path.
    """

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = str(path)
        self.reason = message
        super().__init__(f"{self.path}: {message}")
