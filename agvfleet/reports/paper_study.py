"""``agvfleet paper``: run every experiment and write REPORT.md with its PNG figures.

The experiments come from :mod:`sim.paper.experiments`, the drawing and the
Markdown from :mod:`agvfleet.reports.paper`. Every row of Tables 1 and 3 and of
section 3.2 for which the paper gives a value has it beside ours (:data:`PAPER`),
with the difference in percent both ways (ours against the paper's, the paper's
against ours) and whether our result goes the paper's way: the direction of the
paper's change against the row it is compared with (:data:`REFERENCE`).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agvfleet.reports.paper import (
    BarPanel,
    Disc,
    Line,
    MapPanel,
    ScatterPanel,
    Section,
    SeriesPanel,
    Table,
    render_figure,
    wilson_interval,
    write_markdown,
)
from planner.dwa import DwaConfig
from planner.fusion_kernel import suffix_lengths
from planner.fusion_types import FusionConfig
from sim.paper.experiments import (
    MET_WITHIN_M,
    RADIUS,
    RANDOM_CONTROLLERS,
    Layout,
    PlanRow,
    RunRow,
    TrialRow,
    layouts,
    obstacles_met,
    paper_scenario,
    random_study,
    table1,
    table3,
    table_dwa,
)
from sim.paper.maps import PAPER_MAP_A, PAPER_MAP_R
from sim.paper.world import Scenario

__all__ = ["PAPER", "REFERENCE", "Compared", "compare", "pct", "run_all"]

#: the paper's values: (table, method) -> quantity -> value. Lengths m, times s (its
#: "path search time", MATLAB), nearest obstacle m; ``nearest change`` is the only
#: nearest-obstacle figure section 3.2 gives (improved against traditional DWA).
PAPER: dict[tuple[str, str], dict[str, float]] = {
    ("table 1", "traditional A*"): {"length": 17.556, "time": 16.11, "nearest": 0.0},
    ("table 1", "improved A*"): {"length": 16.728, "time": 15.35, "nearest": 0.5},
    ("section 3.2", "traditional DWA"): {"length": 19.255},
    ("section 3.2", "improved DWA"): {"length": 16.401, "nearest change": 0.56},
    ("table 3", "improved A* alone"): {"length": 16.728, "time": 15.35, "nearest": 0.0},
    ("table 3", "improved DWA alone"): {"length": 19.575, "time": 33.93, "nearest": 0.34},
    ("table 3", "fusion (improved A* + improved DWA)"): {"length": 16.617, "time": 14.84,
                                                        "nearest": 0.48},
}
#: the row each method is compared with, in the paper and here: (table, method) -> method
REFERENCE: dict[tuple[str, str], str] = {
    ("table 1", "improved A*"): "traditional A*",
    ("section 3.2", "improved DWA"): "traditional DWA",
    ("table 3", "improved DWA alone"): "improved A* alone",
    ("table 3", "fusion (improved A* + improved DWA)"): "improved DWA alone",
}
_QUANTITY = {"length": "path length (m)", "time": "time (s)",
             "nearest": "nearest obstacle (m)"}
_DWA_COLOURS = ("#9467bd", "#2ca02c")
_T3_COLOURS = ("#8c564b", "#2ca02c", "#1f77b4")
_FUSION = "fusion (improved A* + improved DWA)"


def _f(x: float, nd: int = 2) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{nd}f}"


def pct(new: float, old: float) -> str:
    """The change from ``old`` to ``new`` in percent, signed (``n/a`` from zero)."""
    if not (math.isfinite(new) and math.isfinite(old)) or old == 0:
        return "n/a"
    change = 100.0 * (new - old) / abs(old)
    return f"{change:+.1f} %" if abs(change) < 1e4 else f"{change:+.2e} %"


@dataclass(frozen=True)
class Compared:
    """One quantity of one row set beside the paper's: ``ours`` and ``paper`` (nan where
    the paper gives none), and the change of each against its reference row (nan where
    there is none)."""

    map_name: str
    method: str
    quantity: str
    ours: float
    paper: float
    ours_change: float
    paper_change: float
    reference: str
    failed: str = ""

    @property
    def same_way(self) -> str:
        """Whether our change against the reference has the paper's sign: yes, no,
        ``reference`` (the row others are compared with) or ``-`` (nothing to compare,
        or a run that did not reach the goal: ``failed`` names it)."""
        if not self.reference:
            return "reference"
        if self.failed:
            return f"- ({self.failed} did not reach the goal)"
        if not (math.isfinite(self.ours_change) and math.isfinite(self.paper_change)):
            return "-"
        if self.paper_change == 0:
            return "yes" if self.ours_change == 0 else "no"
        return "yes" if self.ours_change * self.paper_change > 0 else "no"


def compare(table: str, map_name: str, ours: dict[str, dict[str, float]]) -> list[Compared]:
    """Set ``ours[method][quantity]`` beside :data:`PAPER` for ``table`` on one map: one
    :class:`Compared` per quantity the paper gives (or compares) for a method we ran.
    A driven run may say ``reached`` (1 or 0): one that did not reach the goal is not
    compared for direction."""
    out = []
    for (tab, method), values in PAPER.items():
        if tab != table or method not in ours:
            continue
        ref = REFERENCE.get((tab, method), "")
        mine = ours[method]
        for q in ("length", "time", "nearest"):
            paper = values.get(q, math.nan)
            change_given = q == "nearest" and "nearest change" in values
            if (not math.isfinite(paper) and not change_given) or q not in mine:
                continue
            ours_change = paper_change = math.nan
            if ref and ref in ours:
                ours_change = mine[q] - ours[ref][q]
                paper_ref = PAPER[(tab, ref)].get(q, math.nan)
                paper_change = values["nearest change"] if change_given \
                    else paper - paper_ref
            failed = ", ".join(m for m in (ref, method) if m in ours
                               and ours[m].get("reached", 1.0) == 0.0)
            out.append(Compared(map_name, method, q, mine[q], paper, ours_change,
                                paper_change, ref, failed if ref else ""))
    return out


def _num(x: float) -> str:
    """A value of a comparison table: three decimals, or three figures when smaller than
    one thousandth (a search time in seconds)."""
    if not math.isfinite(x):
        return "-"
    return f"{x:.3g}" if 0 < abs(x) < 1e-3 else f"{x:.3f}"


def _change_cell(change: float, base: float) -> str:
    if not math.isfinite(change):
        return "-"
    rel = pct(base + change, base) if math.isfinite(base) else "n/a"
    sign = "+" if change >= 0 else ""
    return f"{sign}{_num(change)} ({rel})"


def _compared_table(title: str, rows: Sequence[Compared],
                    ours_base: dict[tuple[str, str, str], float],
                    paper_base: dict[tuple[str, str], float], note: str) -> Table:
    body = []
    for c in rows:
        ob = ours_base.get((c.map_name, c.reference, c.quantity), math.nan)
        pb = paper_base.get((c.reference, c.quantity), math.nan)
        if c.method == "improved DWA" and c.quantity == "nearest":
            # section 3.2 gives the change only: +0.56 m, +56 %
            pb = 1.0
        body.append((c.map_name, c.method, _QUANTITY[c.quantity], _num(c.ours),
                     _num(c.paper), pct(c.ours, c.paper), pct(c.paper, c.ours),
                     c.reference or "-", _change_cell(c.ours_change, ob),
                     _change_cell(c.paper_change, pb), c.same_way))
    return Table(title, ("map", "method", "quantity", "ours", "paper", "ours vs paper",
                         "paper vs ours", "compared with", "our change",
                         "paper's change", "the paper's way?"), tuple(body), note)


def _compare_section(table: str, per_map: dict[str, dict[str, dict[str, float]]],
                     title: str, note: str) -> Table:
    rows: list[Compared] = []
    ours_base: dict[tuple[str, str, str], float] = {}
    for m, ours in per_map.items():
        rows += compare(table, m, ours)
        for method, qs in ours.items():
            for q, v in qs.items():
                ours_base[(m, method, q)] = v
    paper_base = {(method, q): v for (tab, method), qs in PAPER.items() if tab == table
                  for q, v in qs.items()}
    return _compared_table(title, rows, ours_base, paper_base, note)


_COMPARE_NOTE = (
    "Ours vs paper: (ours - paper) / paper; paper vs ours: (paper - ours) / ours. Our "
    "change and the paper's: the row's value minus that of the row it is compared with, "
    "in the quantity's unit (in percent of that row). The paper's way: our change has "
    "the sign of the paper's.")


def _paper_cell(table: str, method: str) -> str:
    v = PAPER.get((table, method))
    if not v:
        return "-"
    parts = [f"{v['length']:.3f} m" if "length" in v else "",
             f"{v['time']:.2f} s" if "time" in v else "",
             f"nearest {v['nearest']:.2f} m" if "nearest" in v else "",
             f"nearest {v['nearest change']:+.2f} m" if "nearest change" in v else ""]
    return ", ".join(p for p in parts if p)


def _table1(rows: list[PlanRow]) -> Table:
    body = tuple((r.map_name, r.method, _f(r.length_m, 3), _f(r.search_ms, 3),
                  _f(r.total_ms, 3), _f(r.min_clearance_m), str(r.turns),
                  _f(r.total_turn_deg, 0), str(r.expanded), _paper_cell("table 1", r.method))
                 for r in rows)
    return Table("Table 1. Traditional A* against improved A*",
                 ("map", "method", "length (m)", "search (ms)", "search + smoothing (ms)",
                  "nearest obstacle (m)", "turns", "total turn (deg)", "expanded",
                  "paper (length, search time, nearest obstacle)"), body,
                 "Traditional A*: 8-connected, corners allowed, no smoothing. Improved A*: "
                 "obstacle-rate weighted heuristic (weight clamp(1/Q, 1, 1.5)), strict corner "
                 "rule, smoothing (collinear removal, line-of-sight shortcuts, midpoint "
                 "refinement). Times are medians of 21 runs on this machine; the paper's are "
                 "MATLAB seconds, most likely with the run's animation. Nearest obstacle: "
                 "from the path to the nearest blocked cell's square.")


def _runs_table(title: str, rows: list[RunRow], table: str, note: str) -> Table:
    body = tuple((r.name, "yes" if r.episode.reached else "no", str(r.episode.collisions),
                  _f(r.episode.length_m, 3), _f(r.episode.time_s, 1), _f(r.episode.min_gap_m),
                  str(r.replans), str(r.recoveries), _paper_cell(table, r.name))
                 for r in rows)
    return Table(title, ("run", "goal reached", "collisions", "path length (m)", "time (s)",
                         "nearest obstacle gap (m)", "replans", "recoveries",
                         "paper (length, time, nearest obstacle)"), body, note)


def _run_values(rows: list[RunRow]) -> dict[str, dict[str, float]]:
    return {r.name: {"length": r.episode.length_m, "time": r.episode.time_s,
                     "nearest": r.episode.min_gap_m, "reached": float(r.episode.reached)}
            for r in rows}


def _discs(scn: Scenario) -> tuple[Disc, ...]:
    return tuple(Disc(float(x), float(y), float(r), "unknown") for x, y, r in scn.unknown)


def _fig6(out: Path, plans: list[PlanRow], maps: dict[str, Layout]) -> str:
    panels = []
    for r in plans:
        g = maps[r.map_name].grid
        pts = g.cells_to_world(r.plan.waypoints if r.method == "improved A*" else r.plan.cells)
        panels.append(MapPanel(f"{r.method}, map {r.map_name}: {r.length_m:.2f} m, "
                               f"{r.turns} turns", g.blocked,
                               lines=(Line(pts, r.method, "-o", width=1.5),),
                               marks=((pts[0, 0], pts[0, 1], "S"), (pts[-1, 0], pts[-1, 1], "G")),
                               shade=r.expanded_mask))
    render_figure(out / "fig6_astar.png", panels, ncols=2,
                  title="Traditional and improved A*, expanded nodes shaded (cf. paper Fig. 6)")
    return "fig6_astar.png"


def _trajectory_panel(title: str, scn: Scenario, rows: list[RunRow],
                      colors: tuple[str, ...]) -> MapPanel:
    lines = []
    hits: list[tuple[float, float]] = []
    for r, c in zip(rows, colors, strict=False):
        lines.append(Line(r.episode.poses[:, :2], f"{r.name} ({r.episode.length_m:.1f} m, "
                          f"{r.episode.time_s:.0f} s)", "-", c))
        if r.global_path is not None:
            lines.append(Line(r.global_path, f"{r.name}: first global path", ":", c, 1.0))
        hits += list(r.episode.contact_points)
    if scn.movers and rows:
        track = rows[0].episode.mover_tracks[:, 0, :]
        lines.append(Line(track, "moving obstacle track", "--", "#ff7f0e", 1.0))
    discs = _discs(scn) + tuple(Disc(m.a[0], m.a[1], m.radius, "moving") for m in scn.movers)
    s, g = scn.start, scn.goal
    return MapPanel(title, scn.grid.blocked, lines=tuple(lines), discs=discs,
                    marks=((s[0], s[1], "S"), (g[0], g[1], "G")), collisions=tuple(hits))


def _speeds(rows: list[RunRow], colors: tuple[str, ...]) -> SeriesPanel:
    series = {}
    for r in rows:
        p, t = r.episode.poses, r.episode.times
        if len(p) > 1:
            v = np.hypot(*np.diff(p[:, :2], axis=0).T) / np.diff(t)
            series[r.name] = (t[1:], v)
    return SeriesPanel("speed over time", "t (s)", "v (m/s)", series,
                       {r.name: c for r, c in zip(rows, colors, strict=False)})


MapKey = tuple[int, int]
"""A random map: its seed and its index among that seed's maps of its size."""


