"""Classic and improved A* on an 8-connected occupancy grid.

Step costs are 1 (straight) and sqrt(2) (diagonal) cells, reported in metres
(times the resolution). Corner rules:

* ``strict`` (default; the paper's section 2.3 child-node rule and MovingAI's):
  a diagonal step needs both cardinal cells beside it free, so a path never
  touches an obstacle's vertex;
* ``allow`` (the paper's traditional A*): any diagonal step into a free cell,
  so paths may graze (or slip between) obstacle vertices.

Heuristics: ``octile`` (exact on an empty grid) or ``euclidean``; both are
consistent, so classic A* returns an optimal path. The open list of classic
A* is a radix heap (ties on f: last in, first out) or, with
``queue="binary"``, a binary heap (ties on f: larger g first); weighted
searches always use the binary heap. Every search is deterministic.

Searches run in the compiled kernel of :mod:`planner.astar_kernel`. Pass a
:class:`SearchWorkspace` to reuse its buffers across queries on maps of one
shape (an agent replanning on its site map): a query then touches only the
cells it visits. A workspace is not thread-safe; use one per thread.

Example::

    result = astar(grid, (0, 0), (9, 4))
    result.cells, result.cost_m, result.expanded
"""

from __future__ import annotations

import math
import operator
import time
import weakref
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from planner import astar_kernel as kernel
from planner.errors import InvalidEndpointError, NoPathError, SearchLimitError
from planner.grid import GridMap
from planner.obstacle_rate import summed_area_table

__all__ = [
    "DEFAULT_WEIGHT_CAP",
    "Corners",
    "Heuristic",
    "Queue",
    "SearchResult",
    "SearchWorkspace",
    "astar",
    "improved_astar",
    "path_cost_cells",
    "warm_up",
]

Corners = Literal["strict", "allow"]
Heuristic = Literal["octile", "euclidean"]
Queue = Literal["radix", "binary"]

#: Default cap W of the improved A* weight clamp(1/Q, 1, W). Chosen from the
#: measurement on all 3999 MovingAI .scen rows with a path (``agvfleet bench planner``,
#: docs/benchmarks.md): W = 1.75 gives the median row 0.47x the expansions of
#: classic A* at 1.03x its cost (W = 1.5: 0.58x at 1.02x; W = 2: 0.44x at 1.04x), and
#: no path can exceed 1.75 x optimal.
DEFAULT_WEIGHT_CAP: Final = 1.75

# expansions per kernel call when a clock or an expansion budget is watched
_CHUNK: Final = 16384


@dataclass(frozen=True)
class SearchResult:
    """A path found by A*.

    Attributes:
        cells: (N, 2) int64 cells (x, y) from start to goal inclusive.
        cost_m: path length along the cells, metres.
        expanded: nodes taken off the open list (a reopened node counts again).
        time_s: wall time of the search, seconds.
    """

    cells: npt.NDArray[np.int64]
    cost_m: float
    expanded: int
    time_s: float


@dataclass(frozen=True, eq=False)
class _Prepared:
    """What the kernel needs of one map: the flat padded free mask and its row stride."""

    free: npt.NDArray[np.uint8]
    wp: int


