"""The dispatch round: open jobs to available and soon-free AGVs.

A round takes the queued jobs released within ``lookahead_s`` (less those whose pickup
is blocked for now) and the AGVs' pending jobs, keeps at most one per free pickup station
and ``dropoff_queue`` per drop-off station (:func:`one_per_station`), and solves the
assignment (Hungarian or greedy, :mod:`fleet.dispatch.assignment`) over the AGVs that can
take a job now or right after their current drop (:func:`snapshot`).

Reassignment is allowed until pickup: a job given to a soon-free AGV waits as that AGV's
pending job, and a later round may move it to an AGV free sooner. Keeping a pending job
on its AGV earns ``stickiness_s``, so that it moves only for a real gain. An AGV driving
to a parking spot is pre-empted (cancelOrder, then the job's order once it is free).

Site time in s.
"""

from __future__ import annotations

import math
from dataclasses import replace

from fleet.dispatch.assignment import (
    AgvSnapshot,
    OpenJob,
    Policy,
    build_costs,
    greedy,
    hungarian,
)
from fleet.dispatch.fleet_state import FleetState
from fleet.dispatch.fleet_view import AgvMode, AgvRecord
from fleet.dispatch.recovery import recovery_hold
from fleet.dispatch.sending import send_cancel, send_pending
from fleet.jobs import Job, JobState

__all__ = ["one_per_station", "run_round", "snapshot", "urgency"]


def run_round(fs: FleetState, now: float) -> None:
    """One dispatch round at site time ``now`` (s): assignments stored, orders sent to
    AGVs free for them, parking AGVs pre-empted."""
    fs.last_round = now
    fs.round_needed = False
    fs.counters["rounds"] += 1
    horizon = now + fs.config.lookahead_s
    pending = {r.pending_job_id: r.id for r in fs.agvs.values()
               if r.pending_job_id is not None}
    jobs = [j for j in fs.store.by_state(JobState.QUEUED) if j.release_time <= horizon
            and fs.blocked_until.get(j.pickup, -math.inf) <= now]
    jobs += [fs.store.get(job_id) for job_id in pending]
    if fs.config.one_per_station:
        jobs = one_per_station(fs, jobs, pending)
    # one query for the round, not one per AGV: the AGVs a job in RECOVERY holds
    held = frozenset(j.assigned_agv for j in fs.store.by_state(JobState.RECOVERY)
                     if j.assigned_agv is not None)
    snapshots = [s for r in fs.agvs.values()
                 if (s := snapshot(fs, r, now, held=held)) is not None]
    if not jobs or not snapshots:
        return
    open_jobs = [OpenJob.from_job(j, fs.cells) for j in jobs]
    table = build_costs(snapshots, open_jobs, fs.travel, now=now, energy=fs.energy,
                        chargers=[fs.cells[c.name] for c in fs.chargers],
                        weights=fs.config.weights)
    # keeping a pending job on its AGV earns a bonus: reassign only for a real gain
    cost = table.cost.copy()
    rows = {a: i for i, a in enumerate(table.agv_ids)}
    for k, job_id in enumerate(table.job_ids):
        owner = pending.get(job_id)
        if owner in rows and math.isfinite(cost[rows[owner], k]):
            cost[rows[owner], k] -= fs.config.stickiness_s
    table = replace(table, cost=cost)
    solver = hungarian if Policy(fs.config.policy) is Policy.HUNGARIAN else greedy
    given = {a.agv_id: a.job_id for a in solver(table)}
    # a pending job stays put unless the round gives it, or its AGV, to another
    for agv_id, job_id in sorted(given.items()):
        record = fs.agvs[agv_id]
        previous_owner = pending.get(job_id)
        if previous_owner == agv_id:
            continue
        if record.pending_job_id is not None:    # its old pending job goes back
            fs.transition(record.pending_job_id, JobState.QUEUED, now,
                          reason=f"{agv_id} took {job_id} instead")
            record.pending_job_id = None
        if previous_owner is not None:
            fs.agvs[previous_owner].pending_job_id = None
            fs.counters["reassignments"] += 1
        fs.transition(job_id, JobState.ASSIGNED, now, agv=agv_id)
        fs.counters["assignments"] += 1
        fs.event(now, "assignment", f"{job_id} -> {agv_id}", agv_id=agv_id, job_id=job_id)
        record.pending_job_id = job_id
        if record.mode is AgvMode.PARKING:
            send_cancel(fs, record, now)         # pre-empt: the job's order follows
        elif record.mode is AgvMode.IDLE and record.agent_free:
            send_pending(fs, record, now)


