"""JSON messages over zenoh, validated with pydantic models on receipt.

    publish_json(session, "uagv/v2/acme/agv-001/state", state)
    sub = subscribe_json(session, "uagv/v2/*/*/state", State, on_state, name="dispatcher")
    serve_json(session, "fleet/plant/jobs/submit", SubmitJob, submit, name="dispatcher")
    serve_bytes(session, "fleet/plant/jobs/*", handle, name="dispatcher")
    reply = query_json(session, "fleet/plant/jobs/submit", JobAccepted, request=job)

What crosses a process boundary is never trusted: a payload that is oversized, not UTF-8, not
JSON or not a valid model is logged (one WARNING line naming the node, key and reason) and
dropped by a subscriber, or answered with an error reply by a queryable. Nothing raises out of
a zenoh callback: an exception in a handler is logged with its traceback and counted.

Callbacks run on zenoh's threads, one sample at a time per subscriber; a handler that shares
state with other threads must lock it.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Generic, Self, TypeVar, cast

import pydantic
import zenoh

from fleet.transport.entities import undeclare
from fleet.transport.errors import (
    BadPayloadError,
    BadReplyError,
    BadRequestError,
    NoReplyError,
    RemoteError,
)
from planner.validation import one_line

__all__ = [
    "MAX_PAYLOAD_BYTES",
    "BytesHandler",
    "DeliveryStats",
    "ErrorReply",
    "JsonQueryable",
    "JsonSubscriber",
    "decode",
    "encode",
    "publish_json",
    "query_json",
    "serve_bytes",
    "serve_json",
    "subscribe_json",
]

log = logging.getLogger(__name__)

M = TypeVar("M", bound=pydantic.BaseModel)
R = TypeVar("R", bound=pydantic.BaseModel)

# Largest payload accepted, bytes: an order for a large site is tens of kB; anything near this
# is an error or an attack, and is dropped before it is parsed.
MAX_PAYLOAD_BYTES = 1 << 20
JSON = zenoh.Encoding.APPLICATION_JSON


class ErrorReply(pydantic.BaseModel):
    """The payload of an error reply: what was wrong with the request."""

    error: str


def encode(model: pydantic.BaseModel) -> bytes:
    """The JSON bytes of ``model``: field aliases, optional fields left out when None."""
    return model.model_dump_json(by_alias=True, exclude_none=True).encode()


def decode(payload: bytes, model: type[M], *, max_bytes: int = MAX_PAYLOAD_BYTES) -> M:
    """Validate ``payload`` as JSON of ``model``; :class:`BadPayloadError` says what is wrong.

    A model with a ``from_json`` class method of its own (the protocol's messages, which
    validate strictly by their wire names) is parsed with it, and the ``ValueError`` it raises
    gives the reason word for word.
    """
    if len(payload) > max_bytes:
        raise BadPayloadError(f"payload of {len(payload)} bytes exceeds {max_bytes} bytes")
    from_json: Callable[[bytes], M] | None = getattr(model, "from_json", None)
    if from_json is not None:
        try:
            return from_json(payload)
        except ValueError as exc:
            raise BadPayloadError(str(exc)) from exc
    try:
        return model.model_validate_json(payload)
    except pydantic.ValidationError as exc:
        raise BadPayloadError(f"not a valid {model.__name__}: {one_line(exc)}") from exc


def publish_json(
    session: zenoh.Session,
    key_expr: str,
    message: pydantic.BaseModel,
    *,
    congestion_control: zenoh.CongestionControl = zenoh.CongestionControl.BLOCK,
    priority: zenoh.Priority | None = None,
) -> None:
    """Put ``message`` as JSON on ``key_expr``.

    ``congestion_control``: BLOCK (default) waits when a link's queue is full, so nothing is
    lost; zenoh's own default, DROP, discards messages whenever a burst fills a queue, which
    back-to-back puts do even through a loopback router. Use DROP only for periodic messages
    that the next one supersedes (state, visualization), never for orders, instant actions
    or job states.
    """
    session.put(
        key_expr, encode(message), encoding=JSON,
        congestion_control=congestion_control, priority=priority,
    )


@dataclass
class DeliveryStats:
    """Counts of one subscriber or queryable: messages handled, dropped as bad, failed."""

    received: int = 0
    dropped: int = 0
    failed: int = 0


class _JsonEntity:
    """What the subscriber and queryable wrappers share: thread-safe counters, and the
    undeclaration of the zenoh entity they wrap (also on leaving a ``with`` block)."""

    def __init__(self, key_expr: str, name: str, max_bytes: int) -> None:
        self.key_expr = key_expr
        self._name = name
        self._max_bytes = max_bytes
        self._lock = threading.Lock()
        self._stats = DeliveryStats()
        self._entity: object = None

    def undeclare(self) -> None:
        """Stop receiving or answering."""
        undeclare(self._entity)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.undeclare()

    def _count(self, what: str) -> None:
        with self._lock:
            setattr(self._stats, what, getattr(self._stats, what) + 1)

    @property
    def stats(self) -> DeliveryStats:
        """A copy of the counters now."""
        with self._lock:
            return DeliveryStats(self._stats.received, self._stats.dropped, self._stats.failed)


class JsonSubscriber(_JsonEntity, Generic[M]):
    """A subscriber that hands ``callback(key, message)`` only valid ``model`` messages."""

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        model: type[M],
        callback: Callable[[str, M], None],
        *,
        name: str,
        max_bytes: int = MAX_PAYLOAD_BYTES,
        on_bad: Callable[[str, BadPayloadError], None] | None = None,
    ) -> None:
        super().__init__(key_expr, name, max_bytes)
        self._model = model
        self._callback = callback
        self._on_bad = on_bad
        self._entity = session.declare_subscriber(key_expr, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if sample.kind != zenoh.SampleKind.PUT:
            log.debug("%s: ignored a delete on %s", self._name, key)
            return
        try:
            message = decode(sample.payload.to_bytes(), self._model, max_bytes=self._max_bytes)
        except BadPayloadError as exc:
            log.warning("%s: dropped a message on %s: %s", self._name, key, str(exc)[:300])
            self._count("dropped")
            if self._on_bad is not None:
                try:
                    self._on_bad(key, exc)
                except Exception:
                    log.exception("%s: the bad-payload handler of %s failed", self._name, key)
            return
        self._count("received")
        try:
            self._callback(key, message)
        except Exception:
            log.exception("%s: the handler of %s failed", self._name, key)
            self._count("failed")


def subscribe_json(
    session: zenoh.Session,
    key_expr: str,
    model: type[M],
    callback: Callable[[str, M], None],
    *,
    name: str,
    max_bytes: int = MAX_PAYLOAD_BYTES,
    on_bad: Callable[[str, BadPayloadError], None] | None = None,
) -> JsonSubscriber[M]:
    """Subscribe to ``key_expr``; ``callback(key, message)`` gets each valid message.

    ``name`` (the node's name) starts every log line about this subscriber;
    ``on_bad(key, error)`` hears of each payload dropped.
    """
    return JsonSubscriber(session, key_expr, model, callback, name=name, max_bytes=max_bytes,
                          on_bad=on_bad)


# A queryable handler: (concrete key of the query, request or None, selector parameters).
Handler = Callable[[str, M | None, Mapping[str, str]], pydantic.BaseModel]

BytesHandler = Callable[[str, bytes, Mapping[str, str]], bytes]
"""(concrete key, payload bytes (b"" when none), selector parameters) -> reply bytes."""


class JsonQueryable(_JsonEntity):
    """A queryable that hands its handler each request (validated by :func:`serve_json`, raw
    by :func:`serve_bytes`) and answers with the handler's JSON reply or an error reply."""

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        read: Callable[[zenoh.ZBytes | None], Any],
        handler: Callable[[str, Any, Mapping[str, str]], pydantic.BaseModel | bytes],
        *,
        name: str,
        max_bytes: int = MAX_PAYLOAD_BYTES,
    ) -> None:
        super().__init__(key_expr, name, max_bytes)
        self._read = read
        self._handler = handler
        self._entity = session.declare_queryable(key_expr, self._on_query)

    def _reply_key(self, query: zenoh.Query) -> str:
        # Reply on a concrete key: ours when it has no wildcard, else the query's.
        return self.key_expr if "*" not in self.key_expr else str(query.key_expr)

    def _reply_error(self, query: zenoh.Query, message: str) -> None:
        try:
            query.reply_err(encode(ErrorReply(error=message)), encoding=JSON)
        except zenoh.ZError as exc:
            log.warning(
                "%s: could not send an error reply on %s: %s", self._name, self.key_expr, exc
            )

    def _on_query(self, query: zenoh.Query) -> None:
        # Leaving the block finalizes the query at once, so the querier is not left waiting
        # for its timeout when something (a log record, a traceback) still holds the object.
        with query:
            self._answer(query)

    def _answer(self, query: zenoh.Query) -> None:
        key = str(query.key_expr)
        try:
            request = self._read(query.payload)
            # Parameters iterates as (key, value) pairs; its stub types __iter__ as a list.
            parameters: dict[str, str] = dict(cast(Any, query.parameters))
        except BadPayloadError as exc:
            reason = str(exc)  # a string: a log record must not keep the query alive
            log.warning("%s: refused a query on %s: %s", self._name, key, reason)
            # counted before the reply goes out, so that a querier reading the stats once it
            # has its reply sees this query counted
            self._count("dropped")
            self._reply_error(query, reason)
            return
        self._count("received")
        try:
            answer = self._handler(key, request, parameters)
        except BadRequestError as exc:
            reason = str(exc)
            log.info("%s: refused a query on %s: %s", self._name, key, reason)
            self._reply_error(query, reason)
            return
        except Exception as exc:
            log.exception("%s: the handler of %s failed", self._name, key)
            self._count("failed")
            self._reply_error(
                query, f"internal error in {self._name}: {type(exc).__name__}; see its log"
            )
            return
        try:
            body = answer if isinstance(answer, bytes) else encode(answer)
            query.reply(self._reply_key(query), body, encoding=JSON)
        except zenoh.ZError as exc:
            log.warning("%s: could not reply on %s: %s", self._name, key, exc)


