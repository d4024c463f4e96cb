"""``agvfleet dispatcher SITE``: the site's dispatcher as a zenoh service.

    agvfleet dispatcher printing-factory         # wall clock, store ./printing-factory.jobs.db
    agvfleet dispatcher printing-factory --clock sim --agvs 4 --store /tmp/jobs.db \\
        --connect tcp/127.0.0.1:7448
    agvfleet dispatcher printing-factory --config deploy/dispatcher.json5 --connect tls/...
    agvfleet dispatcher printing-factory --agvs 4 --mqtt mqtts://dispatcher@broker:8883?ca=ca.crt \
        --registry mqtt-agvs.yaml           # vendor AGVs over MQTT beside the agents
    agvfleet dispatcher printing-factory --agvs 4 --vendor 2 --mqtt mqtt://127.0.0.1:1883

It logs ``ready: dispatcher ...`` once it serves and one line per event that matters, and
stops cleanly on SIGINT or SIGTERM (token withdrawn, store closed). Restarted on the same
store, it recovers every open job. It holds the store's lock while it runs
(:class:`~fleet.dispatch.store.StoreLock`): a second dispatcher on the same store refuses to
start, naming the holder, or with ``--standby`` waits and takes over when the first stops.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import threading
from pathlib import Path
from typing import Any

from agvfleet.cli import UserError
from agvfleet.commands.durations import duration_or_zero_arg
from agvfleet.commands.options import (
    add_connection_arguments,
    agvs_argument,
    fleet_size,
    site_argument,
)
from fleet.dispatch.assignment import Policy
from fleet.dispatch.service import (
    DispatcherService,
    ServiceConfig,
    SiteTakenError,
    build_dispatcher,
)
from fleet.dispatch.store import JobStore, StoreLock
from fleet.dispatch.vendor.service import vendor_link
from fleet.errors import StoreError
from fleet.protocol.errors import ProtocolError
from fleet.protocol.wire import site_timestamp
from fleet.runtime.clock import SiteClock
from fleet.runtime.process import node_session, stop_on_signals
from fleet.runtime.simwire import SimClock, clock_key
from fleet.site import AgvConfig, Site, load_site
from fleet.transport import QueryError, configure_process_logging, query_json
from fleet.transport.errors import ConnectError, TransportConfigError
from fleet.transport.mqtt import MqttAgv, VdaAddress, load_registry, parse_broker_url

__all__ = ["register", "run"]

log = logging.getLogger("agvfleet.commands.dispatcher")

# How long a starting dispatcher asks a running world for its clock, s.
_CLOCK_QUERY_S = 1.0


def register(sub: Any) -> None:
    """Add the ``dispatcher`` sub-command."""
    p = sub.add_parser("dispatcher",
                       description="Serve the job API, follow the agents' VDA 5050 states and "
                                   "send them orders, over zenoh.")
    site_argument(p)
    p.add_argument("--store", type=Path, default=None,
                   help="the SQLite job store (default: ./SITE.jobs.db)")
    p.add_argument("--clock", choices=("wall", "sim"), default="wall",
                   help="site time from the wall clock (a real site, default) or from the "
                        "simulated world's clock topic")
    agvs_argument(p)
    p.add_argument("--policy", choices=[q.value for q in Policy], default="hungarian",
                   help="assignment policy (greedy is the baseline)")
    p.add_argument("--round-period", type=duration_or_zero_arg, default=None, metavar="TIME",
                   help="least site time between two dispatch rounds the AGVs' states call "
                        "for (default 2s; 0: every tick); a job submitted gets its round at "
                        "once")
    p.add_argument("--no-coordination", action="store_true",
                   help="no traffic coordination (zone leases, deadlock resolution): the "
                        "purely reactive fleet")
    p.add_argument("--standby", action="store_true",
                   help="if another dispatcher holds the store, wait until it stops and take "
                        "over (default: refuse to start)")
    p.add_argument("--mqtt", metavar="URL", default=None,
                   help="also serve vendor AGVs over this MQTT broker as their VDA 5050 "
                        "master control: mqtt://USER:PASSWORD@HOST:PORT or "
                        "mqtts://USER@HOST:8883?ca=CA.crt&password-file=FILE")
    p.add_argument("--registry", type=Path, default=None, metavar="FILE",
                   help="with --mqtt: the vendor AGVs (YAML: serial, manufacturer, interface, "
                        "user of each; see deploy/mosquitto/mqtt-agvs.example.yaml)")
    p.add_argument("--vendor", type=int, default=None, metavar="N",
                   help="with --mqtt and no --registry: the fleet's last N AGVs are vendor "
                        "AGVs of manufacturer --vendor-manufacturer")
    p.add_argument("--vendor-manufacturer", default="vendor", metavar="NAME",
                   help="the manufacturer of the --vendor AGVs' topics (default: vendor)")
    add_connection_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT or SIGTERM."""
    configure_process_logging("dispatcher", args.log_level)
    site = load_site(args.site)
    agvs = site.agvs[:fleet_size(args.agvs, site)]
    args.vendor_agvs = _vendor_agvs(args, agvs)
    store_path = args.store or Path(f"{site.name}.jobs.db")
    lock = StoreLock(store_path, owner=f"dispatcher of {site.name}")
    with stop_on_signals("dispatcher") as stop:
        try:
            acquired = lock.acquire(wait=args.standby, stop=stop.is_set, on_wait=lambda who:
                                    log.info("standby: %s is held by %s; waiting for it",
                                             store_path, who))
        except StoreError as exc:
            raise UserError(str(exc)) from None
        if not acquired:
            return 0                            # stopped while standing by
        try:
            log.info("holding %s", lock.path)
            return _serve(args, site, agvs, store_path, stop)
        finally:
            lock.release()


