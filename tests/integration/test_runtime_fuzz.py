"""Bad payloads on every topic and query of a running fleet (router, dispatcher, world, one
agent; traffic coordination on): malformed, truncated, oversized, out of order and
misaddressed, drawn by Hypothesis. Each one is answered (queries: an error reply, never
silence) or dropped with a log line (topics); no process dies; the job store does not
change. A lease query naming another AGV than its key is refused."""

from __future__ import annotations

import contextlib
import json
import re
import sqlite3
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fleet.protocol import (
    RESERVED_JOB_WORDS,
    ApiError,
    ApiErrorCode,
    HeaderCounter,
    JobCancel,
    JobCancelReply,
    JobStatusReply,
    Subtopic,
    agv_topic,
    build_state,
    job_key,
    jobs_cancel_key,
    jobs_list_key,
    jobs_submit_key,
)
from fleet.protocol.jobs_api import JobListReply, JobSubmitReply
from fleet.protocol.traffic import (
    LeaseQuery,
    LeaseReply,
    TrafficIntent,
    WaitReport,
    traffic_intent_key,
    traffic_lease_key,
    traffic_waits_key,
)
from fleet.runtime.simwire import (
    SimClock,
    SimCommand,
    SimDispatched,
    SimObservation,
    SimStepped,
    clock_key,
    command_key,
    dispatched_key,
    obs_key,
    report_key,
    stepped_key,
)
from fleet.transport import (
    MAX_PAYLOAD_BYTES,
    RemoteError,
    WaitTimeoutError,
    query_json,
    wait_until,
)
from tests import strategies as proto
from tests.integration.fleet import SITE, JobWatch, client, start_fleet, submit
from tests.integration.procs import ManagedProcess, ProcessPool

EXAMPLES = 600
ME, PEER = "agv01", "agv02"
DROPPED = re.compile(r"dropped|refused")
JSON = zenoh.Encoding.APPLICATION_JSON


@dataclass(frozen=True)
class Target:
    """A topic and who must log each bad payload on it (or a query and its reply model)."""

    key: str
    receiver: str               # "dispatcher", "agent", "world", or "" for a query
    template: bytes             # a valid payload, corrupted by the draws
    reply: type | None = None


def _topics() -> list[Target]:
    def vda(sub: Subtopic, serial: str = ME) -> str:
        return agv_topic("agvfleet", serial, sub)

    old = b"2020-01-01T00:00:00.000Z"
    clock = SimClock(tick=0, t=0.0, next_t=0.1, dt=0.1, mode="realtime")
    obs = SimObservation(tick=1, t=0.1, serial=ME, pose=(1.0, 2.0, 0.0), velocity=(0.0, 0.0),
                         battery_wh=100.0, mode="realtime")
    # a peer's intent reaches the agent; its own wait report reaches the dispatcher
    intent = TrafficIntent(serial=PEER, tick=1, t=0.1, x=1.0, y=2.0, radius=0.5,
                           path=(1.0, 2.0, 1.5, 2.0), zones_wanted=("z",))
    waits = WaitReport(serial=ME, tick=1, t=0.1, waits_for=(PEER,), waiting_since=0.1)
    return [
        Target(vda(Subtopic.ORDER), "agent", b'{"headerId": 1, "orderId": "o"}'),
        Target(vda(Subtopic.INSTANT_ACTIONS), "agent", b'{"headerId": 1, "actions": []}'),
        Target(vda(Subtopic.VISUALIZATION, PEER), "agent", b'{"headerId": 1}'),
        Target(vda(Subtopic.STATE), "dispatcher", b'{"headerId": 1, "timestamp": "' + old
               + b'"}'),
        Target(vda(Subtopic.CONNECTION), "dispatcher", b'{"headerId": 1, "timestamp": "' + old
               + b'", "connectionState": "ONLINE"}'),
        Target(vda(Subtopic.FACTSHEET), "dispatcher", b'{"headerId": 1}'),
        Target(clock_key(SITE), "dispatcher", clock.to_json()),
        Target(stepped_key(SITE, ME), "dispatcher", SimStepped(tick=0, serial=ME).to_json()),
        Target(obs_key(SITE, ME), "agent", obs.to_json()),
        Target(dispatched_key(SITE), "agent", SimDispatched(tick=1, t=0.1).to_json()),
        Target(command_key(SITE, ME), "world",
               SimCommand(tick=1, serial=ME, v=0.0, w=0.0).to_json()),
        Target(traffic_intent_key(SITE, PEER), "agent", intent.to_json()),
        Target(traffic_waits_key(SITE, ME), "dispatcher", waits.to_json()),
    ]