def _by_trial(rows: list[TrialRow], size: int, ctl: str, *, dressed: bool = True
              ) -> dict[MapKey, TrialRow]:
    return {(r.seed, r.trial): r for r in rows
            if r.size == size and r.controller == ctl and r.dressed == dressed}


def _both_succeeded(a: dict[MapKey, TrialRow], b: dict[MapKey, TrialRow]) -> list[MapKey]:
    """The trials (of :func:`_by_trial`) on which both controllers succeeded: the pairs
    the paired table and the text compare."""
    return [t for t in a if a[t].success and t in b and b[t].success]


def _met(rows: Iterable[TrialRow]) -> tuple[int, int]:
    """The unknown discs and the movers met on the way, summed over ``rows``."""
    discs = movers = 0
    for r in rows:
        discs += r.discs_met
        movers += r.movers_met
    return discs, movers


@dataclass(frozen=True)
class ClearPairs:
    """The paired maps (fusion and improved DWA both succeeded) that both also drove
    without the unknown discs and movers, with each one's four drives: medians of length
    (m) and time (s) with them (``*_with``) and without, and the median per-map cost
    (with minus without) of dealing with them."""

    maps: int
    fusion_with: tuple[float, float]
    fusion_without: tuple[float, float]
    dwa_with: tuple[float, float]
    dwa_without: tuple[float, float]
    fusion_cost: tuple[float, float]
    dwa_cost: tuple[float, float]