class SearchWorkspace:
    """Reusable search buffers for maps of one shape (height, width in cells).

    Buffers are stamped with a generation number, so a new query does not
    clear them; the padded map of the last grid searched is kept too.
    About 36 bytes per cell for classic A*, 64 once weighted searches ran too.

    Example: ``ws = SearchWorkspace.for_grid(grid); astar(grid, a, b, workspace=ws)``.
    """

    def __init__(self, height: int, width: int) -> None:
        if height <= 0 or width <= 0:
            raise ValueError(f"a workspace needs a positive shape, got {height}x{width}")
        self.height = int(height)
        self.width = int(width)
        n = (self.height + 2) * (self.width + 2)
        if n >= 2**31:
            raise ValueError("map too large for int32 node indices")
        self.nodes = np.zeros((n, kernel.N_COLUMNS), dtype=np.int32)
        self.state = np.zeros(kernel.N_STATE, dtype=np.int64)
        # the binary heap (weighted searches) and the radix pool (classic) come when needed
        self._heap: npt.NDArray[np.float64] | None = None
        self._incons: npt.NDArray[np.int32] | None = None
        self._pool: tuple[npt.NDArray[np.uint64], npt.NDArray[np.int32],
                          npt.NDArray[np.int32]] | None = None
        self.radix_head = np.full(kernel.RADIX_BUCKETS, -1, dtype=np.int32)
        self.fbits = np.zeros(1, dtype=np.float64)
        self.ubits = self.fbits.view(np.uint64)
        self._gen = 0
        self._grid_ref: weakref.ref[GridMap] | None = None
        self._prepared: _Prepared | None = None
        self._sat_ref: weakref.ref[GridMap] | None = None
        self._sat: npt.NDArray[np.int32] | None = None

    @property
    def heap(self) -> npt.NDArray[np.float64]:
        """Rows (f, g, node) of the binary heap of weighted searches."""
        if self._heap is None:
            self._heap = np.empty((len(self.nodes), 3), dtype=np.float64)
        return self._heap

    @property
    def incons(self) -> npt.NDArray[np.int32]:
        """Nodes that became inconsistent in phase 1 of a weighted search."""
        if self._incons is None:
            self._incons = np.empty(len(self.nodes), dtype=np.int32)
        return self._incons

    def radix_pool(self, grow: bool = False) -> tuple[npt.NDArray[np.uint64],
                                                      npt.NDArray[np.int32],
                                                      npt.NDArray[np.int32]]:
        """Entry pool (key, node, next) of the radix heap; ``grow`` doubles it, keeping
        its entries."""
        pool = self._pool
        if pool is None:
            n = len(self.nodes)
            pool = (np.zeros(n, np.uint64), np.zeros(n, np.int32), np.zeros(n, np.int32))
        elif grow:
            keys, nodes, nexts = pool
            pool = (np.concatenate([keys, np.zeros_like(keys)]),
                    np.concatenate([nodes, np.zeros_like(nodes)]),
                    np.concatenate([nexts, np.zeros_like(nexts)]))
        self._pool = pool
        return pool

    @classmethod
    def for_grid(cls, grid: GridMap) -> SearchWorkspace:
        """A workspace sized for ``grid``."""
        return cls(grid.height, grid.width)

    def next_generation(self) -> int:
        """A fresh stamp for a new query (clears the table once every 2**31 - 1 queries)."""
        self._gen += 1
        if self._gen >= 2**31:
            self.nodes.fill(0)
            self._gen = 1
        return self._gen

    def prepare(self, grid: GridMap) -> _Prepared:
        """The padded free mask of ``grid``, built once per grid object."""
        if (grid.height, grid.width) != (self.height, self.width):
            raise ValueError(f"workspace is for {self.width}x{self.height} maps, the grid is "
                             f"{grid.width}x{grid.height}")
        if self._grid_ref is not None and self._grid_ref() is grid and self._prepared:
            return self._prepared
        free = np.zeros((self.height + 2, self.width + 2), dtype=np.uint8)
        free[1:-1, 1:-1] = ~grid.blocked
        self._prepared = _Prepared(free.ravel(), self.width + 2)
        self._grid_ref = weakref.ref(grid)
        return self._prepared

    def summed_area(self, grid: GridMap) -> npt.NDArray[np.int32]:
        """The flat summed-area table of ``grid``'s blocked cells, built once per grid."""
        if self._sat_ref is not None and self._sat_ref() is grid and self._sat is not None:
            return self._sat
        self._sat = summed_area_table(grid.blocked).ravel()
        self._sat_ref = weakref.ref(grid)
        return self._sat


_NO_SAT: Final = np.zeros(1, dtype=np.int32)
_SQRT2: Final = math.sqrt(2.0)


def _check_endpoint(grid: GridMap, cell: tuple[int, int], what: str) -> tuple[int, int]:
    try:
        x, y = cell
        # operator.index takes ints and numpy integers, and refuses 2.7 instead of truncating
        x, y = operator.index(x), operator.index(y)
    except (TypeError, ValueError):
        raise InvalidEndpointError(f"{what} must be a cell (x, y) of integers, "
                                   f"got {cell!r}") from None
    h, w = grid.cells.shape
    if not (0 <= x < w and 0 <= y < h):
        raise InvalidEndpointError(f"{what} ({x}, {y}) lies off the {w}x{h} "
                                   f"map{' ' + grid.name if grid.name else ''}")
    if grid.blocked[y, x]:
        raise InvalidEndpointError(f"{what} ({x}, {y}) is on an obstacle")
    return x, y


