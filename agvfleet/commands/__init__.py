"""Sub-commands of the ``agvfleet`` command line, one module each.

Each module defines ``register(subparsers)`` which adds its parser and sets
``func`` to a callable ``(args) -> int`` (the exit status). What several commands check
alike is here.
"""

from __future__ import annotations

from agvfleet.cli import UserError
from fleet.site import Site

__all__ = ["check_agvs"]


def check_agvs(agvs: int | None, site: Site) -> None:
    """Refuse an ``--agvs`` outside 1..(the site's AGV count); None (not given) passes."""
    if agvs is not None and not 1 <= agvs <= len(site.agvs):
        raise UserError(f"--agvs must be 1..{len(site.agvs)} for site {site.name!r}, "
                        f"got {agvs}")