def clear_pairs(study: list[TrialRow], size: int) -> ClearPairs | None:
    """:class:`ClearPairs` of one map size, None where no map has all four drives."""
    fus = _by_trial(study, size, "fusion")
    dwa = _by_trial(study, size, "improved DWA")
    fus0 = _by_trial(study, size, "fusion", dressed=False)
    dwa0 = _by_trial(study, size, "improved DWA", dressed=False)
    maps = [t for t in _both_succeeded(fus, dwa)
            if t in fus0 and fus0[t].success and t in dwa0 and dwa0[t].success]
    if not maps:
        return None

    def med(rows: dict[MapKey, TrialRow]) -> tuple[float, float]:
        return (_median([rows[t].length_m for t in maps]),
                _median([rows[t].time_s for t in maps]))

    def cost(dressed: dict[MapKey, TrialRow], clear: dict[MapKey, TrialRow]
             ) -> tuple[float, float]:
        return (_median([dressed[t].length_m - clear[t].length_m for t in maps]),
                _median([dressed[t].time_s - clear[t].time_s for t in maps]))

    return ClearPairs(len(maps), med(fus), med(fus0), med(dwa), med(dwa0),
                      cost(fus, fus0), cost(dwa, dwa0))


def _clear_table(study: list[TrialRow]) -> Table | None:
    body = []
    for size in sorted({r.size for r in study}):
        c = clear_pairs(study, size)
        if c is None:
            continue
        body.append((f"{size} x {size}", str(c.maps),
                     _f(c.fusion_without[0]), _f(c.dwa_without[0]),
                     pct(c.fusion_without[0], c.dwa_without[0]),
                     _f(c.fusion_without[1], 1), _f(c.dwa_without[1], 1),
                     pct(c.fusion_without[1], c.dwa_without[1]),
                     _f(c.fusion_with[1], 1), _f(c.dwa_with[1], 1),
                     f"{c.fusion_cost[0]:+.2f} m, {c.fusion_cost[1]:+.1f} s",
                     f"{c.dwa_cost[0]:+.2f} m, {c.dwa_cost[1]:+.1f} s"))
    if not body:
        return None
    return Table("Random maps, paired, driven again without the unknown discs and movers",
                 ("maps", "paired maps both also succeeded on, without them",
                  "fusion length (m), median, without", "improved DWA length (m), median, "
                  "without", "fusion vs improved DWA (median length, without)",
                  "fusion time (s), median, without", "improved DWA time (s), median, "
                  "without", "fusion vs improved DWA (median time, without)",
                  "fusion time (s), median, with them", "improved DWA time (s), median, "
                  "with them", "what they cost the fusion (median per map)",
                  "what they cost improved DWA (median per map)"),
                 tuple(body),
                 "The maps of the paired table for the fusion and improved DWA, each "
                 "driven again by both on the same map with the same start and goal but "
                 "no unknown disc and no mover. Cost: the drive with them less the drive "
                 "without, per map, then the median. The discs and movers are placed on "
                 "and across the fusion's global path, so this separates what the global "
                 "path and the driving take from what the unknown obstacles take.")


