"""An agent's master control on an MQTT broker: any VDA 5050 master control, not only ours.

Topics ``{interfaceName}/v2/{manufacturer}/{serialNumber}/{topic}`` (§6.3 to §6.5;
:class:`fleet.transport.mqtt.VdaAddress`), with the QoS and retain flags of §6.2:
``order`` and ``instantActions`` are subscribed at QoS 0; ``state``, ``visualization`` and
``factsheet`` are sent at QoS 0, ``connection`` at QoS 1; ``connection`` and ``factsheet``
are retained. The connection's last will is a retained CONNECTIONBROKEN, so that the broker
tells the master control when the agent dies or its network goes. After a lost connection
the client reconnects on its own and the node says ONLINE again (the will has overwritten
it) and sends its factsheet again.

Messages are written and read in the AGV's version (:mod:`agents.wire_versions`); a
payload that is not a valid message of its topic goes to ``on_bad`` with the reason.

Example::

    link = MqttMasterLink.connect(parse_broker_url("mqtt://agv01:pw@127.0.0.1:1883"),
                                  VdaAddress("acme", "agv01"), version="2.0.0", name="agent")
    link.start(on_message, on_bad)
    ...
    link.stop()
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from agents.master_link import BadHandler, InboundHandler, MasterLink
from agents.wire_versions import Outbound, read_instant_actions, read_order, render
from fleet.protocol import ProtocolError, Subtopic
from fleet.protocol.builders import build_connection
from fleet.protocol.header import HeaderCounter
from fleet.protocol.vda5050 import ConnectionState
from fleet.protocol.wire import site_timestamp
from fleet.transport.mqtt import QOS, RETAINED, BrokerUrl, MqttClient, VdaAddress, Will

__all__ = ["MqttMasterLink", "will_payload"]

log = logging.getLogger("agents.mqtt_link")

# How long an orderly stop waits for its last messages to leave, s.
_FLUSH_S = 2.0


def will_payload(address: VdaAddress, *, version: str) -> bytes:
    """The last will: a CONNECTIONBROKEN connection message of the AGV at ``address``.
    Its header is the one of when it was set (the broker sends it as it is)."""
    header = HeaderCounter().header(address.manufacturer, address.serial_number,
                                    Subtopic.CONNECTION, site_timestamp(0.0))
    message = build_connection(header, ConnectionState.CONNECTIONBROKEN)
    return render(message, version=version)


class MqttMasterLink(MasterLink):
    """See the module docstring. Made by :meth:`connect`."""

    def __init__(self, client: MqttClient, address: VdaAddress, *, version: str,
                 name: str) -> None:
        self.client = client
        self.address = address
        self.manufacturer = address.manufacturer
        self.version = version
        self.name = name
        self.description = f"MQTT {client.broker} ({address.prefix}, VDA 5050 {version})"
        self._on_reconnect: Callable[[], None] | None = None
        self._lock = threading.Lock()
        self._serving = False
        self._stopped = False

    @classmethod
    def connect(cls, broker: BrokerUrl, address: VdaAddress, *, version: str, name: str,
                timeout_s: float = 10.0) -> MqttMasterLink:
        """Connect to the broker with the last will set; MqttAuthError, MqttConnectError or
        TlsHandshakeError (one line each) when it cannot be reached or refuses the login."""
        holder: list[MqttMasterLink] = []
        will = Will(address.topic(Subtopic.CONNECTION), will_payload(address, version=version),
                    qos=QOS[Subtopic.CONNECTION], retain=True)
        client = MqttClient(broker, client_id=f"agvfleet-agent-{address.serial_number}",
                            will=will, on_connect=lambda c: holder[0]._connected(c)
                            if holder else None)
        link = cls(client, address, version=version, name=name)
        holder.append(link)
        client.connect(timeout_s=timeout_s)
        return link

    def _connected(self, client: MqttClient) -> None:
        with self._lock:
            hook = self._on_reconnect if self._serving and client.connections > 1 else None
        if hook is not None:
            hook()

    def start(self, on_message: InboundHandler, on_bad: BadHandler, *,
              on_reconnect: Callable[[], None] | None = None) -> None:
        version = self.version

        def order(topic: str, payload: bytes) -> None:
            try:
                message = read_order(payload, version=version)
            except ProtocolError as exc:
                log.warning("%s: dropped a malformed order: %s", self.name, str(exc)[:200])
                on_bad(Subtopic.ORDER.value, exc)
                return
            on_message(Subtopic.ORDER, message)

        def instant(topic: str, payload: bytes) -> None:
            try:
                message = read_instant_actions(payload, version=version)
            except ProtocolError as exc:
                log.warning("%s: dropped malformed instantActions: %s", self.name,
                            str(exc)[:200])
                on_bad(Subtopic.INSTANT_ACTIONS.value, exc)
                return
            on_message(Subtopic.INSTANT_ACTIONS, message)

        with self._lock:
            self._on_reconnect = on_reconnect
            self._serving = True
        self.client.subscribe(self.address.topic(Subtopic.ORDER), order,
                              qos=QOS[Subtopic.ORDER])
        self.client.subscribe(self.address.topic(Subtopic.INSTANT_ACTIONS), instant,
                              qos=QOS[Subtopic.INSTANT_ACTIONS])

    def send(self, subtopic: Subtopic, message: Outbound) -> None:
        payload = render(message, version=self.version)
        if not self.client.publish(self.address.topic(subtopic), payload, qos=QOS[subtopic],
                                   retain=subtopic in RETAINED):
            log.debug("%s: %s not sent (no broker connection)", self.name, subtopic.value)

    def stop(self) -> None:
        """Idempotent: the command that connected the link stops it too, should the node
        never have run."""
        with self._lock:
            self._serving = False
            if self._stopped:
                return
            self._stopped = True
        self.client.close(flush_s=_FLUSH_S)
