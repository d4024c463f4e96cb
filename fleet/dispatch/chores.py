"""The periodic chores of a dispatcher: charging, parking, re-sending, lifted blocks.

Run every ``chores_period_s`` from :meth:`fleet.dispatch.dispatcher.Dispatcher.tick`:

- an idle AGV that needs a charge goes to the nearest free charger; one with every
  charger taken, and any other idle for ``park_after_s`` off a parking spot, goes to the
  nearest free parking spot (:func:`care_for_idle`), not to one it gave up the way to
  within ``spot_retry_s``;
- a charging AGV charged enough is told to stop (:func:`care_for_charging`); it is idle
  once its order ends;
- an order the agent's states do not show after ``resend_after_s`` is sent again
  (:func:`resend_if_unheard`);
- a pickup station blocked for ``blocked_retry_s`` is open again (:func:`lift_expired_blocks`).

A station is free when no other AGV holds it (an order to it) and none stands within
``occupied_m`` of it (:func:`free_station`). Site time in s, distances in m.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable

import numpy as np

from fleet.dispatch.fleet_state import FleetState, Outgoing
from fleet.dispatch.fleet_view import AgvMode, AgvRecord, OrderKind
from fleet.dispatch.sending import send_order
from fleet.jobs import JobState
from fleet.protocol.topics import Subtopic
from fleet.site import Station

__all__ = ["at_parking", "care_for_charging", "care_for_idle", "free_station",
           "lift_expired_blocks", "resend_if_unheard"]

_ON_SPOT_M = 0.5    # an AGV this close to a parking spot (m) is parked there


def lift_expired_blocks(fs: FleetState, now: float) -> None:
    """Open again the pickup stations whose ``blocked_retry_s`` is over, and the AGVs whose
    hold after a rejected order is."""
    for station, until in list(fs.blocked_until.items()):
        if until <= now:                  # its jobs may be assigned again
            del fs.blocked_until[station]
            fs.round_needed = True
    for record in fs.agvs.values():
        if record.refused_until != -math.inf and record.refused_until <= now:
            record.refused_until = -math.inf
            fs.round_needed = True


def care_for_idle(fs: FleetState, record: AgvRecord, now: float) -> None:
    """An idle AGV with no pending job: to a charger if it needs one, else (or with every
    charger taken) to a parking spot once idle for ``park_after_s``; one out of service to
    a parking spot at once; a paused one nowhere, nor one held after rejecting an order."""
    if (record.pose is None or not record.agent_free or record.paused
            or now < record.refused_until):
        return
    if record.out_of_service:
        if not at_parking(fs, record):
            spot = free_station(fs, fs.parking, record)
            if spot is not None:
                send_order(fs, record, OrderKind.PARK, now, station=spot)
        return
    if fs.energy.needs_charge(record.energy_wh):
        charger = free_station(fs, fs.chargers, record)
        if charger is not None:
            send_order(fs, record, OrderKind.CHARGE, now, station=charger)
            fs.event(now, "charging", f"{record.id} to {charger.name} at "
                     f"{fs.energy.percent(record.energy_wh):.0f} %", agv_id=record.id)
            return
        # every charger taken: wait on a parking spot, not where the last drop-off left
        # it (in front of a dock it walls in the AGVs that come to work there)
    if now - record.idle_since < fs.config.park_after_s or at_parking(fs, record):
        return
    if record.given_up:
        retry = fs.config.spot_retry_s
        record.given_up = {n: t for n, t in record.given_up.items() if now - t < retry}
    spot = free_station(fs, fs.parking, record, avoid=record.given_up)
    if spot is not None:
        send_order(fs, record, OrderKind.PARK, now, station=spot)


def care_for_charging(fs: FleetState, record: AgvRecord, now: float) -> None:
    """A charging AGV charged enough is told to stop charging (again after
    ``resend_after_s`` while it goes on)."""
    if (record.charging and fs.energy.charged_enough(record.energy_wh)
            and now - record.cancel_sent_at > fs.config.resend_after_s):
        record.cancel_sent_at = now
        fs.outbox.append(Outgoing(record.id, Subtopic.INSTANT_ACTIONS,
                                  fs.orders.stop_charging(record.id, at=now)))
        fs.event(now, "charging", f"{record.id} charged to "
                 f"{fs.energy.percent(record.energy_wh):.0f} %", agv_id=record.id)


def at_parking(fs: FleetState, record: AgvRecord) -> bool:
    """Whether the AGV (with a pose) stands on a parking spot."""
    assert record.pose is not None
    x, y = record.pose[:2]
    if len(fs.parking_xy) == 0:
        return False
    return bool((np.hypot(fs.parking_xy[:, 0] - x, fs.parking_xy[:, 1] - y)
                 < _ON_SPOT_M).any())


def free_station(fs: FleetState, stations: Iterable[Station], record: AgvRecord, *,
                 avoid: Collection[str] = ()) -> Station | None:
    """The nearest station of a kind that no other AGV holds or stands on, by grid
    travel, other than those named in ``avoid``."""
    others = [r for r in fs.agvs.values() if r.id != record.id]
    held = {r.reserved for r in others}
    taken = [r.pose[:2] for r in others if r.pose is not None]
    assert record.pose is not None
    here = fs.cell(*record.pose[:2])
    best: tuple[float, str, Station] | None = None
    near = fs.config.occupied_m
    for station in stations:
        sx, sy = station.pose.x, station.pose.y
        if station.name in held or station.name in avoid or any(
                math.hypot(x - sx, y - sy) < near for x, y in taken):
            continue
        dist = fs.travel.distance_m(here, fs.cells[station.name])
        if math.isfinite(dist) and (best is None or (dist, station.name) < best[:2]):
            best = (dist, station.name, station)
    return None if best is None else best[2]


def resend_if_unheard(fs: FleetState, record: AgvRecord, now: float) -> None:
    """An order the agent's states do not show yet is sent again (lost on the way)."""
    if (record.order_id and record.agent_order_id != record.order_id
            and record.mode not in (AgvMode.LOST, AgvMode.UNKNOWN, AgvMode.IDLE)
            and now - record.order_sent_at >= fs.config.resend_after_s
            and record.agent_free and record.pose is not None):
        if record.order_kind is OrderKind.JOB and record.job_id is not None:
            job = fs.store.get(record.job_id)
            if job.state is JobState.ASSIGNED and job.assigned_agv == record.id:
                send_order(fs, record, OrderKind.JOB, now, job=job)
        elif record.order_kind in (OrderKind.CHARGE, OrderKind.PARK) and record.reserved:
            send_order(fs, record, record.order_kind, now,
                       station=fs.site.station(record.reserved))
