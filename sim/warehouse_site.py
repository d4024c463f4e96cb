"""The bundled stress site ``warehouse``: a MovingAI MAPF warehouse map at 1 m per cell.

``python -m sim.warehouse_site > fleet/sites/warehouse.yaml`` writes the site
file; tests check that the file in the tree is what this writes. The map is
``warehouse-10-20-10-2-1.map`` of the MAPF benchmark set (R. Stern et al.,
SoCS 2019; movingai.com/benchmarks): 161 x 63 cells of 10 x 2 shelf blocks in
a 10 x 20 grid, every aisle one cell (1 m) wide, open floors at the west and
east ends.

What is placed on it, with a fixed seed so that the file never changes:
- 48 pick stations on aisle cells beside a shelf (random among all such cells,
  at most one per shelf block side, none in the open floors);
- 8 pack stations on each open floor (the goods go to and come from there);
- 4 chargers and 40 parking spots on the open floors;
- a fleet of 40 small shelf AGVs (0.25 m radius: a 0.5 m robot in a 1 m
  aisle), 1.0 m/s, the paper's accelerations;
- picks (shelf -> pack) and restocks (pack -> shelf) as Poisson streams.
No people, no pallets, no zones: every aisle is one lane, which is the stress.
Cells are MovingAI's: x is the column, y the row counted from the top line,
so the site's y axis runs down the picture.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import yaml

from planner.maps import load_map

__all__ = ["MAP_NAME", "build_site_data", "main"]

MAP_NAME = "warehouse-10-20-10-2-1.map"
SEED = 2024
_SITES = Path(__file__).resolve().parents[1] / "fleet" / "sites"


def _free(blocked: np.ndarray, x: int, y: int) -> bool:
    h, w = blocked.shape
    return 0 <= x < w and 0 <= y < h and not blocked[y, x]


def build_site_data(map_path: Path | None = None) -> dict[str, object]:
    """The site as plain data (what the YAML file holds)."""
    grid = load_map(map_path or _SITES / MAP_NAME)
    blocked = np.asarray(grid.blocked)
    h, w = blocked.shape
    rng = np.random.default_rng(SEED)
    cols = np.flatnonzero(blocked[1:-1, 1:-1].any(axis=0)) + 1
    shelf_x0, shelf_x1 = int(cols.min()), int(cols.max())     # the shelved middle

    # aisle cells beside a shelf, grouped by (shelf block, side) so picks spread out
    sides: dict[tuple[int, int, str], list[tuple[int, int]]] = {}
    for y in range(1, h - 1):
        for x in range(shelf_x0, shelf_x1 + 1):
            if blocked[y, x]:
                continue
            for dy, side in ((-1, "n"), (1, "s")):
                if blocked[y + dy, x]:
                    block = (x - shelf_x0) // 11
                    sides.setdefault((block, y + dy, side), []).append((x, y))
    keys = sorted(sides)
    chosen = rng.choice(len(keys), size=48, replace=False)
    picks = []
    for k in sorted(chosen):
        cells = sides[keys[k]]
        x, y = cells[int(rng.integers(len(cells)))]
        picks.append((x, y))

    def station(name: str, kind: str, x: float, y: float, theta: float = 0.0,
                service: float | None = None) -> dict[str, object]:
        out: dict[str, object] = {"name": name, "kind": kind,
                                  "pose": [x + 0.5, y + 0.5, round(theta, 4)]}
        if service is not None:
            out["service_s"] = service
        return out

    stations = [station(f"S{i:02d}", "finished_goods_store", x, y, service=10.0)
                for i, (x, y) in enumerate(picks, start=1)]
    west, east = 4, w - 5
    packs = []
    for i, y in enumerate(range(6, h - 6, 7)):
        if i >= 8:
            break
        packs += [station(f"PW{i + 1}", "shipping_dock", west, y, service=15.0),
                  station(f"PE{i + 1}", "shipping_dock", east, y, service=15.0)]
    stations += packs
    chargers = [station(f"C{i + 1}", "charger", x, y) for i, (x, y) in
                enumerate(((1, 2), (1, 4), (w - 2, 2), (w - 2, 4)))]
    stations += chargers
    parking: list[dict[str, object]] = []
    for x in (10, 14, 18, w - 19, w - 15, w - 11):
        for y in range(4, h - 4, 6):
            if _free(blocked, x, y) and len(parking) < 60:
                parking.append(station(f"PK{len(parking) + 1:02d}", "parking", x, y))
    stations += parking
    fleet = {
        "radius_m": 0.25, "max_speed_mps": 1.0, "max_reverse_mps": 0.3,
        "max_yaw_rate_radps": 0.7, "max_accel_mps2": 0.4, "max_yaw_accel_radps2": 1.7,
        "payload_kg": 500, "sensor_range_m": 5.0,
        "battery": {"capacity_wh": 2400, "tare_mass_kg": 300, "base_power_w": 80,
                    "action_wh": 1.0, "charge_power_w": 1500, "initial_soc": 0.8},
        "agvs": [{"id": f"w{i + 1:02d}", "start": parking[i]["name"]} for i in range(40)],
    }
    shelves = [s["name"] for s in stations[:48]]
    pack_names = [s["name"] for s in packs]
    production = [
        {"name": "pick", "kind": "generic", "pickup": shelves, "dropoff": pack_names,
         "rate_per_h": 90.0, "priority": 6, "deadline_slack_s": 900, "mass_kg": 200},
        {"name": "restock", "kind": "generic", "pickup": pack_names, "dropoff": shelves,
         "rate_per_h": 30.0, "priority": 3, "deadline_slack_s": 1800, "mass_kg": 300},
    ]
    return {
        "name": "warehouse",
        "description": ("Stress site: the MovingAI MAPF map warehouse-10-20-10-2-1 at 1 m "
                        "per cell, every aisle one lane; picks and restocks at random "
                        "shelf stations (seeded). Generated by sim/warehouse_site.py."),
        "map": {"path": MAP_NAME, "resolution": 1.0},
        "stations": stations,
        "fleet": fleet,
        "production": production,
    }


def main() -> int:
    """Print the site file."""
    data = build_site_data()
    sys.stdout.write(
        "# yaml-language-server: $schema=site.schema.json\n"
        "# Generated by `python -m sim.warehouse_site` (see its docstring); do not edit.\n"
        "# Map: warehouse-10-20-10-2-1.map of the MAPF benchmark set, R. Stern et al.,\n"
        "# \"Multi-Agent Pathfinding: Definitions, Variants, and Benchmarks\", SoCS 2019.\n")
    sys.stdout.write(yaml.safe_dump(data, sort_keys=False, width=100,
                                    default_flow_style=None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
