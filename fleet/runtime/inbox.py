"""The names the nodes import for their subscribers to protocol messages.

The subscriber itself is :class:`fleet.transport.JsonSubscriber`: a protocol message is parsed
with its own strict ``from_json``, a bad payload is dropped with one WARNING line and counted,
and the callback gets only valid messages, with the concrete key.

    sub = subscribe_wire(session, "uagv/v2/*/*/state", State, on_state, name="dispatcher")
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import pydantic
import zenoh

from fleet.protocol.errors import ProtocolError
from fleet.transport import BadPayloadError, JsonSubscriber, subscribe_json

__all__ = ["WireSubscriber", "subscribe_wire"]

M = TypeVar("M", bound=pydantic.BaseModel)

WireSubscriber = JsonSubscriber


def subscribe_wire(session: zenoh.Session, key_expr: str, model: type[M],
                   callback: Callable[[str, M], None], *, name: str,
                   on_bad: Callable[[str, ProtocolError], None] | None = None,
                   ) -> JsonSubscriber[M]:
    """:func:`fleet.transport.subscribe_json` for ``model`` messages; ``on_bad(key, error)``
    hears of each payload dropped, as the :class:`ProtocolError` that refused it."""
    if on_bad is None:
        return subscribe_json(session, key_expr, model, callback, name=name)
    report = on_bad

    def bad(key: str, exc: BadPayloadError) -> None:
        cause = exc.__cause__
        report(key, cause if isinstance(cause, ProtocolError) else
               ProtocolError(getattr(model, "message_type", "message"), str(exc)))

    return subscribe_json(session, key_expr, model, callback, name=name, on_bad=bad)
