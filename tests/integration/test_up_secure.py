"""``agvfleet up --secure``: every process logs in with its own user name and password (files
only their owner can read), and the router lets each do only its part. The lockstep fleet
runs and does its jobs; an outside client without credentials is refused with a message that
says so, one with a wrong password too; one with an agent's credentials cannot command
another AGV: its order never reaches anyone, while the dispatcher's orders do."""

from __future__ import annotations

import json
import re
import stat
import subprocess
import threading
from pathlib import Path
from typing import Any

import pytest
import zenoh

from agvfleet.launch import AGVFLEET
from fleet.protocol import (
    HeaderCounter,
    Subtopic,
    Waypoint,
    agv_topic,
    agv_topic_pattern,
    build_order,
    site_timestamp,
)
from fleet.transport import (
    AuthenticationError,
    ConnectError,
    Credentials,
    make_config,
    open_session,
    wait_for_router,
)
from tests.integration.procs import ROOT, ManagedProcess, ProcessPool, free_port

SITE = "printing-factory"
# Site time of the run: long enough for the dispatcher to send orders and jobs to be done.
DURATION = "300s"
# Bound of the run, s: minutes of processes on a loaded 2-core box.
RUN_BOUND_S = 600.0
# Bound of a session's opening once the router serves, s.
PROMPT_S = 10.0
# Bound of the router's start (up prints the folder just before it starts it), s.
ROUTER_BOUND_S = 120.0
INTRUDER_ORDER = "order-from-an-intruder"


def _login(folder: Path, name: str) -> Credentials:
    """The credentials ``up`` wrote for its process ``name``."""
    document = json.loads((folder / f"{name}.json5").read_text(encoding="utf-8"))
    usrpwd = document["transport"]["auth"]["usrpwd"]
    return Credentials(usrpwd["user"], usrpwd["password"])


class Orders:
    """The orderIds of every order seen on the AGVs' order topics."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.ids: list[str] = []

    def on_sample(self, sample: Any) -> None:
        order_id = json.loads(bytes(sample.payload)).get("orderId", "?")
        with self.lock:
            self.ids.append(order_id)


def _open_and_close(config: zenoh.Config) -> None:
    with open_session(config, name="outsider"):
        pass


def _kpis(run: ManagedProcess) -> dict[str, Any]:
    assert run.popen.wait(RUN_BOUND_S) == 0, run.describe()
    lines = [line for line in run.log_text().splitlines() if line.startswith("{")]
    assert lines, run.describe()
    kpis: dict[str, Any] = json.loads(lines[-1])
    return kpis


@pytest.mark.timeout(900)
def test_a_secure_fleet_runs_and_lets_no_one_else_command_it(procs: ProcessPool) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    up = procs.start("up", [*AGVFLEET, "up", SITE, "--agvs", "4", "--duration", DURATION,
                            "--endpoint", endpoint, "--secure", "--json"])
    found = up.wait_for_log(r"secure: each process's user and password in (\S+)",
                            timeout_s=RUN_BOUND_S)
    folder = Path(found.group(1))
    orders = Orders()
    # the viewer's login (up's own) sees every order the AGVs get, from the first on
    viewer = make_config(connect=[endpoint], credentials=_login(folder, "up"),
                         connect_timeout_s=ROUTER_BOUND_S)
    intruder = make_config(connect=[endpoint], credentials=_login(folder, "agent-agv02"),
                           connect_timeout_s=PROMPT_S)
    with open_session(viewer) as watch:
        wait_for_router(watch, timeout_s=ROUTER_BOUND_S)
        watch.declare_subscriber(agv_topic_pattern(Subtopic.ORDER), orders.on_sample)
        up.wait_for_log(r"world in lockstep", timeout_s=RUN_BOUND_S)
        files = sorted(folder.iterdir())
        assert {f.name for f in files} >= {
            "router.json5", "zenoh-users.txt", "dispatcher.json5", "world.json5",
            "agent-agv01.json5", "up.json5"}
        assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in files), files

        with pytest.raises(ConnectError, match="refused the session; it may require a user "
                                               "and password"):
            _open_and_close(make_config(connect=[endpoint], connect_timeout_s=PROMPT_S))
        stolen = _login(folder, "agent-agv02")
        wrong = Credentials(stolen.user, stolen.password + "x")
        with pytest.raises(AuthenticationError, match=re.escape(
                "refused the session for user 'agv02'; check the user name and password")):
            _open_and_close(make_config(connect=[endpoint], credentials=wrong,
                                        connect_timeout_s=PROMPT_S))

        peer_views = threading.Event()
        with open_session(intruder) as agv02:
            wait_for_router(agv02, timeout_s=PROMPT_S)
            # the intruder's session is live: it reads what an agent may read
            agv02.declare_subscriber(agv_topic("agvfleet", "agv01", Subtopic.VISUALIZATION),
                                     lambda sample: peer_views.set())
            assert peer_views.wait(RUN_BOUND_S), "agv02's session got no visualization"
            headers = HeaderCounter()
            order_key = agv_topic("agvfleet", "agv01", Subtopic.ORDER)
            for _ in range(5):
                header = headers.header("agvfleet", "agv01", Subtopic.ORDER,
                                        site_timestamp(0.0))
                order = build_order(header, order_id=INTRUDER_ORDER, map_id=SITE,
                                    waypoints=[Waypoint("n1", 1.0, 1.0),
                                               Waypoint("n2", 2.0, 1.0)])
                agv02.put(order_key, order.to_json(),
                          congestion_control=zenoh.CongestionControl.BLOCK)
        kpis = _kpis(up)
    assert kpis["jobs_completed"] >= 1 and kpis["accounted"] is True
    with orders.lock:
        seen = list(orders.ids)
    # the dispatcher's orders came through; the intruder's never did
    assert seen and INTRUDER_ORDER not in seen, seen


def test_secure_with_vendor_agvs_is_refused_in_one_line(tmp_path: Path) -> None:
    done = subprocess.run([*AGVFLEET, "up", SITE, "--vendor", "1", "--secure",
                           "--log-dir", str(tmp_path / "logs")], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("agvfleet up: --secure is for the zenoh fleet")
    assert not (tmp_path / "logs").exists()  # nothing was started