def _median(xs: Sequence[float]) -> float:
    return statistics.median(xs) if xs else math.nan


def _mean(xs: Sequence[float]) -> float:
    return statistics.fmean(xs) if xs else math.nan


def study_tables(rows: list[TrialRow]) -> tuple[Table, Table, BarPanel, list[ScatterPanel]]:
    """The random study's tables (each controller's rates; the fusion paired with each
    DWA), its rate bars and its paired scatter plots, from the rows driven with the
    unknown discs and movers (``dressed``) only."""
    body = []
    bars: dict[str, dict[str, float]] = {}
    errs: dict[str, dict[str, tuple[float, float]]] = {}
    sizes = sorted({r.size for r in rows})
    ctls = [c for c in RANDOM_CONTROLLERS if any(r.controller == c for r in rows)]
    for size in sizes:
        for ctl in ctls:
            sel = list(_by_trial(rows, size, ctl).values())
            n = len(sel)
            ok = [r for r in sel if r.success]
            lo, hi = wilson_interval(len(ok), n)
            coll = sum(r.collisions > 0 for r in sel)
            clo, chi = wilson_interval(coll, n)
            kinds = [k for r in sel for k in r.contacts]
            at_rest = sum(v <= 0.1 for r in sel for v in r.contact_speeds)
            breakdown = ", ".join(f"{kinds.count(k)} {k}" for k in ("wall", "unknown", "mover")
                                  if k in kinds) or "none"
            body.append((f"{size} x {size}", ctl, str(n),
                         f"{len(ok) / n:.2f} [{lo:.2f}, {hi:.2f}]",
                         _f(sum(r.reached for r in sel) / n),
                         f"{coll / n:.2f} [{clo:.2f}, {chi:.2f}]",
                         f"{breakdown} ({at_rest} at rest)",
                         _f(_mean([r.length_m for r in ok])), _f(_mean([r.time_s for r in ok]), 1)))
            group = f"{size} x {size}"
            bars.setdefault(f"{group}\nsuccess", {})[ctl] = len(ok) / n
            errs.setdefault(f"{group}\nsuccess", {})[ctl] = (lo, hi)
            bars.setdefault(f"{group}\ncollision", {})[ctl] = coll / n
            errs.setdefault(f"{group}\ncollision", {})[ctl] = (clo, chi)
    table = Table("Random maps: the fusion planner against improved and traditional DWA",
                  ("maps", "controller", "runs", "success rate [95 % Wilson]", "reached rate",
                   "collision rate [95 % Wilson]", "contacts", "length (m), own successes",
                   "time (s), own successes"), tuple(body),
                  "Success: the goal reached within the time limit (6 s per metre of map side) "
                  "with no collision. Collision rate: share of runs with at least one contact. "
                  "Brackets: the 95 % Wilson score interval of the rate. Contacts: what each "
                  "contact was with, and how many came while the AGV was at rest (<= 0.1 m/s: "
                  "a mover walked into it; the movers do not avoid). Lengths and times are "
                  "means over the controller's own successes, each on its own set of maps: "
                  "the paired table compares like with like.")
    pair_body = []
    lengths: dict[str, tuple[list[float], list[float]]] = {}
    times: dict[str, tuple[list[float], list[float]]] = {}
    for size in sizes:
        fus = _by_trial(rows, size, "fusion")
        for other in ctls[1:]:
            oth = _by_trial(rows, size, other)
            both = _both_succeeded(fus, oth)
            fl, ol = [fus[t].length_m for t in both], [oth[t].length_m for t in both]
            ft, ot = [fus[t].time_s for t in both], [oth[t].time_s for t in both]
            faster = sum(a <= b for a, b in zip(ft, ot, strict=True))
            met_f = _met(fus[t] for t in both)
            met_o = _met(oth[t] for t in both)
            pair_body.append((f"{size} x {size}", f"fusion vs {other}", str(len(both)),
                              _f(_mean(fl)), _f(_mean(ol)), pct(_mean(fl), _mean(ol)),
                              _f(_median(fl)), _f(_median(ol)), pct(_median(fl), _median(ol)),
                              _f(_mean(ft), 1), _f(_mean(ot), 1), pct(_mean(ft), _mean(ot)),
                              _f(_median(ft), 1), _f(_median(ot), 1),
                              pct(_median(ft), _median(ot)), f"{faster} of {len(both)}",
                              f"{met_f[0]} + {met_f[1]}", f"{met_o[0]} + {met_o[1]}"))
            key = f"{other}, {size} x {size}"
            lengths[key] = (ol, fl)
            times[key] = (ot, ft)
    paired = Table("Random maps, paired: the fusion and each DWA on the maps where both "
                   "succeeded",
                   ("maps", "pair", "maps both succeeded", "fusion length (m), mean",
                    "other length (m), mean", "fusion vs other (mean length)",
                    "fusion length (m), median", "other length (m), median",
                    "fusion vs other (median length)", "fusion time (s), mean",
                    "other time (s), mean", "fusion vs other (mean time)",
                    "fusion time (s), median", "other time (s), median",
                    "fusion vs other (median time)", "fusion as fast or faster",
                    "fusion met (discs + movers)", "other met (discs + movers)"),
                   tuple(pair_body),
                   "Means and medians over the same maps; fusion vs other: "
                   "(fusion - other) / other. Met: the unknown discs and movers whose gap to "
                   f"the footprint came under {MET_WITHIN_M:g} m on the way, summed over "
                   "the maps. "
                   "The scatter plots show every pair (below the diagonal: the fusion "
                   "shorter or faster).")
    scatters = [
        ScatterPanel("paired path length", "DWA alone (m)", "fusion (m)",
                     {k: (np.array(a), np.array(b)) for k, (a, b) in lengths.items()}),
        ScatterPanel("paired time to goal", "DWA alone (s)", "fusion (s)",
                     {k: (np.array(a), np.array(b)) for k, (a, b) in times.items()}),
    ]
    return table, paired, BarPanel("random maps: success and collision rates "
                                   "(95 % Wilson intervals)", "rate", bars, errs), scatters


