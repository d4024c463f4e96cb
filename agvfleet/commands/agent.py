"""``agvfleet agent --serial S``: one AGV's agent on zenoh, driving a simulated vehicle.

    agvfleet agent --serial agv01                       # site $AGVFLEET_SITE or printing-factory
    agvfleet agent --serial agv02 --site printing-factory --connect tcp/127.0.0.1:7448
    agvfleet agent --serial agv01 --no-coordination     # the purely reactive agent

It logs ``ready: agent S ...`` once it serves, one line per order accepted or rejected and
per instant action, and stops cleanly on SIGINT or SIGTERM (OFFLINE, token withdrawn).
The vehicle is the world node's simulated one (``agvfleet world``); a real vehicle's
driver would be another :class:`agents.vehicle.Vehicle`.
"""

from __future__ import annotations

import argparse
import logging
import os
from typing import Any

from agents.node import AgentNode, NodeConfig, site_controller, site_traffic, warm_up
from agents.sim_vehicle import SimVehicle
from agvfleet.cli import UserError
from agvfleet.commands.durations import duration_arg
from agvfleet.commands.options import add_connection_arguments, agvs_argument, fleet_size
from fleet.runtime.process import node_session, stop_on_signals
from fleet.site import load_site
from fleet.transport import configure_process_logging

__all__ = ["register", "run"]

log = logging.getLogger("agvfleet.commands.agent")


def register(sub: Any) -> None:
    """Add the ``agent`` sub-command."""
    p = sub.add_parser("agent",
                       description="Run an AgentController for one AGV: VDA 5050 orders in, "
                                   "states out, driving the simulated vehicle of the world "
                                   "node.")
    p.add_argument("--serial", required=True, help="the AGV's serial number (a site AGV id)")
    p.add_argument("--site", default=os.environ.get("AGVFLEET_SITE", "printing-factory"),
                   help="a site file or a bundled site name (default: $AGVFLEET_SITE or "
                        "printing-factory)")
    agvs_argument(p)
    p.add_argument("--state-period", type=duration_arg, default="1s", metavar="TIME",
                   help="steady rate of the state, site time")
    p.add_argument("--no-coordination", action="store_true",
                   help="no traffic layer (intents, zone leases): the purely reactive agent")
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
    took = warm_up(site, args.serial, fleet_size=agvs, traffic=not args.no_coordination)
    log.info("planner warmed up in %.1f s", took)
    controller = site_controller(site, args.serial, fleet_size=agvs)
    traffic = None if args.no_coordination else site_traffic(site, controller)
    radii = {a.id: a.radius_m for a in site.agvs}
    name = f"agent {args.serial}"
    with stop_on_signals(name) as stop, node_session(
            connect=args.connect, config_file=args.config, name=name,
            allow_remote=args.allow_remote) as session, \
            SimVehicle(session, site=site.name, serial=args.serial, name=name) as vehicle:
        node = AgentNode(session, controller, vehicle, site=site.name, radius_of=radii,
                         config=NodeConfig(state_period_s=args.state_period),
                         traffic=traffic)
        node.run(stop)
    log.info("stopped")
    return 0
