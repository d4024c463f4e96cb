"""A site drawn to a PNG: the map, stations, walkways, zones, pallet areas and AGV starts,
with a legend, a scale bar (above the map's upper-right corner) and labels placed where
they can be read.

The map frame is drawn as it is (x east, y north, metres on both axes). Walls and
machines are dark, unknown cells light grey; ``inflate=True`` also tints the band an AGV's
centre cannot enter (closer than the largest AGV radius to a wall). Each station is a
marker of its kind's colour with a tick for its heading; parking spots in a row share one
label (``PK01-PK20``). A label goes to whichever of a ring of places around its station
overlaps the labels and markers already placed least, then covers the fewest wall cells
(two labels on each other are both lost; one on a wall keeps its white box), so labels sit
in the aisles where there is room and off each other.

Example::

    render_site(load_site("printing-factory"), Path("factory.png"))
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon, Rectangle
from matplotlib.text import Annotation
from matplotlib.transforms import Bbox, Transform
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # type: ignore[import-untyped]

from fleet.kinds import StationKind
from fleet.site import Site, Station

__all__ = ["KIND_COLOURS", "PlacedLabel", "SiteMap", "render_site"]

KIND_COLOURS: dict[StationKind, str] = {
    StationKind.PRESS_FEED: "#c81e1e", StationKind.PRESS_DELIVERY: "#f07800",
    StationKind.PAPER_ROLL_STORE: "#7a4614", StationKind.PLATE_ROOM: "#008c8c",
    StationKind.INK_ROOM: "#8200a0", StationKind.CUTTER: "#1f5fd0",
    StationKind.FOLDER: "#3f8fe0", StationKind.BINDER: "#0a3d91",
    StationKind.FINISHED_GOODS_STORE: "#1a9a1a", StationKind.SHIPPING_DOCK: "#0b5d0b",
    StationKind.WASTE_BALER: "#5a5a5a", StationKind.CHARGER: "#d4a800",
    StationKind.PARKING: "#7f7fd0",
}
"""One colour per station kind (markers, labels and the legend)."""

_MARKERS = {StationKind.CHARGER: "P", StationKind.PARKING: "s"}
_ZONE_STYLE = {"single_vehicle": ("#e0006f", "xx"), "same_direction": ("#0078ff", "//")}
_WALKWAY = "#ff8c00"
_PALLETS = "#a06e00"
_AGV = "#2828c8"
_WALL_RGB = (0.27, 0.27, 0.30)
_ROW_GAP_M = 2.5       # parking spots closer than this to the previous one share a label


@dataclass(frozen=True)
class PlacedLabel:
    """A label as drawn: its text and the box it covers on the map,
    (x0, y0, x1, y1) m."""

    text: str
    box_m: tuple[float, float, float, float]


@dataclass(frozen=True)
class SiteMap:
    """What :func:`render_site` wrote: the PNG and where each label went."""

    path: Path
    labels: tuple[PlacedLabel, ...]


@dataclass(frozen=True)
class _Label:
    text: str
    x: float            # the point the label belongs to (m)
    y: float
    colour: str
    weight: str = "normal"


def render_site(site: Site, out: Path | str, *, dpi: int = 150,
                inflate: bool = False) -> SiteMap:
    """Draw ``site`` to the PNG ``out``; ``dpi`` sets the resolution (the figure is about
    16 inches wide), ``inflate`` tints where no AGV centre fits."""
    grid = site.grid
    x0, y0 = grid.origin[0], grid.origin[1]
    width_m, height_m = grid.size_m
    fig_w = 16.0
    map_w = fig_w * 0.74
    fig_h = min(max(map_w * height_m / width_m + 1.6, 4.0), 24.0)
    fig = plt.figure(figsize=(fig_w, fig_h), dpi=dpi)
    ax = fig.add_axes((0.05, 0.07, 0.72, 0.86))
    try:
        _draw_map(ax, site, inflate=inflate)
        _draw_areas(ax, site)
        _draw_stations(ax, site)
        _draw_agvs(ax, site)
        ax.set_xlim(x0, x0 + width_m)
        ax.set_ylim(y0, y0 + height_m)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.tick_params(labelsize=8)
        placed = _place_labels(fig, ax, site, _labels(site))
        _scale_bar(ax, width_m)
        _legend(fig, ax, site, inflate=inflate)
        ax.set_title(_title(site), fontsize=11, loc="left")
        path = Path(out)
        fig.savefig(path, dpi=dpi, bbox_inches="tight", pad_inches=0.2)
    finally:
        plt.close(fig)
    return SiteMap(path, placed)


def _title(site: Site) -> str:
    grid = site.grid
    w, h = grid.size_m
    per_h = sum(3600.0 / g.mean_interval_s for g in site.spec.production) * site.spec.demand_scale
    return (f"{site.name}: {w:g} x {h:g} m at {grid.resolution:g} m per cell, "
            f"{len(site.stations)} stations, {len(site.agvs)} AGVs, "
            f"{len(site.spec.production)} job generators (~{per_h:.0f} jobs/h), "
            f"{site.spec.people.count} people")


def _draw_map(ax: Axes, site: Site, *, inflate: bool) -> None:
    grid = site.grid
    # 0 free, 1 inflated band, 2 unknown, 3 wall
    codes = np.zeros(grid.blocked.shape, dtype=np.int8)
    if inflate:
        radius = max(a.radius_m for a in site.agvs)
        codes[grid.inflate(radius).blocked] = 1
    unknown = grid.cells < 0
    codes[unknown] = 2
    codes[grid.blocked & ~unknown] = 3
    cmap = ListedColormap([(1.0, 1.0, 1.0), (0.86, 0.88, 0.93), (0.8, 0.8, 0.8), _WALL_RGB])
    x0, y0 = grid.origin[0], grid.origin[1]
    w, h = grid.size_m
    ax.imshow(codes, cmap=cmap, vmin=0, vmax=3, origin="lower", interpolation="nearest",
              extent=(x0, x0 + w, y0, y0 + h), zorder=0)


def _draw_areas(ax: Axes, site: Site) -> None:
    for zone in site.spec.zones:
        colour, hatch = _ZONE_STYLE[str(zone.kind)]
        ax.add_patch(Polygon(zone.vertices(), closed=True, facecolor=colour, alpha=0.18,
                             edgecolor="none", zorder=1))
        ax.add_patch(Polygon(zone.vertices(), closed=True, fill=False, edgecolor=colour,
                             hatch=hatch, linewidth=1.0, alpha=0.7, zorder=1))
    for area in site.spec.pallets.areas:
        ax0, ay0, ax1, ay1 = area.rect
        ax.add_patch(Rectangle((ax0, ay0), ax1 - ax0, ay1 - ay0, fill=False,
                               edgecolor=_PALLETS, linestyle=(0, (4, 3)), linewidth=1.0,
                               zorder=1))
    for line in site.walkway_lines():
        ax.plot(line[:, 0], line[:, 1], color=_WALKWAY, linewidth=1.6, linestyle=(0, (6, 2)),
                solid_capstyle="round", zorder=2)


def _draw_stations(ax: Axes, site: Site) -> None:
    scale = max(site.grid.size_m) / 80.0    # markers and ticks grow with the map
    for st in site.stations:
        colour = KIND_COLOURS[st.kind]
        tick = 0.9 * scale
        ax.plot([st.pose.x, st.pose.x + tick * math.cos(st.pose.theta)],
                [st.pose.y, st.pose.y + tick * math.sin(st.pose.theta)],
                color=colour, linewidth=1.2, zorder=4)
        size = 4 if st.kind is StationKind.PARKING else 7
        ax.plot([st.pose.x], [st.pose.y], marker=_MARKERS.get(st.kind, "o"), markersize=size,
                markerfacecolor=colour, markeredgecolor="white", markeredgewidth=0.6,
                linestyle="none", zorder=5)


def _draw_agvs(ax: Axes, site: Site) -> None:
    for agv in site.agvs:
        ax.add_patch(Circle((agv.start[0], agv.start[1]), agv.radius_m, fill=False,
                            edgecolor=_AGV, linewidth=0.8, zorder=3))


def _labels(site: Site) -> list[_Label]:
    """One label per station but parking spots, which get one per row; zone names."""
    labels: list[_Label] = []
    for row in _rows(site.stations_of(StationKind.PARKING)):
        text = row[0].name if len(row) == 1 else f"{row[0].name}-{row[-1].name}"
        mid = row[len(row) // 2]
        labels.append(_Label(text, mid.pose.x, mid.pose.y, KIND_COLOURS[StationKind.PARKING]))
    for st in site.stations:
        if st.kind is not StationKind.PARKING:
            labels.append(_Label(st.name, st.pose.x, st.pose.y, KIND_COLOURS[st.kind], "bold"))
    for zone in site.spec.zones:
        cx, cy = zone.vertices().mean(axis=0)
        labels.append(_Label(zone.name, float(cx), float(cy), _ZONE_STYLE[str(zone.kind)][0]))
    return labels


def _rows(spots: Sequence[Station]) -> list[list[Station]]:
    """Spots in file order, split where one lies farther than a row's pitch from the last."""
    rows: list[list[Station]] = []
    for st in spots:
        if rows and math.dist(rows[-1][-1].pose.xy(), st.pose.xy()) <= _ROW_GAP_M:
            rows[-1].append(st)
        else:
            rows.append([st])
    return rows


