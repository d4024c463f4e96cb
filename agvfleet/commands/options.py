"""Options and checks that several sub-commands share: the site, the zenoh connection,
the fleet size."""

from __future__ import annotations

import argparse
import os

from agvfleet.cli import UserError
from fleet.site import Site
from fleet.transport import DEFAULT_ENDPOINT

__all__ = ["add_connection_arguments", "check_agvs", "site_argument"]


def site_argument(parser: argparse.ArgumentParser) -> None:
    """The positional SITE (a site file or a bundled site's name)."""
    parser.add_argument("site", nargs="?", default=os.environ.get("AGVFLEET_SITE",
                                                                  "printing-factory"),
                        help="a site file or a bundled site name (default: $AGVFLEET_SITE "
                             "or printing-factory)")


def add_connection_arguments(parser: argparse.ArgumentParser) -> None:
    """--connect, --config, --allow-remote and --log-level, as every node has them."""
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help=f"the router's endpoint (repeatable; default {DEFAULT_ENDPOINT})")
    parser.add_argument("--config", metavar="FILE",
                        help="zenoh json5 client configuration (deploy/*.json5)")
    parser.add_argument("--allow-remote", action="store_true",
                        help="accept endpoints that are not loopback (a real site's network)")
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")


def check_agvs(agvs: int | None, site: Site) -> None:
    """Refuse an ``--agvs`` outside 1..(the site's AGV count); None (not given) passes."""
    if agvs is not None and not 1 <= agvs <= len(site.agvs):
        raise UserError(f"--agvs must be 1..{len(site.agvs)} for site {site.name!r}, "
                        f"got {agvs}")
