"""Following the agents' VDA 5050 states: what each state tells the dispatcher.

:func:`follow_state` takes one state of a known AGV:

- its pose, battery, load, errors and the order it runs go into the AGV's record
  (:func:`absorb`); an order of ours refused with ``validationError``, ``orderError`` or
  ``orderUpdateError`` gives its job back to the queue (:func:`order_rejected`);
- the first state after a restart or a reconnection settles what the dispatcher and the
  agent disagree on (:func:`resynchronise`);
- the job's order moves the job forward to where the agent is (:func:`follow_job`): pick
  and drop started and finished, the order done, each step written to the store before
  anything acts on it; a failed pick or drop gives the job back, or sends it to RECOVERY
  when its load may be on board;
- an order over (done, failed or cancelled) frees the AGV (:func:`check_order_end`), and
  a free AGV with a pending job gets that job's order.

Restart: a dispatcher built on an existing store binds each open, assigned job to its AGV
(:func:`bind_open_jobs`) and resynchronises from the first state each agent sends: an
agent working on the job's order (``{jobId}-{attempt}``) moves the job forward to where the
agent is; an ASSIGNED job whose order the agent never got is sent again; a job whose load
may be on board but whose AGV reports another order goes to RECOVERY.

An agent that comes back (restarted, reconnected, or lost and back) running an order the
dispatcher no longer gives it, say a job's earlier attempt whose job went to another AGV
meanwhile, gets a ``cancelOrder``; if it reports that order's load picked, the job goes to
RECOVERY and the AGV sent to pick it up instead is stopped (:func:`withdrawn_order`): one
load is never carried for one job by two AGVs.

Site time in s.
"""

from __future__ import annotations

from fleet.dispatch.fleet_state import FleetState
from fleet.dispatch.fleet_view import AgvMode, AgvRecord, OrderKind, agent_is_free
from fleet.dispatch.order_factory import job_order_id
from fleet.dispatch.recovery import recovery_hold
from fleet.dispatch.sending import send_cancel, send_pending
from fleet.errors import UnknownJobError
from fleet.jobs import ASSIGNABLE_STATES, LOAD_MAY_BE_ON_BOARD, Job, JobState
from fleet.protocol.vda5050 import ActionStatus, State

__all__ = ["absorb", "action_failed", "bind_open_jobs", "check_order_end", "follow_job",
           "follow_state", "order_rejected", "resynchronise", "withdrawn_order"]

# errorTypes with which an agent refuses an order (fleet.protocol.order_rules.ErrorType)
_REJECTIONS = frozenset({"validationError", "orderError", "orderUpdateError"})
_NO_ROUTE = "noRouteError"      # the agent's planner finds no way to the node it drives to
_RUNNING = frozenset({ActionStatus.INITIALIZING, ActionStatus.RUNNING, ActionStatus.PAUSED})
# a job's states on its way, in order: a state only ever moves a job forward along them
_ORDER = (JobState.QUEUED, JobState.ASSIGNED, JobState.TO_PICKUP, JobState.PICKING,
          JobState.TO_DROPOFF, JobState.DROPPING, JobState.DONE)


def follow_state(fs: FleetState, record: AgvRecord, state: State, at: float) -> None:
    """One state of the AGV of ``record`` at site time ``at`` (see the module docstring)."""
    came_back = record.mode in (AgvMode.LOST, AgvMode.UNKNOWN)
    absorb(fs, record, state, at)
    if came_back:
        resynchronise(fs, record, state, at)
    if record.order_kind is OrderKind.JOB and record.job_id is not None:
        follow_job(fs, record, state, at)
    check_order_end(fs, record, state, at)
    if record.agent_free and record.pending_job_id is not None:
        send_pending(fs, record, at)


