"""``agvfleet site check|schema|render`` through the real entry point, on site files the
tests write: one test per kind of problem a run would meet, and the bundled sites pass."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
import yaml
from PIL import Image

from agvfleet.cli import main
from agvfleet.reports.site_map import render_site
from fleet.site import SCHEMA_PATH, SITES_DIR, bundled_sites, load_site, site_json_schema

# A 20 x 10 m hall at 0.25 m: a press feed in the west, a cutter in the east, a charger, two
# parking spots, a pillar in the middle, two AGVs.
HALL: dict[str, Any] = {
    "name": "hall",
    "map": {"resolution": 0.25, "size_m": [20.0, 10.0], "obstacles": [[9.0, 4.0, 11.0, 6.0]]},
    "stations": [
        {"name": "A", "kind": "press_feed", "pose": [3.0, 5.0, 0.0]},
        {"name": "B", "kind": "cutter", "pose": [17.0, 5.0, 3.1416]},
        {"name": "C", "kind": "charger", "pose": [10.0, 8.5, 1.5708]},
        {"name": "P", "kind": "parking", "pose": [10.0, 1.5, -1.5708]},
        {"name": "Q", "kind": "parking", "pose": [16.0, 1.5, -1.5708]},
    ],
    "walkways": [{"name": "w", "points": [[1.0, 9.5], [19.0, 9.5]]}],
    "fleet": {"agvs": [{"id": "a1", "start": "P"}, {"id": "a2", "start": [6.0, 2.0]}]},
    "production": [{"name": "g", "kind": "generic", "pickup": "A", "dropoff": "B",
                    "period_s": 60, "deadline_slack_s": 600, "mass_kg": 200}],
    "zones": [{"name": "z", "kind": "single_vehicle", "rect": [12.0, 3.0, 14.0, 7.0]}],
}


def _hall(tmp_path: Path, change: Any = None) -> Path:
    """The hall, changed by ``change(data)``, written to a file."""
    data = copy.deepcopy(HALL)
    if change is not None:
        change(data)
    path = tmp_path / "hall.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _check(capsys: pytest.CaptureFixture[str], path: Path | str) -> tuple[int, list[str], str]:
    status = main(["site", "check", str(path)])
    out, err = capsys.readouterr()
    return status, out.splitlines(), err


def _one_problem(capsys: pytest.CaptureFixture[str], path: Path) -> str:
    """The one problem line of a check that must fail, without the file name."""
    before = path.read_bytes()
    status, lines, err = _check(capsys, path)
    assert status == 1, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"{path}: ")
    assert "1 problem in" in err and "Traceback" not in err
    assert path.read_bytes() == before        # a check changes nothing
    return lines[0].removeprefix(f"{path}: ")


# --------------------------------------------------------------------- a good site
def test_the_hall_passes_with_a_one_line_summary(capsys: pytest.CaptureFixture[str],
                                                 tmp_path: Path) -> None:
    path = _hall(tmp_path)
    status, lines, err = _check(capsys, path)
    assert status == 0 and err == ""
    assert len(lines) == 1 and lines[0].startswith(f"{path}: ok: site 'hall'")
    assert "5 stations, 2 AGVs, 1 job generators (1 pickup/drop-off pairs" in lines[0]


@pytest.mark.parametrize("name", bundled_sites())
def test_the_bundled_sites_pass(capsys: pytest.CaptureFixture[str], name: str) -> None:
    status, lines, _ = _check(capsys, name)
    assert status == 0 and len(lines) == 1 and ": ok: " in lines[0]


# ----------------------------------------------------- problems found at load time
def test_a_generator_without_mass_kg(capsys: pytest.CaptureFixture[str],
                                     tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["production"][0].pop("mass_kg"))
    assert _one_problem(capsys, path) == ("production[0] 'g'.mass_kg: missing: the field is "
                                          "required")
    # every command gets it at load time, as one error naming the field
    with pytest.raises(ValueError, match=r"production\[0\] 'g'.mass_kg: missing"):
        load_site(path)


def test_a_load_heavier_than_every_agv_carries(capsys: pytest.CaptureFixture[str],
                                               tmp_path: Path) -> None:
    def heavy(d: dict[str, Any]) -> None:
        d["production"][0]["mass_kg"] = 1500
        d["fleet"]["agvs"][1]["payload_kg"] = 1200
    assert _one_problem(capsys, _hall(tmp_path, heavy)) == (
        "production[0] 'g'.mass_kg: a load of 1500 kg is heavier than any AGV can carry "
        "(largest payload 1200 kg)")


def test_a_station_inside_a_wall(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["stations"][1].update(pose=[10.0, 5.0, 0.0]))
    line = _one_problem(capsys, path)
    assert line.startswith("stations[1] 'B'.pose: station 'B' at (10.0, 5.0) m is inside an "
                           "obstacle")


def test_a_station_where_the_largest_agv_does_not_fit(capsys: pytest.CaptureFixture[str],
                                                      tmp_path: Path) -> None:
    def tight(d: dict[str, Any]) -> None:
        d["stations"][1]["pose"] = [19.6, 5.0, 0.0]        # 0.4 m from the east wall
        d["fleet"]["agvs"][1]["radius_m"] = 0.45
    line = _one_problem(capsys, _hall(tmp_path, tight))
    assert line.startswith("stations[1] 'B'.pose: station 'B' at (19.6, 5.0) m is 0.")
    assert "the largest AGV (radius 0.5 m) does not fit there" in line


def test_an_agv_starting_in_a_wall_or_against_one(capsys: pytest.CaptureFixture[str],
                                                  tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["fleet"]["agvs"][1].update(start=[9.5, 4.5]))
    assert "'a2' start at (9.5, 4.5) m is inside an obstacle" in _one_problem(capsys, path)
    path = _hall(tmp_path, lambda d: d["fleet"]["agvs"][1].update(start=[8.7, 5.0]))
    line = _one_problem(capsys, path)
    assert line.startswith("fleet.agvs[1] 'a2'.start: AGV 'a2' start at (8.7, 5.0) m is 0.")
    assert "its footprint (radius 0.5 m) does not fit there" in line


def test_agvs_starting_on_each_other(capsys: pytest.CaptureFixture[str],
                                     tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["fleet"]["agvs"][1].update(start=[10.6, 1.5]))
    assert _one_problem(capsys, path) == (
        "fleet.agvs[1] 'a2'.start: starts 0.60 m from AGV 'a1', closer than their radii "
        "(0.5 + 0.5 m): they would touch")


def test_a_walkway_through_a_wall(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["walkways"][0].update(points=[[8.0, 5.0], [12.0, 5.0]]))
    assert _one_problem(capsys, path).startswith(
        "walkways[0] 'w'.points[0]: the segment to point 1 crosses an obstacle")


def test_a_zone_outside_the_map(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["zones"][0].update(rect=[18.0, 3.0, 21.0, 7.0]))
    assert _one_problem(capsys, path) == "zones[0] 'z'.rect: zone reaches outside the map"


def test_an_unknown_station_in_the_plan(capsys: pytest.CaptureFixture[str],
                                        tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["production"][0].update(dropoff=["B", "X"]))
    assert _one_problem(capsys, path) == "production[0] 'g'.dropoff[1]: no station named 'X'"


def test_a_file_that_does_not_load_names_the_grid_checks_left(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    status, lines, err = _check(capsys, bad)
    assert status == 1 and len(lines) == 1 and "not valid YAML" in lines[0]
    assert "the grid checks run once these are fixed" in err
    status, lines, _ = _check(capsys, tmp_path / "nowhere.yaml")
    assert status == 1 and "no such site file" in lines[0]


# ------------------------------------------------ problems found on the driving grid
def test_a_station_walled_off_from_the_others(capsys: pytest.CaptureFixture[str],
                                              tmp_path: Path) -> None:
    # a box round the charger: it loads (the charger has room inside), no AGV gets in
    def boxed(d: dict[str, Any]) -> None:
        d["map"]["obstacles"] += [[8.0, 7.0, 12.0, 7.25], [8.0, 7.0, 8.25, 10.0],
                                  [11.75, 7.0, 12.0, 10.0]]
        d["walkways"] = []
    line = _one_problem(capsys, _hall(tmp_path, boxed))
    assert line == ("stations[2] 'C'.pose: an AGV (radius 0.5 m) cannot drive between station "
                    "'C' and 'A': walled off from 4 of the 5 stations")


def test_an_agv_that_cannot_leave_its_start(capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path) -> None:
    def penned(d: dict[str, Any]) -> None:
        d["map"]["obstacles"] += [[4.5, 0.0, 4.75, 4.0], [4.5, 3.75, 7.5, 4.0],
                                  [7.25, 0.0, 7.5, 4.0]]
    assert _one_problem(capsys, _hall(tmp_path, penned)) == (
        "fleet.agvs[1] 'a2'.start: AGV 'a2' cannot drive from its start (6, 2) m to the "
        "stations ('A' and the 4 it reaches)")


def test_a_transport_between_stations_no_path_joins(capsys: pytest.CaptureFixture[str],
                                                    tmp_path: Path) -> None:
    # a wall across the hall: the cutter and the charger's side are one part, A another
    def split(d: dict[str, Any]) -> None:
        d["map"]["obstacles"].append([7.0, 0.0, 7.5, 10.0])
        d["walkways"] = []
        d["fleet"]["agvs"][1]["start"] = [15.0, 2.0]
    line = _one_problem(capsys, _hall(tmp_path, split))
    assert line.startswith("stations[0] 'A'.pose: an AGV (radius 0.5 m) cannot drive between "
                           "station 'A' and 'B'")


def test_no_charger(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["stations"][2].update(kind="parking"))
    assert _one_problem(capsys, path) == ("stations: no station of kind charger: an AGV that "
                                          "runs low has nowhere to charge")


def test_fewer_parking_spots_than_agvs(capsys: pytest.CaptureFixture[str],
                                      tmp_path: Path) -> None:
    path = _hall(tmp_path, lambda d: d["fleet"]["agvs"].append({"id": "a3",
                                                                "start": [14.0, 8.0]}))
    assert _one_problem(capsys, path) == (
        "fleet.agvs: 3 AGVs but 2 parking stations: an idle AGV without a free spot waits "
        "where its last drop-off left it")


def test_a_transport_beyond_a_full_battery(capsys: pytest.CaptureFixture[str],
                                           tmp_path: Path) -> None:
    def small(d: dict[str, Any]) -> None:
        d["fleet"]["battery"] = {"capacity_wh": 5.0}
    line = _one_problem(capsys, _hall(tmp_path, small))
    assert line.startswith("production[0] 'g': A -> B: ")
    assert line.endswith("beyond a full battery with its reserve (no_capable_agv)")


# ------------------------------------------------------------------------ schema
def test_the_shipped_schema_is_the_generated_one() -> None:
    assert SCHEMA_PATH.read_text(encoding="utf-8") == site_json_schema(), (
        "regenerate it: agvfleet site schema --out fleet/sites/site.schema.json")


@pytest.mark.parametrize("name", bundled_sites())
def test_the_bundled_sites_name_the_schema_and_follow_it(name: str) -> None:
    text = (SITES_DIR / f"{name}.yaml").read_text(encoding="utf-8")
    assert text.splitlines()[0] == "# yaml-language-server: $schema=site.schema.json"
    schema = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(schema)
    errors = list(jsonschema.Draft202012Validator(schema).iter_errors(yaml.safe_load(text)))
    assert [e.message for e in errors] == []


def test_the_schema_refuses_what_loading_refuses(tmp_path: Path) -> None:
    schema = json.loads(site_json_schema())
    validator = jsonschema.Draft202012Validator(schema)
    data = copy.deepcopy(HALL)
    assert list(validator.iter_errors(data)) == []
    data["stations"][0]["colour"] = "red"
    data["production"][0].pop("mass_kg")
    data["fleet"]["agvs"][0]["start"] = 5
    messages = sorted(e.json_path for e in validator.iter_errors(data))
    assert messages == ["$.fleet.agvs[0].start", "$.production[0]", "$.stations[0]"]


def test_schema_printed_and_written(capsys: pytest.CaptureFixture[str],
                                    tmp_path: Path) -> None:
    assert main(["site", "schema"]) == 0
    assert capsys.readouterr().out == site_json_schema()
    out = tmp_path / "site.schema.json"
    assert main(["site", "schema", "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == site_json_schema()
    capsys.readouterr()
    assert main(["site", "schema", "--out", str(tmp_path / "no" / "s.json")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "does not exist" in err
    assert not (tmp_path / "no").exists()


# ------------------------------------------------------------------------ render
def test_render_writes_a_png_with_labels_off_the_walls(capsys: pytest.CaptureFixture[str],
                                                       tmp_path: Path) -> None:
    out = tmp_path / "hall.png"
    assert main(["site", "render", str(_hall(tmp_path)), str(out), "--dpi", "60"]) == 0
    assert capsys.readouterr().out == f"wrote {out}\n"
    with Image.open(out) as img:
        assert img.format == "PNG" and img.width > img.height > 100
    # the cutter stands 3 m from the east wall, facing west: its label fits beside it on
    # the floor, and no label lies on another
    site = load_site(_hall(tmp_path))
    drawn = render_site(site, tmp_path / "again.png", dpi=60)
    boxes = {lab.text: lab.box_m for lab in drawn.labels}
    assert set(boxes) == {"A", "B", "C", "P", "Q", "z"}
    for text, (x0, y0, x1, y1) in boxes.items():
        xs, ys = np.meshgrid(np.linspace(x0, x1, 5), np.linspace(y0, y1, 5))
        cells = [site.grid.world_to_cell(float(x), float(y)) for x, y in zip(xs.ravel(),
                                                                            ys.ravel(),
                                                                            strict=True)]
        assert not any(site.grid.blocked[cy, cx] for cx, cy in cells), text
    items = list(boxes.values())
    for i, a in enumerate(items):
        for b in items[i + 1:]:
            assert min(a[2], b[2]) <= max(a[0], b[0]) or min(a[3], b[3]) <= max(a[1], b[1])


def test_render_of_the_bundled_factory_groups_parking_and_keeps_labels_apart(
        tmp_path: Path) -> None:
    drawn = render_site(load_site("printing-factory"), tmp_path / "f.png", dpi=60)
    texts = [lab.text for lab in drawn.labels]
    assert "PK01-PK20" in texts and "PK21-PK40" in texts and "PK05" not in texts
    assert {"P1-feed", "INK", "lane-P1-P2", "crossing-west"} <= set(texts)
    items = [lab.box_m for lab in drawn.labels]
    overlaps = [(drawn.labels[i].text, drawn.labels[j].text)
                for i, a in enumerate(items) for j, b in enumerate(items) if i < j
                and min(a[2], b[2]) > max(a[0], b[0]) and min(a[3], b[3]) > max(a[1], b[1])]
    assert overlaps == []


def test_render_bad_input_is_one_line_and_writes_nothing(capsys: pytest.CaptureFixture[str],
                                                         tmp_path: Path) -> None:
    site = str(_hall(tmp_path))
    for argv, words in ((["site", "render", site, str(tmp_path / "x.jpg")], "PNG"),
                        (["site", "render", site, str(tmp_path / "no" / "x.png")],
                         "does not exist"),
                        (["site", "render", site, str(tmp_path / "x.png"), "--dpi", "5"],
                         "--dpi")):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hall.yaml"]