def one_per_station(fs: FleetState, jobs: list[Job], pending: dict[str, str]) -> list[Job]:
    """The round's jobs (in their order) less those whose pickup station is taken (see
    :attr:`~fleet.dispatch.config.DispatcherConfig.one_per_station`) by an AGV driving a
    job there, and those whose drop-off station has ``dropoff_queue`` AGVs bound for it
    already; of several jobs for one free station, the pending ones (their AGVs are about
    to drive there), else the most urgent (:func:`urgency`). ``pending`` maps each
    pending job's id to its AGV."""
    busy: set[str] = set()
    bound: dict[str, int] = {}
    for record in fs.agvs.values():
        if record.mode is not AgvMode.JOB or record.job_id is None:
            continue
        job = fs.store.get(record.job_id)
        if job.state in (JobState.TO_DROPOFF, JobState.DROPPING):
            busy.add(job.dropoff)
        elif job.state in (JobState.ASSIGNED, JobState.TO_PICKUP, JobState.PICKING):
            busy.add(job.pickup)
            # it takes the station's dock first: one more in the queue before it
            bound[job.pickup] = bound.get(job.pickup, 0) + 1
        if job.is_open:
            bound[job.dropoff] = bound.get(job.dropoff, 0) + 1
    by_station: dict[str, list[Job]] = {}
    for job in jobs:
        if job.pickup not in busy:
            by_station.setdefault(job.pickup, []).append(job)
    kept: set[str] = set()
    for station_jobs in by_station.values():
        # a pending job keeps its station: its AGV is about to drive there
        held = {j.id for j in station_jobs if j.id in pending}
        kept |= held or {min(station_jobs, key=urgency).id}
    queue = fs.config.dropoff_queue
    if queue > 0:
        # pending jobs first, then by urgency: each takes a place at its drop-off
        for job in sorted((j for j in jobs if j.id in kept),
                          key=lambda j: (j.id not in pending, *urgency(j))):
            if bound.get(job.dropoff, 0) >= queue:
                kept.discard(job.id)
            else:
                bound[job.dropoff] = bound.get(job.dropoff, 0) + 1
    return [j for j in jobs if j.id in kept]


def urgency(job: Job) -> tuple[int, float, str]:
    """Which of two jobs goes first (the smaller): higher priority, then released earlier,
    then id."""
    return (-job.priority, job.release_time, job.id)


def snapshot(fs: FleetState, record: AgvRecord, now: float, *,
             held: frozenset[str] | None = None) -> AgvSnapshot | None:
    """The AGV as a round sees it, or None if it cannot take a job: idle or parking (free
    now, unless it needs a charge first), or carrying a load and able to reach its drop-off
    with charge to spare (free there after the drop). A paused AGV, one out of service, or
    one held after rejecting an order takes none; nor does one that a job in RECOVERY
    holds (``held``: those AGVs, as the caller read them from the store; None: look)."""
    if (record.pose is None or record.paused or record.out_of_service
            or now < record.refused_until):
        return None
    cap = record.config.payload_kg
    if record.mode in (AgvMode.IDLE, AgvMode.PARKING):
        if record.pending_job_id is None and fs.energy.needs_charge(record.energy_wh):
            return None
        if (record.id in held if held is not None
                else recovery_hold(fs, record.id) is not None):
            return None                 # its last load's fate is not known yet
        return AgvSnapshot(record.id, fs.cell(*record.pose[:2]), record.energy_wh, cap,
                           available_at=now)
    if record.mode is AgvMode.JOB and record.job_id is not None:
        job = fs.store.get(record.job_id)
        if job.state not in (JobState.TO_DROPOFF, JobState.DROPPING):
            return None
        dropoff = fs.cells[job.dropoff]
        dist, secs = fs.travel.leg(fs.cell(*record.pose[:2]), dropoff)
        if not math.isfinite(secs):
            return None
        left = fs.energy.consume(record.energy_wh,
                                 fs.energy.drive_wh(dist, job.load.mass_kg))
        if fs.energy.needs_charge(left):
            return None
        return AgvSnapshot(record.id, dropoff, left, cap,
                           available_at=now + secs + fs.config.weights.drop_s)
    return None
