"""A node process's life: a stop event set by SIGINT or SIGTERM, and the session it opens.

    with stop_on_signals("agent") as stop:
        with node_session(connect=["tcp/127.0.0.1:7447"], config_file=None, name="agent") as s:
            node.run(s, stop)

The first signal asks the node to stop (it finishes its period, says OFFLINE, undeclares its
token, closes its session); a second one while it stops is logged and ignored, so that a
supervisor's SIGTERM after Ctrl-C does not cut the goodbye short.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator, Sequence
from types import FrameType

import zenoh

from fleet.transport import (
    DEFAULT_CONNECT_TIMEOUT_S,
    DEFAULT_ENDPOINT,
    load_config_file,
    make_config,
    open_session,
    wait_for_router,
)

__all__ = ["node_config", "node_session", "stop_on_signals"]

log = logging.getLogger(__name__)

# How long a node waits for its router before giving up, s.
ROUTER_WAIT_S = 10.0


@contextlib.contextmanager
def stop_on_signals(name: str) -> Iterator[threading.Event]:
    """An event set by the first SIGINT or SIGTERM while the block runs."""
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if stop.is_set():
            log.info("%s: %s again; still stopping", name, signal.Signals(signum).name)
            return
        log.info("%s: stopping on %s", name, signal.Signals(signum).name)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def node_config(*, connect: Sequence[str] | None, config_file: str | None,
                allow_remote: bool = False,
                connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> zenoh.Config:
    """A client configuration: the json5 file (``deploy/*.json5``) if given, else the default
    one; ``connect`` replaces the endpoints (default ``tcp/127.0.0.1:7447``).
    ``connect_timeout_s``: how long opening waits for the router, s (the file's own setting
    when a file is given)."""
    if config_file:
        return load_config_file(config_file, connect=connect, allow_remote=allow_remote)
    return make_config(connect=list(connect) if connect else [DEFAULT_ENDPOINT],
                       allow_remote=allow_remote, connect_timeout_s=connect_timeout_s)


@contextlib.contextmanager
def node_session(*, connect: Sequence[str] | None, config_file: str | None, name: str,
                 allow_remote: bool = False,
                 connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> Iterator[zenoh.Session]:
    """A zenoh client session connected to its router (waited for, bounded);
    ``connect_timeout_s`` bounds reaching the router, s (see :func:`node_config`)."""
    config = node_config(connect=connect, config_file=config_file, allow_remote=allow_remote,
                         connect_timeout_s=connect_timeout_s)
    with open_session(config, name=name) as session:
        wait_for_router(session, timeout_s=ROUTER_WAIT_S)
        yield session
