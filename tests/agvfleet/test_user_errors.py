"""The command line's user errors, each run again: one line on stderr, a non-zero exit status,
no traceback, nothing changed; and what the command line shares (defaults in every --help,
--version, --agvs from the site, a closed pipe)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
import yaml

from agvfleet.cli import COMMANDS, PIPE_CLOSED, DefaultsHelpFormatter, build_parser, main
from agvfleet.commands.options import DEFAULT_FLEET_MAX, fleet_size
from agvfleet.launch import AGVFLEET
from fleet.dispatch.store import JobStore
from fleet.runtime.process import node_config
from fleet.site import SITES_DIR, load_site
from fleet.transport import config_get
from tests.integration.procs import ProcessPool, free_port

# Bound on one command's process, s: interpreter start and imports on two busy cores.
_COMMAND_S = 120.0


def _agvfleet(*argv: str) -> subprocess.CompletedProcess[str]:
    """``agvfleet ARGV`` as its own process."""
    return subprocess.run([*AGVFLEET, *argv], capture_output=True, text=True,
                          timeout=_COMMAND_S, check=False)


def _one_line(text: str) -> str:
    assert "Traceback" not in text
    lines = text.splitlines()
    assert len(lines) == 1, text
    return lines[0]


@pytest.fixture
def procs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ProcessPool]:
    """Processes of one test, all stopped at its end."""
    pool = ProcessPool(tmp_path_factory.mktemp("logs"))
    try:
        yield pool
    finally:
        pool.stop_all()


def _site_copy(folder: Path, name: str, agvs: int | None = None) -> Path:
    """The bundled factory as ``folder/name.yaml`` named ``name`` (its first ``agvs`` AGVs)."""
    data: dict[str, Any] = yaml.safe_load(
        (SITES_DIR / "printing-factory.yaml").read_text(encoding="utf-8"))
    data["name"] = name
    if agvs is not None:
        data["fleet"]["agvs"] = data["fleet"]["agvs"][:agvs]
    shutil.copy(SITES_DIR / "printing-factory-map.yaml", folder / "printing-factory-map.yaml")
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def test_a_store_in_a_missing_folder_is_one_line(tmp_path: Path) -> None:
    store = tmp_path / "no-such-dir" / "j.db"
    out = _agvfleet("sim", "--agvs", "1", "--duration", "10s", "--store", str(store))
    assert out.returncode == 1
    line = _one_line(out.stderr)
    assert line.startswith("agvfleet sim: ") and "does not exist" in line
    assert not store.parent.exists()


def test_a_store_that_holds_another_runs_jobs_is_refused_and_kept(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "j.db"
    assert main(["sim", "--agvs", "2", "--duration", "2m", "--store", str(store)]) == 0
    capsys.readouterr()
    before = store.read_bytes()
    held = JobStore(store)
    try:
        counts = held.counts()
    finally:
        held.close()
    assert sum(counts.values()) > 0

    assert main(["sim", "--agvs", "2", "--duration", "20s", "--store", str(store)]) == 1
    line = _one_line(capsys.readouterr().err)
    assert f"--store {store} holds another run's jobs" in line and "new file" in line
    assert store.read_bytes() == before


def test_no_router_is_one_line_naming_the_endpoint() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    out = _agvfleet("job", "list", "--connect", endpoint)
    assert out.returncode == 1
    line = _one_line(out.stderr)
    assert line == (f"agvfleet job: no zenoh router answers at {endpoint}: is `agvfleet "
                    "router` running there?")


def test_the_job_command_waits_2_s_for_its_router() -> None:
    from agvfleet.commands import job

    config = node_config(connect=["tcp/127.0.0.1:7447"], config_file=None,
                         connect_timeout_s=job._CONNECT_S)
    assert config_get(config, "connect/timeout_ms") == 2000


def test_job_finds_the_dispatcher_of_a_site_file(procs: ProcessPool, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    mine = _site_copy(tmp_path, "mine")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    procs.start_router(endpoint)
    procs.start("dispatcher", [*AGVFLEET, "dispatcher", str(mine), "--store",
                               str(tmp_path / "jobs.db"), "--connect", endpoint],
                ready=r"ready: dispatcher", ready_timeout_s=_COMMAND_S)
    for where in ([str(mine)], ["--site", str(mine)], ["mine"]):
        assert main(["job", "list", *where, "--connect", endpoint]) == 0
        assert capsys.readouterr().out.splitlines()[-1] == "0 of 0 job(s)"
    due = (datetime.now(UTC) + timedelta(hours=1)).replace(microsecond=0)
    due_text = due.strftime("%Y-%m-%dT%H:%M:%SZ")
    assert main(["job", "submit", str(mine), "--pickup", "RS3", "--dropoff", "CUT-in",
                 "--priority", "8", "--deadline", due_text, "--connect", endpoint]) == 0
    job_id = capsys.readouterr().out.strip()
    assert main(["job", "status", job_id, str(mine), "--connect", endpoint]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"{job_id}  ") and "priority 8" in line
    assert f"due {due_text[:-1]}.000Z" in line and "released 20" in line
    # --json: the reply, its times as ISO 8601 UTC (the wire has site seconds)
    assert main(["job", "status", job_id, str(mine), "--json", "--connect", endpoint]) == 0
    job = json.loads(capsys.readouterr().out)["job"]
    assert job["priority"] == 8 and job["deadline"] == f"{due_text[:-1]}.000Z"
    for name in ("release_time", "created_at", "updated_at"):
        assert datetime.fromisoformat(job[name]).tzinfo is not None, name
    assert all(v.endswith("Z") for v in job["timestamps"].values())
    assert main(["job", "list", "mine", "--json", "--connect", endpoint]) == 0
    assert json.loads(capsys.readouterr().out)["jobs"][0]["deadline"] == job["deadline"]
    # the bundled site's name (the default) is another site: nobody answers for it
    assert main(["job", "list", "--connect", endpoint]) == 1
    assert "fleet/printing-factory/jobs" in _one_line(capsys.readouterr().err)


@pytest.mark.parametrize(("site", "message"), [
    ("no/such/site.yaml", "no/such/site.yaml: no such site file"),
    ("gone.yaml", "gone.yaml: no such site file"),
])
def test_job_refuses_a_missing_site_file(site: str, message: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["job", "list", site]) == 1
    assert _one_line(capsys.readouterr().err) == f"agvfleet job: {message}"


def test_a_closed_pipe_ends_quietly() -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)          # the reader (`| head`) is gone before the first line
    try:
        out = subprocess.run([*AGVFLEET, "acl", "printing-factory", "--manufacturer", "acme",
                              "--agent", "agv01"], stdout=write_end, stderr=subprocess.PIPE,
                             text=True, timeout=_COMMAND_S, check=False)
    finally:
        os.close(write_end)
    assert out.returncode == PIPE_CLOSED
    assert out.stderr == ""


@pytest.mark.parametrize(("argv", "message"), [
    (["sim", "--duration", "ten"], "agvfleet sim: argument --duration: duration 'ten' is not "
                                   "a time"),
    (["sim", "--hours", "1"], "agvfleet sim: --hours is gone: write --duration"),
    (["up", "--duration", "-5"], "agvfleet up: argument --duration: duration '-5' must be a "
                                 "positive time"),
    (["up", "--vendor", "1", "--dispatcher-latency", "100ms"],
     "agvfleet up: --dispatcher-latency is for agvfleet agents over zenoh, not --vendor"),
    (["up", "--dispatcher-latency", "100ms", "--endpoint", "tcp/[::1]:7447"],
     "agvfleet up: --dispatcher-latency: a network fault proxy needs a loopback TCP endpoint "
     "(tcp/127.0.0.1:PORT), got 'tcp/[::1]:7447'"),
    (["bench", "observers", "--rounds", "0"],
     "agvfleet bench: --rounds and --agvs must be at least 1"),
    (["campaign", "--minutes", "5"], "agvfleet: unrecognized arguments: --minutes"),
    (["job", "list", "--limit", "x"], "agvfleet job list: argument --limit: invalid int"),
    (["job", "submit", "--pickup", "RS3", "--dropoff", "CUT-in", "--priority", "11"],
     "agvfleet job: priority: Input should be less than or equal to 10"),
    (["job", "submit", "--pickup", "RS3", "--dropoff", "CUT-in", "--deadline", "soon"],
     "agvfleet job submit: argument --deadline: 'soon' is not a time"),
    (["job", "submit", "--pickup", "RS3", "--dropoff", "CUT-in", "--release",
      "2025-01-01T08:00:00"], "agvfleet job submit: argument --release: '2025-01-01T08:00:00' "
                              "has no time zone"),
    (["job", "submit", "--pickup", "RS3", "--dropoff", "CUT-in", "--release",
      "2023-12-31T23:00:00Z"], "agvfleet job submit: argument --release: "
                               "'2023-12-31T23:00:00Z' is before site time 0"),
    (["nothing"], "agvfleet: argument COMMAND: invalid choice: 'nothing'"),
])
def test_a_refused_option_is_one_line(argv: list[str], message: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 1
    assert _one_line(capsys.readouterr().err).startswith(message)


def _parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Every sub-command's parser (and the job command's actions')."""
    for name, _, _ in COMMANDS:
        top = build_parser(name)
        commands = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
        parser = commands.choices[name]
        yield name, parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                yield from ((f"{name} {k}", p) for k, p in action.choices.items())