def _dwa_figure(out: Path, name: str, lay: Layout, rows: list[RunRow]) -> str:
    scn = paper_scenario(lay, unknown=True, mover=False)
    render_figure(out / name,
                  [_trajectory_panel(f"map {lay.name}: traditional vs improved DWA", scn, rows,
                                     _DWA_COLOURS),
                   _speeds(rows, _DWA_COLOURS)],
                  title=f"DWA alone on map {lay.name}, unknown obstacles (red) "
                        "(cf. paper Fig. 7)")
    return name


def _fusion_figure(out: Path, name: str, lay: Layout, rows: list[RunRow]) -> str:
    scn = paper_scenario(lay, unknown=True, mover=True)
    render_figure(out / name,
                  [_trajectory_panel(r.name, scn, [r], (c,)) for r, c in
                   zip(rows[:3], _T3_COLOURS, strict=True)]
                  + [_speeds(rows[:3], _T3_COLOURS)], ncols=2,
                  title=f"Map {lay.name}: unknown obstacles (red) and a moving obstacle "
                        "(orange) (cf. paper Fig. 9)")
    return name


STUDY_SEEDS = (1, 2, 3)
"""The random-map study's seeds by default: one seed's paired maps are too few to tell
planners a few percent apart."""


def _seed_list(seeds: tuple[int, ...]) -> str:
    return ", ".join(str(s) for s in seeds)


