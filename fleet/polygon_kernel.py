"""Compiled point-in-polygon test for zones: which points lie inside an outline, or near it.

The traffic layer asks it for every AGV's route (about a hundred points, every
half second) and for the thousands of cells of a refuge search; in numpy each call
built (N, K) temporaries, which cost more than the test itself.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

__all__ = ["points_in_polygon"]

FloatArray = npt.NDArray[np.float64]


@numba.njit(cache=True)
def _inside_kernel(pts: FloatArray, poly: FloatArray, margin: float,
                   out: npt.NDArray[np.bool_]) -> None:
    k = poly.shape[0]
    for i in range(pts.shape[0]):
        x, y = pts[i, 0], pts[i, 1]
        inside = False
        near = False
        for j in range(k):
            ax, ay = poly[j, 0], poly[j, 1]
            nj = j + 1 if j + 1 < k else 0
            bx, by = poly[nj, 0], poly[nj, 1]
            # even-odd rule: a ray to the left of the point crosses this edge
            if (ay > y) != (by > y) and x < (bx - ax) * (y - ay) / (by - ay + 1e-300) + ax:
                inside = not inside
            if margin > 0 and not near:
                abx, aby = bx - ax, by - ay
                t = ((x - ax) * abx + (y - ay) * aby) / max(abx * abx + aby * aby, 1e-300)
                t = min(max(t, 0.0), 1.0)
                near = math.hypot(x - (ax + t * abx), y - (ay + t * aby)) <= margin
        out[i] = inside or near


def points_in_polygon(pts: FloatArray, poly: FloatArray, margin: float = 0.0
                      ) -> npt.NDArray[np.bool_]:
    """Which of ``pts`` (N, 2) m lie inside ``poly`` (K, 2) m (even-odd rule) or within
    ``margin`` m of its edges."""
    points = np.ascontiguousarray(pts, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(points), dtype=np.bool_)
    if len(points) and len(poly):
        _inside_kernel(points, np.ascontiguousarray(poly, dtype=np.float64), float(margin),
                       out)
    return out
