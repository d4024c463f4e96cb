"""The site model: the bundled site, and each validation error naming its field path."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from fleet.kinds import StationKind
from fleet.site import SITES_DIR, SiteError, bundled_sites, load_site, site_from_data
from planner.maps import load_map
from tests.fleet.reachability import reachable_from

BASE: dict[str, Any] = {
    "name": "tiny",
    "map": {"resolution": 0.5, "size_m": [10.0, 5.0], "obstacles": [[4.0, 0.0, 5.0, 3.0]]},
    "stations": [
        {"name": "A", "kind": "press_feed", "pose": [1.0, 1.0, 0.0]},
        {"name": "B", "kind": "cutter", "pose": [8.0, 1.0, 3.14]},
    ],
    "walkways": [{"name": "w", "points": [[1.0, 4.0], [9.0, 4.0]]}],
    "fleet": {"agvs": [{"id": "a1", "start": "A"}, {"id": "a2", "start": [2.0, 2.0]}]},
    "production": [{"name": "g", "kind": "generic", "pickup": "A", "dropoff": ["B"],
                    "period_s": 60, "deadline_slack_s": 100, "mass_kg": 100}],
    "zones": [{"name": "z", "kind": "single_vehicle", "rect": [5.0, 3.0, 6.0, 5.0]}],
}


def _variant(**changes: Any) -> dict[str, Any]:
    data = copy.deepcopy(BASE)
    for dotted, value in changes.items():
        node: Any = data
        *parts, last = dotted.split("__")
        for p in parts:
            node = node[int(p)] if p.isdigit() else node[p]
        node[int(last) if last.isdigit() else last] = value
    return data


def _problems(data: dict[str, Any], base_dir: Path | str = ".") -> SiteError:
    with pytest.raises(SiteError) as info:
        site_from_data(data, base_dir=base_dir, source="tiny.yaml")
    assert str(info.value).startswith("tiny.yaml: ")
    return info.value


def test_a_valid_site_loads_with_its_parts() -> None:
    site = site_from_data(copy.deepcopy(BASE), source="tiny.yaml")
    assert site.grid.width == 20 and site.grid.height == 10
    assert site.station("B").kind is StationKind.CUTTER
    assert site.agvs[0].start == (1.0, 1.0, 0.0) and site.agvs[1].start == (2.0, 2.0, 0.0)
    assert site.agvs[0].radius_m == 0.5 and site.agvs[0].max_speed_mps == 2.0
    assert site.spec.production[0].pickup == ["A"]
    with pytest.raises(KeyError, match="no station 'Z'"):
        site.station("Z")


def test_unknown_station_kind_names_the_field() -> None:
    err = _problems(_variant(stations__0__kind="press_fed"))
    assert err.problems[0][0] == "stations[0] 'A'.kind"
    assert "press_feed" in err.problems[0][1] and "'press_fed'" in err.problems[0][1]


def test_duplicate_station_name() -> None:
    data = _variant()
    data["stations"][1]["name"] = "A"
    err = _problems(data)
    assert ("stations[1] 'A'.name", "duplicate name (also stations[0])") in err.problems


def test_station_inside_an_obstacle_names_station_and_cell() -> None:
    err = _problems(_variant(stations__1__pose=[4.5, 1.0, 0.0]))
    path, msg = err.problems[0]
    assert path == "stations[1] 'B'.pose"
    assert "station 'B'" in msg and "cell (9, 2)" in msg and "obstacle" in msg


def test_station_and_start_outside_the_map() -> None:
    data = _variant(stations__1__pose=[12.0, 1.0])
    data["fleet"]["agvs"][1]["start"] = [2.0, 7.0, 0.0]
    err = _problems(data)
    paths = [p for p, _ in err.problems]
    assert "stations[1] 'B'.pose" in paths and "fleet.agvs[1] 'a2'.start" in paths
    assert all("outside the map" in m for _, m in err.problems)


def test_start_pose_on_an_obstacle_and_start_at_unknown_station() -> None:
    data = _variant()
    data["fleet"]["agvs"][1]["start"] = [4.2, 2.0]
    data["fleet"]["agvs"][0]["start"] = "Q"
    err = _problems(data)
    assert ("fleet.agvs[0] 'a1'.start", "no station named 'Q'") in err.problems
    assert any(p == "fleet.agvs[1] 'a2'.start" and "inside an obstacle" in m
               for p, m in err.problems)


def test_two_agvs_starting_in_one_place() -> None:
    data = _variant()
    data["fleet"]["agvs"][1]["start"] = "A"
    err = _problems(data)
    assert err.problems == [("fleet.agvs[1] 'a2'.start",
                             "starts where AGV 'a1' starts, at [1.0, 1.0] m")]


def test_referenced_stations_must_exist() -> None:
    err = _problems(_variant(production__0__dropoff=["B", "C"]))
    assert err.problems == [("production[0] 'g'.dropoff[1]", "no station named 'C'")]


def test_missing_map_file_names_the_path(tmp_path: Path) -> None:
    err = _problems(_variant(map="nowhere.yaml"), base_dir=tmp_path)
    assert err.problems[0][0] == "map.path"
    assert str(tmp_path / "nowhere.yaml") in err.problems[0][1]


def test_bad_field_types_each_name_their_path() -> None:
    data = _variant(stations__0__pose=[1.0, 2.0, 3.0, 4.0])
    data["people"] = {"count": "many"}
    data["fleet"]["max_speed_mps"] = -1
    data["production"][0]["period_s"] = "often"
    data["stations"][1]["colour"] = "red"
    err = _problems(data)
    paths = {p for p, _ in err.problems}
    assert {"stations[0] 'A'.pose", "people.count", "fleet.max_speed_mps",
            "production[0] 'g'.period_s", "stations[1] 'B'.colour"} <= paths
    msgs = dict(err.problems)
    assert "[x, y] or [x, y, theta]" in msgs["stations[0] 'A'.pose"]
    assert "'many'" in msgs["people.count"]
    assert "Extra inputs are not permitted" in msgs["stations[1] 'B'.colour"]
    # a union (a pose or a station name) fails at one path, not at its members' names
    data = _variant()
    data["fleet"]["agvs"][0]["start"] = 5
    err = _problems(data)
    assert [p for p, _ in err.problems] == ["fleet.agvs[0] 'a1'.start"]
    assert "Pose" in err.problems[0][1] and "string" in err.problems[0][1]


def test_generator_timing_and_zone_shape_rules() -> None:
    data = _variant(production__0__rate_per_h=10.0)
    data["zones"][0]["polygon"] = [[5.0, 3.0], [6.0, 3.0], [6.0, 5.0]]
    err = _problems(data)
    msgs = dict(err.problems)
    assert "exactly one of period_s" in msgs["production[0] 'g'"]
    assert "exactly one of polygon or rect" in msgs["zones[0] 'z'"]
    err = _problems(_variant(production__0__jitter_s=30.0))
    assert "below half of period_s" in dict(err.problems)["production[0] 'g'"]


def test_walkways_and_zones_inside_the_map_and_off_obstacles() -> None:
    data = _variant(walkways__0__points=[[1.0, 4.0], [11.0, 4.0]])
    data["zones"][0]["rect"] = [9.0, 3.0, 11.0, 5.0]
    data["walkways"].append({"name": "v", "points": [[3.0, 1.0], [6.0, 1.0]]})
    err = _problems(data)
    msgs = dict(err.problems)
    assert "outside the map" in msgs["walkways[0] 'w'.points[1]"]
    assert "crosses an obstacle at cell (8, 2)" in msgs["walkways[1] 'v'.points[0]"]
    assert "outside the map" in msgs["zones[0] 'z'.rect"]
    err = _problems(_variant(walkways=[], people={"count": 2}))
    assert err.problems == [("people.count", "2 people need at least one walkway")]


def test_inline_ascii_map_and_inline_errors() -> None:
    data = _variant(map={"resolution": 1.0, "rows": ["..........", ".........."]})
    data["stations"][1]["pose"] = [8.0, 1.0]
    data["walkways"] = []
    data["zones"] = []
    data["fleet"]["agvs"][1]["start"] = [2.0, 1.5]
    data["fleet"]["radius_m"] = 0.4     # a corridor two cells (2 m) wide
    site = site_from_data(data)
    assert site.grid.width == 10 and site.grid.height == 2
    err = _problems(_variant(map={"resolution": 1.0, "rows": ["..x"]}))
    assert err.problems[0][0] == "map" and "unknown character 'x'" in err.problems[0][1]
    err = _problems(_variant(map={"size_m": [4.0, 4.0], "obstacles": []}))
    assert "needs resolution" in dict(err.problems)["map"]


def test_a_movingai_map_with_a_resolution_override(tmp_path: Path, data_dir: Path) -> None:
    warehouse = data_dir / "movingai" / "warehouse-10-20-10-2-1.map"
    fy, fx = (int(v[0]) for v in np.nonzero(~load_map(warehouse).blocked))
    pose = [(fx + 0.5) * 2.0, (fy + 0.5) * 2.0]
    data = {"name": "wh", "map": {"path": str(warehouse), "resolution": 2.0},
            "stations": [{"name": "S", "kind": "parking", "pose": pose}],
            "fleet": {"agvs": [{"id": "a", "start": "S"}]}}
    site = site_from_data(data, source="wh.yaml")
    assert site.grid.resolution == 2.0 and site.grid.size_m == (2.0 * site.grid.width,
                                                                2.0 * site.grid.height)


def test_a_ros_map_server_map(data_dir: Path) -> None:
    ros = data_dir / "ros-maps" / "aws-small-warehouse" / "map_rotated.yaml"
    data = {"name": "ros", "map": str(ros),
            "stations": [{"name": "S", "kind": "parking", "pose": [0.0, 0.0]}],
            "fleet": {"agvs": [{"id": "a", "start": "S"}]}}
    try:
        site = site_from_data(data, source="ros.yaml")
    except SiteError as exc:     # the origin may not be free on this map: the error says so
        assert exc.problems[0][0] == "stations[0] 'S'.pose"
    else:
        assert site.grid.resolution == pytest.approx(0.05)


def test_load_site_by_file_and_errors_for_unknown_names_and_bad_yaml(tmp_path: Path) -> None:
    with pytest.raises(SiteError, match=r"bundled: .*printing-factory"):
        load_site("no-such-site")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(SiteError, match="not valid YAML"):
        load_site(bad)
    bad.write_text("- a list\n")
    with pytest.raises(SiteError, match="mapping"):
        load_site(bad)
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(BASE))
    assert load_site(good).name == "tiny"


# ----------------------------------------------------------- the bundled site
def test_the_printing_factory_has_every_station_kind_walkways_pallets_and_zones() -> None:
    site = load_site("printing-factory")
    assert "printing-factory" in bundled_sites()
    assert site.grid.size_m == (80.0, 50.0) and site.grid.resolution == 0.25
    count = {k: len(site.stations_of(k)) for k in StationKind}
    assert count[StationKind.PRESS_FEED] == 4 and count[StationKind.PRESS_DELIVERY] == 4
    assert count[StationKind.CHARGER] == 4 and count[StationKind.PARKING] >= 40
    assert all(count[k] >= 1 for k in StationKind)
    assert len(site.agvs) >= 50      # the benchmarks run up to 50
    kinds = {z.kind for z in site.spec.zones}
    assert {"single_vehicle", "same_direction"} <= {str(k) for k in kinds}
    assert site.spec.people.count > 0 and site.spec.pallets.rate_per_h > 0
    # every job kind but GENERIC has a generator
    assert {g.kind.value for g in site.spec.production} >= {
        "paper_roll", "plates", "ink", "printed_sheets", "finished_goods", "shipping", "waste"}


def test_every_station_is_reachable_from_every_other_on_the_inflated_map() -> None:
    site = load_site("printing-factory")
    radius = max(a.radius_m for a in site.agvs)
    inflated = site.grid.inflate(radius).blocked
    cells = [site.grid.world_to_cell(*s.pose.xy()) for s in site.stations]
    assert all(not inflated[cy, cx] for cx, cy in cells), "a station where no AGV fits"
    reach = reachable_from(inflated, cells[0])
    # one component holds every station, so each reaches each
    unreachable = [s.name for s, (cx, cy) in zip(site.stations, cells, strict=True)
                   if not reach[cy, cx]]
    assert unreachable == []


def test_one_lane_zones_fit_one_agv_but_not_two() -> None:
    site = load_site("printing-factory")
    radius = site.agvs[0].radius_m
    for zone in site.spec.zones:
        if zone.rect is None or not zone.name.startswith(("lane", "ink")):
            continue
        x0, y0, x1, y1 = zone.rect
        width = min(x1 - x0, y1 - y0)
        assert 2 * radius < width < 4 * radius, zone.name
        cx, cy = site.grid.world_to_cell((x0 + x1) / 2, (y0 + y1) / 2)
        assert site.grid.clearance[cy, cx] >= radius, zone.name


def test_bundled_map_file_is_the_rectangle_form() -> None:
    doc = yaml.safe_load((SITES_DIR / "printing-factory-map.yaml").read_text())
    assert doc["size_m"] == [80.0, 50.0] and len(doc["obstacles"]) > 10
    assert np.isclose(doc["resolution"], 0.25)


def test_the_site_format_document_names_every_field() -> None:
    from pydantic import BaseModel

    from fleet.site import SiteSpec

    doc = (Path(__file__).resolve().parents[2] / "docs" / "site-format.md").read_text()
    missing: list[str] = []
    todo: list[type[BaseModel]] = [SiteSpec]
    seen: set[type[BaseModel]] = set()
    while todo:
        model = todo.pop()
        if model in seen:
            continue
        seen.add(model)
        for name, field in model.model_fields.items():
            if f"`{name}`" not in doc and f"`{name}`," not in doc:
                missing.append(f"{model.__name__}.{name}")
            for arg in _model_types(field.annotation):
                todo.append(arg)
    assert missing == []


def _model_types(annotation: Any) -> list[Any]:
    """The pydantic models inside a field's type (lists, unions and Annotated unwrapped)."""
    import typing

    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _model_types(arg)]
