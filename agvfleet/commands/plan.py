"""``agvfleet plan`` and ``agvfleet scen``: the global planner from the command line.

    agvfleet plan MAP --start X,Y --goal X,Y [--method astar|improved]
                  [--corners allow|strict] [--no-smooth] [--snap M] [--json]
    agvfleet scen FILE.scen [--method astar|improved] [--corners strict] [--json]

On a map with a resolution (ROS map_server YAML, agvfleet grid YAML) X,Y are
metres in the map's frame, and so are the waypoints printed; on a MovingAI
``.map`` (no resolution: its cells are the unit) X,Y are cells (column, row)
as MovingAI writes them, row 0 the map's top line. The output says which
(``"units": "m"`` or ``"cells"``). ``plan`` exits 1 with one line on stderr
when there is no path or the input is bad (with ``--json`` it also prints
``{"found": false, ...}``). ``scen`` plans every row without
smoothing, on the map named in the row beside the ``.scen`` file, and
compares with the optimal lengths; ``total_time_s`` counts planning only.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agvfleet.cli import UserError
from agvfleet.commands.durations import duration_arg
from planner.astar import DEFAULT_WEIGHT_CAP, Corners, Heuristic, SearchWorkspace
from planner.errors import NoPathError, SearchLimitError
from planner.global_planner import Method, plan_path, warm_up
from planner.grid import GridMap
from planner.maps import load_map
from planner.scenarios import Scenario, ScenarioRow, load_scenario

__all__ = ["MATCH_TOLERANCE", "ScenSummary", "in_cells", "parse_cell", "parse_point",
           "register", "run_plan", "run_scen", "run_scenario"]

#: relative error under which a length matches the .scen optimum (the files round it)
MATCH_TOLERANCE = 1e-5


def parse_cell(text: str) -> tuple[int, int]:
    """``"X,Y"`` -> (x, y); raises UserError naming the bad text."""
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return (int(parts[0]), int(parts[1]))
    except ValueError:
        raise UserError(f"a cell is X,Y with two integers, got {text!r}") from None


def parse_point(text: str) -> tuple[float, float]:
    """``"X,Y"`` -> (x, y) metres; raises UserError naming the bad text."""
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError
        return (x, y)
    except ValueError:
        raise UserError(f"a point is X,Y with two numbers (metres), got {text!r}") from None


def in_cells(path: Path) -> bool:
    """Whether the map at ``path`` is a MovingAI map (cells are its unit; every other format
    has a resolution in metres)."""
    if path.suffix.lower() == ".map":
        return True
    try:
        with path.open("rb") as f:
            return f.read(64).lstrip().startswith(b"type ")
    except OSError:
        return False          # the loader names the problem


def _add_search_options(p: argparse.ArgumentParser, *, corners_default: str) -> None:
    p.add_argument("--method", choices=("astar", "improved"), default="improved",
                   help="classic (optimal) A* or the obstacle-rate weighted improved A* "
                        "(default improved)")
    p.add_argument("--corners", choices=("strict", "allow"), default=corners_default,
                   help="strict: a diagonal step needs both side cells free (MovingAI's "
                        "rule); allow: paths may graze obstacle corners "
                        f"(default {corners_default})")
    p.add_argument("--heuristic", choices=("octile", "euclidean"), default="octile",
                   help="the search's distance estimate")
    p.add_argument("--weight-cap", type=float, default=DEFAULT_WEIGHT_CAP, metavar="W",
                   help="improved A*: the weight clamp(1/Q, 1, W), cost <= W x optimal "
                        f"(default {DEFAULT_WEIGHT_CAP})")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``plan`` and ``scen`` sub-commands."""
    p = sub.add_parser("plan",
                       description="Plan a path between two points of a map (MovingAI .map, "
                                   "ROS map_server YAML or agvfleet grid YAML): search, "
                                   "smooth, measure. X,Y are metres in the map's frame on a "
                                   "map with a resolution (the YAML formats), cells (column, "
                                   "row) on a MovingAI map.")
    p.add_argument("map", type=Path, metavar="MAP")
    # parsed in run_plan, so that a bad point is a one-line error with exit status 1
    p.add_argument("--start", required=True, metavar="X,Y",
                   help="where the path starts: metres, or cells on a MovingAI map")
    p.add_argument("--goal", required=True, metavar="X,Y",
                   help="where the path ends: metres, or cells on a MovingAI map")
    _add_search_options(p, corners_default="strict")
    p.add_argument("--no-smooth", action="store_true",
                   help="return the search's cells as waypoints")
    p.add_argument("--snap", type=float, default=0.0, metavar="M",
                   help="move a blocked or off-map endpoint to the nearest free cell within "
                        "M metres (default 0: no snapping)")
    p.add_argument("--max-expansions", type=int, default=None, metavar="N")
    p.add_argument("--time-budget", type=duration_arg, default=None, metavar="TIME",
                   help="give up after this much search time, e.g. 500ms")
    p.set_defaults(func=run_plan)

    s = sub.add_parser("scen",
                       description="Plan every row of a MovingAI .scen file (unsmoothed) and "
                                   "compare with the optimal lengths it lists.")
    s.add_argument("scen", type=Path, metavar="FILE.scen")
    _add_search_options(s, corners_default="strict")
    s.add_argument("--rows", action="store_true",
                   help="with --json: include one record per row")
    s.set_defaults(func=run_scen)


