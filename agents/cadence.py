"""One control period of an agent, as both runtimes do it: step, busy or not, state if due.

The in-process simulator (:class:`sim.runner.FleetRunner`) and the zenoh agent node
(:class:`agents.node.AgentNode`) run the same rule, from here, so that a lockstep run over
zenoh reproduces the in-process one:

- the controller steps and returns its command (v m/s, w rad/s);
- the AGV counts as busy unless its status is idle, parking or charging (utilisation);
- a VDA 5050 state is reported when the controller has an event to report
  (``state_event_pending``) or the steady period is up (§6.10: "at least every ...").

Example::

    cadence = AgentCadence(controller, state_period_s=1.0)
    out = cadence.step(t, observation, peers, battery_wh=3500.0)
    if out.state is not None:
        publish(out.state)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from agents.controller import AgentController
from agents.errors import AgentInputError
from agents.observation import ObservationLike, PeerLike, Peers
from fleet.protocol import State

__all__ = ["IDLE_STATUSES", "AgentCadence", "TickOutcome", "is_busy", "load_kg"]

IDLE_STATUSES = frozenset({"idle", "parking", "charging"})
"""Controller statuses that do not count as busy for the utilisation KPI."""

# A steady-rate state is due this close to the period, s: site times are sums of 0.1 s steps.
_PERIOD_SLACK_S = 1e-9


def load_kg(controller: AgentController) -> float:
    """The mass on board (kg) as the battery integration sees it: the loads' weights."""
    return controller.load_kg


def is_busy(controller: AgentController) -> bool:
    """Whether the AGV counts as working this period (not idle, parking or charging)."""
    return controller.status() not in IDLE_STATUSES


@dataclass(frozen=True)
class TickOutcome:
    """What one period produced: the command (v m/s, w rad/s), busy or not, and the state
    to report (None when none is due)."""

    command: tuple[float, float]
    busy: bool
    state: State | None


class AgentCadence:
    """Steps one controller and decides when its state is reported (see the module docstring).

    ``state_period_s``: the steady rate of the state, s (events come on top).
    """

    def __init__(self, controller: AgentController, *, state_period_s: float = 1.0) -> None:
        if not (math.isfinite(state_period_s) and state_period_s > 0):
            raise AgentInputError(f"AgentCadence: state_period_s must be > 0 s, "
                                  f"got {state_period_s}")
        self.controller = controller
        self.state_period_s = float(state_period_s)
        self.last_state_at = -math.inf

    def state_due(self, t: float) -> bool:
        """Whether a state is due at ``t`` s (an event pending, or the period is up)."""
        return (self.controller.state_event_pending
                or t - self.last_state_at >= self.state_period_s - _PERIOD_SLACK_S)

    def report(self, t: float) -> State:
        """The state at ``t`` s; the steady period restarts from here."""
        self.last_state_at = t
        return self.controller.state(t)

    def step(self, t: float, obs: ObservationLike, peers: Peers | Sequence[PeerLike], *,
             battery_wh: float | None) -> TickOutcome:
        """One period at ``t`` s: step, count busy, build the state if it is due."""
        ctl = self.controller
        command = ctl.step(t, obs, peers, battery_wh=battery_wh)
        busy = is_busy(ctl)
        state = self.report(t) if self.state_due(t) else None
        return TickOutcome(command, busy, state)
