"""Small sites built in code for the world's tests."""

from __future__ import annotations

import copy
from typing import Any

import pytest
import yaml

from fleet.site import SITES_DIR, Site, load_site, site_from_data


def room_site(**overrides: Any) -> Site:
    """A 20 x 10 m room at 0.25 m with a pillar, two stations, one walkway, three AGVs."""
    data: dict[str, Any] = {
        "name": "room",
        "map": {"resolution": 0.25, "size_m": [20.0, 10.0],
                "obstacles": [[9.0, 4.0, 11.0, 6.0]]},
        "stations": [
            {"name": "A", "kind": "press_feed", "pose": [2.0, 5.0, 0.0]},
            {"name": "B", "kind": "cutter", "pose": [18.0, 5.0, 3.1416]},
        ],
        "walkways": [{"name": "w", "points": [[1.0, 9.0], [19.0, 9.0], [19.0, 1.0]]}],
        "people": {"count": 2, "pause_s": [1.0, 2.0]},
        "fleet": {"agvs": [{"id": "a1", "start": [3.0, 2.0, 0.0]},
                           {"id": "a2", "start": [6.0, 2.0, 0.0]},
                           {"id": "a3", "start": [3.0, 7.0, 0.0]}]},
        "production": [{"name": "g", "kind": "generic", "pickup": "A", "dropoff": "B",
                        "period_s": 60, "deadline_slack_s": 120, "mass_kg": 100}],
    }
    data.update(overrides)
    return site_from_data(data, source="<room>")


def bundled_data(name: str = "printing-factory") -> dict[str, Any]:
    """The raw YAML of a bundled site, to be varied by a test."""
    return copy.deepcopy(yaml.safe_load((SITES_DIR / f"{name}.yaml").read_text()))


def bundled_variant(data: dict[str, Any]) -> Site:
    """A variant of a bundled site's data, with its map found beside the bundled file."""
    return site_from_data(data, base_dir=SITES_DIR, source="<variant>")


@pytest.fixture(scope="session")
def factory() -> Site:
    """The bundled printing-factory site."""
    return load_site("printing-factory")


__all__ = ["bundled_data", "bundled_variant", "factory", "room_site"]
