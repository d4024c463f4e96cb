"""Orders and instant actions out: what sending each does to the AGV's record.

Every policy that gives an AGV something to do goes through here, so that a record
always says what was last asked of its AGV (order id and kind, when, the job or the
station it holds) and the progress watchdog starts afresh with each order.

Site time in s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from fleet.dispatch.fleet_state import FleetState, Outgoing
from fleet.dispatch.fleet_view import AgvMode, AgvRecord, OrderKind
from fleet.jobs import Job, JobState
from fleet.protocol.topics import Subtopic
from fleet.site import Station

__all__ = ["send_cancel", "send_move", "send_order", "send_pending"]

_MODE_OF = {OrderKind.JOB: AgvMode.JOB, OrderKind.CHARGE: AgvMode.CHARGING,
            OrderKind.PARK: AgvMode.PARKING, OrderKind.MOVE: AgvMode.MOVING}


def send_pending(fs: FleetState, record: AgvRecord, now: float) -> None:
    """Send the order of the AGV's pending job, unless the job was cancelled or moved to
    another AGV meanwhile; the job is no longer pending either way."""
    job_id = record.pending_job_id
    assert job_id is not None
    job = fs.store.get(job_id)
    record.pending_job_id = None
    if job.state is not JobState.ASSIGNED or job.assigned_agv != record.id:
        return                                  # cancelled or moved meanwhile
    send_order(fs, record, OrderKind.JOB, now, job=job)


def send_order(fs: FleetState, record: AgvRecord, kind: OrderKind, now: float, *,
               job: Job | None = None, station: Station | None = None) -> None:
    """A job's order (``job``), or a charge or park order to ``station``, from where the
    AGV stands."""
    assert record.pose is not None
    if kind is OrderKind.JOB:
        assert job is not None
        order = fs.orders.job_order(record.id, job, start=record.pose, at=now)
        record.job_id = job.id
        record.priority = job.priority
        record.reserved = None
    else:
        assert station is not None
        build = fs.orders.charge_order if kind is OrderKind.CHARGE else fs.orders.park_order
        order = build(record.id, station, start=record.pose, at=now)
        record.job_id = None
        record.priority = 0
        record.reserved = station.name
    record.order_id = order.order_id
    record.order_kind = kind
    record.order_sent_at = now
    record.mode = _MODE_OF[kind]
    record.agent_free = False
    record.progress_at, record.progress_pose, record.stuck_flagged = now, record.pose, False
    record.best_left_m = math.inf
    fs.outbox.append(Outgoing(record.id, Subtopic.ORDER, order))


def send_move(fs: FleetState, record: AgvRecord, goals: Sequence[tuple[str, float, float]], *,
              at: float) -> None:
    """A manual move through (node id, x m, y m) goals; ValueError if the AGV has not
    reported a position yet."""
    if record.pose is None:
        raise ValueError(f"{record.id} has not reported a position yet")
    order = fs.orders.go_to_order(record.id, goals=goals, start=record.pose, at=at)
    record.order_id, record.order_kind = order.order_id, OrderKind.MOVE
    record.order_sent_at = at
    record.mode, record.agent_free, record.job_id = AgvMode.MOVING, False, None
    fs.outbox.append(Outgoing(record.id, Subtopic.ORDER, order))


def send_cancel(fs: FleetState, record: AgvRecord, now: float) -> None:
    """``cancelOrder`` for whatever the AGV runs; the record notes when it was asked."""
    record.cancel_sent_at = now
    fs.outbox.append(Outgoing(record.id, Subtopic.INSTANT_ACTIONS,
                              fs.orders.cancel(record.id, at=now)))
