"""Real processes for integration tests: start, wait until ready, stop, and keep their logs.

A :class:`ManagedProcess` is a :class:`agvfleet.launch.Launched` (its own process group, dies
with the test process, stdout and stderr to one log file, stopped with SIGTERM, then SIGKILL
after a bound, no child left behind) with what tests need besides: the match a wait found,
a hard kill, and a failure message with the log. All waits are bounded.
"""

from __future__ import annotations

import re
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from agvfleet.launch import STOP_TIMEOUT_S, Launched, free_port, popen_in_own_group

__all__ = [
    "READY_TIMEOUT_S",
    "ROOT",
    "STOP_TIMEOUT_S",
    "ManagedProcess",
    "ProcessFailedError",
    "ProcessPool",
    "free_port",
]

ROOT = Path(__file__).resolve().parents[2]
# Bound on a process becoming ready, s: interpreter start and imports on a loaded 2-core box.
READY_TIMEOUT_S = 30.0
_POLL_S = 0.02


class ProcessFailedError(AssertionError):
    """A test process exited or did not log what was awaited; the message holds its log."""


class ManagedProcess(Launched):
    """One started process and its log file."""

    @property
    def pid(self) -> int:
        return self.popen.pid

    def describe(self, tail_lines: int = 60) -> str:
        """A header and the last lines of the log, for failure messages."""
        lines = self.log_text().splitlines()[-tail_lines:]
        status = "running" if self.running else f"exit status {self.popen.returncode}"
        header = f"--- {self.name} (pid {self.pid}, {status}): {' '.join(self.argv)}"
        return "\n".join([header, *lines])

    def wait_for_log(self, pattern: str, *, timeout_s: float, start: int = 0) -> re.Match[str]:
        """Wait until the log (from character ``start`` on) matches ``pattern``."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while True:
            match = regex.search(self.log_text(), start)
            if match:
                return match
            if not self.running:
                # One last read: the line may have been written just before exit.
                match = regex.search(self.log_text(), start)
                if match:
                    return match
                raise ProcessFailedError(f"exited before logging /{pattern}/\n{self.describe()}")
            if time.monotonic() >= deadline:
                raise ProcessFailedError(
                    f"did not log /{pattern}/ within {timeout_s:g} s\n{self.describe()}"
                )
            time.sleep(_POLL_S)

    def kill(self) -> int:
        """SIGKILL the process group and reap it; returns the exit status."""
        self.signal(signal.SIGKILL)
        return self.popen.wait(STOP_TIMEOUT_S)


class ProcessPool:
    """The processes of one test; :meth:`stop_all` ends every one of them."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.processes: list[ManagedProcess] = []

    def start(
        self,
        name: str,
        argv: Sequence[str],
        *,
        ready: str | None = None,
        ready_timeout_s: float = READY_TIMEOUT_S,
        env: dict[str, str] | None = None,
    ) -> ManagedProcess:
        """Start ``argv`` (from the repository root); wait for ``ready`` in its log if given."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{name}-{len(self.processes)}.log"
        log_file = log_path.open("wb")
        popen = popen_in_own_group(argv, log_file, env=env, cwd=ROOT)
        process = ManagedProcess(name, list(argv), log_path, popen, log_file)
        self.processes.append(process)
        if ready is not None:
            process.wait_for_log(ready, timeout_s=ready_timeout_s)
        return process

    def start_python(
        self, name: str, module: str, *args: str, ready: str | None = None,
        ready_timeout_s: float = READY_TIMEOUT_S,
    ) -> ManagedProcess:
        """Start ``python -m module args`` with this interpreter."""
        return self.start(
            name, [sys.executable, "-m", module, *args], ready=ready,
            ready_timeout_s=ready_timeout_s,
        )

    def start_router(self, endpoint: str, *extra: str) -> ManagedProcess:
        """``agvfleet router --listen endpoint``, once it logs that it is ready."""
        return self.start_python(
            "router", "agvfleet.cli", "router", "--listen", endpoint, *extra,
            ready=r"ready: zenoh router",
        )

    def stop_all(self) -> None:
        """Stop every process, last started first."""
        for process in reversed(self.processes):
            process.stop()

    def report(self) -> str:
        """Every process's header and log tail."""
        return "\n".join(process.describe() for process in self.processes)