def absorb(fs: FleetState, record: AgvRecord, state: State, at: float) -> None:
    """The state's facts into the record; how long our order has had no route; an order
    of ours the agent refused."""
    pos = state.agv_position
    if pos is not None and pos.position_initialized:
        record.pose = (pos.x, pos.y, pos.theta)
    record.energy_wh = fs.energy.from_percent(state.battery_state.battery_charge)
    record.charging = state.battery_state.charging
    record.driving = state.driving
    record.loaded = bool(state.loads)
    record.agent_order_id = state.order_id
    record.agent_free = agent_is_free(state)
    record.last_state_at = at
    record.errors = tuple(e.error_type for e in state.errors)
    record.reported_paused = state.paused
    if record.order_id and state.order_id == record.order_id and _NO_ROUTE in record.errors:
        if record.no_route_since is None:
            record.no_route_since = at
    else:
        record.no_route_since = None
    if record.order_id and state.order_id == record.order_id:
        for err in state.errors:
            refs = {r.reference_key: r.reference_value for r in err.error_references or ()}
            if err.error_type in _REJECTIONS and refs.get("orderId") == record.order_id:
                order_rejected(fs, record, err.error_description or err.error_type, at)
                break
        else:
            record.rejections = 0           # it runs our order: it takes orders again


def resynchronise(fs: FleetState, record: AgvRecord, state: State, at: float) -> None:
    """First state after a restart or a reconnection: agree with the agent."""
    fs.event(at, "recovery", f"{record.id} resynchronised (reports order "
             f"{state.order_id or 'none'})", agv_id=record.id)
    record.mode = AgvMode.IDLE if record.agent_free else AgvMode.MOVING
    ours = False
    for job in fs.store.by_agv(record.id):
        expected = job_order_id(job)
        if state.order_id == expected and job.state is not JobState.QUEUED:
            record.order_id, record.order_kind, record.job_id = expected, OrderKind.JOB, job.id
            record.mode = AgvMode.JOB
            ours = True
            if job.state is JobState.RECOVERY:
                fs.event(at, "recovery", f"{job.id} resumes on {record.id}",
                         agv_id=record.id, job_id=job.id)
        elif job.state is JobState.ASSIGNED:
            record.pending_job_id = job.id      # never reached the agent: send again
        elif job.state in LOAD_MAY_BE_ON_BOARD and job.state is not JobState.RECOVERY:
            fs.counters["recoveries"] += 1
            fs.transition(job.id, JobState.RECOVERY, at,
                          reason=f"{record.id} reports order {state.order_id!r}, "
                                 f"not {expected!r}")
        elif job.state is JobState.TO_PICKUP:
            fs.transition(job.id, JobState.QUEUED, at,
                          reason=f"{record.id} no longer runs its order")
    if not ours and state.order_id and not (
            record.order_kind not in (None, OrderKind.JOB) and state.order_id == record.order_id):
        # an order of a previous life or of a job since given to another: it is not the
        # AGV's any more, whatever the record last said
        record.order_id, record.order_kind, record.job_id = "", None, None
        withdrawn_order(fs, record, state, at)
    if record.mode is AgvMode.MOVING and not record.order_id:
        # an order of a previous life, or of a job since given to another: stop it
        fs.event(at, "recovery", f"{record.id} runs order {state.order_id or '(none)'}, "
                 "not one of ours: cancelled", level="warn", agv_id=record.id)
        send_cancel(fs, record, at)
    if not ours and record.order_kind is OrderKind.JOB and state.order_id != record.order_id:
        # the job order the record last knew is not running any more (a restarted agent):
        # the record must not go on naming it as the AGV's
        record.order_id, record.order_kind, record.job_id = "", None, None
    held = recovery_hold(fs, record.id)
    if held is not None and not ours:
        fs.event(at, "recovery", f"{record.id} is held: {held.id} is in RECOVERY "
                 f"({held.failure_reason}); it gets no job until an operator decides "
                 f"(agvfleet job recover {held.id} delivered|returned|lost --by NAME)",
                 level="warn", agv_id=record.id, job_id=held.id)
    if record.mode is AgvMode.IDLE:
        record.idle_since = at
    fs.round_needed = True


