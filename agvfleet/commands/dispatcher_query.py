"""One query to a running dispatcher's zenoh API, as the ``job`` and ``agv`` commands ask it:
the request refused before it leaves (:func:`first_line`), the query bounded, and a refusal
in the reply turned into the command's one-line error (:func:`raise_refusal`)."""

from __future__ import annotations

import argparse
from typing import Any

from agvfleet.cli import UserError
from fleet.protocol import ApiError
from fleet.runtime.process import node_session
from fleet.transport import DEFAULT_CONNECT_TIMEOUT_S, QueryError, query_json

__all__ = ["QUERY_TIMEOUT_S", "ask_dispatcher", "first_line", "raise_refusal"]

QUERY_TIMEOUT_S = 5.0
"""Bound of one query, s."""


def ask_dispatcher(args: argparse.Namespace, selector: str, payload: bytes | None,
                   model: type[Any], *, name: str,
                   connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> Any:
    """The dispatcher's reply (a ``model``) to ``payload`` on ``selector``, over a session
    made from the command's connection arguments (``connect_timeout_s`` bounds reaching the
    router, s); UserError when nobody answers."""
    with node_session(connect=args.connect, config_file=args.config, name=name,
                      allow_remote=args.allow_remote,
                      connect_timeout_s=connect_timeout_s) as session:
        try:
            return query_json(session, selector, model, request=payload,
                              timeout_s=QUERY_TIMEOUT_S, service="the dispatcher")
        except QueryError as exc:
            raise UserError(str(exc)) from None


def raise_refusal(error: ApiError | None) -> None:
    """A UserError naming the refusal's code, field and message; nothing if ``error`` is None."""
    if error is not None:
        field = f" [{error.field}]" if error.field else ""
        raise UserError(f"refused ({error.code.value}){field}: {error.message}")


def first_line(exc: Exception) -> str:
    """A request's validation error as one line: ``where: why`` of its first problem."""
    errors = getattr(exc, "errors", None)
    if callable(errors):
        try:
            first = errors(include_url=False)[0]
            where = ".".join(str(p) for p in first["loc"]) or "request"
            return f"{where}: {first['msg']}"
        except (TypeError, IndexError, KeyError):
            pass
    return str(exc).splitlines()[0]
