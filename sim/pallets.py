"""Unknown static obstacles: pallets that appear in allowed areas and disappear, seeded.

Appearances are a Poisson process; each pallet lives for an exponentially
distributed time. A new pallet is an axis-aligned rectangle of the given size
(turned a quarter turn half of the time) placed uniformly inside one of the
areas (chosen in proportion to area) so that it covers only free cells, stays
clear of stations, traffic zones (``zone_clearance_m`` from each zone's bounding
box: an AGV leaving a one-lane lane must turn out of its mouth), walkways, AGVs,
people and other pallets, and, with a
``passage_m`` above 0, cuts no station and no AGV off from another: wherever a
vehicle ``passage_m`` wide could drive between two of them before, it still
can (a pallet across an aisle with a way round, or beside a wide enough gap, is
allowed; one across a dead end is not). A placement that fails a bounded
number of tries is skipped (counted in ``skipped``). Pallets are never in the
AGVs' map. Units: m, s.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from planner.grid import OCCUPIED, GridMap
from sim.collisions import rect_gaps

__all__ = ["PalletConfig", "PalletField"]

FloatArray = npt.NDArray[np.float64]

_TRIES = 30
_OUTLINE_SPACING_M = 0.2
# how far a station or an AGV may stand from the passable space and still count as on it
# (a station at the end of its bay, an AGV against a wall): m
_ACCESS_M = 2.0


@dataclass(frozen=True)
class PalletConfig:
    """See :class:`fleet.site.PalletSpec` for the meaning of each field."""

    rate_per_h: float = 0.0
    mean_lifetime_s: float = 600.0
    size_m: tuple[float, float] = (1.2, 0.8)
    areas: tuple[tuple[float, float, float, float], ...] = ()
    max_count: int = 5
    station_clearance_m: float = 1.5
    min_agv_distance_m: float = 5.0
    min_person_distance_m: float = 1.0
    walkway_clearance_m: float = 0.5
    pallet_gap_m: float = 0.5
    passage_m: float = 0.0
    zone_clearance_m: float = 0.0


class PalletField:
    """The pallets present, advanced by :meth:`step`.

    ``ids`` and ``rects`` ((M, 4) [x0, y0, x1, y1], m) describe the pallets now;
    ``outline`` holds points on their edges (for the sensor) and is rebuilt
    only when the set changes (``version`` counts the changes).
    """

    def __init__(self, config: PalletConfig, grid: GridMap, stations_xy: FloatArray,
                 walkways: Sequence[FloatArray], seed: np.random.SeedSequence, *,
                 zone_boxes: FloatArray | None = None) -> None:
        if config.rate_per_h > 0 and not config.areas:
            raise ValueError("pallets with a positive rate need at least one area")
        self.config = config
        self.grid = grid
        self.stations_xy = np.asarray(stations_xy, dtype=np.float64).reshape(-1, 2)
        self._walk_pts = _sample_lines(walkways, 0.1)
        # (K, 4) [x0, y0, x1, y1] m: the traffic zones' bounding boxes
        self._zone_boxes = (np.zeros((0, 4)) if zone_boxes is None
                            else np.asarray(zone_boxes, dtype=np.float64).reshape(-1, 4))
        self._rng = np.random.Generator(np.random.PCG64(seed))
        self.ids: list[str] = []
        self.rects = np.zeros((0, 4))
        self.rects.setflags(write=False)
        self._expires: list[float] = []
        self._count = 0
        self.skipped = 0
        self.version = 0
        self.outline = np.zeros((0, 2))
        areas = np.asarray(config.areas, dtype=np.float64).reshape(-1, 4)
        self._areas = areas
        sizes = (areas[:, 2] - areas[:, 0]) * (areas[:, 3] - areas[:, 1])
        self._area_p = sizes / sizes.sum() if len(sizes) else sizes
        self._next = self._draw_gap(0.0)

    def _draw_gap(self, t: float) -> float:
        if self.config.rate_per_h <= 0:
            return math.inf
        return t + float(self._rng.exponential(3600.0 / self.config.rate_per_h))

    def step(self, t: float, agv_xy: FloatArray, agv_r: FloatArray,
             person_xy: FloatArray) -> bool:
        """Remove expired pallets and place due ones at time ``t`` (s); True if anything changed."""
        changed = False
        if self._expires and min(self._expires) <= t:
            keep = [k for k, e in enumerate(self._expires) if e > t]
            self.ids = [self.ids[k] for k in keep]
            self._expires = [self._expires[k] for k in keep]
            self.rects = self.rects[keep]
            changed = True
        while self._next <= t:
            self._next = self._draw_gap(self._next)
            if len(self.ids) >= self.config.max_count:
                self.skipped += 1
                continue
            rect = self._find_place(agv_xy, agv_r, person_xy)
            if rect is None:
                self.skipped += 1
                continue
            self._add(rect, t + float(self._rng.exponential(self.config.mean_lifetime_s)))
            changed = True
        if changed:
            self._publish()
        return changed

    def place(self, rect: tuple[float, float, float, float], *, until: float) -> str:
        """Put a pallet down by hand (a scenario, a test): ``rect`` [x0, y0, x1, y1] (m),
        gone at site time ``until`` (s); no placement rule applies and no random number is
        drawn. Returns its id."""
        box = np.asarray(rect, dtype=np.float64).reshape(4)
        if not (np.isfinite(box).all() and box[2] > box[0] and box[3] > box[1]):
            raise ValueError(f"a pallet needs a finite rect with x0 < x1 and y0 < y1, got {rect}")
        pallet_id = self._add(box, float(until))
        self._publish()
        return pallet_id

    def _add(self, rect: FloatArray, expires: float) -> str:
        """Append one pallet (``_publish`` makes it seen); its id."""
        pallet_id = f"pallet-{self._count}"
        self._count += 1
        self.ids.append(pallet_id)
        self._expires.append(expires)
        self.rects = np.vstack([self.rects, rect[None, :]])
        return pallet_id

    def _publish(self) -> None:
        """After a change: a new version, the outline rebuilt, both arrays read-only."""
        self.version += 1
        self.outline = _outlines(self.rects, _OUTLINE_SPACING_M)
        self.rects.setflags(write=False)
        self.outline.setflags(write=False)

    def _find_place(self, agv_xy: FloatArray, agv_r: FloatArray,
                    person_xy: FloatArray) -> FloatArray | None:
        cfg, rng = self.config, self._rng
        for _ in range(_TRIES):
            a = self._areas[int(rng.choice(len(self._areas), p=self._area_p))]
            w, h = cfg.size_m if rng.random() < 0.5 else cfg.size_m[::-1]
            if w > a[2] - a[0] or h > a[3] - a[1]:
                continue
            x0 = float(rng.uniform(a[0], a[2] - w))
            y0 = float(rng.uniform(a[1], a[3] - h))
            rect = np.array([x0, y0, x0 + w, y0 + h])
            if self._fits(rect, agv_xy, agv_r, person_xy):
                return rect
        return None

    def _fits(self, rect: FloatArray, agv_xy: FloatArray, agv_r: FloatArray,
              person_xy: FloatArray) -> bool:
        cfg = self.config
        one = rect[None, :]

        def clear_of(points: FloatArray, radii: FloatArray | float, gap: float) -> bool:
            if not len(points):
                return True
            r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(points),))
            return bool(np.all(rect_gaps(points, r, one) >= gap))

        if not (clear_of(self.stations_xy, 0.0, cfg.station_clearance_m)
                and clear_of(agv_xy, agv_r, cfg.min_agv_distance_m)
                and clear_of(person_xy, 0.0, cfg.min_person_distance_m)
                and clear_of(self._walk_pts, 0.0, cfg.walkway_clearance_m)):
            return False
        if len(self._zone_boxes) and np.any(_box_gaps(rect, self._zone_boxes)
                                             < cfg.zone_clearance_m):
            return False
        for other in self.rects:
            if (rect[0] - cfg.pallet_gap_m < other[2] and other[0] < rect[2] + cfg.pallet_gap_m
                    and rect[1] - cfg.pallet_gap_m < other[3]
                    and other[1] < rect[3] + cfg.pallet_gap_m):
                return False
        return self._on_free_cells(rect) and self._leaves_passage(rect, agv_xy)

    def _leaves_passage(self, rect: FloatArray, agv_xy: FloatArray) -> bool:
        """Whether every two stations or AGVs a vehicle ``passage_m`` wide could drive
        between with the pallets there now, it still can with ``rect`` added.

        Passable: cells whose clearance (from walls and pallets) is at least half the
        passage; each station and AGV stands for its nearest passable cell within
        ``_ACCESS_M`` (none: it does not count). 4-connected, so no way squeezes
        between two diagonal cells."""
        if self.config.passage_m <= 0:
            return True
        half = self.config.passage_m / 2
        keys = np.vstack([self.stations_xy, np.asarray(agv_xy, dtype=np.float64).reshape(-1, 2)])
        before = self._passable(self.rects, half)
        after = self._passable(np.vstack([self.rects, rect[None, :]]), half)
        lab_before = _access_labels(before, keys, self.grid)
        lab_after = _access_labels(after, keys, self.grid)
        joined: dict[int, int] = {}
        for b, a in zip(lab_before.tolist(), lab_after.tolist(), strict=True):
            if b == 0:
                continue                   # not on the passable space before: nothing to cut
            if a == 0 or joined.setdefault(b, a) != a:
                return False               # cut off, or split from the others it was with
        return True

    def _passable(self, rects: FloatArray, half: float) -> npt.NDArray[np.bool_]:
        """Free cells at least ``half`` m from walls and from every rectangle of ``rects``."""
        g = self.grid
        cells = g.cells.copy()
        for x0, y0, x1, y1 in rects:
            cx0, cy0 = g.world_to_cell(float(x0), float(y0))
            cx1, cy1 = g.world_to_cell(float(x1), float(y1))
            xa, xb = sorted((cx0, cx1))
            ya, yb = sorted((cy0, cy1))
            cells[max(ya, 0):yb + 1, max(xa, 0):xb + 1] = OCCUPIED
        out: npt.NDArray[np.bool_] = g.with_cells(cells).clearance >= half
        return out

    def _on_free_cells(self, rect: FloatArray) -> bool:
        """Whether every cell the rectangle overlaps is free (sampled at a quarter cell)."""
        g = self.grid
        step = g.resolution / 4
        xs = np.linspace(rect[0], rect[2], max(2, math.ceil((rect[2] - rect[0]) / step) + 1))
        ys = np.linspace(rect[1], rect[3], max(2, math.ceil((rect[3] - rect[1]) / step) + 1))
        for x in xs:
            for y in ys:
                cx, cy = g.world_to_cell(float(x), float(y))
                if not g.is_free(cx, cy):
                    return False
        return True


def _box_gaps(rect: FloatArray, boxes: FloatArray) -> FloatArray:
    """Edge-to-edge distances (m) from one rectangle to each of (K, 4) boxes (0: touching
    or overlapping)."""
    gx = np.maximum(np.maximum(boxes[:, 0] - rect[2], rect[0] - boxes[:, 2]), 0.0)
    gy = np.maximum(np.maximum(boxes[:, 1] - rect[3], rect[1] - boxes[:, 3]), 0.0)
    out: FloatArray = np.hypot(gx, gy)
    return out


def _access_labels(passable: npt.NDArray[np.bool_], xy: FloatArray,
                   grid: GridMap) -> npt.NDArray[np.int64]:
    """Per point, the label of the 4-connected passable region of its nearest passable
    cell within ``_ACCESS_M``; 0 where there is none."""
    labels, count = ndimage.label(passable)
    if count == 0:
        return np.zeros(len(xy), dtype=np.int64)
    dist, (iy, ix) = ndimage.distance_transform_edt(~passable, return_indices=True)
    out = np.zeros(len(xy), dtype=np.int64)
    for k, (x, y) in enumerate(xy.tolist()):
        cx, cy = grid.world_to_cell(x, y)
        if not grid.in_bounds(cx, cy) or dist[cy, cx] * grid.resolution > _ACCESS_M:
            continue
        out[k] = labels[iy[cy, cx], ix[cy, cx]]
    return out


def _sample_lines(lines: Sequence[FloatArray], spacing: float) -> FloatArray:
    pts = [np.zeros((0, 2))]
    for line in lines:
        line = np.asarray(line, dtype=np.float64)
        for p, q in itertools.pairwise(line):
            n = max(2, math.ceil(float(np.hypot(*(q - p))) / spacing) + 1)
            pts.append(p + (q - p) * np.linspace(0.0, 1.0, n)[:, None])
    return np.vstack(pts)


def _outlines(rects: FloatArray, spacing: float) -> FloatArray:
    """Points along each rectangle's edges, corners included, at most ``spacing`` apart."""
    pts = [np.zeros((0, 2))]
    for x0, y0, x1, y1 in rects:
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        for p, q in itertools.pairwise(corners):
            n = max(1, math.ceil(float(np.hypot(*(q - p))) / spacing))
            pts.append(p + (q - p) * (np.arange(n) / n)[:, None])
    out: FloatArray = np.ascontiguousarray(np.vstack(pts))
    return out
