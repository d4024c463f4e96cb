"""deploy/mosquitto/agvfleet.conf runs as it is on loopback (its /etc paths and port swapped
for a test's own): TLS with the site's CA and the right password connects, a wrong password
is refused, and the ACL made by ``agvfleet acl --mqtt`` keeps an AGV off another's order."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import pytest

from agvfleet.broker import MOSQUITTO, MOSQUITTO_PASSWD
from agvfleet.launch import free_port
from fleet.protocol.topics import Subtopic
from fleet.transport.mqtt import MqttAuthError, MqttClient, VdaAddress, parse_broker_url
from tests.integration.procs import ROOT, ProcessPool
from tests.mqtt_broker import make_test_ca, require_mosquitto

CONF = ROOT / "deploy" / "mosquitto" / "agvfleet.conf"
REGISTRY = ROOT / "deploy" / "mosquitto" / "mqtt-agvs.example.yaml"


def _conf(tmp_path: Path, port: int) -> Path:
    tls = make_test_ca(tmp_path / "tls")
    text = CONF.read_text("utf-8")
    swaps = {"/etc/mosquitto/agvfleet.passwd": str(tmp_path / "passwd"),
             "/etc/mosquitto/agvfleet.acl": str(tmp_path / "acl"),
             "/etc/agvfleet/tls/ca.crt": str(tls.ca),
             "/etc/agvfleet/tls/mqtt-broker.crt": str(tls.cert),
             "/etc/agvfleet/tls/mqtt-broker.key": str(tls.key),
             "listener 8883 127.0.0.1": f"listener {port} 127.0.0.1"}
    for old, new in swaps.items():
        assert old in text, f"{CONF} no longer says {old!r}"
        text = text.replace(old, new)
    text += "user root\n" if subprocess.run(["id", "-u"], capture_output=True,
                                            text=True).stdout.strip() == "0" else ""
    out = tmp_path / "agvfleet.conf"
    out.write_text(text, "utf-8")
    (tmp_path / "passwd").write_text("", "utf-8")
    for user in ("dispatcher", "acme-agv-05", "agv-06"):
        subprocess.run([str(MOSQUITTO_PASSWD), "-b", str(tmp_path / "passwd"), user,
                        f"{user}-pw"], check=True, capture_output=True, timeout=30)
    acl = subprocess.run([sys.executable, "-m", "agvfleet.cli", "acl", "printing-factory",
                          "--mqtt", "--registry", str(REGISTRY)], capture_output=True,
                         text=True, check=True, cwd=ROOT, timeout=120)
    (tmp_path / "acl").write_text(acl.stdout, "utf-8")
    return out


def test_the_deployed_broker_configuration_holds(procs: ProcessPool, tmp_path: Path) -> None:
    require_mosquitto("the deployed broker configuration")
    port = free_port()
    conf = _conf(tmp_path, port)
    broker = procs.start("mosquitto", [str(MOSQUITTO), "-c", str(conf)],
                         ready=r"Opening ipv4 listen socket on port")
    ca = tmp_path / "tls" / "ca.crt"

    def url(user: str, password: str) -> str:
        return f"mqtts://{user}:{password}@127.0.0.1:{port}?ca={ca}"

    with pytest.raises(MqttAuthError, match=r"Bad user name or password|Not authorized"):
        MqttClient(parse_broker_url(url("dispatcher", "wrong")), client_id="x").connect(
            timeout_s=10.0)
    got: list[bytes] = []
    arrived = threading.Event()

    def on_order(topic: str, payload: bytes) -> None:
        got.append(payload)
        arrived.set()

    victim = MqttClient(parse_broker_url(url("agv-06", "agv-06-pw")), client_id="agv-06")
    victim.subscribe(VdaAddress("robotico", "agv-06").topic(Subtopic.ORDER), on_order)
    victim.connect(timeout_s=10.0)
    rogue = MqttClient(parse_broker_url(url("acme-agv-05", "acme-agv-05-pw")),
                       client_id="agv-05")
    rogue.connect(timeout_s=10.0)
    judged = threading.Event()
    master = MqttClient(parse_broker_url(url("dispatcher", "dispatcher-pw")),
                        client_id="dispatcher")
    master.subscribe(VdaAddress("acme", "agv-05").topic(Subtopic.STATE),
                     lambda topic, payload: judged.set())
    master.connect(timeout_s=10.0)
    try:
        rogue.publish(VdaAddress("robotico", "agv-06").topic(Subtopic.ORDER), b"forged", qos=1)
        # one client's messages are handled in order: once its own state is through, the
        # forged order was judged (and, were it let through, queued for agv-06 first). The
        # state goes again until the master sees one: connect does not wait for the broker
        # to confirm the master's subscription, so a first state may come before it
        for _ in range(20):
            rogue.publish(VdaAddress("acme", "agv-05").topic(Subtopic.STATE), b"{}", qos=1)
            if judged.wait(0.5):
                break
        assert judged.is_set()
        master.publish(VdaAddress("robotico", "agv-06").topic(Subtopic.ORDER), b"real", qos=1)
        assert arrived.wait(10.0)
        assert got == [b"real"]
    finally:
        for c in (victim, rogue, master):
            c.close()
    assert broker.running