def _place_labels(fig: Figure, ax: Axes, site: Site,
                  labels: list[_Label]) -> tuple[PlacedLabel, ...]:
    """Put each label at the candidate place with the least of: overlap with the labels and
    markers already placed, wall under it, and any part off the map; ties go to the first
    candidate (right of the point)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]  # Agg has one
    to_px = ax.transData
    blocked = site.grid.blocked
    # markers and AGV starts count as placed: a label should not hide them either
    placed: list[Bbox] = [_point_box(to_px, st.pose.x, st.pose.y, 4.0) for st in site.stations]
    placed += [_point_box(to_px, a.start[0], a.start[1], 3.0) for a in site.agvs]
    ring = [(8, 0), (-8, 0), (0, 8), (0, -8), (8, 8), (-8, 8), (8, -8), (-8, -8),
            (16, 0), (-16, 0), (0, 16), (0, -16), (14, 12), (-14, 12), (14, -12), (-14, -12)]
    align = {1: "left", -1: "right", 0: "center"}
    valign = {1: "bottom", -1: "top", 0: "center"}
    axes_box = ax.get_window_extent(renderer)
    out: list[PlacedLabel] = []
    for label in labels:
        best: tuple[float, Annotation] | None = None
        for dx, dy in ring:
            text = ax.annotate(label.text, (label.x, label.y), xytext=(dx, dy),
                               textcoords="offset points", fontsize=6.5, color=label.colour,
                               fontweight=label.weight, zorder=6,
                               ha=align[int(np.sign(dx))], va=valign[int(np.sign(dy))],
                               bbox={"boxstyle": "round,pad=0.15", "facecolor": "white",
                                     "edgecolor": "none", "alpha": 0.75})
            box = text.get_window_extent(renderer)
            walls = _wall_fraction(box, to_px.inverted(), blocked, site)
            outside = 0.0 if axes_box.contains(box.x0, box.y0) and \
                axes_box.contains(box.x1, box.y1) else 1.0
            overlap = sum(_overlap(box, other) for other in placed) / max(box.width *
                                                                           box.height, 1.0)
            # two labels on each other are both lost, one on a wall keeps its white box
            score = 2.0 * overlap + walls + 4.0 * outside
            if best is None or score < best[0]:
                if best is not None:
                    best[1].remove()
                best = (score, text)
            else:
                text.remove()
            if best[0] == 0.0:
                break
        assert best is not None
        box = best[1].get_window_extent(renderer)
        placed.append(box)
        (bx0, by0), (bx1, by1) = to_px.inverted().transform([(box.x0, box.y0),
                                                              (box.x1, box.y1)])
        out.append(PlacedLabel(label.text, (float(bx0), float(by0), float(bx1), float(by1))))
    return tuple(out)


def _point_box(to_px: Transform, x: float, y: float, half_px: float) -> Bbox:
    """A pixel box of half-width ``half_px`` around the map point (x, y) m."""
    px, py = to_px.transform((x, y))
    return Bbox.from_extents(px - half_px, py - half_px, px + half_px, py + half_px)


def _wall_fraction(box: Bbox, to_data: Transform, blocked: npt.NDArray[np.bool_],
                   site: Site) -> float:
    """The fraction of a pixel box's sample points that fall on wall cells."""
    xs = np.linspace(box.x0, box.x1, 7)
    ys = np.linspace(box.y0, box.y1, 4)
    px = np.array([(x, y) for x in xs for y in ys])
    pts = to_data.transform(px)
    grid = site.grid
    hits = 0
    for wx, wy in pts:
        cx, cy = grid.world_to_cell(float(wx), float(wy))
        hits += 1 if (not grid.in_bounds(cx, cy)) or blocked[cy, cx] else 0
    return hits / len(pts)


