"""The static picture of a site (map, stations, walkways, zones) for a recorder; free of rerun.

Shared by the simulator's recorder (:mod:`sim.telemetry`) and the zenoh bridge
(:mod:`fleet.viewer.bridge`), which both start from a :class:`fleet.site.Site`.

Example: ``recorder.log_site(site_view_of(load_site("printing-factory")))``.
"""

from __future__ import annotations

from fleet.site import Site
from fleet.telemetry.frames import SiteView, StationView

__all__ = ["site_view_of"]


def site_view_of(site: Site) -> SiteView:
    """The static picture: occupancy grid, stations (m, rad), walkways and zones (m)."""
    stations = tuple(StationView(s.name, str(s.kind), s.pose.x, s.pose.y, s.pose.theta)
                     for s in site.stations)
    zones = tuple((z.name, str(z.kind), z.vertices()) for z in site.spec.zones)
    return SiteView(name=site.name, grid=site.grid, stations=stations,
                    walkways=site.walkway_lines(), zones=zones)
