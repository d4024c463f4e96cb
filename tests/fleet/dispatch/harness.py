"""A real Dispatcher driven by scripted agents: no World, no AgentController.

Each :class:`ScriptedAgent` answers the dispatcher's orders and instant actions the way a
VDA 5050 agent does, but moves only when the test says so: :meth:`ScriptedAgent.arrive`
puts it on the next node of its order and starts that node's actions (a pick, a drop,
``startCharging``), :meth:`ScriptedAgent.finish` ends them (a pick puts the load on board,
a drop takes it off, ``startCharging`` starts charging). ``cancelOrder`` drops what is left
of the order and fails its unfinished actions, as a real agent does.

:class:`Harness` holds the dispatcher (on a real SQLite store), the agents and the site
time: :meth:`Harness.step` lets time pass, sends every agent's state and ticks the
dispatcher, whose orders reach the agents at once. A job's whole life in a few lines::

    h = Harness(site, tmp_path / "jobs.db")
    job = h.submit(JobSpec(pickup="A", dropoff="B", load=Load(mass_kg=200)))
    h.step()                          # the round assigns it, the order goes out
    agent = h.agent_of(job.id)
    agent.arrive(); h.step()          # at A: picking
    agent.finish(); h.step()          # loaded: to the drop-off
    agent.arrive(); agent.finish(); h.step()   # dropped: done

Site time in s, poses in m and rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from fleet.dispatch.dispatcher import Dispatcher, DispatcherConfig, Outgoing
from fleet.dispatch.store import JobStore
from fleet.jobs import Job, JobSpec
from fleet.protocol.builders import agv_position, battery_state, build_state
from fleet.protocol.header import HeaderCounter
from fleet.protocol.order_rules import OrderContext
from fleet.protocol.topics import Subtopic
from fleet.protocol.vda5050 import (
    Action,
    ActionState,
    ActionStatus,
    Error,
    ErrorLevel,
    ErrorReference,
    InstantActions,
    Load,
    Node,
    Order,
    State,
)
from fleet.protocol.wire import site_timestamp
from fleet.site import Site

__all__ = ["STEP_S", "Harness", "ScriptedAgent"]

_TERMINAL = (ActionStatus.FINISHED, ActionStatus.FAILED)

STEP_S = DispatcherConfig().round_period_s
"""A step of :meth:`Harness.step` (s): one round period, so that a round may run at each."""


@dataclass
class ScriptedAgent:
    """One AGV that does what its orders say, a step at a time, when told to."""

    serial: str
    pose: tuple[float, float, float]
    map_id: str
    battery_percent: float = 100.0
    charging: bool = False
    order_id: str = ""
    last_node_id: str = ""
    last_node_sequence_id: int = 0
    nodes: list[Node] = field(default_factory=list)          # still to traverse
    actions: dict[str, Action] = field(default_factory=dict)
    statuses: dict[str, ActionStatus] = field(default_factory=dict)
    loads: list[Load] = field(default_factory=list)
    errors: list[Error] = field(default_factory=list)
    orders: list[Order] = field(default_factory=list)        # every order received
    instant: list[Action] = field(default_factory=list)      # every instant action received
    lose_next: int = 0                  # messages to lose on the way (never received)
    _headers: HeaderCounter = field(default_factory=HeaderCounter)

    # ------------------------------------------------------------ messages in
    def on_order(self, order: Order) -> None:
        """Take a new order (a re-send of the current one changes nothing): its first node
        is where the AGV stands, traversed at once."""
        if self._lost():
            return
        self.orders.append(order)
        if order.order_id == self.order_id:
            return
        first, *rest = order.nodes
        self.order_id = order.order_id
        self.last_node_id, self.last_node_sequence_id = first.node_id, first.sequence_id
        self.nodes = list(rest)
        self.actions = {a.action_id: a for n in order.nodes for a in n.actions}
        self.statuses = dict.fromkeys(self.actions, ActionStatus.WAITING)
        self.errors = []

    def on_instant_actions(self, message: InstantActions) -> None:
        """``cancelOrder`` ends the order (its unfinished actions FAILED); ``stopCharging``
        stops charging; any other instant action (``goToRefuge``) is noted, nothing more."""
        if self._lost():
            return
        for action in message.actions:
            self.instant.append(action)
            if action.action_type == "cancelOrder":
                self.nodes = []
                for action_id, status in self.statuses.items():
                    if status not in _TERMINAL:
                        self.statuses[action_id] = ActionStatus.FAILED
            elif action.action_type == "stopCharging":
                self.charging = False

    def _lost(self) -> bool:
        if self.lose_next > 0:
            self.lose_next -= 1
            return True
        return False

    # ------------------------------------------------------------- the script
    def arrive(self) -> str:
        """Drive to the next node of the order and start its actions; the node's id."""
        node = self.nodes.pop(0)
        assert node.node_position is not None
        self.pose = (node.node_position.x, node.node_position.y,
                     node.node_position.theta or 0.0)
        self.last_node_id, self.last_node_sequence_id = node.node_id, node.sequence_id
        for action in node.actions:
            self.statuses[action.action_id] = ActionStatus.RUNNING
        return node.node_id

    def finish(self) -> None:
        """End the running actions: a pick loads, a drop unloads, startCharging charges."""
        for action_id, status in self.statuses.items():
            if status is not ActionStatus.RUNNING:
                continue
            kind = self.actions[action_id].action_type
            if kind == "pick":
                self.loads = [Load(load_id=action_id)]
            elif kind == "drop":
                self.loads = []
            elif kind == "startCharging":
                self.charging = True
            self.statuses[action_id] = ActionStatus.FINISHED

    def fail(self) -> None:
        """The running actions fail (a pick or drop that could not be done)."""
        for action_id, status in self.statuses.items():
            if status is ActionStatus.RUNNING:
                self.statuses[action_id] = ActionStatus.FAILED

    def run_order(self) -> None:
        """The whole order at once: every node reached, every action finished."""
        while self.nodes:
            self.arrive()
            self.finish()

    def reject(self, error_type: str = "orderError") -> None:
        """Refuse the current order, as an agent does with an order it cannot use."""
        self.errors = [Error(error_type=error_type, error_level=ErrorLevel.WARNING,
                             error_description="scripted rejection",
                             error_references=(ErrorReference(reference_key="orderId",
                                                              reference_value=self.order_id),))]
        self.nodes = []
        self.statuses = {}

    def no_route(self, blocked: bool = True) -> None:
        """Report (or stop reporting) that the planner finds no way to the next node."""
        self.errors = [Error(error_type="noRouteError", error_level=ErrorLevel.WARNING)] \
            if blocked else []

    # ------------------------------------------------------------ state out
    def state(self, t: float) -> State:
        """The VDA 5050 state of the agent at site time ``t``."""
        header = self._headers.header("scripted", self.serial, Subtopic.STATE,
                                      site_timestamp(t))
        ctx = OrderContext(
            order_id=self.order_id, last_node_id=self.last_node_id,
            last_node_sequence_id=self.last_node_sequence_id, nodes=tuple(self.nodes),
            action_states=tuple(
                ActionState(action_id=a, action_type=self.actions[a].action_type,
                            action_status=s) for a, s in self.statuses.items()))
        return build_state(header, order=ctx,
                           position=agv_position(*self.pose, self.map_id),
                           battery=battery_state(self.battery_percent, charging=self.charging),
                           driving=False, loads=self.loads, errors=self.errors)


