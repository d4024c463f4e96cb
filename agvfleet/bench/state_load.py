"""A load generator for ``agvfleet bench transport``: many AGVs' VDA 5050 states at a steady rate.

    python -m agvfleet.bench.state_load --connect tcp/127.0.0.1:7448 --site bench --agvs 100 \\
        --rate 10 --duration 30s

Publishes a valid state for each of ``--agvs`` serials (``agv001`` ...) ``--rate`` times a
second for ``--duration`` seconds, spread evenly over each period. Each AGV stands idle at a
parking spot; an order it receives is reported done in its next state (every node
traversed, every action FINISHED, standing at the last node), so that the dispatcher frees
it for the next job, as a fleet of very fast vehicles would. It logs ``ready: load`` once
it has subscribed, and one summary line at the end (states published, lag).
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections.abc import Sequence

import zenoh

from agvfleet.commands.durations import duration_arg
from fleet.kinds import StationKind
from fleet.protocol import (
    SAFE,
    HeaderCounter,
    Order,
    Subtopic,
    agv_position,
    agv_topic,
    battery_state,
)
from fleet.protocol.vda5050 import ActionState, ActionStatus, OperatingMode, State
from fleet.protocol.wire import utc_now
from fleet.runtime.process import node_session, stop_on_signals
from fleet.site import load_site
from fleet.transport import configure_process_logging, subscribe_json

__all__ = ["IdleFleet", "bench_serials", "main"]

log = logging.getLogger("agvfleet.bench.state_load")

MANUFACTURER = "agvfleet"
JSON = zenoh.Encoding.APPLICATION_JSON


def bench_serials(count: int) -> list[str]:
    """The serial numbers of the bench's AGVs: agv001, agv002, ..."""
    return [f"agv{k:03d}" for k in range(1, count + 1)]


class IdleFleet:
    """The state each simulated AGV reports now; an order received is done at once."""

    def __init__(self, serials: Sequence[str], spots: Sequence[tuple[float, float]],
                 map_id: str) -> None:
        self.map_id = map_id
        self._lock = threading.Lock()
        self._headers = HeaderCounter()
        self._states: dict[str, State] = {}
        for k, serial in enumerate(serials):
            x, y = spots[k % len(spots)]
            self._states[serial] = self._state(serial, x, y, order=None)

    def _state(self, serial: str, x: float, y: float, *, order: Order | None) -> State:
        actions = () if order is None else tuple(
            ActionState(action_id=a.action_id, action_type=a.action_type,
                        action_status=ActionStatus.FINISHED)
            for node in order.nodes for a in node.actions)
        last = None if order is None else order.nodes[-1]
        return State(
            header_id=0, timestamp=utc_now(), version="2.1.0", manufacturer=MANUFACTURER,
            serial_number=serial, order_id="" if order is None else order.order_id,
            order_update_id=0 if order is None else order.order_update_id,
            last_node_id="" if last is None else last.node_id,
            last_node_sequence_id=0 if last is None else last.sequence_id,
            driving=False, operating_mode=OperatingMode.AUTOMATIC, node_states=(),
            edge_states=(), agv_position=agv_position(x, y, 0.0, self.map_id),
            action_states=actions, battery_state=battery_state(90.0), errors=(),
            safety_state=SAFE)

    def on_order(self, key: str, order: Order) -> None:
        """Report the order done: standing at its last node, every action finished."""
        last = order.nodes[-1].node_position
        with self._lock:
            old = self._states.get(order.serial_number)
            if old is None:
                return
            pos = old.agv_position
            x, y = (last.x, last.y) if last is not None else (pos.x, pos.y) if pos else (0, 0)
            self._states[order.serial_number] = self._state(order.serial_number, x, y,
                                                            order=order)

    def next_payload(self, serial: str) -> bytes:
        """The next state of ``serial``: a fresh headerId and timestamp."""
        with self._lock:
            state = self._states[serial]
        topic = agv_topic(MANUFACTURER, serial, Subtopic.STATE)
        fresh = state.model_copy(update={"header_id": self._headers.next_id(topic),
                                         "timestamp": utc_now()})
        return fresh.to_json()


def main(argv: Sequence[str] | None = None) -> int:
    """Publish the load (see the module docstring); exit status 0."""
    parser = argparse.ArgumentParser(prog="python -m agvfleet.bench.state_load")
    parser.add_argument("--connect", required=True)
    parser.add_argument("--site", required=True, help="a site file (for parking spots)")
    parser.add_argument("--agvs", type=int, default=100)
    parser.add_argument("--rate", type=float, default=10.0, help="states per AGV per s")
    parser.add_argument("--duration", type=duration_arg, default="30s", metavar="TIME",
                        help="wall time to publish for")
    args = parser.parse_args(argv)
    configure_process_logging("load")
    site = load_site(args.site)
    spots = [s.pose.xy() for s in site.stations_of(StationKind.PARKING)]
    serials = bench_serials(args.agvs)
    fleet = IdleFleet(serials, spots, site.name)
    period = 1.0 / args.rate
    with stop_on_signals("load") as stop, node_session(connect=[args.connect],
                                                       config_file=None, name="load") as s:
        subs = [subscribe_json(s, agv_topic(MANUFACTURER, serial, Subtopic.ORDER), Order,
                               fleet.on_order, name="load") for serial in serials]
        # BLOCK, not DROP: the bench measures what arrives, so nothing may be shed on the way
        publishers = {serial: s.declare_publisher(
            agv_topic(MANUFACTURER, serial, Subtopic.STATE), encoding=JSON,
            congestion_control=zenoh.CongestionControl.BLOCK) for serial in serials}
        log.info("ready: load of %d AGVs at %g Hz for %g s", len(serials), args.rate,
                 args.duration)
        start = time.monotonic()
        sent, worst_lag = 0, 0.0
        step = period / len(serials)
        while not stop.is_set():
            elapsed = time.monotonic() - start
            if elapsed >= args.duration:
                break
            for k, serial in enumerate(serials):
                due = start + (sent // len(serials)) * period + k * step
                lag = time.monotonic() - due
                if lag < 0:
                    stop.wait(-lag)
                worst_lag = max(worst_lag, lag)
                publishers[serial].put(fleet.next_payload(serial))
                sent += 1
        for sub in subs:
            sub.undeclare()
    took = time.monotonic() - start
    log.info("published %d states in %.1f s (%.0f per s), worst lag %.1f ms", sent, took,
             sent / took, 1000 * worst_lag)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
