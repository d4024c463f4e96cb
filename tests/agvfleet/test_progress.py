"""``sim`` and ``campaign`` on a terminal: a progress line on stderr, and Ctrl-C that ends the
work and prints what was done, marked partial, with exit status 130. Each runs as a real
process whose stderr is a pseudo-terminal; Ctrl-C is SIGINT to its process group, as a
terminal sends it."""

from __future__ import annotations

import json
import os
import pty
import select
import signal
import subprocess
import time
from pathlib import Path

import pytest

from agvfleet.cli import INTERRUPTED
from agvfleet.launch import AGVFLEET

# Bounds, wall s: the first progress line (interpreter start, imports, a simulated minute on
# two busy cores), and the process's end after Ctrl-C.
_FIRST_LINE_S = 240.0
_END_S = 120.0


class _Terminal:
    """A pseudo-terminal for a child's stderr, and what the child wrote to it."""

    def __init__(self) -> None:
        self.master, self.slave = pty.openpty()
        self.text = ""

    def read_until(self, *words: str, timeout_s: float) -> bool:
        """Read until every word has appeared (True) or ``timeout_s`` passed (False)."""
        deadline = time.monotonic() + timeout_s
        while not all(w in self.text for w in words):
            left = deadline - time.monotonic()
            if left <= 0 or not self._read(left):
                return all(w in self.text for w in words)
        return True

    def drain(self) -> str:
        """What is left to read once the child has ended."""
        while self._read(0.5):
            pass
        return self.text

    def _read(self, timeout_s: float) -> bool:
        ready, _, _ = select.select([self.master], [], [], min(timeout_s, 1.0))
        if not ready:
            return timeout_s > 1.0          # nothing yet, but time is left
        try:
            chunk = os.read(self.master, 4096)
        except OSError:                     # EIO: the child closed its side
            return False
        self.text += chunk.decode(errors="replace")
        return bool(chunk)

    def close(self) -> None:
        os.close(self.master)


def _start(argv: list[str], term: _Terminal, cwd: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([*AGVFLEET, *argv], stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=term.slave, text=True, cwd=cwd,
                            start_new_session=True)
    os.close(term.slave)
    return proc


def _ctrl_c(proc: subprocess.Popen[str]) -> str:
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=_END_S)
    return out


@pytest.fixture
def term() -> _Terminal:
    return _Terminal()


def test_sim_shows_progress_and_ctrl_c_prints_the_kpis_so_far(term: _Terminal,
                                                              tmp_path: Path) -> None:
    proc = _start(["sim", "--agvs", "2", "--duration", "8h", "--json"], term, tmp_path)
    try:
        assert term.read_until("site time", "jobs done", "x real time", " left",
                               timeout_s=_FIRST_LINE_S), term.text
        assert "of 8h site time" in term.text
        out = _ctrl_c(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(_END_S)
    assert proc.returncode == INTERRUPTED
    kpis = json.loads(out)
    assert kpis["partial"] is True
    assert 60.0 <= kpis["sim_seconds"] < 8 * 3600.0
    assert "trajectory_digest" in kpis
    text = term.drain()
    assert "agvfleet sim: interrupted at " in text and "the KPIs so far (partial)" in text
    assert "Traceback" not in text
    term.close()


def test_sim_without_a_terminal_writes_no_progress(tmp_path: Path) -> None:
    out = subprocess.run([*AGVFLEET, "sim", "--agvs", "1", "--duration", "2m"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=_END_S * 2,
                         check=False)
    assert out.returncode == 0
    assert out.stderr == ""
    assert "PARTIAL" not in out.stdout and "every job accounted for" in out.stdout


def test_campaign_shows_progress_and_ctrl_c_prints_the_shifts_finished(
        term: _Terminal, tmp_path: Path) -> None:
    folder = tmp_path / "camp"
    # one worker, two shifts of 30 simulated minutes: Ctrl-C comes as the first is written,
    # while the second has just begun
    proc = _start(["campaign", "--sizes", "1", "--seeds", "1-2", "--duration", "30m",
                   "--workers", "1", "--out", str(folder)], term, tmp_path)
    try:
        assert term.read_until("1/2 shifts", timeout_s=_FIRST_LINE_S), term.text
        out = _ctrl_c(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(_END_S)
    text = term.drain()
    term.close()
    assert proc.returncode == INTERRUPTED, text
    assert "30m of 1h site time" in text and "jobs done" in text and "x real time" in text
    assert "agvfleet campaign: interrupted: 1 of 2 shifts finished; kept in" in text
    assert "Traceback" not in text
    table = out.splitlines()
    assert table[0].startswith("printing-factory, 30m shifts")
    assert table[2].split()[:2] == ["1", "1"]      # fleet size 1, one shift
    assert len(list(folder.glob("*.json"))) == 1
