"""Wall time per part of a run, measured by wrapping functions and methods for its duration.

The profilers (``agvfleet bench sim``, :mod:`agvfleet.devtools.step_timing`) replace the
functions they time with timed wrappers for one run and put the originals back after it:

    timer = CallTimer(("fusion", "kernel"))
    with patched([(FusionPlanner, "step", timer.wrapper("fusion")),
                  (dwa_module, "dwa_kernel", timer.wrapper("kernel"))]):
        run()
    timer.spent["kernel"]   # s

A wrapper adds well under a microsecond per call. Only a module attribute that callers look
up at call time (``module.function``, a method) is seen wrapped; a name bound by
``from module import function`` before the run keeps the original.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

__all__ = ["CallTimer", "Patch", "Wrapper", "patched"]

Wrapper = Callable[[Callable[..., Any]], Callable[..., Any]]
"""Makes the timed stand-in of a function from the function."""

Patch = tuple[Any, str, Wrapper]
"""(owner: a class, module or instance; attribute name; the wrapper to install)."""


class CallTimer:
    """Wall time (s) and calls of each part, added up by the wrappers it makes."""

    def __init__(self, parts: Iterable[str]) -> None:
        self.spent: dict[str, float] = dict.fromkeys(parts, 0.0)
        self.calls: dict[str, int] = dict.fromkeys(self.spent, 0)

    def clear(self) -> None:
        """Forget what was measured so far."""
        for part in self.spent:
            self.spent[part] = 0.0
            self.calls[part] = 0

    def timed(self, inner: Callable[..., Any], part: str) -> Callable[..., Any]:
        """``inner``, adding its wall time and one call to ``part`` each time it runs."""
        spent, calls = self.spent, self.calls

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                spent[part] += time.perf_counter() - t0
                calls[part] += 1

        return timed

    def wrapper(self, part: str) -> Wrapper:
        """The :data:`Wrapper` that times a function as ``part``."""
        return lambda inner: self.timed(inner, part)


@contextlib.contextmanager
def patched(patches: Iterable[Patch]) -> Iterator[None]:
    """Replace each ``owner.name`` with ``wrapper(owner.name)`` for the block, in order, and
    restore them afterwards (an attribute set on an instance is deleted again, so that the
    class's shows through as before)."""
    originals: list[tuple[Any, str, Any]] = []
    try:
        for owner, name, wrapper in patches:
            inner = getattr(owner, name)
            # None: the attribute comes from the class (or is set on this instance only now)
            originals.append((owner, name, vars(owner).get(name)))
            setattr(owner, name, wrapper(inner))
        yield
    finally:
        for owner, name, before in reversed(originals):
            if before is None:
                delattr(owner, name)
            else:
                setattr(owner, name, before)
