"""One MQTT connection to a broker: a thin, typed wrapper of paho-mqtt.

paho-mqtt is the Eclipse project's client (MQTT 3.1.1 and 5, TLS, last will, retained
messages, automatic reconnection); its network thread calls back like zenoh's, so the
services built on it keep their one-worker design: a callback only parses and queues.

- :func:`parse_broker_url` reads ``mqtt://USER:PASSWORD@HOST:PORT`` or
  ``mqtts://USER@HOST:8883?ca=CA.crt&password-file=FILE`` (a password in a file keeps it
  out of the process list; ``cert=`` and ``key=`` give a client certificate).
- :class:`MqttClient` connects (raising :class:`MqttAuthError` with a clear line for a
  wrong user name or password, :class:`MqttConnectError` when no broker answers or TLS
  fails), sets the last will, and after a lost connection reconnects on its own,
  subscribes again and calls ``on_connect`` again (where a VDA 5050 client publishes its
  retained ``connection`` ONLINE anew: the broker's last will has overwritten it).

Example::

    client = MqttClient(parse_broker_url("mqtt://dispatcher:pw@127.0.0.1:1883"),
                        client_id="dispatcher")
    client.subscribe("uagv/v2/+/+/state", lambda topic, payload: ...)
    client.connect(timeout_s=5.0)
    client.publish("uagv/v2/acme/agv-1/order", b"{...}", qos=0)
    client.close()
"""

from __future__ import annotations

import contextlib
import logging
import socket
import ssl
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, unquote, urlsplit

import paho.mqtt.client as paho
from paho.mqtt.enums import CallbackAPIVersion

from fleet.transport.errors import (
    AuthenticationError,
    ConnectError,
    TlsHandshakeError,
    TransportConfigError,
)

__all__ = ["BrokerUrl", "MqttAuthError", "MqttClient", "MqttConnectError", "Will",
           "parse_broker_url"]

log = logging.getLogger("fleet.transport.mqtt")

Handler = Callable[[str, bytes], None]

# reconnection back-off bounds, s (paho doubles the delay from the first to the second)
_RECONNECT_MIN_S = 0.2
_RECONNECT_MAX_S = 5.0
# the MQTT keep-alive, s: a client silent for 1.5 times this is taken as gone and its last
# will published
_KEEPALIVE_S = 10
_WILD = frozenset("+#")


class MqttConnectError(ConnectError):
    """No MQTT connection: no broker answers at the address, or it refused us."""


class MqttAuthError(AuthenticationError, MqttConnectError):
    """The broker refused the connection: wrong user name or password, or not allowed."""


@dataclass(frozen=True)
class BrokerUrl:
    """Where the broker is and how to log in (``tls``: verify it against ``ca``)."""

    host: str
    port: int
    username: str | None = None
    password: str | None = None
    tls: bool = False
    ca: Path | None = None
    cert: Path | None = None
    key: Path | None = None

    def __str__(self) -> str:
        user = f"{self.username}@" if self.username else ""
        return f"{'mqtts' if self.tls else 'mqtt'}://{user}{self.host}:{self.port}"


def parse_broker_url(url: str) -> BrokerUrl:
    """``mqtt://`` or ``mqtts://`` URL -> BrokerUrl; TransportConfigError naming what is wrong
    (the password is never repeated in the message)."""
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise TransportConfigError(f"bad broker URL: {exc}") from None
    if parts.scheme not in ("mqtt", "mqtts"):
        raise TransportConfigError(f"bad broker URL {_redacted(url)!r}: the scheme must be "
                                   "mqtt:// or mqtts://")
    if not parts.hostname:
        raise TransportConfigError(f"bad broker URL {_redacted(url)!r}: no host")
    query = parse_qs(parts.query, strict_parsing=False)
    known = {"ca", "cert", "key", "password-file"}
    unknown = sorted(set(query) - known)
    if unknown:
        raise TransportConfigError(f"bad broker URL {_redacted(url)!r}: unknown parameter "
                                   f"{unknown[0]!r} (known: {', '.join(sorted(known))})")

    def path(name: str) -> Path | None:
        values = query.get(name)
        if not values:
            return None
        p = Path(values[-1])
        if not p.is_file():
            raise TransportConfigError(f"broker URL: {name} file {p} does not exist")
        return p

    password = unquote(parts.password) if parts.password is not None else None
    pw_file = path("password-file")
    if pw_file is not None:
        password = pw_file.read_text("utf-8").strip()
    tls = parts.scheme == "mqtts"
    if not tls and (query.get("ca") or query.get("cert")):
        raise TransportConfigError(f"bad broker URL {_redacted(url)!r}: ca= and cert= need "
                                   "mqtts://")
    return BrokerUrl(host=parts.hostname, port=port or (8883 if tls else 1883),
                     username=unquote(parts.username) if parts.username else None,
                     password=password, tls=tls, ca=path("ca"), cert=path("cert"),
                     key=path("key"))


