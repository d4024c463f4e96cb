"""The MQTT transport against a real broker process on loopback: login, ACL, TLS, last will,
reconnection, and the broker URL's checks."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from fleet.protocol.errors import KeyExprError
from fleet.protocol.topics import Subtopic
from fleet.transport.errors import TlsHandshakeError, TransportConfigError
from fleet.transport.mqtt import (
    MqttAuthError,
    MqttClient,
    MqttConnectError,
    MqttRoster,
    VdaAddress,
    Will,
    mosquitto_acl,
    parse_broker_url,
    parse_mqtt_topic,
)
from tests.mqtt_broker import MqttBroker, require_mosquitto

WAIT_S = 10.0
AGV1, AGV2 = VdaAddress("acme", "agv-1"), VdaAddress("acme", "agv-2")
USERS = {"dispatcher": "dpw", "agv-1": "pw1", "agv-2": "pw2", "monitor": "mpw"}


def _acl() -> str:
    text = mosquitto_acl(MqttRoster("dispatcher", {"agv-1": AGV1, "agv-2": AGV2}))
    return text + "\nuser monitor\ntopic read #\n"      # a test-only reader of everything


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[MqttBroker]:
    b = MqttBroker.start(tmp_path, users=USERS, acl=_acl(), tls=True)
    try:
        yield b
    finally:
        b.stop()


class Inbox:
    """Messages received, with a bounded wait for one on a topic."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, bytes]] = []
        self._cond = threading.Condition()

    def __call__(self, topic: str, payload: bytes) -> None:
        with self._cond:
            self.messages.append((topic, payload))
            self._cond.notify_all()

    def wait(self, topic: str, payload: bytes | None = None) -> None:
        with self._cond:
            ok = self._cond.wait_for(lambda: any(
                t == topic and (payload is None or p == payload) for t, p in self.messages),
                WAIT_S)
        assert ok, f"nothing on {topic} within {WAIT_S} s; got {self.messages}"

    def on(self, topic: str) -> list[bytes]:
        with self._cond:
            return [p for t, p in self.messages if t == topic]


def _client(broker: MqttBroker, user: str, password: str | None = None, **kw: object) -> MqttClient:
    url = parse_broker_url(broker.url(user, USERS[user] if password is None else password))
    return MqttClient(url, client_id=f"{user}-test", **kw)  # type: ignore[arg-type]


def test_messages_go_from_one_client_to_another(broker: MqttBroker) -> None:
    inbox = Inbox()
    agv = _client(broker, "agv-1")
    agv.subscribe(AGV1.topic(Subtopic.ORDER), inbox)
    agv.connect(timeout_s=WAIT_S)
    master = _client(broker, "dispatcher")
    master.connect(timeout_s=WAIT_S)
    try:
        assert master.publish(AGV1.topic(Subtopic.ORDER), b'{"n": 1}', qos=1)
        inbox.wait(AGV1.topic(Subtopic.ORDER), b'{"n": 1}')
    finally:
        agv.close()
        master.close()


def test_a_wrong_password_is_refused_with_a_clear_error(broker: MqttBroker) -> None:
    require_mosquitto("refusing a wrong password")
    client = _client(broker, "agv-1", "not-the-password")
    with pytest.raises(MqttAuthError, match=r"refused 'agv-1-test' \(user 'agv-1'\): "
                                            r"(Bad user name or password|Not authorized)"):
        client.connect(timeout_s=WAIT_S)
    assert not client.connected


def test_no_broker_is_a_connect_error(tmp_path: Path) -> None:
    from agvfleet.launch import free_port
    client = MqttClient(parse_broker_url(f"mqtt://127.0.0.1:{free_port()}"), client_id="x")
    with pytest.raises(MqttConnectError, match=r"no MQTT broker at mqtt://127\.0\.0\.1:\d+"):
        client.connect(timeout_s=WAIT_S)


def test_an_agv_cannot_publish_another_agvs_order_nor_its_state(broker: MqttBroker) -> None:
    require_mosquitto("the access control list")
    spy, victim_inbox = Inbox(), Inbox()
    monitor = _client(broker, "monitor")
    monitor.subscribe("#", spy)
    monitor.connect(timeout_s=WAIT_S)
    victim = _client(broker, "agv-2")
    victim.subscribe(AGV2.topic(Subtopic.ORDER), victim_inbox)
    victim.connect(timeout_s=WAIT_S)
    rogue = _client(broker, "agv-1")
    rogue.connect(timeout_s=WAIT_S)
    master = _client(broker, "dispatcher")
    master.connect(timeout_s=WAIT_S)
    try:
        rogue.publish(AGV2.topic(Subtopic.ORDER), b"forged order", qos=1)
        rogue.publish(AGV2.topic(Subtopic.STATE), b"forged state", qos=1)
        rogue.publish(AGV1.topic(Subtopic.ORDER), b"own order", qos=1)
        # the broker handles one client's messages in order: once its own state is through,
        # the forged ones were judged
        rogue.publish(AGV1.topic(Subtopic.STATE), b"own state", qos=1)
        spy.wait(AGV1.topic(Subtopic.STATE), b"own state")
        master.publish(AGV2.topic(Subtopic.ORDER), b"real order", qos=1)
        victim_inbox.wait(AGV2.topic(Subtopic.ORDER), b"real order")
        assert victim_inbox.on(AGV2.topic(Subtopic.ORDER)) == [b"real order"]
        assert spy.on(AGV2.topic(Subtopic.STATE)) == []
        assert spy.on(AGV1.topic(Subtopic.ORDER)) == []     # only the dispatcher writes orders
    finally:
        for c in (monitor, victim, rogue, master):
            c.close()


