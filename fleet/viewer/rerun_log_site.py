"""The static part of a fleet recording: map, stations, walkways, zones, styles, blueprint.

Orientation: the map frame is right-handed with y up, while Rerun's 2D views
always draw y down (they ignore view coordinates). So the ``world`` entity
carries a static y-flip and everything below it is logged in plain map-frame
metres. The occupancy image is stored with its rows reversed (image row 0 = the
map's top row, ``y = height - 1``) and placed by a transform that maps pixel
(u, v) to map point ``origin + R(yaw) @ ((u, height - v) * resolution)``;
together with the flip its net on-screen scale is positive, so the picture is
upright and a cell's centre lands exactly where
:meth:`planner.grid.GridMap.cell_to_world` puts it.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

from fleet.telemetry.frames import SiteView
from fleet.viewer.entities import (
    AGV_CANDIDATES,
    AGV_FOOTPRINT,
    AGV_HEADING,
    AGV_PATH,
    AGV_TRAJECTORY,
    BATTERY,
    EVENTS,
    JOBS,
    KPI,
    MAP,
    PALLETS,
    PEOPLE,
    STATIONS,
    TIME_TIMELINE,
    WALKWAYS,
    WORLD,
    ZONES,
)
from fleet.viewer.errors import TelemetryError
from planner.grid import FREE, OCCUPIED, UNKNOWN, GridMap

__all__ = ["default_blueprint", "log_path_style", "log_site", "log_styles", "map_image_transform"]

# Occupancy classes: light floor, dark walls, blue-grey unknown, so AGV colours stand out.
_MAP_CLASSES = (
    rr.AnnotationInfo(id=FREE, label="free", color=(225, 225, 220)),
    rr.AnnotationInfo(id=OCCUPIED, label="occupied", color=(45, 45, 55)),
    rr.AnnotationInfo(id=UNKNOWN, label="unknown", color=(140, 150, 170)),
)
_STATION_RGBA = {
    "charger": (240, 200, 0, 255),
    "parking": (120, 100, 200, 255),
}
_STATION_DEFAULT_RGBA = (0, 120, 160, 255)
_ZONE_PALETTE = np.array(
    [(230, 120, 30, 255), (200, 40, 120, 255), (60, 160, 60, 255), (90, 90, 220, 255)],
    dtype=np.uint8,
)
_WALKWAY_RGBA = (250, 190, 40, 255)
# Paths: one colour per AGV (by a hash of its id), half transparent under the live picture.
_PATH_PALETTE = np.array(
    [(31, 119, 180, 160), (44, 160, 44, 160), (148, 103, 189, 160), (23, 190, 207, 160),
     (188, 189, 34, 160), (140, 86, 75, 160), (227, 119, 194, 160), (255, 127, 14, 160)],
    dtype=np.uint8,
)

# Draw order (higher on top): map, walkways/zones, jobs, paths, pallets, people, AGVs.
_DRAW = {MAP: -10.0, WALKWAYS: 1.0, ZONES: 2.0, STATIONS: 5.0, JOBS: 6.0, AGV_CANDIDATES: 7.0,
         AGV_PATH: 8.0, AGV_TRAJECTORY: 9.0, PALLETS: 11.0, PEOPLE: 12.0, AGV_FOOTPRINT: 20.0,
         AGV_HEADING: 21.0}


def map_image_transform(grid: GridMap) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(translation (3,), matrix (3, 3)) taking image pixel coordinates to map metres.

    The image is ``grid.cells[::-1]``; pixel (u, v) is at ``translation + matrix @ (u, v, 0)``.
    """
    ox, oy, yaw = grid.origin
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    res = grid.resolution
    matrix = rot @ np.diag([res, -res, 1.0])
    translation = np.array([ox, oy, 0.0]) + rot @ np.array([0.0, grid.height * res, 0.0])
    return translation, matrix