def withdrawn_order(fs: FleetState, record: AgvRecord, state: State, at: float) -> None:
    """The AGV reports an order of a job it no longer has (its job went to another AGV while
    it was lost, or the dispatcher restarted since): if the order's pick has started, a
    load is on board, or the order's drop is done, that job's load is with this AGV or was
    delivered by it, so the job goes to RECOVERY (see
    :meth:`~fleet.dispatch.store.JobStore.load_taken`) and an AGV now sent to pick it up
    is stopped; never done twice. The caller stops the order itself."""
    job_id, _, attempt = state.order_id.rpartition("-")
    if not job_id or not attempt.isdigit():
        return                                  # not a job's order (charge, park, move)
    try:
        job = fs.store.get(job_id)
    except UnknownJobError:
        return
    statuses = {a.action_id: a.action_status for a in state.action_states}
    pick = statuses.get(f"{state.order_id}:pick")
    delivered = statuses.get(f"{state.order_id}:drop") is ActionStatus.FINISHED
    carrying = bool(state.loads) or pick in _RUNNING or (
        pick is ActionStatus.FINISHED and not delivered)
    if not (carrying or delivered):
        return                                  # nothing picked: the job goes on as it is
    if not job.is_open:
        if carrying:
            fs.event(at, "recovery", f"{record.id} carries a load on {state.order_id}, "
                     f"but {job.id} is {job.state}", level="warn", agv_id=record.id,
                     job_id=job.id)
        return
    if job.state is JobState.RECOVERY:
        return
    other = fs.agvs.get(job.assigned_agv or "")
    before_pickup = job.state in (JobState.QUEUED, JobState.ASSIGNED, JobState.TO_PICKUP)
    fs.counters["recoveries"] += 1
    reason = f"{record.id} came back with order {state.order_id} and its load picked"
    job = fs.store.load_taken(job.id, record.id, at=at, reason=reason)
    fs.event(at, "job_transition", f"{job.id} -> {job.state} ({reason})", level="warn",
             agv_id=record.id, job_id=job.id)
    if other is not None and other is not record and before_pickup:
        if other.pending_job_id == job.id:
            other.pending_job_id = None
        if other.job_id == job.id:
            send_cancel(fs, other, at)          # nothing left to pick up
    if record.pending_job_id == job.id:
        record.pending_job_id = None


def follow_job(fs: FleetState, record: AgvRecord, state: State, at: float) -> None:
    """Move the AGV's job forward to where its order's pick and drop actions are (every
    step stored); a failed action ends the attempt (:func:`action_failed`)."""
    job_id = record.job_id
    assert job_id is not None
    if state.order_id != record.order_id:
        return
    job = fs.store.get(job_id)
    if not job.is_open or job.assigned_agv != record.id:
        return
    statuses = {a.action_id: a.action_status for a in state.action_states}
    pick = statuses.get(f"{record.order_id}:pick")
    drop = statuses.get(f"{record.order_id}:drop")
    if pick is ActionStatus.FAILED or drop is ActionStatus.FAILED:
        action_failed(fs, record, job, "pick" if pick is ActionStatus.FAILED else "drop", at)
        return
    if drop is ActionStatus.FINISHED:
        target = JobState.DONE
    elif drop in _RUNNING:
        target = JobState.DROPPING
    elif pick is ActionStatus.FINISHED:
        target = JobState.TO_DROPOFF
    elif pick in _RUNNING:
        target = JobState.PICKING
    else:
        target = JobState.TO_PICKUP
    if job.state is JobState.RECOVERY or _ORDER.index(target) > _ORDER.index(job.state):
        if job.state is JobState.RECOVERY and target in (JobState.TO_PICKUP,
                                                          JobState.PICKING):
            return                          # only a loaded AGV resumes a recovery
        fs.store.advance_to(job_id, target, at=at, agv=record.id)
        record.progress_at, record.stuck_flagged = at, False
        fs.event(at, "job_transition", f"{job_id} {job.state} -> {target}",
                 agv_id=record.id, job_id=job_id)


