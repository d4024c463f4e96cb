"""Instant actions of the agent core (VDA 5050 §6.9), a part of :class:`AgentController`.

:class:`InstantActionHandling` is mixed into :class:`~agents.controller.AgentController`
and works on its state: ``cancelOrder`` (§6.6.3, by the order rules),
``stateRequest``, ``factsheetRequest``, ``startPause``/``stopPause`` and
``startCharging``/``stopCharging``; other types through
:meth:`InstantActionHandling.add_instant_handler` (the traffic layer's), else FAILED with
an ``instantActionError``. An action whose id the order context already knows is
FAILED as a reused id.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from agents.errors import AgentErrorType, AgentInputError, agent_error
from fleet.protocol import (
    Action,
    ActionStatus,
    Error,
    InstantActions,
    OrderContext,
    add_instant_action,
    cancel_order,
)

if TYPE_CHECKING:
    from agents.actions import ActionRunner
    from agents.controller_model import ControllerConfig

__all__ = ["InstantActionHandling", "InstantHandler", "InstantOutcome"]

InstantHandler = Callable[[Action, float], tuple[ActionStatus, str | None]]
"""Carries out an instant action at ``t`` s: its status and, if it failed, why."""


@dataclass(frozen=True)
class InstantOutcome:
    """What became of one instant action: its id, type, status and a line for the log."""

    action_id: str
    action_type: str
    status: ActionStatus
    reason: str



class InstantActionHandling:
    """The instant-action part of :class:`~agents.controller.AgentController` (a mixin:
    the controller's own state, no state of its own)."""

    if TYPE_CHECKING:
        # what this part reads and sets of the controller
        config: ControllerConfig
        factsheet_requested: bool
        state_event_pending: bool
        _ctx: OrderContext
        _runner: ActionRunner
        _handlers: dict[str, InstantHandler]
        _driving: bool
        _paused: bool
        _charging: bool

        def _clock(self, t: float) -> None: ...
        def _set_error(self, error: Error) -> None: ...
        def _fresh_plan(self) -> None: ...
        def _charging_problem(self, action: Action) -> str | None: ...
        def _end_order_work(self, *, keep: frozenset[str], errors: Sequence[str]) -> None: ...

    def _instant_handlers(self) -> dict[str, InstantHandler]:
        """The instant actions this part carries out itself (cancelOrder aside)."""
        return {
            "stateRequest": self._on_state_request,
            "factsheetRequest": self._on_factsheet_request,
            "startPause": self._on_start_pause,
            "stopPause": self._on_stop_pause,
            "startCharging": self._on_start_charging,
            "stopCharging": self._on_stop_charging,
        }

    def on_instant_actions(self, msg: InstantActions | Sequence[Action],
                           t: float) -> tuple[InstantOutcome, ...]:
        """Carry out instant actions at ``t`` s, in order (VDA 5050 §6.9)."""
        self._clock(t)
        actions = msg.actions if isinstance(msg, InstantActions) else tuple(msg)
        out: list[InstantOutcome] = []
        for action in actions:
            out.append(self._instant(action, t))
        self.state_event_pending = True
        return tuple(out)

    def add_instant_handler(self, action_type: str, handler: InstantHandler) -> None:
        """Carry out instant actions of ``action_type`` with ``handler`` (traffic actions of a
        later layer: yield, go to a refuge). cancelOrder cannot be replaced."""
        if action_type == "cancelOrder":
            raise AgentInputError("add_instant_handler: cancelOrder is the order rules' own")
        self._handlers[action_type] = handler

    def _instant(self, action: Action, t: float) -> InstantOutcome:
        kind, aid = action.action_type, action.action_id
        if kind == "cancelOrder":
            return self._cancel(action, t)
        if any(s.action_id == aid for s in self._ctx.action_states):
            self._ctx = add_instant_action(self._ctx, action)  # reports the reused id
            return InstantOutcome(aid, kind, ActionStatus.FAILED,
                                  f"instant action {aid!r} reuses an actionId")
        handler = self._handlers.get(kind)
        if handler is None:
            self._set_error(agent_error(
                AgentErrorType.INSTANT_ACTION, f"instant action type {kind!r} is not supported",
                (("actionId", aid), ("actionType", kind), ("topic", "instantActions"))))
            self._ctx = add_instant_action(self._ctx, action, ActionStatus.FAILED)
            return InstantOutcome(aid, kind, ActionStatus.FAILED, f"{kind!r} is not supported")
        status, why = handler(action, t)
        self._ctx = add_instant_action(self._ctx, action, status)
        return InstantOutcome(aid, kind, status, why or f"{kind} {status.value.lower()}")

    def _cancel(self, action: Action, t: float) -> InstantOutcome:
        keep = self.config.uninterruptible
        running = {a.action_id for a in self._runner.running() if a.action_type in keep}
        decision = cancel_order(self._ctx, action, uninterruptible=frozenset(running),
                                driving=self._driving)
        self._ctx = decision.context
        status = self._ctx.action_status(action.action_id) or ActionStatus.FAILED
        if decision.accepted:
            self._end_order_work(keep=frozenset(running),
                                 errors=(AgentErrorType.NO_ROUTE, AgentErrorType.NAVIGATION))
        return InstantOutcome(action.action_id, action.action_type, status, decision.reason)

    def _on_state_request(self, action: Action, t: float) -> tuple[ActionStatus, str | None]:
        # FINISHED once communicated: the state this event triggers communicates it
        return ActionStatus.FINISHED, None

    def _on_factsheet_request(self, action: Action,
                              t: float) -> tuple[ActionStatus, str | None]:
        self.factsheet_requested = True
        return ActionStatus.FINISHED, None

    def _on_start_pause(self, action: Action, t: float) -> tuple[ActionStatus, str | None]:
        # §6.8.1: no more driving; actions continue; the order resumes on stopPause
        self._paused = True
        return ActionStatus.FINISHED, None

    def _on_stop_pause(self, action: Action, t: float) -> tuple[ActionStatus, str | None]:
        if self._paused:
            self._paused = False
            self._fresh_plan()
        return ActionStatus.FINISHED, None

    def _on_start_charging(self, action: Action, t: float) -> tuple[ActionStatus, str | None]:
        why = self._charging_problem(action)
        if why is not None:
            return ActionStatus.FAILED, why
        self._charging = True
        return ActionStatus.FINISHED, None

    def _on_stop_charging(self, action: Action, t: float) -> tuple[ActionStatus, str | None]:
        if self._charging:
            self._charging = False
            self._fresh_plan()
        return ActionStatus.FINISHED, None

