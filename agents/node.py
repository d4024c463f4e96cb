"""The agent node: one AgentController on zenoh, driving a Vehicle (``agvfleet agent``).

Its master control is behind a :class:`agents.master_link.MasterLink`: agvfleet's
dispatcher on zenoh (``uagv/v2/{manufacturer}/{serial}/...``, the default) or any VDA 5050
master control on an MQTT broker (:class:`agents.mqtt_link.MqttMasterLink`). Through it:

- receives its ``order`` and ``instantActions``: validated on arrival; a malformed one is
  dropped with a log line and reported in the state as a ``validationError`` (§6.6.4.1)
  until the next valid order; a valid one is carried out by the order rules (accepted,
  updated, ignored or rejected with the error in the state), one log line each;
- sends ``state`` on events and at a steady rate (:class:`agents.cadence.AgentCadence`,
  the simulator's own rule), ``visualization`` (pose, velocity; over MQTT every
  ``master_visualization_period_s``), ``factsheet`` on start and on request, and
  ``connection``: ONLINE on start, OFFLINE on an orderly stop (the last will, on MQTT:
  CONNECTIONBROKEN).

On zenoh whatever the master's link (the world and the peers are there):

- its ``visualization`` every period on ``uagv/v2/{manufacturer}/{serial}/visualization``
  and a liveliness token on its ``connection`` key (the token vanishes when the process dies
  or hangs past its lease: CONNECTIONBROKEN for agvfleet's dispatcher, gone for the world
  and the peers);
- its planned path on ``fleet/{site}/agents/{serial}/path`` (visualization has no field
  for it);
- hears the other AGVs' ``visualization``: its peers for the planner;
- with traffic coordination (a :class:`agents.traffic.TrafficAgent`), shares its intent,
  asks the dispatcher for zone leases and reports whom it waits for, each traffic period
  (:class:`agents.traffic_link.TrafficLink`), and carries out the dispatcher's
  ``goToRefuge`` (:func:`agents.traffic.refuge_handler`), as the in-process simulator does.

Each period: read the vehicle, publish the visualization, (lockstep: wait for the peers'
of this tick), apply what the dispatcher sent (realtime: since the last period), run the
traffic period if one is due, step, publish the state if due, (lockstep: say so on
``.../stepped``, wait for the dispatcher's messages of this tick, when the master takes part
in lockstep ticks, and apply them), command the vehicle. Every wait is bounded.

Without a traffic layer (a master control that is not ours offers no zone leases) the agent
drives only its released base, stops at its end, and plans round what it senses and its
peers.

Example::

    with SimVehicle(session, site=site.name, serial="agv01") as vehicle:
        AgentNode(session, controller, vehicle, site=site.name, radius_of=radii).run(stop)
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import logging
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import zenoh

from agents.cadence import AgentCadence, TickOutcome, load_kg
from agents.chargers import ChargerSpots
from agents.controller import AgentController
from agents.errors import AgentInputError, agent_error
from agents.known_map import KnownMap
from agents.master_link import Inbound, MasterLink, ZenohMasterLink
from agents.observation import Observation, Peers, Sensed
from agents.peer_board import PeerBoard, PeerReport
from agents.traffic import REFUGE_ACTION, TrafficAgent, TrafficMap, refuge_handler
from agents.traffic_link import LinkConfig, TrafficLink, lockstep_due
from agents.vehicle import LockstepTick, Vehicle, VehicleCommand, VehicleReading
from fleet.kinds import StationKind
from fleet.protocol import (
    ErrorType,
    HeaderCounter,
    HeaderFields,
    InstantActions,
    Order,
    Outcome,
    ProtocolError,
    State,
    Subtopic,
    Visualization,
    Waypoint,
    agv_position,
    agv_topic,
    agv_topic_pattern,
    build_connection,
    build_order,
    build_visualization,
    parse_agv_topic,
    printing_factory_factsheet,
)
from fleet.protocol.vda5050 import ConnectionState, Error, Velocity
from fleet.protocol.wire import site_timestamp
from fleet.runtime.simwire import (
    AgentPath,
    SimDispatched,
    SimStepped,
    agent_path_key,
    dispatched_key,
    sim_dispatcher_key,
    stepped_key,
)
from fleet.runtime.tokens import TokenTracker
from fleet.site import Site
from fleet.transport import subscribe_json, undeclare

__all__ = ["READY_MESSAGE", "AgentNode", "NodeConfig", "site_controller", "site_traffic",
           "warm_up"]

log = logging.getLogger("agents.node")

READY_MESSAGE = "ready: agent"
"""The start of the line logged once the node serves."""

JSON = zenoh.Encoding.APPLICATION_JSON


@dataclass(frozen=True)
class NodeConfig:
    """Timing of the node (wall seconds unless said otherwise).

    state_period_s: steady rate of the state, site s. path_period_s: of the planned path,
    site s. peer_wait_s: how long a lockstep tick waits for the live peers' visualizations.
    dispatch_wait_s: and for a live dispatcher's messages of the tick (bounds for processes
    whose token is alive: a gone one is not waited for). master_visualization_period_s:
    of the visualization sent to a master control that does not read zenoh's, site s (peers
    get it every period). idle_s: with no reading
    for this long, the node still carries out what it received and reports its state.
    inbox_limit: messages held between two periods (the oldest go first, logged).
    traffic: the traffic link's bounds.
    """

    manufacturer: str = "agvfleet"
    state_period_s: float = 1.0
    path_period_s: float = 1.0
    peer_wait_s: float = 10.0
    dispatch_wait_s: float = 30.0
    master_visualization_period_s: float = 0.5
    idle_s: float = 1.0
    inbox_limit: int = 256
    traffic: LinkConfig = field(default_factory=LinkConfig)


class AgentNode:
    """See the module docstring."""

    def __init__(self, session: zenoh.Session, controller: AgentController, vehicle: Vehicle,
                 *, site: str, radius_of: Mapping[str, float],
                 config: NodeConfig | None = None,
                 traffic: TrafficAgent | None = None,
                 link: MasterLink | None = None) -> None:
        """``traffic``: the AGV's traffic layer (None: the purely reactive agent). ``link``:
        to the master control (None: agvfleet's dispatcher on ``session``)."""
        self.session = session
        self.ctl = controller
        self.vehicle = vehicle
        self.site = site
        self.config = cfg = config or NodeConfig()
        self.serial = controller.serial
        self.name = f"agent {self.serial}"
        self.cadence = AgentCadence(controller, state_period_s=cfg.state_period_s)
        self._man = cfg.manufacturer
        self.link = link if link is not None else ZenohMasterLink(
            session, manufacturer=cfg.manufacturer, serial=self.serial, name=self.name)
        if controller.manufacturer != self.link.manufacturer:
            raise AgentInputError(f"AgentNode {self.serial}: the controller's manufacturer "
                                  f"{controller.manufacturer!r} is not the link's "
                                  f"{self.link.manufacturer!r}")
        self._headers = HeaderCounter()
        self._last_master_vis = -float("inf")
        self._board = PeerBoard(self.serial, radius_of=radius_of,
                                default_radius=controller.radius_m)
        self._cond = threading.Condition()
        self._inbox: collections.deque[tuple[Subtopic, Inbound]] = collections.deque()
        self._serving = False
        self._dispatched: dict[int, SimDispatched] = {}
        self._transport_errors: dict[str, Error] = {}
        self._agents: TokenTracker | None = None
        self._dispatcher: TokenTracker | None = None
        self._last_path_at = -float("inf")
        self._last_read = time.monotonic()
        self._last_idle_state = 0.0
        self._lockstep_seen = False
        self._readings = 0
        self.traffic = traffic
        self._link: TrafficLink | None = None
        if traffic is not None:
            if traffic.controller is not controller:
                raise AgentInputError(f"AgentNode {self.serial}: the traffic layer drives "
                                      f"another controller ({traffic.controller.serial})")
            self._link = TrafficLink(session, traffic, site=site, name=self.name,
                                     config=cfg.traffic)
            controller.add_instant_handler(REFUGE_ACTION,
                                           refuge_handler(traffic, self._link.intents))

    def _key(self, subtopic: Subtopic) -> str:
        return agv_topic(self._man, self.serial, subtopic)

    def _put(self, key: str, payload: bytes) -> None:
        self.session.put(key, payload, encoding=JSON,
                         congestion_control=zenoh.CongestionControl.BLOCK)

    # ================================================================= running
    def run(self, stop: threading.Event) -> None:
        """Serve until ``stop`` is set; say OFFLINE, withdraw the token and stop the link on
        the way out."""
        with contextlib.ExitStack() as stack:
            enter = stack.enter_context
            stack.callback(self.link.stop)
            self.link.start(self._on_inbound, self._on_bad, on_reconnect=self._reconnected)
            enter(subscribe_json(self.session, agv_topic_pattern(Subtopic.VISUALIZATION),
                                 Visualization, self._on_peer, name=self.name))
            enter(subscribe_json(self.session, dispatched_key(self.site), SimDispatched,
                                 self._on_dispatched, name=self.name))
            self._agents = enter(TokenTracker(self.session,
                                              agv_topic_pattern(Subtopic.CONNECTION),
                                              on_change=self._on_token))
            self._dispatcher = enter(TokenTracker(self.session, sim_dispatcher_key(self.site)))
            if self._link is not None:
                enter(self._link)
            t0 = self.ctl.time
            self._send_connection(ConnectionState.ONLINE, t0)
            # the token after the subscriptions: who sees it can reach them
            token = self.session.liveliness().declare_token(self._key(Subtopic.CONNECTION))
            self._publish_factsheet(t0)
            self._serving = True
            log.info("%s %s of %s (%s; master control: %s)", READY_MESSAGE, self.serial,
                     self.site, self._man, self.link.description)
            try:
                self._loop(stop)
            finally:
                self._serving = False
                self._send_connection(ConnectionState.OFFLINE, self.ctl.time)
                undeclare(token)
                log.info("%s: OFFLINE", self.name)

    def _send_connection(self, state: ConnectionState, t: float) -> None:
        header = self._master_header(Subtopic.CONNECTION, t)
        self.link.send(Subtopic.CONNECTION, build_connection(header, state))

    def _reconnected(self) -> None:
        """The link is back after a lost connection (its last will said CONNECTIONBROKEN):
        ONLINE again, and the factsheet."""
        if not self._serving:
            return
        t = self.ctl.time
        self._send_connection(ConnectionState.ONLINE, t)
        self._publish_factsheet(t)
        log.info("%s: ONLINE again on %s", self.name, self.link.description)

    def _loop(self, stop: threading.Event) -> None:
        cfg = self.config
        while not stop.is_set():
            reading = self.vehicle.read(timeout_s=min(cfg.idle_s, 0.5))
            if reading is None:
                self._idle()
                continue
            self._last_read = time.monotonic()
            self._readings += 1
            self._period(reading)

    def _header(self, subtopic: Subtopic, t: float) -> HeaderFields:
        return self._headers.header(self._man, self.serial, subtopic, site_timestamp(t))

    def _master_header(self, subtopic: Subtopic, t: float) -> HeaderFields:
        return self._headers.header(self.link.manufacturer, self.serial, subtopic,
                                    site_timestamp(t))

    # =============================================================== receiving
    def _on_inbound(self, subtopic: Subtopic, message: Inbound) -> None:
        if message.serial_number != self.serial:
            log.warning("%s: dropped %s for %s on its own topic", self.name, subtopic.value,
                        message.serial_number)
            return
        with self._cond:
            if len(self._inbox) >= self.config.inbox_limit:
                old = self._inbox.popleft()
                log.warning("%s: inbox full: dropped %s %d unapplied", self.name,
                            old[0].value, old[1].header_id)
            self._inbox.append((subtopic, message))
            self._cond.notify_all()

    def _on_bad(self, topic: str, reason: ProtocolError) -> None:
        """A malformed order or instantActions: a validationError until a valid order."""
        error = agent_error(ErrorType.VALIDATION, f"a malformed {topic} message was dropped: "
                            f"{str(reason)[:200]}", (("topic", topic),))
        with self._cond:
            self._transport_errors[ErrorType.VALIDATION.value] = error
        self.ctl.state_event_pending = True

    def _on_peer(self, key: str, vis: Visualization) -> None:
        self._board.update(vis)

    def _on_token(self, key: str, alive: bool) -> None:
        if not alive:
            with contextlib.suppress(ProtocolError):
                serial = parse_agv_topic(key).serial_number
                self._board.forget(serial)
                if self._link is not None:
                    self._link.forget(serial)

    def _on_dispatched(self, key: str, message: SimDispatched) -> None:
        with self._cond:
            self._dispatched[message.tick] = message
            for old in [k for k in self._dispatched if k < message.tick - 16]:
                del self._dispatched[old]
            self._cond.notify_all()

    # The world's roster and dispatcher flag say who takes part in a tick; this node stops
    # waiting for one only when it has seen its token go (not when it has not heard of it yet).
    def _peer_alive(self, serial: str) -> bool:
        agents = self._agents
        return agents is None or not agents.gone(
            agv_topic(self._man, serial, Subtopic.CONNECTION))

    def _dispatcher_alive(self) -> bool:
        tracker = self._dispatcher
        return tracker is None or not tracker.gone(sim_dispatcher_key(self.site))

    # ============================================================ one period
    def _period(self, reading: VehicleReading) -> None:
        t = reading.t
        ctl = self.ctl
        if t < ctl.time - 1e-9:
            log.warning("%s: dropped a reading of %.3f s, before %.3f s", self.name, t, ctl.time)
            return
        sync = reading.lockstep
        self._lockstep_seen = sync is not None
        x, y, th = reading.pose
        v, w = reading.velocity
        me = PeerReport(t, x, y, th, v, w)
        self._publish_visualization(me)
        if sync is None:
            self._apply_inbox(t)
        outcome = TickOutcome((0.0, 0.0), False, None)
        if sync is None or sync.step:
            peers = self._peers(me, sync)
            self._traffic_period(reading)
            obs = Observation(reading.pose, reading.velocity, reading.sensed, reading.battery_wh)
            outcome = self.cadence.step(t, obs, peers, battery_wh=reading.battery_wh)
            if outcome.state is not None:
                self._publish_state(outcome.state)
        if ctl.factsheet_requested:
            ctl.factsheet_requested = False
            self._publish_factsheet(t)
        if sync is not None:
            header = None if outcome.state is None else outcome.state.header_id
            self._put(stepped_key(self.site, self.serial),
                      SimStepped(tick=sync.tick, serial=self.serial,
                                 state_header_id=header).to_json())
            if sync.dispatcher and self.link.shares_zenoh:
                self._await_dispatch(sync, t)
            self._apply_inbox(t)
        if self._link is not None:
            self._link.after_instant_actions(t, reading.tick)
        v_cmd, w_cmd = outcome.command
        self.vehicle.command(VehicleCommand(reading.tick, v_cmd, w_cmd, load_kg(ctl),
                                            ctl.charging, outcome.busy))
        if t - self._last_path_at >= self.config.path_period_s:
            self._last_path_at = t
            self._publish_path(t)

    def _traffic_period(self, reading: VehicleReading) -> None:
        """The traffic layer's period, when one is due (before the controller steps, as in
        :mod:`sim.runner`)."""
        link, agent = self._link, self.traffic
        if link is None or agent is None:
            return
        sync, t = reading.lockstep, reading.t
        if sync is not None:
            if lockstep_due(agent, t, sync.tick):
                link.lockstep_period(t, sync.tick, sync.roster, alive=self._peer_alive)
        elif agent.due(t):
            link.realtime_period(t, reading.tick)

    def _peers(self, me: PeerReport, sync: LockstepTick | None) -> Peers:
        board = self._board
        if sync is None:
            order = sorted({*self._known_peers(), self.serial})
            return board.table(order, me, current=False)
        missing = board.wait_for(sync.roster, t=me.t, timeout_s=self.config.peer_wait_s,
                                 alive=self._peer_alive)
        if missing:
            log.warning("%s: tick %d: no visualization of %s within %.1f s; using the last",
                        self.name, sync.tick, ", ".join(missing), self.config.peer_wait_s)
        return board.table(sync.roster, me, current=True)

    def _known_peers(self) -> list[str]:
        agents = self._agents
        if agents is None:
            return []
        out = []
        for key in agents.alive():
            with contextlib.suppress(ProtocolError):
                out.append(parse_agv_topic(key).serial_number)
        return out

    def _await_dispatch(self, sync: LockstepTick, t: float) -> None:
        """Wait (bounded) for the dispatcher's word on this tick and the messages it names;
        apply those in its order."""
        deadline = time.monotonic() + self.config.dispatch_wait_s
        with self._cond:
            while True:
                done = self._dispatched.get(sync.tick)
                wanted = () if done is None else done.deliveries.get(self.serial, ())
                held = {(s.value, m.header_id) for s, m in self._inbox}
                if done is not None and all((d.subtopic, d.header_id) in held for d in wanted):
                    break
                left = deadline - time.monotonic()
                if left <= 0 or (done is None and not self._dispatcher_alive()):
                    what = "word on it" if done is None else "messages it named"
                    log.warning("%s: tick %d: went on without the dispatcher's %s", self.name,
                                sync.tick, what)
                    return
                self._cond.wait(min(left, 0.05))
            # the dispatcher's order first; anything else held keeps its arrival order
            rank: dict[tuple[str, int], int] = {(d.subtopic, d.header_id): k
                                                for k, d in enumerate(wanted)}
            items = sorted(self._inbox, key=lambda item: rank.get(
                (item[0].value, item[1].header_id), len(rank)))
            self._inbox.clear()
            self._inbox.extend(items)

    def _apply_inbox(self, t: float) -> None:
        with self._cond:
            items = list(self._inbox)
            self._inbox.clear()
        for subtopic, message in items:
            if subtopic is Subtopic.ORDER:
                assert isinstance(message, Order)
                self._apply_order(message, t)
            else:
                assert isinstance(message, InstantActions)
                for out in self.ctl.on_instant_actions(message, t):
                    log.info("%s: instant action %s %s: %s", self.name, out.action_type,
                             out.action_id, out.reason)

    def _apply_order(self, order: Order, t: float) -> None:
        decision = self.ctl.on_order(order, t)
        with self._cond:
            self._transport_errors.pop(ErrorType.VALIDATION.value, None)
        outcome = decision.outcome
        if outcome is Outcome.ACCEPTED:
            log.info("%s: order %s accepted (%d nodes)", self.name, order.order_id,
                     len(order.nodes))
        elif outcome is Outcome.UPDATED:
            log.info("%s: order %s update %d accepted", self.name, order.order_id,
                     order.order_update_id)
        elif outcome is Outcome.IGNORED:
            log.debug("%s: order %s update %d ignored (%s)", self.name, order.order_id,
                      order.order_update_id, decision.reason)
        else:
            log.warning("%s: %s", self.name, decision.reason)

    def _idle(self) -> None:
        """No reading for a while: carry out what came and report at the steady rate (a
        vehicle that stopped reporting); never before the first reading (a lockstep world's
        dispatcher must hear of the AGV first at tick 1, as in the simulator), nor inside a
        lockstep run."""
        now = time.monotonic()
        if self._readings == 0 or (self._lockstep_seen and now - self._last_read
                                   < 5 * self.config.dispatch_wait_s):
            return
        t = self.ctl.time
        self._apply_inbox(t)
        if self.ctl.state_event_pending or now - self._last_idle_state >= \
                self.config.state_period_s:
            self._last_idle_state = now
            self._publish_state(self.cadence.report(t))

    # =============================================================== publishing
    def _publish_state(self, state: State) -> None:
        with self._cond:
            extra = tuple(self._transport_errors.values())
        if extra:
            state = state.model_copy(update={"errors": (*state.errors, *extra)})
        self.link.send(Subtopic.STATE, state)

    def _publish_visualization(self, me: PeerReport) -> None:
        position = agv_position(me.x, me.y, me.theta, self.ctl.map_id)
        velocity = Velocity(vx=me.v, vy=0.0, omega=me.w)
        vis = build_visualization(self._header(Subtopic.VISUALIZATION, me.t),
                                  position=position, velocity=velocity)
        self._put(self._key(Subtopic.VISUALIZATION), vis.to_json())
        if self.link.shares_zenoh or \
                me.t - self._last_master_vis < self.config.master_visualization_period_s:
            return
        self._last_master_vis = me.t
        self.link.send(Subtopic.VISUALIZATION, build_visualization(
            self._master_header(Subtopic.VISUALIZATION, me.t), position=position,
            velocity=velocity))

    def _publish_path(self, t: float) -> None:
        path = self.ctl.remaining_path() if self.ctl.order_context.nodes else None
        points = () if path is None else tuple(float(q) for q in path.reshape(-1))
        self._put(agent_path_key(self.site, self.serial),
                  AgentPath(serial=self.serial, t=t, points=points[:20000]).to_json())

    def _publish_factsheet(self, t: float) -> None:
        ctl = self.ctl
        dwa = ctl.fusion.dwa
        sheet = printing_factory_factsheet(
            self._master_header(Subtopic.FACTSHEET, t),
            speed_max=dwa.max_speed, angular_speed_max=dwa.max_yaw_rate,
            acceleration_max=dwa.max_accel, deceleration_max=dwa.max_accel,
            width=2 * ctl.radius_m, length=2 * ctl.radius_m,
            state_interval=self.config.state_period_s)
        self.link.send(Subtopic.FACTSHEET, sheet)


def site_controller(site: Site, serial: str, *, fleet_size: int | None = None,
                    manufacturer: str = "agvfleet") -> AgentController:
    """The controller of AGV ``serial`` of ``site`` as :class:`sim.runner.FleetRunner` makes
    it: the known map inflated by the largest radius of the fleet (the site's first
    ``fleet_size`` AGVs, default all), chargers and station dwell times from the site;
    ``manufacturer``: the one in its headers (its master control's topics)."""
    agvs = site.agvs[:fleet_size] if fleet_size is not None else site.agvs
    agv = next((a for a in site.agvs if a.id == serial), None)
    if agv is None:
        raise AgentInputError(f"site {site.name!r} has no AGV {serial!r} (it has "
                              f"{', '.join(a.id for a in site.agvs)})")
    radius = max([a.radius_m for a in agvs] + [agv.radius_m])
    known = KnownMap.build(site.grid, radius_m=radius, walkways=site.walkway_lines())
    chargers = ChargerSpots.of([(s.pose.x, s.pose.y)
                                for s in site.stations_of(StationKind.CHARGER)])
    dwell = {s.name: s.service_s for s in site.stations if s.service_s is not None}
    return AgentController(grid=site.grid, agv=agv, manufacturer=manufacturer,
                           map_id=site.name, energy=site.energy,
                           chargers=chargers, known_map=known, station_dwell_s=dwell)


def site_traffic(site: Site, controller: AgentController) -> TrafficAgent:
    """The traffic layer of ``controller`` on ``site`` as :class:`sim.runner.FleetRunner`
    makes it (the site's zones, the controller's planning grid)."""
    return TrafficAgent(controller, TrafficMap.of_site(site, controller.known.plan_grid))


def warm_up(site: Site, serial: str, *, fleet_size: int | None = None, steps: int = 5,
            traffic: bool = True) -> float:
    """Plan and drive a few periods on a throwaway controller (and, with ``traffic``, run
    its traffic layer once), so that the planner's kernels are compiled (or loaded from
    numba's cache) before the first real tick; seconds taken."""
    start = time.perf_counter()
    ctl = site_controller(site, serial, fleet_size=fleet_size)
    x, y, th = ctl.pose
    spots = sorted(site.stations_of(StationKind.PARKING),
                   key=lambda s: -((s.pose.x - x) ** 2 + (s.pose.y - y) ** 2))
    if spots:
        spot = spots[0].pose
        header = HeaderCounter().header("warm-up", serial, Subtopic.ORDER, site_timestamp(0.0))
        order = build_order(header, order_id="warm-up", map_id=site.name, waypoints=[
            Waypoint(node_id="warm-up:start", x=x, y=y, theta=None),
            Waypoint(node_id=spots[0].name, x=spot.x, y=spot.y, theta=spot.theta)])
        ctl.on_order(order, 0.0)
    for k in range(steps):
        ctl.step(0.1 * (k + 1), Observation((x, y, th), (0.0, 0.0), Sensed.none()))
    if traffic:
        # the traffic layer's kernels too: a conflict check and a refuge search
        agent = site_traffic(site, ctl)
        t = 0.1 * (steps + 1)
        agent.due(t)
        me = agent.intent(t)
        peer = dataclasses.replace(me, id=f"{serial}-warm-up-peer", x=me.x + 1.0)
        agent.update(t, {me.id: me, peer.id: peer})
        agent.evacuate(t, {peer.id: peer})
    return time.perf_counter() - start
