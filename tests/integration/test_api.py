"""The HTTP API against a real ``agvfleet api`` process and a real dispatcher (router and
dispatcher as processes, no agents): every route, every role, every refusal, the event
stream and the OpenAPI document. Each refusal is a problem+json body with its stable code
and changes nothing."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from fleet.dispatch.store import JobStore
from fleet.jobs import JobSpec, JobState
from fleet.protocol import JobCancel, JobCancelReply, jobs_cancel_key
from fleet.transport import query_json
from tests.integration.api_server import TOKENS, ApiServer, start_api
from tests.integration.fleet import SITE, agvfleet, client
from tests.integration.procs import ManagedProcess, ProcessPool

ROOT = Path(__file__).resolve().parents[2]
JOB = {"pickup": "CUT-out", "dropoff": "FOLD-in", "load": {"mass_kg": 400}}


@pytest.fixture
def api(procs: ProcessPool, endpoint: str, tmp_path: Path) -> Iterator[ApiServer]:
    procs.start_router(endpoint)
    agvfleet(procs, "dispatcher", "dispatcher", SITE, "--clock", "wall", "--agvs", "2",
             "--store", str(tmp_path / "jobs.db"), "--connect", endpoint,
             ready=r"ready: dispatcher")
    yield start_api(procs, endpoint, tmp_path)


def _problem(response: httpx.Response, status: int, code: str,
             field: str | None = None) -> dict[str, Any]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json", response.headers
    body: dict[str, Any] = response.json()
    assert body["code"] == code and body["status"] == status, body
    assert body["type"] == f"urn:agvfleet:problem:{code}" and body["detail"], body
    if field is not None:
        assert body["field"] == field, body
    return body


def _total(http: httpx.Client) -> int:
    total: int = http.get("/api/v1/jobs").json()["total"]
    return total


@pytest.mark.timeout(600)
def test_jobs_submit_status_list_cancel_and_every_refusal(api: ApiServer) -> None:
    with api.client("operator") as op, api.client("viewer") as viewer:
        first = op.post("/api/v1/jobs", json={**JOB, "priority": 7},
                        headers={"Idempotency-Key": "mes-0001"})
        assert first.status_code == 201, first.text
        job_id = first.json()["id"]
        assert first.headers["location"] == f"/api/v1/jobs/{job_id}"
        again = op.post("/api/v1/jobs", json={**JOB, "priority": 7},
                        headers={"Idempotency-Key": "mes-0001"})
        assert again.status_code == 200 and again.json() == {**first.json(), "duplicate": True}
        by_body = op.post("/api/v1/jobs", json={**JOB, "priority": 7, "client_id": "mes-0001"})
        assert by_body.status_code == 200 and by_body.json()["id"] == job_id

        job = viewer.get(f"/api/v1/jobs/{job_id}").json()
        assert job["state"] == "QUEUED" and job["priority"] == 7 and job["client_id"] == "mes-0001"
        assert job["created_at"].endswith("Z") and job["timestamps"]["QUEUED"] == job["created_at"]
        assert job["late"] is False and job["deadline"] is None

        due = op.post("/api/v1/jobs", json={**JOB, "pickup": "FG1", "dropoff": "DOCK1",
                                            "deadline": "2099-01-01T08:00:00Z"})
        assert due.status_code == 201
        due_job = viewer.get(due.headers["location"]).json()
        assert due_job["deadline"] == "2099-01-01T08:00:00.000Z"

        listed = viewer.get("/api/v1/jobs", params={"state": "QUEUED"}).json()
        assert [j["id"] for j in listed["jobs"]] == [job_id, due.json()["id"]]
        at_fg1 = viewer.get("/api/v1/jobs", params={"station": "FG1"}).json()
        assert [j["id"] for j in at_fg1["jobs"]] == [due.json()["id"]] and at_fg1["total"] == 1
        later = viewer.get("/api/v1/jobs", params={"since": "2099-01-01T00:00:00Z"}).json()
        assert later == {"jobs": [], "total": 0}
        limited = viewer.get("/api/v1/jobs", params={"limit": 1}).json()
        assert len(limited["jobs"]) == 1 and limited["total"] == 2

        before = _total(viewer)
        refusals: list[tuple[dict[str, Any], dict[str, str], int, str, str | None]] = [
            ({**JOB, "pickup": "NOWHERE"}, {}, 422, "unknown_station", "pickup"),
            ({**JOB, "dropoff": "NOWHERE"}, {}, 422, "unknown_station", "dropoff"),
            ({**JOB, "dropoff": "CUT-out"}, {}, 422, "invalid_job", None),
            ({**JOB, "priority": 11}, {}, 422, "invalid_message", "priority"),
            ({**JOB, "priority": "high"}, {}, 422, "invalid_message", "priority"),
            ({**JOB, "load": {"mass_kg": -1}}, {}, 422, "invalid_message", "load.mass_kg"),
            ({**JOB, "load": {"mass_kg": 50000}}, {}, 422, "no_capable_agv", None),
            ({**JOB, "deadline": "2099-01-01T08:00:00"}, {}, 422, "invalid_message",
             "deadline"),
            ({**JOB, "colour": "red"}, {}, 422, "invalid_message", "colour"),
            ({"pickup": "FG1"}, {}, 422, "invalid_message", "dropoff"),
            ({**JOB, "pickup": "FG1", "dropoff": "DOCK1"}, {"Idempotency-Key": "mes-0001"},
             409, "client_id_conflict", None),
            ({**JOB, "client_id": "a"}, {"Idempotency-Key": "b"}, 422, "invalid_message",
             "client_id"),
        ]
        for body, headers, status, code, field in refusals:
            _problem(op.post("/api/v1/jobs", json=body, headers=headers), status, code, field)
        _problem(op.post("/api/v1/jobs", content=b"{not json",
                         headers={"Content-Type": "application/json"}), 422, "invalid_message")
        _problem(op.post("/api/v1/jobs", content=json.dumps(
            {**JOB, "pad": "x" * 70_000}).encode(), headers={"Content-Type": "application/json"}),
            413, "payload_too_large")
        _problem(viewer.get("/api/v1/jobs", params={"state": "SLEEPING"}), 422,
                 "invalid_message", "state")
        _problem(viewer.get("/api/v1/jobs", params={"limit": 0}), 422, "invalid_message",
                 "limit")
        _problem(viewer.get("/api/v1/jobs", params={"since": "yesterday"}), 422,
                 "invalid_message", "since")
        _problem(viewer.get("/api/v1/jobs/job-999999"), 404, "unknown_job")
        _problem(viewer.get("/api/v1/jobs/list"), 404, "unknown_job")
        _problem(op.post("/api/v1/jobs/job-999999/cancel"), 404, "unknown_job")
        assert _total(viewer) == before

        cancelled = op.post(f"/api/v1/jobs/{job_id}/cancel", json={"reason": "press down"})
        assert cancelled.status_code == 200 and cancelled.json()["state"] == "CANCELLED"
        _problem(op.post(f"/api/v1/jobs/{job_id}/cancel"), 409, "not_cancellable")
        _problem(op.post(f"/api/v1/jobs/{job_id}/cancel", json={"reason": "x" * 600}), 422,
                 "invalid_message", "reason")
        assert viewer.get(f"/api/v1/jobs/{job_id}").json()["state"] == "CANCELLED"


@pytest.mark.timeout(600)
def test_roles_tokens_and_the_routes_without_a_token(api: ApiServer, tmp_path: Path) -> None:
    reads = ["/api/v1/site", "/api/v1/site/map.png", "/api/v1/jobs", "/api/v1/agvs",
             "/api/v1/agvs/agv01", "/api/v1/kpis", "/api/v1/whoami"]
    writes = [("/api/v1/jobs", JOB), ("/api/v1/agvs/agv01/out-of-service", None),
              ("/api/v1/agvs/agv01/in-service", None)]
    with api.client(None) as anonymous:
        for path in reads:
            response = anonymous.get(path)
            _problem(response, 401, "unauthorized")
            assert response.headers["www-authenticate"] == "Bearer"
        for path, body in writes:
            _problem(anonymous.post(path, json=body), 401, "unauthorized")
        _problem(anonymous.get("/api/v1/jobs", headers={"Authorization": "Bearer nope"}), 401,
                 "unauthorized")
        _problem(anonymous.get("/api/v1/jobs", headers={
            "Authorization": f"Basic {TOKENS['viewer']}"}), 401, "unauthorized")
        assert anonymous.get("/healthz").json()["ok"] is True
        assert anonymous.get("/").headers["content-type"].startswith("text/html")
        assert anonymous.get("/console/console.js").status_code == 200
        _problem(anonymous.get("/console/secret.py"), 404, "not_found")
        _problem(anonymous.get("/api/v1/nothing"), 404, "not_found")
        served = anonymous.get("/openapi.json").json()
        assert served == json.loads((ROOT / "docs" / "openapi.json").read_text())

    with api.client("viewer") as viewer:
        for path in reads:
            assert viewer.get(path).status_code == 200, path
        assert viewer.get("/api/v1/whoami").json() == {"name": "viewer", "role": "viewer"}
        for path, body in writes:
            _problem(viewer.post(path, json=body), 403, "forbidden")
        _problem(viewer.post("/api/v1/jobs/job-000001/cancel"), 403, "forbidden")
        _problem(viewer.post("/api/v1/admin/tokens/reload"), 403, "forbidden")
        assert viewer.get("/api/v1/jobs").json()["total"] == 0      # nothing was submitted

    with api.client("operator") as op:
        _problem(op.post("/api/v1/admin/tokens/reload"), 403, "forbidden")
        for path, body in writes:
            assert op.post(path, json=body).status_code in (200, 201), path

    with api.client("admin") as admin:
        assert admin.post("/api/v1/jobs", json={**JOB, "pickup": "FG1", "dropoff": "DOCK1"}
                          ).status_code == 201
        # a bad token file is refused and the tokens in force stay
        good = api.tokens_file.read_text()
        api.tokens_file.write_text("broken line\n")
        _problem(admin.post("/api/v1/admin/tokens/reload"), 422, "invalid_token_file")
        assert admin.get("/api/v1/whoami").status_code == 200
        # a new file without the viewer's token: reloaded, the viewer is out
        api.tokens_file.write_text("\n".join(
            line for line in good.splitlines() if not line.startswith("viewer:")) + "\n")
        assert admin.post("/api/v1/admin/tokens/reload").json() == {"tokens": 2}
    with api.client("viewer") as viewer:
        _problem(viewer.get("/api/v1/jobs"), 401, "unauthorized")


@pytest.mark.timeout(600)
def test_site_agvs_kpis_and_the_agv_refusals(api: ApiServer) -> None:
    with api.client("operator") as op:
        site = op.get("/api/v1/site").json()
        assert site["name"] == SITE and site["map_image"] == "/api/v1/site/map.png"
        names = {s["name"] for s in site["stations"]}
        assert {"CUT-out", "FOLD-in", "C1"} <= names and site["zones"]
        assert all(len(z["polygon"]) >= 3 for z in site["zones"])
        image = op.get("/api/v1/site/map.png")
        assert image.headers["content-type"] == "image/png"
        assert image.content.startswith(b"\x89PNG")

        agvs = op.get("/api/v1/agvs").json()
        assert [a["serial"] for a in agvs] == ["agv01", "agv02"]
        assert all(a["connection"] == "unknown" and a["x"] is None for a in agvs)
        assert op.get("/api/v1/agvs/agv02").json()["serial"] == "agv02"
        _problem(op.get("/api/v1/agvs/agv09"), 404, "unknown_agv", "serial")
        _problem(op.post("/api/v1/agvs/agv09/pause"), 404, "unknown_agv", "agv")
        _problem(op.post("/api/v1/agvs/agv01/fly"), 422, "invalid_message", "command")
        # no state heard from it yet: it cannot be paused or sent to charge
        _problem(op.post("/api/v1/agvs/agv01/pause"), 409, "command_refused")
        _problem(op.post("/api/v1/agvs/agv01/charge"), 409, "command_refused")
        assert op.get("/api/v1/agvs/agv01").json()["commands"] == []
        out = op.post("/api/v1/agvs/agv01/out-of-service", json={"reason": "bumper"})
        assert out.status_code == 200
        agv = out.json()["agv"]
        assert agv["out_of_service"] and agv["commands"][-1]["by"] == "operator"
        assert agv["commands"][-1]["reason"] == "bumper"
        assert agv["commands"][-1]["at"].endswith("Z")
        assert op.get("/api/v1/agvs/agv01").json()["out_of_service"] is True
        _problem(op.post("/api/v1/agvs/agv01/in-service", json={"why": 1}), 422,
                 "invalid_message", "why")
        assert op.get("/api/v1/agvs/agv01").json()["out_of_service"] is True

        kpis = op.get("/api/v1/kpis").json()
        assert kpis["agvs"] == 2 and kpis["agvs_online"] == 0
        assert kpis["agvs_out_of_service"] == 1 and kpis["jobs_submitted"] == 0
        assert "rounds" in kpis["counters"] and kpis["at"].endswith("Z")
        _problem(op.get("/api/v1/kpis", params={"since": "soon"}), 422, "invalid_message",
                 "since")


def _read_events(response: httpx.Response, into: list[tuple[str, dict[str, Any]]],
                 done: threading.Event) -> None:
    kind = ""
    try:
        for line in response.iter_lines():
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: "):
                into.append((kind, json.loads(line[6:])))
                if done.is_set():
                    return
    except httpx.HTTPError:
        return


@pytest.mark.timeout(600)
def test_the_event_stream_carries_agvs_jobs_and_a_gone_dispatcher_is_503(
        api: ApiServer, procs: ProcessPool) -> None:
    events: list[tuple[str, dict[str, Any]]] = []
    done = threading.Event()
    with api.client("viewer", timeout_s=30.0) as viewer, api.client("operator") as op:
        _problem(api.client(None).get("/api/v1/events"), 401, "unauthorized")
        with viewer.stream("GET", "/api/v1/events") as response:
            assert response.status_code == 200
            assert response.headers["content-type"].startswith("text/event-stream")
            reader = threading.Thread(target=_read_events, args=(response, events, done),
                                      daemon=True)
            reader.start()
            job_id = op.post("/api/v1/jobs", json=JOB).json()["id"]
            op.post(f"/api/v1/jobs/{job_id}/cancel")
            deadline = threading.Event()
            for _ in range(300):                 # bounded: 300 x 0.1 s
                states = [d["state"] for k, d in events if k == "job" and d["id"] == job_id]
                if "CANCELLED" in states:
                    break
                deadline.wait(0.1)
            done.set()
        kinds = [k for k, _ in events]
        assert kinds[0] == "agvs" and [a["serial"] for a in events[0][1]["agvs"]] == [
            "agv01", "agv02"]
        states = [d["state"] for k, d in events if k == "job" and d["id"] == job_id]
        assert states[-1] == "CANCELLED" and "QUEUED" in states, events

        dispatcher: ManagedProcess = next(p for p in procs.processes if p.name == "dispatcher")
        dispatcher.stop()
        _problem(op.get(f"/api/v1/jobs/{job_id}"), 503, "dispatcher_unavailable")
        _problem(op.post("/api/v1/jobs", json=JOB), 503, "dispatcher_unavailable")


# ------------------------------------------------------------------ recovery decisions
def _stored_jobs(path: Path) -> dict[str, str]:
    """A store file holding two jobs in RECOVERY (their AGV lost with the load on board) and
    one QUEUED, as a dispatcher finds it when it starts; their ids by role."""
    store = JobStore(path)
    try:
        ids = {}
        for role, client_id in (("held", "rec-1"), ("second", "rec-2"), ("queued", "q-1")):
            spec = JobSpec.model_validate({**JOB, "client_id": client_id})
            job = store.submit(spec, at=100.0).job
            if role != "queued":
                store.advance_to(job.id, JobState.PICKING, at=110.0, agv="agv01")
                store.transition(job.id, JobState.RECOVERY, at=120.0,
                                 reason="agv01 lost with the load on board")
            ids[role] = job.id
        return ids
    finally:
        store.close()


@pytest.mark.timeout(600)
# the event-stream reader is a daemon thread that may still hold its connection when the
# stream is left; its socket is then closed by the collector, which is no fault of the API
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_an_operator_decides_a_job_in_recovery_and_every_refusal_changes_nothing(
        procs: ProcessPool, endpoint: str, tmp_path: Path) -> None:
    ids = _stored_jobs(tmp_path / "jobs.db")
    procs.start_router(endpoint)
    dispatcher = agvfleet(procs, "dispatcher", "dispatcher", SITE, "--clock", "wall", "--agvs",
                          "2", "--store", str(tmp_path / "jobs.db"), "--connect", endpoint,
                          ready=r"ready: dispatcher")
    api = start_api(procs, endpoint, tmp_path)
    held, queued = ids["held"], ids["queued"]
    events: list[tuple[str, dict[str, Any]]] = []
    done = threading.Event()
    with api.client("viewer", timeout_s=30.0) as viewer, api.client("operator") as op:
        assert viewer.get(f"/api/v1/jobs/{held}").json()["state"] == "RECOVERY"
        recover = f"/api/v1/jobs/{held}/recover"
        with api.client(None) as anonymous:
            _problem(anonymous.post(recover, json={"outcome": "delivered"}), 401,
                     "unauthorized")
        _problem(viewer.post(recover, json={"outcome": "delivered"}), 403, "forbidden")
        _problem(op.post(recover, json={"outcome": "found"}), 422, "invalid_message", "outcome")
        _problem(op.post(recover, json={}), 422, "invalid_message", "outcome")
        _problem(op.post(recover, json={"outcome": "lost", "note": "x" * 600}), 422,
                 "invalid_message", "note")
        _problem(op.post(recover, json={"outcome": "lost", "note": "bad\u202enote"}), 422,
                 "invalid_message", "note")
        _problem(op.post(recover, json={"outcome": "lost", "by": "someone"}), 422,
                 "invalid_message", "by")
        _problem(op.post("/api/v1/jobs/job-999999/recover", json={"outcome": "lost"}), 404,
                 "unknown_job")
        _problem(op.post(f"/api/v1/jobs/{queued}/recover", json={"outcome": "delivered"}), 409,
                 "not_in_recovery")
        assert viewer.get(f"/api/v1/jobs/{held}").json()["state"] == "RECOVERY"
        assert viewer.get(f"/api/v1/jobs/{queued}").json()["state"] == "QUEUED"
        assert viewer.get("/api/v1/paths").json() == []      # no order sent: no path

        with viewer.stream("GET", "/api/v1/events") as response:
            reader = threading.Thread(target=_read_events, args=(response, events, done),
                                      daemon=True)
            reader.start()
            decided = op.post(recover, json={"outcome": "delivered", "note": "found at FOLD-in"})
            assert decided.status_code == 200, decided.text
            assert decided.json()["state"] == "DONE" and "DONE" in decided.json()["timestamps"]
            lost = op.post(f"/api/v1/jobs/{ids['second']}/recover", json={"outcome": "lost"})
            assert lost.status_code == 200 and lost.json()["state"] == "FAILED", lost.text
            wait = threading.Event()
            for _ in range(300):                 # bounded: 300 x 0.1 s
                if {(d["id"], d["state"]) for k, d in events if k == "job"} >= {
                        (held, "DONE"), (ids["second"], "FAILED")}:
                    break
                wait.wait(0.1)
            done.set()
        reader.join(10.0)
        assert (held, "DONE") in {(d["id"], d["state"]) for k, d in events if k == "job"}, events
        assert viewer.get(f"/api/v1/jobs/{held}").json()["state"] == "DONE"
        _problem(op.post(recover, json={"outcome": "returned"}), 409, "not_in_recovery")
        assert viewer.get(f"/api/v1/jobs/{held}").json()["state"] == "DONE"
    # the decision is the dispatcher's, recorded with the token holder's name
    dispatcher.wait_for_log(rf"{held} delivered by operator", timeout_s=10.0)


@pytest.mark.timeout(600)
def test_one_job_read_follows_what_the_dispatcher_publishes(
        api: ApiServer, endpoint: str) -> None:
    with api.client("viewer") as viewer, api.client("operator") as op:
        job_id = op.post("/api/v1/jobs", json=JOB).json()["id"]
        assert viewer.get(f"/api/v1/jobs/{job_id}").json()["state"] == "QUEUED"
        # cancelled past the HTTP API (the zenoh job API): the next reads catch up within
        # far less than the 10 s a read may lag should a publication be lost
        with client(endpoint) as session:
            reply = query_json(session, jobs_cancel_key(SITE), JobCancelReply,
                               request=JobCancel(job_id=job_id, reason="by hand").to_json(),
                               timeout_s=10.0, service="the dispatcher")
            assert reply.job is not None and reply.job.state is JobState.CANCELLED
        wait = threading.Event()
        seen = []
        for _ in range(50):                      # bounded: 50 x 0.05 s
            seen.append(viewer.get(f"/api/v1/jobs/{job_id}").json()["state"])
            if seen[-1] == "CANCELLED":
                break
            wait.wait(0.05)
        assert seen[-1] == "CANCELLED", seen