def run_all(out_dir: Path, *, maps_per_size: int = 60, seeds: tuple[int, ...] = STUDY_SEEDS,
            progress: Callable[[str], None] | None = None) -> Path:
    """Run everything and write ``out_dir/REPORT.md`` and its figures; returns the report
    path. The random-map study draws ``maps_per_size`` maps of each size from each seed."""
    if maps_per_size < 1:
        raise ValueError(f"maps per size must be >= 1, got {maps_per_size}")
    if not seeds:
        raise ValueError("the random-map study needs at least one seed")
    say = progress or (lambda _msg: None)
    out_dir.mkdir(parents=True, exist_ok=True)
    maps = layouts()
    driven = ("R", "A")
    say("Table 1: traditional and improved A*")
    plans = table1(maps)
    say("section 3.2: traditional and improved DWA")
    dwa_rows = {m: table_dwa(maps[m]) for m in driven}
    say("Table 3: improved A* alone, improved DWA alone, fusion")
    t3 = {m: table3(maps[m]) for m in driven}
    say(f"random maps: {maps_per_size} per size and seed, seeds {_seed_list(seeds)}")
    study = random_study(maps_per_size, seeds=seeds, clear_pairs=True, progress=say)

    fig6 = _fig6(out_dir, plans, maps)
    fig7 = [_dwa_figure(out_dir, "fig7_dwa.png", maps["R"], dwa_rows["R"]),
            _dwa_figure(out_dir, "fig7_dwa_map_a.png", maps["A"], dwa_rows["A"])]
    fig9 = [_fusion_figure(out_dir, "fig9_fusion.png", maps["R"], t3["R"]),
            _fusion_figure(out_dir, "fig9_fusion_map_a.png", maps["A"], t3["A"])]
    table, paired, bars, scatters = study_tables(study)
    clear = _clear_table(study)
    render_figure(out_dir / "random_study.png", [bars], panel_size=5.0)
    render_figure(out_dir / "random_paired.png", scatters, panel_size=4.6,
                  title="Random maps where both succeeded: the fusion against DWA alone")

    t1_cmp = _compare_section(
        "table 1", {m: {r.method: {"length": r.length_m, "time": r.search_ms / 1e3,
                                   "nearest": r.min_clearance_m}
                        for r in plans if r.map_name == m} for m in maps},
        "Table 1 beside the paper's", _COMPARE_NOTE + " Time: the search alone, in seconds.")
    dwa_cmp = _compare_section(
        "section 3.2", {m: {r.name: {"length": r.episode.length_m,
                                     "nearest": r.episode.min_gap_m,
                                     "reached": float(r.episode.reached)} for r in rows}
                        for m, rows in dwa_rows.items()},
        "Section 3.2 beside the paper's", _COMPARE_NOTE + " The paper gives the improved "
        "DWA's nearest obstacle only as a change (+0.56 m, +56 %), so its row has no "
        "paper value and the percent of the paper's change is the paper's own.")
    t3_cmp = _compare_section(
        "table 3", {m: _run_values(rows) for m, rows in t3.items()},
        "Table 3 beside the paper's", _COMPARE_NOTE + " Time: ours is the time to the goal "
        "(simulated), the paper's its \"path search time\".")

    r = maps["R"]
    recon_plans = {p.method: p for p in plans if p.map_name == "R"}
    cfg = DwaConfig()
    setup = (
        f"All runs: one AGV, a disc of radius {RADIUS} m, unicycle kinematics stepped every "
        f"{cfg.control_period} s, the paper's Table 2 dynamics (v <= {cfg.max_speed} m/s, "
        f"|w| <= {cfg.max_yaw_rate} rad/s, {cfg.max_accel} m/s^2, {cfg.max_yaw_accel} rad/s^2, "
        f"prediction {cfg.predict_time} s) and weights (heading {cfg.heading_weight}, velocity "
        f"{cfg.velocity_weight}, known-obstacle distance {cfg.static_weight}, unknown-obstacle "
        f"distance {cfg.dynamic_weight}), {cfg.v_samples} x {cfg.w_samples} (v, w) samples, "
        f"rollouts checked every {cfg.rollout_dt} s. Unknown obstacles are discs that are not "
        "on the map; the sensor sees every disc within 8 m (at 2 m/s the AGV needs 4.4 m "
        "to stop), moving ones with their velocity. "
        "A collision is the start of a contact between the footprint and a wall or a disc; "
        "the simulated AGV drives on, so a run can count several (crosses in the figures).")
    sx, sy = r.grid.cell_to_world(*r.start)
    gx, gy = r.grid.cell_to_world(*r.goal)
    maps_text = (
        "The paper's maps are pictures only; their layouts, starts and goals are not in its "
        "text. **Map R is a reconstruction** of its set-up as close as the text allows: 20 x "
        "20 cells of 1 m, block obstacles at "
        f"{r.grid.obstacle_rate:.1%} of the cells, start cell {r.start} and goal cell "
        f"{r.goal} ({math.hypot(gx - sx, gy - sy):.2f} m apart) placed so that the "
        f"shortest grid path ({recon_plans['traditional A*'].length_m:.3f} m, traditional "
        f"A*) and the smoothed improved A* path "
        f"({recon_plans['improved A*'].length_m:.3f} m) are about as long as the paper's "
        f"(17.556 m and 16.728 m); three unknown static discs stand on the global path and "
        "one moving obstacle crosses it (Table 3; the paper's text says neither where nor "
        "how fast). The layout of the blocks is ours. Maps A and B keep the earlier "
        "corner-to-corner set-up (start cell (0, 0), goal (19, 19), a 27 m diagonal): A drawn "
        f"by hand ({maps['A'].grid.obstacle_rate:.1%} blocked), B denser "
        f"({maps['B'].grid.obstacle_rate:.1%}), random blocks from seed 2024 "
        "(`sim.paper.maps.paper_map_b`); their paths are nearly twice the paper's. Maps R and "
        "A, top row first (`#` blocked):\n\n```\nmap R                  map A\n"
        + "\n".join(f"{a}   {b}" for a, b in zip(PAPER_MAP_R.splitlines(),
                                                 PAPER_MAP_A.splitlines(), strict=True))
        + "\n```")
    t3_note = ("Replans and recoveries are the fusion planner's. Nearest obstacle gap: "
               "smallest distance between the footprint's edge and any wall or disc "
               "(negative: a contact).")
    sections = [
        Section("Set-up", setup),
        Section("Maps", maps_text),
        Section("Global planning: traditional and improved A* (Table 1)",
                tables=(_table1(plans), t1_cmp), figures=(fig6,)),
        Section("Local planning: traditional and improved DWA (section 3.2)",
                "Start to goal with no global path, among three unknown static discs "
                "(radius 0.4 m) standing on the global path the fusion planner would follow.",
                tables=(*(_runs_table(f"DWA alone among unknown obstacles, map {m}",
                                      rows, "section 3.2",
                                      "Nearest obstacle gap: smallest distance between "
                                      "the footprint's edge and any wall or disc.")
                          for m, rows in dwa_rows.items()), dwa_cmp),
                figures=tuple(fig7)),
        Section("Fusion: unknown static obstacles and one moving obstacle (Table 3)",
                "The three unknown discs, and one person (radius 0.3 m, 0.5 m/s) crossing "
                "the path square to it, 3 m either side, timed to meet an AGV cruising at "
                "1 m/s. *Improved A* alone* is the fusion planner's path follower with its "
                "sensor switched off.",
                tables=(*(_runs_table(f"Table 3 reproduced, map {m}", rows, "table 3",
                                      t3_note) for m, rows in t3.items()), t3_cmp),
                figures=tuple(fig9)),
        Section("Beyond the paper: random maps",
                f"{maps_per_size * len(seeds)} seeded random maps of each size ({maps_per_size}"
                f" from each of the seeds {_seed_list(seeds)}; 20 x 20 and 50 x 50, 1 m "
                "cells, obstacle rate drawn from [10 %, 25 %]), start at cell (1, 1), goal at "
                "the opposite corner; 2 unknown discs and 1 mover on 20 x 20, 5 and 3 on "
                "50 x 50, on and across the improved A* path (radius 0.3 to 0.5 m, movers "
                "0.3 to 0.8 m/s). Each map from its own child stream of its seed; the "
                "three controllers drive the same maps.",
                tables=(table, paired) if clear is None else (table, paired, clear),
                figures=("random_study.png", "random_paired.png")),
        Section("Where we differ from the paper",
                _differences(plans, dwa_rows, t3, study, maps)),
    ]
    report = write_markdown(out_dir / "REPORT.md",
                            "Sang et al. (2024), reproduced: improved A* + improved DWA",
                            sections, preamble=(
                                "Sang et al., *Research on AGV Path Planning Integrating an "
                                "Improved A\\* Algorithm and DWA Algorithm*, Appl. Sci. 2024, "
                                "14, 7551. Written by `agvfleet paper`; every number of ours "
                                "below comes from this run, the paper's are set beside them."))
    say(f"wrote {report}")
    return report