@pytest.mark.parametrize(("name", "parser"), list(_parsers()), ids=lambda v: str(v)[:20])
def test_every_help_shows_the_defaults(name: str, parser: argparse.ArgumentParser) -> None:
    formatter = parser._get_formatter()
    assert isinstance(formatter, DefaultsHelpFormatter)
    for action in parser._actions:
        if (action.help == argparse.SUPPRESS or action.default in (None, False)
                or isinstance(action, argparse._HelpAction | argparse._SubParsersAction)):
            continue
        assert action.help, (name, action.dest)      # argparse shows no default without it
        assert "default" in (formatter._get_help_string(action) or ""), (name, action.dest)


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["--version"])
    assert exited.value.code == 0
    assert capsys.readouterr().out.startswith("agvfleet ")


def test_agvs_default_to_the_sites_fleet_up_to_8(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    small = _site_copy(tmp_path, "small", agvs=3)
    assert main(["sim", str(small), "--duration", "10s", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["agvs"] == 3
    assert fleet_size(None, load_site("printing-factory")) == DEFAULT_FLEET_MAX == 8
    assert "(default: all the site has, up to 8)" in _sub_help("sim")


def _sub_help(name: str) -> str:
    top = build_parser(name)
    commands = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return " ".join(commands.choices[name].format_help().split())


def test_an_empty_store_is_a_fresh_one(tmp_path: Path) -> None:
    # an empty store (a dispatcher's, before any job) is a fresh store
    store = tmp_path / "empty.db"
    JobStore(store).close()
    assert main(["sim", "--agvs", "1", "--duration", "5s", "--store", str(store)]) == 0


def test_job_times_are_iso_8601_utc_from_the_site_epoch() -> None:
    from agvfleet.commands.job import _site_time, iso_time

    assert iso_time(0.0) == "2024-01-01T00:00:00.000Z"
    assert iso_time(3725.5) == "2024-01-01T01:02:05.500Z"
    assert _site_time("2024-01-01T00:10:00Z") == 600.0
    assert _site_time("2024-01-01T01:10:00+01:00") == 600.0
    assert _site_time("600") == 600.0
    assert _site_time(iso_time(86400.25)) == 86400.25


def test_an_agent_outside_the_default_fleet_is_refused_in_one_line(
        capsys: pytest.CaptureFixture[str]) -> None:
    # printing-factory has 50 AGVs; without --agvs the fleet is the first 8
    assert main(["agent", "--serial", "agv20"]) == 1
    assert _one_line(capsys.readouterr().err) == (
        "agvfleet agent: 'agv20' is not among the fleet, the site's first 8 AGVs: give --agvs")