def _vendor_agvs(args: argparse.Namespace, agvs: tuple[AgvConfig, ...]) -> tuple[MqttAgv, ...]:
    """The vendor AGVs of ``--mqtt`` (none without it); UserError for a bad combination."""
    if args.mqtt is None:
        if args.registry is not None or args.vendor is not None:
            raise UserError("--registry and --vendor need --mqtt URL")
        return ()
    try:
        parse_broker_url(args.mqtt)
        if args.registry is not None:
            if args.vendor is not None:
                raise UserError("give --registry or --vendor, not both")
            listed = load_registry(args.registry)
        else:
            n = len(agvs) if args.vendor is None else args.vendor
            if not 1 <= n <= len(agvs):
                raise UserError(f"--vendor must be 1..{len(agvs)} (the fleet's AGVs), "
                                f"got {n}")
            listed = tuple(MqttAgv(VdaAddress(args.vendor_manufacturer, a.id), a.id)
                           for a in agvs[len(agvs) - n:])
    except (TransportConfigError, ProtocolError) as exc:
        raise UserError(str(exc)) from None
    fleet = {a.id for a in agvs}
    for agv in listed:
        if agv.serial not in fleet:
            raise UserError(f"vendor AGV {agv.serial!r} is not in the fleet (its AGVs: "
                            f"{', '.join(a.id for a in agvs)})")
    return listed


def _serve(args: argparse.Namespace, site: Site, agvs: tuple[AgvConfig, ...],
           store_path: Path, stop: threading.Event) -> int:
    """Serve with the store's lock held, until ``stop`` is set."""
    with node_session(connect=args.connect, config_file=args.config, name="dispatcher",
                      allow_remote=args.allow_remote) as session:
        clock = SiteClock(args.clock)
        if args.clock == "sim":
            # A world already running (a restart): start at its time, not at 0.
            try:
                now = query_json(session, clock_key(site.name), SimClock,
                                 timeout_s=_CLOCK_QUERY_S, service="the world")
            except QueryError:
                log.info("no world answers yet: the site clock starts at 0 s")
            else:
                clock.update(now)
                log.info("the world is at tick %d (%.1f s, %s)", now.tick, now.t, now.mode)
        with JobStore(store_path) as store:
            dispatcher = build_dispatcher(site, store, agvs=agvs, policy=Policy(args.policy),
                                          round_period_s=args.round_period,
                                          coordination=not args.no_coordination,
                                          start_time=clock.now(), timestamp=site_timestamp)
            service = DispatcherService(session, dispatcher, clock,
                                        config=ServiceConfig(site=site.name))
            with contextlib.ExitStack() as stack:
                if args.vendor_agvs:
                    try:
                        stack.enter_context(vendor_link(service, parse_broker_url(args.mqtt),
                                                        args.vendor_agvs))
                    except (ConnectError, TransportConfigError) as exc:
                        raise UserError(str(exc)) from None
                try:
                    service.run(stop)
                except SiteTakenError as exc:
                    raise UserError(str(exc)) from None
    log.info("stopped")
    return 0
