"""A loopback TCP proxy that makes network faults between real processes: cuts and latency.

Used by ``agvfleet up --dispatcher-latency`` (a slow link between the dispatcher and the
fleet, for a drill) and by the network fault tests. This kernel has no netem, and network
namespaces need privileges a user may lack; a process that connects to its router through
a :class:`TcpProxy` instead of directly sees the same faults a Wi-Fi dropout or a slow link
would give it:

    with TcpProxy(target=("127.0.0.1", router_port)) as proxy:
        start an agent with --connect proxy.endpoint
        proxy.cut()                # every connection reset, new ones refused: a partition
        proxy.heal()               # connections accepted again; the client reconnects
        proxy.latency_s = 0.2      # each chunk forwarded 200 ms after it was read, each way

A cut resets the connections open through the proxy and closes each new one at once
until healed (a peer that retries sees its connection refused, as behind a broken link).
Latency delays every chunk by ``latency_s`` in each direction and keeps their order. Every
thread is a daemon bounded by the proxy's life: :meth:`close` ends them all.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import socket
import threading
import time
from types import TracebackType

from fleet.transport import TransportConfigError, parse_endpoint

__all__ = ["TcpProxy", "router_address"]

_CHUNK = 65536
# How often a blocked thread looks whether the proxy is closing or cut, s.
_POLL_S = 0.05


class _Pipe:
    """One direction of one connection: reads ``src``, writes ``dst`` ``delay()`` later."""

    def __init__(self, src: socket.socket, dst: socket.socket, proxy: TcpProxy) -> None:
        self.src, self.dst, self.proxy = src, dst, proxy
        self._queue: list[tuple[float, int, bytes]] = []
        self._order = itertools.count()
        self._cond = threading.Condition()
        self._eof = False
        threading.Thread(target=self._read, daemon=True, name="proxy-read").start()
        threading.Thread(target=self._write, daemon=True, name="proxy-write").start()

    def _read(self) -> None:
        # blocking: a cut or close shuts the socket down, which ends the recv
        while not self.proxy.closing:
            try:
                data = self.src.recv(_CHUNK)
            except OSError:
                break
            if not data:
                break
            due = time.monotonic() + self.proxy.latency_s
            with self._cond:
                heapq.heappush(self._queue, (due, next(self._order), data))
                self._cond.notify()
        with self._cond:
            self._eof = True
            self._cond.notify()

    def _write(self) -> None:
        while not self.proxy.closing:
            with self._cond:
                if not self._queue:
                    if self._eof:
                        break
                    self._cond.wait(_POLL_S)
                    continue
                due, _, data = self._queue[0]
                wait = due - time.monotonic()
                if wait > 0:
                    self._cond.wait(min(wait, _POLL_S))
                    continue
                heapq.heappop(self._queue)
            try:
                self.dst.sendall(data)
            except OSError:
                break
        _close(self.dst)
        _close(self.src)


def router_address(endpoint: str) -> tuple[str, int]:
    """(host, port) of a loopback TCP zenoh endpoint ``tcp/127.0.0.1:PORT``; ValueError for
    any other kind (the proxy itself listens on 127.0.0.1, so IPv4 only)."""
    try:
        parsed = parse_endpoint(endpoint)
    except TransportConfigError:
        parsed = None
    if parsed is None or parsed.protocol != "tcp" or parsed.host is None or \
            parsed.port is None or not parsed.is_loopback or ":" in parsed.host or \
            parsed.host == "localhost":
        raise ValueError(f"a network fault proxy needs a loopback TCP endpoint "
                         f"(tcp/127.0.0.1:PORT), got {endpoint!r}")
    return parsed.host, parsed.port


def _close(sock: socket.socket) -> None:
    with contextlib.suppress(OSError):
        sock.shutdown(socket.SHUT_RDWR)
    with contextlib.suppress(OSError):
        sock.close()


class TcpProxy:
    """Listens on a free port of 127.0.0.1 and forwards each connection to ``target``."""

    def __init__(self, target: tuple[str, int], *, latency_s: float = 0.0) -> None:
        self.target = target
        self.latency_s = latency_s
        self.closing = False
        self._cut = False
        self._lock = threading.Lock()
        self._open: list[socket.socket] = []
        self.accepted = 0
        self.refused = 0
        self._server = socket.create_server(("127.0.0.1", 0))
        self._server.settimeout(_POLL_S)
        self.port: int = self._server.getsockname()[1]
        self._thread = threading.Thread(target=self._accept, daemon=True, name="proxy-accept")
        self._thread.start()

    @property
    def endpoint(self) -> str:
        """The zenoh endpoint a process connects to instead of the target."""
        return f"tcp/127.0.0.1:{self.port}"

    @property
    def is_cut(self) -> bool:
        return self._cut

    def cut(self) -> None:
        """Reset every connection through the proxy and refuse new ones until :meth:`heal`."""
        with self._lock:
            self._cut = True
            open_now, self._open = self._open, []
        for sock in open_now:
            # SO_LINGER 0: the peer gets a reset at once, as a link that breaks mid-stream
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\0\0\0\0\0\0\0")
            _close(sock)

    def heal(self) -> None:
        """Accept and forward connections again."""
        with self._lock:
            self._cut = False

    def _accept(self) -> None:
        while not self.closing:
            try:
                client, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with self._lock:
                cut = self._cut
            if cut:
                self.refused += 1
                _close(client)
                continue
            try:
                upstream = socket.create_connection(self.target, timeout=5.0)
            except OSError:
                _close(client)
                continue
            upstream.settimeout(None)
            client.settimeout(None)
            for sock in (client, upstream):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._open += [client, upstream]
                self.accepted += 1
            _Pipe(client, upstream, self)
            _Pipe(upstream, client, self)

    def close(self) -> None:
        """Stop accepting and end every connection and thread."""
        self.closing = True
        self.cut()
        _close(self._server)
        self._thread.join(timeout=2.0)

    def __enter__(self) -> TcpProxy:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
