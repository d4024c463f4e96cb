"""The agent's errors: the named exception for bad input, and the VDA 5050 errors it reports.

Two kinds, kept apart:

- :class:`AgentInputError` is raised when the *caller* of an
  :class:`~agents.controller.AgentController` passes something unusable (a
  non-finite pose, a negative dwell time, peers with mismatched arrays). It
  says what and where.
- The ``errors`` of the VDA 5050 state (§6.10.5) report what happened to the
  *vehicle*: they are returned as :class:`~fleet.protocol.vda5050.Error` models,
  never raised. The specification names only ``validationError``,
  ``orderError``, ``orderUpdateError`` and ``noOrderToCancel`` (left to
  :mod:`fleet.protocol.order_rules`); ``errorType`` is otherwise free, and the
  agent uses the camelCase types of :class:`AgentErrorType`.

Choices:

- An order whose goal nodes the AGV cannot reach on its map (off the map, in a
  wall, too close to one for the footprint, walled off from the previous
  node), or with edge actions, is rejected with the specification's
  ``orderError`` (§6.6.4.2, "fields that it cannot use"), references naming the
  node or edge, so that master control treats it like any other rejection.
- ``noRouteError`` (WARNING): the planner finds no path to the node it drives
  to *after* acceptance (something unknown blocks the way); it retries and the
  warning goes when a path is found.
- ``navigationError``: WARNING while the planner recovers from being stuck;
  FATAL when it has given up (the AGV stands still until the order is
  cancelled: a person must look, §6.10.5).
- ``chargingError``, ``loadHandlingError`` (WARNING): a startCharging away from
  a charger, a pick with the deck full or a drop with nothing on it; the action
  is FAILED and referenced (§7.1). ``instantActionError`` (WARNING): an instant
  action type the AGV does not know, reported FAILED.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from enum import StrEnum

from fleet.protocol import (
    Error,
    ErrorLevel,
    ErrorReference,
    ErrorType,
    Order,
    OrderContext,
    OrderDecision,
    Problem,
)
from fleet.protocol.order_rules import reject

__all__ = [
    "AgentErrorType",
    "AgentInputError",
    "agent_error",
    "reject_order",
]


class AgentInputError(ValueError):
    """Bad input from the controller's caller: the message names the argument and the problem."""


class AgentErrorType(StrEnum):
    """The errorType values the agent itself reports (beyond the order rules')."""

    NO_ROUTE = "noRouteError"
    NAVIGATION = "navigationError"
    CHARGING = "chargingError"
    LOAD_HANDLING = "loadHandlingError"
    INSTANT_ACTION = "instantActionError"


def agent_error(error_type: AgentErrorType | str, description: str,
                references: Iterable[tuple[str, str]] = (), *,
                level: ErrorLevel = ErrorLevel.WARNING, hint: str | None = None) -> Error:
    """A VDA 5050 error with ``(key, value)`` references (§7.1)."""
    refs = tuple(ErrorReference(reference_key=k, reference_value=v) for k, v in references)
    return Error(error_type=str(error_type), error_references=refs or None,
                 error_description=description, error_hint=hint, error_level=level)


def reject_order(ctx: OrderContext, order: Order, problems: Sequence[Problem], *,
                 summary: str = "cannot drive to it") -> OrderDecision:
    """Reject ``order`` with an ``orderError`` as the order rules do
    (:func:`fleet.protocol.order_rules.reject`, §6.6.4.2).

    ``ctx`` is the context the AGV keeps (the one it had before the order); the warning
    replaces an earlier ``orderError`` in it, so the list stays short.
    """
    return reject(ctx, order, ErrorType.ORDER, summary, problems)
