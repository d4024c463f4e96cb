"""The agent controller's configuration and the records of where it drives: the node it
drives to (:class:`NodeTarget`) and a refuge the traffic layer sent it to (:class:`Detour`).
Apart from :mod:`agents.controller` so that its parts (instant actions, state reporting) take
these types without importing the controller (:mod:`agents.controller` exports
:class:`ControllerConfig` as before).

Units: metres, seconds, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from agents.errors import AgentInputError
from agents.obstacles import MergeConfig
from fleet.protocol import Node
from planner.fusion import FusionPlanner
from planner.fusion_types import Decision

__all__ = ["ControllerConfig", "Detour", "NodeTarget"]

@dataclass(frozen=True)
class ControllerConfig:
    """Tolerances and conventions of the controller (SI units).

    ``node_tolerance_m``: how close counts as on a node whose ``allowedDeviationXY`` is
    unset or 0 (§6.6.6: "the normal tolerance of the AGV manufacturer"), and how close
    to its first node a new order must start. ``new_base_distance_m``: the remaining
    path below which the AGV asks for a new base (``newBaseRequest``) when the order has
    a horizon. ``still_speed``: |v| (m/s) and |w| (rad/s) below which the AGV is not
    ``driving``. ``fresh_plan_after_s``: after this long without a path to the node, the
    planner is made afresh (it forgets the obstacles it stamped, some may have gone).
    ``no_progress_s``, ``progress_m``: the AGV's own watchdog, over the planner's: when
    the remaining path has not shrunk by ``progress_m`` in ``no_progress_s`` while it
    is meant to drive (two AGVs that keep replanning round each other never trip the
    planner's), it reports being stuck and plans afresh.
    ``uninterruptible``: running action types a cancelOrder lets finish
    (a lift half raised is finished, §6.6.3). ``load_capacity``: loads on board at once.
    """

    node_tolerance_m: float = 0.5
    new_base_distance_m: float = 5.0
    still_speed: float = 1e-3
    fresh_plan_after_s: float = 10.0
    no_progress_s: float = 30.0
    progress_m: float = 0.5
    uninterruptible: frozenset[str] = frozenset({"pick", "drop"})
    load_capacity: int = 1
    load_position: str = "deck"
    merge: MergeConfig = field(default_factory=MergeConfig)

    def __post_init__(self) -> None:
        for name in ("node_tolerance_m", "new_base_distance_m", "still_speed",
                     "fresh_plan_after_s", "no_progress_s", "progress_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise AgentInputError(f"ControllerConfig.{name} must be a finite number >= 0, "
                                      f"got {value}")
        if self.load_capacity < 1:
            raise AgentInputError(f"ControllerConfig.load_capacity must be >= 1, "
                                  f"got {self.load_capacity}")


@dataclass
class NodeTarget:
    """The node the AGV drives to, with what the planner and the traversal need."""

    node: Node
    x: float
    y: float
    theta: float | None
    tol_xy: float
    tol_theta: float
    stop: bool
    planner: FusionPlanner | None = None


@dataclass
class Detour:
    """A refuge the traffic layer sent the AGV to (m), and the planner that drives there."""

    x: float
    y: float
    planner: FusionPlanner | None = None
    decision: Decision | None = None
    done: bool = False
