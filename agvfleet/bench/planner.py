"""``agvfleet bench planner``: A* per query against networkx and pyastar2d; improved vs classic.

Three sections, one run, figures side by side:

``movingai``
    The AcrosstheCape .scen rows (768 x 768, 2940 rows). This project's classic
    A* (strict corners, octile) plans every row and is checked against the
    listed optima. On a fixed subset (every ``--peer-every``-th row, from the
    first) the peers run too, query by query in turn: ``networkx.astar_path``
    on the same 8-connected grid graph (strict corner rule, costs 1 and
    sqrt(2), octile heuristic), ``pyastar2d.astar_path`` (allow_diagonal) and
    this project's A*.
``warehouse``
    The ROS map ``aws-small-warehouse/map.yaml`` (1536 x 1504 at 0.02 m):
    ``--pairs`` seeded random start/goal pairs among the free cells of its
    largest connected region, all peers on every pair.
``improved``
    Improved A* (obstacle-rate weight clamp(1/Q, 1, W)) against classic A* on
    every row of every .scen file, for each W of ``--weights``, and plain
    weighted A* (w = W everywhere) at the default W to show what Q adds:
    median ratios of expansions and path cost, and the bound cost <= W x optimal.

pyastar2d is not a like-for-like peer: it moves diagonally at cost 1 (the
same as a straight step), under a Chebyshev heuristic, and cuts corners, so
its paths are neither strict-corner-feasible nor octile-optimal; the table
gives its octile path length against the optimum and its corner cuts.
This project's A* reuses one SearchWorkspace per map (the way an agent
replans); the times are wall-clock per query, Python wrappers included.
"""

from __future__ import annotations

import argparse
import importlib
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from agvfleet.bench.jsonout import add_json_argument, write_json
from fleet.datafiles import reference_data_dir
from planner.astar import (
    DEFAULT_WEIGHT_CAP,
    Queue,
    SearchWorkspace,
    astar,
    improved_astar,
    warm_up,
)
from planner.errors import NoPathError
from planner.grid import GridMap
from planner.maps import load_map
from planner.scenarios import load_scenario

__all__ = [
    "DESCRIPTION",
    "NAME",
    "Peer",
    "QueryTimes",
    "add_arguments",
    "grid_graph",
    "improved_study",
    "random_pairs",
    "run",
    "time_queries",
]

NAME = "planner"
DESCRIPTION = ("A* per query on MovingAI and a ROS warehouse map vs networkx and pyastar2d; "
               "improved A* vs classic")

GOAL_VS_NETWORKX = 50.0       # at least this many times faster per query
GOAL_VS_PYASTAR2D = 2.0       # at most this many times slower per query
GOAL_IMPROVED_EXPANSIONS = 0.5
GOAL_IMPROVED_COST = 1.05
SQRT2 = math.sqrt(2.0)
_REL = 1e-9                   # equal path lengths, relative


# --------------------------------------------------------------------------- peers
@dataclass
class Peer:
    """A planner under test: ``solve(start, goal)`` -> (length m or None, corner cuts)."""

    name: str
    solve: Callable[[tuple[int, int], tuple[int, int]], tuple[float | None, int]]
    setup_s: float = 0.0
    note: str = ""


def _octile_length(cells: npt.NDArray[np.int64], resolution: float) -> float:
    steps = np.abs(np.diff(cells, axis=0)).sum(axis=1)
    return (int((steps == 1).sum()) + int((steps == 2).sum()) * SQRT2) * resolution


def _corner_cuts(blocked: npt.NDArray[np.bool_], cells: npt.NDArray[np.int64]) -> int:
    """Diagonal steps with a blocked cell beside them (forbidden under the strict rule)."""
    a, b = cells[:-1], cells[1:]
    diag = np.abs(b - a).sum(axis=1) == 2
    a, b = a[diag], b[diag]
    return int((blocked[a[:, 1], b[:, 0]] | blocked[b[:, 1], a[:, 0]]).sum())


