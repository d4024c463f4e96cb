"""``agvfleet site``: check a site file, print its JSON Schema, draw it.

    agvfleet site check my-factory.yaml          # every problem, one line each; exit 1 if any
    agvfleet site schema --out site.schema.json  # the JSON Schema for editors
    agvfleet site render my-factory.yaml my-factory.png [--inflate]

``check`` loads the site as every command does (each field, each place against the map),
then drives the grid as the dispatcher would (:func:`fleet.dispatch.site_check.site_problems`):
stations walled off, AGVs that cannot leave their start, transports the dispatcher would
refuse. Each problem is one line ``FILE: WHERE: WHAT`` on stdout; the exit status is 1 when
there is any, 0 with a one-line summary when there is none.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agvfleet.cli import DefaultsHelpFormatter, UserError
from fleet.site import Site, SiteError, load_site, site_json_schema

__all__ = ["register", "run_check", "run_render", "run_schema"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``site`` sub-command with its ``check``, ``schema`` and ``render`` actions."""
    p = sub.add_parser("site", description="Check a site file, print its JSON Schema, or "
                                           "draw it to a PNG.")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    check = actions.add_parser(
        "check", formatter_class=DefaultsHelpFormatter,
        help="everything a run would refuse, one line per problem",
        description="Load the site and drive its grid as the dispatcher would; print every "
                    "problem as FILE: WHERE: WHAT (exit 1), or a one-line summary (exit 0).")
    check.add_argument("site", help="a site file or a bundled site name")
    check.set_defaults(func=run_check)
    schema = actions.add_parser(
        "schema", formatter_class=DefaultsHelpFormatter,
        help="the JSON Schema of site files (for editors)",
        description="Print the JSON Schema generated from the site model, or write it to a "
                    "file. Editors with the YAML language server use it when a site file's "
                    "first line is `# yaml-language-server: $schema=PATH-OR-URL`.")
    schema.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="write the schema here (default: print it)")
    schema.set_defaults(func=run_schema)
    render = actions.add_parser(
        "render", formatter_class=DefaultsHelpFormatter,
        help="draw the site to a PNG with legend, scale bar and labels",
        description="Draw the map, stations, walkways, zones, pallet areas and AGV starts to "
                    "a PNG.")
    render.add_argument("site", help="a site file or a bundled site name")
    render.add_argument("out", type=Path, help="the PNG to write")
    render.add_argument("--inflate", action="store_true",
                        help="also tint where no AGV centre fits (closer than its radius to a "
                             "wall)")
    render.add_argument("--dpi", type=int, default=150, help="resolution (default: 150)")
    render.set_defaults(func=run_render)


def run_check(args: argparse.Namespace) -> int:
    """Print every problem of the site (exit 1), or a summary line (exit 0)."""
    # imported here: the grid checks pull in the dispatcher, which schema never needs
    from fleet.dispatch.site_check import site_problems

    try:
        site = load_site(args.site)
    except SiteError as exc:
        _print_problems(exc.source, exc.problems)
        print("agvfleet site check: the grid checks run once these are fixed", file=sys.stderr)
        return 1
    problems = site_problems(site)
    if problems:
        _print_problems(site.source, problems)
        return 1
    print(f"{site.source}: ok: {_summary(site)}")
    return 0


def _print_problems(source: str, problems: list[tuple[str, str]]) -> None:
    for where, what in problems:
        print(f"{source}: {where}: {what}" if where else f"{source}: {what}")
    count = len(problems)
    print(f"agvfleet site check: {count} problem{'s' if count != 1 else ''} in {source}",
          file=sys.stderr)


def _summary(site: Site) -> str:
    w, h = site.grid.size_m
    spec = site.spec
    pairs = sum(len(g.pickup) * len(g.dropoff) for g in spec.production)
    return (f"site {site.name!r}, {w:g} x {h:g} m, {len(site.stations)} stations, "
            f"{len(site.agvs)} AGVs, {len(spec.production)} job generators "
            f"({pairs} pickup/drop-off pairs, each admissible), {len(spec.zones)} zones, "
            f"{len(spec.walkways)} walkways; every station reachable from every AGV's start")


def run_schema(args: argparse.Namespace) -> int:
    """Print the schema, or write it to ``--out``."""
    text = site_json_schema()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    if not args.out.parent.is_dir():
        raise UserError(f"--out: folder {args.out.parent} does not exist")
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


def run_render(args: argparse.Namespace) -> int:
    """Draw the site to the PNG ``out``."""
    if args.out.suffix.lower() != ".png":
        raise UserError(f"the picture is a PNG: give a file name ending in .png, got {args.out}")
    if not args.out.parent.is_dir():
        raise UserError(f"folder {args.out.parent} does not exist")
    if not 20 <= args.dpi <= 600:
        raise UserError(f"--dpi must be 20..600, got {args.dpi}")
    site = load_site(args.site)
    # imported here: matplotlib is slow to import, and check and schema do without it
    from agvfleet.reports.site_map import render_site

    render_site(site, args.out, dpi=args.dpi, inflate=args.inflate)
    print(f"wrote {args.out}")
    return 0
