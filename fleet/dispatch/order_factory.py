"""The VDA 5050 messages a dispatcher sends: transport, charge and park orders, instant actions.

Orders are built from the site's stations: a station is a node whose id is
the station's name and whose position is the station's pose. The first node
of every order is where the AGV stands (§6.6.1: the first node must be
trivially reachable), with id ``{orderId}:start``.

Order ids name what they are for, so that a restarted dispatcher can tell from
an agent's state which of its orders the agent is working on:
``{jobId}-{attempt}`` for a job (:attr:`fleet.jobs.Job.attempt`),
``charge-{serial}-{n}-t{ms}`` and ``park-{serial}-{n}-t{ms}`` for the others (``move-``
too; instant actions' ids alike): the n-th of its kind for that AGV in this dispatcher's
life, stamped with the site time it was made (ms). The stamp keeps ids unique across
restarts: a restarted dispatcher counts from 1 again, but site time has moved on, and an
agent would take an order whose id it already ran as the same order again (and ignore it).

Example::

    factory = OrderFactory(site, manufacturer="agvfleet", timestamp=site_timestamp)
    order = factory.job_order("agv01", job, start=(3.0, 4.0, 0.0), at=12.0)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from datetime import datetime

from fleet.jobs import Job
from fleet.kinds import StationKind
from fleet.protocol.builders import (
    Waypoint,
    build_instant_actions,
    build_order,
    cancel_order_action,
    instant_action,
    transport_order,
)
from fleet.protocol.header import HeaderCounter, HeaderFields
from fleet.protocol.topics import Subtopic
from fleet.protocol.vda5050 import Action, BlockingType, InstantActions, Order
from fleet.site import Site, Station

__all__ = ["OrderFactory", "job_order_id"]

Pose = tuple[float, float, float]


def job_order_id(job: Job) -> str:
    """The orderId of the current assignment of ``job``."""
    return f"{job.id}-{job.attempt}"


class OrderFactory:
    """Builds the dispatcher's outgoing messages, counting headerIds per topic.

    ``timestamp`` turns site time (s) into the header's timestamp: the
    simulator passes :func:`fleet.protocol.wire.site_timestamp` so that a
    seeded run sends the same bytes every time; a real site passes a function
    of the wall clock.
    """

    def __init__(self, site: Site, *, manufacturer: str,
                 timestamp: Callable[[float], datetime],
                 headers: HeaderCounter | None = None,
                 node_tolerance_m: float = 0.3) -> None:
        self.site = site
        self.manufacturer = manufacturer
        self.map_id = site.name
        self._timestamp = timestamp
        self._headers = headers or HeaderCounter()
        self._tolerance = node_tolerance_m
        self._counts: dict[tuple[str, str], int] = {}

    def _header(self, serial: str, subtopic: Subtopic, at: float) -> HeaderFields:
        return self._headers.header(self.manufacturer, serial, subtopic, self._timestamp(at))

    def _station_point(self, station: Station, actions: tuple[Action, ...] = ()) -> Waypoint:
        p = station.pose
        return Waypoint(node_id=station.name, x=p.x, y=p.y, theta=p.theta, actions=actions,
                        allowed_deviation_xy=self._tolerance)

    def _start(self, order_id: str, start: Pose) -> Waypoint:
        # no heading: the AGV is already there, however it stands
        return Waypoint(node_id=f"{order_id}:start", x=start[0], y=start[1], theta=None)

    def _next_id(self, what: str, serial: str, at: float) -> str:
        """``{what}-{serial}-{n}-t{ms}``: unique in this life by n, across lives by the
        site time (see the module docstring)."""
        n = self._counts.get((what, serial), 0) + 1
        self._counts[(what, serial)] = n
        return f"{what}-{serial}-{n}-t{round(at * 1000)}"

    # ---------------------------------------------------------------- orders
    def job_order(self, serial: str, job: Job, *, start: Pose, at: float) -> Order:
        """start -> pickup (pick) -> drop-off (drop) for the job's current assignment."""
        order_id = job_order_id(job)
        pickup = self.site.station(job.pickup)
        dropoff = self.site.station(job.dropoff)
        return transport_order(
            self._header(serial, Subtopic.ORDER, at),
            order_id=order_id,
            start=self._start(order_id, start),
            pickup=self._station_point(pickup),
            pickup_kind=StationKind(pickup.kind),
            dropoff=self._station_point(dropoff),
            dropoff_kind=StationKind(dropoff.kind),
            map_id=self.map_id,
            load_type=job.load.type,
            load_id=job.id,
        )

    def charge_order(self, serial: str, charger: Station, *, start: Pose, at: float) -> Order:
        """start -> charger, with ``startCharging`` at the charger (§6.8.1)."""
        order_id = self._next_id("charge", serial, at)
        action = instant_action("startCharging", f"{order_id}:charge",
                                blocking=BlockingType.HARD)
        return build_order(
            self._header(serial, Subtopic.ORDER, at), order_id=order_id, map_id=self.map_id,
            waypoints=[self._start(order_id, start),
                       self._station_point(charger, (action,))],
        )

    def park_order(self, serial: str, spot: Station, *, start: Pose, at: float) -> Order:
        """start -> parking spot, no actions."""
        order_id = self._next_id("park", serial, at)
        return build_order(
            self._header(serial, Subtopic.ORDER, at), order_id=order_id, map_id=self.map_id,
            waypoints=[self._start(order_id, start), self._station_point(spot)],
        )

    def go_to_order(self, serial: str, *, goals: Sequence[tuple[str, float, float]],
                    start: Pose, at: float) -> Order:
        """start -> each (node id, x m, y m) of ``goals`` in turn, no actions: a refuge for
        deadlock resolution, a manual move, a scenario's route."""
        order_id = self._next_id("move", serial, at)
        return build_order(
            self._header(serial, Subtopic.ORDER, at), order_id=order_id, map_id=self.map_id,
            waypoints=[self._start(order_id, start),
                       *(Waypoint(node_id=node, x=x, y=y, theta=None,
                                  allowed_deviation_xy=self._tolerance)
                         for node, x, y in goals)],
        )

    # -------------------------------------------------------- instant actions
    def cancel(self, serial: str, *, at: float) -> InstantActions:
        """``cancelOrder`` for whatever order the AGV runs."""
        action_id = self._next_id("cancel", serial, at)
        return build_instant_actions(self._header(serial, Subtopic.INSTANT_ACTIONS, at),
                                     [cancel_order_action(action_id)])

    def stop_charging(self, serial: str, *, at: float) -> InstantActions:
        """``stopCharging`` (§6.8.2)."""
        action = instant_action("stopCharging", self._next_id("stop-charging", serial, at),
                                blocking=BlockingType.HARD)
        return build_instant_actions(self._header(serial, Subtopic.INSTANT_ACTIONS, at), [action])

    def instant(self, serial: str, action_type: str, *, at: float,
                parameters: dict[str, object] | None = None) -> InstantActions:
        """Any other instant action (traffic coordination sends its own types)."""
        action = instant_action(action_type, self._next_id(action_type, serial, at),
                                parameters=parameters)
        return build_instant_actions(self._header(serial, Subtopic.INSTANT_ACTIONS, at), [action])
