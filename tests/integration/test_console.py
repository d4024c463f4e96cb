"""End to end with ``agvfleet up`` (router, dispatcher, agents and world as processes) and a
real ``agvfleet api``: a job submitted over HTTP reaches DONE on the event stream, its AGV's
order path is served and streamed, and an AGV's ``paused`` is what the agent reports (a
pause sent to it past the dispatcher shows); and the web console in a real headless
Chromium (the OS package, through chromedriver) shows every AGV, takes a job through its
form to DONE with its path drawn on the map, and pauses an AGV: it stops on the page and the
KPIs count it paused."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import httpx
import pytest

from fleet.protocol import HeaderCounter, Subtopic, agv_topic
from fleet.protocol.builders import build_instant_actions, instant_action
from fleet.protocol.wire import utc_now
from tests.integration.api_server import TOKENS, ApiServer, start_api
from tests.integration.fleet import READY_S, SITE, agvfleet, client
from tests.integration.procs import ProcessPool

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
AGVS = ("agv01", "agv02")
# Bound of a job's whole run on the page, wall s (realtime x4 on 2 busy cores).
_JOB_S = 300.0
T = TypeVar("T")


@pytest.fixture
def fleet_api(procs: ProcessPool, endpoint: str, tmp_path: Path) -> Iterator[ApiServer]:
    agvfleet(procs, "up", "up", SITE, "--agvs", str(len(AGVS)), "--mode", "realtime",
             "--speedup", "4", "--duration", "7200", "--endpoint", endpoint, "--store",
             str(tmp_path / "jobs.db"), "--log-dir", str(tmp_path / "up-logs"),
             ready=rf"agents {len(AGVS)}/{len(AGVS)}", ready_timeout_s=2 * READY_S)
    yield start_api(procs, endpoint, tmp_path)


def _until(check: Callable[[], T | None], what: str, timeout_s: float,
           procs: ProcessPool) -> T:
    """Poll ``check`` (bounded in time and count) until it returns something truthy."""
    deadline = time.monotonic() + timeout_s
    for _ in range(int(timeout_s / 0.25) + 1):
        got = check()
        if got:
            return got
        if time.monotonic() > deadline:
            break
        time.sleep(0.25)
    raise AssertionError(f"{what} within {timeout_s:g} s\n{procs.report()}")


@pytest.mark.timeout(900)
# the event-stream reader is a daemon thread that may still hold its connection when the
# test ends (the job's state is also read by polling); its socket is then closed by the
# collector, which is no fault of the API
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_job_over_http_reaches_done_on_the_stream_with_its_path_and_pauses_are_reported(
        fleet_api: ApiServer, procs: ProcessPool, endpoint: str) -> None:
    states: list[str] = []
    paths: list[dict[str, Any]] = []
    got_done = threading.Event()
    with fleet_api.client("operator", timeout_s=60.0) as op:
        job_id = op.post("/api/v1/jobs", json={
            "pickup": "CUT-out", "dropoff": "FOLD-in", "priority": 10,
            "load": {"mass_kg": 400}}, headers={"Idempotency-Key": "e2e-1"}).json()["id"]

        def read() -> None:
            with fleet_api.client("viewer", timeout_s=60.0) as viewer, viewer.stream(
                    "GET", "/api/v1/events") as response:
                kind = ""
                for line in response.iter_lines():
                    if line.startswith("event: "):
                        kind = line[7:]
                    elif line.startswith("data: ") and kind == "path":
                        paths.append(json.loads(line[6:]))
                    elif line.startswith("data: ") and kind == "job":
                        job = json.loads(line[6:])
                        if job["id"] == job_id:
                            states.append(job["state"])
                            if job["state"] in ("DONE", "FAILED", "CANCELLED"):
                                got_done.set()
                                return

        reader = threading.Thread(target=read, daemon=True)
        reader.start()

        def served_path() -> dict[str, Any] | None:
            # the job's AGV's path, of the order the AGV runs
            agv = op.get(f"/api/v1/jobs/{job_id}").json()["assigned_agv"]
            if agv is None:
                return None
            order = op.get(f"/api/v1/agvs/{agv}").json()["order_id"]
            mine = [p for p in op.get("/api/v1/paths").json() if p["serial"] == agv]
            return mine[0] if mine and mine[0]["order_id"] == order and mine[0]["base"] else None

        path = _until(served_path, f"no order path for {job_id}'s AGV", _JOB_S, procs)
        assert path["order_id"].startswith(job_id), path
        assert all(len(point) == 2 for point in path["base"] + path["horizon"]), path
        _until(lambda: got_done.is_set() or
               op.get(f"/api/v1/jobs/{job_id}").json()["state"] in ("DONE", "FAILED"),
               f"{job_id} did not end", _JOB_S, procs)
        final = op.get(f"/api/v1/jobs/{job_id}").json()
        assert final["state"] == "DONE", final
        assert set(final["timestamps"]) >= {"QUEUED", "ASSIGNED", "PICKING", "DONE"}
        kpis = op.get("/api/v1/kpis").json()
        assert kpis["jobs_done"] >= 1 and kpis["agvs_online"] == len(AGVS)
        got_done.wait(10.0)
        assert states and states[-1] == "DONE", states
        assert any(p["serial"] == path["serial"] for p in paths), paths

        # paused is what the AGV reports: a pause sent to it past the dispatcher shows as
        # paused, though no operator asked; and its end shows too
        serial = AGVS[1]

        def shows(paused: bool, asked: bool | None) -> Callable[[], bool]:
            def check() -> bool:
                now = op.get(f"/api/v1/agvs/{serial}").json()
                return bool((now["paused"], now["pause_asked"]) == (paused, asked))
            return check

        headers = HeaderCounter()
        with client(endpoint) as session:
            for kind, paused, asked in (("startPause", True, False), ("stopPause", False, None)):
                header = headers.header("agvfleet", serial, Subtopic.INSTANT_ACTIONS, utc_now())
                message = build_instant_actions(header, [instant_action(kind, f"{kind}-t")])
                session.put(agv_topic("agvfleet", serial, Subtopic.INSTANT_ACTIONS),
                            message.to_json())
                _until(shows(paused, asked), f"{serial} did not report paused={paused}", 30.0,
                       procs)
        # asked through the API, reported by the AGV: the two agree
        assert op.post(f"/api/v1/agvs/{serial}/pause").status_code == 200
        _until(shows(True, None), f"{serial} did not report the pause asked", 30.0, procs)


# ------------------------------------------------------------------------ browser
def _browser() -> Any:
    if not Path(CHROMIUM).exists() or not Path(CHROMEDRIVER).exists():
        pytest.skip(f"no {CHROMIUM} and {CHROMEDRIVER} (Debian's chromium and "
                    "chromium-driver; python3 dev.py test installs them as root)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless", "--no-sandbox", "--disable-gpu",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--window-size=1280,800"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


@pytest.fixture
def browser() -> Iterator[Any]:
    driver = _browser()
    driver.set_page_load_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()


def _texts(driver: Any, css: str) -> list[str]:
    from selenium.common.exceptions import StaleElementReferenceException

    try:
        return [e.text for e in driver.find_elements("css selector", css)]
    except StaleElementReferenceException:
        return []


def _attr(driver: Any, css: str, name: str) -> str | None:
    from selenium.common.exceptions import StaleElementReferenceException

    try:
        found = driver.find_elements("css selector", css)
        return found[0].get_attribute(name) if found else None
    except StaleElementReferenceException:
        return None


@pytest.mark.timeout(900)
def test_the_console_shows_the_fleet_runs_a_job_and_pauses_an_agv(
        fleet_api: ApiServer, procs: ProcessPool, browser: Any) -> None:
    from selenium.webdriver.support.ui import Select

    browser.get(f"{fleet_api.base_url}/#token={TOKENS['operator']}")
    # every AGV, in the table and on the map
    _until(lambda: _texts(browser, "#agv-table tbody td.serial") == list(AGVS),
           "the AGV table did not list every AGV", 60.0, procs)
    _until(lambda: len(browser.find_elements("css selector", "#agv-layer .agv-marker")) ==
           len(AGVS), "the map did not show every AGV", 60.0, procs)
    assert _texts(browser, "#whoami") == ["operator (operator)"]
    assert _attr(browser, "#status", "class") == "status on"

    # a job through the form, to DONE on the page
    Select(browser.find_element("id", "pickup")).select_by_value("CUT-out")
    Select(browser.find_element("id", "dropoff")).select_by_value("FOLD-in")
    priority = browser.find_element("id", "priority")
    priority.clear()
    priority.send_keys("10")
    browser.find_element("id", "submit-btn").click()
    job_id = _until(lambda: _attr(browser, "#submit-result", "data-job"),
                    "the form did not submit", 30.0, procs)
    # its AGV's order path on the map, ahead of it, while the job runs
    base = f'#paths polyline[data-part="base"][data-order^="{job_id}-"]'
    _until(lambda: int(_attr(browser, base, "data-points") or 0) >= 2,
           f"no path drawn for {job_id}", _JOB_S, procs)
    row = f'#job-table tr[data-job="{job_id}"]'
    _until(lambda: _attr(browser, row, "data-state") == "DONE",
           f"{job_id} did not reach DONE on the page", _JOB_S, procs)

    # pause: the AGV stops on the page, the KPIs count it
    serial = AGVS[0]
    button = f'button[data-cmd="pause"][data-serial="{serial}"]'
    _until(lambda: browser.find_elements("css selector", button), "no pause button", 30.0, procs)
    browser.find_element("css selector", button).click()
    agv_row = f'#agv-table tr[data-serial="{serial}"]'
    _until(lambda: _attr(browser, agv_row, "data-paused") == "true",
           f"{serial} did not show paused", 30.0, procs)
    marker = f'#agv-layer [data-serial="{serial}"]'
    _until(lambda: "paused" in (_attr(browser, marker, "class") or ""),
           "the marker did not turn paused", 30.0, procs)
    _until(lambda: _texts(browser, "#kpi-agvs_paused b") == ["1"],
           "the KPIs did not count the AGV paused", 30.0, procs)

    def where() -> tuple[str | None, str | None]:
        return _attr(browser, marker, "data-x"), _attr(browser, marker, "data-y")

    def still() -> tuple[str | None, str | None] | None:
        # the same place over 3 s (a paused AGV may take a moment to brake)
        first = where()
        time.sleep(3.0)
        return first if where() == first else None

    stopped = _until(still, f"{serial} did not stop on the page", 60.0, procs)
    # and it stays there while the fleet runs on (the other AGV is not held)
    time.sleep(4.0)
    assert where() == stopped
    with httpx.Client(base_url=fleet_api.base_url, headers={
            "Authorization": f"Bearer {TOKENS['viewer']}"}, timeout=30.0) as viewer:
        agv = viewer.get(f"/api/v1/agvs/{serial}").json()
        assert agv["paused"] and not agv["driving"]
        assert viewer.get("/api/v1/kpis").json()["agvs_paused"] == 1
        assert agv["commands"][-1] == {**agv["commands"][-1], "command": "pause",
                                       "by": "operator"}
