"""``agvfleet api SITE``: the HTTP API and the web console of a running site.

    agvfleet api printing-factory --tokens /etc/agvfleet/api-tokens.txt
    agvfleet api printing-factory --tokens deploy/api-tokens.example.txt --port 8081 \\
        --connect tcp/127.0.0.1:7448
    agvfleet api --openapi > docs/openapi.json

A process of its own beside the dispatcher: it asks the dispatcher over zenoh, like
``agvfleet job`` and ``agvfleet agv`` do, so that a flood of HTTP requests or a slow client
costs the dispatcher's rounds nothing. It listens on 127.0.0.1:8080 unless told otherwise;
an address that is not loopback needs ``--allow-remote-http`` (and TLS: ``--tls-cert``,
``--tls-key``). It logs ``ready: api ...`` once it serves.
"""

from __future__ import annotations

import argparse
import json
import threading
from typing import Any

from agvfleet.cli import UserError
from agvfleet.commands.options import add_connection_arguments, site_argument
from fleet.api.app import build_app
from fleet.api.auth import TokenFileError, load_tokens, parse_tokens
from fleet.api.link import DispatcherLink, EventHub, HubConfig
from fleet.api.server import ServerConfig, serve
from fleet.errors import FleetError
from fleet.site import load_site
from fleet.transport import configure_process_logging

__all__ = ["openapi_document", "register", "run"]


def register(sub: Any) -> None:
    """Add the ``api`` sub-command."""
    p = sub.add_parser("api", description="Serve the HTTP API (jobs, AGVs, site, KPIs, "
                                          "events) and the web console of a site.")
    site_argument(p)
    p.add_argument("--tokens", metavar="FILE",
                   help="the bearer tokens, one name:role:token a line "
                        "(deploy/api-tokens.example.txt); required to serve")
    p.add_argument("--host", default="127.0.0.1", help="listening address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="listening port (default 8080)")
    p.add_argument("--allow-remote-http", action="store_true",
                   help="listen on an address that is not loopback (a site's network)")
    p.add_argument("--tls-cert", metavar="PEM", help="serve HTTPS with this certificate")
    p.add_argument("--tls-key", metavar="PEM", help="and this private key")
    p.add_argument("--max-body", type=int, default=64 * 1024, metavar="BYTES",
                   help="largest request body taken (default 65536)")
    p.add_argument("--agv-period", type=float, default=0.5, metavar="S",
                   help="how often the AGVs' states are asked for and streamed (default 0.5)")
    p.add_argument("--openapi", action="store_true",
                   help="print the OpenAPI document and exit (no zenoh, no tokens needed)")
    add_connection_arguments(p)
    p.set_defaults(func=run)


def openapi_document() -> dict[str, Any]:
    """The OpenAPI document the server serves (the same for every site)."""
    site = load_site("printing-factory")
    tokens = parse_tokens("nobody:viewer:" + "x" * 32)
    hub = EventHub(None, DispatcherLink(None), site=site.name,  # type: ignore[arg-type]
                   job_view=lambda job, t: {}, agv_view=lambda agv: {})
    document: dict[str, Any] = build_app(site, hub.link, hub, tokens).openapi()
    return document


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted; or print the OpenAPI document."""
    if args.openapi:
        print(json.dumps(openapi_document(), indent=2, sort_keys=True))
        return 0
    configure_process_logging("api", args.log_level)
    if args.tokens is None:
        raise UserError("--tokens FILE is needed: who may do what (see "
                        "deploy/api-tokens.example.txt)")
    if not 0 < args.port < 65536:
        raise UserError(f"--port must be 1..65535, got {args.port}")
    if not 0.05 <= args.agv_period <= 60:
        raise UserError(f"--agv-period must be 0.05..60 s, got {args.agv_period}")
    if args.max_body < 1024:
        raise UserError(f"--max-body must be at least 1024 bytes, got {args.max_body}")
    try:
        tokens = load_tokens(args.tokens)
    except TokenFileError as exc:
        raise UserError(str(exc)) from None
    site = load_site(args.site)
    config = ServerConfig(host=args.host, port=args.port, allow_remote=args.allow_remote_http,
                          tls_cert=args.tls_cert, tls_key=args.tls_key,
                          tokens_file=args.tokens, max_body_bytes=args.max_body,
                          hub=HubConfig(agv_period_s=args.agv_period))
    try:
        serve(site, tokens, config, connect=args.connect, zenoh_config=args.config,
              zenoh_allow_remote=args.allow_remote, stop=threading.Event())
    except FleetError as exc:
        raise UserError(str(exc)) from None
    return 0
