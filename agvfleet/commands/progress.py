"""What long commands (``sim``, ``campaign``) share: a progress line on a terminal, and Ctrl-C
that ends the work early but still reports it.

    with first_interrupt() as stopped:
        line = ProgressLine.on_terminal(sys.stderr)
        ...work, calling line.show(done_s, total_s, jobs) and checking stopped.is_set()...
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Iterator
from types import FrameType
from typing import TextIO

from agvfleet.commands.durations import format_duration

__all__ = ["ProgressLine", "first_interrupt"]


@contextlib.contextmanager
def first_interrupt() -> Iterator[threading.Event]:
    """An event set by the first SIGINT (Ctrl-C) while the block runs, so that the work can
    stop at its next step and report what it did; a second one raises KeyboardInterrupt
    (stop now, report nothing)."""
    stopped = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stopped            # only the main thread receives signals
        return

    def on_sigint(signum: int, frame: FrameType | None) -> None:
        if stopped.is_set():
            raise KeyboardInterrupt
        stopped.set()

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield stopped
    finally:
        signal.signal(signal.SIGINT, previous)


def _whole(seconds: float) -> str:
    """``seconds`` to the whole second, in the command line's duration syntax."""
    return format_duration(round(seconds)) if seconds >= 0.5 else "0s"


class ProgressLine:
    """One line, rewritten in place: site time done of the total, jobs done, the real-time
    factor (site seconds per wall second) and the wall time left at that pace."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.start = time.perf_counter()
        self.shown = False
        self._last: tuple[float, float, int, str] = (0.0, 0.0, 0, "")

    @classmethod
    def on_terminal(cls, stream: TextIO) -> ProgressLine | None:
        """A progress line on ``stream`` if it is a terminal, else None (a log or a pipe
        gets no carriage returns)."""
        return cls(stream) if stream.isatty() else None

    def show(self, done_s: float, total_s: float, jobs_done: int, note: str = "") -> None:
        """Site time ``done_s`` of ``total_s`` (s), ``jobs_done`` jobs; ``note`` after it."""
        frac = min(done_s / total_s, 1.0) if total_s > 0 else 1.0
        wall = time.perf_counter() - self.start
        rtf = done_s / wall if wall > 0 else 0.0
        left = (total_s - done_s) / rtf if rtf > 0 else math.inf
        bar = "#" * int(20 * frac)
        left_text = _whole(left) if math.isfinite(left) else "?"
        self.stream.write(f"\r[{bar:<20}] {_whole(done_s)} of {_whole(total_s)} site time  "
                          f"{jobs_done} jobs done  {rtf:.1f}x real time  {left_text} left"
                          f"{note}\033[K")
        self.stream.flush()
        self.shown = True
        self._last = (done_s, total_s, jobs_done, note)

    def above(self, text: str) -> None:
        """Print ``text`` on its own line, the progress line below it again."""
        self.stream.write(f"\r\033[K{text}\n")
        if self.shown:
            self.show(*self._last)
        self.stream.flush()

    def close(self) -> None:
        """End the line (the next output starts on its own line)."""
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False