def _search(grid: GridMap, start: tuple[int, int], goal: tuple[int, int], *, corners: str,
            heuristic: str, weight_mode: int, weight_cap: float, max_expansions: int | None,
            time_budget_s: float | None, workspace: SearchWorkspace | None,
            chunk: int, radix: bool) -> SearchResult:
    t0 = time.perf_counter()
    if corners not in ("strict", "allow"):
        raise ValueError(f"corners must be 'strict' or 'allow', not {corners!r}")
    if heuristic not in ("octile", "euclidean"):
        raise ValueError(f"heuristic must be 'octile' or 'euclidean', not {heuristic!r}")
    if max_expansions is not None and max_expansions < 0:
        raise ValueError(f"max_expansions must be >= 0, got {max_expansions}")
    if time_budget_s is not None and not time_budget_s > 0:
        raise ValueError(f"time_budget_s must be positive seconds, got {time_budget_s}")
    sx, sy = _check_endpoint(grid, start, "start")
    gx, gy = _check_endpoint(grid, goal, "goal")
    ws = workspace if workspace is not None else SearchWorkspace.for_grid(grid)
    prep = ws.prepare(grid)
    wp = prep.wp
    g_node = (gy + 1) * wp + gx + 1
    h_code = kernel.HEURISTIC_OCTILE if heuristic == "octile" else kernel.HEURISTIC_EUCLIDEAN
    sat = ws.summed_area(grid) if weight_mode == kernel.WEIGHT_OBSTACLE_RATE else _NO_SAT
    deadline = None if time_budget_s is None else t0 + time_budget_s
    watched = deadline is not None or max_expansions is not None
    gen = ws.next_generation()
    state = ws.state
    state[:] = 0
    while True:
        steps = chunk if watched else 2**62
        if max_expansions is not None:
            steps = min(steps, max_expansions - int(state[kernel.S_EXPANDED]))
            if steps <= 0:
                raise SearchLimitError(f"no path within {max_expansions} expansions "
                                       f"{_label(sx, sy, gx, gy, corners)}")
        if radix:
            ekey, enode, enext = ws.radix_pool()
            status = kernel.run_classic(
                prep.free, wp, (sy + 1) * wp + sx + 1, g_node, corners == "strict", h_code,
                ws.nodes, gen, ekey, enode, enext, ws.radix_head, ws.fbits, ws.ubits, state,
                steps)
            if status == kernel.FULL:
                ws.radix_pool(grow=True)
                continue
        else:
            status = kernel.run_search(
                prep.free, wp, (sy + 1) * wp + sx + 1, g_node, corners == "strict", h_code,
                weight_mode, float(weight_cap), sat, grid.width + 1, ws.nodes, gen, ws.heap,
                ws.incons, state, steps)
        if status == kernel.FOUND:
            break
        done = int(state[kernel.S_EXPANDED])
        if status == kernel.EXHAUSTED:
            raise NoPathError(f"no path {_label(sx, sy, gx, gy, corners)} "
                              f"({done} cells reachable)")
        if deadline is not None and time.perf_counter() >= deadline:
            raise SearchLimitError(f"no path within the time budget of {time_budget_s} s "
                                   f"({done} expansions) {_label(sx, sy, gx, gy, corners)}")
    cells, straight, diagonal = kernel.trace_path(ws.nodes, g_node, wp)
    # counted along the returned cells: after phase 1 of a weighted search they can be
    # cheaper than the goal's g (see planner.astar_kernel)
    cost = (straight + diagonal * _SQRT2) * grid.resolution
    return SearchResult(cells=cells, cost_m=cost, expanded=int(state[kernel.S_EXPANDED]),
                        time_s=time.perf_counter() - t0)


def _label(sx: int, sy: int, gx: int, gy: int, corners: str) -> str:
    return f"from ({sx}, {sy}) to ({gx}, {gy}) (corners={corners})"


def path_cost_cells(cells: npt.ArrayLike) -> float:
    """Length of an 8-connected cell path in cells: 1 per straight, sqrt(2) per diagonal step.

    Counting the steps keeps the sum exact for equal paths (see the kernel's notes).
    """
    steps = np.abs(np.diff(np.asarray(cells, dtype=np.int64).reshape(-1, 2), axis=0)).sum(axis=1)
    if (steps > 2).any() or (steps == 0).any():
        raise ValueError("not an 8-connected path of distinct successive cells")
    return int((steps == 1).sum()) + int((steps == 2).sum()) * _SQRT2


