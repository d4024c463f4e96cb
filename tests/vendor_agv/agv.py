"""A vendor-style VDA 5050 AGV for the tests: paho-mqtt and plain JSON, nothing of agvfleet.

It is what a bought AGV looks like to its master control, no more: it drives straight lines
between the released nodes of its order at a constant speed, runs node actions one after
the other (each takes ``action_s``; a pick loads, a drop unloads), reports ``state`` on
every event and every ``state_every_s``, ``visualization`` every ``vis_every_s``, keeps a
retained ``connection`` (ONLINE, OFFLINE on a clean stop, CONNECTIONBROKEN as its last
will) and a retained ``factsheet``, and speaks 2.0.0 or 2.1.0 (each message in its
schema). It rejects (``validationError``) an order whose first node is not where it stands
or that carries an action its factsheet does not list, and an update that does not start
at the end of its base (``orderUpdateError``); with ``reject_all`` it rejects every order.

Its stop field: with ``see`` set it listens to other AGVs' visualization (a safety scanner's
view of the floor) and stands still while one is within ``stop_m`` ahead of it.

Positions in m, angles in rad, times in s.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any
from urllib.parse import unquote, urlsplit

import paho.mqtt.client as mqtt
from paho.mqtt.enums import CallbackAPIVersion

__all__ = ["VendorAgv", "VendorSpec"]

MAP_ID = "printing-factory"


@dataclass
class VendorSpec:
    """What the AGV is and does."""

    broker: str
    manufacturer: str
    serial: str
    x: float
    y: float
    theta: float = 0.0
    version: str = "2.1.0"
    interface: str = "uagv"
    speed: float = 1.0
    length: float = 0.9
    width: float = 0.6
    actions: tuple[str, ...] = ("pick", "drop", "startCharging", "stopCharging",
                                "cancelOrder", "startPause", "stopPause", "stateRequest",
                                "factsheetRequest")
    action_s: float = 1.0
    state_every_s: float = 30.0
    vis_every_s: float = 1.0
    reject_all: bool = False
    see: bool = False
    stop_m: float = 1.5
    map_id: str = MAP_ID


def _now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


@dataclass
class _Node:
    node_id: str
    seq: int
    released: bool
    x: float | None
    y: float | None
    theta: float | None
    actions: list[dict[str, Any]]


@dataclass
class _Edge:
    edge_id: str
    seq: int
    released: bool


@dataclass
class _Run:
    """The order it runs."""

    order_id: str = ""
    update_id: int = 0
    last_node_id: str = ""
    last_seq: int = 0
    nodes: list[_Node] = field(default_factory=list)     # not yet reached
    edges: list[_Edge] = field(default_factory=list)     # not yet traversed
    queue: list[dict[str, Any]] = field(default_factory=list)   # node actions to run
    running: dict[str, Any] | None = None
    running_until: float = 0.0


class VendorAgv:
    """See the module docstring. :meth:`start`, then :meth:`stop` (clean) or :meth:`kill`."""

    def __init__(self, spec: VendorSpec) -> None:
        self.spec = spec
        self.x, self.y, self.theta = spec.x, spec.y, spec.theta
        self.run = _Run()
        self.statuses: dict[str, tuple[str, str]] = {}     # actionId -> (type, status)
        self.loads: list[dict[str, Any]] = []
        self.errors: list[dict[str, Any]] = []
        self.charging = False
        self.paused = False
        self.driving = False
        self.blocked = False
        self.peers: dict[str, tuple[float, float, float]] = {}
        self.orders_received = 0
        self.rejected = 0
        self._ids = {"state": 0, "visualization": 0, "connection": 0, "factsheet": 0}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._connected = threading.Event()
        url = urlsplit(spec.broker)
        self._client = mqtt.Client(CallbackAPIVersion.VERSION2,
                                   client_id=f"vendor-{spec.serial}", clean_session=True)
        if url.username:
            self._client.username_pw_set(unquote(url.username),
                                         unquote(url.password) if url.password else None)
        self._host, self._port = url.hostname or "127.0.0.1", url.port or 1883
        self._client.will_set(self.topic("connection"), self._connection("CONNECTIONBROKEN"),
                              qos=1, retain=True)
        self._client.reconnect_delay_set(1, 2)
        self._client.on_connect = self._on_connect
        self._client.on_message = self._on_message

    # ------------------------------------------------------------ plumbing
    def topic(self, sub: str, serial: str | None = None) -> str:
        s = self.spec
        return f"{s.interface}/v2/{s.manufacturer}/{serial or s.serial}/{sub}"

    def _header(self, sub: str) -> dict[str, Any]:
        n = self._ids[sub]
        self._ids[sub] = n + 1
        return {"headerId": n, "timestamp": _now(), "version": self.spec.version,
                "manufacturer": self.spec.manufacturer, "serialNumber": self.spec.serial}

    def _connection(self, state: str) -> bytes:
        return json.dumps({**self._header("connection"), "connectionState": state}).encode()

    def start(self) -> None:
        self._client.connect(self._host, self._port, keepalive=5)
        self._client.loop_start()
        if not self._connected.wait(10.0):
            raise ConnectionError(f"vendor {self.spec.serial}: no broker connection")
        self._thread = threading.Thread(target=self._loop, name=f"vendor-{self.spec.serial}",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """A clean stop: OFFLINE, then DISCONNECT (no last will)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        info = self._client.publish(self.topic("connection"), self._connection("OFFLINE"),
                                    qos=1, retain=True)
        with contextlib.suppress(RuntimeError, ValueError):   # no broker: it goes all the same
            info.wait_for_publish(5.0)
        self._client.disconnect()
        self._client.loop_stop()

    def kill(self) -> None:
        """Vanish as a crash would: the socket closed, no DISCONNECT (the last will fires)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        sock = self._client.socket()
        self._client.loop_stop()
        if sock is not None:
            sock.close()

    def _on_connect(self, client: mqtt.Client, userdata: Any, flags: Any, reason: Any,
                    properties: Any) -> None:
        if reason.is_failure:
            return
        client.subscribe(self.topic("order"), qos=0)
        client.subscribe(self.topic("instantActions"), qos=0)
        if self.spec.see:
            client.subscribe(f"{self.spec.interface}/v2/+/+/visualization", qos=0)
        client.publish(self.topic("connection"), self._connection("ONLINE"), qos=1, retain=True)
        client.publish(self.topic("factsheet"), self._factsheet(), qos=0, retain=True)
        self._connected.set()
        with self._lock:
            self._publish_state()

    def _on_message(self, client: mqtt.Client, userdata: Any, msg: mqtt.MQTTMessage) -> None:
        try:
            data = json.loads(msg.payload)
        except ValueError:
            return
        if not isinstance(data, dict):
            return
        with self._lock:
            if msg.topic.endswith("/visualization"):
                self._on_peer(data)
            elif msg.topic == self.topic("order"):
                self._on_order(data)
            elif msg.topic == self.topic("instantActions"):
                self._on_instant(data)

    # ------------------------------------------------------------ messages in
    def _on_peer(self, data: dict[str, Any]) -> None:
        serial = data.get("serialNumber")
        pos = data.get("agvPosition")
        if serial == self.spec.serial or not isinstance(pos, dict):
            return
        try:
            self.peers[str(serial)] = (float(pos["x"]), float(pos["y"]), time.monotonic())
        except (KeyError, TypeError, ValueError):
            return

    def _error(self, kind: str, text: str, order_id: str) -> None:
        self.errors = [{"errorType": kind, "errorLevel": "WARNING", "errorDescription": text,
                        "errorReferences": [{"referenceKey": "orderId",
                                             "referenceValue": order_id}]}]
        self.rejected += 1
        self._publish_state()

    def _parse_nodes(self, data: dict[str, Any]) -> tuple[list[_Node], list[_Edge]]:
        nodes = []
        for n in data["nodes"]:
            p = n.get("nodePosition") or {}
            nodes.append(_Node(n["nodeId"], int(n["sequenceId"]), bool(n["released"]),
                               p.get("x"), p.get("y"), p.get("theta"),
                               list(n.get("actions") or [])))
        edges = [_Edge(e["edgeId"], int(e["sequenceId"]), bool(e["released"]))
                 for e in data["edges"]]
        nodes.sort(key=lambda n: n.seq)
        edges.sort(key=lambda e: e.seq)
        return nodes, edges

    def _on_order(self, data: dict[str, Any]) -> None:
        self.orders_received += 1
        try:
            order_id, update_id = str(data["orderId"]), int(data["orderUpdateId"])
            nodes, edges = self._parse_nodes(data)
        except (KeyError, TypeError, ValueError):
            self._error("validationError", "malformed order", str(data.get("orderId", "")))
            return
        if not nodes:
            self._error("validationError", "order without nodes", order_id)
            return
        run = self.run
        if order_id == run.order_id:
            if update_id <= run.update_id:
                return                          # the same update again, or an old one
            first = nodes[0]
            base_end = max((n.seq for n in run.nodes if n.released), default=run.last_seq)
            if first.seq != base_end:
                self._error("orderUpdateError", "update does not start at the end of the "
                            "base", order_id)
                return
            run.nodes = [n for n in run.nodes if n.seq < first.seq] + \
                [n for n in nodes if n.seq > run.last_seq]
            run.edges = [e for e in run.edges if e.seq < first.seq] + edges
            run.update_id = update_id
            self.statuses.update({str(a["actionId"]): (str(a["actionType"]), "WAITING")
                                  for n in nodes for a in n.actions
                                  if str(a["actionId"]) not in self.statuses})
            self._publish_state()
            return
        if self.spec.reject_all:
            self._error("orderError", "this AGV rejects every order", order_id)
            return
        if run.nodes or run.running or run.queue:
            self._error("orderError", "an order is still running", order_id)
            return
        listed = set(self.spec.actions)
        for n in nodes:
            for a in n.actions:
                if a.get("actionType") not in listed:
                    self._error("validationError", f"action {a.get('actionType')!r} is not "
                                "supported", order_id)
                    return
        first = nodes[0]
        if first.x is None or first.y is None or math.hypot(first.x - self.x,
                                                            first.y - self.y) > 0.5:
            self._error("validationError", "the first node is not where the AGV stands",
                        order_id)
            return
        self.errors = []
        self.run = _Run(order_id=order_id, update_id=update_id, last_node_id=first.node_id,
                        last_seq=first.seq, nodes=nodes[1:], edges=edges,
                        queue=list(first.actions))
        self.statuses = {str(a["actionId"]): (str(a["actionType"]), "WAITING")
                         for n in nodes for a in n.actions}
        self._publish_state()

    def _on_instant(self, data: dict[str, Any]) -> None:
        for a in data.get("actions") or []:
            if not isinstance(a, dict):
                continue
            kind = a.get("actionType") or a.get("actionName")
            aid = str(a.get("actionId", ""))
            if kind == "cancelOrder":
                for k, (t, s) in list(self.statuses.items()):
                    if s not in ("FINISHED", "FAILED"):
                        self.statuses[k] = (t, "FAILED")
                self.run.nodes, self.run.edges, self.run.queue = [], [], []
                self.run.running = None
            elif kind == "startPause":
                self.paused = True
            elif kind == "stopPause":
                self.paused = False
            elif kind == "startCharging":
                self.charging = True
            elif kind == "stopCharging":
                self.charging = False
            elif kind == "factsheetRequest":
                self._client.publish(self.topic("factsheet"), self._factsheet(), qos=0,
                                     retain=True)
            elif kind not in ("stateRequest",):
                self.statuses[aid] = (str(kind), "FAILED")
                continue
            self.statuses[aid] = (str(kind), "FINISHED")
        self._publish_state()

    # ------------------------------------------------------------ the loop
    def _loop(self) -> None:
        last = time.monotonic()
        next_state = last + self.spec.state_every_s
        next_vis = last
        while not self._stop.wait(0.05):
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                if self._step(now, dt) or now >= next_state:
                    self._publish_state()
                    next_state = now + self.spec.state_every_s
                if now >= next_vis:
                    next_vis = now + self.spec.vis_every_s
                    self._publish_visualization()

    def _ahead_blocked(self, tx: float, ty: float) -> bool:
        if not self.spec.see:
            return False
        heading = math.atan2(ty - self.y, tx - self.x)
        for px, py, t in self.peers.values():
            if time.monotonic() - t > 3.0:
                continue
            d = math.hypot(px - self.x, py - self.y)
            if d < self.spec.stop_m and abs(math.remainder(
                    math.atan2(py - self.y, px - self.x) - heading, math.tau)) < math.pi / 3:
                return True
        return False

    def _step(self, now: float, dt: float) -> bool:
        """Advance by ``dt``; whether something happened that a state must report."""
        run = self.run
        if run.running is not None:
            if now < run.running_until:
                return False
            action = run.running
            run.running = None
            kind = action.get("actionType")
            if kind == "pick":
                self.loads = [{"loadId": str(action["actionId"])}]
            elif kind == "drop":
                self.loads = []
            elif kind == "startCharging":
                self.charging = True
            self.statuses[str(action["actionId"])] = (str(kind), "FINISHED")
            return True
        if run.queue:
            action = run.queue.pop(0)
            run.running, run.running_until = action, now + self.spec.action_s
            self.statuses[str(action["actionId"])] = (str(action["actionType"]), "RUNNING")
            return True
        if not run.nodes or not run.nodes[0].released or self.paused:
            changed = self.driving
            self.driving = False
            return changed
        target = run.nodes[0]
        assert target.x is not None and target.y is not None
        if self._ahead_blocked(target.x, target.y):
            changed = self.driving
            self.driving, self.blocked = False, True
            return changed
        self.blocked = False
        dx, dy = target.x - self.x, target.y - self.y
        dist = math.hypot(dx, dy)
        step = self.spec.speed * dt
        started = not self.driving
        self.driving = True
        if dist > 1e-9:
            self.theta = math.atan2(dy, dx)
        if step < dist:
            self.x += dx / dist * step
            self.y += dy / dist * step
            return started
        self.x, self.y = target.x, target.y
        if target.theta is not None:
            self.theta = target.theta
        run.nodes.pop(0)
        run.edges = [e for e in run.edges if e.seq > target.seq]
        run.last_node_id, run.last_seq = target.node_id, target.seq
        run.queue = list(target.actions)
        if not run.nodes:
            self.driving = False
        return True

    # ------------------------------------------------------------ messages out
    def _position(self) -> dict[str, Any]:
        return {"x": self.x, "y": self.y, "theta": math.remainder(self.theta, math.tau),
                "mapId": self.spec.map_id, "positionInitialized": True}

    def state(self) -> dict[str, Any]:
        run = self.run
        v20 = self.spec.version.startswith("2.0.")
        node_states = []
        for n in run.nodes:
            item: dict[str, Any] = {"nodeId": n.node_id, "sequenceId": n.seq,
                                    "released": n.released}
            if n.x is not None and n.y is not None:
                item["nodePosition"] = {"x": n.x, "y": n.y, "theta": n.theta or 0.0,
                                        "mapId": self.spec.map_id}
            node_states.append(item)
        data: dict[str, Any] = {
            **self._header("state"),
            "orderId": run.order_id, "orderUpdateId": run.update_id,
            "lastNodeId": run.last_node_id, "lastNodeSequenceId": run.last_seq,
            "nodeStates": node_states,
            "edgeStates": [{"edgeId": e.edge_id, "sequenceId": e.seq, "released": e.released}
                           for e in run.edges],
            "driving": self.driving, "paused": self.paused,
            "newBaseRequest": bool(run.nodes) and not any(n.released for n in run.nodes[1:]),
            "agvPosition": self._position(),
            "velocity": {"vx": self.spec.speed if self.driving else 0.0, "vy": 0.0,
                         "omega": 0.0},
            "loads": list(self.loads),
            "actionStates": [{"actionId": k, "actionType": t, "actionStatus": s}
                             for k, (t, s) in self.statuses.items()],
            "batteryState": {"batteryCharge": 90.0, "charging": self.charging},
            "operatingMode": "AUTOMATIC",
            "errors": list(self.errors),
            "safetyState": {"eStop": "NONE", "fieldViolation": self.blocked},
        }
        if v20:
            for item in node_states:          # the 2.0 schema wants theta on every one
                item.get("nodePosition", {}).setdefault("theta", 0.0)
        return data

    def _publish_state(self) -> None:
        self._client.publish(self.topic("state"), json.dumps(self.state()).encode(), qos=0)

    def _publish_visualization(self) -> None:
        data = {**self._header("visualization"), "agvPosition": self._position(),
                "velocity": {"vx": self.spec.speed if self.driving else 0.0, "vy": 0.0,
                             "omega": 0.0}}
        self._client.publish(self.topic("visualization"), json.dumps(data).encode(), qos=0)

    def factsheet(self) -> dict[str, Any]:
        s = self.spec
        v20 = s.version.startswith("2.0.")
        actions = [{"actionType": a, "actionScopes": ["INSTANT"] if a in (
            "cancelOrder", "startPause", "stopPause", "stateRequest", "factsheetRequest",
            "stopCharging") else ["NODE"]} for a in s.actions]
        data: dict[str, Any] = {
            **self._header("factsheet"),
            "typeSpecification": {"seriesName": "TestCart", "agvKinematic": "DIFF",
                                  "agvClass": "CARRIER", "maxLoadMass": 1000.0,
                                  "localizationTypes": ["NATURAL"],
                                  "navigationTypes": ["AUTONOMOUS"]},
            "physicalParameters": {"speedMin": 0.0, "speedMax": s.speed, "accelerationMax": 1.0,
                                   "decelerationMax": 1.0, "heightMin": 0.3, "heightMax": 0.5,
                                   "width": s.width, "length": s.length},
            "protocolLimits": {"maxStringLens": {}, "maxArrayLens": {},
                               "timing": {"minOrderInterval": 0.1, "minStateInterval": 0.05}},
            "protocolFeatures": {"optionalParameters": [], "agvActions": actions},
            "agvGeometry": {},
            "loadSpecification": {},
        }
        if v20:
            data["localizationParameters"] = {}
        return data

    def _factsheet(self) -> bytes:
        return json.dumps(self.factsheet()).encode()
