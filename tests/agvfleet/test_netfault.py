"""The network fault proxy: what passes, what a cut does, what latency does (a lower bound:
a slow machine only makes a round trip longer)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest

from agvfleet.netfault import TcpProxy, router_address


@pytest.fixture
def echo() -> Iterator[tuple[str, int]]:
    """A loopback echo server, as the proxy's target."""
    server = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def serve() -> None:
        server.settimeout(0.05)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            threading.Thread(target=_echo, args=(conn,), daemon=True).start()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield server.getsockname()[:2]
    stop.set()
    thread.join(2.0)
    server.close()


def _echo(conn: socket.socket) -> None:
    with conn:
        while data := conn.recv(4096):
            conn.sendall(data)


def _round_trip(sock: socket.socket, data: bytes) -> bytes:
    sock.sendall(data)
    got = b""
    while len(got) < len(data):
        chunk = sock.recv(4096)
        if not chunk:
            break
        got += chunk
    return got


def test_bytes_pass_in_order_and_latency_delays_each_way(echo: tuple[str, int]) -> None:
    with TcpProxy(echo) as proxy, socket.create_connection(("127.0.0.1", proxy.port),
                                                           timeout=5.0) as sock:
        assert _round_trip(sock, b"abc" * 1000) == b"abc" * 1000
        proxy.latency_s = 0.1
        start = time.monotonic()
        assert _round_trip(sock, b"slow") == b"slow"
        assert time.monotonic() - start >= 0.2      # 0.1 s there and 0.1 s back


def test_a_cut_resets_the_link_and_refuses_until_healed(echo: tuple[str, int]) -> None:
    with TcpProxy(echo) as proxy:
        sock = socket.create_connection(("127.0.0.1", proxy.port), timeout=5.0)
        assert _round_trip(sock, b"x") == b"x"
        proxy.cut()
        with pytest.raises(OSError):
            for _ in range(50):          # a reset shows on a read or on the next write
                if not _round_trip(sock, b"y"):
                    raise ConnectionResetError("closed")
        sock.close()
        with socket.create_connection(("127.0.0.1", proxy.port), timeout=5.0) as cut_off:
            assert cut_off.recv(10) == b""                   # accepted and closed at once
        assert proxy.refused == 1
        proxy.heal()
        with socket.create_connection(("127.0.0.1", proxy.port), timeout=5.0) as again:
            assert _round_trip(again, b"z") == b"z"
        assert proxy.accepted == 2


def test_only_a_loopback_tcp_endpoint_can_be_proxied() -> None:
    assert router_address("tcp/127.0.0.1:7447") == ("127.0.0.1", 7447)
    for bad in ("tcp/10.0.0.1:7447", "udp/127.0.0.1:7447", "tcp/[::1]:7447", "127.0.0.1"):
        with pytest.raises(ValueError, match="loopback TCP endpoint"):
            router_address(bad)
