"""Small sites for traffic scenarios: one-lane aisles, a crossing, a ring, a dead end.

Each builder returns a validated :class:`fleet.site.Site` at 0.25 m per cell,
with AGVs of the bundled fleet's size (radius 0.5 m) and a one-lane width of
1.75 m (two AGVs cannot pass). Coordinates in metres.
"""

from __future__ import annotations

import math
from typing import Any

from fleet.site import Site, site_from_data

LANE = 1.75                 # one-lane aisle: 1.75 m of free floor
HALF = LANE / 2


def _site(name: str, size: tuple[float, float], obstacles: list[list[float]],
          agvs: list[dict[str, Any]], *, zones: list[dict[str, Any]] | None = None,
          station: tuple[float, float] = (1.0, 1.0), walkways: list[dict[str, Any]] | None = None,
          people: dict[str, Any] | None = None) -> Site:
    data: dict[str, Any] = {
        "name": name,
        "map": {"resolution": 0.25, "size_m": list(size), "obstacles": obstacles},
        # a station is required; a cutter draws no parking or charging orders
        "stations": [{"name": "S", "kind": "cutter", "pose": [station[0], station[1], 0.0]}],
        "fleet": {"max_speed_mps": 1.5, "agvs": agvs},
        "zones": zones or [],
    }
    if walkways:
        data["walkways"] = walkways
    if people:
        data["people"] = people
    return site_from_data(data, source=f"<{name}>")


def face_to_face(*, zones: bool = True) -> Site:
    """Two rooms joined by a 10 m one-lane aisle; ``a`` starts west, ``b`` east."""
    c = 4.0
    return _site(
        "face-to-face", (24.0, 8.0),
        [[7.0, 0.0, 17.0, c - HALF], [7.0, c + HALF, 17.0, 8.0]],
        [{"id": "a", "start": [2.0, c, 0.0]}, {"id": "b", "start": [22.0, c, math.pi]}],
        zones=[{"name": "lane", "kind": "same_direction",
                "rect": [7.0, c - HALF, 17.0, c + HALF]}] if zones else [])


def crossing(*, zones: bool = True) -> Site:
    """Two one-lane aisles crossing in the middle of a 24 x 24 m floor, a room at each end;
    AGVs ``w``, ``e``, ``s``, ``n`` start in the west, east, south and north rooms."""
    lo, hi = 12.0 - HALF, 12.0 + HALF
    obstacles = [
        [0.0, 0.0, 7.0, 7.0], [17.0, 0.0, 24.0, 7.0], [0.0, 17.0, 7.0, 24.0],
        [17.0, 17.0, 24.0, 24.0],
        [7.0, 7.0, lo, lo], [hi, 7.0, 17.0, lo], [7.0, hi, lo, 17.0], [hi, hi, 17.0, 17.0],
    ]
    arms = [("arm-w", [7.0, lo, lo, hi]), ("arm-e", [hi, lo, 17.0, hi]),
            ("arm-s", [lo, 7.0, hi, lo]), ("arm-n", [lo, hi, hi, 17.0])]
    zone_list = [{"name": "crossing", "kind": "single_vehicle", "rect": [lo, lo, hi, hi]}]
    zone_list += [{"name": n, "kind": "same_direction", "rect": r} for n, r in arms]
    return _site(
        "crossing", (24.0, 24.0), obstacles,
        [{"id": "w", "start": [3.0, 12.0, 0.0]}, {"id": "e", "start": [21.0, 12.0, math.pi]},
         {"id": "s", "start": [12.0, 3.0, math.pi / 2]},
         {"id": "n", "start": [12.0, 21.0, -math.pi / 2]}],
        zones=zone_list if zones else [], station=(1.0, 12.0))


def ring() -> Site:
    """A square ring of one-lane aisle (its centre line a 12 m square) around a block, four
    AGVs ``r1``..``r4`` at its corners, each heading for the next corner anticlockwise."""
    lo, hi = 2.0, 14.0
    return _site(
        "ring", (16.0, 16.0),
        [[0.0, 0.0, 16.0, lo - HALF], [0.0, hi + HALF, 16.0, 16.0],
         [0.0, lo - HALF, lo - HALF, hi + HALF], [hi + HALF, lo - HALF, 16.0, hi + HALF],
         [lo + HALF, lo + HALF, hi - HALF, hi - HALF]],
        [{"id": "r1", "start": [lo, lo, 0.0]}, {"id": "r2", "start": [hi, lo, math.pi / 2]},
         {"id": "r3", "start": [hi, hi, math.pi]}, {"id": "r4", "start": [lo, hi, -math.pi / 2]}],
        station=(8.0, lo))


def dead_end(*, zones: bool = True) -> Site:
    """A 12 x 8 m room with a 10 m one-lane dead-end corridor off its east wall."""
    c = 4.0
    return _site(
        "dead-end", (22.0, 8.0),
        [[12.0, 0.0, 22.0, c - HALF], [12.0, c + HALF, 22.0, 8.0]],
        [{"id": "a", "start": [3.0, c, 0.0]}, {"id": "b", "start": [3.0, 1.5, 0.0]}],
        zones=[{"name": "dead-end", "kind": "single_vehicle",
                "rect": [12.0, c - HALF, 22.0, c + HALF]}] if zones else [])


def person_in_aisle() -> Site:
    """The face-to-face site with one person who stops in the middle of the aisle for
    20 to 30 s before walking out east; AGV ``a`` must wait and then pass."""
    c = 4.0
    return _site(
        "person-in-aisle", (24.0, 8.0),
        [[7.0, 0.0, 17.0, c - HALF], [7.0, c + HALF, 17.0, 8.0]],
        [{"id": "a", "start": [2.0, c, 0.0]}],
        zones=[{"name": "lane", "kind": "same_direction",
                "rect": [7.0, c - HALF, 17.0, c + HALF]}],
        walkways=[{"name": "through", "points": [[12.0, c], [20.0, c], [20.0, 7.0]]}],
        people={"count": 1, "pause_s": [20.0, 30.0], "speed_sd_mps": 0.0})


def station_bay() -> Site:
    """A 20 x 7 m aisle with a station's bay off its south side (2.5 m wide, 2 m deep, as
    the printing factory's waste baler): ``a`` stands at the bay's end, where its last
    order ended; ``b`` starts in the aisle's west end."""
    return _site(
        "station-bay", (20.0, 10.0),
        [[0.0, 0.0, 8.75, 3.0], [11.25, 0.0, 20.0, 3.0], [8.75, 0.0, 11.25, 1.0]],
        [{"id": "a", "start": [10.0, 1.75, -math.pi / 2]}, {"id": "b", "start": [3.0, 6.5, 0.0]}],
        station=(10.0, 1.75))


def parking_strip() -> Site:
    """A 20 x 10 m room; ``a`` is parked 1.29 m from the spot ``b`` is sent to (the
    printing factory's overflow strip has its spots 1.5 m apart, and an AGV parks up to
    0.25 m off its spot)."""
    return _site(
        "parking-strip", (20.0, 10.0), [],
        [{"id": "a", "start": [18.0, 5.29, math.pi]}, {"id": "b", "start": [3.0, 4.0, 0.0]}],
        station=(1.0, 9.0))