def ours_peer(grid: GridMap, queue: Queue = "radix") -> Peer:
    """This project's classic A* with a reused workspace."""
    t0 = time.perf_counter()
    ws = SearchWorkspace.for_grid(grid)
    ws.prepare(grid)
    # take the page faults of the buffers now: an agent keeps its workspace for its life
    ws.nodes.fill(0)
    ws.heap.fill(0.0)
    setup = time.perf_counter() - t0

    def solve(s: tuple[int, int], g: tuple[int, int]) -> tuple[float | None, int]:
        try:
            return astar(grid, s, g, workspace=ws, queue=queue).cost_m, 0
        except NoPathError:
            return None, 0

    if queue == "binary":
        return Peer("agvfleet A* binary", solve, setup_s=setup,
                    note="the same kernel over a binary heap, for scale")
    return Peer("agvfleet A*", solve, setup_s=setup,
                note="numba kernel over a radix heap, strict corners, optimal; one workspace "
                     "for all queries")


def grid_graph(grid: GridMap) -> Any:
    """The 8-connected networkx graph of ``grid``'s free cells (node y * W + x), strict
    corners, edge ``weight`` 1 or sqrt(2) times the resolution."""
    nx = importlib.import_module("networkx")
    free = ~grid.blocked
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    res = grid.resolution
    graph = nx.Graph()
    graph.add_nodes_from(idx[free].tolist())
    diag = free[:-1, :-1] & free[1:, 1:] & free[:-1, 1:] & free[1:, :-1]
    for mask, a, b, cost in (
        (free[:, :-1] & free[:, 1:], idx[:, :-1], idx[:, 1:], res),
        (free[:-1, :] & free[1:, :], idx[:-1, :], idx[1:, :], res),
        (diag, idx[:-1, :-1], idx[1:, 1:], res * SQRT2),
        (diag, idx[:-1, 1:], idx[1:, :-1], res * SQRT2),
    ):
        graph.add_weighted_edges_from(zip(a[mask].tolist(), b[mask].tolist(),
                                          [cost] * int(mask.sum()), strict=True))
    return graph


def networkx_peer(grid: GridMap) -> Peer:
    """networkx.astar_path on :func:`grid_graph` with the octile heuristic."""
    nx = importlib.import_module("networkx")
    t0 = time.perf_counter()
    graph = grid_graph(grid)
    setup = time.perf_counter() - t0
    w, res = grid.width, grid.resolution

    def octile(u: int, v: int) -> float:
        dx, dy = abs(u % w - v % w), abs(u // w - v // w)
        return (max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)) * res

    def solve(s: tuple[int, int], g: tuple[int, int]) -> tuple[float | None, int]:
        try:
            path = nx.astar_path(graph, s[1] * w + s[0], g[1] * w + g[0], heuristic=octile,
                                 weight="weight")
        except nx.NetworkXNoPath:
            return None, 0
        return float(nx.path_weight(graph, path, "weight")), 0

    return Peer("networkx.astar_path", solve, setup_s=setup,
                note=f"same grid graph ({graph.number_of_nodes()} nodes, "
                     f"{graph.number_of_edges()} edges), optimal")


def pyastar2d_peer(grid: GridMap) -> Peer | None:
    """pyastar2d.astar_path with diagonals; None when pyastar2d is not installed."""
    try:
        pyastar2d = importlib.import_module("pyastar2d")
    except ImportError:
        return None
    weights = np.where(grid.blocked, np.inf, 1.0).astype(np.float32)
    blocked = grid.blocked

    def solve(s: tuple[int, int], g: tuple[int, int]) -> tuple[float | None, int]:
        path = pyastar2d.astar_path(weights, (s[1], s[0]), (g[1], g[0]), allow_diagonal=True)
        if path is None:
            return None, 0
        cells = np.asarray(path, dtype=np.int64)[:, ::-1]
        return _octile_length(cells, grid.resolution), _corner_cuts(blocked, cells)

    return Peer("pyastar2d", solve, note="diagonal cost 1, cuts corners: not optimal")


