"""JSON messages over a real zenoh session: valid ones delivered, bad ones logged and
dropped (subscribers) or answered with an error (queryables); nothing raises out of zenoh."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator, Mapping

import pydantic
import pytest
import zenoh

from fleet.protocol.wire import ApiModel
from fleet.transport import (
    BadPayloadError,
    BadReplyError,
    BadRequestError,
    ErrorReply,
    NoReplyError,
    RemoteError,
    decode,
    encode,
    make_config,
    open_session,
    publish_json,
    query_json,
    serve_bytes,
    serve_json,
    subscribe_json,
    wait_until,
)

PROMPT_S = 5.0


class State(pydantic.BaseModel):
    serial_number: str = pydantic.Field(alias="serialNumber")
    battery: float = pydantic.Field(ge=0, le=100)
    note: str | None = None


class Ping(ApiModel):
    """A protocol message: parsed strictly by its own from_json."""

    message_type = "ping"
    n: int = pydantic.Field(ge=0)


@pytest.fixture(scope="module")
def session() -> Iterator[zenoh.Session]:
    """A peer session that talks to nobody: puts and queries are delivered within it."""
    with open_session(make_config(mode="peer", connect=[], listen=[]), name="test") as s:
        yield s


def test_encode_uses_aliases_and_leaves_out_none() -> None:
    state = State(serialNumber="agv-1", battery=50)
    assert encode(state) == b'{"serialNumber":"agv-1","battery":50.0}'


@pytest.mark.parametrize(
    ("payload", "why"),
    [
        (b"", "not a valid State: .*Invalid JSON"),
        (b'{"serialNumber": "agv-1", "battery": 50', "Invalid JSON"),  # truncated
        (b"\xff\xfe", "Invalid JSON"),
        (b"[]", "not a valid State"),
        (b'{"serialNumber": "agv-1"}', "battery: Field required"),
        (b'{"serialNumber": "agv-1", "battery": 101}', "battery: Input should be less than"),
        (b'{"battery": "x"}', r"\(and 1 more\)"),
        (b" " * 2000, "payload of 2000 bytes exceeds 1000 bytes"),
    ],
)
def test_decode_says_what_is_wrong(payload: bytes, why: str) -> None:
    with pytest.raises(BadPayloadError, match=why):
        decode(payload, State, max_bytes=1000)


def test_a_subscriber_drops_bad_messages_with_a_log_line(
    session: zenoh.Session, caplog: pytest.LogCaptureFixture
) -> None:
    got: list[tuple[str, State]] = []
    with subscribe_json(session, "t/sub/*", State, lambda k, m: got.append((k, m)),
                        name="node", max_bytes=1000) as sub:
        with caplog.at_level(logging.WARNING, logger="fleet.transport.jsonio"):
            for bad in (b"{", b'{"serialNumber": 1}', b"x" * 1001):
                session.put("t/sub/a", bad)
            session.delete("t/sub/a")  # not a message: ignored, not counted
            publish_json(session, "t/sub/b", State(serialNumber="agv-1", battery=1))
            wait_until(lambda: len(got) == 1, timeout_s=PROMPT_S, what="the valid message")
        assert got == [("t/sub/b", State(serialNumber="agv-1", battery=1))]
        stats = sub.stats
        assert (stats.received, stats.dropped, stats.failed) == (1, 3, 0)
    drops = [r.getMessage() for r in caplog.records if "dropped" in r.getMessage()]
    assert len(drops) == 3
    assert all(line.startswith("node: dropped a message on t/sub/a: ") for line in drops)
    assert "exceeds 1000 bytes" in drops[2]


def test_a_failing_handler_is_logged_and_counted_never_raised(
    session: zenoh.Session, caplog: pytest.LogCaptureFixture
) -> None:
    calls = threading.Semaphore(0)

    def handler(key: str, state: State) -> None:
        calls.release()
        raise RuntimeError("handler bug")

    with (
        subscribe_json(session, "t/fail", State, handler, name="node") as sub,
        caplog.at_level(logging.ERROR, logger="fleet.transport.jsonio"),
    ):
        for _ in range(2):
            publish_json(session, "t/fail", State(serialNumber="agv-1", battery=1))
        assert calls.acquire(timeout=PROMPT_S) and calls.acquire(timeout=PROMPT_S)
        wait_until(lambda: sub.stats.failed == 2, timeout_s=PROMPT_S, what="two failures")
    failures = [r for r in caplog.records if "the handler of t/fail failed" in r.getMessage()]
    assert len(failures) == 2 and failures[0].exc_info is not None


def _serve(key: str, state: State | None, parameters: Mapping[str, str]) -> State:
    assert state is not None
    if parameters.get("crash"):
        raise RuntimeError("bug")
    if state.battery < 5:
        raise BadRequestError(f"battery {state.battery} % is too low to take a job")
    return state.model_copy(update={"note": f"seen by {key}"})


def test_a_queryable_answers_valid_queries_and_explains_bad_ones(
    session: zenoh.Session, caplog: pytest.LogCaptureFixture
) -> None:
    good = State(serialNumber="agv-1", battery=50)
    with serve_json(session, "t/q", State, _serve, name="node") as queryable:
        assert query_json(session, "t/q", State, request=good) == good.model_copy(
            update={"note": "seen by t/q"}
        )
        with pytest.raises(RemoteError, match=r"battery 1\.0 % is too low") as caught:
            query_json(session, "t/q", State, request=State(serialNumber="a", battery=1))
        assert caught.value.message == "battery 1.0 % is too low to take a job"
        with pytest.raises(RemoteError, match="carries no State payload"):
            query_json(session, "t/q", State)
        # One error reply, and the query is finalized (no "Timeout" reply after it).
        (reply,) = session.get("t/q", payload=b'{"serialNumber": "a"}', timeout=PROMPT_S)
        assert reply.err is not None
        assert decode(reply.err.payload.to_bytes(), ErrorReply).error == (
            "not a valid State: battery: Field required"
        )
        with caplog.at_level(logging.ERROR), pytest.raises(RemoteError, match="internal error"):
            query_json(session, "t/q?crash=1", State, request=good)
        stats = queryable.stats
        assert (stats.received, stats.dropped, stats.failed) == (3, 2, 1)


def test_a_reply_that_is_not_the_model_is_named(session: zenoh.Session) -> None:
    with (
        serve_json(session, "t/other", None, lambda k, m, p: ErrorReply(error="x"), name="node"),
        pytest.raises(BadReplyError, match="t/other: not a valid State"),
    ):
        query_json(session, "t/other", State)


def test_no_queryable_means_no_reply(session: zenoh.Session) -> None:
    with pytest.raises(NoReplyError, match=r"no reply to t/nobody within 0\.2 s"):
        query_json(session, "t/nobody", State, timeout_s=0.2)



def test_a_protocol_message_is_parsed_by_its_own_from_json(session: zenoh.Session) -> None:
    got: list[Ping] = []
    bad: list[tuple[str, str]] = []
    with subscribe_json(session, "t/wire", Ping, lambda k, m: got.append(m), name="node",
                        on_bad=lambda k, e: bad.append((k, str(e)))) as sub:
        session.put("t/wire", b'{"n": "1"}')  # strict: a string is no integer
        publish_json(session, "t/wire", Ping(n=1))
        wait_until(lambda: len(got) == 1 and len(bad) == 1, timeout_s=PROMPT_S,
                   what="one message and one drop")
        assert (sub.stats.received, sub.stats.dropped) == (1, 1)
    assert got == [Ping(n=1)]
    assert bad == [("t/wire", "invalid ping message: n: Input should be a valid integer "
                              "(got '1')")]


def test_a_bytes_queryable_hands_its_handler_the_raw_payload(session: zenoh.Session) -> None:
    def handle(key: str, payload: bytes, parameters: Mapping[str, str]) -> bytes:
        if payload == b"boom":
            raise RuntimeError("bug")
        return Ping(n=len(payload)).to_json()

    with serve_bytes(session, "t/raw", handle, name="node") as queryable:
        assert query_json(session, "t/raw", Ping, request=b"abc") == Ping(n=3)
        assert query_json(session, "t/raw", Ping) == Ping(n=0)
        with pytest.raises(RemoteError, match="internal error in node: RuntimeError"):
            query_json(session, "t/raw", Ping, request=b"boom")
        assert (queryable.stats.received, queryable.stats.failed) == (3, 1)
