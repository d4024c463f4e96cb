"""The names the nodes import for the job API's queryables and queries.

Both are :mod:`fleet.transport`'s: :func:`serve_api` is :func:`fleet.transport.serve_bytes`
(the handler parses the payload with the models' strict ``from_json`` and answers a bad
request inside its reply model, as ``JobSubmitReply(error=...)``), :func:`query_api` is
:func:`fleet.transport.query_json` with the request as JSON bytes.

    serve_api(session, "fleet/plant/jobs/*", handle, name="dispatcher")
    reply = query_api(session, "fleet/plant/jobs/submit", JobSubmitReply, payload=job.to_json())
"""

from __future__ import annotations

from typing import TypeVar

import pydantic
import zenoh

from fleet.transport import BytesHandler, JsonQueryable, query_json, serve_bytes

__all__ = ["ApiHandler", "ApiQueryable", "query_api", "serve_api"]

R = TypeVar("R", bound=pydantic.BaseModel)

ApiHandler = BytesHandler
ApiQueryable = JsonQueryable
serve_api = serve_bytes


def query_api(session: zenoh.Session, selector: str, reply_model: type[R], *,
              payload: bytes | None = None, timeout_s: float = 2.0) -> R:
    """:func:`fleet.transport.query_json` with ``payload`` (JSON bytes) as the request."""
    return query_json(session, selector, reply_model, request=payload, timeout_s=timeout_s,
                      service="the dispatcher")
