"""Compiled geometry of the traffic layer: the closest approach of two polylines, which
points keep clear of a polyline, and the first metres of a polyline.

Exact segment-to-segment distances (Ericson, *Real-Time Collision Detection*,
5.1.9), so a conflict check costs a few microseconds however long the paths; the
clearance test of a refuge search runs over thousands of grid points at once.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

__all__ = ["closest_approach", "far_from_polyline", "polyline_prefix"]

FloatArray = npt.NDArray[np.float64]


@numba.njit(cache=True)
def _segments(px: float, py: float, qx: float, qy: float, rx: float, ry: float,
              sx: float, sy: float) -> tuple[float, float, float]:
    """Squared distance between segments p-q and r-s, and the parameters (0..1) of the
    closest points on each."""
    d1x, d1y = qx - px, qy - py
    d2x, d2y = sx - rx, sy - ry
    ex, ey = px - rx, py - ry
    a = d1x * d1x + d1y * d1y
    e = d2x * d2x + d2y * d2y
    f = d2x * ex + d2y * ey
    eps = 1e-18
    if a <= eps and e <= eps:
        return ex * ex + ey * ey, 0.0, 0.0
    if a <= eps:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * ex + d1y * ey
        if e <= eps:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = d1x * d2x + d1y * d2y
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    cx, cy = px + d1x * s - (rx + d2x * t), py + d1y * s - (ry + d2y * t)
    return cx * cx + cy * cy, s, t


@numba.njit(cache=True)
def _closest_kernel(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """out <- distance, arc length on a, on b, point on a (x, y), unit directions of the
    closest segments of a and of b (dx, dy each). Points count as zero-length segments."""
    best = math.inf
    sa_base = 0.0
    na, nb = a.shape[0], b.shape[0]
    for i in range(max(na - 1, 1)):
        i1 = i + 1 if na > 1 else i
        ax, ay, bx, by = a[i, 0], a[i, 1], a[i1, 0], a[i1, 1]
        la = math.hypot(bx - ax, by - ay)
        sb_base = 0.0
        for j in range(max(nb - 1, 1)):
            j1 = j + 1 if nb > 1 else j
            cx, cy, dx, dy = b[j, 0], b[j, 1], b[j1, 0], b[j1, 1]
            lb = math.hypot(dx - cx, dy - cy)
            d2, s, t = _segments(ax, ay, bx, by, cx, cy, dx, dy)
            if d2 < best:
                best = d2
                out[0] = math.sqrt(d2)
                out[1] = sa_base + s * la
                out[2] = sb_base + t * lb
                out[3] = ax + (bx - ax) * s
                out[4] = ay + (by - ay) * s
                out[5] = (bx - ax) / la if la > 1e-12 else 0.0
                out[6] = (by - ay) / la if la > 1e-12 else 0.0
                out[7] = (dx - cx) / lb if lb > 1e-12 else 0.0
                out[8] = (dy - cy) / lb if lb > 1e-12 else 0.0
            sb_base += lb
        sa_base += la


def closest_approach(a: FloatArray, b: FloatArray
                     ) -> tuple[float, float, float, FloatArray, FloatArray, FloatArray] | None:
    """The closest approach of two polylines (K, 2) and (M, 2) m (one point counts as a
    polyline): (distance m, arc length along ``a`` m, along ``b`` m, the point on ``a``,
    a's unit direction there, b's unit direction there); None if either is empty."""
    if len(a) == 0 or len(b) == 0:
        return None
    out = np.empty(9)
    _closest_kernel(np.ascontiguousarray(a, dtype=np.float64),
                    np.ascontiguousarray(b, dtype=np.float64), out)
    return (float(out[0]), float(out[1]), float(out[2]), out[3:5], out[5:7], out[7:9])


@numba.njit(cache=True)
def _far_kernel(px: FloatArray, py: FloatArray, pts: FloatArray, room: float,
                out: npt.NDArray[np.bool_]) -> None:
    n = pts.shape[0]
    for k in range(px.shape[0]):
        x, y = px[k], py[k]
        far = True
        if n == 1:
            far = math.hypot(x - pts[0, 0], y - pts[0, 1]) >= room
        for i in range(n - 1):
            ax, ay = pts[i, 0], pts[i, 1]
            abx, aby = pts[i + 1, 0] - ax, pts[i + 1, 1] - ay
            t = ((x - ax) * abx + (y - ay) * aby) / max(abx * abx + aby * aby, 1e-12)
            t = min(max(t, 0.0), 1.0)
            if math.hypot(x - (ax + t * abx), y - (ay + t * aby)) < room:
                far = False
                break
        out[k] = far


def far_from_polyline(px: FloatArray, py: FloatArray, pts: FloatArray,
                      room: float) -> npt.NDArray[np.bool_]:
    """Which points (``px[k]``, ``py[k]``) m lie at least ``room`` m from the polyline
    ``pts`` (K, 2) m (one point counts as a polyline; none: every point is far)."""
    out = np.ones(len(px), dtype=np.bool_)
    if len(pts):
        _far_kernel(np.ascontiguousarray(px, dtype=np.float64),
                    np.ascontiguousarray(py, dtype=np.float64),
                    np.ascontiguousarray(pts, dtype=np.float64), float(room), out)
    return out


@numba.njit(cache=True)
def _prefix_kernel(path: FloatArray, length: float) -> FloatArray:
    n = path.shape[0]
    seg = np.empty(n - 1)
    cum = np.empty(n)
    cum[0] = 0.0
    for k in range(1, n):
        seg[k - 1] = np.hypot(path[k, 0] - path[k - 1, 0], path[k, 1] - path[k - 1, 1])
        cum[k] = cum[k - 1] + seg[k - 1]
    if cum[n - 1] <= length:
        return path
    k = 1
    while cum[k] < length:      # the first point whose length along reaches the cut
        k += 1
    frac = (length - cum[k - 1]) / max(seg[k - 1], 1e-12)
    out = np.empty((k + 1, 2))
    out[:k] = path[:k]
    out[k, 0] = path[k - 1, 0] + frac * (path[k, 0] - path[k - 1, 0])
    out[k, 1] = path[k - 1, 1] + frac * (path[k, 1] - path[k - 1, 1])
    return out


def polyline_prefix(path: FloatArray, length: float) -> FloatArray:
    """The first ``length`` metres of an (N, 2) polyline, cut exactly on the segment where
    they end (the polyline itself if it is no longer; a path of fewer than two points as
    it is). Its lengths are summed segment by segment, as ``np.cumsum`` sums them."""
    if len(path) < 2:
        return path
    out: FloatArray = _prefix_kernel(np.ascontiguousarray(path, dtype=np.float64),
                                     float(length))
    return path if out is path else out
