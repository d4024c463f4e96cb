"""What a run would refuse on a site that loaded: the checks on the driving grid.

Loading a site (:func:`fleet.site.load_site`) checks each field and each place against the
map. What it does not do is search the map: whether an AGV can drive between the
stations, from its start to them, and whether each transport of the production plan passes
the dispatcher's own admission check (:func:`~fleet.dispatch.admission.check_job`: a path
from pickup to drop-off, a charger reachable from the drop-off, the load within a full
battery's range). A run finds those out only when a job is refused or an AGV never
arrives; :func:`site_problems` finds them at once, on the grid the dispatcher drives on
(the map inflated by the largest AGV radius), with the same distance fields. It also counts
what the dispatcher's chores need: a charger to send a low AGV to, and a parking spot for
each AGV that goes idle.

Each problem is ``(path, message)`` as in :class:`fleet.site.SiteError`, the path naming
the field (``production[3] 'roll-P1'``, ``stations[7] 'INK'.pose``).

Example::

    problems = site_problems(load_site("my-factory.yaml"))   # [] when a run refuses nothing
"""

from __future__ import annotations

import itertools
import math

from fleet.dispatch.admission import check_job
from fleet.dispatch.travel import Cell, TravelCache
from fleet.errors import JobRejected
from fleet.jobs import JobSpec, Load
from fleet.kinds import StationKind
from fleet.site import Site
from planner.errors import InvalidEndpointError

__all__ = ["site_problems"]

def site_problems(site: Site) -> list[tuple[str, str]]:
    """Every problem a run of ``site`` with its whole fleet would meet on the grid, in file
    order: stations cut off from the others, AGVs that cannot drive from their start to
    the stations, no charger, fewer parking spots than AGVs, and each pickup/drop-off pair
    of the production plan that the dispatcher would refuse (with its reason). Empty when
    there is none."""
    agvs = site.agvs
    radius = max(a.radius_m for a in agvs)
    grid = site.grid.inflate(radius)
    travel = TravelCache(grid)
    cells: dict[str, Cell] = {s.name: grid.world_to_cell(*s.pose.xy()) for s in site.stations}
    part = _parts(travel, [cells[s.name] for s in site.stations])
    sizes = [part.count(k) for k in range(max(part) + 1)]
    main = sizes.index(max(sizes))
    anchor = site.stations[part.index(main)]
    problems: list[tuple[str, str]] = []
    cut_off: set[str] = set()
    for i, (st, k) in enumerate(zip(site.stations, part, strict=True)):
        if k != main:
            cut_off.add(st.name)
            problems.append((f"stations[{i}] {st.name!r}.pose",
                             f"an AGV (radius {radius:g} m) cannot drive between station "
                             f"{st.name!r} and {anchor.name!r}: walled off from "
                             f"{sizes[main]} of the {len(site.stations)} stations"))
    anchor_cell = cells[anchor.name]
    for i, agv in enumerate(agvs):
        if not math.isfinite(travel.distance_m(grid.world_to_cell(*agv.start[:2]),
                                               anchor_cell)):
            problems.append((f"fleet.agvs[{i}] {agv.id!r}.start",
                             f"AGV {agv.id!r} cannot drive from its start "
                             f"({agv.start[0]:g}, {agv.start[1]:g}) m to the stations "
                             f"({anchor.name!r} and the {sizes[main] - 1} it reaches)"))
    chargers = site.stations_of(StationKind.CHARGER)
    if not chargers:
        problems.append(("stations", "no station of kind charger: an AGV that runs low has "
                                     "nowhere to charge"))
    spots = len(site.stations_of(StationKind.PARKING))
    if spots < len(agvs):
        problems.append(("fleet.agvs", f"{len(agvs)} AGVs but {spots} parking station"
                                       f"{'s' if spots != 1 else ''}: an idle AGV without a "
                                       "free spot waits where its last drop-off left it"))
    charger_cells = [cells[c.name] for c in chargers if c.name not in cut_off]
    capacities = [a.payload_kg for a in agvs]
    for i, gen in enumerate(site.spec.production):
        for pickup, dropoff in itertools.product(gen.pickup, gen.dropoff):
            if pickup in cut_off or dropoff in cut_off or pickup == dropoff:
                continue   # reported above, or by loading
            # admission does not look at priority or times: the job as the plan's load
            spec = JobSpec(kind=gen.kind, pickup=pickup, dropoff=dropoff,
                           load=Load(mass_kg=gen.mass_kg, type=str(gen.kind)))
            try:
                check_job(spec, station_cells=cells, travel=travel, capacities_kg=capacities,
                          chargers=charger_cells, energy=site.energy)
            except JobRejected as exc:
                problems.append((f"production[{i}] {gen.name!r}",
                                 f"{pickup} -> {dropoff}: {exc.reason} ({exc.code.value})"))
    return problems


def _parts(travel: TravelCache, cells: list[Cell]) -> list[int]:
    """For each cell, the index of the part of the grid it lies in (cells joined by a
    path share one); one distance field per part."""
    part = [-1] * len(cells)
    count = 0
    for i, cell in enumerate(cells):
        if part[i] >= 0:
            continue
        try:
            field = travel.field(cell)
        except InvalidEndpointError:
            # a station loading lets through is never blocked here; alone if it were
            part[i] = count
            count += 1
            continue
        for j in range(i, len(cells)):
            x, y = cells[j]
            if part[j] < 0 and math.isfinite(field[y, x]):
                part[j] = count
        count += 1
    return part