# --------------------------------------------------------------------------- plan
def run_plan(args: argparse.Namespace) -> int:
    """Plan one path and print it (``--json``) or a short summary."""
    if args.snap < 0 or not math.isfinite(args.snap):
        raise UserError(f"--snap must be >= 0 metres, got {args.snap}")
    cells = in_cells(args.map)
    if cells:
        start, goal = parse_cell(args.start), parse_cell(args.goal)
    else:
        start_m, goal_m = parse_point(args.start), parse_point(args.goal)
    grid = load_map(args.map)
    if not cells:
        start, goal = grid.world_to_cell(*start_m), grid.world_to_cell(*goal_m)
    units = "cells" if cells else "m"

    def point(cell: tuple[int, int]) -> list[float]:
        """A cell as the user's unit: itself on a MovingAI map, its centre's metres else."""
        if cells:
            return [float(cell[0]), float(cell[1])]
        return [float(v) for v in grid.cell_to_world(*cell)]
    warm_up()          # so that time_ms is the plan's, not the JIT cache's
    try:
        plan = plan_path(grid, start, goal, method=args.method,
                         corners=args.corners, smooth=not args.no_smooth,
                         snap_tolerance_m=args.snap, heuristic=args.heuristic,
                         weight_cap=args.weight_cap, max_expansions=args.max_expansions,
                         time_budget_s=args.time_budget)
    except (NoPathError, SearchLimitError) as exc:
        if args.json:
            print(json.dumps({"found": False, "map": str(args.map), "units": units,
                              "start": point(start), "goal": point(goal),
                              "start_cell": list(start), "goal_cell": list(goal),
                              "error": str(exc)}))
        print(f"agvfleet plan: {exc}", file=sys.stderr)
        return 1
    m = plan.metrics
    record: dict[str, Any] = {
        "found": True,
        "map": str(args.map),
        "width": grid.width,
        "height": grid.height,
        "resolution_m": grid.resolution,
        "method": args.method,
        "corners": args.corners,
        "units": units,
        "start": point(plan.start),
        "goal": point(plan.goal),
        "start_cell": list(plan.start),
        "goal_cell": list(plan.goal),
        "length_m": m.length_m,
        "search_length_m": plan.search_cost_m,
        "cells": plan.cells.tolist(),
        "waypoints": (plan.waypoints if cells
                      else grid.cells_to_world(plan.waypoints)).tolist(),
        "expanded": plan.expanded,
        "time_ms": plan.time_s * 1e3,
        "search_time_ms": plan.search_time_s * 1e3,
        "min_clearance_m": m.min_clearance_m,
        "turns": m.turns,
        "total_turn_rad": m.total_turn_rad,
    }
    if args.json:
        print(json.dumps(record))
        return 0

    def shown(cell: tuple[int, int]) -> str:
        x, y = point(cell)
        return f"({x:g}, {y:g})" if cells else f"({x:.2f}, {y:.2f})"

    unit = "cells" if cells else "m"   # a MovingAI cell is the unit of its lengths too
    frame = ("cells (column, row), a MovingAI map" if cells
             else f"metres in the map frame, {grid.resolution:g} m cells")
    snapped = ("" if (plan.start, plan.goal) == (start, goal)
               else f" (snapped to {shown(plan.start)} -> {shown(plan.goal)})")
    print(f"{args.map.name}: {args.method} A*, corners {args.corners}; points in {frame}\n"
          f"  {shown(start)} -> {shown(goal)}{snapped}\n"
          f"  length {m.length_m:.3f} {unit} over {len(plan.waypoints)} waypoints "
          f"(search path {plan.search_cost_m:.3f} {unit}, {len(plan.cells)} cells)\n"
          f"  {plan.expanded} nodes expanded in {plan.time_s * 1e3:.2f} ms\n"
          f"  min clearance {m.min_clearance_m:.3f} {unit}, {m.turns} turns, "
          f"{math.degrees(m.total_turn_rad):.1f} deg turned")
    return 0


