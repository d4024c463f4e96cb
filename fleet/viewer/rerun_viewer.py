"""Start the Rerun viewer that ships in the rerun-sdk wheel, on loopback only.

The SDK's own servers (``rr.serve_grpc``, ``rr.serve_web_viewer``, ``rr.spawn``)
listen on every interface (0.0.0.0); the ``rerun`` binary takes ``--bind``, so
this module runs the binary itself:

- :func:`spawn_native`: the desktop viewer (needs DISPLAY or WAYLAND_DISPLAY),
  with its SDK port on 127.0.0.1.
- :func:`serve_web`: the web viewer over HTTP plus its gRPC proxy, both on
  127.0.0.1; open :attr:`ViewerProcess.web_url` in a browser.

Either can open .rrd files, or be fed live by a recorder:
``FleetRecorder(connect=viewer.grpc_url, ...)``; :func:`open_live_viewer` does
both for the zenoh bridge and ``agvfleet sim --record``.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from urllib.parse import quote

from fleet.viewer.errors import ViewerError
from fleet.viewer.rerun_log import FleetRecorder, RecorderConfig

__all__ = [
    "LOOPBACK",
    "ViewerProcess",
    "free_port",
    "has_display",
    "open_live_viewer",
    "rerun_binary",
    "serve_web",
    "spawn_native",
]

LOOPBACK = "127.0.0.1"
_START_TIMEOUT_S = 30.0


def has_display(env: Mapping[str, str] | None = None) -> bool:
    """Whether a desktop session is there for the native viewer (X11 or Wayland)."""
    env = os.environ if env is None else env
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def rerun_binary() -> Path:
    """The ``rerun`` executable shipped in the rerun-sdk wheel (``rerun_cli`` package)."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        candidate = Path(spec.origin).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if candidate.is_file():
            return candidate
    found = shutil.which("rerun")
    if found is None:
        raise ViewerError("the rerun viewer binary was not found: is rerun-sdk installed?")
    return Path(found)


def free_port(host: str = LOOPBACK) -> int:
    """A TCP port free on ``host`` now (the OS picks it; it may be taken again later)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@dataclass
class ViewerProcess:
    """A ``rerun`` process this program started; stop it with :meth:`stop` or ``with``."""

    process: subprocess.Popen[bytes]
    grpc_url: str
    web_url: str | None = None

    def __enter__(self) -> ViewerProcess:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def wait(self) -> int:
        """Wait until the viewer exits (a user closing its window); its exit status."""
        return self.process.wait()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Terminate the viewer and wait for it; kill it if it does not go."""
        if self.process.poll() is not None:
            return
        self.process.terminate()
        try:
            self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=timeout_s)


def serve_web(rrd_files: Sequence[Path] = (), *, grpc_port: int | None = None,
              web_port: int | None = None, host: str = LOOPBACK) -> ViewerProcess:
    """Serve the web viewer and its gRPC proxy on ``host``, loading ``rrd_files`` into it."""
    grpc_port = grpc_port or free_port(host)
    web_port = web_port or free_port(host)
    files = _existing(rrd_files)
    command = [str(rerun_binary()), "--bind", host, "--serve-web", "--port", str(grpc_port),
               "--web-viewer-port", str(web_port), *files]
    grpc_url = f"rerun+http://{host}:{grpc_port}/proxy"
    process = _start(command, [(host, grpc_port), (host, web_port)])
    web_url = f"http://{host}:{web_port}/?url={quote(grpc_url, safe='')}"
    return ViewerProcess(process, grpc_url, web_url)


def spawn_native(rrd_files: Sequence[Path] = (), *, port: int | None = None,
                 host: str = LOOPBACK, env: Mapping[str, str] | None = None) -> ViewerProcess:
    """Start the desktop viewer, its SDK port on ``host``, opening ``rrd_files``."""
    if not has_display(env):
        raise ViewerError("no display (DISPLAY / WAYLAND_DISPLAY unset): use the web viewer")
    port = port or free_port(host)
    command = [str(rerun_binary()), "--bind", host, "--port", str(port), *_existing(rrd_files)]
    process = _start(command, [(host, port)], env)
    return ViewerProcess(process, f"rerun+http://{host}:{port}/proxy")


def open_live_viewer(*, recording_id: str, save: Path | None = None, web: bool | None = None,
                     config: RecorderConfig | None = None, name: str | None = None,
                     port: int | None = None, web_port: int | None = None,
                     ) -> tuple[FleetRecorder, ViewerProcess]:
    """A recorder streaming to a viewer started here (native if a display exists, else web).

    ``web`` forces the choice; ``save`` also writes the stream to an .rrd file; ``port`` and
    ``web_port`` are the viewer's (default: free ones). The
    caller closes the recorder first, then stops the viewer (or waits for it).
    Example (the zenoh bridge)::

        recorder, viewer = open_live_viewer(recording_id=rid, save=Path("live.rrd"))
        with viewer, recorder:
            print(viewer.web_url or "native viewer started")
            ...  # recorder.log_site(site); recorder.log_frame(frame) per message
    """
    use_web = (not has_display()) if web is None else web
    viewer = (serve_web(grpc_port=port, web_port=web_port) if use_web
              else spawn_native(port=port))
    try:
        recorder = FleetRecorder(recording_id=recording_id, save=save, connect=viewer.grpc_url,
                                 config=config or RecorderConfig.for_live_viewer(), name=name)
    except BaseException:
        viewer.stop()
        raise
    return recorder, viewer


def _existing(files: Sequence[Path]) -> list[str]:
    for f in files:
        if not Path(f).is_file():
            raise ViewerError(f"{f}: no such recording file")
    return [str(f) for f in files]


def _start(command: list[str], ports: list[tuple[str, int]],
           env: Mapping[str, str] | None = None) -> subprocess.Popen[bytes]:
    """Run ``command`` and wait (bounded) until every (host, port) accepts connections."""
    # The viewer's own log goes to an unnamed temporary file, read only if it fails to start.
    with tempfile.TemporaryFile() as log:
        # The child keeps its own descriptor of the file after ours is closed.
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                   env=None if env is None else dict(env))
        deadline = time.monotonic() + _START_TIMEOUT_S
        waiting = list(ports)
        while waiting:
            if process.poll() is not None:
                log.seek(0)
                tail = " ".join(log.read().decode(errors="replace").strip().splitlines()[-3:])
                raise ViewerError(
                    f"the rerun viewer exited with status {process.returncode}: {tail}")
            if time.monotonic() > deadline:
                process.kill()
                process.wait()
                raise ViewerError(f"the rerun viewer did not listen on {waiting} within "
                                  f"{_START_TIMEOUT_S:.0f} s")
            if _accepts(*waiting[0]):
                waiting.pop(0)
            else:
                time.sleep(0.05)
    return process


def _accepts(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((host, port)) == 0
