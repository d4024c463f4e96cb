"""The zenoh transport layer: configurations, sessions, waits, JSON messages, the router.

The dispatcher, agent, world and viewer nodes build on this package; nothing below
:mod:`fleet.transport` (planner, the transport-free cores) imports zenoh.
"""

from __future__ import annotations

from fleet.transport.acl import AGENT_INBOX, AGENT_OUTBOX, SiteRoster, site_access_control
from fleet.transport.config import (
    DEFAULT_CONNECT_TIMEOUT_S,
    DEFAULT_ENDPOINT,
    DEFAULT_KEEP_ALIVE,
    DEFAULT_LEASE_S,
    Credentials,
    Mode,
    TlsFiles,
    config_dict,
    config_endpoints,
    config_get,
    load_config_file,
    make_config,
)
from fleet.transport.endpoints import Endpoint, check_endpoints, parse_endpoint
from fleet.transport.entities import close, undeclare
from fleet.transport.errors import (
    AuthenticationError,
    BadPayloadError,
    BadReplyError,
    BadRequestError,
    ConnectError,
    NoReplyError,
    QueryError,
    RemoteError,
    TlsHandshakeError,
    TransportConfigError,
    TransportError,
    WaitTimeoutError,
)
from fleet.transport.jsonio import (
    MAX_PAYLOAD_BYTES,
    BytesHandler,
    DeliveryStats,
    ErrorReply,
    JsonQueryable,
    JsonSubscriber,
    decode,
    encode,
    publish_json,
    query_json,
    serve_bytes,
    serve_json,
    subscribe_json,
)
from fleet.transport.logsetup import configure_process_logging
from fleet.transport.router import READY_MESSAGE, run_router
from fleet.transport.session import diagnose_open_failure, open_session
from fleet.transport.waiting import (
    LivelinessEvent,
    LivelinessWatch,
    wait_for_queryable,
    wait_for_router,
    wait_for_subscriber,
    wait_until,
)

__all__ = [
    "AGENT_INBOX",
    "AGENT_OUTBOX",
    "DEFAULT_CONNECT_TIMEOUT_S",
    "DEFAULT_ENDPOINT",
    "DEFAULT_KEEP_ALIVE",
    "DEFAULT_LEASE_S",
    "MAX_PAYLOAD_BYTES",
    "READY_MESSAGE",
    "AuthenticationError",
    "BadPayloadError",
    "BadReplyError",
    "BadRequestError",
    "BytesHandler",
    "ConnectError",
    "Credentials",
    "DeliveryStats",
    "Endpoint",
    "ErrorReply",
    "JsonQueryable",
    "JsonSubscriber",
    "LivelinessEvent",
    "LivelinessWatch",
    "Mode",
    "NoReplyError",
    "QueryError",
    "RemoteError",
    "SiteRoster",
    "TlsFiles",
    "TlsHandshakeError",
    "TransportConfigError",
    "TransportError",
    "WaitTimeoutError",
    "check_endpoints",
    "close",
    "config_dict",
    "config_endpoints",
    "config_get",
    "configure_process_logging",
    "decode",
    "diagnose_open_failure",
    "encode",
    "load_config_file",
    "make_config",
    "open_session",
    "parse_endpoint",
    "publish_json",
    "query_json",
    "run_router",
    "serve_bytes",
    "serve_json",
    "site_access_control",
    "subscribe_json",
    "undeclare",
    "wait_for_queryable",
    "wait_for_router",
    "wait_for_subscriber",
    "wait_until",
]