class Harness:
    """A real :class:`Dispatcher` on a real store, and one scripted agent per AGV."""

    def __init__(self, site: Site, store_path: Path, *, config: DispatcherConfig | None = None,
                 agvs: int | None = None, battery_percent: float | None = None) -> None:
        self.site = site
        self.store = JobStore(store_path)
        self.fleet = site.agvs[:agvs] if agvs is not None else site.agvs
        self.t = 0.0
        self.dispatcher = self._dispatcher(config)
        self.agents = {
            a.id: ScriptedAgent(a.id, a.start, site.name,
                                battery_percent=(100.0 * a.battery_soc if battery_percent is None
                                                 else battery_percent))
            for a in self.fleet}
        self.sent: list[Outgoing] = []     # everything the dispatcher sent, oldest first

    def _dispatcher(self, config: DispatcherConfig | None) -> Dispatcher:
        return Dispatcher(self.site, self.store, config=config, energy=self.site.energy,
                          agvs=self.fleet, start_time=self.t)

    def restart(self, config: DispatcherConfig | None = None) -> None:
        """A new dispatcher on the same store, as after a crash; the agents go on."""
        self.dispatcher = self._dispatcher(config)

    def close(self) -> None:
        self.store.close()

    def submit(self, spec: JobSpec) -> Job:
        """Submit a job now; the stored job."""
        return self.dispatcher.submit(spec, at=self.t).job

    def job(self, job_id: str) -> Job:
        return self.store.get(job_id)

    def agent_of(self, job_id: str) -> ScriptedAgent:
        """The agent of the AGV the job is assigned to."""
        agv = self.store.get(job_id).assigned_agv
        assert agv is not None, f"{job_id} is assigned to no AGV"
        return self.agents[agv]

    def report(self, *serials: str) -> None:
        """The states of these agents (every one by default) to the dispatcher, now."""
        for serial in serials or tuple(self.agents):
            self.dispatcher.on_state(self.agents[serial].state(self.t), at=self.t)
        self.deliver()

    def deliver(self) -> list[Outgoing]:
        """The dispatcher's outbox to the agents; what it held."""
        out = self.dispatcher.take_outgoing()
        self._hand_out(out)
        return out

    def tick(self) -> list[Outgoing]:
        """Tick the dispatcher now and hand its messages to the agents; what it sent."""
        out = self.dispatcher.tick(self.t)
        self._hand_out(out)
        return out

    def step(self, dt: float = STEP_S, *, silent: tuple[str, ...] = ()) -> list[Outgoing]:
        """``dt`` s on: every agent (but the ``silent``) reports, then the dispatcher ticks;
        what it sent meanwhile."""
        self.t += dt
        out: list[Outgoing] = []
        for serial, agent in self.agents.items():
            if serial not in silent:
                self.dispatcher.on_state(agent.state(self.t), at=self.t)
                out += self.deliver()
        return out + self.tick()

    def run(self, seconds: float, dt: float = STEP_S,
            **kw: tuple[str, ...]) -> list[Outgoing]:
        """:meth:`step` until ``seconds`` more have passed; everything sent meanwhile."""
        out: list[Outgoing] = []
        end = self.t + seconds
        while self.t < end - 1e-9:
            out += self.step(dt, **kw)
        return out

    def _hand_out(self, out: list[Outgoing]) -> None:
        self.sent += out
        for msg in out:
            agent = self.agents[msg.serial]
            if msg.subtopic is Subtopic.ORDER:
                assert isinstance(msg.message, Order)
                agent.on_order(msg.message)
            else:
                assert isinstance(msg.message, InstantActions)
                agent.on_instant_actions(msg.message)
