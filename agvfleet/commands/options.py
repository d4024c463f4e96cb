"""Options and checks that several sub-commands share: the site, the zenoh connection,
the fleet size."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import yaml

from agvfleet.cli import UserError
from fleet.site import Site
from fleet.transport import DEFAULT_ENDPOINT

__all__ = ["DEFAULT_FLEET_MAX", "add_connection_arguments", "agvs_argument", "check_agvs",
           "fleet_size", "removed_option", "site_argument", "site_name"]

# --agvs not given: the site's AGVs, but no more than this many.
DEFAULT_FLEET_MAX = 8


def site_argument(parser: argparse.ArgumentParser) -> None:
    """The positional SITE (a site file or a bundled site's name)."""
    parser.add_argument("site", nargs="?", default=os.environ.get("AGVFLEET_SITE",
                                                                  "printing-factory"),
                        help="a site file or a bundled site name (default: $AGVFLEET_SITE "
                             "or printing-factory)")


def site_name(site: str) -> str:
    """The name of the site a site file describes (its ``name:``), or ``site`` itself when it
    is a name (of a site running anywhere, bundled or not); UserError for a file that is
    missing or names no site."""
    path = Path(site)
    if path.is_file():
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise UserError(f"{site}: cannot read the site file: "
                            f"{str(exc).splitlines()[0]}") from None
        name = data.get("name") if isinstance(data, dict) else None
        if not isinstance(name, str) or not name:
            raise UserError(f"{site}: the site file has no name: (the site's name)")
        return name
    if "/" in site or path.suffix.lower() in (".yaml", ".yml"):
        raise UserError(f"{site}: no such site file")
    return site


def add_connection_arguments(parser: argparse.ArgumentParser) -> None:
    """--connect, --config, --allow-remote and --log-level, as every node has them."""
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help=f"the router's endpoint (repeatable; default {DEFAULT_ENDPOINT})")
    parser.add_argument("--config", metavar="FILE",
                        help="zenoh json5 client configuration (deploy/*.json5)")
    parser.add_argument("--allow-remote", action="store_true",
                        help="accept endpoints that are not loopback (a real site's network)")
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")


def agvs_argument(parser: argparse.ArgumentParser) -> None:
    """--agvs N: the site's first N AGVs; not given, all the site has up to
    :data:`DEFAULT_FLEET_MAX` (see :func:`fleet_size`)."""
    parser.add_argument("--agvs", type=int, default=None, metavar="N",
                        help="the fleet is the site's first N AGVs (default: all the site "
                             f"has, up to {DEFAULT_FLEET_MAX})")


def fleet_size(agvs: int | None, site: Site) -> int:
    """The fleet size ``--agvs`` asks for (checked), or the default for the site."""
    check_agvs(agvs, site)
    return agvs if agvs is not None else min(len(site.agvs), DEFAULT_FLEET_MAX)


def removed_option(parser: argparse.ArgumentParser, option: str, instead: str) -> None:
    """A hidden ``option`` that is no more: using it is a one-line error naming ``instead``."""

    class _Removed(argparse.Action):
        def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                     values: object, option_string: str | None = None) -> None:
            parser.error(f"{option} is gone: write {instead}")

    parser.add_argument(option, action=_Removed, help=argparse.SUPPRESS)


def check_agvs(agvs: int | None, site: Site) -> None:
    """Refuse an ``--agvs`` outside 1..(the site's AGV count); None (not given) passes."""
    if agvs is not None and not 1 <= agvs <= len(site.agvs):
        raise UserError(f"--agvs must be 1..{len(site.agvs)} for site {site.name!r}, "
                        f"got {agvs}")
