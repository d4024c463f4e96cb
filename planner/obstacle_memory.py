"""What a fusion planner remembers of the obstacles it planned around, and when it forgets.

A slow obstacle (a pallet, a person or an AGV standing) that has blocked the way
ahead is stamped into the planner's copy of the map, so that the next global plan
goes round it. A stamp is kept while the sensor keeps seeing something slow there
(within ``match_m``) and forgotten when

* it has not been seen for ``forget_after_s`` (the obstacle went, or the AGV drove
  away from it), or
* the AGV is within ``clear_range_m`` of it and sees nothing slow there: the
  obstacle has gone (the sensor sees everything within its range that no wall hides).

Without forgetting, an AGV that once met a person in a one-lane aisle would never
plan through it again, and one that waits for a way to clear would wait for ever.

The stamped plan grid (the footprint-inflated map plus every stamp grown by the
footprint radius) is rebuilt only when the stamps change, in a window round each
stamp (:func:`planner.fusion_kernel.stamp_discs`).

Example::

    memory = ObstacleMemory(plan_grid, footprint_m=0.5)
    memory.stamp(obstacles.packed(), slow_mps=0.1, t=12.0)
    grid = memory.grid()                 # plan on this
    memory.update(x, y, obstacles.packed(), slow_mps=0.1, t=12.1)
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from planner.dwa import DwaInputError
from planner.fusion_kernel import stamp_discs
from planner.grid import OCCUPIED, GridMap

__all__ = ["ObstacleMemory"]

FloatArray = npt.NDArray[np.float64]

# a slow obstacle this close (m) to a stamp when stamping is the stamp seen again
_SAME_M = 0.05


@numba.njit(cache=True, error_model="numpy")
def _refresh(discs: FloatArray, seen: FloatArray, obstacles: FloatArray, slow_mps: float,
             match_m: float, t: float, x: float, y: float, clear_m: float,
             forget_s: float, keep: npt.NDArray[np.bool_]) -> bool:
    """Mark stamps seen again at ``t``; ``keep[d]`` False for a stamp to forget. Returns
    whether any is to be forgotten."""
    gone = False
    for d in range(discs.shape[0]):
        dx = discs[d, 0]
        dy = discs[d, 1]
        for o in range(obstacles.shape[0]):
            if math.hypot(obstacles[o, 2], obstacles[o, 3]) > slow_mps:
                continue
            if math.hypot(obstacles[o, 0] - dx, obstacles[o, 1] - dy) <= match_m:
                seen[d] = t
                break
        near = math.hypot(dx - x, dy - y) <= clear_m
        keep[d] = seen[d] >= t or (not near and t - seen[d] < forget_s)
        gone |= not keep[d]
    return gone


class ObstacleMemory:
    """Stamps of slow obstacles on a plan grid (see the module docstring).

    Args:
        plan_grid: the known map inflated by the planning footprint (what A* searches).
        footprint_m: how much a stamp grows (m): the footprint radius.
        forget_after_s: a stamp not seen for this long is forgotten (s); the default is
            the fusion planner's (``FusionConfig.forget_after_s``).
        match_m: a slow obstacle within this of a stamp refreshes it (m).
        clear_range_m: a stamp this close to the AGV with nothing slow seen there is
            forgotten at once (m); 0 switches that off.
    """

    def __init__(self, plan_grid: GridMap, *, footprint_m: float,
                 forget_after_s: float = 60.0, match_m: float = 0.5,
                 clear_range_m: float = 2.5) -> None:
        for name, value in (("footprint_m", footprint_m), ("forget_after_s", forget_after_s),
                            ("match_m", match_m), ("clear_range_m", clear_range_m)):
            if not (math.isfinite(value) and value >= 0):
                raise DwaInputError(f"ObstacleMemory: {name} must be a finite number >= 0, "
                                    f"got {value}")
        self.base = plan_grid
        self.footprint_m = float(footprint_m)
        self.forget_after_s = float(forget_after_s)
        self.match_m = float(match_m)
        self.clear_range_m = float(clear_range_m)
        self._discs = np.zeros((0, 3))
        self._seen = np.zeros(0)
        self._keep = np.zeros(0, dtype=bool)
        # the stamped grids built since the stamps last changed, by berth (m)
        self._grids: dict[float, GridMap] = {}

    def __len__(self) -> int:
        return len(self._discs)

    @property
    def discs(self) -> FloatArray:
        """(D, 3) stamps: x m, y m, the obstacle's radius m (read-only view)."""
        out = self._discs.view()
        out.setflags(write=False)
        return out

    def stamp(self, obstacles: FloatArray, *, slow_mps: float, t: float) -> int:
        """Stamp every obstacle row (x, y, vx, vy, radius) no faster than ``slow_mps``
        (m/s) at ``t`` (s); one already stamped there is refreshed. Returns how many are
        new."""
        if len(obstacles) == 0:
            return 0
        slow = np.hypot(obstacles[:, 2], obstacles[:, 3]) <= slow_mps
        if not slow.any():
            return 0
        before = len(self._discs)
        discs = [*map(list, self._discs.tolist())]
        seen = self._seen.tolist()
        for x, y, r in obstacles[slow][:, [0, 1, 4]].tolist():
            same = next((k for k, (qx, qy, _) in enumerate(discs)
                         if math.hypot(qx - x, qy - y) <= _SAME_M), None)
            if same is None:
                discs.append([x, y, r])
                seen.append(float(t))
            else:
                seen[same] = float(t)
                discs[same][2] = max(discs[same][2], r)
        grew = any(d[2] > o for d, o in zip(discs, self._discs[:, 2].tolist(), strict=False))
        self._discs = np.array(discs, dtype=np.float64).reshape(-1, 3)
        self._seen = np.array(seen, dtype=np.float64)
        if len(discs) > before or grew:
            self._keep = np.ones(len(self._discs), dtype=bool)
            self._grids.clear()
        return len(discs) - before

    def update(self, x: float, y: float, obstacles: FloatArray, *, slow_mps: float,
               t: float) -> bool:
        """Refresh the stamps seen from (x, y) m at ``t`` s and forget the gone ones;
        whether any was forgotten."""
        if not len(self._discs):
            return False
        if not _refresh(self._discs, self._seen, obstacles, slow_mps, self.match_m, t, x, y,
                        self.clear_range_m, self.forget_after_s, self._keep):
            return False
        keep = self._keep
        self._discs = self._discs[keep]
        self._seen = self._seen[keep]
        self._keep = np.ones(len(self._discs), dtype=bool)
        self._grids.clear()
        return True

    def clear(self) -> None:
        """Forget every stamp."""
        if len(self._discs):
            self._discs = np.zeros((0, 3))
            self._seen = np.zeros(0)
            self._keep = np.zeros(0, dtype=bool)
            self._grids.clear()

    def grid(self, berth_m: float = 0.0) -> GridMap:
        """The plan grid with every stamp, grown by the footprint and half a cell (a cell
        whose centre is that close to an obstacle has its footprint touch it) and by
        ``berth_m`` more (room a plan leaves round what it did not expect); the plan grid
        itself (the same object) when there is no stamp."""
        if not len(self._discs):
            return self.base
        grid = self._grids.get(berth_m)
        if grid is None:
            base = self.base
            cells = base.cells.copy()
            blocked = np.zeros(cells.shape, dtype=bool)
            res = base.resolution
            fxy = np.array([base.world_to_cell_float(x, y)
                            for x, y in self._discs[:, :2].tolist()])
            reach = (self._discs[:, 2] + self.footprint_m + berth_m + 0.5 * res) / res
            stamp_discs(blocked, np.column_stack([fxy, reach]))
            cells[blocked] = OCCUPIED
            grid = self._grids[berth_m] = base.with_cells(cells)
        return grid