def _overlap(a: Bbox, b: Bbox) -> float:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return float(w * h) if w > 0 and h > 0 else 0.0


def _nice_length(span_m: float) -> float:
    """A round length near a fifth of ``span_m``: 1, 2 or 5 times a power of ten."""
    target = span_m / 5.0
    power = 10.0 ** math.floor(math.log10(target))
    return max(m * power for m in (1.0, 2.0, 5.0) if m * power <= target)


def _scale_bar(ax: Axes, width_m: float) -> None:
    """A scale bar above the map's upper-right corner (off the map, beside the title)."""
    length = _nice_length(width_m)
    bar = AnchoredSizeBar(ax.transData, length, f"{length:g} m", loc="lower right",
                          bbox_to_anchor=(1.0, 1.0), bbox_transform=ax.transAxes,
                          borderpad=0.3, pad=0.0, sep=3, frameon=False,
                          size_vertical=length / 25.0, color="black",
                          fontproperties={"size": 8})
    ax.add_artist(bar)


def _legend(fig: Figure, ax: Axes, site: Site, *, inflate: bool) -> None:
    present = [k for k in StationKind if site.stations_of(k)]
    handles: list[object] = [
        Line2D([], [], marker=_MARKERS.get(k, "o"), color=KIND_COLOURS[k], linestyle="none",
               markeredgecolor="white", markersize=7,
               label=f"{k.value.replace('_', ' ')} ({len(site.stations_of(k))})")
        for k in present]
    handles.append(Patch(facecolor=_WALL_RGB, label="wall, machine"))
    if (site.grid.cells < 0).any():
        handles.append(Patch(facecolor=(0.8, 0.8, 0.8), label="unknown"))
    if inflate:
        handles.append(Patch(facecolor=(0.86, 0.88, 0.93),
                             label="no AGV centre fits (inflated)"))
    if site.spec.walkways:
        handles.append(Line2D([], [], color=_WALKWAY, linestyle=(0, (6, 2)), linewidth=1.6,
                              label="walkway"))
    kinds = {str(z.kind) for z in site.spec.zones}
    for kind, (colour, hatch) in _ZONE_STYLE.items():
        if kind in kinds:
            handles.append(Patch(facecolor=colour, alpha=0.35, edgecolor=colour, hatch=hatch,
                                 label=f"zone: {kind.replace('_', ' ')}"))
    if site.spec.pallets.areas:
        handles.append(Patch(fill=False, edgecolor=_PALLETS, linestyle="--",
                             label="pallet area"))
    handles.append(Line2D([], [], marker="o", markerfacecolor="none", markeredgecolor=_AGV,
                          linestyle="none", markersize=8, label="AGV start (to scale)"))
    handles.append(Line2D([], [], color="black", linewidth=1.2,
                          label="station heading (tick)"))
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.785, 0.93),
               fontsize=8, frameon=False, title="legend", title_fontsize=9, alignment="left")
