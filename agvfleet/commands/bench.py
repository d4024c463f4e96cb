"""``agvfleet bench NAME [OPTIONS]``: run one registered benchmark (see :mod:`agvfleet.bench`).

    agvfleet bench planner            # A* vs networkx and pyastar2d, improved vs classic
    agvfleet bench planner --help     # that benchmark's own options
"""

from __future__ import annotations

import argparse
import sys

from agvfleet.bench import BENCHMARKS, find, load
from agvfleet.cli import (
    CommandParser,
    DefaultsHelpFormatter,
    RawDescriptionDefaultsHelpFormatter,
    UserError,
)

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bench`` sub-command (benchmark modules load only when one runs)."""
    listing = "\n".join(f"  {b.name:<10} {b.description}" for b in BENCHMARKS)
    p = sub.add_parser(
        "bench",
        description="Run a benchmark; it prints its figures side by side with named peers, "
                    "from one run, and says whether its goals are met.",
        epilog=f"benchmarks:\n{listing}\n\n'agvfleet bench NAME --help' lists NAME's options.",
        formatter_class=RawDescriptionDefaultsHelpFormatter)
    p.add_argument("name", metavar="NAME", choices=[b.name for b in BENCHMARKS],
                   help="one of: " + ", ".join(b.name for b in BENCHMARKS))
    p.add_argument("options", nargs=argparse.REMAINDER, metavar="...",
                   help="the benchmark's own options")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Parse the benchmark's own options and run it."""
    bench = find(args.name)
    module = load(bench.name)
    parser = CommandParser(prog=f"agvfleet bench {bench.name}", description=bench.description,
                           formatter_class=DefaultsHelpFormatter)
    module.add_arguments(parser)
    try:
        options = parser.parse_args(args.options)
    except SystemExit as exc:          # --help (a refusal is a one-line UserError)
        if exc.code in (0, None):
            return 0
        raise UserError(f"bad options for benchmark {bench.name!r} (see --help)") from None
    options.argv = getattr(args, "argv", None)
    status: int = module.run(options, sys.stdout)
    return status
