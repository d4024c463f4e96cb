"""What the agent core reports: the VDA 5050 state and visualization, and the viewer's picture.

:class:`StateReporting` is mixed into :class:`~agents.controller.AgentController`
and builds, only when asked, the messages (``state()``, ``visualization()``) and
the view (``status()``, ``view()``, ``remaining_path()``) from the controller's
state. A state is the last one restamped while the order context, the loads,
the errors and the flags stay; a standing AGV's position and velocity are built
once for it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from fleet.protocol import (
    ActionStatus,
    AgvPosition,
    Error,
    HeaderCounter,
    Info,
    InfoLevel,
    Load,
    OrderContext,
    State,
    Subtopic,
    Velocity,
    Visualization,
    agv_position,
    battery_state,
    build_state,
    build_visualization,
    restamp_state,
    site_timestamp,
)
from fleet.telemetry.frames import AgvView
from planner.fusion_types import RECOVERING_MODES

if TYPE_CHECKING:
    from agents.actions import ActionRunner
    from agents.controller_model import ControllerConfig, Detour, NodeTarget
    from fleet.energy import EnergyModel
    from planner.fusion_types import Decision

__all__ = ["StateReporting"]

"""The fusion planner's modes while it recovers from being stuck."""


class StateReporting:
    """The reporting part of :class:`~agents.controller.AgentController` (a mixin: the
    controller's own state; the caches of the last state, position and velocity)."""

    if TYPE_CHECKING:
        # what this part reads (and, for its caches, sets) of the controller
        serial: str
        manufacturer: str
        map_id: str
        radius_m: float
        config: ControllerConfig
        energy: EnergyModel
        state_event_pending: bool
        _headers: HeaderCounter
        _t: float
        _x: float
        _y: float
        _th: float
        _v: float
        _w: float
        _battery_wh: float
        _driving: bool
        _ctx: OrderContext
        _runner: ActionRunner
        _target: NodeTarget | None
        _detour: Detour | None
        _decision: Decision | None
        _mode: str
        _loads: tuple[Load, ...]
        _errors: dict[str, Error]
        _charging: bool
        _paused: bool
        _hold: str | None
        _fatal: bool
        _last_state: tuple[OrderContext, tuple[object, ...], State] | None
        _last_position: tuple[tuple[float, float, float], AgvPosition] | None
        _last_velocity: tuple[tuple[float, float], Velocity] | None

    def _position(self) -> AgvPosition:
        # a standing AGV reports one pose again and again: built once for it
        pose = (self._x, self._y, self._th)
        cached = self._last_position
        if cached is None or cached[0] != pose:
            cached = self._last_position = (pose, agv_position(*pose, self.map_id))
        return cached[1]

    def _velocity(self) -> Velocity:
        twist = (self._v, self._w)
        cached = self._last_velocity
        if cached is None or cached[0] != twist:
            # VDA 5050 gives velocity in the vehicle's frame: a unicycle has no sideways speed
            cached = self._last_velocity = (twist, Velocity(vx=twist[0], vy=0.0,
                                                            omega=twist[1]))
        return cached[1]

    def battery_percent(self) -> float:
        """The charge in percent of the capacity."""
        return self.energy.percent(self._battery_wh)

    def state(self, t: float | None = None) -> State:
        """The VDA 5050 state now (or stamped ``t`` s); clears ``state_event_pending``."""
        stamp = self._t if t is None else t
        header = self._headers.header(self.manufacturer, self.serial, Subtopic.STATE,
                                      site_timestamp(stamp))
        info = None
        if self._hold is not None:
            info = (Info(info_type="holding", info_description=self._hold,
                         info_level=InfoLevel.INFO),)
        position, velocity = self._position(), self._velocity()
        battery = battery_state(self.battery_percent(), charging=self._charging)
        new_base = self._new_base_request()
        errors = tuple(self._errors.values())
        # the order's part (the context is replaced, never changed, on every event), the
        # loads, errors and flags: while they stay, the state is the last one restamped
        rest = (errors, self._loads, info, self._paused, self._driving)
        last = self._last_state
        if last is not None and last[0] is self._ctx and last[1] == rest:
            state = restamp_state(last[2], header, position=position, velocity=velocity,
                                  battery=battery, new_base_request=new_base)
        else:
            state = build_state(
                header, order=self._ctx, position=position, velocity=velocity,
                battery=battery, driving=self._driving, loads=self._loads, errors=errors,
                information=info, paused=self._paused, new_base_request=new_base)
            self._last_state = (self._ctx, rest, state)
        self.state_event_pending = False
        return state

    def visualization(self, t: float | None = None) -> Visualization:
        """The VDA 5050 visualization message: pose and velocity."""
        stamp = self._t if t is None else t
        header = self._headers.header(self.manufacturer, self.serial, Subtopic.VISUALIZATION,
                                      site_timestamp(stamp))
        return build_visualization(header, position=self._position(), velocity=self._velocity())

    def _new_base_request(self) -> bool:
        """Near the end of the base with a horizon waiting for release (§6.10.3)."""
        nodes = self._ctx.nodes
        if not nodes or all(n.released for n in nodes):
            return False
        return self.remaining_m() <= self.config.new_base_distance_m

    # ------------------------------------------------------------------ view
    def remaining_path(self) -> npt.NDArray[np.float64]:
        """(K, 2) m: from the AGV along the planned path to the present node, then straight
        through the released nodes after it."""
        parts = [np.array([[self._x, self._y]])]
        decision = self._decision
        if self._target is not None and decision is not None and len(decision.path):
            parts.append(decision.path[decision.target_index:])
        nodes = [(n.node_position.x, n.node_position.y) for n in self._ctx.nodes
                 if n.released and n.node_position is not None]
        if len(parts) > 1 and nodes:
            nodes = nodes[1:]  # the planned path ends on the present node
        if nodes:
            parts.append(np.array(nodes, dtype=np.float64))
        return np.vstack(parts)

    def remaining_m(self) -> float:
        """Length (m) of :meth:`remaining_path`."""
        path = self.remaining_path()
        return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0

    def status(self) -> str:
        """One word for a viewer: idle, to_pickup, picking, to_dropoff, dropping, charging,
        parking, yielding, stuck or error."""
        if self._fatal:
            return "error"
        if self._hold is not None or self._paused:
            return "yielding"
        if self._mode == "no-path" or self._mode in RECOVERING_MODES:
            return "stuck"
        if self._runner.active:  # asked every period by a runner: look only when it can matter
            for action in self._runner.running():
                if action.action_type == "pick":
                    return "picking"
                if action.action_type == "drop":
                    return "dropping"
        if self._charging:
            return "charging"
        if not self._ctx.executing:
            return "idle"
        ahead = {s.action_type for s in self._ctx.action_states
                 if s.action_status is ActionStatus.WAITING
                 and s.action_id not in self._ctx.instant_action_ids}
        if "pick" in ahead:
            return "to_pickup"
        if self._loads or "drop" in ahead:
            return "to_dropoff"
        return "parking"

    def view(self) -> AgvView:
        """What a viewer shows of this AGV now."""
        decision = self._decision
        if self._detour is not None and not self._detour.done:
            decision = self._detour.decision
        traj = None
        if decision is not None and decision.dwa is not None and (
                self._target is not None or self._detour is not None):
            traj = decision.dwa.trajectory[:, :2].copy()
        return AgvView(
            id=self.serial, x=self._x, y=self._y, theta=self._th, radius=self.radius_m,
            v=self._v, w=self._w, status=self.status(), battery=self.battery_percent(),
            job_id=self._ctx.order_id or None, loaded=bool(self._loads),
            path=self.remaining_path() if self._ctx.nodes else None, trajectory=traj)
