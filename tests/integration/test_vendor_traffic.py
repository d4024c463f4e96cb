"""Vendor AGVs under the fleet's traffic rules, with real processes on a real broker: two
vendor AGVs that both need one one-at-a-time zone are never in it together (judged from
every position they publish), and both get through; ``agvfleet agv pause`` of a vendor
AGV is startPause / stopPause if its factsheet lists them, a one-line refusal if not."""

from __future__ import annotations

import json
import threading
import time
from datetime import datetime
from pathlib import Path

import pytest

from agvfleet.cli import main
from fleet.site import load_site
from fleet.traffic_rules import ZoneGeometry
from fleet.transport.mqtt import MqttClient, parse_broker_url
from tests.integration.fleet import SITE, JobWatch, client, submit
from tests.integration.procs import ProcessPool
from tests.integration.vendor import start_vendor_fleet, users_and_acl
from tests.mqtt_broker import MqttBroker

JOB_S = 240.0
pytestmark = pytest.mark.timeout(600)
AGVS = [a.id for a in load_site(SITE).agvs]
A, B = AGVS[0], AGVS[1]
CROSSING = next(ZoneGeometry.of(z) for z in load_site(SITE).spec.zones
                if z.name == "crossing-east")       # one AGV at a time
# the tests' vendor AGV: 0.9 m x 0.6 m, its footprint's radius, m
RADIUS = 0.5 * (0.9 ** 2 + 0.6 ** 2) ** 0.5


class _Positions:
    """Every position the vendor AGVs publish (state and visualization), with the AGV's
    own timestamp: the order in which things happened, whatever the delivery order."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.samples: list[tuple[datetime, str, float, float]] = []

    def __call__(self, topic: str, payload: bytes) -> None:
        try:
            data = json.loads(payload)
            pos = data["agvPosition"]
            stamp = datetime.fromisoformat(data["timestamp"].replace("Z", "+00:00"))
            sample = (stamp, str(data["serialNumber"]), float(pos["x"]), float(pos["y"]))
        except (ValueError, KeyError, TypeError):
            return
        with self.lock:
            self.samples.append(sample)

    def together(self) -> list[tuple[datetime, dict[str, tuple[float, float]]]]:
        """The moments at which the latest positions of two AGVs were both in the zone."""
        with self.lock:
            samples = sorted(self.samples)
        latest: dict[str, tuple[float, float]] = {}
        out = []
        for stamp, serial, x, y in samples:
            latest[serial] = (x, y)
            inside = {s: p for s, p in latest.items() if CROSSING.contains(*p, RADIUS)}
            if len(inside) > 1:
                out.append((stamp, inside))
        return out

    def entered(self, serial: str) -> bool:
        with self.lock:
            return any(s == serial and CROSSING.contains(x, y, RADIUS)
                       for _, s, x, y in self.samples)


def test_two_vendor_agvs_needing_one_crossing_take_turns(procs: ProcessPool, endpoint: str,
                                                         tmp_path: Path) -> None:
    users, acl = users_and_acl([A, B])
    broker = MqttBroker.start(tmp_path, users=users, acl=acl, pool=procs)
    positions = _Positions()
    watcher = MqttClient(parse_broker_url(broker.url("dispatcher", "dispatcher-pw")),
                         client_id="test-positions")
    for sub in ("state", "visualization"):
        watcher.subscribe(f"uagv/v2/+/+/{sub}", positions)
    watcher.connect(timeout_s=30.0)
    try:
        # south of the crossing on the east aisle, one behind the other, the one ahead
        # slower: the distance the two keep on the way would let both into the crossing
        fleet = start_vendor_fleet(
            procs, endpoint, tmp_path, broker, vendor={A: "2.1.0", B: "2.0.0"},
            vendor_args={A: ("--speed", "1.0", "--vis-every", "0.1"),
                         B: ("--vis-every", "0.1")},
            vendor_poses={A: (72.0, 17.0, 1.5708), B: (72.0, 12.0, 1.5708)})
        with client(endpoint) as session, JobWatch(session) as jobs:
            ids = [submit(session, "INK", "P4-feed"), submit(session, "PLATES", "P3-feed")]
            done = [jobs.wait(j, {"DONE"}, timeout_s=JOB_S, procs=procs) for j in ids]
    finally:
        watcher.close()
    assert {d.assigned_agv for d in done} == {A, B}
    assert positions.entered(A) and positions.entered(B)         # both went through it
    assert positions.together() == []
    log = fleet.dispatcher.log_text()
    assert "waits for the lease of crossing-east" in log        # they did contend for it
    assert log.count("gave back the lease of crossing-east") >= 2


def _agv(capsys: pytest.CaptureFixture[str], endpoint: str, *args: str) -> tuple[int, str]:
    status = main(["agv", *args, "--site", SITE, "--connect", endpoint])
    captured = capsys.readouterr()
    return status, (captured.out + captured.err).strip()


def test_pausing_a_vendor_agv_follows_its_factsheet(procs: ProcessPool, endpoint: str,
                                                   tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    users, acl = users_and_acl([A, B])
    broker = MqttBroker.start(tmp_path, users=users, acl=acl, pool=procs)
    paused: dict[str, bool] = {}
    got = threading.Condition()

    def on_state(topic: str, payload: bytes) -> None:
        data = json.loads(payload)
        with got:
            paused[str(data["serialNumber"])] = bool(data["paused"])
            got.notify_all()

    watcher = MqttClient(parse_broker_url(broker.url("dispatcher", "dispatcher-pw")),
                         client_id="test-states")
    watcher.subscribe("uagv/v2/+/+/state", on_state)
    watcher.connect(timeout_s=30.0)
    try:
        start_vendor_fleet(procs, endpoint, tmp_path, broker, vendor={A: "2.1.0", B: "2.0.0"},
                           vendor_args={B: ("--actions", "pick,drop,cancelOrder")})

        def online() -> bool:
            status, out = _agv(capsys, endpoint, "list", "--json")
            agvs = json.loads(out.splitlines()[-1])["agvs"] if status == 0 else []
            return [a["connection"] for a in agvs] == ["online", "online"]

        deadline = time.monotonic() + 60.0
        while not online():
            assert time.monotonic() < deadline, f"not both online\n{procs.report()}"
            time.sleep(0.2)
        status, out = _agv(capsys, endpoint, "pause", A, "--by", "tester")
        assert status == 0 and "[paused]" in out, out
        with got:
            assert got.wait_for(lambda: paused.get(A) is True, 30.0), paused
        status, out = _agv(capsys, endpoint, "resume", A, "--by", "tester")
        assert status == 0, out
        with got:
            assert got.wait_for(lambda: paused.get(A) is False, 30.0), paused

        status, out = _agv(capsys, endpoint, "pause", B, "--by", "tester")
        assert status == 1 and len(out.splitlines()) == 1, out
        assert f"{B} cannot be paused: the factsheet of {B} lists no startPause action" in out
        status, out = _agv(capsys, endpoint, "show", B, "--json")
        shown = json.loads(out)["agv"]
        assert shown["paused"] is False and shown["commands"] == []     # nothing changed
        assert paused.get(B) is False
    finally:
        watcher.close()