def _redacted(url: str) -> str:
    parts = urlsplit(url)
    if parts.password is None:
        return url
    return url.replace(f":{parts.password}@", ":***@", 1)


@dataclass(frozen=True)
class Will:
    """The last will: what the broker publishes for us when we vanish."""

    topic: str
    payload: bytes
    qos: int = 1
    retain: bool = True


class MqttClient:
    """See the module docstring. ``on_connect`` runs on paho's thread after every
    (re)connection, after the subscriptions are renewed."""

    def __init__(self, broker: BrokerUrl, *, client_id: str, will: Will | None = None,
                 on_connect: Callable[[MqttClient], None] | None = None,
                 on_disconnect: Callable[[MqttClient], None] | None = None) -> None:
        self.broker = broker
        self.client_id = client_id
        self._on_connect_hook = on_connect
        self._on_disconnect_hook = on_disconnect
        self._handlers: dict[str, tuple[Handler, int]] = {}
        self._wild: dict[str, tuple[Handler, int]] = {}
        self._lock = threading.Lock()
        self._connected = threading.Event()
        self._refused: str | None = None
        self._closed = False
        self._last_sent: paho.MQTTMessageInfo | None = None
        self.connections = 0
        client = self._client = paho.Client(CallbackAPIVersion.VERSION2, client_id=client_id,
                                            protocol=paho.MQTTv311, clean_session=True)
        if broker.username is not None:
            client.username_pw_set(broker.username, broker.password)
        self._tls: ssl.SSLContext | None = None
        if broker.tls:
            context = self._tls = ssl.create_default_context(
                cafile=str(broker.ca) if broker.ca else None)
            if broker.cert is not None:
                context.load_cert_chain(str(broker.cert),
                                        str(broker.key) if broker.key else None)
            client.tls_set_context(context)
        if will is not None:
            client.will_set(will.topic, will.payload, qos=will.qos, retain=will.retain)
        client.reconnect_delay_set(min_delay=1, max_delay=int(_RECONNECT_MAX_S))
        client.on_connect = self._on_connect
        client.on_disconnect = self._on_disconnect
        client.on_message = self._on_message

    # ------------------------------------------------------------------ connecting
    def connect(self, *, timeout_s: float = 10.0) -> None:
        """Connect and start the network thread; raises MqttAuthError or MqttConnectError
        (and leaves nothing running) if the broker cannot be reached or refuses us
        within ``timeout_s``."""
        where = str(self.broker)
        if self._tls is not None:
            self._check_tls(where, timeout_s)
        try:
            self._client.connect(self.broker.host, self.broker.port, keepalive=_KEEPALIVE_S)
        except ssl.SSLError as exc:
            raise TlsHandshakeError(f"TLS handshake with the MQTT broker {where} failed: "
                                    f"{exc.reason or exc}") from None
        except OSError as exc:
            raise MqttConnectError(f"no MQTT broker at {where}: {exc.strerror or exc}") \
                from None
        self._client.loop_start()
        if not self._connected.wait(timeout_s) or self._refused:
            refused = self._refused
            self._closed = True
            self._client.loop_stop()
            self._client.disconnect()
            if refused:
                raise MqttAuthError(f"the MQTT broker {where} refused {self.client_id!r} "
                                    f"(user {self.broker.username!r}): {refused}")
            raise MqttConnectError(f"the MQTT broker {where} did not accept the connection "
                                   f"within {timeout_s:g} s")

    def _check_tls(self, where: str, timeout_s: float) -> None:
        """One handshake of our own first: paho leaves a failed TLS socket unclosed and its
        error unexplained."""
        try:
            with socket.create_connection((self.broker.host, self.broker.port),
                                          timeout=timeout_s) as raw:
                assert self._tls is not None
                with self._tls.wrap_socket(raw, server_hostname=self.broker.host):
                    pass
        except ssl.SSLError as exc:
            raise TlsHandshakeError(f"TLS handshake with the MQTT broker {where} failed: "
                                    f"{exc.reason or exc}") from None
        except OSError as exc:
            raise MqttConnectError(f"no MQTT broker at {where}: {exc.strerror or exc}") \
                from None

    @property
    def connected(self) -> bool:
        """Whether the connection is up now."""
        return self._connected.is_set() and self._refused is None

    def wait_connected(self, timeout_s: float) -> bool:
        """Wait (bounded) until the connection is up; whether it is."""
        return self._connected.wait(timeout_s) and self._refused is None

    def close(self, *, flush_s: float = 0.0) -> None:
        """Disconnect cleanly (no last will) and stop the network thread; with ``flush_s``,
        first wait up to that long for the messages queued to leave (the last one sent:
        they leave in order)."""
        last = self._last_sent
        if flush_s > 0 and last is not None and self.connected:
            with contextlib.suppress(RuntimeError, ValueError):
                last.wait_for_publish(timeout=flush_s)
        self._closed = True
        self._client.disconnect()
        self._client.loop_stop()

    def kill(self) -> None:
        """Drop the connection without a DISCONNECT (the broker then publishes the last
        will), as a crash would."""
        self._closed = True
        sock = self._client.socket()
        self._client.loop_stop()
        if sock is not None:
            sock.close()

    def _on_connect(self, client: paho.Client, userdata: Any, flags: Any, reason: Any,
                    properties: Any) -> None:
        if reason.is_failure:
            self._refused = str(reason)
            if self.connections > 0:
                log.error("%s: the MQTT broker %s refused the reconnection (%s); not trying "
                          "again", self.client_id, self.broker, reason)
            self._connected.set()
            client.disconnect()
            return
        self._refused = None
        self.connections += 1
        with self._lock:
            subs = list(self._handlers.items())
        for topic, (_, qos) in subs:
            client.subscribe(topic, qos=qos)
        self._connected.set()
        if self.connections > 1:
            log.info("%s: reconnected to %s", self.client_id, self.broker)
        if self._on_connect_hook is not None:
            self._on_connect_hook(self)

    def _on_disconnect(self, client: paho.Client, userdata: Any, flags: Any, reason: Any,
                       properties: Any) -> None:
        if self._refused is None:
            self._connected.clear()
        # a refused login is not a lost broker: connect() says so in its error, and paho
        # does not reconnect after the disconnect that follows a refusal
        if not self._closed and self._refused is None:
            log.warning("%s: lost the MQTT broker %s (%s); reconnecting", self.client_id,
                        self.broker, reason)
            if self._on_disconnect_hook is not None:
                self._on_disconnect_hook(self)

    # ------------------------------------------------------------------ messages
    def subscribe(self, topic: str, handler: Handler, *, qos: int = 0) -> None:
        """Call ``handler(topic, payload)`` for each message matching ``topic`` (an MQTT
        filter), now and after every reconnection."""
        with self._lock:
            self._handlers[topic] = (handler, qos)
            if _WILD.intersection(topic):
                self._wild[topic] = (handler, qos)
        if self._connected.is_set():
            self._client.subscribe(topic, qos=qos)

    def publish(self, topic: str, payload: bytes, *, qos: int = 0,
                retain: bool = False) -> bool:
        """Queue one message; False when it could not be queued (no connection)."""
        info = self._client.publish(topic, payload, qos=qos, retain=retain)
        self._last_sent = info
        return bool(info.rc == paho.MQTT_ERR_SUCCESS)

    def _on_message(self, client: paho.Client, userdata: Any, message: paho.MQTTMessage) -> None:
        topic = message.topic
        with self._lock:
            # a filter without wildcards matches its own topic only: looked up, not matched
            # (a master control subscribes to a few topics of each of its many AGVs)
            exact = self._handlers.get(topic)
            handlers = [exact[0]] if exact is not None and not _WILD.intersection(topic) \
                else []
            handlers += [h for f, (h, _) in self._wild.items()
                         if paho.topic_matches_sub(f, topic)]
        for handler in handlers:
            try:
                handler(message.topic, bytes(message.payload))
            except Exception:                    # a bad handler must not kill the thread
                log.exception("%s: handler of %s failed", self.client_id, message.topic)