def action_failed(fs: FleetState, record: AgvRecord, job: Job, which: str, at: float) -> None:
    """A failed pick or drop (``which``): the job goes back to the queue before its pickup,
    to RECOVERY after."""
    if job.state in (JobState.ASSIGNED, JobState.TO_PICKUP):
        fs.transition(job.id, JobState.QUEUED, at, reason=f"{which} failed on {record.id}")
    elif job.state in LOAD_MAY_BE_ON_BOARD and job.state is not JobState.RECOVERY:
        fs.counters["recoveries"] += 1
        fs.transition(job.id, JobState.RECOVERY, at, reason=f"{which} failed on {record.id}")
    fs.round_needed = True


def order_rejected(fs: FleetState, record: AgvRecord, why: str, at: float) -> None:
    """The agent refused our order: its job back to the queue, the AGV idle and given no
    job for a while (``rejection_hold_s``, doubled with each rejection in a row)."""
    fs.counters["orders_rejected"] += 1
    record.refused_until = at + fs.config.rejection_hold_s * 2 ** min(record.rejections, 5)
    record.rejections += 1
    fs.event(at, "order_rejected", f"{record.id} rejected {record.order_id}: {why}",
             level="warn", agv_id=record.id)
    if record.order_kind is OrderKind.JOB and record.job_id is not None:
        job = fs.store.get(record.job_id)
        if job.state in ASSIGNABLE_STATES and job.assigned_agv == record.id:
            fs.transition(job.id, JobState.QUEUED, at,
                          reason=f"{record.id} rejected the order: {why}")
    record.order_id, record.order_kind, record.job_id, record.reserved = "", None, None, None
    record.mode = AgvMode.IDLE
    record.idle_since = at
    fs.round_needed = True


def check_order_end(fs: FleetState, record: AgvRecord, state: State, at: float) -> None:
    """Our order is over (done, failed or cancelled): the AGV is free for the next."""
    if not record.agent_free or record.mode in (AgvMode.IDLE, AgvMode.UNKNOWN):
        return
    ours = state.order_id == record.order_id
    if not ours and at - record.order_sent_at < fs.config.resend_after_s:
        return                                  # our order is still on its way
    if record.mode is AgvMode.CHARGING and ours and record.charging:
        return                                  # arrived and charging: stays put
    if record.order_kind is OrderKind.JOB and record.job_id is not None:
        job = fs.store.get(record.job_id)
        if job.is_open and job.assigned_agv == record.id and ours:
            if job.state in (JobState.ASSIGNED, JobState.TO_PICKUP):
                fs.transition(job.id, JobState.QUEUED, at,
                              reason=f"{record.id} ended its order before the pickup")
            elif job.state is not JobState.RECOVERY:
                fs.counters["recoveries"] += 1
                fs.transition(job.id, JobState.RECOVERY, at,
                              reason=f"{record.id} ended its order with the job "
                                     f"{job.state}")
        elif job.is_open and job.assigned_agv == record.id and not ours:
            return                              # resend handles it
    record.mode = AgvMode.IDLE
    record.order_kind, record.job_id, record.reserved = None, None, None
    record.idle_since = at
    fs.round_needed = True


def bind_open_jobs(fs: FleetState) -> None:
    """Bind each open, assigned job of the store to its AGV (a dispatcher starting on an
    existing store); the agents' first states settle the rest (:func:`resynchronise`)."""
    for job in fs.store.open_jobs():
        if job.assigned_agv is None:
            continue
        record = fs.agvs.get(job.assigned_agv)
        if record is None:
            fs.event(fs.now, "recovery", f"{job.id} is assigned to unknown AGV "
                     f"{job.assigned_agv}", level="warn", job_id=job.id)
            continue
        if job.state is JobState.ASSIGNED:
            record.pending_job_id = job.id
        else:
            record.job_id, record.order_kind = job.id, OrderKind.JOB
            record.order_id = job_order_id(job)
