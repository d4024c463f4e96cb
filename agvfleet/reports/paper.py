"""Markdown and PNG writers for the paper reproduction (``agvfleet paper``).

Plain data in, files out: the experiments (``sim.paper.experiments``) fill the
dataclasses below; this module only draws and writes. matplotlib runs with the
Agg backend, so no display is needed.

Example::

    render_figure(out / "fig6.png", [MapPanel("A*", blocked, lines=(Line(xy, "path"),))])
    write_markdown(out / "REPORT.md", "# Report", [Section("Table 1", "...", (table,))])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.patches import Circle

__all__ = [
    "BarPanel",
    "Disc",
    "Line",
    "MapPanel",
    "Section",
    "SeriesPanel",
    "Table",
    "markdown_table",
    "render_figure",
    "write_markdown",
]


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
    """A grid map (``blocked[y, x]``, cells of ``resolution`` m, origin at 0) with overlays."""

    title: str
    blocked: npt.NDArray[np.bool_]
    resolution: float = 1.0
    lines: tuple[Line, ...] = ()
    discs: tuple[Disc, ...] = ()
    marks: tuple[tuple[float, float, str], ...] = ()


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
    """Grouped bars: ``values[group][label]``."""

    title: str
    ylabel: str
    values: dict[str, dict[str, float]]


Panel = MapPanel | SeriesPanel | BarPanel

_DISC_COLOURS = {"unknown": "#d62728", "moving": "#ff7f0e", "agv": "#1f77b4"}


def _draw_map(ax: Axes, p: MapPanel) -> None:
    h, w = p.blocked.shape
    ax.imshow(p.blocked, origin="lower", cmap="Greys", vmin=0, vmax=1.4,
              extent=(0, w * p.resolution, 0, h * p.resolution), interpolation="nearest")
    ax.set_xticks(np.arange(0, w * p.resolution + 1e-9, max(1, w // 10) * p.resolution))
    ax.set_yticks(np.arange(0, h * p.resolution + 1e-9, max(1, h // 10) * p.resolution))
    ax.grid(True, color="#cccccc", linewidth=0.3)
    for d in p.discs:
        ax.add_patch(Circle((d.x, d.y), d.r, color=_DISC_COLOURS.get(d.kind, "k"), alpha=0.75,
                            zorder=3))
    for line in p.lines:
        ax.plot(line.xy[:, 0], line.xy[:, 1], line.style, color=line.color, lw=line.width,
                label=line.label, zorder=4)
    for x, y, text in p.marks:
        ax.plot([x], [y], "o", color="k", ms=5, zorder=5)
        ax.annotate(text, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlim(0, w * p.resolution)
    ax.set_ylim(0, h * p.resolution)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if p.lines:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)


def _draw_series(ax: Axes, p: SeriesPanel) -> None:
    for label, (x, y) in p.series.items():
        ax.plot(x, y, label=label, lw=1.4, color=p.colors.get(label))
    ax.set_xlabel(p.xlabel)
    ax.set_ylabel(p.ylabel)
    ax.grid(True, color="#dddddd", linewidth=0.5)
    ax.legend(fontsize=7)


def _draw_bars(ax: Axes, p: BarPanel) -> None:
    groups = list(p.values)
    labels = sorted({k for g in p.values.values() for k in g})
    width = 0.8 / max(len(labels), 1)
    for i, label in enumerate(labels):
        xs = np.arange(len(groups)) + (i - (len(labels) - 1) / 2) * width
        vals = [p.values[g].get(label, 0.0) for g in groups]
        bars = ax.bar(xs, vals, width, label=label)
        ax.bar_label(bars, fmt="%.2f", fontsize=7)
    ax.set_xticks(np.arange(len(groups)), groups)
    ax.set_ylabel(p.ylabel)
    ax.legend(fontsize=7)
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
            else:
                _draw_bars(ax, p)
            ax.set_title(p.title, fontsize=10)
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        if title:
            fig.suptitle(title, fontsize=11)
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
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
