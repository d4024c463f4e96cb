"""The order rules of VDA 5050 v2.1, as a pure state machine an AGV agent runs.

An :class:`OrderContext` is what the AGV holds of its order: ids, the nodes and edges
still to traverse (base and horizon), the action states, the order-related warnings
its state must report. Functions take a context and an input and return a new
context; nothing here raises for a bad *incoming* message, it returns a decision:

- :func:`decide_order` -- an ``order`` message (§6.6.2 Figure 8, §6.6.4): ACCEPTED
  (a new order), UPDATED (an order update stitched on), IGNORED (the same
  orderUpdateId again) or REJECTED (with the VDA 5050 error to report).
- :func:`cancel_order` -- the ``cancelOrder`` instant action (§6.6.3, §6.6.3.2), and
  :func:`settle_cancel` once the vehicle has stopped.
- :func:`traverse_node`, :func:`set_action_status`, :func:`add_instant_action` --
  the agent's own progress (§6.10.2, §6.11); these raise
  :class:`~fleet.protocol.errors.OrderRuleError` when the *agent* asks for
  something the rules forbid (driving into the horizon).

Example::

    decision = decide_order(ctx, order, position=pose)
    ctx = decision.context            # adopt it whatever the outcome
    if decision.accepted: ...         # start or extend driving

Choices where the specification is open (each also noted where it is made):

- Error types: the spec names ``validationError`` (malformed order, §6.6.4.1),
  ``orderError`` (actions or fields the AGV cannot use, §6.6.4.2),
  ``orderUpdateError`` (a deprecated update, §6.6.4.3) and ``noOrderToCancel``
  (§6.6.3.2). Figure 8 only says "reject order, throw error" for a new order while
  the AGV is busy and for a first node out of reach: those report ``orderError``;
  an update that does not continue from the decision point reports
  ``orderUpdateError``. Every error is a WARNING with references to headerId,
  topic, orderId and orderUpdateId (§7.1) and to the offending node, edge or action.
- Sequence ids: read strictly from §6.6.2 ("first node of an order receives a 0, the
  first edge then gets the 1, the second node then gets the 2, and so on"): along
  node, edge, node... each sequenceId is one more than the one before, and a new
  order starts at 0. An update starts at the decision point's sequenceId.
- Released flags (§6.6.1): the first node is released, the released elements form
  a prefix of the node-edge-node sequence, and the base ends on a node.
- Step (3) of Figure 8 counts the *order's* actions only: a running instant action
  does not make the AGV busy (new orders keep running instant actions, §6.10.6).
- A cancelOrder still RUNNING (the AGV stopping) also makes the AGV busy: a new
  order comes once the cancellation is FINISHED (§6.6.3, §6.6.3.1).
- Step (4), "close enough": within the first node's allowedDeviationXY, or the AGV's
  own tolerance when that is unset or 0 (§6.6.6), on the same map; with no pose to
  compare, only standing on it (lastNodeId) counts.
- Order-related warnings are reported until an order *or an update* is accepted
  (§6.6.4.1 says "until the vehicle has accepted a new order"; an accepted update
  also shows master control that its problem is gone). One warning per error
  type is kept, the latest.
- An update of a cancelled order is refused with ``orderUpdateError``: cancelOrder
  deletes the order (§6.8.1), so there is nothing left to update.
- cancelOrder clears all nodeStates and edgeStates at once: the simulated AGVs can
  stop between nodes (Figure 9, the "yes" branch).
- Equal orderUpdateId: ignored even if the content differs (§6.6.4.3, v2.1 wording).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum
from itertools import pairwise

from fleet.protocol.errors import OrderRuleError
from fleet.protocol.vda5050 import (
    Action,
    ActionState,
    ActionStatus,
    AgvPosition,
    Edge,
    EdgeState,
    Error,
    ErrorLevel,
    ErrorReference,
    Node,
    NodeState,
    Order,
)

__all__ = [
    "DEFAULT_CAPABILITIES",
    "IDLE",
    "AgvCapabilities",
    "ErrorType",
    "NodeRef",
    "OrderContext",
    "OrderDecision",
    "Outcome",
    "Problem",
    "add_instant_action",
    "cancel_order",
    "capability_problems",
    "decide_order",
    "order_structure_problems",
    "reject",
    "set_action_status",
    "settle_cancel",
    "traverse_node",
]

CANCEL_ORDER = "cancelOrder"
_TERMINAL = frozenset({ActionStatus.FINISHED, ActionStatus.FAILED})
_MAX_DESCRIBED = 5  # problems spelled out in one error's description


class ErrorType(StrEnum):
    """The errorType values of the order rules."""

    VALIDATION = "validationError"        # §6.6.4.1: malformed order
    ORDER = "orderError"                  # §6.6.4.2 cannot use; also busy, out of reach
    ORDER_UPDATE = "orderUpdateError"     # §6.6.4.3: deprecated or not stitching
    NO_ORDER_TO_CANCEL = "noOrderToCancel"  # §6.6.3.2


class Outcome(StrEnum):
    """What became of an order message (or of a cancelOrder)."""

    ACCEPTED = "accepted"    # a new order (or a cancelOrder that took effect)
    UPDATED = "updated"      # an order update, stitched onto the current order
    IGNORED = "ignored"      # the orderUpdateId the AGV already has (§6.6.4.3, last paragraph)
    REJECTED = "rejected"    # not taken; ``errors`` say why


@dataclass(frozen=True)
class NodeRef:
    """A node of an order: its id and its sequenceId."""

    node_id: str
    sequence_id: int


@dataclass(frozen=True)
class Problem:
    """One reason to reject, with the references (key, value) that locate it (§7.1)."""

    reason: str
    references: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class AgvCapabilities:
    """What the AGV can use; orders asking for more get ``orderError`` (§6.6.4.2).

    ``action_types`` None accepts any action type; ``map_ids`` None accepts any map.
    ``position_tolerance_m`` (m) is the manufacturer's tolerance used when a node's
    ``allowedDeviationXY`` is unset or 0 (§6.6.6).
    """

    action_types: frozenset[str] | None = None
    require_node_positions: bool = True
    supports_trajectories: bool = False
    supports_corridors: bool = False
    map_ids: frozenset[str] | None = None
    position_tolerance_m: float = 0.5


DEFAULT_CAPABILITIES = AgvCapabilities()


@dataclass(frozen=True)
class OrderContext:
    """What the AGV holds of its order; the order part of its ``state`` message.

    ``nodes`` and ``edges`` are those still to traverse, base then horizon, as received
    (with their actions). ``actions`` are every action whose state is reported (order
    and instant), for looking up parameters. ``errors`` are the order-related warnings.
    """

    order_id: str = ""
    order_update_id: int = 0
    last_node_id: str = ""
    last_node_sequence_id: int = 0
    nodes: tuple[Node, ...] = ()
    edges: tuple[Edge, ...] = ()
    action_states: tuple[ActionState, ...] = ()
    actions: tuple[Action, ...] = ()
    instant_action_ids: frozenset[str] = field(default_factory=frozenset)
    errors: tuple[Error, ...] = ()
    cancelled: bool = False
    cancel_action_id: str | None = None

    @property
    def node_states(self) -> tuple[NodeState, ...]:
        """The ``nodeStates`` of the state message."""
        return tuple(
            NodeState(
                node_id=n.node_id,
                sequence_id=n.sequence_id,
                node_description=n.node_description,
                released=n.released,
                node_position=n.node_position,
            )
            for n in self.nodes
        )

    @property
    def edge_states(self) -> tuple[EdgeState, ...]:
        """The ``edgeStates`` of the state message."""
        return tuple(
            EdgeState(
                edge_id=e.edge_id,
                sequence_id=e.sequence_id,
                edge_description=e.edge_description,
                released=e.released,
                trajectory=e.trajectory,
            )
            for e in self.edges
        )

    @property
    def decision_point(self) -> NodeRef:
        """The last node of the base (§6.6.2): the last released node still ahead, or
        the last traversed node when the whole base is done."""
        released = [n for n in self.nodes if n.released]
        if released:
            return NodeRef(released[-1].node_id, released[-1].sequence_id)
        return NodeRef(self.last_node_id, self.last_node_sequence_id)

    @property
    def executing(self) -> bool:
        """Step (3) of Figure 8: nodes left (base or horizon), an order action not over, or
        a cancelOrder still stopping the AGV (§6.6.3.1: a new order comes after it)."""
        return bool(self.nodes) or self.order_actions_running or self.cancel_action_id is not None

    @property
    def order_actions_running(self) -> bool:
        """Whether an action of the order (not an instant action) is neither FINISHED nor FAILED."""
        return any(
            s.action_status not in _TERMINAL
            for s in self.action_states
            if s.action_id not in self.instant_action_ids
        )

    @property
    def next_node(self) -> Node | None:
        """The next node to traverse, or None."""
        return self.nodes[0] if self.nodes else None

    @property
    def base_nodes(self) -> tuple[Node, ...]:
        return tuple(n for n in self.nodes if n.released)

    @property
    def horizon_nodes(self) -> tuple[Node, ...]:
        return tuple(n for n in self.nodes if not n.released)

    def action(self, action_id: str) -> Action | None:
        """The action with ``action_id`` (order or instant), or None."""
        return next((a for a in self.actions if a.action_id == action_id), None)

    def action_status(self, action_id: str) -> ActionStatus | None:
        """The current status of ``action_id``, or None if the AGV has no such action."""
        state = next((s for s in self.action_states if s.action_id == action_id), None)
        return None if state is None else state.action_status


IDLE = OrderContext()
"""A freshly started AGV: no order, nothing to report."""


@dataclass(frozen=True)
class OrderDecision:
    """The result of :func:`decide_order` or :func:`cancel_order`.

    ``context`` is the context to adopt whatever the outcome (a rejection adds its
    warning to ``context.errors``); ``errors`` are the errors this decision raised;
    ``reason`` is one line for the log.
    """

    outcome: Outcome
    context: OrderContext
    reason: str
    errors: tuple[Error, ...] = ()

    @property
    def accepted(self) -> bool:
        """True for a new order or an update that the AGV now executes."""
        return self.outcome in (Outcome.ACCEPTED, Outcome.UPDATED)


# -- checks ---------------------------------------------------------------------------------


def _sequence(order: Order) -> list[Node | Edge]:
    items: list[Node | Edge] = []
    for i, node in enumerate(order.nodes):
        items.append(node)
        if i < len(order.edges):
            items.append(order.edges[i])
    return items


def _element_ref(item: Node | Edge) -> tuple[str, str]:
    return ("nodeId", item.node_id) if isinstance(item, Node) else ("edgeId", item.edge_id)


def order_structure_problems(order: Order) -> list[Problem]:
    """What makes ``order`` malformed beyond its JSON types (§6.6.1, §6.6.2).

    Checked: a non-empty orderId; at least one node; one edge fewer than nodes; edge
    i joins node i to node i+1; sequenceIds step by one along node, edge, node...;
    the first node is released, the released elements are a prefix and the base
    ends on a node; actionIds are unique within the message.
    """
    problems: list[Problem] = []
    if not order.order_id:
        problems.append(Problem("orderId is empty", (("orderId", ""),)))
    if not order.nodes:
        problems.append(Problem("an order needs at least one node (§6.6.1)"))
        return problems
    if len(order.edges) != len(order.nodes) - 1:
        problems.append(
            Problem(
                f"{len(order.nodes)} nodes need {len(order.nodes) - 1} edges, "
                f"got {len(order.edges)} (§6.6.1)"
            )
        )
    for i, edge in enumerate(order.edges[: len(order.nodes) - 1]):
        start, end = order.nodes[i], order.nodes[i + 1]
        if edge.start_node_id != start.node_id or edge.end_node_id != end.node_id:
            problems.append(
                Problem(
                    f"edge {edge.edge_id!r} runs {edge.start_node_id!r} -> {edge.end_node_id!r}, "
                    f"but lies between nodes {start.node_id!r} and {end.node_id!r}",
                    (("edgeId", edge.edge_id),),
                )
            )
    items = _sequence(order)
    for before, after in pairwise(items):
        if after.sequence_id != before.sequence_id + 1:
            problems.append(
                Problem(
                    f"sequenceId {after.sequence_id} of {_element_ref(after)[1]!r} should be "
                    f"{before.sequence_id + 1}, one more than {_element_ref(before)[1]!r} (§6.6.2)",
                    (_element_ref(after),),
                )
            )
            break
    if not order.nodes[0].released:
        problems.append(
            Problem(
                f"the first node {order.nodes[0].node_id!r} is not released: "
                "an order starts in its base",
                (("nodeId", order.nodes[0].node_id),),
            )
        )
    released = [item.released for item in items]
    base_length = released.index(False) if False in released else len(released)
    if any(released[base_length:]):
        late = items[base_length + released[base_length:].index(True)]
        problems.append(
            Problem(
                f"{_element_ref(late)[1]!r} is released after an unreleased element (§6.6.1)",
                (_element_ref(late),),
            )
        )
    elif base_length and isinstance(items[base_length - 1], Edge):
        last = items[base_length - 1]
        problems.append(
            Problem(
                f"edge {_element_ref(last)[1]!r} is released but its end node is not (§6.6.1)",
                (_element_ref(last),),
            )
        )
    seen: set[str] = set()
    for action in _order_actions(order.nodes, order.edges):
        if action.action_id in seen:
            problems.append(
                Problem(
                    f"actionId {action.action_id!r} is used twice in this order",
                    (("actionId", action.action_id),),
                )
            )
        seen.add(action.action_id)
    return problems


def capability_problems(order: Order, capabilities: AgvCapabilities) -> list[Problem]:
    """Actions and fields of ``order`` that this AGV cannot use (§6.6.4.2, §6.7.1)."""
    problems: list[Problem] = []
    allowed = capabilities.action_types
    for action in _order_actions(order.nodes, order.edges):
        if allowed is not None and action.action_type not in allowed:
            problems.append(
                Problem(
                    f"action type {action.action_type!r} is not supported",
                    (("actionId", action.action_id), ("actionType", action.action_type)),
                )
            )
    for node in order.nodes:
        pos = node.node_position
        if pos is None:
            if capabilities.require_node_positions and node.released:
                problems.append(
                    Problem(
                        f"node {node.node_id!r} has no nodePosition, which this AGV needs",
                        (("nodeId", node.node_id),),
                    )
                )
        elif capabilities.map_ids is not None and pos.map_id not in capabilities.map_ids:
            problems.append(
                Problem(
                    f"node {node.node_id!r} is on map {pos.map_id!r}, which this AGV does not have",
                    (("nodeId", node.node_id), ("mapId", pos.map_id)),
                )
            )
    for edge in order.edges:
        if edge.trajectory is not None and not capabilities.supports_trajectories:
            problems.append(
                Problem(
                    f"edge {edge.edge_id!r} has a trajectory; this AGV plans its own path",
                    (("edgeId", edge.edge_id), ("field", "trajectory")),
                )
            )
        if edge.corridor is not None and not capabilities.supports_corridors:
            problems.append(
                Problem(
                    f"edge {edge.edge_id!r} has a corridor, which this AGV cannot use",
                    (("edgeId", edge.edge_id), ("field", "corridor")),
                )
            )
    return problems


def _unreachable(
    ctx: OrderContext, node: Node, position: AgvPosition | None, tolerance_m: float
) -> str | None:
    """Why the first node of a new order is not trivially reachable (§6.6.1), or None."""
    pos = node.node_position
    if pos is not None and position is not None:
        if pos.map_id != position.map_id:
            return (
                f"first node {node.node_id!r} is on map {pos.map_id!r}, "
                f"the AGV on {position.map_id!r}"
            )
        allowed = pos.allowed_deviation_xy or tolerance_m
        distance = math.hypot(pos.x - position.x, pos.y - position.y)
        if distance > allowed:
            return (
                f"first node {node.node_id!r} is {distance:.2f} m from the AGV, "
                f"more than the allowed {allowed:.2f} m"
            )
        return None
    if node.node_id == ctx.last_node_id:
        return None
    return (
        f"first node {node.node_id!r} is not the node the AGV stands on "
        f"({ctx.last_node_id!r}) and its distance cannot be checked"
    )


# -- decisions ------------------------------------------------------------------------------


def decide_order(
    ctx: OrderContext,
    order: Order,
    *,
    position: AgvPosition | None = None,
    capabilities: AgvCapabilities = DEFAULT_CAPABILITIES,
) -> OrderDecision:
    """Accept, update, ignore or reject ``order`` (§6.6.2 Figure 8, steps 1 to 9).

    ``position`` is the AGV's current pose, used to check that a new order's first node
    is trivially reachable (step 4); without it the AGV must stand on that node.
    """
    problems = order_structure_problems(order)                            # (1)
    if problems:
        return reject(ctx, order, ErrorType.VALIDATION, "malformed order", problems)
    problems = capability_problems(order, capabilities)
    if problems:
        return reject(ctx, order, ErrorType.ORDER, "asks for what the AGV cannot do", problems)
    if order.order_id != ctx.order_id:                                      # (2) new order
        return _decide_new(ctx, order, position, capabilities)
    if ctx.cancelled:
        return reject(
            ctx, order, ErrorType.ORDER_UPDATE, "update of a cancelled order",
            [Problem(f"order {order.order_id!r} was cancelled; send a new orderId (§6.6.3.1)")],
        )
    if order.order_update_id < ctx.order_update_id:                         # (5)
        return reject(
            ctx, order, ErrorType.ORDER_UPDATE, "deprecated order update",
            [Problem(
                f"orderUpdateId {order.order_update_id} is lower than the current "
                f"{ctx.order_update_id} (§6.6.4.3)"
            )],
        )
    if order.order_update_id == ctx.order_update_id:                        # (6)
        return OrderDecision(
            Outcome.IGNORED, ctx,
            f"order {order.order_id!r} update {order.order_update_id} already on the AGV",
        )
    return _decide_update(ctx, order)                                       # (7), (8)


def _decide_new(
    ctx: OrderContext, order: Order, position: AgvPosition | None, capabilities: AgvCapabilities
) -> OrderDecision:
    if ctx.executing:                                                       # (3)
        left = len(ctx.nodes)
        return reject(
            ctx, order, ErrorType.ORDER, "AGV is busy",
            [Problem(
                f"the AGV is still executing order {ctx.order_id!r} ({left} node(s) left or "
                f"actions running); cancel it first or send an update of it",
                (("currentOrderId", ctx.order_id),),
            )],
        )
    first = order.nodes[0]
    if first.sequence_id != 0:
        return reject(
            ctx, order, ErrorType.VALIDATION, "malformed order",
            [Problem(
                f"a new order starts at sequenceId 0, got {first.sequence_id} (§6.6.2)",
                (("nodeId", first.node_id),),
            )],
        )
    far = _unreachable(ctx, first, position, capabilities.position_tolerance_m)  # (4)
    if far is not None:
        return reject(
            ctx, order, ErrorType.ORDER, "first node out of reach",
            [Problem(far, (("nodeId", first.node_id),))],
        )
    # running instant actions survive a new order; everything else is replaced (§6.10.6)
    kept_states = tuple(
        s for s in ctx.action_states
        if s.action_id in ctx.instant_action_ids and s.action_status not in _TERMINAL
    )
    kept_ids = {s.action_id for s in kept_states}
    order_actions = list(_order_actions(order.nodes, order.edges))
    clashes = [
        Problem(
            f"actionId {a.action_id!r} is already used by a running instant action",
            (("actionId", a.action_id),),
        )
        for a in order_actions
        if a.action_id in kept_ids
    ]
    if clashes:
        return reject(ctx, order, ErrorType.VALIDATION, "malformed order", clashes)
    new_ctx = OrderContext(
        order_id=order.order_id,
        order_update_id=order.order_update_id,
        last_node_id=ctx.last_node_id,
        last_node_sequence_id=ctx.last_node_sequence_id,
        nodes=order.nodes,
        edges=order.edges,
        action_states=kept_states + _waiting(order_actions),
        actions=tuple(a for a in ctx.actions if a.action_id in kept_ids) + tuple(order_actions),
        instant_action_ids=frozenset(kept_ids),
    )
    return OrderDecision(
        Outcome.ACCEPTED, new_ctx,
        f"accepted order {order.order_id!r} update {order.order_update_id}: "
        f"{len(order.nodes)} node(s), {sum(n.released for n in order.nodes)} released",
    )


def _decide_update(ctx: OrderContext, order: Order) -> OrderDecision:
    first = order.nodes[0]
    point = ctx.decision_point
    if (first.node_id, first.sequence_id) != (point.node_id, point.sequence_id):
        if ctx.executing:                                                   # (7)
            why = (
                f"the update starts at {first.node_id!r}/{first.sequence_id}, not at the "
                f"decision point {point.node_id!r}/{point.sequence_id} (§6.6.2)"
            )
        else:                                                               # (8)
            why = (
                f"the update starts at {first.node_id!r}/{first.sequence_id}, not at the last "
                f"traversed node {point.node_id!r}/{point.sequence_id} (§6.6.2)"
            )
        return reject(
            ctx, order, ErrorType.ORDER_UPDATE, "update does not stitch",
            [Problem(why, (("nodeId", first.node_id),))],
        )
    # The old horizon is dropped; the base cannot change, and the stitching node keeps the
    # content of the message that released it (§6.6.2).
    horizon_actions = {
        a.action_id for a in _order_actions(
            [n for n in ctx.nodes if not n.released], [e for e in ctx.edges if not e.released]
        )
    }
    kept_states = tuple(s for s in ctx.action_states if s.action_id not in horizon_actions)
    new_actions = list(_order_actions(order.nodes[1:], order.edges))
    taken = {s.action_id for s in kept_states}
    clashes = [
        Problem(
            f"actionId {a.action_id!r} is already used by this order",
            (("actionId", a.action_id),),
        )
        for a in new_actions
        if a.action_id in taken
    ]
    if clashes:
        return reject(ctx, order, ErrorType.VALIDATION, "malformed order update", clashes)
    new_ctx = replace(
        ctx,
        order_update_id=order.order_update_id,
        nodes=tuple(n for n in ctx.nodes if n.released) + order.nodes[1:],
        edges=tuple(e for e in ctx.edges if e.released) + order.edges,
        action_states=kept_states + _waiting(new_actions),
        actions=tuple(a for a in ctx.actions if a.action_id not in horizon_actions)
        + tuple(new_actions),
        errors=(),
    )
    return OrderDecision(
        Outcome.UPDATED, new_ctx,
        f"order {order.order_id!r} updated to {order.order_update_id}: "
        f"{len(order.nodes) - 1} node(s) appended at {point.node_id!r}/{point.sequence_id}",
    )


def reject(
    ctx: OrderContext,
    order: Order,
    error_type: ErrorType,
    summary: str,
    problems: Sequence[Problem],
) -> OrderDecision:
    """Reject ``order`` with one WARNING of ``error_type`` (§6.6.4): references to headerId,
    topic, orderId, orderUpdateId and the problems' own; the first problems described.

    ``ctx`` is the context the AGV keeps (the one it had before the order); the error
    replaces an earlier one of its type there. For any rule that rejects an order (these
    rules, or an agent's own checks of its map).
    """
    refs: list[tuple[str, str]] = [
        ("headerId", str(order.header_id)),
        ("topic", "order"),
        ("orderId", order.order_id),
        ("orderUpdateId", str(order.order_update_id)),
    ]
    for problem in problems:
        refs.extend(r for r in problem.references if r not in refs)
    described = "; ".join(p.reason for p in problems[:_MAX_DESCRIBED])
    if len(problems) > _MAX_DESCRIBED:
        described += f"; and {len(problems) - _MAX_DESCRIBED} more"
    error = _error(error_type, described, refs)
    return OrderDecision(
        Outcome.REJECTED,
        _with_error(ctx, error),
        f"rejected order {order.order_id!r} update {order.order_update_id} "
        f"({summary}): {described}",
        (error,),
    )


def _error(error_type: ErrorType, description: str, refs: Iterable[tuple[str, str]]) -> Error:
    return Error(
        error_type=error_type.value,
        error_references=tuple(ErrorReference(reference_key=k, reference_value=v) for k, v in refs),
        error_description=description,
        error_level=ErrorLevel.WARNING,
    )


def _with_error(ctx: OrderContext, error: Error) -> OrderContext:
    # the latest warning of a type replaces the earlier one, so the list stays short
    others = tuple(e for e in ctx.errors if e.error_type != error.error_type)
    return replace(ctx, errors=(*others, error))


def _order_actions(nodes: Iterable[Node], edges: Iterable[Edge]) -> Iterable[Action]:
    for node in nodes:
        yield from node.actions
    for edge in edges:
        yield from edge.actions


def _waiting(actions: Iterable[Action]) -> tuple[ActionState, ...]:
    return tuple(
        ActionState(
            action_id=a.action_id,
            action_type=a.action_type,
            action_description=a.action_description,
            action_status=ActionStatus.WAITING,
        )
        for a in actions
    )


# -- cancelOrder (§6.6.3) -------------------------------------------------------------------


def cancel_order(
    ctx: OrderContext,
    action: Action,
    *,
    uninterruptible: frozenset[str] = frozenset(),
    driving: bool = False,
) -> OrderDecision:
    """Apply the ``cancelOrder`` instant action ``action`` (§6.6.3, Figure 9).

    With an order: nodeStates and edgeStates are cleared, waiting order actions and
    running ones that can be interrupted become FAILED, the ids of the order are kept;
    the cancelOrder action is RUNNING while the AGV still drives (``driving``) or an
    action in ``uninterruptible`` still runs, FINISHED otherwise (then call
    :func:`settle_cancel` as the AGV stops). Outcome ACCEPTED.

    Without one (no order, the order is done, or it was already cancelled): the
    cancelOrder action is FAILED and a ``noOrderToCancel`` WARNING references its
    actionId (§6.6.3.2). Outcome REJECTED.
    """
    if action.action_type != CANCEL_ORDER:
        raise OrderRuleError(f"cancel_order got a {action.action_type!r} action")
    if not ctx.order_id or ctx.cancelled or not ctx.executing:
        error = _error(
            ErrorType.NO_ORDER_TO_CANCEL,
            "cancelOrder received, but the AGV has no order to cancel"
            + (f" (order {ctx.order_id!r} was already cancelled)" if ctx.cancelled else ""),
            [("actionId", action.action_id), ("topic", "instantActions")],
        )
        failed = _instant(ctx, action, ActionStatus.FAILED)
        return OrderDecision(
            Outcome.REJECTED, _with_error(failed, error),
            f"cancelOrder {action.action_id!r}: no order to cancel", (error,),
        )
    states: list[ActionState] = []
    still_running = False
    for state in ctx.action_states:
        if state.action_id in ctx.instant_action_ids or state.action_status in _TERMINAL:
            states.append(state)
        elif state.action_status != ActionStatus.WAITING and state.action_id in uninterruptible:
            states.append(state)
            still_running = True
        else:
            states.append(state.model_copy(update={"action_status": ActionStatus.FAILED}))
    busy = still_running or driving
    cancelled = replace(
        ctx,
        nodes=(),
        edges=(),
        action_states=tuple(states),
        cancelled=True,
        cancel_action_id=action.action_id if busy else None,
    )
    status = ActionStatus.RUNNING if busy else ActionStatus.FINISHED
    return OrderDecision(
        Outcome.ACCEPTED, _instant(cancelled, action, status),
        f"cancelOrder {action.action_id!r}: order {ctx.order_id!r} cancelled"
        + (" (stopping)" if busy else ""),
    )


def settle_cancel(ctx: OrderContext, *, driving: bool) -> OrderContext:
    """Finish a RUNNING cancelOrder once the AGV stands still and no order action runs."""
    if ctx.cancel_action_id is None or driving or ctx.order_actions_running:
        return ctx
    done = set_action_status(ctx, ctx.cancel_action_id, ActionStatus.FINISHED)
    return replace(done, cancel_action_id=None)


# -- the agent's own progress ---------------------------------------------------------------


def add_instant_action(
    ctx: OrderContext, action: Action, status: ActionStatus = ActionStatus.WAITING
) -> OrderContext:
    """Report a received instant action (other than cancelOrder) in the action states (§6.9).

    An actionId the AGV already reports is not added twice: the context gets a
    ``validationError`` warning naming it instead.
    """
    if action.action_type == CANCEL_ORDER:
        raise OrderRuleError("use cancel_order() for cancelOrder")
    if any(s.action_id == action.action_id for s in ctx.action_states):
        return _with_error(
            ctx,
            _error(
                ErrorType.VALIDATION,
                f"instant action {action.action_id!r} reuses an actionId the AGV already has",
                [("actionId", action.action_id), ("topic", "instantActions")],
            ),
        )
    return _instant(ctx, action, status)


def _instant(ctx: OrderContext, action: Action, status: ActionStatus) -> OrderContext:
    state = ActionState(
        action_id=action.action_id,
        action_type=action.action_type,
        action_description=action.action_description,
        action_status=status,
    )
    others = tuple(s for s in ctx.action_states if s.action_id != action.action_id)
    return replace(
        ctx,
        action_states=(*others, state),
        actions=(*(a for a in ctx.actions if a.action_id != action.action_id), action),
        instant_action_ids=ctx.instant_action_ids | {action.action_id},
    )


def set_action_status(
    ctx: OrderContext, action_id: str, status: ActionStatus, result_description: str | None = None
) -> OrderContext:
    """The context with ``action_id`` in ``status``; raises OrderRuleError for an unknown id."""
    found = False
    states: list[ActionState] = []
    for state in ctx.action_states:
        if state.action_id == action_id:
            found = True
            update: dict[str, object] = {"action_status": status}
            if result_description is not None:
                update["result_description"] = result_description
            state = state.model_copy(update=update)
        states.append(state)
    if not found:
        raise OrderRuleError(f"the AGV has no action {action_id!r}")
    return replace(ctx, action_states=tuple(states))


def traverse_node(ctx: OrderContext, sequence_id: int | None = None) -> OrderContext:
    """Report the next node as traversed (§6.10.2): it leaves ``nodes``, the edge leading
    to it leaves ``edges``, and it becomes ``last_node_id``/``last_node_sequence_id``.

    ``sequence_id``, if given, must be the next node's. Raises OrderRuleError if there is
    no next node, if it is another one, or if it is in the horizon: the AGV may not
    traverse what master control has not released (§6.6.1).
    """
    node = ctx.next_node
    if node is None:
        raise OrderRuleError("no node left to traverse")
    if sequence_id is not None and node.sequence_id != sequence_id:
        raise OrderRuleError(
            f"the next node is {node.node_id!r}/{node.sequence_id}, not sequenceId {sequence_id}"
        )
    if not node.released:
        raise OrderRuleError(
            f"node {node.node_id!r}/{node.sequence_id} is in the horizon (not released): "
            "the AGV must stop at the decision point"
        )
    return replace(
        ctx,
        nodes=ctx.nodes[1:],
        edges=tuple(e for e in ctx.edges if e.sequence_id > node.sequence_id),
        last_node_id=node.node_id,
        last_node_sequence_id=node.sequence_id,
    )
