"""The figure of a fleet-size search (``agvfleet size``): jobs per hour, lead time p95,
backlog and utilisation against fleet size, one point per shift, green where the shift
carried the plan and red where it missed, the bar's bounds dashed and the answer marked.
matplotlib runs with the Agg backend: files only, never a window."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window

import matplotlib.pyplot as plt
from matplotlib.artist import Artist
from matplotlib.ticker import MaxNLocator

from sim.campaign import Bar, ShiftRecord, backlog_hours, verdict

__all__ = ["plot_fleet_size"]

_PANELS = (  # (KPI or derived figure, axis label, the bar's bound on it)
    ("completed_per_hour", "jobs done per hour", None),
    ("lead_time_p95_s", "lead time p95 (s)", "lead"),
    ("backlog_h", "backlog at the end (h of work)", "backlog"),
    ("utilisation", "utilisation (busy share)", None),
)


def plot_fleet_size(records: list[ShiftRecord], bar: Bar, answer: int | None, title: str,
                    path: Path) -> None:
    """Write the search's figure to ``path`` (PNG); a figure without a finite value (no job
    done: no lead time, an endless backlog) is drawn at the top of its panel."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for ax, (key, label, bound) in zip(axes.flat, _PANELS, strict=True):
        values = [(int(r["kpis"]["agvs"]),  # type: ignore[call-overload]
                   _figure(r, key), verdict([r["kpis"]], bar).carries) for r in records]
        finite = [v for _, v, _ in values if math.isfinite(v)]
        limit = bar.lead_time_p95_s if bound == "lead" else bar.backlog_h if bound else None
        top = max([*finite, limit or 0.0]) * 1.15 or 1.0
        for carries, colour, name in ((True, "tab:green", "carries the plan"),
                                      (False, "tab:red", "misses the bar")):
            points = [(n, v) for n, v, c in values if c is carries and math.isfinite(v)]
            ax.scatter([n for n, _ in points], [v for _, v in points], color=colour,
                       label=name, zorder=3, s=28)
            endless = [n for n, v, c in values if c is carries and not math.isfinite(v)]
            if endless:
                ax.scatter(endless, [top] * len(endless), color=colour, marker="^", zorder=3,
                           s=40, label="none (no job done), drawn at the top")
        if limit is not None:
            ax.axhline(limit, color="grey", linestyle="--", linewidth=1, label="the bar's bound")
        if answer is not None:
            ax.axvline(answer, color="tab:blue", linewidth=1, alpha=0.6,
                       label=f"answer: {answer} AGVs")
        ax.set_ylim(0, top * 1.08)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))   # fleet sizes are whole
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("fleet size (AGVs)")
    legend: dict[str, Artist] = {}
    for ax in axes.flat:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(text, handle)
    fig.legend(list(legend.values()), list(legend), loc="lower center", ncol=len(legend),
               fontsize=8, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _figure(record: ShiftRecord, key: str) -> float:
    """One shift's figure for a panel (inf where there is none)."""
    if key == "backlog_h":
        return backlog_hours(record["kpis"])
    value = record["kpis"][key]
    return math.inf if value is None else float(value)  # type: ignore[arg-type]
