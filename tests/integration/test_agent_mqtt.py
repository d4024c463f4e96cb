"""``agvfleet agent --mqtt``: an agvfleet agent served by a master control that is not ours.

Real processes throughout: a broker, a zenoh router, the world (realtime, no dispatcher),
the agent, and the test's own master control (paho, plain JSON; :mod:`mqtt_master`), which
checks every message it hears against the official schema of the agent's version; and our
own dispatcher driving such an agent over MQTT beside an agent on zenoh.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path
from typing import Any

from agvfleet.launch import AGVFLEET
from fleet.transport.mqtt import MqttRoster, VdaAddress, mosquitto_acl
from tests.integration.fleet import READY_S, SITE, JobWatch, agvfleet, client, submit
from tests.integration.mqtt_master import Master, edge, node, order_message
from tests.integration.procs import ROOT, ManagedProcess, ProcessPool, free_port
from tests.mqtt_broker import MqttBroker, require_mosquitto

# Bounds on what the AGV does, s of wall time (the world runs at SPEEDUP site s per wall s).
DRIVE_S = 90.0
SPEEDUP = "4"
# agv01 starts at (23.25, 1.5) facing the aisle y = 4.25 between the two parking rows.
START = (23.25, 1.5)
BASE_END = (23.25, 4.25)
HORIZON = (31.0, 4.25)
FAR = (45.0, 4.25)
# Bound on a job of the mixed fleet, s.
JOB_S = 240.0


def _broker(tmp_path: Path, procs: ProcessPool, manufacturer: str, serial: str,
            interface: str = "uagv") -> MqttBroker:
    """A broker where the master and the AGV each log in with a password and the ACL
    lets the AGV write only its own reports (amqtt: anonymous, no ACL)."""
    roster = MqttRoster("master", {serial: VdaAddress(manufacturer, serial, interface)},
                        interfaces=(interface,))
    return MqttBroker.start(tmp_path, users={"master": "master-pw", serial: f"{serial}-pw"},
                            acl=mosquitto_acl(roster), pool=procs)


def _start(procs: ProcessPool, endpoint: str, broker: MqttBroker, serial: str,
           *extra: str) -> ManagedProcess:
    """Router, the agent with --mqtt, and the world without a dispatcher, each once ready."""
    procs.start_router(endpoint)
    agent = agvfleet(procs, f"agent-{serial}", "agent", "--serial", serial, "--site", SITE,
                     "--agvs", "1", "--mqtt", broker.url(serial, f"{serial}-pw"),
                     "--connect", endpoint, *extra, ready=r"ready: agent",
                     ready_timeout_s=READY_S)
    agvfleet(procs, "world", "world", SITE, "--agvs", "1", "--mode", "realtime", "--speedup",
             SPEEDUP, "--no-dispatcher", "--duration", "8h", "--connect", endpoint,
             ready=r"ready: world")
    return agent


def _near(state: dict[str, Any], xy: tuple[float, float], tol_m: float = 0.6) -> bool:
    pos = state.get("agvPosition")
    return pos is not None and math.hypot(pos["x"] - xy[0], pos["y"] - xy[1]) <= tol_m


def _errors(state: dict[str, Any], error_type: str) -> list[dict[str, Any]]:
    return [e for e in state["errors"] if e["errorType"] == error_type]


def test_a_foreign_master_drives_the_base_extends_it_and_cancels(
        procs: ProcessPool, endpoint: str, tmp_path: Path) -> None:
    broker = _broker(tmp_path, procs, "agvfleet", "agv01")
    master = Master(broker.url("master", "master-pw"), "uagv/v2/agvfleet/agv01",
                    version="2.1.0")
    try:
        agent = _start(procs, endpoint, broker, "agv01")
        online = master.wait("connection", lambda c: c["connectionState"] == "ONLINE",
                             timeout_s=10.0)
        assert online["manufacturer"] == "agvfleet"
        master.wait("factsheet", lambda f: True, timeout_s=10.0)
        first = master.wait("state", lambda s: _near(s, START), timeout_s=DRIVE_S)
        assert first["driving"] is False

        # a malformed order: an error in the state, and the agent goes on
        seen = master.count("state")
        master.send("order", b'{"headerId": 0, "nodes": [')
        bad = master.wait("state", lambda s: bool(_errors(s, "validationError")),
                          timeout_s=DRIVE_S, after=seen, what="with a validationError")
        assert "order" in _errors(bad, "validationError")[0]["errorDescription"]
        assert agent.running

        # base: start -> n1; horizon: n1 -> n2. It stops at n1 and stays there.
        nodes = [node("n0", 0, *START), node("n1", 2, *BASE_END),
                 node("n2", 4, *HORIZON, released=False)]
        edges = [edge("e1", 1, "n0", "n1"), edge("e2", 3, "n1", "n2", released=False)]
        master.send("order", order_message("o1", 0, nodes, edges))
        master.wait("state", lambda s: s["orderId"] == "o1" and s["driving"],
                    timeout_s=DRIVE_S, what="driving o1")
        at_end = master.wait(
            "state", lambda s: s["orderId"] == "o1" and s["lastNodeId"] == "n1"
            and not s["driving"], timeout_s=DRIVE_S, what="stopped at the base's end")
        assert not _errors(at_end, "validationError")       # a valid order cleared it
        assert [n["nodeId"] for n in at_end["nodeStates"]] == ["n2"]
        assert at_end["nodeStates"][0]["released"] is False
        assert _near(at_end, BASE_END)
        seen = master.count("state")
        later = [master.wait("state", lambda s: True, timeout_s=DRIVE_S, after=seen + k)
                 for k in range(8)]
        for state in later:       # it does not drive into the horizon
            assert state["lastNodeId"] == "n1" and not state["driving"], state
            assert _near(state, BASE_END), state["agvPosition"]

        # the update releases the horizon: it goes on to n2
        update = order_message("o1", 1, [node("n1", 2, *BASE_END), node("n2", 4, *HORIZON)],
                               [edge("e2", 3, "n1", "n2")])
        master.send("order", update)
        done = master.wait("state", lambda s: s["orderUpdateId"] == 1 and
                           s["lastNodeId"] == "n2" and not s["driving"], timeout_s=DRIVE_S,
                           what="at n2 after the update")
        assert done["nodeStates"] == [] and _near(done, HORIZON)

        # a new order far away, cancelled while it drives: it stops short of its end
        master.send("order", order_message("o2", 0, [node("m0", 0, *HORIZON),
                                                     node("m1", 2, *FAR)],
                                           [edge("f1", 1, "m0", "m1")]))
        master.wait("state", lambda s: s["orderId"] == "o2" and s["driving"],
                    timeout_s=DRIVE_S, what="driving o2")
        master.send("instantActions", {"actions": [
            {"actionType": "cancelOrder", "actionId": "cancel-1", "blockingType": "HARD"}]})
        cancelled = master.wait("state", lambda s: not s["driving"] and any(
            a["actionId"] == "cancel-1" and a["actionStatus"] == "FINISHED"
            for a in s["actionStates"]), timeout_s=DRIVE_S, what="with the cancel finished")
        assert cancelled["nodeStates"] == [] and cancelled["lastNodeId"] == "m0"
        assert not _near(cancelled, FAR, tol_m=3.0)
        assert master.count("visualization") > 0

        # an orderly stop: OFFLINE, retained
        seen = master.count("connection")
        agent.stop()
        offline = master.wait("connection", lambda c: True, timeout_s=10.0, after=seen)
        assert offline["connectionState"] == "OFFLINE"
        assert master.invalid == []
    finally:
        master.close()


def test_a_2_0_agent_on_its_own_interface_and_its_last_will(
        procs: ProcessPool, endpoint: str, tmp_path: Path) -> None:
    require_mosquitto("the last will of a killed client over a password login")
    prefix = "fab7/v2/acme/agv01"
    broker = _broker(tmp_path, procs, "acme", "agv01", interface="fab7")
    master = Master(broker.url("master", "master-pw"), prefix, version="2.0.0")
    try:
        agent = _start(procs, endpoint, broker, "agv01", "--manufacturer", "acme",
                       "--interface-name", "fab7", "--vda-version", "2.0")
        online = master.wait("connection", lambda c: c["connectionState"] == "ONLINE",
                             timeout_s=10.0)
        assert (online["version"], online["manufacturer"]) == ("2.0.0", "acme")
        sheets = master.count("factsheet")
        master.wait("state", lambda s: _near(s, START), timeout_s=DRIVE_S)
        # 2.0 names: allowedDeviationXy in nodes, actionName in instant actions
        master.send("order", order_message(
            "o1", 0, [node("n0", 0, *START, version="2.0.0"),
                      node("n1", 2, *BASE_END, version="2.0.0")], [edge("e1", 1, "n0", "n1")]))
        master.wait("state", lambda s: s["lastNodeId"] == "n1" and not s["driving"],
                    timeout_s=DRIVE_S, what="at n1")
        master.send("instantActions", {"actions": [
            {"actionName": "factsheetRequest", "actionId": "fs-1", "blockingType": "NONE"}]})
        master.wait("factsheet", lambda f: f["version"] == "2.0.0", timeout_s=DRIVE_S,
                    after=sheets, what="on request")

        # the broker restarts (nothing retained): ONLINE again, and the factsheet
        seen, sheets = master.count("connection"), master.count("factsheet")
        broker.restart()
        master.wait("connection", lambda c: c["connectionState"] == "ONLINE",
                    timeout_s=DRIVE_S, after=seen, what="ONLINE after the broker's restart")
        master.wait("factsheet", lambda f: True, timeout_s=DRIVE_S, after=sheets)

        # killed: the broker publishes its last will, retained
        seen = master.count("connection")
        agent.kill()
        broken = master.wait("connection", lambda c: True, timeout_s=30.0, after=seen)
        assert broken["connectionState"] == "CONNECTIONBROKEN"
        assert master.invalid == []
    finally:
        master.close()


def _agent_fails(*args: str) -> str:
    """Run ``agvfleet agent`` expecting a failure; its stderr (asserted one line)."""
    done = subprocess.run([*AGVFLEET, "agent", "--serial", "agv01", "--site", SITE,
                           "--agvs", "1", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=READY_S)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, (done.returncode, done.stderr)
    return lines[0]


def test_bad_broker_urls_logins_and_options_are_one_line(procs: ProcessPool,
                                                         tmp_path: Path) -> None:
    assert "scheme must be mqtt:// or mqtts://" in _agent_fails("--mqtt", "http://127.0.0.1:1")
    assert "no MQTT broker at" in _agent_fails("--mqtt", f"mqtt://127.0.0.1:{free_port()}")
    assert "--manufacturer needs --mqtt" in _agent_fails("--manufacturer", "acme")
    assert "invalid interfaceName" in _agent_fails("--mqtt", f"mqtt://127.0.0.1:{free_port()}",
                                                   "--interface-name", "uagv/+")
    require_mosquitto("a refused password")
    broker = _broker(tmp_path, procs, "agvfleet", "agv01")
    line = _agent_fails("--mqtt", broker.url("agv01", "wrong-pw"))
    assert "refused" in line and "wrong-pw" not in line



def test_our_dispatcher_drives_an_mqtt_agent_beside_a_zenoh_agent(
        procs: ProcessPool, endpoint: str, tmp_path: Path) -> None:
    # the mixed fleet: agv01 on zenoh, agv02 over MQTT as the dispatcher's vendor AGV
    broker = MqttBroker.start(
        tmp_path, users={"dispatcher": "dispatcher-pw", "agv02": "agv02-pw"},
        acl=mosquitto_acl(MqttRoster("dispatcher", {"agv02": VdaAddress("vendor", "agv02")})),
        pool=procs)
    procs.start_router(endpoint)
    agvfleet(procs, "dispatcher", "dispatcher", SITE, "--clock", "sim", "--store",
             str(tmp_path / "jobs.db"), "--agvs", "2", "--mqtt",
             broker.url("dispatcher", "dispatcher-pw"), "--vendor", "1",
             "--vendor-manufacturer", "vendor", "--connect", endpoint,
             ready=r"ready: dispatcher", ready_timeout_s=READY_S)
    agents = {
        "agv01": agvfleet(procs, "agent-agv01", "agent", "--serial", "agv01", "--site", SITE,
                          "--agvs", "2", "--connect", endpoint),
        "agv02": agvfleet(procs, "agent-agv02", "agent", "--serial", "agv02", "--site", SITE,
                          "--agvs", "2", "--mqtt", broker.url("agv02", "agv02-pw"),
                          "--manufacturer", "vendor", "--connect", endpoint)}
    for agent in agents.values():
        agent.wait_for_log(r"ready: agent", timeout_s=READY_S)
    agvfleet(procs, "world", "world", SITE, "--agvs", "2", "--mode", "realtime", "--speedup",
             SPEEDUP, "--no-releases", "--duration", "8h", "--connect", endpoint,
             ready=r"ready: world")
    with client(endpoint) as session, JobWatch(session) as jobs:
        ids = [submit(session, "CUT-out", "FOLD-in"), submit(session, "RS2", "P1-feed")]
        done = [jobs.wait(j, {"DONE"}, timeout_s=JOB_S, procs=procs) for j in ids]
    assert {d.assigned_agv for d in done} == {"agv01", "agv02"}
    agents["agv02"].wait_for_log(r"order \S+ accepted", timeout_s=1.0)
