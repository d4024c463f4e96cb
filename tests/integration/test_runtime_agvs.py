"""``agvfleet agv ...`` against a real fleet (router, dispatcher, agents, world as
processes): the AGV list and one AGV, pause and resume seen in the agent's own VDA 5050
state, out of service and back, charge now, and refusals in one line with status 1."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from agvfleet.cli import main
from fleet.protocol import Subtopic, agv_topic_pattern
from fleet.protocol.vda5050 import State
from fleet.transport import subscribe_json
from tests.integration.fleet import SITE, client, start_fleet
from tests.integration.procs import ProcessPool

# Bound of each wait on the fleet, s (2 busy cores).
_WAIT_S = 60.0


def _agv(capsys: pytest.CaptureFixture[str], endpoint: str, *args: str) -> tuple[int, str]:
    status = main(["agv", *args, "--site", SITE, "--connect", endpoint])
    captured = capsys.readouterr()
    return status, (captured.out + captured.err).strip()


def _until(check: object, what: str, procs: ProcessPool) -> None:
    deadline = time.monotonic() + _WAIT_S
    while time.monotonic() < deadline:
        if callable(check) and check():
            return
        time.sleep(0.2)
    raise AssertionError(f"{what} within {_WAIT_S:g} s\n{procs.report()}")


@pytest.mark.timeout(600)
def test_the_agv_commands_act_and_refuse_clearly(
    procs: ProcessPool, endpoint: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    start_fleet(procs, endpoint, tmp_path, agents=("agv01", "agv02"))
    paused: dict[str, bool] = {}
    lock = threading.Lock()

    def on_state(key: str, state: State) -> None:
        with lock:
            paused[state.serial_number] = bool(state.paused)

    with client(endpoint) as session, subscribe_json(
            session, agv_topic_pattern(Subtopic.STATE), State, on_state, name="test"):
        def both_online() -> bool:
            status, out = _agv(capsys, endpoint, "list", "--json")
            agvs = json.loads(out.splitlines()[-1])["agvs"] if status == 0 else []
            return [a["connection"] for a in agvs] == ["online", "online"]

        _until(both_online, "both AGVs were not online", procs)
        status, out = _agv(capsys, endpoint, "list")
        assert status == 0 and out.splitlines()[0].startswith("agv01") and "online" in out

        status, out = _agv(capsys, endpoint, "pause", "agv01", "--by", "tester")
        assert status == 0 and "[paused]" in out, out
        _until(lambda: paused.get("agv01") is True, "agv01's state did not say paused", procs)
        status, out = _agv(capsys, endpoint, "show", "agv01")
        assert status == 0 and "pause by tester" in out, out
        status, out = _agv(capsys, endpoint, "resume", "agv01", "--by", "tester")
        assert status == 0 and "paused" not in out, out
        _until(lambda: paused.get("agv01") is False, "agv01's state still said paused", procs)

        status, out = _agv(capsys, endpoint, "out-of-service", "agv02", "--by", "tester",
                           "--reason", "bumper")
        assert status == 0 and "[out of service]" in out, out
        status, out = _agv(capsys, endpoint, "show", "agv02", "--json")
        shown = json.loads(out)["agv"]
        assert shown["out_of_service"] and shown["commands"][-1]["reason"] == "bumper"
        status, out = _agv(capsys, endpoint, "in-service", "agv02", "--by", "tester")
        assert status == 0 and "out of service" not in out, out

        status, out = _agv(capsys, endpoint, "charge", "agv01", "--by", "tester")
        assert status == 0 and "charging" in out, out

    refusals = [
        (("pause", "agv09"), "refused (unknown_agv) [agv]: no AGV 'agv09'"),
        (("show", "agv09"), "refused (unknown_agv)"),
        (("show", "list"), "is reserved"),
        (("pause", "agv01", "--by", ""), "String should have at least 1 character"),
    ]
    for args, reason in refusals:
        status, out = _agv(capsys, endpoint, *args)
        assert status == 1 and reason in out and "Traceback" not in out, (args, out)
        assert len(out.splitlines()) == 1, out
