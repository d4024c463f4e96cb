"""Paper-style grid maps: 20 x 20 at 1 m, and seeded random maps of any size.

Sang et al. (2024) do not publish their maps. ``PAPER_MAP_R`` is a
reconstruction of the set-up their text describes: 20 x 20 cells of 1 m, start
and goal placed so that the shortest grid path (17.7 m) and the smoothed
improved A* path (16.8 m) are about as long as their traditional and improved
A* paths (17.556 m, 16.728 m); the layout of its blocks is ours, their figures
being pictures only.
``PAPER_MAP_A`` is drawn by hand
in their style (block obstacles standing for presses, cutters and pallet racks
on a 20 x 20 grid of 1 m cells, start in the lower-left corner, goal in the
upper-right) at an obstacle rate like that of the paper's figures (26.5 % of
the cells); ``paper_map_b()`` is a denser one (30 %) made by
:func:`random_map` from a fixed seed. Rows are written top line first, so the
text reads like the figures (y grows upwards).
"""

from __future__ import annotations

import numpy as np

from planner.grid import GridMap

__all__ = [
    "PAPER_GOAL_CELL",
    "PAPER_MAP_A",
    "PAPER_MAP_R",
    "PAPER_START_CELL",
    "RECON_GOAL_CELL",
    "RECON_START_CELL",
    "paper_map_a",
    "paper_map_b",
    "paper_map_r",
    "random_map",
]

PAPER_START_CELL = (0, 0)
PAPER_GOAL_CELL = (19, 19)

#: start and goal cells (x, y) of the reconstruction
RECON_START_CELL = (3, 2)
RECON_GOAL_CELL = (12, 16)

# '#' blocked, '.' free; the first line is y = 19. The reconstruction: blocks of one to
# three cells (machines, pallet stacks) at a fifth of the cells; between its start and goal
# (16.6 m apart) the shortest 8-connected path is 17.7 m, the smoothed improved A* 16.8 m.
PAPER_MAP_R = """\
....................
..##.......##.......
..##.......##...##..
.......##.......##..
.......##....#......
..##.........#..###.
..##..###...........
......###..##...##..
...........##...##..
.##...#.............
.##...#...###..##...
..........###..##...
....##..............
....##...##...###...
.........##...###...
.##..........#......
.##...##.....#..##..
......##........##..
....................
...................."""

PAPER_MAP_A = """\
....................
..##....###.....#...
..##....###.....#...
..##..........###...
........##..........
.####...##...####...
.####........####...
......###...........
..#...###....##..##.
..#..........##..##.
..#...####..........
......####...###....
.##..........###..#.
.##...##.........##.
......##..####......
..###.....####..##..
..###...........##..
.........##.........
....##...##....###..
...................."""


def _from_text(text: str, name: str) -> GridMap:
    rows = [line for line in text.splitlines() if line]
    blocked = np.array([[ch == "#" for ch in line] for line in rows], dtype=bool)[::-1]
    return GridMap.from_blocked(blocked, resolution=1.0, name=name)


def paper_map_a() -> GridMap:
    """The hand-drawn 20 x 20 workshop map (1 m cells)."""
    return _from_text(PAPER_MAP_A, "paper-map-a")


def paper_map_r() -> GridMap:
    """The reconstruction of the paper's map (1 m cells; start and goal
    :data:`RECON_START_CELL`, :data:`RECON_GOAL_CELL`)."""
    return _from_text(PAPER_MAP_R, "paper-reconstruction")


def paper_map_b() -> GridMap:
    """A denser 20 x 20 map (about 30 % blocked), from :func:`random_map` with seed 2024."""
    return random_map(np.random.default_rng(2024), 20, 0.30, PAPER_START_CELL,
                      PAPER_GOAL_CELL, name="paper-map-b")


def random_map(rng: np.random.Generator, size: int, rate: float,
               start: tuple[int, int], goal: tuple[int, int], *, name: str = "") -> GridMap:
    """A ``size`` x ``size`` map (1 m cells) of random rectangular blocks.

    Blocks of 1 to ``max(2, size // 8)`` cells a side are dropped until at least
    ``rate`` of the cells are blocked; the start and goal cells and their
    neighbours stay free. Connectivity is not guaranteed: callers plan on it and
    draw again when there is no path.
    """
    if not 0.0 <= rate < 0.6:
        raise ValueError(f"obstacle rate must be in [0, 0.6), got {rate}")
    blocked = np.zeros((size, size), bool)
    keep = np.zeros_like(blocked)
    for cx, cy in (start, goal):
        keep[max(cy - 1, 0):cy + 2, max(cx - 1, 0):cx + 2] = True
    side = max(2, size // 8)
    for _ in range(100 * size * size):  # bounded: each try adds >= 0 cells
        if blocked.mean() >= rate:
            break
        w, h = rng.integers(1, side + 1, size=2)
        x, y = rng.integers(0, size - w + 1), rng.integers(0, size - h + 1)
        blocked[y:y + h, x:x + w] = True
        blocked &= ~keep
    return GridMap.from_blocked(blocked, resolution=1.0, name=name or f"random-{size}")
