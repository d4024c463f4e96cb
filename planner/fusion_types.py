"""The fusion planner's configuration and what it gives back each step: its mode, its
decision and its command; and the sight-speed rule its configuration applies. Apart from
:mod:`planner.fusion` so that the planner's parts (the watchdog, the escapes) and the agent
take these types without importing the planner itself (:mod:`planner.fusion` exports them
as before).

Units: metres, seconds, radians, m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from planner.dwa import DwaConfig, DwaInputError, DwaResult
from planner.fusion_kernel import stand_speed, yielding_stand_speed

__all__ = ["RECOVERING_MODES", "Decision", "FusionCommand", "FusionConfig", "Mode", "sight_speed"]

Mode = Literal["tracking", "aligning", "arrived", "waiting", "rotating", "backing-off",
               "no-path", "failed"]
RECOVERING_MODES: frozenset[Mode] = frozenset({"waiting", "rotating", "backing-off"})
"""The modes in which the planner is recovering from being stuck (not tracking its path)."""


@dataclass(frozen=True)
class FusionConfig:
    """Tolerances, timers and recovery of the fusion planner (SI units).

    ``inflation_m`` None means the DWA footprint radius. ``method`` is the global
    planner's (``improved`` or ``astar``). ``with_candidates`` asks the DWA for every
    candidate each step (for a viewer; slower). ``max_recoveries``: full recoveries
    (wait, rotate, back off) in a row without progress; after them the planner waits
    ``blocked_retry_s`` and replans, again and again. ``give_up_after_s``: None never
    gives up; a number gives up (mode ``failed``) after that long without progress.
    ``stamp_radius_m``: slow obstacles this close to one blocking the way are stamped with
    it. ``stamp_berth_m``: a replan round stamped obstacles leaves them this much more
    room than the footprint needs, where that way round is no longer than
    ``1 + berth_detour`` times the tight one plus ``berth_detour_m`` (else it takes the
    tight one): a path that grazes an obstacle the DWA scores as near makes the DWA slow
    down past it. ``forget_after_s``, ``forget_near_m``: when a stamped obstacle is forgotten
    (:class:`~planner.obstacle_memory.ObstacleMemory`). ``sight_range_m``: how far the
    AGV's sensor sees (m, from its centre); with it, the top speed is one from which the
    AGV stands, ``sight_margin_m`` short, before an obstacle first seen at that range and
    coming at ``oncoming_speed_mps`` (a person walking, who gives way at
    ``agile_yield_m``) could reach it: the stopping sight distance of two-way traffic
    (see :func:`sight_speed`, and :attr:`sight_speed` for the figure). None: no such cap.
    ``agile_margin_m``, ``agile_yield_m``: likewise for each agile obstacle sensed (a
    person, see :class:`~planner.dwa.Obstacles`), the top speed is one from which the AGV
    stands this margin short of where the person could have walked meanwhile (speed and
    separation monitoring), given that a person stops by themselves ``agile_yield_m``
    from an AGV ahead of them (people give way; 0 assumes nobody does, and the AGV then
    creeps past anyone standing near its way; a person the AGV is not ahead of walks
    away from it; a person behind the AGV sets no cap, driving on takes it away): a
    contact is then a person walking into a standing AGV (see
    :func:`planner.fusion_kernel.agile_speed`); an AGV that cap holds at rest beside a
    person at rest whom its way passes abeam first turns on the spot, the least it can,
    to put them behind (:meth:`planner.escapes.Escapes._heading_past_people`).
    ``walker_radius_m``: the size (m, margin included) of a person who may step out from
    a walkway a wall hides (see the planner's ``walkways``). ``carrot_min_m``,
    ``carrot_time_s``, ``carrot_max_m``: how far ahead on the smoothed path the DWA's
    heading term aims (m; s at the present speed; m), see :mod:`planner.fusion`;
    ``start_turn_rad``: setting off, the DWA aims at the path node instead until the AGV
    has faced the look-ahead point within this (rad).
    ``corner_error_m``: a key point that no arc can round within the path's clearance is
    driven as fast as an arc that swings out at most this far (m) allows.
    """

    dwa: DwaConfig = field(default_factory=DwaConfig)
    method: Literal["improved", "astar"] = "improved"
    inflation_m: float | None = None
    snap_tolerance_m: float = 1.5
    footprint_margin_m: float = 0.05
    waypoint_tolerance_m: float = 1.0
    node_reach_m: float = 0.35
    goal_tolerance_m: float = 0.25
    heading_tolerance_rad: float = 0.15
    arrive_speed_mps: float = 0.05
    creep_speed_mps: float = 0.1
    corner_error_m: float = 0.15
    carrot_min_m: float = 1.0
    carrot_time_s: float = 2.0
    carrot_max_m: float = 3.5
    approach_radius_m: float = 1.0
    turn_in_place_rad: float = 1.2
    tight_turn_rad: float = 0.3
    start_turn_rad: float = 0.3
    blocked_lookahead_m: float = 4.0
    blocked_after_s: float = 0.75
    static_speed_mps: float = 0.1
    off_path_m: float = 1.5
    stuck_after_s: float = 10.0
    stuck_progress_m: float = 0.3
    wait_s: float = 1.5
    rotate_s: float = 3.0
    back_off_m: float = 0.5
    back_off_speed_mps: float = 0.2
    max_recoveries: int = 3
    blocked_retry_s: float = 5.0
    give_up_after_s: float | None = None
    replan_retry_s: float = 2.0
    stamp_radius_m: float = 2.0
    stamp_berth_m: float = 0.5
    berth_detour: float = 0.1
    berth_detour_m: float = 1.0
    forget_after_s: float = 60.0
    forget_near_m: float = 2.5
    sight_range_m: float | None = None
    oncoming_speed_mps: float = 1.3
    sight_margin_m: float = 0.3
    agile_margin_m: float = 0.15
    agile_yield_m: float = 0.5
    walker_radius_m: float = 0.4
    with_candidates: bool = False

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                continue
            if not math.isfinite(value) or value < 0:
                raise DwaInputError(f"FusionConfig.{name} must be a finite number >= 0, "
                                    f"got {value}")
        for name in ("inflation_m", "give_up_after_s", "sight_range_m"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, int | float)
                                          and math.isfinite(value) and value >= 0):
                raise DwaInputError(f"FusionConfig.{name} must be None or a finite number "
                                    f">= 0, got {value}")

    @property
    def sight_speed(self) -> float:
        """The top speed the sight range allows (m/s; the DWA's top speed without one)."""
        if self.sight_range_m is None:
            return self.dwa.max_speed
        d = self.dwa
        return float(yielding_stand_speed(self.sight_range_m - d.robot_radius,
                                          self.oncoming_speed_mps, self.agile_yield_m,
                                          self.sight_margin_m, d.max_accel, d.control_period,
                                          d.max_speed))


def sight_speed(gap_m: float, oncoming_mps: float, brake_mps2: float,
                reaction_s: float) -> float:
    """The speed v (m/s) from which a vehicle stands within ``gap_m`` of an obstacle that
    comes at ``oncoming_mps`` meanwhile: ``v T + v^2 / 2a + u (T + v / a) = gap``.

    Example: ``sight_speed(4.2, 1.3, 0.4, 0.1)`` is about 0.91 m/s: an AGV that sees 5 m
    (its footprint 0.5 m, 0.3 m to spare) and brakes at 0.4 m/s^2 stops before a person
    walking at it at 1.3 m/s, first seen at the edge of its range, reaches it.
    """
    return float(stand_speed(gap_m, oncoming_mps, brake_mps2, reaction_s))


class Decision(NamedTuple):
    """What the fusion planner decided in one step, for a viewer or a log (a NamedTuple:
    one is built every control period).

    ``path``: (M, 2) world waypoints (m) of the global path in force (read-only, shared
    by the decisions until the next plan); ``target``: the DWA's target (m), None when
    not tracking; ``events``: what happened this step (``"planned ..."``,
    ``"replanned: ..."``, ``"stuck: ..."``, ...); ``reason``: why the command is what
    it is; ``dwa``: the DWA result when the DWA chose the command; ``speed_cap``: the
    cap given to the DWA (m/s).
    """

    mode: Mode
    reason: str
    path: npt.NDArray[np.float64]
    target: tuple[float, float] | None
    target_index: int
    remaining_m: float
    events: tuple[str, ...]
    replans: int
    recoveries: int
    speed_cap: float | None = None
    dwa: DwaResult | None = None


class FusionCommand(NamedTuple):
    """The command of one step: (v m/s, w rad/s) and the decision behind it."""

    v: float
    w: float
    decision: Decision
