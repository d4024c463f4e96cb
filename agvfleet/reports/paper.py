"""Markdown and PNG writers for the paper reproduction (``agvfleet paper``).

Plain data in, files out: the experiments (``sim.paper.experiments``) fill the
dataclasses below; this module only draws and writes. matplotlib runs with the
Agg backend, so no display is needed.

Example::

    render_figure(out / "fig6.png", [MapPanel("A*", blocked, lines=(Line(xy, "path"),))])
    write_markdown(out / "REPORT.md", "# Report", [Section("Table 1", "...", (table,))])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Rectangle

__all__ = [
    "BarPanel",
    "Disc",
    "Line",
    "MapPanel",
    "ScatterPanel",
    "Section",
    "SeriesPanel",
    "Table",
    "markdown_table",
    "render_figure",
    "wilson_interval",
    "write_markdown",
]


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval (lo, hi) of a success rate, ``successes`` out of ``n``
    (z = 1.96: 95 %). Unlike the normal approximation it stays inside [0, 1] and is
    not empty at 0 or n successes."""
    if n <= 0:
        raise ValueError(f"a rate needs at least one trial, got n = {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, {n}], got {successes}")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True, eq=False)
class Line:
    """A polyline (N, 2) in metres; ``style`` is a matplotlib format string."""

    xy: npt.NDArray[np.float64]
    label: str
    style: str = "-"
    color: str | None = None
    width: float = 1.8


@dataclass(frozen=True)
class Disc:
    """A disc obstacle (m); ``kind`` picks its colour: unknown, moving, agv."""

    x: float
    y: float
    r: float
    kind: str = "unknown"


@dataclass(frozen=True, eq=False)
class MapPanel:
    """A grid map (``blocked[y, x]``, cells of ``resolution`` m, origin at 0) with overlays.

    ``shade``: cells (``[y, x]``) to tint, labelled ``shade_label`` (a search's
    expanded nodes); ``collisions``: points (m) marked with a cross.
    """

    title: str
    blocked: npt.NDArray[np.bool_]
    resolution: float = 1.0
    lines: tuple[Line, ...] = ()
    discs: tuple[Disc, ...] = ()
    marks: tuple[tuple[float, float, str], ...] = ()
    shade: npt.NDArray[np.bool_] | None = None
    shade_label: str = "expanded nodes"
    collisions: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True, eq=False)
class SeriesPanel:
    """Curves over a common axis: ``series`` maps a label to (x (N,), y (N,)); ``colors``
    optionally maps a label to its colour."""

    title: str
    xlabel: str
    ylabel: str
    series: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]
    colors: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class BarPanel:
    """Grouped bars: ``values[group][label]``, with ``intervals[group][label]`` (lo, hi)
    drawn as error bars where given."""

    title: str
    ylabel: str
    values: dict[str, dict[str, float]]
    intervals: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ScatterPanel:
    """Paired values: ``series`` maps a label to (x (N,), y (N,)), one point per pair;
    ``diagonal`` draws y = x (on it the two are equal)."""

    title: str
    xlabel: str
    ylabel: str
    series: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]
    diagonal: bool = True


Panel = MapPanel | SeriesPanel | BarPanel | ScatterPanel

_DISC_COLOURS = {"unknown": "#d62728", "moving": "#ff7f0e", "agv": "#1f77b4"}
_DISC_LABELS = {"unknown": "unknown static obstacle", "moving": "moving obstacle (start)",
                "agv": "AGV"}


