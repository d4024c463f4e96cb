"""``agvfleet job submit|status|cancel|list`` against a real dispatcher: results, and refusals
that say what was wrong, in one line, with exit status 1."""

from __future__ import annotations

import json

import pytest

from agvfleet.cli import main
from tests.integration.fleet import SITE, agvfleet
from tests.integration.procs import ProcessPool


def _job(capsys: pytest.CaptureFixture[str], endpoint: str, *args: str) -> tuple[int, str]:
    status = main(["job", *args, "--site", SITE, "--connect", endpoint])
    captured = capsys.readouterr()
    return status, (captured.out + captured.err).strip()


def test_the_job_commands_answer_and_refuse_clearly(
    procs: ProcessPool, endpoint: str, capsys: pytest.CaptureFixture[str], tmp_path: object
) -> None:
    procs.start_router(endpoint)
    agvfleet(procs, "dispatcher", "dispatcher", SITE, "--clock", "wall", "--agvs", "2",
             "--store", f"{tmp_path}/jobs.db", "--connect", endpoint, ready=r"ready: dispatcher")
    status, out = _job(capsys, endpoint, "submit", "--pickup", "CUT-out", "--dropoff",
                       "FOLD-in", "--mass", "400", "--client-id", "press-7")
    assert status == 0 and out.startswith("job-")
    job_id = out.split()[0]
    status, again = _job(capsys, endpoint, "submit", "--pickup", "CUT-out", "--dropoff",
                         "FOLD-in", "--mass", "400", "--client-id", "press-7")
    assert status == 0 and again == f"{job_id}  (already submitted)"

    status, out = _job(capsys, endpoint, "status", job_id)
    assert status == 0 and f"{job_id}  QUEUED" in out and "CUT-out -> FOLD-in  400 kg" in out
    status, out = _job(capsys, endpoint, "list", "--state", "QUEUED", "--json")
    assert status == 0
    listing = json.loads(out)
    assert [j["id"] for j in listing["jobs"]] == [job_id] and listing["total"] == 1
    assert listing["jobs"][0]["created_at"].endswith("Z")      # ISO 8601 UTC
    status, out = _job(capsys, endpoint, "cancel", job_id, "--reason", "press down")
    assert status == 0 and f"{job_id}  CANCELLED" in out

    refusals = [
        (("submit", "--pickup", "NOWHERE", "--dropoff", "FG1"), "refused (unknown_station)"),
        (("submit", "--pickup", "FG1", "--dropoff", "FG1"), "pickup and dropoff are the same"),
        (("submit", "--pickup", "FG1", "--dropoff", "DOCK1", "--mass", "5000"),
         "refused (no_capable_agv)"),
        (("status", "job-999999"), "refused (unknown_job)"),
        (("cancel", job_id), "refused (not_cancellable)"),
        (("submit", "--pickup", "FG1", "--dropoff", "DOCK1", "--client-id", "press-7"),
         "refused (client_id_conflict)"),
    ]
    for args, reason in refusals:
        status, out = _job(capsys, endpoint, *args)
        assert status == 1 and reason in out and "Traceback" not in out, (args, out)
        assert len(out.splitlines()) == 1, out


def test_a_job_command_without_a_dispatcher_says_so(
    procs: ProcessPool, endpoint: str, capsys: pytest.CaptureFixture[str]
) -> None:
    procs.start_router(endpoint)
    status, out = _job(capsys, endpoint, "status", "job-000001")
    assert status == 1
    assert "no reply to fleet/printing-factory/jobs/job-000001" in out
    assert "is the dispatcher running" in out
