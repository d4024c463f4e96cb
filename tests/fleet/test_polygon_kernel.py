"""The compiled point-in-polygon test against the plain numpy formula over random cases."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fleet.polygon_kernel import points_in_polygon


def _reference(pts: npt.NDArray[np.float64], poly: npt.NDArray[np.float64],
               margin: float) -> npt.NDArray[np.bool_]:
    """Even-odd rule and distance to the edges, with (N, K) numpy temporaries."""
    x, y = pts[:, 0:1], pts[:, 1:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    crosses = ((a[:, 1] > y) != (b[:, 1] > y)) & (
        x < (b[:, 0] - a[:, 0]) * (y - a[:, 1]) / (b[:, 1] - a[:, 1] + 1e-300) + a[:, 0])
    inside: npt.NDArray[np.bool_] = (np.count_nonzero(crosses, axis=1) % 2) == 1
    if margin > 0:
        ab = b - a
        t = np.clip(((pts[:, None, 0] - a[:, 0]) * ab[:, 0] + (pts[:, None, 1] - a[:, 1])
                     * ab[:, 1]) / np.maximum((ab ** 2).sum(axis=1), 1e-300), 0.0, 1.0)
        d = np.hypot(pts[:, None, 0] - (a[:, 0] + t * ab[:, 0]),
                     pts[:, None, 1] - (a[:, 1] + t * ab[:, 1])).min(axis=1)
        inside |= d <= margin
    return inside


def test_points_in_polygon_agrees_with_numpy_on_random_polygons_and_margins() -> None:
    rng = np.random.default_rng(11)
    inside_seen = outside_seen = 0
    for _ in range(60):
        k = int(rng.integers(3, 9))
        angles = np.sort(rng.uniform(0, 2 * np.pi, k))
        radii = rng.uniform(1.0, 4.0, k)                  # star-shaped, may be concave
        poly = np.column_stack((5 + radii * np.cos(angles), 5 + radii * np.sin(angles)))
        pts = rng.uniform(0, 10, size=(300, 2))
        margin = float(rng.choice([0.0, 0.3, 1.0]))
        got = points_in_polygon(pts, poly, margin)
        np.testing.assert_array_equal(got, _reference(pts, poly, margin))
        inside_seen += int(got.sum())
        outside_seen += int((~got).sum())
    assert inside_seen > 1000 and outside_seen > 1000


def test_a_square_with_a_margin_and_no_points() -> None:
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    pts = np.array([[1.0, 1.0], [2.4, 1.0], [3.0, 1.0]])
    np.testing.assert_array_equal(points_in_polygon(pts, square), [True, False, False])
    np.testing.assert_array_equal(points_in_polygon(pts, square, 0.5), [True, True, False])
    assert points_in_polygon(np.empty((0, 2)), square).shape == (0,)