def astar(grid: GridMap, start: tuple[int, int], goal: tuple[int, int], *,
          corners: Corners = "strict", heuristic: Heuristic = "octile",
          max_expansions: int | None = None, time_budget_s: float | None = None,
          workspace: SearchWorkspace | None = None, queue: Queue = "radix") -> SearchResult:
    """Classic A*: an optimal 8-connected path from ``start`` to ``goal`` (cells x, y).

    ``queue`` picks the open list: ``radix`` (default; a monotone radix heap,
    equal f last in first out) or ``binary`` (a binary heap, equal f larger g
    first). Both are optimal and deterministic; radix took 0.54x the time of
    binary on AcrosstheCape (see :mod:`planner.astar_kernel`).

    Raises InvalidEndpointError (an endpoint off the map or blocked),
    NoPathError (none exists under the corner rule) or SearchLimitError (the
    expansion or time budget ran out first; the clock is read every
    16384 expansions).
    """
    if queue not in ("radix", "binary"):
        raise ValueError(f"queue must be 'radix' or 'binary', not {queue!r}")
    return _search(grid, start, goal, corners=corners, heuristic=heuristic,
                   weight_mode=kernel.WEIGHT_NONE, weight_cap=1.0,
                   max_expansions=max_expansions, time_budget_s=time_budget_s,
                   workspace=workspace, chunk=_CHUNK, radix=queue == "radix")


def improved_astar(grid: GridMap, start: tuple[int, int], goal: tuple[int, int], *,
                   weight_cap: float = DEFAULT_WEIGHT_CAP, obstacle_rate: bool = True,
                   corners: Corners = "strict", heuristic: Heuristic = "octile",
                   max_expansions: int | None = None, time_budget_s: float | None = None,
                   workspace: SearchWorkspace | None = None) -> SearchResult:
    """Improved A* (Sang et al. 2024, section 2.2): f = g + w(n) h(n), w = clamp(1/Q, 1, W).

    Q is the obstacle rate of the rectangle spanned by node n and the goal
    (O(1) from a summed-area table). The paper writes the weight e^(-ln Q) =
    1/Q, which is infinite at Q = 0; it is clamped to [1, W], W = ``weight_cap``
    (Q = 0 gives W). Open ground between node and goal makes the search greedy
    (weight W), a cluttered rectangle brings it back towards plain A*
    (weight -> 1 as Q -> 1). Since h is admissible and w <= W, the heuristic
    is W-admissible and closed nodes are reopened when improved, so

        cost <= W x optimal cost.

    The search first runs without reopening closed nodes and checks the bound
    against a lower bound on the optimum; only when that check fails does it go
    on with reopening (see :mod:`planner.astar_kernel`), so the bound always holds.

    Where it helps: on large maps with detours (AcrosstheCape: 0.38x the
    expansions of classic A* at 1.035x the cost, median row, W = 1.75) and
    rooms (rmtst01: 0.51x at 1.044x). Where it does not: on small or open maps
    classic A* already expands little more than the path (arena, random-32:
    1.0x). The clamp makes the weight W wherever Q <= 1/W, which is most
    rectangles, so the obstacle rate adds next to nothing over plain weighted
    A* at the same W (``obstacle_rate=False``, kept to measure exactly that).

    ``weight_cap=1`` is classic A*. Errors as :func:`astar`.
    """
    if not (math.isfinite(weight_cap) and weight_cap >= 1.0):
        raise ValueError(f"weight_cap must be a finite number >= 1, got {weight_cap}")
    mode = kernel.WEIGHT_OBSTACLE_RATE if obstacle_rate else kernel.WEIGHT_CONSTANT
    if weight_cap == 1.0:
        mode = kernel.WEIGHT_NONE
    return _search(grid, start, goal, corners=corners, heuristic=heuristic, weight_mode=mode,
                   weight_cap=weight_cap, max_expansions=max_expansions,
                   time_budget_s=time_budget_s, workspace=workspace, chunk=_CHUNK,
                   radix=False)


def warm_up() -> None:
    """Load the compiled search kernels now (from numba's cache, or by compiling them), so
    that the first real query's time is the search's. Takes well under a second once cached."""
    grid = GridMap(np.zeros((2, 3), dtype=np.uint8))
    astar(grid, (0, 0), (2, 1))
    improved_astar(grid, (0, 0), (2, 1))