# --------------------------------------------------------------------------- timing
@dataclass
class QueryTimes:
    """Per-query wall times (s), lengths (m or None) and corner cuts of each peer."""

    queries: list[tuple[tuple[int, int], tuple[int, int]]]
    optimal: list[float | None]
    times: dict[str, list[float]] = field(default_factory=dict)
    lengths: dict[str, list[float | None]] = field(default_factory=dict)
    cuts: dict[str, list[int]] = field(default_factory=dict)


def time_queries(peers: Sequence[Peer],
                 queries: Sequence[tuple[tuple[int, int], tuple[int, int]]],
                 optimal: Sequence[float | None]) -> QueryTimes:
    """Run every peer on every query, peer after peer within each query (so that a
    change in machine load hits all peers alike)."""
    out = QueryTimes(list(queries), list(optimal))
    for p in peers:
        out.times[p.name], out.lengths[p.name], out.cuts[p.name] = [], [], []
    for s, g in queries:
        for p in peers:
            t0 = time.perf_counter()
            length, cuts = p.solve(s, g)
            out.times[p.name].append(time.perf_counter() - t0)
            out.lengths[p.name].append(length)
            out.cuts[p.name].append(cuts)
    return out


def random_pairs(grid: GridMap, n: int, seed: int) -> list[tuple[tuple[int, int],
                                                                 tuple[int, int]]]:
    """``n`` seeded start/goal pairs of distinct free cells in the largest 4-connected
    region (under the strict corner rule 8-connected paths join exactly those cells)."""
    labels, count = ndimage.label(~grid.blocked)
    if count == 0:
        raise ValueError(f"{grid.name}: no free cell")
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    ys, xs = np.nonzero(labels == int(sizes.argmax()))
    if len(xs) < 2:
        raise ValueError(f"{grid.name}: the largest free region has one cell")
    rng = np.random.default_rng(seed)
    pairs: list[tuple[tuple[int, int], tuple[int, int]]] = []
    while len(pairs) < n:
        i, j = (int(k) for k in rng.integers(len(xs), size=2))
        if i != j:
            pairs.append(((int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))))
    return pairs