def serve_json(
    session: zenoh.Session,
    key_expr: str,
    request_model: type[M] | None,
    handler: Handler[M],
    *,
    name: str,
    max_bytes: int = MAX_PAYLOAD_BYTES,
) -> JsonQueryable:
    """Answer queries on ``key_expr`` with ``handler(key, request, parameters)``.

    ``request_model`` None: queries carry no payload (``request`` is None). A bad payload is
    answered with an :class:`ErrorReply`; so is a :class:`BadRequestError` from the handler,
    with its message; any other exception is logged and answered "internal error".
    """

    def read(payload: zenoh.ZBytes | None) -> M | None:
        if request_model is None:
            return None
        if payload is None or not len(payload):
            raise BadPayloadError(f"the query carries no {request_model.__name__} payload")
        return decode(payload.to_bytes(), request_model, max_bytes=max_bytes)

    return JsonQueryable(session, key_expr, read, handler, name=name, max_bytes=max_bytes)


def serve_bytes(
    session: zenoh.Session, key_expr: str, handler: BytesHandler, *, name: str
) -> JsonQueryable:
    """Answer queries on ``key_expr`` with the JSON bytes ``handler(key, payload, parameters)``
    returns, for a handler that parses the payload itself (the job API's, which answers a bad
    request inside its own reply model). Errors are answered as by :func:`serve_json`."""

    def read(payload: zenoh.ZBytes | None) -> bytes:
        return b"" if payload is None else payload.to_bytes()

    return JsonQueryable(session, key_expr, read, handler, name=name)