def _queries() -> list[Target]:
    return [
        Target(jobs_submit_key(SITE), "", b'{"pickup": "CUT-in", "dropoff": "FG1"}',
               JobSubmitReply),
        Target(jobs_cancel_key(SITE), "", JobCancel(job_id="job-000001").to_json(),
               JobCancelReply),
        Target(jobs_list_key(SITE), "", b'{"limit": 5}', JobListReply),
        Target(job_key(SITE, "nope"), "", b"", JobStatusReply),
        Target(report_key(SITE), "", b'{"offset": 0}', None),
        Target(traffic_lease_key(SITE, ME), "", _lease_query(ME).to_json(), LeaseReply),
    ]


def _lease_query(serial: str) -> LeaseQuery:
    """A valid lease query: give nothing back, ask for no zone (changes nothing)."""
    return LeaseQuery(serial=serial, tick=1, t=0.1, waiting_since=None)


# Lease keys that name no one AGV of the site: refused before the payload is read.
_BAD_LEASE_KEYS = (f"fleet/{SITE}/traffic/*/lease", f"fleet/{SITE}/traffic/**",
                   f"fleet/*/traffic/{ME}/lease", f"fleet/{SITE}/traffic/{ME}/**")


# A value no field of any message accepts: not a string, number, list or identifier.
POISON = {"\u0000": [None]}


@st.composite
def corrupt(draw: st.DrawFn, template: bytes) -> bytes:
    """A payload that is not a valid message of the template's type."""
    kind = draw(st.integers(0, 39))
    if kind == 0:  # oversized
        return b'{"x": "' + b"a" * (MAX_PAYLOAD_BYTES + 16) + b'"}'
    if kind < 10:  # bytes that are not JSON (mostly not UTF-8 either)
        return b"#" + draw(st.binary(max_size=64))
    if kind < 20 and len(template) > 2:  # truncated
        return template[:draw(st.integers(1, len(template) - 1))]
    if kind < 25:  # not an object
        return json.dumps(draw(st.lists(st.integers(), max_size=3) | st.integers()
                               | st.text(max_size=5))).encode()
    body = json.loads(template) if template.strip() else {}
    if kind < 32 and body:  # a field of a wrong type
        body[draw(st.sampled_from(sorted(body)))] = POISON
    else:  # a field the message does not have
        body[draw(st.sampled_from(["bogus", "extra", "zzz"]))] = 1
    return json.dumps(body).encode()


def _out_of_order(target: Target) -> bytes | None:
    """A valid message that is stale (the receiver must drop it as out of order), or, on a
    traffic topic, one whose key names another AGV than it does (dropped as misaddressed)."""
    if target.key.endswith("/intent"):
        return TrafficIntent(serial=ME, tick=1, t=0.1, x=1.0, y=2.0, radius=0.5).to_json()
    if target.key.endswith("/waits"):
        return WaitReport(serial=PEER, tick=1, t=0.1).to_json()
    if target.key.endswith("/clock"):
        return SimClock(tick=0, t=0.0, next_t=0.1, dt=0.1, mode="realtime").to_json()
    if target.key.endswith("/stepped"):
        return SimStepped(tick=0, serial=ME).to_json()
    if target.key.endswith("/command"):
        return SimCommand(tick=1, serial=ME, v=0.0, w=0.0).to_json()
    if target.key.endswith("/obs"):
        return SimObservation(tick=1, t=0.1, serial=ME, pose=(1.0, 2.0, 0.0),
                              velocity=(0.0, 0.0), battery_wh=100.0,
                              mode="realtime").to_json()
    if target.key.endswith("/state"):
        header = HeaderCounter().header("agvfleet", ME, Subtopic.STATE,
                                        datetime(2020, 1, 1, tzinfo=UTC))
        return build_state(header).to_json()
    return None


def _store_rows(path: Path) -> list[tuple[object, ...]]:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")]
        rows: list[tuple[object, ...]] = []
        for table in sorted(tables):
            rows += [(table, *r) for r in db.execute(f"SELECT * FROM {table} ORDER BY 1")]
        return rows


def _count(process: ManagedProcess, start: int) -> int:
    return len(DROPPED.findall(process.log_text()[start:]))


