"""``agvfleet paper [--out DIR]``: reproduce Sang et al. (2024) and write the report.

    agvfleet paper                         # REPORT.md and PNG figures in ./paper-report
    agvfleet paper --out /tmp/p --maps 100 --seeds 7
    agvfleet paper --seeds 1-5

Runs Table 1 (traditional vs improved A*), the DWA comparison of section 3.2,
Table 3 (improved A* alone, improved DWA alone, fusion), each beside the paper's
values, and the random-map study (fusion vs improved and traditional DWA; ``--maps``
maps of each size from each of ``--seeds``, 1-3 by default, about 2 minutes a seed), then
writes ``DIR/REPORT.md`` with its PNG figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agvfleet.cli import UserError
from agvfleet.commands.campaign import parse_seeds
from agvfleet.reports.paper_study import STUDY_SEEDS, run_all

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``paper`` sub-command."""
    p = sub.add_parser(
        "paper",
        description="Reproduce Sang et al. (2024), Appl. Sci. 14, 7551: improved A*, "
                    "improved DWA and their fusion on paper-style 20 x 20 maps, then the "
                    "fusion against traditional DWA on seeded random maps. Writes a Markdown "
                    "report with PNG figures.")
    p.add_argument("--out", type=Path, default=Path("paper-report"), metavar="DIR",
                   help="where to write REPORT.md and the figures (default ./paper-report)")
    p.add_argument("--maps", type=int, default=60, metavar="N",
                   help="random maps per size and seed, 20 x 20 and 50 x 50 (default 60)")
    p.add_argument("--seeds", default=f"{STUDY_SEEDS[0]}-{STUDY_SEEDS[-1]}",
                   help="seeds of the random-map study: a range A-B and/or a "
                        "comma-separated list (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the experiments and print the report's path."""
    if args.maps < 1:
        raise UserError(f"--maps must be at least 1, got {args.maps}")
    if args.out.exists() and not args.out.is_dir():
        raise UserError(f"--out {args.out} exists and is not a folder")
    seeds = tuple(parse_seeds(args.seeds))
    if min(seeds) < 0:
        raise UserError(f"--seeds: a seed is a number >= 0, got {min(seeds)}")

    def say(msg: str) -> None:
        if not args.quiet:
            print(f"agvfleet paper: {msg}", file=sys.stderr)

    report = run_all(args.out, maps_per_size=args.maps, seeds=seeds, progress=say)
    print(report)
    return 0
