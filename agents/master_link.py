"""The agent's link to its master control: VDA 5050 orders and instant actions in, state,
visualization, connection and factsheet out, over zenoh or an MQTT broker.

:class:`agents.node.AgentNode` talks to its master control only through a
:class:`MasterLink`, so neither it nor the :class:`~agents.controller.AgentController`
knows the transport:

- :class:`ZenohMasterLink`: agvfleet's own dispatcher on zenoh (``uagv/v2/{manufacturer}/
  {serial}/...``); the visualization the node puts on zenoh for its peers is the master's
  too (:attr:`MasterLink.shares_zenoh`), and lockstep runs wait for the dispatcher;
- :class:`agents.mqtt_link.MqttMasterLink`: any VDA 5050 master control on an MQTT broker.

A link parses what it receives in its AGV's version (:mod:`agents.wire_versions`): a valid
message goes to ``on_message(subtopic, message)``, a malformed one to
``on_bad(topic, error)`` (the topic's last level and the protocol's reason); both are called
on the transport's threads and must only queue. What the vehicle and the world are (the
simulated vehicle, peers' visualizations, the liveliness token) is not the link's.

Example::

    link = ZenohMasterLink(session, manufacturer="agvfleet", serial="agv01", name="agent")
    link.start(on_message, on_bad)
    link.send(Subtopic.STATE, state)
    link.stop()
"""

from __future__ import annotations

import abc
import logging
from collections.abc import Callable

import zenoh

from agents.wire_versions import Outbound
from fleet.protocol import InstantActions, Order, ProtocolError, Subtopic, agv_topic
from fleet.protocol.wire import PROTOCOL_VERSION
from fleet.transport import BadPayloadError, JsonSubscriber, subscribe_json

__all__ = ["BadHandler", "Inbound", "InboundHandler", "MasterLink", "ZenohMasterLink"]

log = logging.getLogger("agents.master_link")

Inbound = Order | InstantActions
InboundHandler = Callable[[Subtopic, Inbound], None]
"""``(subtopic, message)``: a valid order or instantActions on the AGV's own topic."""
BadHandler = Callable[[str, ProtocolError], None]
"""``(topic, reason)``: a malformed one, dropped (``topic``: ``order``, ``instantActions``)."""

JSON = zenoh.Encoding.APPLICATION_JSON


class MasterLink(abc.ABC):
    """One AGV's messages to and from its master control (see the module docstring).

    manufacturer: the third topic level and every header's ``manufacturer``. version: the
    VDA 5050 version spoken (``2.0.0``, ``2.1.0``). shares_zenoh: the master reads the
    visualization the node puts on zenoh for its peers (so the node sends it no other) and
    takes part in lockstep ticks. description: where the master is, for log lines.
    """

    manufacturer: str
    version: str = PROTOCOL_VERSION
    shares_zenoh: bool = False
    description: str = ""

    @abc.abstractmethod
    def start(self, on_message: InboundHandler, on_bad: BadHandler, *,
              on_reconnect: Callable[[], None] | None = None) -> None:
        """Receive from now on. ``on_reconnect``: called (on the transport's thread) after the
        link came back from a lost connection, where the node says ONLINE again."""

    @abc.abstractmethod
    def send(self, subtopic: Subtopic, message: Outbound) -> None:
        """Send ``message`` on the AGV's ``subtopic`` (with that topic's QoS and retain flag)."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop receiving and close what :meth:`start` opened; sent messages are delivered
        first (an OFFLINE connection included)."""


class ZenohMasterLink(MasterLink):
    """agvfleet's dispatcher over zenoh (``session``: the node's)."""

    shares_zenoh = True

    def __init__(self, session: zenoh.Session, *, manufacturer: str, serial: str,
                 name: str) -> None:
        self.session = session
        self.manufacturer = manufacturer
        self.serial = serial
        self.name = name
        self.description = "zenoh"
        self._subs: list[JsonSubscriber[Order] | JsonSubscriber[InstantActions]] = []

    def _key(self, subtopic: Subtopic) -> str:
        return agv_topic(self.manufacturer, self.serial, subtopic)

    def start(self, on_message: InboundHandler, on_bad: BadHandler, *,
              on_reconnect: Callable[[], None] | None = None) -> None:
        def bad(key: str, exc: BadPayloadError) -> None:
            topic = key.rsplit("/", 1)[-1]
            # the protocol's own reason when its parser refused the payload; one refused
            # before parsing (too large) is worded the same way, the topic being the type
            cause = exc.__cause__
            on_bad(topic, cause if isinstance(cause, ProtocolError)
                   else ProtocolError(topic, str(exc)))

        self._subs.append(subscribe_json(
            self.session, self._key(Subtopic.ORDER), Order,
            lambda key, m: on_message(Subtopic.ORDER, m), name=self.name, on_bad=bad))
        self._subs.append(subscribe_json(
            self.session, self._key(Subtopic.INSTANT_ACTIONS), InstantActions,
            lambda key, m: on_message(Subtopic.INSTANT_ACTIONS, m), name=self.name,
            on_bad=bad))

    def send(self, subtopic: Subtopic, message: Outbound) -> None:
        self.session.put(self._key(subtopic), message.to_json(), encoding=JSON,
                         congestion_control=zenoh.CongestionControl.BLOCK)

    def stop(self) -> None:
        while self._subs:
            self._subs.pop().undeclare()
