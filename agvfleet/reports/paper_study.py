"""``agvfleet paper``: run every experiment and write REPORT.md with its PNG figures.

The experiments come from :mod:`sim.paper.experiments`, the drawing and the
Markdown from :mod:`agvfleet.reports.paper`. The paper's own numbers could not
be recovered from the stored copy of its page (only the opening of the
abstract is stored); the report says so in each table rather than invent
them.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agvfleet.reports.paper import (
    BarPanel,
    Disc,
    Line,
    MapPanel,
    Section,
    SeriesPanel,
    Table,
    render_figure,
    write_markdown,
)
from planner.dwa import DwaConfig
from planner.grid import GridMap
from sim.paper.experiments import (
    RADIUS,
    PlanRow,
    RunRow,
    TrialRow,
    paper_scenario,
    random_study,
    table1,
    table3,
    table_dwa,
)
from sim.paper.maps import PAPER_MAP_A, paper_map_a, paper_map_b
from sim.paper.world import Scenario

__all__ = ["run_all"]

_NR = "not recovered"
_DWA_COLOURS = ("#9467bd", "#2ca02c")
_T3_COLOURS = ("#8c564b", "#2ca02c", "#1f77b4")
_PAPER_NOTE = ("Paper column: the stored copy of the paper's page holds only its opening "
               "(title, affiliations, the start of the abstract), so its table values could "
               "not be read; they are marked *not recovered* rather than guessed.")


def _f(x: float, nd: int = 2) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{nd}f}"


def _table1(rows: list[PlanRow]) -> Table:
    body = tuple((r.map_name, r.method, _f(r.length_m), _f(r.search_ms, 3), _f(r.total_ms, 3),
                  _f(r.min_clearance_m), str(r.turns), _f(r.total_turn_deg, 0), str(r.expanded),
                  _NR) for r in rows)
    return Table("Table 1. Traditional A* against improved A* (start cell (0, 0), goal (19, 19))",
                 ("map", "method", "length (m)", "search (ms)", "search + smoothing (ms)",
                  "nearest obstacle (m)", "turns", "total turn (deg)", "expanded",
                  "paper"), body,
                 "Traditional A*: 8-connected, corners allowed, no smoothing. Improved A*: "
                 "obstacle-rate weighted heuristic (weight clamp(1/Q, 1, 1.5)), strict corner "
                 "rule, smoothing (collinear removal, line-of-sight shortcuts, midpoint "
                 "refinement). Times are medians of 21 runs on this machine. " + _PAPER_NOTE)


def _runs_table(title: str, rows: list[RunRow], note: str) -> Table:
    body = tuple((r.name, "yes" if r.episode.reached else "no", str(r.episode.collisions),
                  _f(r.episode.length_m), _f(r.episode.time_s, 1), _f(r.episode.min_gap_m),
                  str(r.replans), str(r.recoveries), _NR) for r in rows)
    return Table(title, ("run", "goal reached", "collisions", "path length (m)", "time (s)",
                         "nearest obstacle gap (m)", "replans", "recoveries", "paper"), body,
                 note + " " + _PAPER_NOTE)


def _discs(scn: Scenario) -> tuple[Disc, ...]:
    return tuple(Disc(float(x), float(y), float(r), "unknown") for x, y, r in scn.unknown)


def _fig6(out: Path, plans: list[PlanRow], grids: dict[str, GridMap]) -> str:
    panels = []
    for r in plans:
        g = grids[r.map_name]
        pts = g.cells_to_world(r.plan.waypoints if r.method == "improved A*" else r.plan.cells)
        panels.append(MapPanel(f"{r.method}, map {r.map_name}: {r.length_m:.1f} m, "
                               f"{r.turns} turns", g.blocked,
                               lines=(Line(pts, r.method, "-o", width=1.5),),
                               marks=((pts[0, 0], pts[0, 1], "S"), (pts[-1, 0], pts[-1, 1], "G"))))
    render_figure(out / "fig6_astar.png", panels, ncols=2,
                  title="Traditional and improved A* on the paper-style maps (cf. paper Fig. 6)")
    return "fig6_astar.png"


def _trajectory_panel(title: str, scn: Scenario, rows: list[RunRow],
                      colors: tuple[str, ...]) -> MapPanel:
    lines = []
    for r, c in zip(rows, colors, strict=False):
        lines.append(Line(r.episode.poses[:, :2], f"{r.name} ({r.episode.length_m:.1f} m, "
                          f"{r.episode.collisions} coll.)", "-", c))
        if r.global_path is not None:
            lines.append(Line(r.global_path, f"{r.name}: first global path", ":", c, 1.0))
    if scn.movers and rows:
        track = rows[0].episode.mover_tracks[:, 0, :]
        lines.append(Line(track, "moving obstacle track", "--", "#ff7f0e", 1.0))
    discs = _discs(scn) + tuple(Disc(m.a[0], m.a[1], m.radius, "moving") for m in scn.movers)
    s, g = scn.start, scn.goal
    return MapPanel(title, scn.grid.blocked, lines=tuple(lines), discs=discs,
                    marks=((s[0], s[1], "S"), (g[0], g[1], "G")))


def _speeds(rows: list[RunRow], colors: tuple[str, ...]) -> SeriesPanel:
    series = {}
    for r in rows:
        p, t = r.episode.poses, r.episode.times
        if len(p) > 1:
            v = np.hypot(*np.diff(p[:, :2], axis=0).T) / np.diff(t)
            series[r.name] = (t[1:], v)
    return SeriesPanel("speed over time", "t (s)", "v (m/s)", series,
                       {r.name: c for r, c in zip(rows, colors, strict=False)})


def _study_tables(rows: list[TrialRow]) -> tuple[Table, BarPanel]:
    body = []
    bars: dict[str, dict[str, float]] = {}
    for size in sorted({r.size for r in rows}):
        both = {}
        for ctl in ("fusion", "traditional DWA"):
            sel = [r for r in rows if r.size == size and r.controller == ctl]
            both[ctl] = {r.trial: r for r in sel}
        paired = [t for t in both["fusion"] if both["fusion"][t].success
                  and t in both["traditional DWA"] and both["traditional DWA"][t].success]
        for ctl, by in both.items():
            sel = list(by.values())
            n = len(sel)
            ok = [r for r in sel if r.success]
            success = sum(r.success for r in sel) / n
            coll = sum(r.collisions > 0 for r in sel) / n
            reached = sum(r.reached for r in sel) / n

            def mean(xs: list[float]) -> float:
                return statistics.fmean(xs) if xs else math.nan

            kinds = [k for r in sel for k in r.contacts]
            at_rest = sum(v <= 0.1 for r in sel for v in r.contact_speeds)
            breakdown = ", ".join(f"{kinds.count(k)} {k}" for k in ("wall", "unknown", "mover")
                                  if k in kinds) or "none"
            body.append((f"{size} x {size}", ctl, str(n), _f(success), _f(reached), _f(coll),
                         f"{breakdown} ({at_rest} at rest)",
                         _f(mean([r.length_m for r in ok])), _f(mean([r.time_s for r in ok]), 1),
                         _f(mean([by[t].length_m for t in paired])),
                         _f(mean([by[t].time_s for t in paired]), 1), str(len(paired))))
            bars.setdefault(f"{size} x {size}\nsuccess", {})[ctl] = success
            bars.setdefault(f"{size} x {size}\ncollision", {})[ctl] = coll
    table = Table("Random maps: the fusion planner against traditional DWA",
                  ("maps", "controller", "runs", "success rate", "reached rate",
                   "collision rate", "contacts", "length (m), own successes",
                   "time (s), own successes",
                   "length (m), both succeeded", "time (s), both succeeded", "paired runs"),
                  tuple(body),
                  "Success: the goal reached within the time limit (6 s per metre of map side) "
                  "with no collision. Collision rate: share of runs with at least one contact. "
                  "Contacts: what each contact was with, and how many came while the AGV was "
                  "at rest (<= 0.1 m/s: a mover walked into it; the movers do not avoid). "
                  "Lengths and times are means; the paired columns compare the two on the maps "
                  "where both succeeded.")
    return table, BarPanel("random maps: success and collision rates", "rate", bars)


def run_all(out_dir: Path, *, maps_per_size: int = 60, seed: int = 1,
            progress: Callable[[str], None] | None = None) -> Path:
    """Run everything and write ``out_dir/REPORT.md`` and its figures; returns the report path."""
    if maps_per_size < 1:
        raise ValueError(f"maps per size must be >= 1, got {maps_per_size}")
    say = progress or (lambda _msg: None)
    out_dir.mkdir(parents=True, exist_ok=True)
    grids = {"A": paper_map_a(), "B": paper_map_b()}
    say("Table 1: traditional and improved A*")
    plans = table1(grids)
    say("section 3.2: traditional and improved DWA")
    dwa_rows = table_dwa(grids["A"])
    say("Table 3: improved A* alone, improved DWA alone, fusion")
    t3 = table3(grids["A"])
    say(f"random maps: {maps_per_size} per size")
    study = random_study(maps_per_size, seed=seed, progress=say)

    fig6 = _fig6(out_dir, plans, grids)
    scn_dwa = paper_scenario(grids["A"], unknown=True, mover=False)
    render_figure(out_dir / "fig7_dwa.png",
                  [_trajectory_panel("traditional vs improved DWA, unknown obstacles (red)",
                                     scn_dwa, dwa_rows, _DWA_COLOURS),
                   _speeds(dwa_rows, _DWA_COLOURS)],
                  title="DWA alone on map A (cf. paper Fig. 7)")
    scn3 = paper_scenario(grids["A"], unknown=True, mover=True)
    render_figure(out_dir / "fig9_fusion.png",
                  [_trajectory_panel(r.name, scn3, [r], (c,)) for r, c in
                   zip(t3[:3], _T3_COLOURS, strict=True)]
                  + [_speeds(t3[:3], _T3_COLOURS)], ncols=2,
                  title="Unknown obstacles (red) and a moving obstacle (orange) on map A "
                        "(cf. paper Fig. 9)")
    table, bars = _study_tables(study)
    render_figure(out_dir / "random_study.png", [bars], panel_size=5.0)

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
        "the simulated AGV drives on, so a run can count several.")
    maps_text = (
        "The paper's maps are not published. Map A was drawn by hand in their style: block "
        "obstacles (presses, cutters, racks) on 20 x 20 cells of 1 m, start at cell (0, 0), "
        f"goal at cell (19, 19), obstacle rate {grids['A'].obstacle_rate:.1%}. Map B is denser "
        f"({grids['B'].obstacle_rate:.1%}), random blocks from seed 2024 "
        "(`sim.paper.maps.paper_map_b`). Map A, top row first (`#` blocked):\n\n```\n"
        + PAPER_MAP_A + "\n```")
    differ = _differences(plans, dwa_rows, t3, study)
    sections = [
        Section("Set-up", setup),
        Section("Maps", maps_text),
        Section("Global planning: traditional and improved A*", tables=(_table1(plans),),
                figures=(fig6,)),
        Section("Local planning: traditional and improved DWA (section 3.2)",
                "Start to goal on map A with no global path, among three unknown static discs "
                "(radius 0.4 m) standing on the global path the fusion planner would follow.",
                tables=(_runs_table("DWA alone among unknown obstacles", dwa_rows,
                                    "Nearest obstacle gap: smallest distance between the "
                                    "footprint's edge and any wall or disc."),),
                figures=("fig7_dwa.png",)),
        Section("Fusion: unknown static obstacles and one moving obstacle (Table 3)",
                "Map A, the three unknown discs, and one person (radius 0.3 m, 0.5 m/s) crossing "
                "the path square to it, 3 m either side, timed to meet an AGV cruising at "
                "1 m/s. *Improved A* alone* is the fusion planner's path follower with its "
                "sensor switched off.",
                tables=(_runs_table("Table 3 reproduced", t3,
                                    "Replans and recoveries are the fusion planner's."),),
                figures=("fig9_fusion.png",)),
        Section("Beyond the paper: random maps",
                f"{maps_per_size} seeded random maps of each size (20 x 20 and 50 x 50, 1 m "
                "cells, obstacle rate drawn from [10 %, 25 %]), start at cell (1, 1), goal at "
                "the opposite corner; 2 unknown discs and 1 mover on 20 x 20, 5 and 3 on "
                "50 x 50, on and across the improved A* path (radius 0.3 to 0.5 m, movers "
                f"0.3 to 0.8 m/s). Seed {seed}; each map from its own child stream.",
                tables=(table,), figures=("random_study.png",)),
        Section("Where we differ from the paper", differ),
    ]
    report = write_markdown(out_dir / "REPORT.md",
                            "Sang et al. (2024), reproduced: improved A* + improved DWA",
                            sections, preamble=(
                                "Sang et al., *Research on AGV Path Planning Integrating an "
                                "Improved A\\* Algorithm and DWA Algorithm*, Appl. Sci. 2024, "
                                "14, 7551. Written by `agvfleet paper`; every number below "
                                "comes from this run."))
    say(f"wrote {report}")
    return report


def _pct(new: float, old: float) -> str:
    return f"{(new - old) / old:+.0%}" if old else "n/a"


def _differences(plans: list[PlanRow], dwa_rows: list[RunRow], t3: list[RunRow],
                 study: list[TrialRow]) -> str:
    """The comparison section, stated from this run's numbers."""
    out = ["We could not read the paper's tables (see the note under each table), so we "
           "compare directions of change, not values; and our maps are stand-ins of similar "
           "obstacle rate, so absolute lengths and times depend on the layout.", ""]
    by = {(r.map_name, r.method): r for r in plans}
    for m in sorted({r.map_name for r in plans}):
        tr, im = by[(m, "traditional A*")], by[(m, "improved A*")]
        out.append(
            f"- **A\\*, map {m}.** Improved against traditional: length "
            f"{_pct(im.length_m, tr.length_m)}, expansions {_pct(im.expanded, tr.expanded)}, "
            f"turns {tr.turns} -> {im.turns}, nearest obstacle {tr.min_clearance_m:.2f} -> "
            f"{im.min_clearance_m:.2f} m, search {tr.search_ms:.3f} -> {im.search_ms:.3f} ms.")
    out.append(
        "  The paper's abstract claims better search efficiency and smoother paths for the "
        "improved A\\*. Here the search is a "
        "compiled kernel taking tens of microseconds on 20 x 20 cells, so search times are "
        "within timing noise and the expansion counts are the machine-independent measure. "
        "Where the improved path is longer, it is the strict corner rule (no diagonal "
        "squeezes between obstacle vertices, which traditional A\\* takes and an AGV of "
        "finite size cannot) and the obstacle-rate weight (up to 1.5 x the optimal cost); "
        "smoothing wins part of it back. On a dense map the strict rule also closes the "
        "diagonal gaps the traditional search slips through, so the improved search can "
        "expand more nodes there, not fewer.")
    wider = all(by[(m, "improved A*")].min_clearance_m >= by[(m, "traditional A*")]
                .min_clearance_m for m in {r.map_name for r in plans})
    if wider:
        out.append("  On every map the improved path keeps farther from the obstacles.")
    d = {r.name: r.episode for r in dwa_rows}
    tdwa, idwa = d["traditional DWA"], d["improved DWA"]
    out.append(
        f"- **DWA alone** (section 3.2): traditional {tdwa.length_m:.1f} m in "
        f"{tdwa.time_s:.0f} s with {tdwa.collisions} collisions, improved "
        f"{idwa.length_m:.1f} m in {idwa.time_s:.0f} s with {idwa.collisions}. "
        + ("The improved DWA is not better here: " if idwa.length_m >= tdwa.length_m else
           "The improved DWA is shorter here. ")
        + "both head straight for the goal and are turned aside by what is in the way, "
          "and with one control period of reaction in the braking-distance test neither "
          "drives into anything; what separates them is where the unknown discs stand. "
          "Both trap themselves in dead ends on cluttered maps (random study).")
    r3 = {r.name: r for r in t3}
    blind = r3["improved A* alone"].episode
    fus = r3["fusion (improved A* + improved DWA)"]
    dwa_alone = r3["improved DWA alone"].episode
    out.append(
        f"- **Table 3.** Improved A\\* alone follows its path blind and has "
        f"{blind.collisions} collision(s) with the unknown obstacles on it: the failure the "
        "fusion is there to fix. "
        f"The fusion planner reaches the goal: {'yes' if fus.episode.reached else 'no'}, "
        f"{fus.episode.collisions} collisions, {fus.episode.length_m:.1f} m in "
        f"{fus.episode.time_s:.0f} s with {fus.replans} replans and {fus.recoveries} "
        f"recoveries; improved DWA alone {dwa_alone.length_m:.1f} m in "
        f"{dwa_alone.time_s:.0f} s. "
        + ("The fusion is slower than DWA alone on this map: "
           if fus.episode.time_s > dwa_alone.time_s else "The fusion is faster: ")
        + "it slows for every key point of its path and replans round the unknown discs "
          "that block it, where DWA alone takes whatever way opens.")
    out.append(
        "- **What the fusion needed** beyond the paper to drive its dynamics (2 m/s, but "
        "0.7 rad/s and 1.7 rad/s^2) through 1 m corridors: a corner speed cap and a "
        "turn-onto-target cap, the heading of a rollout that reaches its key point scored "
        "there against the next key point, turning on the spot towards a target behind, a "
        "plain controller for the last metre, replanning round obstacles that stay, and the "
        "stuck watchdog. Without them the paper's DWA crawls up to every key point (its "
        "heading term is measured at the end of a 3 s rollout, which overshoots a near point), "
        "circles goals, and turns the long way round.")
    for size in sorted({r.size for r in study}):
        rate = {c: statistics.fmean(r.success for r in study if r.size == size
                                    and r.controller == c)
                for c in ("fusion", "traditional DWA")}
        out.append(f"- **Random {size} x {size} maps:** success {rate['fusion']:.0%} for the "
                   f"fusion against {rate['traditional DWA']:.0%} for traditional DWA.")
    dwa = [r for r in study if r.controller == "traditional DWA"]
    fus_rows = [r for r in study if r.controller == "fusion"]
    stuck = sum(not r.reached for r in dwa)
    hit = sum(r.collisions > 0 for r in dwa)
    kinds = [k for r in fus_rows for k in r.contacts]
    rest = sum(v <= 0.1 for r in fus_rows for v in r.contact_speeds)
    out.append(
        f"  Traditional DWA failed to reach the goal in {stuck} of {len(dwa)} runs (trapped "
        f"in front of obstacle clusters, its local minima) and collided in {hit}. The "
        f"fusion's {len(kinds)} contacts were {kinds.count('mover')} with movers "
        f"({rest} of all its contacts with the AGV at rest: the movers do not avoid, and at "
        f"0.4 m/s^2 an AGV cannot always get out of the way), {kinds.count('wall')} with "
        f"walls and {kinds.count('unknown')} with unknown discs.")
    return "\n".join(out)
