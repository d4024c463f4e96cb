"""Start agvfleet processes, wait until each is ready, and stop them all, in order.

    with Launcher(log_dir) as launcher:
        router = launcher.start("router", ["router", "--listen", endpoint],
                                ready="ready: zenoh router")
        ...
    # every process is stopped on leaving the block: SIGTERM, then SIGKILL after a bound

Each process runs ``agvfleet ARGS`` with this interpreter, in a process group of
its own (so that a Ctrl-C at the terminal reaches only the launcher, which stops the others
in order: the last started first), dies with the launcher (PR_SET_PDEATHSIG on Linux), and
writes stdout and stderr to ``log_dir/NAME.log``. Every wait is bounded.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO

__all__ = ["AGVFLEET", "LaunchError", "Launched", "Launcher", "free_endpoint", "free_port",
           "popen_in_own_group"]

# Bound between SIGTERM and SIGKILL, s.
STOP_TIMEOUT_S = 10.0
_POLL_S = 0.05
_PR_SET_PDEATHSIG = 1
# ``agvfleet`` with this interpreter. Not ``-m agvfleet.cli``: that runs the module as __main__,
# whose UserError is another class than the one the commands raise.
AGVFLEET = (sys.executable, "-c", "import sys; from agvfleet.cli import main; sys.exit(main())")


class LaunchError(RuntimeError):
    """A process exited early or did not become ready; the message holds its log's tail."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
    return port


def free_endpoint() -> str:
    """A TCP endpoint on 127.0.0.1 that nothing listens on now."""
    return f"tcp/127.0.0.1:{free_port()}"


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def popen_in_own_group(argv: Sequence[str], log_file: IO[bytes], *,
                       env: dict[str, str] | None = None,
                       cwd: Path | None = None) -> subprocess.Popen[bytes]:
    """Start ``argv`` in a process group of its own, dying with this process, stdin closed,
    stdout and stderr to ``log_file``, unbuffered Python output, ``env`` over ours."""
    return subprocess.Popen(list(argv), cwd=cwd, stdin=subprocess.DEVNULL, stdout=log_file,
                            stderr=subprocess.STDOUT,
                            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
                            process_group=0, preexec_fn=_die_with_parent)


@dataclass
class Launched:
    """One started process."""

    name: str
    argv: list[str]
    log_path: Path
    popen: subprocess.Popen[bytes]
    log_file: IO[bytes]

    @property
    def running(self) -> bool:
        return self.popen.poll() is None

    def log_text(self) -> str:
        """Everything it wrote so far."""
        try:
            return self.log_path.read_text(encoding="utf-8", errors="replace")
        except FileNotFoundError:
            return ""

    def tail(self, lines: int = 20) -> str:
        """A header and the last lines of its log."""
        status = "running" if self.running else f"exit status {self.popen.returncode}"
        body = "\n".join(self.log_text().splitlines()[-lines:])
        return f"--- {self.name} ({status}), log {self.log_path}:\n{body}"

    def wait_ready(self, pattern: str, *, timeout_s: float) -> None:
        """Wait until its log matches ``pattern``; LaunchError if it exits or the bound runs
        out first."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while not regex.search(self.log_text()):
            if not self.running:
                if regex.search(self.log_text()):
                    return
                raise LaunchError(f"{self.name} exited before it was ready\n{self.tail()}")
            if time.monotonic() >= deadline:
                raise LaunchError(f"{self.name} was not ready within {timeout_s:g} s\n"
                                  f"{self.tail()}")
            time.sleep(_POLL_S)

    def signal(self, signum: int) -> None:
        """Send ``signum`` to its process group."""
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.popen.pid, signum)

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> int:
        """SIGTERM, then SIGKILL after ``timeout_s``; its exit status. No process of its
        group outlives this (a child it left is killed)."""
        if self.running:
            self.signal(signal.SIGCONT)      # a stopped process cannot handle SIGTERM
            self.signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.popen.wait(timeout_s)
        self.signal(signal.SIGKILL)
        self.log_file.close()
        return self.popen.returncode


class Launcher:
    """The processes of one ``agvfleet up`` (see the module docstring)."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = Path(log_dir)
        self.processes: list[Launched] = []

    def start(self, name: str, args: Sequence[str], *, ready: str | None = None,
              ready_timeout_s: float = 60.0, env: dict[str, str] | None = None) -> Launched:
        """Start ``agvfleet ARGS`` as ``name``; wait for ``ready`` in its log if given."""
        return self.start_program(name, [*AGVFLEET, *args], ready=ready,
                                  ready_timeout_s=ready_timeout_s, env=env)

    def start_program(self, name: str, argv: Sequence[str], *, ready: str | None = None,
                      ready_timeout_s: float = 60.0,
                      env: dict[str, str] | None = None) -> Launched:
        """Start any program ``argv`` as ``name``, as :meth:`start` does ``agvfleet``."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}.log"
        log_file = log_path.open("wb")
        command = list(argv)
        popen = popen_in_own_group(command, log_file, env=env)
        launched = Launched(name, command, log_path, popen, log_file)
        self.processes.append(launched)
        if ready is not None:
            launched.wait_ready(ready, timeout_s=ready_timeout_s)
        return launched

    def failed(self) -> list[Launched]:
        """The processes that exited with a non-zero status."""
        return [p for p in self.processes if not p.running and p.popen.returncode != 0]

    def stop_all(self) -> None:
        """Stop every process, the last started first."""
        for launched in reversed(self.processes):
            launched.stop()

    def __enter__(self) -> Launcher:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop_all()
