"""The traffic layer's compiled geometry against plain numpy over random cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from agents.traffic import TrafficConfig
from agents.traffic_kernel import closest_approach, far_from_polyline, polyline_prefix


def _distance_to_polyline(px: np.ndarray, py: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Per point, the least distance (m) to any segment of ``pts`` (numpy, brute force)."""
    if len(pts) == 1:
        return np.hypot(px - pts[0, 0], py - pts[0, 1])
    best = np.full(px.shape, np.inf)
    for a, b in itertools.pairwise(pts):
        ab = b - a
        t = np.clip(((px - a[0]) * ab[0] + (py - a[1]) * ab[1]) / max(ab @ ab, 1e-12), 0, 1)
        best = np.minimum(best, np.hypot(px - (a[0] + t * ab[0]), py - (a[1] + t * ab[1])))
    return best


def test_far_from_polyline_agrees_with_the_distance_to_every_segment() -> None:
    rng = np.random.default_rng(5)
    checked_near = checked_far = 0
    for _ in range(50):
        pts = rng.uniform(0, 10, size=(int(rng.integers(1, 6)), 2))
        px, py = rng.uniform(-2, 12, size=(2, 400))
        room = float(rng.uniform(0.2, 3.0))
        dist = _distance_to_polyline(px, py, pts)
        clear = np.abs(dist - room) > 1e-9          # leave out points on the boundary
        got = far_from_polyline(px, py, pts, room)
        np.testing.assert_array_equal(got[clear], (dist >= room)[clear])
        checked_near += int((~got[clear]).sum())
        checked_far += int(got[clear].sum())
    assert checked_near > 1000 and checked_far > 1000


def test_far_from_polyline_of_no_points_is_far_everywhere_and_a_point_is_a_disc() -> None:
    px, py = np.array([0.0, 1.0, 3.0]), np.array([0.0, 0.0, 0.0])
    assert far_from_polyline(px, py, np.empty((0, 2)), 1.0).all()
    np.testing.assert_array_equal(far_from_polyline(px, py, np.array([[0.0, 0.0]]), 2.0),
                                  [False, False, True])


def test_closest_approach_of_crossing_segments_is_zero_at_the_crossing() -> None:
    close = closest_approach(np.array([[0.0, 0.0], [4.0, 0.0]]),
                             np.array([[1.0, -1.0], [1.0, 1.0]]))
    assert close is not None
    dist, along_a, along_b, point, _, _ = close
    assert dist == 0.0 and along_a == 1.0 and along_b == 1.0
    np.testing.assert_allclose(point, [1.0, 0.0])
    assert closest_approach(np.empty((0, 2)), np.array([[0.0, 0.0]])) is None


def test_a_traffic_config_whose_lookahead_outruns_its_shared_route_is_refused() -> None:
    assert TrafficConfig().lookahead_m <= TrafficConfig().route_m
    with pytest.raises(ValueError, match="lookahead_m <= route_m"):
        TrafficConfig(lookahead_m=30.0, route_m=25.0)
    with pytest.raises(ValueError, match="lookahead_m"):
        TrafficConfig(lookahead_m=0.0)


def _prefix_by_cumsum(path: np.ndarray, length: float) -> np.ndarray:
    """The first ``length`` m of a polyline with numpy's cumsum and searchsorted."""
    if len(path) < 2:
        return path
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    if cum[-1] <= length:
        return path
    k = int(np.searchsorted(cum, length))
    end = path[k - 1] + (length - cum[k - 1]) / max(seg[k - 1], 1e-12) * (path[k] - path[k - 1])
    return np.vstack((path[:k], end))


def test_polyline_prefix_cuts_where_cumsum_and_searchsorted_cut_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    for case in range(3000):
        n = int(rng.integers(1, 25))
        path = np.cumsum(rng.normal(size=(n, 2)), axis=0)
        if case % 3 == 0:                       # grid paths, with repeated points
            path = np.round(path * 4) / 4
        total = float(np.cumsum(np.hypot(*np.diff(path, axis=0).T))[-1]) if n > 1 else 0.0
        for length in (float(rng.uniform(0.01, 30.0)), total, 8.0):
            got = polyline_prefix(path, length)
            want = _prefix_by_cumsum(path, length)
            assert got.shape == want.shape and np.array_equal(got, want), (path, length)
            if len(got) > 1 and got is not path:
                assert float(np.hypot(*np.diff(got, axis=0).T).sum()) == pytest.approx(length)
