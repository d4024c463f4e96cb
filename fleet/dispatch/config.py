"""The dispatcher's policy and timers (:class:`DispatcherConfig`).

Site time in s, distances in m.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fleet.dispatch.assignment import CostWeights, Policy

__all__ = ["DispatcherConfig"]


@dataclass(frozen=True)
class DispatcherConfig:
    """Policy and timers of a dispatcher (site time in s, distances in m).

    round_period_s: least time between two dispatch rounds; a round runs only
        when something changed (a job queued, an AGV freed).
    lookahead_s: jobs released up to this far ahead are assigned already.
    park_after_s: an idle AGV goes to a free parking spot after this long (one that
        needs a charge too, while every charger is taken; it is sent on from there).
    stuck_after_s: an AGV with a job and no progress (moved less than
        ``progress_m``, no job transition) for this long is flagged; an AGV on its
        way to a parking spot with no progress for this long has its order cancelled
        (and is sent to the nearest spot free then).
    resend_after_s: an order not yet reflected in the agent's state is sent
        again after this long (the agent ignores an identical re-send).
    stickiness_s: bonus in a round for keeping a pending job on its AGV, so
        that reassignment happens only for a real gain.
    chores_period_s: how often idle, charging, resend and watchdog checks run.
    coordination: resolve deadlocks of the wait-for graph (see :mod:`fleet.dispatch.traffic`);
        off, the fleet is purely reactive (the baseline).
    one_per_station: a round assigns no job whose pickup station another AGV is bound
        for (to pick up or drop off there, or with a job assigned to it there), and at
        most one job per pickup station: a station is one docking spot, and AGVs sent to
        it together queue up in front of it, where in a dead-end pocket (a reel store at
        the end of a corridor) the one inside cannot get out.
    dropoff_queue: with ``one_per_station``, a round assigns no job whose drop-off
        station this many AGVs with jobs are bound for already, to drop off there or to
        pick up there first (one at the dock, the rest waiting before it); 0: no limit.
        AGVs waiting before a station wall in the one at its dock, and one that picks up
        there first is at that dock too, so it takes a place in the queue as well.
    occupied_m: a charger or parking spot with another AGV's last reported position
        closer than this is taken, whether or not an order holds it (an AGV that has
        parked keeps its spot after its order ends; sending a second one there would
        leave it backing off in front of the first for ever).
    spot_retry_s: a parking spot whose way an AGV gave up (``parking_abandoned``) is
        not chosen for that AGV again for this long (an AGV walled off from its spot, say
        behind a held crossing, would otherwise be sent back to it over and over).
    no_route_after_s: an AGV on its way to a pickup (nothing on board) whose agent has
        reported ``noRouteError`` for this long gives the job back: its order is
        cancelled, the job queued again (``way_blocked``). A pallet left across the only
        aisle to a reel store makes the store unreachable for as long as it stands; the
        AGV is free meanwhile for work it can reach. With ``coordination``, an AGV with
        a job (loaded or not) that has reported no route for this long is also sent to a
        refuge clear of the AGVs waiting for it (``goToRefuge``; counted as
        ``no_route_refuges``), again every as long while it lasts: people it stamped into
        its map may wall it in, standing there waiting for it, and other AGVs may wait
        for the zone it holds; the refuge's fresh plan takes it out, off their way. None:
        never.
    rejection_hold_s: an AGV that rejects an order gets no job for this long, doubled with
        each further rejection in a row (up to 32 times), so that an AGV refusing every
        order is never sent the same order in a loop; an order it accepts resets it.
    blocked_retry_s: after a ``way_blocked``, no job is assigned to pick up at that
        station for this long (the next AGV sent would find the same way blocked).
    """

    policy: Policy = Policy.HUNGARIAN
    manufacturer: str = "agvfleet"
    round_period_s: float = 2.0
    lookahead_s: float = 60.0
    park_after_s: float = 10.0
    stuck_after_s: float = 120.0
    progress_m: float = 0.5
    resend_after_s: float = 5.0
    stickiness_s: float = 60.0
    chores_period_s: float = 1.0
    coordination: bool = True
    one_per_station: bool = True
    dropoff_queue: int = 2
    occupied_m: float = 0.75
    spot_retry_s: float = 600.0
    no_route_after_s: float | None = 45.0
    blocked_retry_s: float = 120.0
    rejection_hold_s: float = 30.0
    weights: CostWeights = field(default_factory=CostWeights)

    def __post_init__(self) -> None:
        if self.dropoff_queue < 0:
            raise ValueError(f"dropoff_queue must be >= 0 (0: no limit), got "
                             f"{self.dropoff_queue}")
        if not self.occupied_m >= 0:
            raise ValueError(f"occupied_m must be >= 0 m, got {self.occupied_m}")
        if not self.spot_retry_s >= 0:
            raise ValueError(f"spot_retry_s must be >= 0 s, got {self.spot_retry_s}")
        if self.no_route_after_s is not None and not self.no_route_after_s > 0:
            raise ValueError(f"no_route_after_s must be > 0 s or None, got "
                             f"{self.no_route_after_s}")
        if not self.rejection_hold_s >= 0:
            raise ValueError(f"rejection_hold_s must be >= 0 s, got {self.rejection_hold_s}")
        if not self.blocked_retry_s >= 0:
            raise ValueError(f"blocked_retry_s must be >= 0 s, got {self.blocked_retry_s}")
