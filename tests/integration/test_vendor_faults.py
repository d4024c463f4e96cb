"""Faults of vendor AGVs on a real broker, with real processes: a killed AGV (its last will),
an AGV that rejects every order, a broker restart, malformed payloads on every topic."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
import zenoh

from fleet.protocol.topics import Subtopic
from fleet.runtime.simwire import DispatcherReport, DispatcherReportRequest, report_key
from fleet.site import load_site
from fleet.transport import query_json
from fleet.transport.mqtt import MqttClient, VdaAddress, parse_broker_url
from tests.integration.fleet import SITE, JobWatch, client, submit
from tests.integration.procs import ProcessPool
from tests.integration.vendor import (
    MANUFACTURER,
    start_vendor,
    start_vendor_fleet,
    users_and_acl,
)
from tests.mqtt_broker import MqttBroker

JOB_S = 180.0
# each test starts a broker, a router, a dispatcher and AGVs, and waits for jobs: s
pytestmark = pytest.mark.timeout(600)
WAIT_S = 30.0
AGVS = [a.id for a in load_site(SITE).agvs]
A, B = AGVS[0], AGVS[1]


def _report(session: zenoh.Session) -> DispatcherReport:
    return query_json(session, report_key(SITE), DispatcherReport,
                      request=DispatcherReportRequest(offset=0).to_json(), timeout_s=10.0,
                      service="the dispatcher")


def _broker(procs: ProcessPool, tmp_path: Path, serials: list[str]) -> MqttBroker:
    users, acl = users_and_acl(serials)
    return MqttBroker.start(tmp_path, users=users, acl=acl, pool=procs)


def test_a_killed_vendor_agvs_last_will_requeues_its_job(procs: ProcessPool, endpoint: str,
                                                         tmp_path: Path) -> None:
    broker = _broker(procs, tmp_path, [A, B])
    fleet = start_vendor_fleet(procs, endpoint, tmp_path, broker, vendor={A: "2.1.0"},
                               absent=1)
    with client(endpoint) as session, JobWatch(session) as jobs:
        job = submit(session, "RS3", "CUT-in")
        status = jobs.wait(job, {"TO_PICKUP"}, timeout_s=JOB_S, procs=procs)
        assert status.assigned_agv == A
        fleet.vendors[A].kill()                      # SIGKILL: the broker sends its will
        fleet.dispatcher.wait_for_log(rf"agent {A} lost \(its connection is broken",
                                      timeout_s=WAIT_S)
        jobs.wait(job, {"QUEUED"}, timeout_s=WAIT_S, procs=procs)
        fleet.vendors[B] = start_vendor(procs, broker, B, "2.0.0")   # another one takes it
        done = jobs.wait(job, {"DONE"}, timeout_s=JOB_S, procs=procs)
        assert done.assigned_agv == B
        assert _report(session).counters["agents_lost"] == 1


def test_an_agv_rejecting_every_order_gives_the_job_back_without_a_loop(
        procs: ProcessPool, endpoint: str, tmp_path: Path) -> None:
    broker = _broker(procs, tmp_path, [A, B])
    start_vendor_fleet(procs, endpoint, tmp_path, broker, vendor={A: "2.0.0", B: "2.1.0"},
                       vendor_args={A: ("--reject-all",)})
    with client(endpoint) as session, JobWatch(session) as jobs:
        ids = [submit(session, "RS3", "CUT-in"), submit(session, "RS1", "P1-feed")]
        done = [jobs.wait(j, {"DONE"}, timeout_s=JOB_S * 2, procs=procs) for j in ids]
        assert {d.assigned_agv for d in done} == {B}
        rejected = _report(session).counters["orders_rejected"]
    # the refusing AGV is held after each refusal: a couple of rejections, not one a round
    assert 1 <= rejected <= 4


def test_after_a_broker_restart_everyone_reconnects_and_retained_connections_are_true(
        procs: ProcessPool, endpoint: str, tmp_path: Path) -> None:
    broker = _broker(procs, tmp_path, [A, B])
    fleet = start_vendor_fleet(procs, endpoint, tmp_path, broker, vendor={A: "2.1.0",
                                                                         B: "2.0.0"})
    with client(endpoint) as session, JobWatch(session) as jobs:
        job = submit(session, "RS3", "CUT-in")
        jobs.wait(job, {"TO_PICKUP", "PICKING", "TO_DROPOFF"}, timeout_s=JOB_S, procs=procs)
        broker.restart()
        fleet.dispatcher.wait_for_log(r"reconnected to mqtt://", timeout_s=WAIT_S)
        seen: dict[str, str] = {}
        got = threading.Condition()

        def on_connection(topic: str, payload: bytes) -> None:
            with got:
                seen[topic] = json.loads(payload)["connectionState"]
                got.notify_all()

        watcher = MqttClient(parse_broker_url(broker.url("dispatcher", "dispatcher-pw")),
                             client_id="test-watcher")
        watcher.subscribe("uagv/v2/+/+/connection", on_connection, qos=1)
        watcher.connect(timeout_s=WAIT_S)
        try:
            topics = {VdaAddress(MANUFACTURER, s).topic(Subtopic.CONNECTION) for s in (A, B)}
            with got:
                assert got.wait_for(lambda: topics <= seen.keys() and all(
                    seen[t] == "ONLINE" for t in topics), WAIT_S), seen
        finally:
            watcher.close()
        done = jobs.wait(job, {"DONE"}, timeout_s=JOB_S, procs=procs)
        assert done.assigned_agv in (A, B)
        assert _report(session).counters["agents_lost"] == 0


def test_malformed_payloads_on_every_topic_change_nothing(procs: ProcessPool, endpoint: str,
                                                          tmp_path: Path) -> None:
    broker = _broker(procs, tmp_path, [A, B])
    fleet = start_vendor_fleet(procs, endpoint, tmp_path, broker, vendor={A: "2.1.0"})
    junk = [b"", b"{", b"[1,2]", b"null", b"\xff\xfe\x00", b'{"headerId": "x"}',
            json.dumps({"connectionState": "ONLINE", "version": "9.9.9"}).encode(),
            b"{" * 5000]
    # A's own credentials on A's topics (the ACL lets nobody else write them) from a second
    # session, and the dispatcher's on A's order and instantActions
    rogue = MqttClient(parse_broker_url(broker.url(A, f"{A}-pw")), client_id="rogue")
    rogue.connect(timeout_s=WAIT_S)
    master = MqttClient(parse_broker_url(broker.url("dispatcher", "dispatcher-pw")),
                        client_id="rogue-master")
    master.connect(timeout_s=WAIT_S)
    with client(endpoint) as session, JobWatch(session) as jobs:
        before = _report(session)
        for payload in junk:
            for sub in (Subtopic.STATE, Subtopic.CONNECTION, Subtopic.FACTSHEET,
                        Subtopic.VISUALIZATION):
                rogue.publish(VdaAddress(MANUFACTURER, A).topic(sub), payload, qos=1)
            for sub in (Subtopic.ORDER, Subtopic.INSTANT_ACTIONS):
                master.publish(VdaAddress(MANUFACTURER, A).topic(sub), payload, qos=1)
        # every junk state is dropped (counted) before the rogue sessions go
        deadline = time.monotonic() + WAIT_S
        while _report(session).states_dropped < before.states_dropped + len(junk):
            assert time.monotonic() < deadline, "the junk states were not all counted"
            time.sleep(0.2)
        rogue.close()
        master.close()
        # the AGV and the dispatcher go on as if nothing came
        job = submit(session, "RS3", "CUT-in")
        done = jobs.wait(job, {"DONE"}, timeout_s=JOB_S, procs=procs)
        after = _report(session)
    assert done.assigned_agv == A
    assert after.total == before.total + 1
    assert after.counters["agents_lost"] == 0 and after.counters["orders_rejected"] == 0
    assert after.states_dropped >= before.states_dropped + len(junk)
    assert fleet.dispatcher.running and fleet.vendors[A].running