# --------------------------------------------------------------------------- scen
@dataclass(frozen=True)
class ScenSummary:
    """How a planner did on the rows of one .scen file."""

    rows: int
    matched: int
    no_path_rows: int
    mean_ratio: float
    max_ratio: float
    total_time_s: float
    expanded_total: int
    records: list[dict[str, Any]]


def _row_record(row: ScenarioRow, cost: float | None, expanded: int,
                time_s: float) -> dict[str, Any]:
    if cost is None:
        matched = row.unreachable
        ratio = None
    elif row.unreachable:
        matched, ratio = False, None
    elif row.optimal_length == 0.0:
        matched, ratio = cost == 0.0, None
    else:
        ratio = cost / row.optimal_length
        matched = abs(ratio - 1.0) <= MATCH_TOLERANCE
    return {"line": row.line, "start": list(row.start), "goal": list(row.goal),
            "optimal": row.optimal_length, "length": cost, "found": cost is not None,
            "matched": matched, "ratio": ratio, "expanded": expanded, "time_ms": time_s * 1e3}


def run_scenario(scen: Scenario, *, method: Method = "astar", corners: Corners = "strict",
                 heuristic: Heuristic = "octile",
                 weight_cap: float = DEFAULT_WEIGHT_CAP) -> ScenSummary:
    """Plan every row of ``scen`` unsmoothed and compare with its optimal lengths."""
    grids: dict[str, tuple[GridMap, SearchWorkspace]] = {}
    records = []
    warm_up()
    for row in scen.rows:
        if row.map_name not in grids:
            grid = load_map(scen.map_path(row))
            grids[row.map_name] = (grid, SearchWorkspace.for_grid(grid))
        grid, ws = grids[row.map_name]
        if (grid.width, grid.height) != (row.map_width, row.map_height):
            raise UserError(f"{scen.path}:{row.line}: the row says {row.map_name} is "
                            f"{row.map_width}x{row.map_height}, the map is "
                            f"{grid.width}x{grid.height}")
        t0 = time.perf_counter()
        try:
            plan = plan_path(grid, row.start, row.goal, method=method, corners=corners,
                             smooth=False, heuristic=heuristic, weight_cap=weight_cap,
                             workspace=ws)
            # lengths in cells: MovingAI maps have 1 m cells, but say so for any map
            records.append(_row_record(row, plan.search_cost_m / grid.resolution,
                                       plan.expanded, plan.search_time_s))
        except NoPathError:
            records.append(_row_record(row, None, 0, time.perf_counter() - t0))
    ratios = [r["ratio"] for r in records if r["ratio"] is not None]
    return ScenSummary(
        rows=len(records), matched=sum(r["matched"] for r in records),
        no_path_rows=sum(not r["found"] for r in records),
        mean_ratio=sum(ratios) / len(ratios) if ratios else 1.0,
        max_ratio=max(ratios, default=1.0),
        total_time_s=sum(r["time_ms"] for r in records) / 1e3,
        expanded_total=sum(r["expanded"] for r in records), records=records)


def run_scen(args: argparse.Namespace) -> int:
    """Plan a .scen file's rows and print the summary."""
    scen = load_scenario(args.scen)
    summary = run_scenario(scen, method=args.method, corners=args.corners,
                           heuristic=args.heuristic, weight_cap=args.weight_cap)
    record: dict[str, Any] = {
        "file": str(args.scen),
        "maps": list(scen.map_names),
        "method": args.method,
        "corners": args.corners,
        "rows": summary.rows,
        "matched": summary.matched,
        "no_path_rows": summary.no_path_rows,
        "mean_ratio": summary.mean_ratio,
        "max_ratio": summary.max_ratio,
        "total_time_s": summary.total_time_s,
        "expanded_total": summary.expanded_total,
    }
    if args.method == "improved":
        record["weight_cap"] = args.weight_cap
        # the documented bound, checked on every row that has a path
        record["within_bound"] = sum(
            r["ratio"] is None or r["ratio"] <= args.weight_cap * (1 + MATCH_TOLERANCE)
            for r in summary.records)
    if args.json:
        if args.rows:
            record["records"] = summary.records
        print(json.dumps(record))
        return 0
    print(f"{args.scen.name}: {summary.rows} rows on {', '.join(scen.map_names)}, "
          f"{args.method} A*, corners {args.corners}\n"
          f"  matched the optimum on {summary.matched}/{summary.rows} rows "
          f"({summary.no_path_rows} without a path)\n"
          f"  length / optimum: mean {summary.mean_ratio:.5f}, max {summary.max_ratio:.5f}\n"
          f"  {summary.expanded_total} nodes expanded, {summary.total_time_s:.3f} s planning")
    return 0
