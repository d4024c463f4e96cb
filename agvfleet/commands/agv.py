"""``agvfleet agv list|show|pause|resume|out-of-service|in-service|charge``: the AGV API of a
running dispatcher, over zenoh.

    agvfleet agv list
    agvfleet agv show agv03 --json
    agvfleet agv pause agv03 --by shift-lead
    agvfleet agv out-of-service agv03 --reason "bumper damaged"

Each is one zenoh query to ``fleet/{site}/agvs/...``. A refusal prints the dispatcher's
reason with its code (``unknown_agv``, ``command_refused``) and exits with status 1; so does
a dispatcher that does not answer. ``--by`` (default: the login name) is recorded with the
command.
"""

from __future__ import annotations

import argparse
import getpass
import os
from typing import Any

from agvfleet.cli import DefaultsHelpFormatter, UserError
from agvfleet.commands.dispatcher_query import ask_dispatcher, first_line, raise_refusal
from agvfleet.commands.options import add_connection_arguments
from fleet.protocol import ProtocolError
from fleet.protocol.agvs_api import (
    AgvCommand,
    AgvCommandKind,
    AgvCommandReply,
    AgvListReply,
    AgvStatus,
    AgvStatusReply,
)
from fleet.protocol.topics import agvs_command_key, agvs_list_key, agvs_status_key

__all__ = ["register", "run"]

# action word -> the command it sends
_COMMANDS = {
    "pause": AgvCommandKind.PAUSE,
    "resume": AgvCommandKind.RESUME,
    "out-of-service": AgvCommandKind.OUT_OF_SERVICE,
    "in-service": AgvCommandKind.IN_SERVICE,
    "charge": AgvCommandKind.CHARGE,
}
_HELP = {
    "pause": "pause an AGV where it stands (VDA 5050 startPause)",
    "resume": "let a paused AGV go on (stopPause)",
    "out-of-service": "assign an AGV nothing more and send it to park",
    "in-service": "put an AGV back in service",
    "charge": "send an idle AGV to the nearest free charger now",
}


def _login() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "command-line"


def register(sub: Any) -> None:
    """Add the ``agv`` sub-command and its actions."""
    p = sub.add_parser("agv",
                       description="Talk to the site's dispatcher through its AGV API.")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--site", default=os.environ.get("AGVFLEET_SITE", "printing-factory"),
                       help="the site's name (default: $AGVFLEET_SITE or printing-factory)")
        q.add_argument("--json", action="store_true", help="print the reply as JSON")
        add_connection_arguments(q)
        q.set_defaults(func=run)

    common(actions.add_parser("list", help="every AGV: mode, connection, battery, job",
                              formatter_class=DefaultsHelpFormatter))
    show = actions.add_parser("show", help="one AGV in full",
                              formatter_class=DefaultsHelpFormatter)
    show.add_argument("serial")
    common(show)
    for word in _COMMANDS:
        c = actions.add_parser(word, help=_HELP[word], formatter_class=DefaultsHelpFormatter)
        c.add_argument("serial")
        c.add_argument("--by", default=_login(),
                       help="who asks, recorded with the command (default: the login name)")
        c.add_argument("--reason", default=None, help="why, recorded with the command")
        common(c)


def _request(args: argparse.Namespace) -> tuple[str, bytes | None, type[Any]]:
    site = args.site
    try:
        if args.action == "list":
            return agvs_list_key(site), None, AgvListReply
        if args.action == "show":
            return agvs_status_key(site, args.serial), None, AgvStatusReply
        command = AgvCommand(agv=args.serial, command=_COMMANDS[args.action], by=args.by,
                             reason=args.reason)
        return agvs_command_key(site), command.to_json(), AgvCommandReply
    except (ValueError, ProtocolError) as exc:
        raise UserError(first_line(exc)) from None


def _describe(agv: AgvStatus) -> str:
    flags = [f for f, on in (("paused", agv.paused), ("out of service", agv.out_of_service),
                             ("stuck", agv.stuck)) if on]
    where = "" if agv.x is None or agv.y is None else f"  at ({agv.x:.1f}, {agv.y:.1f}) m"
    job = f"  {agv.job_id}" if agv.job_id else ""
    errors = f"  errors: {', '.join(agv.errors)}" if agv.errors else ""
    return (f"{agv.serial:<8} {agv.mode:<9} {agv.connection:<8} {agv.battery_percent:5.1f} %"
            f"{where}{job}" + (f"  [{', '.join(flags)}]" if flags else "") + errors)


def run(args: argparse.Namespace) -> int:
    """One query; prints the result, exit status 1 on a refusal or no answer."""
    selector, payload, model = _request(args)
    reply = ask_dispatcher(args, selector, payload, model, name="agv")
    if args.json:
        print(reply.to_json().decode())
    raise_refusal(reply.error)
    if args.json:
        return 0
    if isinstance(reply, AgvListReply):
        for agv in reply.agvs:
            print(_describe(agv))
        return 0
    assert reply.agv is not None
    print(_describe(reply.agv))
    if args.action == "show":
        for c in reply.agv.commands:
            why = f" ({c.reason})" if c.reason else ""
            print(f"  {c.t:9.1f} s  {c.command.value} by {c.by}{why}")
    return 0
