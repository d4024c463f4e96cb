"""Run the HTTP API of one site: zenoh session, link, event hub, uvicorn.

Listens on loopback unless told otherwise (``allow_remote``); with ``tls_cert`` and
``tls_key`` it speaks HTTPS. Logs :data:`READY_MESSAGE` once it serves.

Example::

    serve(load_site("printing-factory"), load_tokens("api-tokens.txt"),
          ServerConfig(port=8080), connect=["tcp/127.0.0.1:7447"])
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import uvicorn

from fleet.api.app import ApiSettings, build_app
from fleet.api.auth import Tokens
from fleet.api.link import DispatcherLink, EventHub, HubConfig
from fleet.api.models import agv_out, job_out
from fleet.errors import FleetError
from fleet.runtime.process import node_session
from fleet.site import Site

__all__ = ["READY_MESSAGE", "ServerConfig", "check_host", "serve"]

log = logging.getLogger("fleet.api")

READY_MESSAGE = "ready: api"
"""The start of the line logged once the API serves (supervisors and tests wait for it)."""


@dataclass(frozen=True)
class ServerConfig:
    """Where and how the API listens (wall seconds).

    max_in_flight: queries to the dispatcher at once; queue_wait_s: how long a request
    waits for one; max_connections: HTTP connections at once (more are answered 503).
    """

    host: str = "127.0.0.1"
    port: int = 8080
    allow_remote: bool = False
    tls_cert: str | None = None
    tls_key: str | None = None
    tokens_file: str | None = None
    max_body_bytes: int = 64 * 1024
    max_in_flight: int = 8
    queue_wait_s: float = 0.5
    query_timeout_s: float = 5.0
    max_connections: int = 256
    hub: HubConfig = field(default_factory=HubConfig)


def check_host(host: str, *, allow_remote: bool) -> None:
    """Refuse a listening address that is not loopback, unless ``allow_remote``."""
    if allow_remote:
        return
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    if not loopback:
        raise FleetError(f"--host {host} is not a loopback address: the API listens on "
                         "loopback unless --allow-remote is given (put TLS in front: see "
                         "the README)")


def serve(site: Site, tokens: Tokens, config: ServerConfig, *,
          connect: Sequence[str] | None, zenoh_config: str | None = None,
          zenoh_allow_remote: bool = False, stop: threading.Event | None = None) -> None:
    """Serve until interrupted (or ``stop`` is set)."""
    check_host(config.host, allow_remote=config.allow_remote)
    if (config.tls_cert is None) != (config.tls_key is None):
        raise FleetError("TLS needs both --tls-cert and --tls-key")
    with node_session(connect=connect, config_file=zenoh_config, name="api",
                      allow_remote=zenoh_allow_remote) as session:
        link = DispatcherLink(session, max_in_flight=config.max_in_flight,
                              queue_wait_s=config.queue_wait_s,
                              timeout_s=config.query_timeout_s)
        hub = EventHub(session, link, site=site.name,
                       job_view=lambda job, t: job_out(job, now=t).model_dump(mode="json"),
                       agv_view=lambda agv: agv_out(agv).model_dump(mode="json"),
                       config=config.hub)
        app = build_app(site, link, hub, tokens, settings=ApiSettings(
            tokens_file=config.tokens_file, max_body_bytes=config.max_body_bytes))
        server = uvicorn.Server(uvicorn.Config(
            app, host=config.host, port=config.port, log_level="warning",
            access_log=False, limit_concurrency=config.max_connections,
            ssl_certfile=config.tls_cert, ssl_keyfile=config.tls_key,
            timeout_graceful_shutdown=2, lifespan="on"))
        if stop is not None:
            def watch() -> None:
                stop.wait()
                server.should_exit = True
            threading.Thread(target=watch, name="api-stop", daemon=True).start()
        scheme = "https" if config.tls_cert else "http"
        original_startup = server.startup

        async def startup(sockets: object = None) -> None:
            await original_startup(sockets=sockets)  # type: ignore[arg-type]
            if server.started:
                log.info("%s for %s on %s://%s:%d (%d tokens)", READY_MESSAGE, site.name,
                         scheme, config.host, config.port, len(tokens))

        server.startup = startup  # type: ignore[method-assign]
        asyncio.run(server.serve())
        log.info("api: stopped")