def test_bad_payloads_are_answered_or_dropped_and_change_nothing(
    procs: ProcessPool, endpoint: str, tmp_path: Path
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=(ME, PEER), speedup=2.0)
    receivers = {"dispatcher": fleet.dispatcher, "agent": fleet.agents[ME]}
    assert fleet.world is not None
    receivers["world"] = fleet.world
    topics, queries = _topics(), _queries()
    sent = dict.fromkeys(receivers, 0)
    answered: list[str] = []
    with client(endpoint) as session, JobWatch(session) as jobs:
        # a job in the store, over and done with: nothing may touch it from now on
        job = submit(session, "CUT-in", "FG1")
        # on its way to the pickup: the agent runs its order, so cancelling sends cancelOrder
        taken = jobs.wait(job, {"TO_PICKUP"}, timeout_s=30.0, procs=procs)
        assert taken.assigned_agv is not None
        carrier = fleet.agents[taken.assigned_agv]
        mark = len(carrier.log_text())
        query_json(session, jobs_cancel_key(SITE), JobCancelReply,
                   request=JobCancel(job_id=job).to_json(), timeout_s=10.0,
                   service="the dispatcher")
        jobs.wait(job, {"CANCELLED"}, timeout_s=10.0, procs=procs)
        # the cancellation's instant action has reached the agent
        carrier.wait_for_log(r"instant action cancelOrder", timeout_s=30.0, start=mark)
        before = _store_rows(fleet.store)
        marks = {name: len(p.log_text()) for name, p in receivers.items()}

        @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
        @given(data=st.data())
        def send(data: st.DataObject) -> None:
            index = data.draw(st.integers(0, len(topics) + len(queries) - 1))
            if index < len(topics):
                target = topics[index]
                stale = _out_of_order(target) if data.draw(st.integers(0, 9)) == 0 else None
                payload = stale or data.draw(corrupt(target.template))
                session.put(target.key, payload, encoding=JSON,
                            congestion_control=zenoh.CongestionControl.BLOCK)
                sent[target.receiver] += 1
                return
            target = queries[index - len(topics)]
            payload = data.draw(corrupt(target.template))
            key = target.key
            if target.reply is JobStatusReply and data.draw(st.booleans()):
                key = job_key(SITE, data.draw(proto.ids.filter(
                    lambda s: s not in RESERVED_JOB_WORDS and not s.startswith("job-"))))
            if target.reply is LeaseReply and data.draw(st.integers(0, 3)) == 0:
                # a key of no one AGV: refused whatever the payload (a valid one included)
                key = data.draw(st.sampled_from(_BAD_LEASE_KEYS))
                if data.draw(st.booleans()):
                    payload = target.template
            try:
                if target.reply is None:
                    query_json(session, key, JobStatusReply, request=payload, timeout_s=10.0,
                               service="the dispatcher")
                    raise AssertionError(f"{key} took a bad request: {payload[:60]!r}")
                reply: Any = query_json(session, key, target.reply, request=payload,
                                        timeout_s=10.0, service="the dispatcher")
            except RemoteError as exc:
                answered.append(exc.message)
                return
            error: ApiError | None = reply.error
            assert error is not None, (key, payload[:80])
            answered.append(error.code.value)

        send()
        # every receiver has logged each bad payload it was sent (they travel asynchronously);
        # the assertion below says who missed which when the wait runs out
        with contextlib.suppress(WaitTimeoutError):
            wait_until(lambda: all(_count(receivers[n], marks[n]) >= sent[n] for n in receivers),
                       timeout_s=30.0, what="every bad payload logged")
        logged = {n: _count(receivers[n], marks[n]) for n in receivers}
        after = _store_rows(fleet.store)
        # a lease query whose payload names another AGV than its key: an error reply; the
        # same query on its own AGV's key is served
        lease = traffic_lease_key(SITE, ME)
        forged = query_json(session, lease, LeaseReply, request=_lease_query(PEER).to_json(),
                            timeout_s=10.0, service="the dispatcher")
        own = query_json(session, lease, LeaseReply, request=_lease_query(ME).to_json(),
                         timeout_s=10.0, service="the dispatcher")
    print(f"bad payloads: {sent} sent, {logged} logged, {len(answered)} queries answered")
    assert sum(sent.values()) + len(answered) == EXAMPLES >= 500
    assert all(logged[n] >= sent[n] for n in receivers), (sent, logged)
    assert all(p.running for p in procs.processes), procs.report()
    assert after == before
    assert "Traceback" not in "".join(p.log_text() for p in procs.processes)
    assert forged.error is not None and forged.error.code is ApiErrorCode.INVALID_MESSAGE
    assert f"the query names {PEER}, its key {ME}" in forged.error.message
    assert not forged.granted and forged.serial == ME
    assert own.error is None and own.granted and own.serial == ME