def query_json(
    session: zenoh.Session,
    selector: str,
    reply_model: type[R],
    *,
    request: pydantic.BaseModel | bytes | None = None,
    timeout_s: float = 2.0,
    max_bytes: int = MAX_PAYLOAD_BYTES,
    service: str = "the service",
) -> R:
    """Query ``selector`` and return the first reply, validated as ``reply_model``.

    ``request``: a model (sent as :func:`encode` gives it) or JSON bytes. Raises
    :class:`RemoteError` for an error reply (its message is the server's),
    :class:`BadReplyError` for a reply that is not a valid model, and :class:`NoReplyError`
    when nobody answers within ``timeout_s`` (no queryable, or access control dropped it);
    ``service`` names the answering node in that error's hint.
    """
    if request is None:
        replies = session.get(selector, timeout=timeout_s)
    else:
        body = request if isinstance(request, bytes) else encode(request)
        replies = session.get(selector, payload=body, encoding=JSON, timeout=timeout_s)
    for reply in replies:
        if reply.ok is not None:
            try:
                return decode(reply.ok.payload.to_bytes(), reply_model, max_bytes=max_bytes)
            except BadPayloadError as exc:
                raise BadReplyError(f"{selector}: {exc}") from exc
        error = reply.err
        assert error is not None
        text = error.payload.to_bytes()
        try:
            message = decode(text, ErrorReply, max_bytes=max_bytes).error
        except BadPayloadError:
            message = text.decode("utf-8", "replace")  # a zenoh error or another server's
        raise RemoteError(selector, message)
    raise NoReplyError(
        f"no reply to {selector} within {timeout_s:g} s: is {service} running, "
        "and is this user allowed to query it?"
    )
