"""The operators' commands for one AGV, and what the dispatcher tells them of each AGV.

- pause / resume: the VDA 5050 instant actions ``startPause`` / ``stopPause`` (§6.8.1);
  a paused AGV keeps its order but is given no new job and sent nowhere; refused for an
  AGV that cannot do them (a vendor AGV whose factsheet does not list them);
- out of service: it is given no job (a pending one goes back to the queue), and once its
  running order ends it is sent to the nearest free parking spot
  (:func:`fleet.dispatch.chores.care_for_idle`); back in service, rounds may use it again;
- charge now: an idle AGV goes to the nearest free charger.

Each command carried out is recorded on the AGV's record with who asked (``by``) and the
site time (s), and told to the logs as an ``operator`` event; a command that cannot be
carried out raises :class:`~fleet.errors.AgvCommandRejected` and changes nothing. Asking
for what is already so (pausing a paused AGV) is carried out and changes nothing but the
record.
"""

from __future__ import annotations

import math
from typing import Literal

from fleet.dispatch.chores import free_station
from fleet.dispatch.fleet_state import FleetState, Outgoing
from fleet.dispatch.fleet_view import AgvMode, AgvRecord, OrderKind
from fleet.dispatch.sending import send_order
from fleet.errors import AgvCommandRejected
from fleet.jobs import JobState
from fleet.protocol.agvs_api import AgvCommandKind, AgvCommandRecord, AgvStatus
from fleet.protocol.topics import Subtopic

__all__ = ["COMMANDS_KEPT", "agv_status", "carry_out"]

COMMANDS_KEPT = 20
"""How many of its latest commands each AGV's record keeps."""


def carry_out(fs: FleetState, serial: str, command: AgvCommandKind, *, by: str,
              at: float, reason: str | None = None) -> AgvRecord:
    """Carry out one operator's command at site time ``at`` (s); the AGV's record after it.

    Raises AgvCommandRejected (nothing changed) for an unknown AGV or one that cannot.
    """
    record = fs.agvs.get(serial)
    if record is None:
        raise AgvCommandRejected("unknown_agv", f"no AGV {serial!r} in this fleet")
    if command is AgvCommandKind.PAUSE:
        _refuse_if_gone(record, "paused")
        _refuse_if_unable(fs, record, "startPause", "paused")
        if not record.paused:
            record.paused = True
            fs.outbox.append(Outgoing(record.id, Subtopic.INSTANT_ACTIONS,
                                      fs.orders.instant(record.id, "startPause", at=at)))
    elif command is AgvCommandKind.RESUME:
        _refuse_if_gone(record, "resumed")
        _refuse_if_unable(fs, record, "stopPause", "resumed")
        if record.paused:
            record.paused = False
            fs.round_needed = True
            fs.outbox.append(Outgoing(record.id, Subtopic.INSTANT_ACTIONS,
                                      fs.orders.instant(record.id, "stopPause", at=at)))
    elif command is AgvCommandKind.OUT_OF_SERVICE:
        if not record.out_of_service:
            record.out_of_service = True
            if record.pending_job_id is not None:
                fs.transition(record.pending_job_id, JobState.QUEUED, at,
                              reason=f"{record.id} out of service")
                record.pending_job_id = None
            fs.round_needed = True
    elif command is AgvCommandKind.IN_SERVICE:
        if record.out_of_service:
            record.out_of_service = False
            fs.round_needed = True
    else:
        _charge_now(fs, record, at)
    record.commands.append((at, command.value, by, reason))
    del record.commands[:-COMMANDS_KEPT]
    fs.event(at, "operator", f"{record.id} {command.value} by {by}"
             + (f" ({reason})" if reason else ""), agv_id=record.id)
    return record


def _refuse_if_gone(record: AgvRecord, what: str) -> None:
    if record.mode in (AgvMode.LOST, AgvMode.UNKNOWN):
        raise AgvCommandRejected("command_refused", f"{record.id} cannot be {what}: it is "
                                 f"{record.mode.value} (no state heard from it)")


def _refuse_if_unable(fs: FleetState, record: AgvRecord, action_type: str, what: str) -> None:
    limit = fs.instant_limits.get(record.id)
    why = None if limit is None else limit(action_type)
    if why is not None:
        raise AgvCommandRejected("command_refused", f"{record.id} cannot be {what}: {why}")


def _charge_now(fs: FleetState, record: AgvRecord, at: float) -> None:
    """To the nearest free charger, if it stands idle with no job waiting."""
    if record.mode is AgvMode.CHARGING:
        return
    busy = (record.mode is not AgvMode.IDLE or record.pose is None or not record.agent_free
            or record.pending_job_id is not None or record.paused)
    if busy:
        state = ("paused" if record.paused
                 else f"on job {record.pending_job_id}" if record.pending_job_id
                 else "still finishing an order" if record.mode is AgvMode.IDLE
                 else record.mode.value)
        raise AgvCommandRejected("command_refused", f"{record.id} cannot go to charge now: "
                                 f"it is {state}")
    charger = free_station(fs, fs.chargers, record)
    if charger is None:
        raise AgvCommandRejected("command_refused",
                                 f"no free charger {record.id} can reach")
    send_order(fs, record, OrderKind.CHARGE, at, station=charger)
    fs.event(at, "charging", f"{record.id} to {charger.name} at "
             f"{fs.energy.percent(record.energy_wh):.0f} % (asked)", agv_id=record.id)


def agv_status(fs: FleetState, record: AgvRecord) -> AgvStatus:
    """What the AGV API tells of one AGV."""
    connection: Literal["online", "lost", "unknown"] = ("lost" if record.mode is AgvMode.LOST
                  else "unknown" if record.mode is AgvMode.UNKNOWN else "online")
    x, y, theta = record.pose if record.pose is not None else (None, None, None)
    heard = record.last_state_at
    return AgvStatus(
        serial=record.id, mode=record.mode.value, connection=connection, x=x, y=y,
        theta=theta, battery_percent=round(fs.energy.percent(record.energy_wh), 2),
        charging=record.charging, driving=record.driving, loaded=record.loaded,
        paused=record.paused, reported_paused=record.reported_paused,
        out_of_service=record.out_of_service,
        stuck=record.stuck_flagged, errors=record.errors, job_id=record.job_id,
        pending_job_id=record.pending_job_id, order_id=record.order_id or None,
        last_state_at=heard if math.isfinite(heard) else None,
        commands=tuple(AgvCommandRecord(t=t, command=AgvCommandKind(c), by=b, reason=r)
                       for t, c, b, r in record.commands))
