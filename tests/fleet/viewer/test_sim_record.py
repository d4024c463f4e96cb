"""Record a real simulator run (``FleetRunner`` + ``FleetRecorder``, as ``agvfleet sim
--record`` does), read the .rrd back and check it against the simulator's own state."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from agvfleet.cli import main
from fleet.site import Site, load_site
from fleet.telemetry.frames import TelemetryFrame
from fleet.viewer.entities import (
    AGV_FOOTPRINT,
    AGV_HEADING,
    AGV_TRAJECTORY,
    JOBS,
    PEOPLE,
    recording_id_for,
)
from fleet.viewer.rerun_log import FleetRecorder
from fleet.viewer.rrd_read import Recording, read_rrd
from planner.grid import OCCUPIED, UNKNOWN
from sim.runner import FleetRunner, RunConfig

SITE = "printing-factory"
AGVS, SECONDS = 3, 240.0
# Twice the site's own plan: jobs are assigned, picked and dropped within four minutes.
DEMAND = 2.0


def f32(x: float) -> float:
    """A value as a recording holds it (Rerun's spatial components are float32)."""
    return float(np.float32(x))


@dataclass
class Run:
    """A recorded run and what the simulator said at each recorded tick."""

    recording: Recording
    site: Site
    agvs: dict[int, dict[str, tuple[float, float]]] = field(default_factory=dict)
    people: dict[int, list[tuple[float, float]]] = field(default_factory=dict)
    events: list[tuple[int, str, str]] = field(default_factory=list)
    jobs: dict[int, int] = field(default_factory=dict)       # tick -> open job lines


def record_run(path: Path, *, seed: int = 1, frame_every: int = 1) -> Run:
    site = load_site(SITE).with_demand_scale(DEMAND)
    runner = FleetRunner(site, RunConfig(agvs=AGVS, hours=SECONDS / 3600.0, seed=seed,
                                         frame_every=frame_every))
    truth: dict[int, dict[str, tuple[float, float]]] = {}
    people: dict[int, list[tuple[float, float]]] = {}
    events: list[tuple[int, str, str]] = []
    jobs: dict[int, int] = {}
    with FleetRecorder(save=path, recording_id=recording_id_for(seed, "sim-test")) as rec:
        rec.log_site(runner.site_view())

        def sink(frame: TelemetryFrame) -> None:
            # The world's own state at the frame's tick: the ground truth.
            state = runner.last.state
            assert state.tick == frame.tick
            truth[frame.tick] = {agv_id: (float(p[0]), float(p[1]))
                                 for agv_id, p in zip(state.agv_ids, state.agv_pose,
                                                      strict=True)}
            people[frame.tick] = [(float(x), float(y)) for x, y in state.person_xy]
            events.extend((frame.tick, e.kind, e.text) for e in frame.events)
            jobs[frame.tick] = len(frame.jobs)
            rec.log_frame(frame)

        runner.run(frames=sink)
    return Run(read_rrd(path), site, truth, people, events, jobs)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    return record_run(tmp_path_factory.mktemp("sim") / "run.rrd")


TICKS = round(SECONDS / 0.1)


def test_entity_paths(run: Run) -> None:
    paths = set(run.recording.entity_paths())
    ids = [a.id for a in run.site.agvs[:AGVS]]
    assert {"/world", "/world/map", "/world/stations", "/world/walkways", "/world/zones",
            "/world/agvs/footprint", "/world/agvs/heading", "/world/agvs/trajectory",
            "/world/people", "/world/pallets", "/world/jobs", "/kpi/throughput_per_h",
            "/kpi/queue_length", "/kpi/jobs_done", "/kpi/collisions",
            "/events/assignment", "/events/job_transition"} <= paths
    assert {f"/kpi/battery/{i}" for i in ids} <= paths
    # every AGV was given an order (jobs or parking), so each has a path entity
    assert {f"/world/agvs/path/{i}" for i in ids} <= paths
    unexpected = {p for p in paths if not re.fullmatch(
        r"/world(/(map|stations|walkways|zones|people|pallets|jobs|agvs/\w+|agvs/path/\w+))?"
        r"|/kpi/\w+|/kpi/battery/\w+|/events/\w+", p)}
    assert unexpected == set()


def test_only_simulated_timelines(run: Run) -> None:
    assert run.recording.timelines == {"tick", "sim_time"}


def test_row_counts(run: Run) -> None:
    rec = run.recording
    # a frame per tick after the start (tick 0 is the reset, before any step)
    assert sorted(run.agvs) == list(range(1, TICKS + 1))
    for entity in (AGV_FOOTPRINT, AGV_HEADING, PEOPLE):
        assert rec.row_count(entity, "tick") == TICKS, entity
        assert rec.row_count(entity, "sim_time") == TICKS, entity
    # series every 10th tick: ticks 10, 20, ..., 2400
    assert rec.row_count("kpi/battery/agv01") == TICKS // 10
    assert rec.row_count("kpi/queue_length") == TICKS // 10
    # trajectories only while an AGV drives a DWA step; never more rows than ticks
    assert 0 < rec.row_count(AGV_TRAJECTORY) <= TICKS
    # job lines are logged only when the open jobs change
    changes = 1 + sum(1 for k in range(2, TICKS + 1) if run.jobs[k] != run.jobs[k - 1])
    assert changes <= rec.row_count(JOBS) < TICKS // 4


@pytest.mark.parametrize("tick", [1, 500, 1234, 2000, TICKS])
def test_agv_positions_equal_the_simulators(run: Run, tick: int) -> None:
    got = run.recording.agv_positions(tick)
    want = {agv_id: (f32(x), f32(y)) for agv_id, (x, y) in run.agvs[tick].items()}
    assert got == want


def test_the_fleet_moved_and_stayed_on_free_cells(run: Run) -> None:
    rec, grid = run.recording, run.site.grid
    start, end = rec.agv_positions(1), rec.agv_positions(TICKS)
    moved = [i for i in start if np.hypot(end[i][0] - start[i][0], end[i][1] - start[i][1]) > 1]
    assert moved, "no AGV moved: the positions test would prove nothing"
    centers = rec.get_series(AGV_FOOTPRINT, "Ellipses2D:centers")
    for xy in centers.values[::50]:
        for x, y in xy:
            cx, cy = grid.world_to_cell(float(x), float(y))
            assert 0 <= cx < grid.width and 0 <= cy < grid.height
            assert grid.cells[cy, cx] != OCCUPIED


def test_people_positions_equal_the_simulators(run: Run) -> None:
    for tick in (1, 1500, TICKS):
        got = run.recording.latest_at(PEOPLE, "Points2D:positions", tick)
        assert [tuple(map(float, p)) for p in got] == [
            (f32(x), f32(y)) for x, y in run.people[tick]]


def test_battery_series_falls(run: Run) -> None:
    series = run.recording.get_series("kpi/battery/agv01", "Scalars:scalars")
    values = [float(v[0]) for v in series.values]
    assert 0 < values[-1] < values[0] <= 100


def test_map_image_dimensions_and_orientation(run: Run) -> None:
    image, translation, matrix = run.recording.map_image()
    grid = run.site.grid
    assert image.shape == (grid.height, grid.width)
    # The image holds the grid's rows top first: row v is the grid's row height - 1 - v.
    assert np.array_equal(image, grid.cells[::-1])
    occupied = np.argwhere(grid.cells == OCCUPIED)
    assert len(occupied) and (grid.cells == UNKNOWN).sum() == (image == UNKNOWN).sum()
    for cy, cx in occupied[:: max(len(occupied) // 7, 1)]:
        u, v = cx, grid.height - 1 - cy
        world = translation + matrix @ np.array([u + 0.5, v + 0.5, 0.0])
        assert world[:2] == pytest.approx(grid.cell_to_world(int(cx), int(cy)))
    # Upright on screen: the world's y-flip and the image's own flip cancel.
    flip = np.diag(run.recording.static_value("world", "Transform3D:scale")[0])
    screen = flip @ matrix
    assert screen[0, 0] > 0 and screen[1, 1] > 0


def test_stations_are_the_sites(run: Run) -> None:
    labels = run.recording.static_value("world/stations", "Points2D:labels")
    assert labels == [s.name for s in run.site.stations]


def test_job_lines_run_from_pickup_to_dropoff_stations(run: Run) -> None:
    rec = run.recording
    stations = {(f32(s.pose.x), f32(s.pose.y)) for s in run.site.stations}
    tick = max(run.jobs, key=lambda k: (run.jobs[k], -k))      # the most open jobs
    origins = rec.latest_at(JOBS, "Arrows2D:origins", tick)
    vectors = rec.latest_at(JOBS, "Arrows2D:vectors", tick)
    assert len(origins) == run.jobs[tick] > 0
    for (ox, oy), (vx, vy) in zip(origins, vectors, strict=True):
        assert (float(ox), float(oy)) in stations
        assert (f32(float(ox) + float(vx)), f32(float(oy) + float(vy))) in stations


def test_event_texts_are_the_simulators(run: Run) -> None:
    got = [(e.tick, e.kind, e.text) for e in run.recording.events()]
    assert got == sorted(run.events, key=lambda e: (e[0], e[1]))
    assignments = [text for _t, kind, text in got if kind == "assignment"]
    assert assignments and all(re.fullmatch(r"job-\d{6} -> agv0\d", a) for a in assignments)
    transitions = [text for _t, kind, text in got if kind == "job_transition"]
    assert any(text.endswith("-> DONE") for text in transitions)
    levels = {e.level for e in run.recording.events()}
    assert levels <= {"INFO", "WARN", "ERROR"}


def test_same_seed_same_recording_content(run: Run, tmp_path: Path) -> None:
    again = record_run(tmp_path / "again.rrd")
    assert again.recording.recording_id == run.recording.recording_id
    assert again.recording.content() == run.recording.content()
    other = record_run(tmp_path / "other.rrd", seed=2)
    assert other.recording.content() != run.recording.content()


def test_sim_command_records(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "cli.rrd"
    assert main(["sim", "--agvs", "2", "--duration", "36s", "--record", str(path),
                 "--record-every", "5", "--json"]) == 0
    assert capsys.readouterr().out.startswith("{")
    rec = read_rrd(path)
    ticks = rec.get_series(AGV_FOOTPRINT, "Ellipses2D:centers").ticks.tolist()
    assert ticks == list(range(5, 361, 5))
    assert set(rec.agv_positions(360)) == {"agv01", "agv02"}
    # the command's recording is the run's: the same content as recorded in process
    again = tmp_path / "again.rrd"
    assert main(["sim", "--agvs", "2", "--duration", "36s", "--record", str(again),
                 "--record-every", "5", "--json"]) == 0
    assert read_rrd(again).content() == rec.content()
    assert read_rrd(again).recording_id == rec.recording_id


@pytest.mark.parametrize(("args", "message"), [
    (["--record-every", "0"], "--record-every must be at least 1"),
    (["--record", "/no/such/dir/run.rrd"], "cannot record there"),
])
def test_sim_command_refuses_bad_record_options(args: list[str], message: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--agvs", "1", "--duration", "3.6s", *args]) == 1
    err = capsys.readouterr().err
    assert err.startswith("agvfleet sim: ") and message in err
