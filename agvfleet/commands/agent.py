"""``agvfleet agent --serial S``: one AGV's agent on zenoh, driving a simulated vehicle.

    agvfleet agent --serial agv01                       # site $AGVFLEET_SITE or printing-factory
    agvfleet agent --serial agv02 --site printing-factory --connect tcp/127.0.0.1:7448
    agvfleet agent --serial agv01 --no-coordination     # the purely reactive agent
    agvfleet agent --serial agv01 --mqtt mqtt://agv01:pw@127.0.0.1:1883 --manufacturer acme \
        --vda-version 2.0                               # any VDA 5050 master control

It logs ``ready: agent S ...`` once it serves, one line per order accepted or rejected and
per instant action, and stops cleanly on SIGINT or SIGTERM (OFFLINE, token withdrawn).
The vehicle is the world node's simulated one (``agvfleet world``); a real vehicle's
driver would be another :class:`agents.vehicle.Vehicle`. With ``--mqtt`` only the link to
the master control is on the broker (:class:`agents.mqtt_link.MqttMasterLink`); the world
and the peers stay on zenoh, and the agent has no traffic layer (a master control that is
not ours offers no zone leases): it drives its released base. A bad broker URL, a refused
login or an unreachable broker is one line and exit status 1, before the planner warms up.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
from typing import Any

from agents.master_link import MasterLink
from agents.mqtt_link import MqttMasterLink
from agents.node import AgentNode, NodeConfig, site_controller, site_traffic, warm_up
from agents.sim_vehicle import SimVehicle
from agents.wire_versions import VERSIONS, version_of
from agvfleet.cli import UserError
from agvfleet.commands.durations import duration_arg
from agvfleet.commands.options import add_connection_arguments, agvs_argument, fleet_size
from fleet.protocol.errors import KeyExprError
from fleet.runtime.process import node_session, stop_on_signals
from fleet.site import load_site
from fleet.transport import configure_process_logging
from fleet.transport.mqtt import DEFAULT_INTERFACE, VdaAddress, parse_broker_url

__all__ = ["register", "run"]

log = logging.getLogger("agvfleet.commands.agent")


def register(sub: Any) -> None:
    """Add the ``agent`` sub-command."""
    p = sub.add_parser("agent",
                       description="Run an AgentController for one AGV: VDA 5050 orders in, "
                                   "states out, driving the simulated vehicle of the world "
                                   "node. Its master control is agvfleet's dispatcher on "
                                   "zenoh, or with --mqtt any VDA 5050 master control on an "
                                   "MQTT broker (the world and the other AGVs stay on "
                                   "zenoh).")
    p.add_argument("--serial", required=True, help="the AGV's serial number (a site AGV id)")
    p.add_argument("--site", default=os.environ.get("AGVFLEET_SITE", "printing-factory"),
                   help="a site file or a bundled site name (default: $AGVFLEET_SITE or "
                        "printing-factory)")
    agvs_argument(p)
    p.add_argument("--state-period", type=duration_arg, default="1s", metavar="TIME",
                   help="steady rate of the state, site time")
    p.add_argument("--no-coordination", action="store_true",
                   help="no traffic layer (intents, zone leases): the purely reactive agent")
    p.add_argument("--mqtt", metavar="URL", default=None,
                   help="serve the VDA 5050 master control on this MQTT broker instead of "
                        "agvfleet's dispatcher on zenoh: mqtt://USER:PASSWORD@HOST:PORT or "
                        "mqtts://USER@HOST:8883?ca=CA.crt&password-file=FILE. Only that link "
                        "moves: the world (vehicle, sensors) and the other AGVs stay on "
                        "zenoh; no traffic layer (it drives its released base)")
    p.add_argument("--manufacturer", default="agvfleet", metavar="NAME",
                   help="with --mqtt: the manufacturer of its topics and headers (default: "
                        "agvfleet)")
    p.add_argument("--interface-name", default=DEFAULT_INTERFACE, metavar="NAME",
                   help=f"with --mqtt: the first level of its topics (default: "
                        f"{DEFAULT_INTERFACE})")
    p.add_argument("--vda-version", choices=tuple(VERSIONS), default="2.1",
                   help="with --mqtt: the VDA 5050 version it speaks (default: 2.1)")
    p.add_argument("--vehicle-connect", metavar="ENDPOINT", default=None,
                   help="the simulator only: reach the world's vehicle (its commands and "
                        "observations) through this endpoint on a session of its own, and "
                        "the fleet (master control, other AGVs) through --connect; so that "
                        "a network drill slows the fleet's link and not the link between "
                        "the agent and its drive, which share a computer on a real AGV "
                        "(default: the one session of --connect)")
    add_connection_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT or SIGTERM."""
    configure_process_logging(f"agent-{args.serial}", args.log_level)
    site = load_site(args.site)
    agvs = fleet_size(args.agvs, site)
    if args.serial not in {a.id for a in site.agvs}:
        raise UserError(f"site {site.name!r} has no AGV {args.serial!r}")
    if args.serial not in {a.id for a in site.agvs[:agvs]}:
        raise UserError(f"{args.serial!r} is not among the fleet, the site's first {agvs} "
                        "AGVs: give --agvs")
    name = f"agent {args.serial}"
    with contextlib.ExitStack() as stack:
        link = _mqtt_link(args, name)
        manufacturer = "agvfleet"
        if link is not None:
            # an orderly stop or a failure: the link's stop closes it (no last will then)
            stack.callback(link.stop)
            manufacturer = link.manufacturer
        coordination = link is None and not args.no_coordination
        took = warm_up(site, args.serial, fleet_size=agvs, traffic=coordination)
        log.info("planner warmed up in %.1f s", took)
        controller = site_controller(site, args.serial, fleet_size=agvs,
                                     manufacturer=manufacturer)
        traffic = site_traffic(site, controller) if coordination else None
        radii = {a.id: a.radius_m for a in site.agvs}
        stop = stack.enter_context(stop_on_signals(name))
        session = stack.enter_context(node_session(
            connect=args.connect, config_file=args.config, name=name,
            allow_remote=args.allow_remote))
        vehicle_session = session if args.vehicle_connect is None else stack.enter_context(
            node_session(connect=[args.vehicle_connect], config_file=None,
                         name=f"{name} vehicle", allow_remote=args.allow_remote))
        vehicle = stack.enter_context(SimVehicle(vehicle_session, site=site.name,
                                                 serial=args.serial, name=name))
        node = AgentNode(session, controller, vehicle, site=site.name, radius_of=radii,
                         config=NodeConfig(state_period_s=args.state_period),
                         traffic=traffic, link=link)
        node.run(stop)
    log.info("stopped")
    return 0


def _mqtt_link(args: argparse.Namespace, name: str) -> MasterLink | None:
    """The MQTT link of ``--mqtt``, connected (None without it); UserError for options that
    need --mqtt, a bad address; MqttConnectError and kin (one line) from the broker."""
    if args.mqtt is None:
        given = [opt for opt, value, default in (
            ("--manufacturer", args.manufacturer, "agvfleet"),
            ("--interface-name", args.interface_name, DEFAULT_INTERFACE),
            ("--vda-version", args.vda_version, "2.1")) if value != default]
        if given:
            raise UserError(f"{', '.join(given)} {'needs' if len(given) == 1 else 'need'} "
                            "--mqtt URL")
        return None
    broker = parse_broker_url(args.mqtt)
    try:
        address = VdaAddress(args.manufacturer, args.serial, args.interface_name)
    except KeyExprError as exc:
        raise UserError(str(exc)) from None
    return MqttMasterLink.connect(broker, address, version=version_of(args.vda_version),
                                  name=name)