def log_styles(rec: rr.RecordingStream) -> None:
    """Static components shared by every row: the y-flip, draw orders, fixed colours, radii.

    Only components that are never logged per tick go here: a static component
    hides temporal rows of the same component.
    """
    rec.log(WORLD, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    rec.log(AGV_FOOTPRINT, rr.Ellipses2D.from_fields(
        line_radii=[0.05], draw_order=_DRAW[AGV_FOOTPRINT]), static=True)
    rec.log(AGV_HEADING, rr.Arrows2D.from_fields(
        radii=[0.06], show_labels=True, draw_order=_DRAW[AGV_HEADING]), static=True)
    rec.log(AGV_TRAJECTORY, rr.LineStrips2D.from_fields(
        radii=[0.07], draw_order=_DRAW[AGV_TRAJECTORY], show_labels=False), static=True)
    rec.log(AGV_CANDIDATES, rr.LineStrips2D.from_fields(
        radii=[0.015], colors=[(160, 160, 160, 110)], draw_order=_DRAW[AGV_CANDIDATES]),
        static=True)
    rec.log(PEOPLE, rr.Points2D.from_fields(
        colors=[(230, 60, 160, 255)], show_labels=False, draw_order=_DRAW[PEOPLE]), static=True)
    rec.log(PALLETS, rr.Boxes2D.from_fields(
        colors=[(150, 90, 40, 255)], radii=[0.05], show_labels=False,
        draw_order=_DRAW[PALLETS]), static=True)
    # Job and pallet ids show on hover; twenty labels at once would hide the map.
    rec.log(JOBS, rr.Arrows2D.from_fields(radii=[0.05], show_labels=False,
                                          draw_order=_DRAW[JOBS]), static=True)


def log_path_style(rec: rr.RecordingStream, entity: str, agv_id: str) -> None:
    """Static style of one AGV's path entity: its own colour, fixed for the whole run.

    Per entity, because components are not inherited by child entities.
    """
    colour = _PATH_PALETTE[zlib.crc32(agv_id.encode()) % len(_PATH_PALETTE)]
    rec.log(entity, rr.LineStrips2D.from_fields(
        radii=[0.04], colors=[colour], labels=[agv_id], show_labels=False,
        draw_order=_DRAW[AGV_PATH]), static=True)


def log_site(rec: rr.RecordingStream, site: SiteView) -> None:
    """Log the static site: occupancy image, stations, walkways and zones."""
    grid = site.grid
    translation, matrix = map_image_transform(grid)
    rec.log(MAP, rr.AnnotationContext(_MAP_CLASSES), static=True)
    rec.log(MAP, rr.Transform3D(translation=translation, mat3x3=matrix), static=True)
    rec.log(MAP, rr.SegmentationImage(np.ascontiguousarray(grid.cells[::-1]),
                                      opacity=1.0, draw_order=_DRAW[MAP]), static=True)
    if site.stations:
        rec.log(STATIONS, rr.Points2D(
            [(st.x, st.y) for st in site.stations],
            radii=0.3,
            labels=[st.name for st in site.stations],
            colors=[_STATION_RGBA.get(st.kind, _STATION_DEFAULT_RGBA) for st in site.stations],
            show_labels=True,
            draw_order=_DRAW[STATIONS],
        ), static=True)
    if site.walkways:
        strips = [_polyline(f"walkway {i}", w, 2) for i, w in enumerate(site.walkways)]
        rec.log(WALKWAYS, rr.LineStrips2D(strips, radii=0.06, colors=_WALKWAY_RGBA,
                                          draw_order=_DRAW[WALKWAYS]), static=True)
    if site.zones:
        rings = []
        for name, _kind, polygon in site.zones:
            ring = _polyline(f"zone {name!r}", polygon, 3)
            rings.append(np.vstack([ring, ring[:1]]))
        colours = _ZONE_PALETTE[[zlib.crc32(kind.encode()) % len(_ZONE_PALETTE)
                                 for _name, kind, _p in site.zones]]
        rec.log(ZONES, rr.LineStrips2D(rings, radii=0.05, colors=colours,
                                       labels=[name for name, _k, _p in site.zones],
                                       draw_order=_DRAW[ZONES]), static=True)


def _polyline(what: str, points: npt.NDArray[np.float64], least: int) -> npt.NDArray[np.float64]:
    """``points`` as a finite (K, 2) array with K >= least, or a TelemetryError naming it."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < least:
        raise TelemetryError(f"{what}: needs a ({least}+, 2) array of points, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise TelemetryError(f"{what}: has non-finite coordinates")
    return arr


def default_blueprint() -> rrb.Blueprint:
    """The map view beside the KPI and battery series and the event log."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="Site", origin="/", contents=[f"+ /{WORLD}/**"]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="KPIs", origin=f"/{KPI}",
                                   contents=[f"+ /{KPI}/**", f"- /{BATTERY}/**"]),
                rrb.TimeSeriesView(name="Battery (%)", origin=f"/{BATTERY}"),
                rrb.TextLogView(name="Events", origin=f"/{EVENTS}"),
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        # Follow the newest data: a live viewer stays current, a file opens at its end.
        rrb.TimePanel(state="collapsed", timeline=TIME_TIMELINE, play_state="following"),
    )
