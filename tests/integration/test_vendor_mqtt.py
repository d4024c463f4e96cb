"""The dispatcher drives vendor AGVs over a real MQTT broker: real processes throughout. Two
outside subscribers on ``#`` watch the broker badly the whole time (one takes 20 ms a message,
one never returns from its first): the broker queues and drops for them, the fleet goes on."""

from __future__ import annotations

from pathlib import Path

import pytest

from fleet.site import load_site
from tests.integration.fleet import SITE, JobWatch, client, submit
from tests.integration.procs import ProcessPool
from tests.integration.vendor import start_vendor_fleet, users_and_acl
from tests.mqtt_broker import MqttBroker

JOB_S = 180.0


@pytest.fixture
def site_agvs() -> list[str]:
    return [a.id for a in load_site(SITE).agvs]


def test_vendor_agvs_of_both_versions_carry_jobs_beside_a_slow_and_a_hung_monitor(
        procs: ProcessPool, endpoint: str, tmp_path: Path, site_agvs: list[str]) -> None:
    vendor = {site_agvs[0]: "2.0.0", site_agvs[1]: "2.1.0"}
    users, acl = users_and_acl(list(vendor))
    # a monitoring tool's read-only login
    users["monitor"] = "monitor-pw"
    acl += "\nuser monitor\ntopic read #\n"
    broker = MqttBroker.start(tmp_path, users=users, acl=acl, pool=procs)
    monitors = [procs.start_python(f"monitor-{mode}", "agvfleet.bench.outsider", "--mqtt",
                                   broker.url("monitor", "monitor-pw"), "--mode", mode,
                                   ready=r"ready: outsider") for mode in ("slow", "hung")]
    start_vendor_fleet(procs, endpoint, tmp_path, broker, vendor=vendor)
    with client(endpoint) as session, JobWatch(session) as jobs:
        ids = [submit(session, "RS3", "CUT-in"), submit(session, "RS1", "P1-feed")]
        done = [jobs.wait(j, {"DONE"}, timeout_s=JOB_S, procs=procs) for j in ids]
    assert {d.assigned_agv for d in done} <= set(vendor)
    for monitor in monitors:     # both watched from the start (the hung one since its first)
        assert "first message on uagv/" in monitor.log_text(), monitor.describe()