def test_the_last_will_is_published_retained_when_a_client_vanishes(broker: MqttBroker) -> None:
    topic = AGV1.topic(Subtopic.CONNECTION)
    agv = _client(broker, "agv-1", will=Will(topic, b"CONNECTIONBROKEN"))
    agv.connect(timeout_s=WAIT_S)
    agv.publish(topic, b"ONLINE", qos=1, retain=True)
    watcher = Inbox()
    master = _client(broker, "dispatcher")
    master.subscribe(topic, watcher, qos=1)
    master.connect(timeout_s=WAIT_S)
    try:
        watcher.wait(topic, b"ONLINE")
        agv.kill()
        watcher.wait(topic, b"CONNECTIONBROKEN")
        late = Inbox()                      # one that connects later learns it too
        other = _client(broker, "monitor") if broker.secured else _client(broker, "dispatcher")
        other.subscribe(topic, late, qos=1)
        other.connect(timeout_s=WAIT_S)
        late.wait(topic, b"CONNECTIONBROKEN")
        other.close()
    finally:
        master.close()


def test_a_client_reconnects_after_a_broker_restart_and_subscribes_again(
        broker: MqttBroker) -> None:
    connected = threading.Semaphore(0)
    inbox = Inbox()
    agv = _client(broker, "agv-1", on_connect=lambda c: connected.release())
    agv.subscribe(AGV1.topic(Subtopic.ORDER), inbox)
    agv.connect(timeout_s=WAIT_S)
    assert connected.acquire(timeout=WAIT_S)
    broker.restart()
    assert connected.acquire(timeout=WAIT_S * 2), "no reconnection after the restart"
    master = _client(broker, "dispatcher")
    master.connect(timeout_s=WAIT_S)
    try:
        master.publish(AGV1.topic(Subtopic.ORDER), b"after", qos=1)
        inbox.wait(AGV1.topic(Subtopic.ORDER), b"after")
        assert agv.connections == 2
    finally:
        agv.close()
        master.close()


def test_tls_with_the_sites_ca_works_and_without_it_fails(broker: MqttBroker) -> None:
    require_mosquitto("TLS")
    ok = MqttClient(parse_broker_url(broker.tls_url("agv-1", "pw1")), client_id="tls-ok")
    ok.connect(timeout_s=WAIT_S)
    ok.close()
    assert broker.files.tls is not None
    bad = MqttClient(parse_broker_url(f"mqtts://agv-1:pw1@127.0.0.1:{broker.files.tls.port}"),
                     client_id="tls-bad")
    with pytest.raises(TlsHandshakeError, match="TLS handshake with the MQTT broker"):
        bad.connect(timeout_s=WAIT_S)


@pytest.mark.parametrize(("url", "message"), [
    ("http://h:1", "the scheme must be mqtt:// or mqtts://"),
    ("mqtt://:1883", "no host"),
    ("mqtt://h:99999", "bad broker URL"),
    ("mqtt://h?foo=1", "unknown parameter 'foo'"),
    ("mqtt://h?ca=/etc/passwd", "ca= and cert= need mqtts://"),
    ("mqtts://h?ca=/nonexistent/ca.crt", "ca file /nonexistent/ca.crt does not exist"),
])
def test_bad_broker_urls_are_refused_with_one_line(url: str, message: str) -> None:
    with pytest.raises(TransportConfigError, match=message):
        parse_broker_url(url)


def test_a_password_never_shows_in_an_error() -> None:
    with pytest.raises(TransportConfigError) as info:
        parse_broker_url("ftp://u:secret@h:1")
    assert "secret" not in str(info.value)


def test_topics_are_checked_and_parsed() -> None:
    assert AGV1.topic(Subtopic.STATE) == "uagv/v2/acme/agv-1/state"
    assert VdaAddress("acme", "x", interface_name="plant2").topic(Subtopic.ORDER) == \
        "plant2/v2/acme/x/order"
    assert parse_mqtt_topic("uagv/v2/acme/agv-1/state") == (AGV1, Subtopic.STATE)
    for bad in ("uagv/v2/acme/agv-1", "uagv/v2/acme/agv-1/nope", "uagv/v2/+/agv-1/state"):
        with pytest.raises(KeyExprError):
            parse_mqtt_topic(bad)
    with pytest.raises(KeyExprError):
        VdaAddress("acme", "agv/1")


def test_the_acl_refuses_two_users_on_one_agvs_topics() -> None:
    with pytest.raises(ValueError, match="share the topics uagv/v2/acme/agv-1"):
        MqttRoster("dispatcher", {"a": AGV1, "b": AGV1})
    with pytest.raises(ValueError, match="both the master control and an AGV"):
        MqttRoster("agv-1", {"agv-1": AGV1})
