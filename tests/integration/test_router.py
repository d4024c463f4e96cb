"""The router process: clients meet through it (pub/sub, queries, liveliness), it stops
cleanly, a lost client's token disappears (a killed one's at once, a hung one's when its lease
runs out), and clients reconnect by themselves after the router restarts."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Mapping

import pydantic
import pytest
import zenoh

from fleet.transport import (
    BadRequestError,
    LivelinessWatch,
    RemoteError,
    make_config,
    open_session,
    publish_json,
    query_json,
    serve_json,
    subscribe_json,
    wait_for_queryable,
    wait_for_router,
    wait_for_subscriber,
    wait_until,
)
from tests.integration.procs import ManagedProcess, ProcessPool

# Bound of waits for things that happen at once on loopback, s.
PROMPT_S = 5.0
# Bound of the wait for a lost token, s: a hang guard, well above the 2 s lease a hung
# client's token outlives.
LOSS_WAIT_S = 30.0
TOKEN = "uagv/v2/acme/agv-001/connection"


class Ping(pydantic.BaseModel):
    n: int


class Pong(pydantic.BaseModel):
    n: int
    by: str


def _client(endpoint: str) -> contextlib.AbstractContextManager[zenoh.Session]:
    return open_session(make_config(connect=[endpoint], connect_timeout_s=PROMPT_S), name="test")


def test_clients_exchange_messages_and_queries_through_the_router(
    procs: ProcessPool, endpoint: str
) -> None:
    procs.start_router(endpoint)
    got: list[tuple[str, Ping]] = []
    arrived = threading.Event()

    def on_ping(key: str, ping: Ping) -> None:
        got.append((key, ping))
        arrived.set()

    def answer(key: str, ping: Ping | None, parameters: Mapping[str, str]) -> Pong:
        assert ping is not None
        if ping.n < 0:
            raise BadRequestError(f"n must not be negative, got {ping.n}")
        return Pong(n=ping.n + 1, by="b")

    with (
        _client(endpoint) as a,
        _client(endpoint) as b,
        subscribe_json(b, "test/ping/*", Ping, on_ping, name="b"),
        serve_json(b, "test/echo", Ping, answer, name="b"),
    ):
        wait_for_subscriber(a, "test/ping/1", timeout_s=PROMPT_S)
        publish_json(a, "test/ping/1", Ping(n=7))
        assert arrived.wait(PROMPT_S)
        assert got == [("test/ping/1", Ping(n=7))]

        wait_for_queryable(a, "test/echo", timeout_s=PROMPT_S)
        assert query_json(a, "test/echo", Pong, request=Ping(n=1)) == Pong(n=2, by="b")
        with pytest.raises(RemoteError, match="n must not be negative, got -1"):
            query_json(a, "test/echo", Pong, request=Ping(n=-1))


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_router_stops_cleanly_on_a_signal(procs: ProcessPool, endpoint: str, signum: int) -> None:
    router = procs.start_router(endpoint)
    with _client(endpoint) as session:
        wait_for_router(session, timeout_s=PROMPT_S)
    mark = len(router.log_text())
    router.popen.send_signal(signum)
    assert router.popen.wait(PROMPT_S) == 0
    router.wait_for_log(r"stopped", timeout_s=PROMPT_S, start=mark)
    assert f"stopping on {signal.Signals(signum).name}" in router.log_text()


def test_router_refuses_a_port_in_use(procs: ProcessPool, endpoint: str) -> None:
    procs.start_router(endpoint)
    second = procs.start_python("router", "agvfleet.cli", "router", "--listen", endpoint)
    assert second.popen.wait(PROMPT_S * 2) == 1
    assert f"could not start (listening on {endpoint})" in second.log_text()
    assert "Address already in use" in second.log_text()


def test_router_refuses_a_network_address(procs: ProcessPool) -> None:
    router = procs.start_python("router", "agvfleet.cli", "router", "--listen", "tcp/0.0.0.0:7447")
    assert router.popen.wait(PROMPT_S * 2) == 1
    assert "'tcp/0.0.0.0:7447' is not a loopback address" in router.log_text()


def _start_holder(procs: ProcessPool, endpoint: str) -> ManagedProcess:
    return procs.start_python(
        "holder", "tests.integration.holder", "--connect", endpoint, "--token", TOKEN,
        ready=r"ready: holding",
    )


@pytest.mark.parametrize(
    ("fault", "signum"),
    [("killed", signal.SIGKILL), ("hung", signal.SIGSTOP)],
)
def test_a_lost_token_is_noticed(
    procs: ProcessPool, endpoint: str, fault: str, signum: int
) -> None:
    procs.start_router(endpoint)
    with (
        _client(endpoint) as observer,
        LivelinessWatch(observer, "uagv/v2/*/*/connection") as watch,
    ):
        holder = _start_holder(procs, endpoint)
        watch.wait_alive(TOKEN, timeout_s=PROMPT_S)
        holder.signal(signum)
        # A killed process's socket is closed by the kernel at once; a hung one is dropped when
        # the lease it announced runs out, while the process still exists.
        watch.wait_gone(TOKEN, timeout_s=LOSS_WAIT_S)
        if fault == "hung":
            assert holder.running
        else:
            assert holder.popen.wait(PROMPT_S) == -signal.SIGKILL


def test_clients_reconnect_after_the_router_restarts(procs: ProcessPool, endpoint: str) -> None:
    router = procs.start_router(endpoint)
    got: list[Ping] = []
    with (
        _client(endpoint) as a,
        _client(endpoint) as b,
        LivelinessWatch(b, "uagv/v2/*/*/connection") as watch,
    ):
        sub = subscribe_json(b, "test/ping", Ping, lambda key, ping: got.append(ping), name="b")
        _start_holder(procs, endpoint)
        watch.wait_alive(TOKEN, timeout_s=PROMPT_S)

        assert router.stop() == 0
        wait_until(lambda: not a.info.routers_zid(), timeout_s=PROMPT_S, what="a loses the router")
        watch.wait_gone(TOKEN, timeout_s=PROMPT_S)

        procs.start_router(endpoint)
        wait_for_router(a, timeout_s=PROMPT_S)
        wait_for_router(b, timeout_s=PROMPT_S)
        # The holder's token is declared again on the new router without the holder doing it.
        watch.wait_alive(TOKEN, timeout_s=PROMPT_S)
        # b's subscriber was declared before the restart: a sees it again, and traffic resumes.
        wait_for_subscriber(a, "test/ping", timeout_s=PROMPT_S)
        publish_json(a, "test/ping", Ping(n=1))
        wait_until(lambda: got == [Ping(n=1)], timeout_s=PROMPT_S, what="ping after restart")
        sub.undeclare()
