"""``agvfleet world SITE``: the simulated vehicles, people and sensors of a site over zenoh.

    agvfleet world printing-factory --agvs 3 --seed 1 --duration 300          # lockstep
    agvfleet world printing-factory --agvs 8 --mode realtime --speedup 5 --report kpis.json

It waits (bounded) for the dispatcher (``--clock sim``; not with ``--no-dispatcher``, for
agents whose master control is another one, over MQTT) and every agent, logs
``ready: world ...``, runs for ``--duration`` site seconds, prints nothing but logs, and
writes the KPIs (the fields of ``agvfleet sim --json``, plus the trajectory digest) to
``--report`` if given. The command line is an edge of the system: it may import the
simulator.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path
from typing import Any

from agvfleet.cli import UserError
from agvfleet.commands.durations import duration_arg
from agvfleet.commands.options import (
    add_connection_arguments,
    agvs_argument,
    fleet_size,
    site_argument,
)
from fleet.dispatch.assignment import Policy
from fleet.runtime.process import node_session, stop_on_signals
from fleet.site import load_site
from fleet.transport import configure_process_logging
from sim.world_node import WorldNode, WorldNodeConfig

__all__ = ["register", "run"]

log = logging.getLogger("agvfleet.commands.world")


def register(sub: Any) -> None:
    """Add the ``world`` sub-command."""
    p = sub.add_parser("world",
                       description="Simulate the site (vehicles, people, pallets, sensors, the "
                                   "production plan) and serve it to the agents over zenoh, "
                                   "in lockstep or in real time.")
    site_argument(p)
    agvs_argument(p)
    p.add_argument("--seed", type=int, default=1, help="the world's seed")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: a tick when every agent answered; realtime: on the wall "
                        "clock")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="realtime: site seconds per wall second")
    p.add_argument("--duration", type=duration_arg, default="1h", metavar="TIME",
                   help="site time to simulate: 600s, 10m, 8h, 1h30m (a bare number is "
                        "seconds)")
    p.add_argument("--no-releases", action="store_true",
                   help="do not submit the production plan's jobs")
    p.add_argument("--no-dispatcher", action="store_true",
                   help="the agents' master control is not agvfleet's dispatcher (agents "
                        "with --mqtt): do not wait for it; no releases")
    p.add_argument("--policy", choices=[q.value for q in Policy], default="hungarian",
                   help="the dispatcher's policy, for the KPI record")
    p.add_argument("--no-coordination", action="store_true",
                   help="the fleet runs without traffic coordination, for the KPI record")
    p.add_argument("--agent-wait", type=duration_arg, default="30s", metavar="TIME",
                   help="lockstep: how long a tick waits for a live agent")
    p.add_argument("--command-timeout", type=duration_arg, default="500ms", metavar="TIME",
                   help="realtime: site time a vehicle drives on its agent's last command "
                        "before it brakes, as a drive stops when its controller falls silent")
    p.add_argument("--start-timeout", type=duration_arg, default="1m", metavar="TIME",
                   help="how long to wait for the dispatcher and the agents")
    p.add_argument("--report", type=Path, default=None, metavar="FILE.json",
                   help="write the KPIs there as one JSON object")
    add_connection_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the world; exit status 0 when the run finished."""
    configure_process_logging("world", args.log_level)
    site = load_site(args.site)
    agvs = fleet_size(args.agvs, site)
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise UserError(f"--speedup must be a positive number, got {args.speedup}")
    config = WorldNodeConfig(agvs=agvs, seed=args.seed, mode=args.mode,
                             speedup=args.speedup, duration_s=args.duration,
                             releases=not (args.no_releases or args.no_dispatcher),
                             dispatcher=not args.no_dispatcher, agent_wait_s=args.agent_wait,
                             start_timeout_s=args.start_timeout,
                             command_timeout_s=args.command_timeout, policy=args.policy,
                             coordination=not args.no_coordination)
    with stop_on_signals("world") as stop, node_session(
            connect=args.connect, config_file=args.config, name="world",
            allow_remote=args.allow_remote) as session:
        node = WorldNode(session, site, config)
        kpis = node.run(stop)
    if kpis is None:
        log.info("stopped before the run began")
        return 1
    if args.report is not None:
        record = {**kpis.as_dict(), "trajectory_digest": node.digest, "mode": args.mode}
        args.report.write_text(json.dumps(record, sort_keys=True) + "\n", encoding="utf-8")
        log.info("KPIs written to %s", args.report)
    log.info("stopped")
    return 0
