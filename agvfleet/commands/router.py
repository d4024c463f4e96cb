"""``agvfleet router``: the site's zenoh router; ``agvfleet acl``: its access-control section.

    agvfleet router                                   # tcp/127.0.0.1:7447
    agvfleet router --listen tcp/127.0.0.1:7448
    agvfleet router --config deploy/router.json5
    agvfleet acl plant --manufacturer acme --agent agv-001 --agent agv-002 > acl.json
    agvfleet acl plant --mqtt --registry mqtt-agvs.yaml > /etc/mosquitto/agvfleet.acl
    agvfleet acl plant --mqtt --manufacturer acme --agent agv-001 > mosquitto.acl
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

from agvfleet.cli import UserError
from fleet.protocol.errors import ProtocolError
from fleet.transport import (
    DEFAULT_ENDPOINT,
    SiteRoster,
    configure_process_logging,
    load_config_file,
    make_config,
    run_router,
    site_access_control,
)
from fleet.transport.errors import TransportConfigError
from fleet.transport.mqtt import MqttAgv, VdaAddress, load_registry, mosquitto_acl, roster_of

__all__ = ["register"]

log = logging.getLogger("agvfleet.commands.router")


def register(sub: Any) -> None:
    """Add the ``router`` and ``acl`` sub-commands."""
    router = sub.add_parser(
        "router",
        description=(
            "Run a zenoh router in this process. It listens on "
            f"{DEFAULT_ENDPOINT} unless told otherwise, logs a line starting "
            "'ready:' once it serves, and stops cleanly on SIGINT or SIGTERM."
        ),
    )
    router.add_argument(
        "--listen", action="append", metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT}, or the file's)",
    )
    router.add_argument(
        "--config", metavar="FILE",
        help="zenoh json5 configuration (deploy/router.json5); --listen overrides its endpoints",
    )
    router.add_argument(
        "--allow-remote", action="store_true",
        help="accept endpoints that are not loopback (a real site's network)",
    )
    router.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")
    router.set_defaults(func=run)

    acl = sub.add_parser(
        "acl",
        description=(
            "Print, as JSON, the access_control section of a router configuration: agents "
            "publish only their own VDA 5050 topics and receive only their own orders; only "
            "dispatchers publish orders; only operators query the job API."
        ),
    )
    acl.add_argument("site", help="site name (the {site} of fleet/{site}/...)")
    acl.add_argument("--manufacturer", help="VDA 5050 manufacturer of the AGVs (required "
                     "unless --mqtt --registry gives each AGV's)")
    acl.add_argument("--agent", action="append", default=[], metavar="SERIAL",
                     help="an AGV serial number, also its user name / certificate CN")
    acl.add_argument("--dispatcher", action="append", metavar="NAME")
    acl.add_argument("--operator", action="append", metavar="NAME")
    acl.add_argument("--viewer", action="append", metavar="NAME")
    acl.add_argument("--identities", default="usernames",
                     choices=("usernames", "cert_common_names", "both"),
                     help="match names as usrpwd user names, TLS certificate CNs, or both")
    acl.add_argument("--mqtt", action="store_true",
                     help="print instead the Mosquitto acl_file of the VDA 5050 topics: each "
                          "AGV writes only its own state, visualization, connection and "
                          "factsheet and reads only its own order and instantActions; only "
                          "the dispatcher writes orders")
    acl.add_argument("--registry", type=Path, default=None, metavar="FILE",
                     help="with --mqtt: the AGV registry (YAML: serial, manufacturer, "
                          "interface, user of each AGV) instead of --agent/--manufacturer")
    acl.add_argument("--interface", default="uagv",
                     help="with --mqtt and --agent: the interfaceName of the topics")
    acl.set_defaults(func=print_acl)


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT or SIGTERM; exit status 0 after a clean stop."""
    configure_process_logging("router", args.log_level)
    if args.config:
        config = load_config_file(args.config, listen=args.listen, allow_remote=args.allow_remote)
    else:
        config = make_config(
            mode="router", listen=args.listen or [DEFAULT_ENDPOINT],
            allow_remote=args.allow_remote,
        )
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        log.info("stopping on %s", signal.Signals(signum).name)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        run_router(config, stop)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0


def print_acl(args: argparse.Namespace) -> int:
    """Print the access_control section for the roster given on the command line (or,
    with ``--mqtt``, the Mosquitto ACL)."""
    if args.mqtt:
        return _print_mqtt_acl(args)
    if args.manufacturer is None:
        raise UserError("acl: --manufacturer is required")
    roster = SiteRoster(
        site=args.site,
        manufacturer=args.manufacturer,
        agents=tuple(args.agent),
        dispatchers=tuple(args.dispatcher or ["dispatcher"]),
        operators=tuple(args.operator or ["operator"]),
        viewers=tuple(args.viewer or ["viewer"]),
        identities=args.identities,
    )
    json.dump({"access_control": site_access_control(roster)}, sys.stdout, indent=2)
    print()
    return 0


def _print_mqtt_acl(args: argparse.Namespace) -> int:
    master = (args.dispatcher or ["dispatcher"])[0]
    try:
        if args.registry is not None:
            if args.agent:
                raise UserError("acl --mqtt: give --registry or --agent, not both")
            agvs = load_registry(args.registry)
        else:
            if args.manufacturer is None:
                raise UserError("acl --mqtt: --manufacturer is required with --agent")
            agvs = tuple(MqttAgv(VdaAddress(args.manufacturer, s, args.interface), s)
                         for s in args.agent)
        text = mosquitto_acl(roster_of(master, agvs))
    except (ProtocolError, TransportConfigError, ValueError) as exc:
        raise UserError(f"acl --mqtt: {exc}") from None
    sys.stdout.write(text)
    return 0
