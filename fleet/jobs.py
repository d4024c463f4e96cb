"""Transport jobs and their lifecycle: the model, the transition table, pure transitions.

A job moves along the progress chain

    QUEUED -> ASSIGNED -> TO_PICKUP -> PICKING -> TO_DROPOFF -> DROPPING -> DONE

and may end early in FAILED or CANCELLED. Until the pickup starts it may be
taken back (ASSIGNED / TO_PICKUP -> QUEUED) or given to another AGV
(ASSIGNED / TO_PICKUP -> ASSIGNED with a different ``agv``).

Recovery is a **state**, not a flag. From the moment the pick action starts
(PICKING) the load may be on the vehicle, so a job in PICKING, TO_DROPOFF or
DROPPING whose AGV is lost goes to RECOVERY (with a reason). A state rather
than a flag because every consumer then gets it right by default: RECOVERY is
open (it is listed, it survives restarts, it is never forgotten) but it is not
assignable, so no dispatch round can silently redo it; and it cannot go back
to QUEUED, so a load once picked up is never fetched a second time under the
same job. It leaves RECOVERY only by a decision:
- TO_DROPOFF or DROPPING: the same AGV came back (its state shows the load)
  and resumes;
- DONE: an operator (or the returning AGV's state) confirms the drop happened;
- FAILED: the load is lost or damaged (reason required);
- CANCELLED: an operator closes the job; the load is handled by hand.
Cancelling a job whose load may be on board (PICKING, TO_DROPOFF, DROPPING)
is illegal: the vehicle must first set it down somewhere, which is a new job.

Times are seconds of site time (the simulator's clock or the site's clock),
never the wall clock of this process; they must not go backwards per job.

Example::

    job = Job.new("job-000001", JobSpec(pickup="roll-store", dropoff="press-1-feed",
                  load=Load(mass_kg=900, type="paper_roll")), at=0.0)
    job = transition(job, JobState.ASSIGNED, at=1.0, agv="agv-1")
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType
from typing import Annotated, Final, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

from fleet.errors import IllegalTransitionError
from fleet.kinds import JobKind

__all__ = [
    "ASSIGNABLE_STATES",
    "DEFAULT_PRIORITY",
    "LOAD_MAY_BE_ON_BOARD",
    "OPEN_STATES",
    "PRIORITY_MAX",
    "TERMINAL_STATES",
    "TRANSITIONS",
    "Job",
    "JobEvent",
    "JobSpec",
    "JobState",
    "Load",
    "apply_transition",
    "forward_path",
    "is_legal",
    "transition",
]


class JobState(StrEnum):
    """Where a job is in its lifecycle."""

    QUEUED = "QUEUED"            # stored, waiting for an AGV
    ASSIGNED = "ASSIGNED"        # an AGV is chosen; the order is being sent
    TO_PICKUP = "TO_PICKUP"      # the AGV accepted the order and drives to the pickup
    PICKING = "PICKING"          # the pick action runs: the load may be on board from here
    TO_DROPOFF = "TO_DROPOFF"    # loaded, driving to the drop-off
    DROPPING = "DROPPING"        # the drop action runs
    DONE = "DONE"
    FAILED = "FAILED"
    CANCELLED = "CANCELLED"
    RECOVERY = "RECOVERY"        # AGV lost with the load possibly on board: needs a decision


_S = JobState

TRANSITIONS: Final[Mapping[JobState, frozenset[JobState]]] = MappingProxyType({
    _S.QUEUED: frozenset({_S.ASSIGNED, _S.CANCELLED, _S.FAILED}),
    _S.ASSIGNED: frozenset({_S.TO_PICKUP, _S.QUEUED, _S.ASSIGNED, _S.CANCELLED, _S.FAILED}),
    _S.TO_PICKUP: frozenset({_S.PICKING, _S.QUEUED, _S.ASSIGNED, _S.CANCELLED, _S.FAILED}),
    _S.PICKING: frozenset({_S.TO_DROPOFF, _S.RECOVERY, _S.FAILED}),
    _S.TO_DROPOFF: frozenset({_S.DROPPING, _S.RECOVERY, _S.FAILED}),
    _S.DROPPING: frozenset({_S.DONE, _S.RECOVERY, _S.FAILED}),
    _S.RECOVERY: frozenset({_S.TO_DROPOFF, _S.DROPPING, _S.DONE, _S.FAILED, _S.CANCELLED}),
    _S.DONE: frozenset(),
    _S.FAILED: frozenset(),
    _S.CANCELLED: frozenset(),
})
"""Legal next states of each state. ASSIGNED -> ASSIGNED is a reassignment."""

TERMINAL_STATES: Final = frozenset({_S.DONE, _S.FAILED, _S.CANCELLED})
OPEN_STATES: Final = frozenset(JobState) - TERMINAL_STATES
ASSIGNABLE_STATES: Final = frozenset({_S.QUEUED, _S.ASSIGNED, _S.TO_PICKUP})
"""States a dispatch round may (re)assign: reassignment is allowed until pickup."""
LOAD_MAY_BE_ON_BOARD: Final = frozenset({_S.PICKING, _S.TO_DROPOFF, _S.DROPPING, _S.RECOVERY})
"""States in which losing the AGV means RECOVERY, never QUEUED."""

_PROGRESS: Final = (_S.QUEUED, _S.ASSIGNED, _S.TO_PICKUP, _S.PICKING, _S.TO_DROPOFF,
                    _S.DROPPING, _S.DONE)
_NEEDS_REASON: Final = frozenset({_S.FAILED, _S.RECOVERY})

_Name = Annotated[str, Field(min_length=1, max_length=128)]
# One priority scale for site files, the job API and the command line: 0..10, higher is more
# urgent.
PRIORITY_MAX = 10
DEFAULT_PRIORITY = 5
_Time = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class Load(BaseModel):
    """What is carried: mass (kg) and a free-form type (``paper_roll``, ``pallet``, ...)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    mass_kg: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    type: Annotated[str, Field(min_length=1, max_length=64)] = "pallet"


