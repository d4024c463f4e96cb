"""The dispatcher's watchdog: lost agents, AGVs that make no progress, ways that stay blocked.

- :func:`agent_lost`: an agent whose liveliness token is gone loses what it held; a job
  not yet picked up goes back to the queue, a job whose load may be on board goes to
  RECOVERY (never lost, never silently redone). A job requeued is no longer the AGV's:
  should the agent come back still running its order, the order is cancelled.
- :func:`watch_progress`, every chore period, for each AGV with a job: no progress (it
  moved less than ``progress_m``, no job transition; dwelling for a pick or drop is
  progress) for ``stuck_after_s`` is flagged once (``stuck_events``); an AGV bound for a
  pickup whose way stays blocked gives its job back (:func:`give_back_blocked`); with
  coordination, one with no route is sent to a refuge
  (:func:`fleet.dispatch.refuges.refuge_if_no_route`).
- :func:`watch_parking`: a way to a parking spot that stays blocked is given up.

Site time in s, distances in m.
"""

from __future__ import annotations

import math

from fleet.dispatch.fleet_state import FleetState
from fleet.dispatch.fleet_view import AgvMode, AgvRecord
from fleet.dispatch.refuges import refuge_if_no_route
from fleet.dispatch.sending import send_cancel
from fleet.jobs import ASSIGNABLE_STATES, LOAD_MAY_BE_ON_BOARD, JobState

__all__ = ["agent_lost", "give_back_blocked", "watch_parking", "watch_progress"]


def agent_lost(fs: FleetState, record: AgvRecord, at: float) -> None:
    """The agent's liveliness token is gone: requeue or flag its jobs, free what it held."""
    serial = record.id
    fs.counters["agents_lost"] += 1
    fs.event(at, "agent_lost", f"{serial} lost", level="warn", agv_id=serial)
    record.mode = AgvMode.LOST
    record.reserved = None
    fs.traffic.forget(serial)
    for job_id in (record.pending_job_id, record.job_id):
        if job_id is None:
            continue
        job = fs.store.get(job_id)
        if job.state in ASSIGNABLE_STATES and job.assigned_agv == serial:
            fs.transition(job_id, JobState.QUEUED, at, reason=f"{serial} lost")
            if record.job_id == job_id:
                # the job is no longer this AGV's: were it to come back running the order,
                # that order is withdrawn (fleet.dispatch.following.withdrawn_order)
                record.order_id, record.order_kind, record.job_id = "", None, None
        elif job.state in LOAD_MAY_BE_ON_BOARD and job.state is not JobState.RECOVERY:
            fs.counters["recoveries"] += 1
            fs.transition(job_id, JobState.RECOVERY, at,
                          reason=f"{serial} lost with the load possibly on board")
    record.pending_job_id = None
    fs.round_needed = True


def watch_progress(fs: FleetState, record: AgvRecord, now: float) -> None:
    """The progress checks of one AGV at site time ``now`` (see the module docstring)."""
    if record.mode is AgvMode.PARKING:
        watch_parking(fs, record, now)
        return
    if record.mode is not AgvMode.JOB or record.pose is None:
        return
    if fs.config.coordination:
        refuge_if_no_route(fs, record, now)
    if give_back_blocked(fs, record, now):
        return
    last = record.progress_pose
    if last is None or math.hypot(record.pose[0] - last[0],
                                  record.pose[1] - last[1]) >= fs.config.progress_m:
        record.progress_pose, record.progress_at = record.pose, now
        record.stuck_flagged = False
        return
    if record.driving is False and record.agent_order_id == record.order_id:
        job = fs.store.get(record.job_id) if record.job_id else None
        if job is not None and job.state in (JobState.PICKING, JobState.DROPPING):
            record.progress_at = now            # dwelling for an action is progress
            return
    if not record.stuck_flagged and now - record.progress_at > fs.config.stuck_after_s:
        record.stuck_flagged = True
        fs.counters["stuck_events"] += 1
        fs.event(now, "stuck", f"{record.id} made no progress for "
                 f"{now - record.progress_at:.0f} s on {record.job_id}", level="warn",
                 agv_id=record.id, job_id=record.job_id)


def give_back_blocked(fs: FleetState, record: AgvRecord, now: float) -> bool:
    """An AGV bound for a pickup whose way has stayed blocked for ``no_route_after_s``
    (the agent reports no route) gives its job back (see
    :attr:`~fleet.dispatch.config.DispatcherConfig.no_route_after_s`), and no job is
    assigned to pick up there for ``blocked_retry_s``; whether it did, or is doing so."""
    limit, since = fs.config.no_route_after_s, record.no_route_since
    if limit is None or since is None or now - since < limit or record.job_id is None:
        return False
    if record.cancel_sent_at >= since:            # given back already: not heard yet
        if now - record.cancel_sent_at > fs.config.resend_after_s:
            send_cancel(fs, record, now)
        return True
    job = fs.store.get(record.job_id)
    if job.state not in (JobState.ASSIGNED, JobState.TO_PICKUP) or record.loaded:
        return False                              # a load on board goes nowhere else
    fs.blocked_until[job.pickup] = now + fs.config.blocked_retry_s
    fs.counters["ways_blocked"] += 1
    fs.event(now, "way_blocked", f"{record.id} has found no way to {job.pickup} for "
             f"{now - since:.0f} s: {job.id} queued again, none sent to "
             f"{job.pickup} for {fs.config.blocked_retry_s:.0f} s", level="warn",
             agv_id=record.id, job_id=job.id)
    send_cancel(fs, record, now)
    record.progress_at = now                      # the cancel is no lack of progress
    return True


def watch_parking(fs: FleetState, record: AgvRecord, now: float) -> None:
    """A way to a parking spot that stays blocked (a person, a pallet, an AGV in the
    way) is given up: progress is the way left (grid travel) falling by
    ``progress_m``, which backing off and coming again does not fake. The AGV, idle
    again, is sent to the nearest spot free then, not this one for ``spot_retry_s``."""
    if record.pose is None or record.reserved is None:
        return
    x, y = record.pose[:2]
    left = fs.travel.distance_m(fs.cell(x, y), fs.cells[record.reserved])
    if not math.isfinite(left):                 # off the travel grid (hugging a wall)
        spot = fs.site.station(record.reserved).pose
        left = math.hypot(spot.x - x, spot.y - y)
    if left < record.best_left_m - fs.config.progress_m:
        record.best_left_m, record.progress_at = left, now
        return
    if (now - record.progress_at > fs.config.stuck_after_s
            and now - record.cancel_sent_at > fs.config.resend_after_s):
        fs.counters["parking_abandoned"] += 1
        fs.event(now, "parking_abandoned", f"{record.id} made no progress to "
                 f"{record.reserved} for {now - record.progress_at:.0f} s: order "
                 "cancelled", level="warn", agv_id=record.id)
        record.given_up[record.reserved] = now
        send_cancel(fs, record, now)
        record.progress_at = now