def _legend_below(ax: Axes, n: int) -> None:
    """The legend under the axes and their x label, outside the data (two columns when
    long)."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=7,
              ncol=2 if n > 6 else 1, frameon=False)


def _draw_map(ax: Axes, p: MapPanel) -> None:
    h, w = p.blocked.shape
    ax.imshow(p.blocked, origin="lower", cmap="Greys", vmin=0, vmax=1.4,
              extent=(0, w * p.resolution, 0, h * p.resolution), interpolation="nearest")
    ax.set_xticks(np.arange(0, w * p.resolution + 1e-9, max(1, w // 10) * p.resolution))
    ax.set_yticks(np.arange(0, h * p.resolution + 1e-9, max(1, h // 10) * p.resolution))
    ax.grid(True, color="#cccccc", linewidth=0.3)
    if p.shade is not None and p.shade.any():
        tint = np.zeros((h, w, 4))
        tint[p.shade] = (0.12, 0.47, 0.71, 0.28)
        ax.imshow(tint, origin="lower", extent=(0, w * p.resolution, 0, h * p.resolution),
                  interpolation="nearest", zorder=2)
        ax.add_patch(Rectangle((0, 0), 0, 0, color=(0.12, 0.47, 0.71, 0.28),
                                   label=f"{p.shade_label} ({int(p.shade.sum())})"))
    labelled: set[str] = set()
    for d in p.discs:
        label = None if d.kind in labelled else _DISC_LABELS.get(d.kind, d.kind)
        labelled.add(d.kind)
        ax.add_patch(Circle((d.x, d.y), d.r, color=_DISC_COLOURS.get(d.kind, "k"), alpha=0.75,
                            zorder=3, label=label))
    for line in p.lines:
        ax.plot(line.xy[:, 0], line.xy[:, 1], line.style, color=line.color, lw=line.width,
                label=line.label, zorder=4)
    if p.collisions:
        xy = np.array(p.collisions)
        ax.plot(xy[:, 0], xy[:, 1], "X", color="#d62728", mec="k", mew=0.6, ms=9, zorder=6,
                label=f"collision ({len(xy)})")
    for x, y, text in p.marks:
        ax.plot([x], [y], "o", color="k", ms=5, zorder=5)
        ax.annotate(text, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlim(0, w * p.resolution)
    ax.set_ylim(0, h * p.resolution)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    handles = ax.get_legend_handles_labels()[0]
    if handles:
        _legend_below(ax, len(handles))


def _draw_series(ax: Axes, p: SeriesPanel) -> None:
    for label, (x, y) in p.series.items():
        ax.plot(x, y, label=label, lw=1.4, color=p.colors.get(label))
    ax.set_xlabel(p.xlabel)
    ax.set_ylabel(p.ylabel)
    ax.grid(True, color="#dddddd", linewidth=0.5)
    _legend_below(ax, len(p.series))


def _draw_scatter(ax: Axes, p: ScatterPanel) -> None:
    lo, hi = math.inf, -math.inf
    for label, (x, y) in p.series.items():
        ax.plot(x, y, "o", ms=4, alpha=0.75, label=f"{label} ({len(x)})")
        if len(x):
            lo = min(lo, float(np.min(x)), float(np.min(y)))
            hi = max(hi, float(np.max(x)), float(np.max(y)))
    if p.diagonal and math.isfinite(lo):
        pad = 0.05 * (hi - lo or 1.0)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "-", color="#888888", lw=0.8,
                label="equal (y = x)")
    ax.set_xlabel(p.xlabel)
    ax.set_ylabel(p.ylabel)
    ax.grid(True, color="#dddddd", linewidth=0.5)
    _legend_below(ax, len(p.series) + 1)


def _draw_bars(ax: Axes, p: BarPanel) -> None:
    groups = list(p.values)
    labels = sorted({k for g in p.values.values() for k in g})
    width = 0.8 / max(len(labels), 1)
    for i, label in enumerate(labels):
        xs = np.arange(len(groups)) + (i - (len(labels) - 1) / 2) * width
        vals = [p.values[g].get(label, 0.0) for g in groups]
        errs = [p.intervals.get(g, {}).get(label) for g in groups]
        yerr = None
        if any(e is not None for e in errs):
            yerr = np.array([[v - e[0], e[1] - v] if e is not None else [0.0, 0.0]
                             for v, e in zip(vals, errs, strict=True)]).T
        bars = ax.bar(xs, vals, width, label=label, yerr=yerr, capsize=3,
                      error_kw={"elinewidth": 0.8})
        ax.bar_label(bars, fmt="%.2f", fontsize=7, padding=2)
    ax.set_xticks(np.arange(len(groups)), groups)
    ax.set_ylabel(p.ylabel)
    ax.set_ylim(0, 1.15 if all(v <= 1.0 for g in p.values.values() for v in g.values())
                else None)
    _legend_below(ax, len(labels))
    ax.grid(True, axis="y", color="#dddddd", linewidth=0.5)


def render_figure(path: Path, panels: Sequence[Panel], *, title: str = "",
                  ncols: int | None = None, panel_size: float = 4.2) -> Path:
    """Draw ``panels`` side by side (wrapping after ``ncols``) into the PNG ``path``."""
    if not panels:
        raise ValueError("a figure needs at least one panel")
    n = len(panels)
    cols = ncols or n
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(panel_size * cols, panel_size * rows),
                             squeeze=False)
    try:
        for ax, p in zip(axes.flat, panels, strict=False):
            if isinstance(p, MapPanel):
                _draw_map(ax, p)
            elif isinstance(p, SeriesPanel):
                _draw_series(ax, p)
            elif isinstance(p, ScatterPanel):
                _draw_scatter(ax, p)
            else:
                _draw_bars(ax, p)
            ax.set_title(p.title, fontsize=10)
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        if title:
            fig.suptitle(title, fontsize=11)
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        # the legends stand below the axes: the saved box grows to hold them
        fig.savefig(path, dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


@dataclass(frozen=True)
class Table:
    """A Markdown table: ``rows`` of already formatted cells."""

    title: str
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""


@dataclass(frozen=True)
class Section:
    """A report section: heading, Markdown text, tables, then figure file names."""

    heading: str
    text: str = ""
    tables: tuple[Table, ...] = ()
    figures: tuple[str, ...] = field(default=())


def markdown_table(t: Table) -> str:
    """``t`` as a GitHub-flavoured Markdown table with its title and note."""
    for r in t.rows:
        if len(r) != len(t.headers):
            raise ValueError(f"table {t.title!r}: a row has {len(r)} cells, "
                             f"the header {len(t.headers)}")
    lines = [f"**{t.title}**", "", "| " + " | ".join(t.headers) + " |",
             "|" + "|".join("---" for _ in t.headers) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in t.rows]
    if t.note:
        lines += ["", t.note]
    return "\n".join(lines)


def write_markdown(path: Path, title: str, sections: Sequence[Section], *,
                   preamble: str = "") -> Path:
    """Write the report: a title, a preamble, then each section with tables and figures."""
    parts = [f"# {title}", ""]
    if preamble:
        parts += [preamble, ""]
    for s in sections:
        parts += [f"## {s.heading}", ""]
        if s.text:
            parts += [s.text, ""]
        for t in s.tables:
            parts += [markdown_table(t), ""]
        for f in s.figures:
            parts += [f"![{f}]({f})", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(parts).rstrip() + "\n", encoding="utf-8")
    return path
