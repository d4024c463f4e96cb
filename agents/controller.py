"""The AGV agent core: a VDA 5050 order in, a velocity command out, a VDA 5050 state to report.

One :class:`AgentController` per AGV, with no transport inside: the simulator
steps it in lockstep, a zenoh node wraps it for a real deployment.

- :meth:`AgentController.on_order` applies the order rules of
  :mod:`fleet.protocol.order_rules` (new, update, equal, deprecated, busy), then
  checks the goals on the known map: a node off the map, in a wall, too close
  to one for the footprint or walled off is an ``orderError`` rejection
  (:mod:`agents.errors`).
- :meth:`AgentController.step` drives the released nodes in sequence with one
  :class:`~planner.fusion.FusionPlanner` per node (the node's position, its theta
  when set, ``allowedDeviationXY``/``Theta`` as tolerances, the edge's maxSpeed).
  A node with actions, a fixed theta, or at the end of the base is stopped at;
  others are passed within their deviation. The horizon is never entered.
  Traversing a node runs its actions (:mod:`agents.actions`): ``pick`` and
  ``drop`` dwell (``pick_time_s``/``drop_time_s``, or a station's own time) and
  then put a load on board or take it off; ``startCharging`` works only at a
  charger and keeps the AGV docked (``batteryState.charging``) until
  ``stopCharging``, a new order or a cancellation.
- The other AGVs (:class:`~agents.observation.Peers`) are merged with the
  sensed points into the dynamic obstacles (:mod:`agents.obstacles`).
- :meth:`AgentController.on_instant_actions`: ``cancelOrder`` (§6.6.3),
  ``stateRequest``, ``factsheetRequest``, ``startPause``/``stopPause``,
  ``startCharging``/``stopCharging``; other types through
  :meth:`AgentController.add_instant_handler`, else FAILED with an error
  (:mod:`agents.instant`).
- :meth:`AgentController.hold` / :meth:`AgentController.release`: the traffic
  layer's brake. The AGV stops where it is, reports it (an INFO ``holding`` in
  the state, ``yielding`` in the view) and goes on with a fresh plan when released.
- :meth:`AgentController.state`, :meth:`AgentController.visualization`,
  :meth:`AgentController.view`: messages and the viewer's picture, built only when
  asked (:mod:`agents.reporting`). ``state_event_pending`` says that something master
  control must hear has happened since the last state (§6.10); the steady rate is the
  caller's.

The per-period path (:meth:`AgentController.step`) creates no pydantic object
and logs nothing: messages are built only on events and in ``state()``.

Example::

    ctl = AgentController(serial="agv01", grid=site.grid, agv=site.agvs[0],
                          chargers=ChargerSpots.of(charger_xy), known_map=shared)
    ctl.on_order(order, t)
    v, w = ctl.step(t, observation, peers, battery_wh=energy_wh)
    if ctl.state_event_pending:
        publish(ctl.state(t))
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from agents.actions import ActionRunner
from agents.chargers import ChargerCheck, no_chargers
from agents.controller_model import ControllerConfig, Detour, NodeTarget
from agents.errors import AgentErrorType, AgentInputError, agent_error, reject_order
from agents.instant import InstantActionHandling, InstantHandler, InstantOutcome
from agents.known_map import KnownMap
from agents.observation import ObservationLike, PeerLike, Peers
from agents.obstacles import ObstacleMerger
from agents.reporting import StateReporting
from fleet.energy import EnergyModel
from fleet.protocol import (
    Action,
    ActionStatus,
    AgvCapabilities,
    AgvPosition,
    Error,
    ErrorLevel,
    HeaderCounter,
    Load,
    Node,
    Order,
    OrderContext,
    OrderDecision,
    Outcome,
    Problem,
    State,
    Velocity,
    decide_order,
    set_action_status,
    settle_cancel,
    traverse_node,
)
from fleet.protocol.order_rules import IDLE
from fleet.site import AgvConfig
from planner.angles import wrap_angle
from planner.dwa import DwaConfig
from planner.errors import PlannerError
from planner.fusion import Decision, FusionConfig, FusionPlanner
from planner.fusion_types import RECOVERING_MODES
from planner.global_planner import plan_path
from planner.grid import GridMap
from planner.kinematics import limit_command
from planner.obstacle_memory import ObstacleMemory

__all__ = [
    "ORDER_ACTIONS",
    "AgentController",
    "ControllerConfig",
    "InstantHandler",
    "InstantOutcome",
]

ORDER_ACTIONS = frozenset({"pick", "drop", "startCharging", "stopCharging"})
"""The action types this agent carries out on nodes; an order with others is rejected
(``orderError``, §6.6.4.2)."""

_NO_PEERS = Peers.none()


_NO_LEG = np.zeros((0, 2))
_NO_LEG.setflags(write=False)


class AgentController(InstantActionHandling, StateReporting):
    """The agent core of one AGV; see the module docstring.

    Args:
        serial: the AGV's serialNumber (a key-expression identifier); default ``agv.id``.
        manufacturer: the manufacturer in every header.
        grid: the static map (walls, machines); people and pallets are never in it.
        map_id: the mapId of positions and nodes; default the grid's name or ``"site"``.
        agv: the site's AgvConfig: id, start pose, radius, limits, battery.
        start_pose: (x m, y m, theta rad) before the first step, if ``agv`` is not given.
        radius_m: the footprint radius (m) if ``agv`` is not given (else the fusion
            config's DWA radius).
        fusion: the fusion planner's config; its DWA limits are replaced by ``agv``'s.
        energy: the battery model; its capacity turns the vehicle's Wh into percent.
        battery_wh: the charge (Wh) before the first step (default from ``agv``, or full).
        chargers: whether a position is at a charger (:class:`~agents.chargers.ChargerSpots`).
        known_map: the map prepared for this footprint, shared by the fleet; built if None.
        pick_time_s, drop_time_s: dwell of pick and drop (s) where the station has none.
        station_dwell_s: the dwell (s) at named stations (an action's ``stationName``).
        config: the controller's tolerances.
        headers: the headerId counter of this AGV's topics.
        start_time: the site time (s) the controller starts at.
    """

    def __init__(self, *, grid: GridMap, serial: str | None = None,
                 manufacturer: str = "agvfleet", map_id: str | None = None,
                 agv: AgvConfig | None = None,
                 start_pose: tuple[float, float, float] | None = None,
                 radius_m: float | None = None, fusion: FusionConfig | None = None,
                 energy: EnergyModel | None = None, battery_wh: float | None = None,
                 chargers: ChargerCheck | None = None, known_map: KnownMap | None = None,
                 pick_time_s: float = 15.0, drop_time_s: float = 15.0,
                 station_dwell_s: Mapping[str, float] | None = None,
                 config: ControllerConfig | None = None, headers: HeaderCounter | None = None,
                 start_time: float = 0.0) -> None:
        name = serial if serial is not None else (agv.id if agv is not None else None)
        if not name:
            raise AgentInputError("AgentController: give serial= (or agv= with an id)")
        self.serial = name
        self.manufacturer = manufacturer
        self.map_id = map_id or grid.name or "site"
        self.config = config if config is not None else ControllerConfig()
        self.fusion = _fusion_config(fusion, agv, radius_m)
        self.radius_m = self.fusion.dwa.robot_radius
        self.energy = _energy_model(energy, agv)
        for what, value in (("pick_time_s", pick_time_s), ("drop_time_s", drop_time_s),
                            ("start_time", start_time),
                            *(((f"station_dwell_s[{k!r}]", v)
                               for k, v in (station_dwell_s or {}).items()))):
            if not (math.isfinite(value) and value >= 0):
                raise AgentInputError(f"AgentController: {what} must be a finite number "
                                      f">= 0, got {value}")
        self._dwell = {"pick": float(pick_time_s), "drop": float(drop_time_s)}
        self._station_dwell = dict(station_dwell_s or {})
        inflation = (self.radius_m if self.fusion.inflation_m is None
                     else self.fusion.inflation_m)
        if known_map is None:
            known_map = KnownMap.build(grid, radius_m=inflation,
                                       snap_m=self.fusion.snap_tolerance_m)
        elif known_map.grid is not grid and (known_map.grid.cells.shape != grid.cells.shape
                                             or known_map.grid.origin != grid.origin
                                             or known_map.grid.resolution != grid.resolution):
            raise AgentInputError("AgentController: known_map was built for another grid")
        elif abs(known_map.radius_m - inflation) > 1e-9:
            raise AgentInputError(f"AgentController: known_map is inflated by "
                                  f"{known_map.radius_m} m, this AGV plans with {inflation} m")
        self.known = known_map
        self.grid = grid
        pose = start_pose if start_pose is not None else (agv.start if agv is not None
                                                          else None)
        if pose is None:
            raise AgentInputError("AgentController: give start_pose= (or agv= with a start)")
        x, y, th = (float(q) for q in pose)
        if not all(math.isfinite(q) for q in (x, y, th)):
            raise AgentInputError(f"AgentController: start_pose must be finite, got {pose}")
        if battery_wh is None:
            battery_wh = (agv.battery_wh * agv.battery_soc if agv is not None
                          else self.energy.capacity_wh)
        if not (math.isfinite(battery_wh) and battery_wh >= 0):
            raise AgentInputError(f"AgentController: battery_wh must be >= 0 Wh, got {battery_wh}")
        self._chargers: ChargerCheck = chargers if chargers is not None else no_chargers
        self._headers = headers if headers is not None else HeaderCounter()
        self._caps = AgvCapabilities(action_types=ORDER_ACTIONS,
                                     map_ids=frozenset({self.map_id}),
                                     position_tolerance_m=self.config.node_tolerance_m)
        self._configs: dict[tuple[float, float, float], FusionConfig] = {}
        self._handlers: dict[str, InstantHandler] = self._instant_handlers()
        # what the vehicle is
        self._t = float(start_time)
        self._x, self._y, self._th = x, y, th
        self._v = self._w = 0.0
        self._battery_wh = float(battery_wh)
        self._driving = False
        # what the agent does
        self._ctx: OrderContext = IDLE
        self._runner = ActionRunner()
        dwa = self.fusion.dwa
        self._merger = ObstacleMerger(self.config.merge, horizon_s=dwa.predict_time,
                                      speed_mps=dwa.max_speed, radius_m=dwa.robot_radius)
        self._target: NodeTarget | None = None
        self._decision: Decision | None = None
        # the slow obstacles (a pallet, a person standing) the AGV has met off the map:
        # every planner of its legs and detours stamps into this one and forgets by its
        # rules, so that a fresh plan (after a hold, at the next node) does not send the
        # AGV back into the aisle the last plan went round
        self._memory = FusionPlanner.new_memory(self.known.plan_grid, self.fusion)
        self._mode = "idle"
        self._loads: tuple[Load, ...] = ()
        self._load_kg = 0.0
        # the last state built in full, with what it was built from (see state())
        self._last_state: tuple[OrderContext, tuple[object, ...], State] | None = None
        self._last_position: tuple[tuple[float, float, float], AgvPosition] | None = None
        self._last_velocity: tuple[tuple[float, float], Velocity] | None = None
        self._errors: dict[str, Error] = {}
        self._charging = False
        self._paused = False
        self._hold: str | None = None
        self._known_leg_cache: tuple[tuple[str, float, float, tuple[int, int]],
                                     npt.NDArray[np.float64]] | None = None
        self._detour: Detour | None = None
        self._fatal = False
        self._stalled = False
        self._no_path_since = math.inf
        self._best_left = math.inf
        self._best_at = self._t
        self.stuck_events = 0
        """Times the planner found the AGV stuck and began a recovery (a KPI)."""
        self.factsheet_requested = False
        """Set by a factsheetRequest; the transport publishes the factsheet and clears it."""
        self.state_event_pending = True
        """Something master control must hear happened since the last :meth:`state`."""

    # ---------------------------------------------------------------- reading
    @property
    def order_context(self) -> OrderContext:
        """The order as the AGV holds it (ids, nodes and edges left, action states)."""
        return self._ctx

    @property
    def time(self) -> float:
        """The site time (s) of the last call."""
        return self._t

    @property
    def pose(self) -> tuple[float, float, float]:
        """The last observed pose (x m, y m, theta rad)."""
        return (self._x, self._y, self._th)

    @property
    def charging(self) -> bool:
        """Whether the AGV is charging (the caller's battery integration reads this)."""
        return self._charging

    @property
    def loads(self) -> tuple[Load, ...]:
        """The loads on board."""
        return self._loads

    @property
    def load_kg(self) -> float:
        """The mass on board, kg: the loads' weights (a load without one counts 0)."""
        return self._load_kg

    @property
    def obstacle_memory(self) -> ObstacleMemory:
        """The slow obstacles off the map the AGV's planners have stamped and not yet
        forgotten (shared by all of them, see :class:`~planner.obstacle_memory.ObstacleMemory`)."""
        return self._memory

    @property
    def held(self) -> str | None:
        """Why the traffic layer holds the AGV, or None."""
        return self._hold

    @property
    def paused(self) -> bool:
        """Whether a startPause is in force."""
        return self._paused

    @property
    def errors(self) -> tuple[Error, ...]:
        """The agent's own errors now (the order rules' warnings are in the order context)."""
        return tuple(self._errors.values())

    @property
    def mode(self) -> str:
        """The fusion planner's mode on the way to the present node, or ``idle``."""
        return self._mode

    @property
    def decision(self) -> Decision | None:
        """The fusion planner's last decision (path, DWA trajectory, reason), or None."""
        return self._decision

    # ----------------------------------------------------------------- orders
    def on_order(self, order: Order, t: float) -> OrderDecision:
        """Accept, update, ignore or reject ``order`` at ``t`` s (VDA 5050 §6.6)."""
        self._clock(t)
        decision = decide_order(self._ctx, order, position=self._position(),
                                capabilities=self._caps)
        if decision.accepted:
            problems = self._route_problems(order, decision.outcome)
            if problems:
                decision = reject_order(self._ctx, order, problems)
        self.state_event_pending = True
        if decision.outcome is Outcome.IGNORED:
            return decision
        self._ctx = decision.context
        if decision.outcome is Outcome.ACCEPTED:
            # the old order's warnings go with it (§6.6.4.1: until a new order is accepted)
            self._end_order_work(keep=frozenset(), errors=tuple(AgentErrorType))
        elif decision.outcome is Outcome.UPDATED and self._target is not None:
            # the node driven to may no longer end the base: pass it if nothing else stops us
            node = self._ctx.next_node
            if node is not None and node.node_id == self._target.node.node_id:
                self._target.stop = self._stops_at(node)
        if decision.accepted:
            self._advance_nodes(t)
        return decision

    def _route_problems(self, order: Order, outcome: Outcome) -> list[Problem]:
        """What the map forbids in an order the rules accept: goals no footprint can stand
        on or reach from the node before, and actions on edges (not carried out)."""
        problems: list[Problem] = []
        for edge in order.edges:
            if edge.actions:
                problems.append(Problem(
                    f"edge {edge.edge_id!r} has actions; this AGV runs actions on nodes only",
                    (("edgeId", edge.edge_id),)))
        if outcome is Outcome.ACCEPTED:
            before: tuple[float, float] = (self._x, self._y)
        else:
            first = order.nodes[0].node_position
            before = (first.x, first.y) if first is not None else (self._x, self._y)
        from_start = True
        for node in order.nodes[1:]:
            pos = node.node_position
            if pos is None:
                continue
            why = self.known.goal_problem(pos.x, pos.y)
            if why is None and not self.known.connected(before, (pos.x, pos.y),
                                                        a_is_start=from_start):
                why = (f"no route: ({pos.x:.2f}, {pos.y:.2f}) m cannot be reached from "
                       f"({before[0]:.2f}, {before[1]:.2f}) m on the map")
            if why is not None:
                problems.append(Problem(f"node {node.node_id!r}: {why}",
                                        (("nodeId", node.node_id), ("field", "nodePosition"))))
                continue
            before, from_start = (pos.x, pos.y), False
        return problems

    # ------------------------------------------------------------- order work
    def _end_order_work(self, *, keep: frozenset[str], errors: Sequence[str]) -> None:
        """Stop driving to the old order's nodes and running its actions (but those in
        ``keep``), stop charging, and drop the ``errors`` that belonged to it."""
        self._runner.drop(lambda a: a.action_id in keep)
        self._target = None
        self._decision = None
        self._mode = "idle"
        self._fatal = False
        self._charging = False
        for kind in errors:
            self._clear_error(kind)

    def _charging_problem(self, action: Action) -> str | None:
        """Why charging cannot start here (reported as a chargingError), or None."""
        why = None
        if abs(self._v) > self.fusion.arrive_speed_mps:
            why = "the AGV is moving; it charges standing on a charging spot"
        elif not self._chargers(self._x, self._y):
            why = f"({self._x:.2f}, {self._y:.2f}) m is not at a charger"
        if why is not None:
            self._set_error(agent_error(
                AgentErrorType.CHARGING, f"startCharging failed: {why}",
                (("actionId", action.action_id), ("actionType", action.action_type))))
        return why

    # ------------------------------------------------------------ traffic hook
    def hold(self, reason: str) -> None:
        """Stop where the AGV is and stay until :meth:`release` (the traffic layer's yield).

        The order and its actions stay; the state reports an INFO ``holding`` with the
        reason, the view the status ``yielding``.
        """
        if not reason:
            raise AgentInputError("hold: give a reason (it is reported)")
        if self._hold != reason:
            self._hold = reason
            self.state_event_pending = True

    def release(self) -> None:
        """End a :meth:`hold` (or a :meth:`detour`); the AGV plans afresh from where it stands."""
        self._detour = None
        if self._hold is not None:
            self._hold = None
            self._fresh_plan()
            self.state_event_pending = True

    def detour(self, x: float, y: float, reason: str) -> None:
        """Leave the way: drive to (x m, y m) (a refuge), then hold there until :meth:`release`.

        The order and its actions stay; the AGV reports ``yielding`` meanwhile. A
        refuge it cannot reach is given up where the AGV stands (it holds there).
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise AgentInputError(f"detour: the refuge must be finite metres, got ({x}, {y})")
        self.hold(reason)
        self._detour = Detour(float(x), float(y))

    @property
    def velocity(self) -> tuple[float, float]:
        """(v m/s, w rad/s) as last observed."""
        return (self._v, self._w)

    @property
    def detour_failed(self) -> bool:
        """Whether the last refuge was given up: its planner found no way there."""
        d = self._detour
        return (d is not None and d.done and d.decision is not None
                and d.decision.mode != "arrived")

    @property
    def detouring(self) -> bool:
        """Whether the AGV is on its way to a refuge (not yet there)."""
        return self._detour is not None and not self._detour.done

    def planned_leg(self) -> npt.NDArray[np.float64]:
        """(K, 2) m: from the AGV along the planned path to the node it drives to now
        (empty when it drives nowhere: idle, dwelling, holding without a plan). While it
        holds or detours this is still the way to its node: where it will go next. When its
        planner finds no way (``no-path``), the way on the known map alone."""
        decision = self._decision
        if self._target is None or decision is None:
            return _NO_LEG
        if not len(decision.path):
            return self._known_leg() if decision.mode == "no-path" else _NO_LEG
        return np.vstack(([[self._x, self._y]], decision.path[decision.target_index:]))

    def _known_leg(self) -> npt.NDArray[np.float64]:
        """(K, 2) m: the way to the present node on the known map alone, for an AGV whose
        planner finds none (what it has stamped walls it in: often other AGVs, standing
        where they wait for it to leave). Shared in its intent, it shows them where it
        must go, so that they clear that way. Cached per node and start cell."""
        target = self._target
        assert target is not None
        grid = self.known.plan_grid
        start = grid.world_to_cell(self._x, self._y)
        key = (target.node.node_id, target.x, target.y, start)
        if self._known_leg_cache is not None and self._known_leg_cache[0] == key:
            return self._known_leg_cache[1]
        leg = _NO_LEG
        try:
            plan = plan_path(grid, start, grid.world_to_cell(target.x, target.y),
                             snap_tolerance_m=self.known.snap_m, workspace=self.known.search)
            leg = np.vstack(([[self._x, self._y]], grid.cells_to_world(plan.cells[1:])))
        except PlannerError:
            pass                     # walled off on the known map too: nowhere to show
        self._known_leg_cache = (key, leg)
        return leg

    def _drive_detour(self, t: float, obs: ObservationLike,
                      others: Peers | Sequence[PeerLike]) -> tuple[float, float]:
        d = self._detour
        assert d is not None
        off = abs(wrap_angle(math.atan2(d.y - self._y, d.x - self._x) - self._th))
        if off > self.fusion.turn_in_place_rad and abs(self._v) > self.fusion.creep_speed_mps:
            # a refuge far off the heading (often behind: the AGV drove on until it had to
            # yield) is not reached by arcing at speed; in a 1 m aisle that arc runs into
            # the shelves. Stop first, along the arc it drives; the planner then turns on
            # the spot towards the refuge
            return self._brake()
        if d.planner is None:
            d.planner = FusionPlanner(self.grid, (d.x, d.y, None), config=self.fusion,
                                      plan_grid=self.known.plan_grid, local_map=self.known.local,
                                      fine_grid=self.known.fine, memory=self._memory)
        peers = others if isinstance(others, Peers) else (
            Peers.of(others, stamp=t) if others else _NO_PEERS)
        obstacles = self._merger.merge(obs.sensed, peers, me=(self._x, self._y),
                                       skip=self.serial, t=t)
        cmd = d.planner.step((self._x, self._y, self._th), (self._v, self._w), obstacles, t=t)
        # the order's own decision stays: planned_leg() keeps telling where the AGV is headed
        d.decision = cmd.decision
        if cmd.decision.mode in ("arrived", "no-path", "failed"):
            d.done = True
            return self._brake()
        return (cmd.v, cmd.w)

    # ------------------------------------------------------------------- step
    def step(self, t: float, obs: ObservationLike,
             others: Peers | Sequence[PeerLike] = (), *,
             battery_wh: float | None = None) -> tuple[float, float]:
        """One control period at ``t`` s: the command (v m/s, w rad/s).

        ``obs`` gives the AGV's pose, velocity and sensed points (and may carry
        ``battery_wh``); ``others`` the fleet's AGVs (this one is skipped by id);
        ``battery_wh`` the vehicle's charge now (Wh), which the caller integrates.
        """
        x, y, th = obs.pose
        v, w = obs.velocity
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)
                and math.isfinite(v) and math.isfinite(w)):
            raise AgentInputError(f"step: pose {obs.pose} and velocity {obs.velocity} must "
                                  "be finite")
        self._clock(t)
        self._x, self._y, self._th, self._v, self._w = x, y, th, v, w
        charge = battery_wh if battery_wh is not None else getattr(obs, "battery_wh", None)
        if charge is not None:
            if not (math.isfinite(charge) and charge >= 0):
                raise AgentInputError(f"step: battery_wh must be >= 0 Wh, got {charge}")
            self._battery_wh = charge
        still = self.config.still_speed
        driving = abs(v) > still or abs(w) > still
        if driving is not self._driving:
            self._driving = driving
            self.state_event_pending = True
        if self._runner.due(t):
            self._poll_actions(t)
        ctx = self._ctx
        if ctx.cancel_action_id is not None:
            settled = settle_cancel(ctx, driving=driving)
            if settled is not ctx:
                self._ctx = settled
                self.state_event_pending = True
        if (self._detour is not None and not self._detour.done and not self._paused
                and not self._fatal and not self._runner.blocks_driving):
            return self._drive_detour(t, obs, others)
        if (self._paused or self._hold is not None or self._fatal or self._charging
                or self._ctx.cancelled or self._runner.blocks_driving):
            return self._brake()
        target = self._target
        if target is None or (not target.stop and math.hypot(
                target.x - x, target.y - y) <= target.tol_xy):
            if target is not None:
                self._traverse(t)
            target = self._advance_nodes(t)
            if target is None or self._runner.blocks_driving or self._charging:
                return self._brake()
        planner = target.planner
        if planner is None:
            planner = target.planner = self._planner_for(target)
        peers = others if isinstance(others, Peers) else (
            Peers.of(others, stamp=t) if others else _NO_PEERS)
        obstacles = self._merger.merge(obs.sensed, peers, me=(x, y), skip=self.serial, t=t)
        cmd = planner.step((x, y, th), (v, w), obstacles, t=t)
        self._decision = decision = cmd.decision
        if decision.mode != self._mode:
            self._mode_changed(decision, t)
        if decision.mode == "arrived":
            self._traverse(t)
            self._advance_nodes(t)
        elif decision.mode == "no-path":
            if t - self._no_path_since >= self.config.fresh_plan_after_s:
                # the planner keeps every obstacle it stamped; one that has gone away would
                # block it for ever, so plan afresh with only what is sensed now
                target.planner = None
                self._memory = FusionPlanner.new_memory(self.known.plan_grid, self.fusion)
                self._no_path_since = t
        elif decision.mode not in RECOVERING_MODES:
            self._watch_progress(decision, t)
        return (cmd.v, cmd.w)

    def _clock(self, t: float) -> None:
        if not math.isfinite(t):
            raise AgentInputError(f"time must be finite seconds, got {t}")
        if t < self._t - 1e-9:
            raise AgentInputError(f"time went backwards: {t} s after {self._t} s")
        self._t = t

    def _brake(self) -> tuple[float, float]:
        """Stop as fast as the limits allow, along the arc the AGV drives (its present
        curvature): the arc the DWA chose is the one it knows it can stop on (admissible
        velocities), while braking straight ahead out of a bend (an order cancelled
        in the turn) can run the AGV into a wall."""
        if self._v == 0.0 and self._w == 0.0:
            return (0.0, 0.0)  # standing: what limit_command would give, without its checks
        d = self.fusion.dwa
        v_target, w_target = 0.0, 0.0
        if abs(self._v) > self.config.still_speed:
            step = d.max_accel * d.control_period
            v_target = math.copysign(max(abs(self._v) - step, 0.0), self._v)
            w_target = self._w / self._v * v_target
        return limit_command(v_target, w_target, self._v, self._w, dt=d.control_period,
                             max_accel=d.max_accel, max_yaw_accel=d.max_yaw_accel,
                             v_range=(min(d.min_speed, -self.fusion.back_off_speed_mps),
                                      d.max_speed), max_yaw_rate=d.max_yaw_rate)

    def _fresh_plan(self) -> None:
        """Plan the way to the present node again at the next step (after a stop whose
        length the planner's progress watchdog would take for being stuck)."""
        if self._target is not None:
            self._target.planner = None

    # --------------------------------------------------------------- nodes
    def _advance_nodes(self, t: float) -> NodeTarget | None:
        """Traverse every released node the AGV already stands on; the next one to drive
        to (None: the base is done, or the AGV must wait for its actions)."""
        while True:
            node = self._ctx.next_node
            if node is None or not node.released or node.node_position is None:
                self._target = None
                return None
            target = self._target
            if target is None or target.node is not node:
                target = self._target = self._target_for(node)
                self._best_left, self._best_at = math.inf, t
            if not self._on_node(target):
                return target
            self._traverse(t)
            if self._runner.blocks_driving or self._charging:
                return None

    def _on_node(self, target: NodeTarget) -> bool:
        """Whether the AGV already counts as on ``target`` without driving (§6.10.2)."""
        if math.hypot(target.x - self._x, target.y - self._y) > target.tol_xy:
            return False
        if target.theta is not None and abs(wrap_angle(target.theta - self._th)) > \
                target.tol_theta:
            return False
        return not (target.stop and self._driving)

    def _target_for(self, node: Node) -> NodeTarget:
        pos = node.node_position
        assert pos is not None  # the capabilities require positions on released nodes
        tol_xy = pos.allowed_deviation_xy or self.config.node_tolerance_m
        tol_theta = (pos.allowed_deviation_theta if pos.allowed_deviation_theta
                     else self.fusion.heading_tolerance_rad)
        return NodeTarget(node, pos.x, pos.y, pos.theta, tol_xy, tol_theta, self._stops_at(node))

    def _stops_at(self, node: Node) -> bool:
        """A node with actions, with a theta to assume, or ending the base is stopped at."""
        nodes = self._ctx.nodes
        last = len(nodes) < 2 or not nodes[1].released or nodes[0] is not node
        has_theta = node.node_position is not None and node.node_position.theta is not None
        return bool(node.actions) or has_theta or last

    def _planner_for(self, target: NodeTarget) -> FusionPlanner:
        base = self.fusion
        edge = next((e for e in self._ctx.edges
                     if e.sequence_id == target.node.sequence_id - 1), None)
        vmax = base.dwa.max_speed
        if edge is not None and edge.max_speed is not None and edge.max_speed > 0:
            vmax = min(vmax, edge.max_speed)
        key = (min(base.goal_tolerance_m, target.tol_xy), target.tol_theta, vmax)
        cfg = self._configs.get(key)
        if cfg is None:
            cfg = self._configs[key] = replace(
                base, goal_tolerance_m=key[0], heading_tolerance_rad=key[1],
                dwa=replace(base.dwa, max_speed=vmax))
        # a fresh plan to the same node gets a new window, not a new best: a replan that
        # finds a longer way round is no progress
        self._best_at = self._t
        return FusionPlanner(self.grid, (target.x, target.y, target.theta), config=cfg,
                             plan_grid=self.known.plan_grid, local_map=self.known.local,
                             fine_grid=self.known.fine, search=self.known.search,
                             walkways=self.known.walkways, memory=self._memory)

    def _traverse(self, t: float) -> None:
        node = self._ctx.next_node
        assert node is not None
        self._ctx = traverse_node(self._ctx, node.sequence_id)
        self._target = None
        self._decision = None
        self._mode = "idle" if not self._ctx.nodes else self._mode
        self.state_event_pending = True
        if node.actions:
            self._runner.enqueue(node.actions)
            self._poll_actions(t)

    def _watch_progress(self, decision: Decision, t: float) -> None:
        """The AGV's own progress watchdog (see ControllerConfig.no_progress_s)."""
        cfg = self.config
        left = decision.remaining_m
        if left < self._best_left - cfg.progress_m:
            self._best_left, self._best_at = left, t
            if self._stalled:
                self._stalled = False
                self._clear_error(AgentErrorType.NAVIGATION)
            return
        if t - self._best_at < cfg.no_progress_s or self._target is None:
            return
        node = self._target.node.node_id
        self.stuck_events += 1
        self._stalled = True
        self._set_error(agent_error(
            AgentErrorType.NAVIGATION,
            f"no progress towards node {node!r} for {t - self._best_at:.0f} s, {left:.1f} m "
            f"to go: planning afresh", (("nodeId", node), ("orderId", self._ctx.order_id)),
            hint="another AGV may block the way; the traffic layer may have one yield"))
        self._target.planner = None  # the new planner restarts the watch

    def _mode_changed(self, decision: Decision, t: float) -> None:
        """Report what the planner's new mode means to master control."""
        before, mode = self._mode, decision.mode
        self._mode = mode
        if mode == "no-path":
            self._no_path_since = t
        node = self._target.node.node_id if self._target is not None else ""
        refs = (("nodeId", node), ("orderId", self._ctx.order_id))
        if mode == "no-path":
            self._set_error(agent_error(
                AgentErrorType.NO_ROUTE, f"no path to node {node!r}: {decision.reason}", refs,
                hint="the planner retries; cancel the order if the way stays blocked"))
        elif before == "no-path":
            self._clear_error(AgentErrorType.NO_ROUTE)
        if mode in RECOVERING_MODES and before not in RECOVERING_MODES:
            self.stuck_events += 1
            self._set_error(agent_error(
                AgentErrorType.NAVIGATION, f"stuck on the way to node {node!r}: "
                f"{decision.reason}", refs))
        elif mode == "failed":
            self._fatal = True
            self._set_error(agent_error(
                AgentErrorType.NAVIGATION, f"gave up driving to node {node!r}: "
                f"{decision.reason}", refs, level=ErrorLevel.FATAL,
                hint="the AGV stands still; cancel the order and send a new one"))
        elif before in RECOVERING_MODES and mode not in RECOVERING_MODES:
            # recovered (tracking), or waiting for a way (no-path, reported on its own)
            self._clear_error(AgentErrorType.NAVIGATION)

    # --------------------------------------------------------------- actions
    def _poll_actions(self, t: float) -> None:
        self._runner.poll(t, start=self._start_action, finish=self._finish_action)

    def _start_action(self, action: Action, t: float) -> float | None:
        kind = action.action_type
        why: str | None = None
        if kind == "pick" and len(self._loads) >= self.config.load_capacity:
            why = f"the deck is full ({len(self._loads)} load(s) on board)"
        elif kind == "drop" and not self._loads:
            why = "there is no load on board"
        if why is not None:
            self._set_error(agent_error(
                AgentErrorType.LOAD_HANDLING, f"{kind} failed: {why}",
                (("actionId", action.action_id), ("actionType", kind))))
        elif kind == "startCharging":
            why = self._charging_problem(action)
        if why is not None:
            self._set_status(action, ActionStatus.FAILED, why)
            return None
        self._set_status(action, ActionStatus.RUNNING)
        if kind in self._dwell:
            station = _parameter(action, "stationName")
            return self._station_dwell.get(station, self._dwell[kind]) if station else \
                self._dwell[kind]
        return 0.0

    def _set_loads(self, loads: tuple[Load, ...]) -> None:
        self._loads = loads
        self._load_kg = float(sum((load.weight or 0.0) for load in loads))

    def _finish_action(self, action: Action, t: float) -> None:
        kind = action.action_type
        if kind == "pick":
            self._set_loads((*self._loads, Load(load_id=_parameter(action, "loadId"),
                                                load_type=_parameter(action, "loadType"),
                                                load_position=self.config.load_position)))
        elif kind == "drop":
            wanted = _parameter(action, "loadId")
            at = next((k for k, ld in enumerate(self._loads) if ld.load_id == wanted),
                      len(self._loads) - 1)
            if at >= 0:
                self._set_loads(self._loads[:at] + self._loads[at + 1:])
        elif kind == "startCharging":
            self._charging = True
        elif kind == "stopCharging":
            self._charging = False
        self._set_status(action, ActionStatus.FINISHED)

    def _set_status(self, action: Action, status: ActionStatus,
                    result: str | None = None) -> None:
        if self._ctx.action_status(action.action_id) is None:
            return  # an order replaced since it started
        self._ctx = set_action_status(self._ctx, action.action_id, status, result)
        self.state_event_pending = True

    def _set_error(self, error: Error) -> None:
        self._errors[error.error_type] = error
        self.state_event_pending = True

    def _clear_error(self, error_type: str) -> None:
        if self._errors.pop(error_type, None) is not None:
            self.state_event_pending = True


def _parameter(action: Action, key: str) -> str | None:
    """The value of ``key`` among ``action``'s parameters, as a string, or None."""
    for p in action.action_parameters or ():
        if p.key == key:
            return None if p.value is None else str(p.value)
    return None


def _fusion_config(fusion: FusionConfig | None, agv: AgvConfig | None,
                   radius_m: float | None) -> FusionConfig:
    """The fusion config with the AGV's limits and footprint in its DWA."""
    base = fusion if fusion is not None else FusionConfig()
    dwa: DwaConfig = base.dwa
    if agv is not None:
        dwa = replace(dwa, max_speed=agv.max_speed_mps, max_yaw_rate=agv.max_yaw_rate_radps,
                      max_accel=agv.max_accel_mps2, max_yaw_accel=agv.max_yaw_accel_radps2,
                      robot_radius=agv.radius_m)
    if radius_m is not None:
        if agv is not None and abs(radius_m - agv.radius_m) > 1e-12:
            raise AgentInputError(f"AgentController: radius_m {radius_m} contradicts the "
                                  f"AgvConfig's {agv.radius_m} m")
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise AgentInputError(f"AgentController: radius_m must be > 0 m, got {radius_m}")
        dwa = replace(dwa, robot_radius=float(radius_m))
    if agv is not None and base.sight_range_m is None:
        # the top speed the AGV's own sensor range allows (see FusionConfig.sight_range_m)
        base = replace(base, sight_range_m=agv.sensor_range_m)
    return replace(base, dwa=dwa) if dwa is not base.dwa else base


def _energy_model(energy: EnergyModel | None, agv: AgvConfig | None) -> EnergyModel:
    """The battery model; an AgvConfig's capacity must agree with a model given."""
    if energy is None:
        return EnergyModel(capacity_wh=agv.battery_wh) if agv is not None else EnergyModel()
    if agv is not None and abs(energy.capacity_wh - agv.battery_wh) > 1e-9:
        raise AgentInputError(f"AgentController: the energy model holds "
                              f"{energy.capacity_wh} Wh, the AgvConfig {agv.battery_wh} Wh")
    return energy