def _way(ours: float, paper: float) -> str:
    return "as in the paper" if ours * paper > 0 else "against the paper"


def _met_reason(maps: int, fusion: tuple[int, int], dwa: tuple[int, int]) -> str:
    """Why the fusion is slower than improved DWA alone where both succeed, measured: the
    obstacles each met on those maps."""
    return (f"On these {maps} maps the fusion came within {MET_WITHIN_M:g} m of {fusion[0]} "
            f"unknown discs and {fusion[1]} movers, improved DWA alone of {dwa[0]} and "
            f"{dwa[1]}: the discs and movers are placed on and across the fusion's own "
            "global path, and DWA alone, heading straight for the goal, succeeds on the "
            "maps where its way misses most of them (the maps paired here). Each one met "
            "costs the fusion a swerve or a way round, slowing for the turn at 0.7 rad/s "
            "and accelerating again at 0.4 m/s^2.")


def _without_reason(c: ClearPairs | None, k: int) -> str:
    """The same paired maps driven without the discs and movers, for length (``k`` 0, m)
    or time (1, s): where the fusion's loss comes from, measured."""
    if c is None:
        return ""
    unit, nd = (" m", 2) if k == 0 else (" s", 1)
    return (f" Driven again without the unknown discs and movers, on {c.maps} of these maps: "
            f"the fusion {c.fusion_without[k]:.{nd}f}{unit} against improved DWA's "
            f"{c.dwa_without[k]:.{nd}f}{unit} ({pct(c.fusion_without[k], c.dwa_without[k])}); "
            f"dealing with them cost the fusion a median {c.fusion_cost[k]:+.{nd}f}{unit} a "
            f"map and DWA alone {c.dwa_cost[k]:+.{nd}f}{unit}.")


