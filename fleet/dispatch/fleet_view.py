"""The dispatcher's view of each AGV: what it last heard and what it asked of it.

Mutable on purpose and private to the dispatcher: one record per AGV, updated
from states and from the dispatcher's own decisions. Nothing here talks to
the AGV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from fleet.protocol.vda5050 import ActionStatus, State
from fleet.site import AgvConfig

__all__ = ["AgvMode", "AgvRecord", "OrderKind", "agent_is_free", "terminal"]

Pose = tuple[float, float, float]

_TERMINAL = frozenset({ActionStatus.FINISHED, ActionStatus.FAILED})


class AgvMode(StrEnum):
    """What the dispatcher has the AGV doing."""

    UNKNOWN = "unknown"    # no state heard since start, restart or reconnection
    IDLE = "idle"          # no order of ours running
    JOB = "job"            # a transport order
    CHARGING = "charging"  # driving to a charger or charging there
    PARKING = "parking"    # driving to a parking spot (may be pre-empted)
    MOVING = "moving"      # another order of ours (a refuge, a manual move)
    LOST = "lost"          # its liveliness token is gone


class OrderKind(StrEnum):
    """What an order of ours was for."""

    JOB = "job"
    CHARGE = "charge"
    PARK = "park"
    MOVE = "move"


def terminal(status: ActionStatus) -> bool:
    """Whether an action status is final (FINISHED or FAILED)."""
    return status in _TERMINAL


def agent_is_free(state: State) -> bool:
    """Whether the agent would accept a new order: no nodes left, no action unfinished."""
    return not state.node_states and all(terminal(a.action_status) for a in state.action_states)


@dataclass
class AgvRecord:
    """One AGV as the dispatcher knows it (site time in s, poses in m and rad)."""

    config: AgvConfig
    energy_wh: float
    mode: AgvMode = AgvMode.UNKNOWN
    pose: Pose | None = None
    charging: bool = False
    driving: bool = False
    loaded: bool = False
    order_id: str = ""                     # our last order to it
    order_kind: OrderKind | None = None
    order_sent_at: float = -math.inf
    job_id: str | None = None              # the job of that order
    priority: int = 0                      # that job's priority (0 for other orders)
    pending_job_id: str | None = None      # assigned, order sent when the AGV is free
    reserved: str | None = None            # the charger or parking spot it holds
    cancel_sent_at: float = -math.inf      # when we last asked it to cancel
    agent_order_id: str = ""               # what its last state said it runs
    agent_free: bool = True
    last_state_at: float = -math.inf
    idle_since: float = 0.0
    progress_at: float = 0.0
    progress_pose: Pose | None = None
    best_left_m: float = math.inf          # on the way to a spot: the least way left yet
    stuck_flagged: bool = False
    given_up: dict[str, float] = field(default_factory=dict)  # parking spot -> when
    errors: tuple[str, ...] = field(default_factory=tuple)
    no_route_since: float | None = None    # our order's agent has reported no route since
    refuge_sent_at: float = -math.inf      # when we last sent it to a refuge for no route
    paused: bool = False                   # an operator paused it (startPause sent)
    reported_paused: bool | None = None    # its last state's paused (None: not said)
    out_of_service: bool = False           # an operator took it out: no jobs, parked
    # the operators' commands, newest last: (site time s, command, by, reason)
    commands: list[tuple[float, str, str, str | None]] = field(default_factory=list)
    refused_until: float = -math.inf       # rejected our last order: no job for it until
    rejections: int = 0                    # orders it rejected in a row

    @property
    def id(self) -> str:
        """The AGV's serial number."""
        return self.config.id

    @property
    def available(self) -> bool:
        """Whether a dispatch round may give it a job now (idle, or parking: pre-emptible;
        in service and not paused)."""
        return (self.pending_job_id is None and self.mode in (AgvMode.IDLE, AgvMode.PARKING)
                and not (self.paused or self.out_of_service))
