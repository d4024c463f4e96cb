"""A VDA 5050 master control of the tests' own, on a real MQTT broker: paho and plain JSON,
nothing of agvfleet (it stands for a master control that is not ours).

    master = Master(url, "uagv/v2/agvfleet/agv01", version="2.1.0")
    master.send("order", order_message(...))
    state = master.wait("state", lambda s: s["lastNodeId"] == "n1", timeout_s=60)
    master.close()

It hears every topic of the AGV, keeps each message in order of arrival, and checks each
against the official schema of the AGV's version (:attr:`Master.invalid`: what failed).
Every wait is bounded.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any
from urllib.parse import unquote, urlsplit

import paho.mqtt.client as mqtt
from paho.mqtt.enums import CallbackAPIVersion

from tests.fleet.dispatch.vendor.schemas import schema_errors

__all__ = ["Heard", "Master", "edge", "node", "order_message"]

Json = dict[str, Any]


@dataclass(frozen=True)
class Heard:
    """One message received: its topic's last level, its JSON, whether it was retained."""

    topic: str
    data: Json
    retained: bool


def _now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def node(node_id: str, seq: int, x: float, y: float, *, released: bool = True,
         version: str = "2.1.0", map_id: str = "printing-factory") -> Json:
    """A node of an order at (x, y) m, deviation 0.5 m, in ``version``'s field names."""
    dev = "allowedDeviationXy" if version.startswith("2.0.") else "allowedDeviationXY"
    return {"nodeId": node_id, "sequenceId": seq, "released": released, "actions": [],
            "nodePosition": {"x": x, "y": y, "mapId": map_id, dev: 0.5}}


def edge(edge_id: str, seq: int, start: str, end: str, *, released: bool = True) -> Json:
    return {"edgeId": edge_id, "sequenceId": seq, "released": released,
            "startNodeId": start, "endNodeId": end, "actions": []}


def order_message(order_id: str, update: int, nodes: list[Json], edges: list[Json]) -> Json:
    """An order's body (the master adds the header)."""
    return {"orderId": order_id, "orderUpdateId": update, "nodes": nodes, "edges": edges}


class Master:
    """See the module docstring. ``prefix``: ``interface/v2/manufacturer/serial``."""

    def __init__(self, url: str, prefix: str, *, version: str) -> None:
        self.prefix = prefix
        self.version = version
        _, _, self.manufacturer, self.serial = prefix.split("/")
        self.heard: list[Heard] = []
        self.invalid: list[str] = []
        self._ids: dict[str, int] = {}
        self._cond = threading.Condition()
        parts = urlsplit(url)
        self._client = mqtt.Client(CallbackAPIVersion.VERSION2, client_id="test-master",
                                   clean_session=True)
        if parts.username:
            self._client.username_pw_set(unquote(parts.username),
                                         unquote(parts.password) if parts.password else None)
        self._client.on_message = self._on_message
        subscribed = threading.Event()
        self._client.on_subscribe = lambda *a: subscribed.set()
        self._client.on_connect = lambda c, *a: c.subscribe(f"{prefix}/+", qos=1)
        self._client.connect(parts.hostname or "127.0.0.1", parts.port or 1883, keepalive=10)
        self._client.loop_start()
        assert subscribed.wait(10.0), f"the test's master control did not subscribe to {url}"

    def _on_message(self, client: mqtt.Client, userdata: Any, message: mqtt.MQTTMessage) -> None:
        topic = message.topic.rsplit("/", 1)[-1]
        data = json.loads(message.payload)
        problems = schema_errors(self.version, topic, data)
        with self._cond:
            if problems:
                self.invalid.append(f"{topic}: {problems[:3]}")
            self.heard.append(Heard(topic, data, bool(message.retain)))
            self._cond.notify_all()

    def send(self, topic: str, body: Json | bytes) -> None:
        """Publish ``body`` (with a header) or raw bytes on the AGV's ``topic``, QoS 0."""
        if isinstance(body, bytes):
            payload = body
        else:
            header_id = self._ids.get(topic, 0)
            self._ids[topic] = header_id + 1
            payload = json.dumps({"headerId": header_id, "timestamp": _now(),
                                  "version": self.version, "manufacturer": self.manufacturer,
                                  "serialNumber": self.serial, **body}).encode()
        self._client.publish(f"{self.prefix}/{topic}", payload, qos=0).wait_for_publish(5.0)

    def count(self, topic: str) -> int:
        with self._cond:
            return sum(1 for h in self.heard if h.topic == topic)

    def wait(self, topic: str, match: Callable[[Json], bool], *, timeout_s: float,
             after: int = 0, what: str = "") -> Json:
        """The first message on ``topic`` after the ``after``-th one of that topic for which
        ``match`` holds; AssertionError with the last one heard when the bound runs out."""
        def found() -> Json | None:
            seen = [h.data for h in self.heard if h.topic == topic][after:]
            return next((d for d in seen if match(d)), None)

        with self._cond:
            hit = self._cond.wait_for(found, timeout_s)
            if hit is not None:
                return hit
            last = [h.data for h in self.heard if h.topic == topic][-1:]
        raise AssertionError(f"no {topic} {what} within {timeout_s:g} s; last: {last}")

    def close(self) -> None:
        self._client.disconnect()
        self._client.loop_stop()
        # the network thread may stop before it closes the socket
        sock = self._client.socket()
        if sock is not None:
            sock.close()