class JobSpec(BaseModel):
    """What a client asks for: everything about a job that it chooses.

    ``client_id`` is the client's idempotency key: a second submission with the
    same key is the same job. ``priority`` runs from 0 to 10 (:data:`PRIORITY_MAX`),
    higher is more urgent, :data:`DEFAULT_PRIORITY` when not given (the scale of the
    site file's production plan). ``release_time`` is when the load is ready (s of site time);
    ``deadline`` (s, optional) is when it should be dropped.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    client_id: _Name | None = None
    kind: JobKind = JobKind.GENERIC
    pickup: _Name
    dropoff: _Name
    priority: Annotated[int, Field(ge=0, le=PRIORITY_MAX)] = DEFAULT_PRIORITY
    release_time: _Time = 0.0
    deadline: _Time | None = None
    load: Load

    @model_validator(mode="after")
    def _check_places_and_times(self) -> Self:
        if self.pickup == self.dropoff:
            raise ValueError(f"pickup and dropoff are the same station {self.pickup!r}")
        if self.deadline is not None and self.deadline <= self.release_time:
            raise ValueError(f"deadline {self.deadline} s is not after release_time "
                             f"{self.release_time} s")
        return self

    def spec(self) -> JobSpec:
        """The client-chosen part alone (a :class:`Job` drops its bookkeeping)."""
        return JobSpec.model_validate(self.model_dump(include=set(JobSpec.model_fields)))


class Job(JobSpec):
    """A stored job: the spec plus its id, state and history.

    ``timestamps`` maps each state the job has entered to the last time (s) it
    entered it (a reassigned job re-enters ASSIGNED); the full history is in
    the store's events. ``version`` counts the transitions applied.
    ``attempt`` counts the assignments: with the id it names the VDA 5050
    order sent for the current one (e.g. ``orderId = f"{id}-{attempt}"``), so
    that after a restart an agent's reported orderId tells which assignment
    it is working on, and a stale one (before a reassignment) is recognised.
    ``failure_reason`` is set on entering FAILED or RECOVERY.
    """

    id: _Name
    state: JobState = JobState.QUEUED
    assigned_agv: _Name | None = None
    created_at: _Time
    updated_at: _Time
    timestamps: dict[JobState, float] = Field(default_factory=dict)
    failure_reason: str | None = None
    version: Annotated[int, Field(ge=0)] = 0
    attempt: Annotated[int, Field(ge=0)] = 0

    @classmethod
    def new(cls, job_id: str, spec: JobSpec, *, at: float) -> Job:
        """A freshly submitted job, QUEUED at ``at`` (s)."""
        at = float(at)
        return cls(**spec.model_dump(include=set(JobSpec.model_fields)), id=job_id,
                   created_at=at, updated_at=at, timestamps={JobState.QUEUED: at})

    @property
    def is_open(self) -> bool:
        """Whether the job still needs something to happen (not DONE, FAILED, CANCELLED)."""
        return self.state in OPEN_STATES


@dataclass(frozen=True, slots=True)
class JobEvent:
    """One transition as recorded: ``from_state`` is None for the submission.

    ``agv`` is the AGV the transition concerns (the new one for an assignment,
    the one that lost the job for an unassignment). ``seq`` is the store's
    event number (0 before it is stored), increasing in commit order. ``actor``
    is the person or system that decided the transition (an operator's name on a
    recovery decision); None for the dispatcher's own steps.
    """

    job_id: str
    from_state: JobState | None
    to_state: JobState
    at: float
    agv: str | None = None
    reason: str | None = None
    seq: int = 0
    actor: str | None = None


def is_legal(from_state: JobState, to_state: JobState) -> bool:
    """Whether the table allows ``from_state -> to_state`` (arguments aside)."""
    return to_state in TRANSITIONS[from_state]


def _check(job: Job, to: JobState, at: float, agv: str | None, reason: str | None) -> str:
    """Why the transition is refused, or '' if it is allowed."""
    if not is_legal(job.state, to):
        return ""  # the caller reports the bare pair
    if not math.isfinite(at) or at < job.updated_at:
        return f"time {at} s is before the job's last transition at {job.updated_at} s"
    if to in _NEEDS_REASON and not (reason and reason.strip()):
        return f"entering {to} needs a reason"
    if to is JobState.ASSIGNED:
        if not agv:
            return "an assignment needs an agv"
        if job.state in (JobState.ASSIGNED, JobState.TO_PICKUP) and agv == job.assigned_agv:
            return f"already assigned to {agv!r}; a reassignment needs another agv"
        return "ok"
    if to is JobState.QUEUED:
        return "unassigning takes no agv" if agv is not None else "ok"
    if agv is not None and job.assigned_agv is not None and agv != job.assigned_agv:
        return f"the job is assigned to {job.assigned_agv!r}, not {agv!r}"
    if agv is not None and job.assigned_agv is None:
        return f"the job has no agv; {agv!r} cannot act on it"
    return "ok"


def apply_transition(job: Job, to: JobState, *, at: float, agv: str | None = None,
                     reason: str | None = None,
                     actor: str | None = None) -> tuple[Job, JobEvent]:
    """The job after ``job.state -> to`` at time ``at`` (s), and the event recording it
    (with ``actor``, who decided it, if given).

    ``agv`` is required for ASSIGNED (another AGV than the current one when
    reassigning), forbidden for QUEUED (which clears the assignment), and
    otherwise must be omitted or equal the assigned AGV. ``reason`` is required
    for FAILED and RECOVERY. Raises :class:`IllegalTransitionError`; never
    mutates ``job``.
    """
    to = JobState(to)
    at = float(at)
    verdict = _check(job, to, at, agv, reason)
    if verdict != "ok":
        raise IllegalTransitionError(job.id, job.state, to, verdict)
    if to is JobState.ASSIGNED:
        assigned: str | None = agv
        event_agv = agv
    elif to is JobState.QUEUED:
        assigned = None
        event_agv = job.assigned_agv
    else:
        assigned = job.assigned_agv
        event_agv = job.assigned_agv
    update: dict[str, object] = {
        "state": to,
        "assigned_agv": assigned,
        "updated_at": at,
        "timestamps": {**job.timestamps, to: at},
        "version": job.version + 1,
        "attempt": job.attempt + (to is JobState.ASSIGNED),
    }
    if to in _NEEDS_REASON:
        update["failure_reason"] = reason
    new = job.model_copy(update=update)
    event = JobEvent(job_id=job.id, from_state=job.state, to_state=to, at=at, agv=event_agv,
                     reason=reason, actor=actor)
    return new, event


def transition(job: Job, to: JobState, *, at: float, agv: str | None = None,
               reason: str | None = None) -> Job:
    """:func:`apply_transition` without the event."""
    return apply_transition(job, to, at=at, agv=agv, reason=reason)[0]


def forward_path(from_state: JobState, to_state: JobState) -> tuple[JobState, ...]:
    """The shortest run of forward steps from ``from_state`` to ``to_state`` (excluded, included).

    Forward steps are the progress chain's (never back to QUEUED, never
    through RECOVERY, FAILED or CANCELLED), plus RECOVERY's ways out. Used to
    catch up a job whose vehicle got ahead of the store (a dispatcher restarted
    after the agent finished picking): each step is still recorded as an event.
    Empty when ``from_state == to_state``; raises :class:`ValueError` when
    ``to_state`` cannot be reached forwards.
    """
    if from_state == to_state:
        return ()
    targets = frozenset(_PROGRESS[1:])
    previous: dict[JobState, JobState] = {}
    frontier = deque([from_state])
    while frontier:
        state = frontier.popleft()
        # sorted: one fixed path whatever the set's iteration order
        for nxt in sorted(TRANSITIONS[state] & targets, key=_PROGRESS.index):
            if nxt in previous or nxt in (from_state, state):
                continue
            previous[nxt] = state
            if nxt == to_state:
                path = [nxt]
                while path[-1] != from_state and previous[path[-1]] != from_state:
                    path.append(previous[path[-1]])
                return tuple(reversed(path))
            frontier.append(nxt)
    raise ValueError(f"{to_state} cannot be reached forwards from {from_state}")