def _differences(plans: list[PlanRow], dwa_rows: dict[str, list[RunRow]],
                 t3: dict[str, list[RunRow]], study: list[TrialRow],
                 maps: dict[str, Layout]) -> str:
    """The comparison section, stated from this run's numbers and the paper's."""
    out = ["Lengths compare directly on map R, which has the paper's path lengths; on maps A "
           "and B only the directions of change compare. Times do not compare in absolute "
           "terms: the paper's are MATLAB seconds of search (most likely with animation), "
           "ours are a compiled search's milliseconds (Table 1) or the simulated time to the "
           "goal (Table 3).", ""]
    by = {(r.map_name, r.method): r for r in plans}
    for m in sorted({r.map_name for r in plans}, key="RAB".index):
        tr, im = by[(m, "traditional A*")], by[(m, "improved A*")]
        out.append(
            f"- **A\\*, map {m}.** Improved against traditional: length "
            f"{tr.length_m:.3f} -> {im.length_m:.3f} m ({pct(im.length_m, tr.length_m)}; "
            f"paper {pct(16.728, 17.556)}: {_way(im.length_m - tr.length_m, -1)}), "
            f"nearest obstacle {tr.min_clearance_m:.2f} -> {im.min_clearance_m:.2f} m "
            f"(paper 0 -> 0.5 m: {_way(im.min_clearance_m - tr.min_clearance_m, 1)}), "
            f"expansions {tr.expanded} -> {im.expanded}, turns {tr.turns} -> {im.turns}, "
            f"search {tr.search_ms:.3f} -> {im.search_ms:.3f} ms (paper 16.11 -> 15.35 s: "
            f"{_way(im.search_ms - tr.search_ms, -1)}).")
    out.append(
        "  Search times here are tens of microseconds, within timing noise; the expansion "
        "counts are the machine-independent measure. Where the improved path is longer it "
        "is the strict corner rule (no diagonal squeezes between obstacle vertices) and the "
        "obstacle-rate weight (up to 1.5 x the optimal cost); smoothing wins part of it back.")
    for m, rows in dwa_rows.items():
        d = {r.name: r.episode for r in rows}
        tdwa, idwa = d["traditional DWA"], d["improved DWA"]
        out.append(
            f"- **DWA alone, map {m}** (section 3.2): traditional {tdwa.length_m:.3f} m, "
            f"improved {idwa.length_m:.3f} m ({pct(idwa.length_m, tdwa.length_m)}; paper "
            f"19.255 -> 16.401 m, -14.8 %: {_way(idwa.length_m - tdwa.length_m, -1)}); "
            f"nearest gap {tdwa.min_gap_m:.2f} -> {idwa.min_gap_m:.2f} m (paper +0.56 m: "
            f"{_way(idwa.min_gap_m - tdwa.min_gap_m, 1)}). Both head straight for the goal "
            "with no global path and are turned aside by what is in the way; the paper's "
            "improved DWA scores its heading against the global path's nodes, which here "
            "is the fusion planner's job.")
    for m, rows in t3.items():
        r3 = {r.name: r for r in rows}
        blind = r3["improved A* alone"].episode
        fus = r3[_FUSION]
        dwa_alone = r3["improved DWA alone"].episode
        fe = fus.episode
        if not (fe.reached and dwa_alone.reached):
            out.append(
                f"- **Table 3, map {m}.** Improved A\\* alone follows its path blind: "
                f"{blind.collisions} collision(s) with the unknown obstacles. The fusion "
                f"{'reached' if fe.reached else 'did not reach'} the goal ({fe.length_m:.3f} m "
                f"in {fe.time_s:.1f} s, {fe.collisions} collisions); improved DWA alone "
                f"{'reached' if dwa_alone.reached else 'did not reach'} it "
                f"({dwa_alone.length_m:.3f} m in {dwa_alone.time_s:.1f} s: trapped in front "
                "of the unknown discs and the crossing person, its local minimum), so the "
                "two are not compared for direction here.")
            continue
        out.append(
            f"- **Table 3, map {m}.** Improved A\\* alone follows its path blind: "
            f"{blind.collisions} collision(s) with the unknown obstacles (the paper's "
            "Fig. 9c). The fusion: "
            f"{'reached' if fe.reached else 'did not reach'} the goal, {fe.collisions} "
            f"collisions, {fe.length_m:.3f} m in {fe.time_s:.1f} s ({fus.replans} replans, "
            f"{fus.recoveries} recoveries); improved DWA alone {dwa_alone.length_m:.3f} m in "
            f"{dwa_alone.time_s:.1f} s. Fusion against improved DWA alone: length "
            f"{pct(fe.length_m, dwa_alone.length_m)} (paper {pct(16.617, 19.575)}: "
            f"{_way(fe.length_m - dwa_alone.length_m, -1)}), time "
            f"{pct(fe.time_s, dwa_alone.time_s)} (paper {pct(14.84, 33.93)}: "
            f"{_way(fe.time_s - dwa_alone.time_s, -1)}), nearest gap "
            f"{dwa_alone.min_gap_m:.2f} -> {fe.min_gap_m:.2f} m (paper 0.34 -> 0.48 m: "
            f"{_way(fe.min_gap_m - dwa_alone.min_gap_m, 1)}).")
        if fe.length_m > dwa_alone.length_m or fe.time_s > dwa_alone.time_s:
            scn = paper_scenario(maps[m], unknown=True, mover=True)
            fm, dm = obstacles_met(scn, fe), obstacles_met(scn, dwa_alone)
            planned = ("" if fus.global_path is None else "its first global path was "
                       f"{float(suffix_lengths(fus.global_path)[0]):.3f} m, ")
            out.append(
                f"  Where it is not the paper's way: {planned}it drove {fe.length_m:.3f} m "
                f"with {fus.replans} replans round what blocked it; it came within "
                f"{MET_WITHIN_M:g} m of {fm[0]} of the {len(scn.unknown)} unknown discs and "
                f"{fm[1]} of the {len(scn.movers)} movers, improved DWA alone of {dm[0]} and "
                f"{dm[1]}.")
    out.append(
        "  The fusion drives a smoothed path (arcs at its key points) with a speed profile "
        "from the 0.7 rad/s yaw rate, aims its DWA at a point ahead on it, caps its speed "
        "for turning onto the path node it heads for, gives way to a mover crossing the "
        "path ahead and plans round an unknown disc that blocks its way once per disc, "
        f"with a berth of {FusionConfig().stamp_berth_m:g} m more than its footprint needs "
        "where that costs little length; "
        "none of this is in the paper. Where the fusion is slower than DWA alone, that is "
        "where its time goes; DWA alone takes whatever way opens at the speed its braking "
        "distance allows.")
    for size in sorted({r.size for r in study}):
        rate = {c: statistics.fmean(r.success for r in study if r.size == size
                                    and r.controller == c and r.dressed)
                for c in RANDOM_CONTROLLERS if any(r.controller == c for r in study)}
        out.append(f"- **Random {size} x {size} maps:** success "
                   + ", ".join(f"{v:.0%} for {c}" for c, v in rate.items()) + ".")
        by_f = _by_trial(study, size, "fusion")
        by_d = _by_trial(study, size, "improved DWA")
        paired = _both_succeeded(by_f, by_d)
        f_med = _median([by_f[i].time_s for i in paired])
        d_med = _median([by_d[i].time_s for i in paired])
        without = clear_pairs(study, size)
        if paired and f_med > d_med:
            out.append(
                f"  Paired median time: the fusion {f_med:.1f} s against improved DWA's "
                f"{d_med:.1f} s, against the paper. " + _met_reason(
                    len(paired), _met(by_f[i] for i in paired),
                    _met(by_d[i] for i in paired)) + _without_reason(without, 1))
        f_len = _median([by_f[i].length_m for i in paired])
        d_len = _median([by_d[i].length_m for i in paired])
        if paired and f_len > d_len:
            out.append(
                f"  Paired median length: the fusion {f_len:.2f} m against improved DWA's "
                f"{d_len:.2f} m, against the paper: the fusion keeps to its global path and "
                "plans its way round each disc that blocks it, back onto the path beyond; "
                "DWA alone, swerving, takes the short way past it and on towards the goal."
                + _without_reason(without, 0))
    fus_rows = [r for r in study if r.controller == "fusion" and r.dressed]
    kinds = [k for r in fus_rows for k in r.contacts]
    rest = sum(v <= 0.1 for r in fus_rows for v in r.contact_speeds)
    out.append(
        f"  On the random maps of both sizes the fusion's {len(kinds)} contacts were "
        f"{kinds.count('mover')} with movers "
        f"({rest} of all its contacts with the AGV at rest: the movers do not avoid, and at "
        f"0.4 m/s^2 an AGV cannot always get out of the way), {kinds.count('wall')} with "
        f"walls and {kinds.count('unknown')} with unknown discs. DWA alone, with no global "
        "path, traps itself in front of obstacle clusters (its local minima).")
    return "\n".join(out)
