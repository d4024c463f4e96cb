"""The ``agvfleet`` command line: one sub-command per module in :mod:`agvfleet.commands`.

Only the chosen sub-command's module is imported (it may pull in the simulator, zenoh or
Rerun); ``agvfleet --help`` lists every sub-command from :data:`COMMANDS` without importing
any of them.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import os
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from fleet.errors import FleetError
from fleet.transport.errors import TransportError
from planner.errors import PlannerError

__all__ = ["COMMANDS", "INTERRUPTED", "PIPE_CLOSED", "CommandParser", "DefaultsHelpFormatter",
           "RawDescriptionDefaultsHelpFormatter", "UserError", "build_parser", "main", "version"]

# The exit status after Ctrl-C (128 + SIGINT), and after the reader of stdout went away
# (128 + SIGPIPE), as a shell reports a process those signals ended.
INTERRUPTED = 130
PIPE_CLOSED = 141

# (name, module that registers it, one-line help), in the order of the help's listing. A
# module may register several names.
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("sim", "agvfleet.commands.sim", "simulate a site's fleet in lockstep and print its KPIs"),
    ("campaign", "agvfleet.commands.campaign",
     "many seeded shifts per fleet size: does the site carry its production plan?"),
    ("size", "agvfleet.commands.size",
     "the smallest fleet that carries the site's production plan on every seed"),
    ("router", "agvfleet.commands.router",
     "run the zenoh router every agvfleet process connects to"),
    ("acl", "agvfleet.commands.router",
     "print the zenoh access_control section for a site's router"),
    ("viewer", "agvfleet.commands.viewer",
     "show fleet telemetry in the Rerun viewer (live over zenoh, or a file)"),
    ("paper", "agvfleet.commands.paper", "reproduce the paper's experiments and write a report"),
    ("plan", "agvfleet.commands.plan", "plan a path on a map"),
    ("scen", "agvfleet.commands.plan", "check the planner against a MovingAI .scen file"),
    ("bench", "agvfleet.commands.bench", "run a benchmark against its peers"),
    ("dispatcher", "agvfleet.commands.dispatcher",
     "run the site's dispatcher as a zenoh service"),
    ("agent", "agvfleet.commands.agent", "run one AGV's agent over zenoh"),
    ("world", "agvfleet.commands.world", "serve a site's simulated vehicles over zenoh"),
    ("job", "agvfleet.commands.job", "submit, follow, cancel and list jobs over zenoh"),
    ("agv", "agvfleet.commands.agv",
     "list AGVs; pause, resume, park or charge one (the dispatcher's AGV API over zenoh)"),
    ("api", "agvfleet.commands.api",
     "serve the HTTP API and the web console for the factory's systems and operators"),
    ("up", "agvfleet.commands.up", "run router, dispatcher, agents and world as processes"),
    ("site", "agvfleet.commands.site", "check a site file, print its JSON Schema, draw it"),
)
_HELP = {name: text for name, _, text in COMMANDS}


class UserError(Exception):
    """Bad input from the user of the command line: printed as one line, exit status 1."""


def version() -> str:
    """The installed distribution's version ("unknown (not installed)" for a source tree
    that was never installed)."""
    try:
        return importlib.metadata.version("agvfleet")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless it has none (None, off) or the help
    text already says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (default is None or default is False or default is argparse.SUPPRESS
                or "default" in text or not (action.option_strings
                                             or action.nargs in ("?", "*"))):
            return text
        shown = ",".join(map(str, default)) if isinstance(default, list | tuple) else default
        return f"{text} (default: {shown})" if text else f"default: {shown}"


class RawDescriptionDefaultsHelpFormatter(DefaultsHelpFormatter,
                                          argparse.RawDescriptionHelpFormatter):
    """:class:`DefaultsHelpFormatter` that keeps the description's and epilog's own lines."""


class _UsageError(UserError):
    """A command line argparse refused; ``prog`` is the (sub-)command that refused it."""

    def __init__(self, prog: str, message: str) -> None:
        super().__init__(message)
        self.prog = prog


class CommandParser(argparse.ArgumentParser):
    """An argument parser whose refusals are one line (see :func:`main`), not the usage text
    and a second line; ``--help`` still shows the usage."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(self.prog, message)


class _Commands(argparse._SubParsersAction):  # type: ignore[type-arg]
    """The sub-command action whose parsers get their one-line help from :data:`COMMANDS`
    and show every option's default in their ``--help``."""

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        kwargs.setdefault("help", _HELP.get(name))
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        parser: argparse.ArgumentParser = super().add_parser(name, **kwargs)
        return parser


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; the module of ``command`` (a name of :data:`COMMANDS`) registers
    its full parser, every other sub-command is a name and its help only."""
    parser = CommandParser(
        prog="agvfleet",
        description="Fleet scheduler and simulator for the AGVs of printing factories.",
    )
    parser.add_argument("--version", action="version", version=f"agvfleet {version()}")
    parser.register("action", "parsers", _Commands)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    chosen = next((module for name, module, _ in COMMANDS if name == command), None)
    registered = False
    for name, module, _ in COMMANDS:
        if module != chosen:
            sub.add_parser(name, add_help=False)
        elif not registered:  # the module adds all its names, at its first one's place
            importlib.import_module(module).register(sub)
            registered = True
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status: 0 ok, 1 bad input or no result (one
    line on stderr), 130 after Ctrl-C, 141 when stdout's reader went away; a command may
    have its own (``campaign --check``: 3)."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    # the top-level parser has no option that takes a value: the first word is the command
    command = next((word for word in args_list if not word.startswith("-")), None)
    try:
        parser = build_parser(command)
        args = parser.parse_args(args_list)
        args.argv = args_list   # the words as typed: a benchmark's record repeats them
    except _UsageError as exc:
        print(f"{exc.prog}: {exc} (see {exc.prog} --help)", file=sys.stderr)
        return 1
    try:
        status: int = args.func(args)
        sys.stdout.flush()   # a closed pipe shows here at the latest, not at exit
    except BrokenPipeError:
        _drop_stdout()
        return PIPE_CLOSED
    except (UserError, PlannerError, FleetError, TransportError, OSError, ValueError) as exc:
        # Expected failures get one line, never a traceback.
        print(f"agvfleet {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"agvfleet {args.command}: interrupted", file=sys.stderr)
        return INTERRUPTED
    return status


def _drop_stdout() -> None:
    """Point stdout at /dev/null: its reader is gone, and the interpreter's own flush at exit
    would fail on the closed pipe again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # no file descriptor (a captured stream): nothing to flush
        pass


if __name__ == "__main__":
    # run as `python -m agvfleet.cli`: call the imported module's main, so that the commands'
    # `from agvfleet.cli import UserError` is the class caught there (not __main__'s twin)
    from agvfleet.cli import main as _main

    sys.exit(_main())
