"""The ``agvfleet`` command line: one sub-command per module in :mod:`agvfleet.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from planner.errors import PlannerError

__all__ = ["UserError", "main"]

# Each module registers one or more sub-commands; their order is the help's order.
COMMAND_MODULES: tuple[str, ...] = (
    "agvfleet.commands.sim",
    "agvfleet.commands.campaign",
    "agvfleet.commands.router",
    "agvfleet.commands.viewer",
    "agvfleet.commands.paper",
    "agvfleet.commands.plan",
    "agvfleet.commands.bench",
    "agvfleet.commands.dispatcher",
    "agvfleet.commands.agent",
    "agvfleet.commands.world",
    "agvfleet.commands.job",
    "agvfleet.commands.up",
)


class UserError(Exception):
    """Bad input from the user of the command line: printed as one line, exit status 1."""


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every sub-command registered."""
    parser = argparse.ArgumentParser(
        prog="agvfleet",
        description="Fleet scheduler and simulator for the AGVs of printing factories.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 bad input or no result)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.func(args)
    except (UserError, PlannerError, OSError, ValueError) as exc:
        # Expected failures get one line, never a traceback.
        print(f"agvfleet {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"agvfleet {args.command}: interrupted", file=sys.stderr)
        return 130
    return status


if __name__ == "__main__":
    # run as `python -m agvfleet.cli`: call the imported module's main, so that the commands'
    # `from agvfleet.cli import UserError` is the class caught there (not __main__'s twin)
    from agvfleet.cli import main as _main

    sys.exit(_main())
