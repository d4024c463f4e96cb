"""The viewer plumbing: real `rerun` processes, bound to loopback only, fed files or live rows."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import urllib.request
from collections.abc import Iterable
from pathlib import Path

import psutil
import pytest

from agvfleet.cli import main
from agvfleet.commands.viewer import run_live
from fleet.telemetry.frames import SiteView, TelemetryFrame
from fleet.viewer.entities import recording_id_for
from fleet.viewer.errors import ViewerError
from fleet.viewer.rerun_log import FleetRecorder
from fleet.viewer.rerun_viewer import (
    has_display,
    rerun_binary,
    serve_web,
    spawn_native,
)
from fleet.viewer.rrd_read import read_rrd
from tests.fleet.viewer.helpers import agv_xy, small_frames, small_site

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("viewer") / "small.rrd"
    with FleetRecorder(save=path, recording_id="viewer-test") as rec:
        rec.log_site(small_site())
        for frame in small_frames(5):
            rec.log_frame(frame)
    return path


def listening(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket the process listens on."""
    return sorted((c.laddr.ip, c.laddr.port) for c in psutil.Process(pid).net_connections("tcp")
                  if c.status == psutil.CONN_LISTEN)


def test_has_display() -> None:
    assert has_display({"DISPLAY": ":0"})
    assert has_display({"WAYLAND_DISPLAY": "wayland-0"})
    assert not has_display({"DISPLAY": ""})
    assert not has_display({})


def test_the_wheel_ships_the_viewer_binary() -> None:
    binary = rerun_binary()
    assert os.access(binary, os.X_OK)
    out = subprocess.run([str(binary), "--version"], capture_output=True, text=True, timeout=60,
                         check=True).stdout
    assert "0.41" in out


def test_web_viewer_serves_on_loopback_only(rrd: Path) -> None:
    with serve_web([rrd]) as viewer:
        sockets = listening(viewer.process.pid)
        assert len(sockets) >= 2
        assert {ip for ip, _port in sockets} == {"127.0.0.1"}
        assert viewer.web_url is not None and viewer.web_url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(viewer.web_url.split("?")[0], timeout=30) as page:
            assert page.status == 200
            assert b"<html" in page.read().lower()
        assert viewer.grpc_url.startswith("rerun+http://127.0.0.1:")
    assert viewer.process.poll() is not None


def test_native_viewer_needs_a_display(rrd: Path) -> None:
    with pytest.raises(ViewerError, match="no display"):
        spawn_native([rrd], env={"PATH": os.environ.get("PATH", "")})


def test_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ViewerError, match="no such recording file"):
        serve_web([tmp_path / "nope.rrd"])


def test_live_stream_to_a_web_viewer_and_a_file(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    saved = tmp_path / "live.rrd"
    items: Iterable[SiteView | TelemetryFrame] = [small_site(), *small_frames(12)]
    assert run_live(items, recording_id=recording_id_for(3, "live"), save=saved, web=True,
                    wait=False) == 0
    out = capsys.readouterr().out
    assert "web viewer: http://127.0.0.1:" in out
    got = read_rrd(saved)
    assert got.recording_id == recording_id_for(3, "live")
    assert got.agv_positions(11)["agv_1"][0] == pytest.approx(agv_xy(1, 11)[0], abs=1e-5)
    assert got.row_count("world/agvs/footprint") == 12


@pytest.mark.parametrize(("argv", "message"), [
    (["viewer", "--save", "x.rrd", "--duration", "-1"],
     "argument --duration: duration '-1' must be a positive time"),
    (["viewer", "--save", "x.rrd", "--period", "0"],
     "argument --period: duration '0' must be a positive time"),
    (["viewer", "--save", "/no/such/dir/live.rrd"], "--save /no/such/dir/live.rrd: its directory"),
    (["viewer", "no-such-site", "--save", "x.rrd"], "no-such-site"),
    (["viewer", "--rrd", "/no/such.rrd", "--web"], "no such recording file"),
    (["viewer", "--rrd", "x.rrd", "--demo", "--web"], "--demo and --save are for live streams"),
])
def test_command_errors(argv: list[str], message: str,
                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 1
    assert message in capsys.readouterr().err


def test_native_flag_without_display(monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["viewer", "--rrd", "x.rrd", "--native"]) == 1
    assert "--native needs a display" in capsys.readouterr().err


def test_command_serves_a_recording_and_stops_its_viewer(rrd: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in {"DISPLAY", "WAYLAND_DISPLAY"}}
    with subprocess.Popen([sys.executable, "-m", "agvfleet.cli", "viewer", "--rrd", str(rrd)],
                          cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as proc:
        # A bound on the whole test: kill the command if it never prints its URL.
        guard = threading.Timer(120.0, proc.kill)
        guard.start()
        try:
            line = proc.stdout.readline() if proc.stdout else ""
            assert line.startswith("web viewer: http://127.0.0.1:"), line
            children = psutil.Process(proc.pid).children()
            assert len(children) == 1
            viewer = children[0]
            assert {ip for ip, _port in listening(viewer.pid)} == {"127.0.0.1"}
            with urllib.request.urlopen(line.split()[-1].split("?")[0], timeout=30) as page:
                assert page.status == 200
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=60) == 130
            assert "interrupted" in (proc.stderr.read() if proc.stderr else "")
            viewer.wait(timeout=30)
            assert not viewer.is_running()
        finally:
            guard.cancel()
            if proc.poll() is None:
                proc.kill()
