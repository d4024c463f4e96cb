"""The HTTP API and the web console of a site (``agvfleet api SITE``).

A process of its own that talks to the dispatcher over zenoh as the command line does
(:mod:`fleet.api.link`), serves a FastAPI application (:mod:`fleet.api.app`: jobs, AGVs,
the site, KPIs, an event stream) with bearer tokens and roles (:mod:`fleet.api.auth`), and
the console's static files (``static/``). :func:`fleet.api.server.serve` runs it.
"""

from __future__ import annotations

__all__: list[str] = []
