"""Refuges: sending an AGV out of the way of others (``goToRefuge``), with coordination on.

Two cases, each counted:

- a deadlock of the wait-for graph (:meth:`fleet.dispatch.traffic.FleetTraffic.resolve`
  picks the AGV of the cycle that leaves; ``evacuations``): :func:`break_deadlocks`;
- an AGV with a job whose agent has reported no route for ``no_route_after_s``
  (``no_route_refuges``), sent again every as long while it lasts:
  :func:`refuge_if_no_route`. People it stamped into its map may wall it in, standing
  there waiting for it, and other AGVs may wait for the zone it holds; the refuge's fresh
  plan takes it out, off their way.

The agent chooses the refuge itself, clear of the AGVs named in ``awayFrom``. Site time
in s.
"""

from __future__ import annotations

from collections.abc import Sequence

from fleet.dispatch.fleet_state import FleetState, Outgoing
from fleet.dispatch.fleet_view import AgvRecord
from fleet.protocol.topics import Subtopic

__all__ = ["break_deadlocks", "refuge_if_no_route", "send_refuge"]


def break_deadlocks(fs: FleetState, now: float) -> None:
    """Send one AGV of each deadlock the traffic desk resolves now to a refuge."""
    for ev in fs.traffic.resolve(now):
        fs.counters["evacuations"] += 1
        send_refuge(fs, ev.agv_id, ev.away_from, now)
        fs.event(now, "deadlock_resolved", f"deadlock {' '.join(ev.cycle)}: "
                 f"{ev.agv_id} to a refuge", level="warn", agv_id=ev.agv_id)


def send_refuge(fs: FleetState, agv_id: str, away_from: Sequence[str], now: float) -> None:
    """A ``goToRefuge`` instant action: leave for a refuge clear of ``away_from``."""
    fs.outbox.append(Outgoing(agv_id, Subtopic.INSTANT_ACTIONS, fs.orders.instant(
        agv_id, "goToRefuge", at=now, parameters={"awayFrom": ",".join(away_from)})))


def refuge_if_no_route(fs: FleetState, record: AgvRecord, now: float) -> None:
    """An AGV with a job whose agent has reported no route for ``no_route_after_s`` is
    sent to a refuge clear of those waiting for it (see
    :attr:`~fleet.dispatch.config.DispatcherConfig.no_route_after_s`)."""
    limit, since = fs.config.no_route_after_s, record.no_route_since
    if (limit is None or since is None or now - since < limit
            or now - record.refuge_sent_at < limit):
        return
    record.refuge_sent_at = now
    graph = fs.traffic.waits.graph()
    waiting = sorted(graph.predecessors(record.id)) if record.id in graph else []
    fs.counters["no_route_refuges"] += 1
    send_refuge(fs, record.id, waiting, now)
    fs.event(now, "no_route_refuge", f"{record.id} has found no route for "
             f"{now - since:.0f} s: sent to a refuge"
             + (f" clear of {', '.join(waiting)}" if waiting else ""), level="warn",
             agv_id=record.id, job_id=record.job_id)