# --------------------------------------------------------------------------- summaries
def _pct(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def _summarise(qt: QueryTimes, ours: str, tolerance: float) -> dict[str, Any]:
    """Per-peer figures and per-query ratios against ``ours``; a length within
    ``tolerance`` (relative) of the optimum counts as optimal."""
    summary: dict[str, Any] = {"queries": len(qt.queries), "peers": {}}
    mine = np.asarray(qt.times[ours])
    for name, times in qt.times.items():
        t = np.asarray(times)
        lengths = qt.lengths[name]
        opt = qt.optimal
        optimal_hits = sum(
            1 for got, best in zip(lengths, opt, strict=True)
            if (got is None and best is None)
            or (got is not None and best is not None
                and abs(got - best) <= tolerance * max(best, 1e-9))
        )
        ratios = [got / best for got, best in zip(lengths, opt, strict=True)
                  if got is not None and best]
        entry: dict[str, Any] = {
            "median_ms": float(np.median(t)) * 1e3,
            "mean_ms": float(t.mean()) * 1e3,
            "max_ms": float(t.max()) * 1e3,
            "optimal": optimal_hits,
            "length_ratio_mean": float(np.mean(ratios)) if ratios else None,
            "length_ratio_min": float(np.min(ratios)) if ratios else None,
            "length_ratio_max": float(np.max(ratios)) if ratios else None,
            "corner_cuts": int(sum(qt.cuts[name])),
            "paths_with_cuts": int(sum(c > 0 for c in qt.cuts[name])),
        }
        if name != ours:
            per_query = t / mine          # > 1: ours is faster
            entry["speedup_median"] = float(np.median(per_query))
            entry["speedup_p10"] = _pct(per_query, 10)
            entry["speedup_min"] = float(per_query.min())
            entry["speedup_total"] = float(t.sum() / mine.sum())
        summary["peers"][name] = entry
    return summary


def _print_peer_table(summary: dict[str, Any], ours: str, peers: Sequence[Peer],
                      out: TextIO) -> None:
    print(f"  {'planner':<21}{'median ms':>10}{'mean ms':>10}{'max ms':>10}"
          f"{'optimal':>9}{'len/opt':>9}{'cuts':>6}{'ours faster (median, p10, min)':>34}",
          file=out)
    for p in peers:
        e = summary["peers"][p.name]
        ratio = "" if e["length_ratio_mean"] is None else f"{e['length_ratio_mean']:.4f}"
        speed = ("" if p.name == ours else
                 f"{e['speedup_median']:.2f}x, {e['speedup_p10']:.2f}x, {e['speedup_min']:.2f}x")
        print(f"  {p.name:<21}{e['median_ms']:>10.3f}{e['mean_ms']:>10.3f}{e['max_ms']:>10.1f}"
              f"{e['optimal']:>5}/{summary['queries']:<3}{ratio:>9}{e['corner_cuts']:>6}"
              f"{speed:>34}", file=out)
    for p in peers:
        extra = f" (set-up {p.setup_s:.2f} s, not counted)" if p.setup_s else ""
        print(f"    {p.name}: {p.note}{extra}", file=out)


def _goals(summary: dict[str, Any], out: TextIO, label: str) -> dict[str, bool]:
    met: dict[str, bool] = {}
    peers = summary["peers"]
    if "networkx.astar_path" in peers:
        s = peers["networkx.astar_path"]["speedup_median"]
        met["networkx"] = s >= GOAL_VS_NETWORKX
        print(f"  goal >= {GOAL_VS_NETWORKX:.0f}x faster than networkx per query ({label}): "
              f"{'met' if met['networkx'] else 'MISSED'} (median {s:.0f}x, "
              f"slowest query {peers['networkx.astar_path']['speedup_min']:.0f}x)", file=out)
    if "pyastar2d" in peers:
        e = peers["pyastar2d"]
        slower = 1.0 / e["speedup_median"]
        met["pyastar2d"] = slower <= GOAL_VS_PYASTAR2D
        print(f"  goal <= {GOAL_VS_PYASTAR2D:.0f}x the time of pyastar2d per query ({label}): "
              f"{'met' if met['pyastar2d'] else 'MISSED'} (median {slower:.2f}x its time; "
              f"worst 10% of queries {1.0 / e['speedup_p10']:.2f}x, worst "
              f"{1.0 / e['speedup_min']:.2f}x; all queries together "
              f"{1.0 / e['speedup_total']:.2f}x)", file=out)
    return met


# --------------------------------------------------------------------------- sections
def _make_peers(grid: GridMap, names: Sequence[str], out: TextIO) -> list[Peer]:
    peers = [ours_peer(grid)]
    if "binary" in names:
        peers.append(ours_peer(grid, "binary"))
    if "pyastar2d" in names:
        py = pyastar2d_peer(grid)
        if py is None:
            print("  pyastar2d is not installed (pip install 'agvfleet[bench]'): skipped",
                  file=out)
        else:
            peers.append(py)
    if "networkx" in names:
        peers.append(networkx_peer(grid))
    return peers


def section_movingai(scen_path: Path, *, peer_every: int, peers: Sequence[str],
                     out: TextIO) -> dict[str, Any]:
    """Every row with this project's A*, every ``peer_every``-th row with all peers."""
    scen = load_scenario(scen_path)
    grid = load_map(scen.map_path(scen.rows[0]))
    ws = SearchWorkspace.for_grid(grid)
    print(f"\n== {scen_path.name}: {len(scen.rows)} rows on {grid.name} "
          f"({grid.width} x {grid.height}) ==", file=out)
    times, matched, expanded = [], 0, 0
    for row in scen.rows:
        t0 = time.perf_counter()
        try:
            res = astar(grid, row.start, row.goal, workspace=ws)
            times.append(time.perf_counter() - t0)
            expanded += res.expanded
            opt = row.optimal_length * grid.resolution
            matched += (not row.unreachable
                        and abs(res.cost_m - opt) <= 1e-5 * max(opt, grid.resolution))
        except NoPathError:
            times.append(time.perf_counter() - t0)
            matched += row.unreachable
    t = np.asarray(times)
    print(f"  agvfleet A* on all {len(t)} rows: matched the optimum on {matched}/{len(t)}, "
          f"median {np.median(t) * 1e3:.3f} ms, mean {t.mean() * 1e3:.3f} ms, "
          f"max {t.max() * 1e3:.1f} ms per query, {expanded} expansions", file=out)
    subset = list(scen.rows[::peer_every])
    print(f"  peers on rows 1, {1 + peer_every}, {1 + 2 * peer_every}, ... "
          f"({len(subset)} rows, every {peer_every}th):", file=out)
    ps = _make_peers(grid, peers, out)
    qt = time_queries(ps, [(r.start, r.goal) for r in subset],
                      [None if r.unreachable else r.optimal_length * grid.resolution
                       for r in subset])
    # the .scen optima are rounded to 6 to 8 significant digits
    summary = _summarise(qt, ps[0].name, 1e-5)
    _print_peer_table(summary, ps[0].name, ps, out)
    summary["goals"] = _goals(summary, out, scen_path.name)
    summary["all_rows"] = {"rows": len(t), "matched": matched, "median_ms": float(
        np.median(t)) * 1e3, "mean_ms": float(t.mean()) * 1e3, "expanded": expanded}
    return summary


def section_warehouse(map_path: Path, *, pairs: int, seed: int, peers: Sequence[str],
                      out: TextIO) -> dict[str, Any]:
    """Seeded random pairs on a ROS map, all peers on every pair."""
    grid = load_map(map_path)
    queries = random_pairs(grid, pairs, seed)
    print(f"\n== {map_path.name}: {grid.width} x {grid.height} cells at {grid.resolution} m, "
          f"{pairs} random pairs (seed {seed}) ==", file=out)
    ps = _make_peers(grid, peers, out)
    qt = time_queries(ps, queries, [None] * len(queries))
    # the reference optimum: networkx's lengths when it ran (independent of ours)
    reference = "networkx.astar_path" if "networkx.astar_path" in qt.lengths else ps[0].name
    qt.optimal = list(qt.lengths[reference])
    summary = _summarise(qt, ps[0].name, _REL)
    print(f"  'optimal' counts lengths equal to those of {reference}", file=out)
    _print_peer_table(summary, ps[0].name, ps, out)
    if reference != ps[0].name:
        same = summary["peers"][ps[0].name]["optimal"]
        summary["equal_to_networkx"] = same
        print(f"  agvfleet A* and networkx give equal lengths on {same}/{pairs} pairs", file=out)
    first = qt.lengths[ps[0].name]
    lengths = [x for x in first if x is not None]
    if lengths:
        print(f"  path lengths {min(lengths):.2f} to {max(lengths):.2f} m "
              f"(median {statistics.median(lengths):.2f} m)", file=out)
    summary["goals"] = _goals(summary, out, map_path.name)
    return summary


def improved_study(scen_paths: Sequence[Path], weights: Sequence[float],
                   constant_at: float | None) -> dict[str, Any]:
    """Improved A* (and plain weighted A* at ``constant_at``) against classic A* on every
    row with a path: per-map and pooled medians of expansion and cost ratios."""
    variants: list[tuple[str, float, bool]] = [(f"Q-weight W={w:g}", w, True) for w in weights]
    if constant_at is not None:
        variants.append((f"constant W={constant_at:g}", constant_at, False))
    per_map: dict[str, dict[str, dict[str, float]]] = {}
    pooled: dict[str, tuple[list[float], list[float], list[float]]] = {
        name: ([], [], []) for name, _, _ in variants}
    for path in scen_paths:
        scen = load_scenario(path)
        grid = load_map(scen.map_path(scen.rows[0]))
        ws = SearchWorkspace.for_grid(grid)
        rows = [r for r in scen.rows if not r.unreachable and r.optimal_length > 0]
        base = [astar(grid, r.start, r.goal, workspace=ws) for r in rows]
        per_map[path.name] = {}
        for name, w, rate in variants:
            exp_r, cost_r, time_r, worst_bound = [], [], [], 0.0
            for r, b in zip(rows, base, strict=True):
                res = improved_astar(grid, r.start, r.goal, weight_cap=w, obstacle_rate=rate,
                                     workspace=ws)
                exp_r.append(res.expanded / b.expanded)
                cost_r.append(res.cost_m / b.cost_m)
                time_r.append(res.time_s / b.time_s)
                worst_bound = max(worst_bound, res.cost_m / (w * b.cost_m))
            per_map[path.name][name] = {
                "rows": len(rows), "expansions": float(np.median(exp_r)),
                "cost": float(np.median(cost_r)), "cost_mean": float(np.mean(cost_r)),
                "cost_max": float(np.max(cost_r)), "time": float(np.median(time_r)),
                "bound_used": worst_bound}
            pooled[name][0].extend(exp_r)
            pooled[name][1].extend(cost_r)
            pooled[name][2].extend(time_r)
    return {
        "per_map": per_map,
        "pooled": {name: {"rows": len(e), "expansions": float(np.median(e)),
                          "cost": float(np.median(c)), "time": float(np.median(t))}
                   for name, (e, c, t) in pooled.items()},
    }


def section_improved(scen_paths: Sequence[Path], weights: Sequence[float],
                     out: TextIO) -> dict[str, Any]:
    """Print :func:`improved_study` and the goal."""
    print(f"\n== improved A* vs classic A* on every row of {len(scen_paths)} .scen files ==",
          file=out)
    study = improved_study(scen_paths, weights, DEFAULT_WEIGHT_CAP)
    print("  medians of per-row ratios improved / classic (expanded nodes, path cost, time); "
          "max cost ratio; max of cost / (W x optimal), which must stay <= 1", file=out)
    print(f"  {'map':<32}{'variant':<20}{'rows':>6}{'expanded':>10}{'cost':>8}{'time':>7}"
          f"{'max cost':>10}{'bound':>7}", file=out)
    for map_name, variants in study["per_map"].items():
        for name, e in variants.items():
            print(f"  {map_name:<32}{name:<20}{e['rows']:>6}{e['expansions']:>10.3f}"
                  f"{e['cost']:>8.4f}{e['time']:>7.2f}{e['cost_max']:>10.3f}"
                  f"{e['bound_used']:>7.3f}", file=out)
    for name, e in study["pooled"].items():
        print(f"  {'all rows pooled':<32}{name:<20}{e['rows']:>6}{e['expansions']:>10.3f}"
              f"{e['cost']:>8.4f}{e['time']:>7.2f}", file=out)
    default = study["pooled"].get(f"Q-weight W={DEFAULT_WEIGHT_CAP:g}")
    if default is not None:
        ok = (default["expansions"] <= GOAL_IMPROVED_EXPANSIONS
              and default["cost"] <= GOAL_IMPROVED_COST)
        study["goal_met"] = ok
        print(f"  goal <= {GOAL_IMPROVED_EXPANSIONS}x expansions at <= {GOAL_IMPROVED_COST}x "
              f"cost, median over all rows, default W={DEFAULT_WEIGHT_CAP:g}: "
              f"{'met' if ok else 'MISSED'} ({default['expansions']:.3f}x expansions, "
              f"{default['cost']:.4f}x cost)", file=out)
    bound_ok = all(e["bound_used"] <= 1.0 + 1e-9
                   for v in study["per_map"].values() for e in v.values())
    study["bound_ok"] = bound_ok
    print(f"  bound cost <= W x optimal on every row: {'held' if bound_ok else 'BROKEN'}",
          file=out)
    return study


# --------------------------------------------------------------------------- command
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``agvfleet bench planner``."""
    parser.add_argument("--sections", default="movingai,warehouse,improved",
                        help="comma-separated: movingai, warehouse, improved (default all)")
    parser.add_argument("--data", type=Path, default=None, metavar="DIR",
                        help="reference data folder (default: see fleet.datafiles)")
    parser.add_argument("--scen", type=Path, default=None, metavar="FILE",
                        help="the .scen file of the movingai section "
                             "(default DATA/movingai/AcrosstheCape.map.scen)")
    parser.add_argument("--peer-every", type=int, default=20, metavar="K",
                        help="peers run on every K-th .scen row (default 20)")
    parser.add_argument("--ros-map", type=Path, default=None, metavar="YAML",
                        help="the map of the warehouse section "
                             "(default DATA/ros-maps/aws-small-warehouse/map.yaml)")
    parser.add_argument("--pairs", type=int, default=30, help="random pairs on the ROS map")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random pairs")
    parser.add_argument("--peers", default="binary,pyastar2d,networkx",
                        help="comma-separated peers besides this project's A*: binary (the "
                             "same A* over a binary heap), pyastar2d, networkx")
    parser.add_argument("--scen-dir", type=Path, default=None, metavar="DIR",
                        help="the .scen files of the improved section (default DATA/movingai)")
    parser.add_argument("--weights", default="1.25,1.5,1.75,2,3",
                        help="weight caps W of the improved section")
    add_json_argument(parser)


def _split(text: str, allowed: set[str], what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad:
        raise ValueError(f"unknown {what} {', '.join(bad)}; "
                         f"choose from {', '.join(sorted(allowed))}")
    return items


def run(args: argparse.Namespace, out: TextIO = sys.stdout) -> int:
    """Run the chosen sections and print their tables; exit status 0 (goals are reported)."""
    sections = _split(args.sections, {"movingai", "warehouse", "improved"}, "section")
    peers = _split(args.peers, {"binary", "networkx", "pyastar2d"}, "peer")
    if args.peer_every < 1 or args.pairs < 1:
        raise ValueError("--peer-every and --pairs must be >= 1")
    weights = [float(w) for w in args.weights.split(",") if w.strip()]
    if any(not (math.isfinite(w) and w >= 1.0) for w in weights):
        raise ValueError(f"--weights must be numbers >= 1, got {args.weights}")
    data = args.data or reference_data_dir()
    t0 = time.perf_counter()
    warm_up()
    print(f"agvfleet bench planner: per-query wall time, one run, peers in turn on each query "
          f"(networkx {importlib.import_module('networkx').__version__}, "
          f"numpy {np.__version__})", file=out)
    figures: dict[str, Any] = {}
    if "movingai" in sections:
        scen = args.scen or data / "movingai" / "AcrosstheCape.map.scen"
        figures["movingai"] = section_movingai(scen, peer_every=args.peer_every, peers=peers,
                                               out=out)
    if "warehouse" in sections:
        ros = args.ros_map or data / "ros-maps" / "aws-small-warehouse" / "map.yaml"
        figures["warehouse"] = section_warehouse(ros, pairs=args.pairs, seed=args.seed,
                                                 peers=peers, out=out)
    if "improved" in sections:
        folder = args.scen_dir or data / "movingai"
        scens = sorted(folder.glob("*.scen"))
        if not scens:
            raise ValueError(f"no .scen files in {folder}")
        figures["improved"] = section_improved(scens, weights, out)
    print(f"\n(bench took {time.perf_counter() - t0:.0f} s)", file=out)
    if args.json is not None:
        write_json(args.json, NAME, args, figures)
    return 0
