"""Operators' decisions on jobs in RECOVERY, and the hold on their AGVs until then.

A job goes to RECOVERY when its AGV was lost (or came back with another story) while the
load may have been on board: nobody knows where the load is. Until an operator has looked,
the AGV that had it takes no new job (:func:`recovery_hold`): a restarted agent reports no
load whatever is on its deck, and a new job would drive a possibly loaded vehicle to a
pickup. The operator says what was found (:class:`RecoveryOutcome`), by name; the decision
is one store transition with the operator as its ``actor``:

- ``delivered``: the load was found (on the AGV or at the drop-off) and delivered -> DONE;
- ``returned``: the load was found and taken back by hand -> CANCELLED (the factory system
  submits a new job if it still wants the transport);
- ``lost``: the load is lost or damaged -> FAILED.

Then the hold is lifted and a round is called for.
"""

from __future__ import annotations

from enum import StrEnum

from fleet.dispatch.fleet_state import FleetState
from fleet.dispatch.sending import send_cancel
from fleet.errors import JobRejected, RejectCode
from fleet.jobs import Job, JobState

__all__ = ["RecoveryOutcome", "recovery_hold", "resolve_recovery"]


class RecoveryOutcome(StrEnum):
    """What the operator found of a job in RECOVERY."""

    DELIVERED = "delivered"   # found and delivered: the job is DONE
    RETURNED = "returned"     # found and taken back by hand: the job is CANCELLED
    LOST = "lost"             # lost or damaged: the job is FAILED


_TARGET = {RecoveryOutcome.DELIVERED: JobState.DONE,
           RecoveryOutcome.RETURNED: JobState.CANCELLED,
           RecoveryOutcome.LOST: JobState.FAILED}


def recovery_hold(fs: FleetState, agv_id: str) -> Job | None:
    """The first job in RECOVERY that ``agv_id`` had, if any: while there is one, the AGV is
    given no new job."""
    for job in fs.store.by_agv(agv_id):
        if job.state is JobState.RECOVERY:
            return job
    return None


def resolve_recovery(fs: FleetState, job_id: str, outcome: RecoveryOutcome | str, *,
                     actor: str, note: str = "", at: float) -> Job:
    """Close a job in RECOVERY as ``actor`` found it, at site time ``at`` (s).

    Raises :class:`~fleet.errors.JobRejected` (``not_in_recovery``) for a job in another
    state and :class:`~fleet.errors.UnknownJobError` for an unknown id; nothing changes then.
    """
    outcome = RecoveryOutcome(outcome)
    job = fs.store.get(job_id)
    if job.state is not JobState.RECOVERY:
        raise JobRejected(RejectCode.NOT_IN_RECOVERY,
                          f"job {job_id} is {job.state}, not RECOVERY: nothing to decide")
    reason = f"recovery: {outcome.value}" + (f" ({note})" if note else "")
    job = fs.store.transition(job_id, _TARGET[outcome], at=at, reason=reason, actor=actor)
    fs.event(at, "recovery", f"{job_id} -> {job.state}: {outcome.value}, decided by {actor}"
             + (f" ({note})" if note else ""), agv_id=job.assigned_agv, job_id=job_id)
    record = fs.agvs.get(job.assigned_agv or "")
    if record is not None and record.job_id == job_id:
        # the AGV still follows that job's order (it came back with it): stop it
        send_cancel(fs, record, at)
    fs.round_needed = True
    return job
