"""Record frames with the FleetRecorder, read the .rrd back, check what the viewer would show."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fleet.telemetry.frames import AgvView, SiteView, TelemetryFrame
from fleet.viewer.entities import (
    AGV_FOOTPRINT,
    AGV_HEADING,
    AGV_TRAJECTORY,
    APPLICATION_ID,
    recording_id_for,
)
from fleet.viewer.rerun_log import FleetRecorder, RecorderConfig
from fleet.viewer.rrd_read import Recording, read_rrd
from planner.grid import FREE, OCCUPIED, UNKNOWN
from tests.fleet.viewer.helpers import (
    OBSTACLE,
    UNKNOWN_CELL,
    agv_xy,
    small_frames,
    small_site,
)


def record(path: Path, site: SiteView | None, frames: list[TelemetryFrame],
           config: RecorderConfig | None = None, seed: int = 7) -> Recording:
    with FleetRecorder(save=path, recording_id=recording_id_for(seed, "test"),
                       config=config) as rec:
        if site is not None:
            rec.log_site(site)
        for frame in frames:
            rec.log_frame(frame)
    return read_rrd(path)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Recording:
    # flush_ticks=7 makes the 30 ticks span several chunks per entity.
    return record(tmp_path_factory.mktemp("rec") / "small.rrd", small_site(), small_frames(),
                  RecorderConfig(flush_ticks=7, series_every=1))


def test_recording_is_named_by_seed(recorded: Recording) -> None:
    assert recorded.application_id == APPLICATION_ID
    assert recorded.recording_id == recording_id_for(7, "test")
    assert recording_id_for(7, "test") != recording_id_for(8, "test")


def test_entity_paths(recorded: Recording) -> None:
    assert set(recorded.entity_paths()) == {
        "/world", "/world/map", "/world/stations", "/world/walkways", "/world/zones",
        "/world/agvs/footprint", "/world/agvs/heading", "/world/agvs/trajectory",
        "/world/agvs/candidates", "/world/agvs/path/agv_0", "/world/agvs/path/agv_1",
        "/world/people", "/world/pallets", "/world/jobs",
        "/kpi/throughput_per_h", "/kpi/queue_length",
        "/kpi/battery/agv_0", "/kpi/battery/agv_1", "/kpi/battery/agv_2",
        "/events/assignment", "/events/collision", "/events/yield",
    }


def test_only_simulated_timelines(recorded: Recording) -> None:
    # No log_time / log_tick: wall-clock timelines would make recordings differ.
    assert recorded.timelines == {"tick", "sim_time"}
    assert ("/__properties", "RecordingInfo:start_time") not in recorded.static


def test_row_counts_per_timeline(recorded: Recording) -> None:
    for entity in (AGV_FOOTPRINT, AGV_HEADING, AGV_TRAJECTORY, "world/people",
                   "kpi/queue_length", "kpi/battery/agv_2"):
        assert recorded.row_count(entity, "tick") == 30, entity
        assert recorded.row_count(entity, "sim_time") == 30, entity
    # Logged only when they change: AGV 0's path at ticks 0, 10, 20; AGV 1's once.
    assert recorded.row_count("world/agvs/path/agv_0") == 3
    assert recorded.row_count("world/agvs/path/agv_1") == 1
    assert recorded.row_count("world/jobs") == 1
    # Pallets: logged at tick 0, then emptied at tick 15.
    assert recorded.row_count("world/pallets") == 2
    assert recorded.row_count("events/assignment") == 1
    assert recorded.row_count("world/map") == 0     # static only


def test_agv_positions_at_a_tick(recorded: Recording) -> None:
    for tick in (0, 13, 29):
        got = recorded.agv_positions(tick)
        assert list(got) == ["agv_0", "agv_1", "agv_2"]
        for i, agv_id in enumerate(got):
            # Rerun stores positions as float32.
            assert got[agv_id] == tuple(float(np.float32(v)) for v in agv_xy(i, tick))


def test_sim_time_is_exact_nanoseconds(recorded: Recording) -> None:
    series = recorded.get_series(AGV_FOOTPRINT, "Ellipses2D:centers")
    assert series.ticks.tolist() == list(range(30))
    # 0.1 * tick rounded to whole nanoseconds (the SDK's float path would truncate).
    assert series.times_ns.tolist() == [round(0.1 * k * 1e9) for k in range(30)]


def test_heading_and_radius(recorded: Recording) -> None:
    vectors = recorded.latest_at(AGV_HEADING, "Arrows2D:vectors", 3)
    for i, (vx, vy) in enumerate(vectors):
        assert math.atan2(vy, vx) == pytest.approx(0.1 * i, abs=1e-6)
    half = recorded.latest_at(AGV_FOOTPRINT, "Ellipses2D:half_sizes", 3)
    assert np.allclose(half, 0.4)


def test_status_colours(recorded: Recording) -> None:
    colours = recorded.latest_at(AGV_FOOTPRINT, "Ellipses2D:colors", 0)
    # to_pickup is blue: (50, 120, 230, 255) packed as 0xRRGGBBAA.
    assert list(colours) == [0x3278E6FF] * 3


def test_paths_latest_at(recorded: Recording) -> None:
    strips = recorded.latest_at("world/agvs/path/agv_0", "LineStrips2D:strips", 15)
    assert len(strips) == 1
    assert strips[0][1] == [7.0, 6.0]          # k = 1 between ticks 10 and 19


def test_kpis_and_battery(recorded: Recording) -> None:
    queue = recorded.get_series("kpi/queue_length", "Scalars:scalars")
    assert [float(v[0]) for v in queue.values] == [float(k % 4) for k in range(30)]
    battery = recorded.latest_at("kpi/battery/agv_2", "Scalars:scalars", 10)
    assert float(battery[0]) == pytest.approx(90.0 - 2 - 0.1)


def test_events(recorded: Recording) -> None:
    events = [(e.tick, e.kind, e.level, e.text) for e in recorded.events()]
    assert events == [
        (5, "assignment", "INFO", "job_1 to agv_0"),
        (5, "collision", "ERROR", "agv_1 hit a pallet"),
        (20, "yield", "WARN", "agv_1 yields"),
    ]


def test_map_image_dimensions_and_orientation(recorded: Recording) -> None:
    image, translation, matrix = recorded.map_image()
    grid = small_site().grid
    assert image.shape == (grid.height, grid.width)
    # Image row 0 is the map's top row (y = height - 1).
    assert image[grid.height - 1 - OBSTACLE[1], OBSTACLE[0]] == OCCUPIED
    assert image[grid.height - 1 - UNKNOWN_CELL[1], UNKNOWN_CELL[0]] == UNKNOWN
    assert int((image == OCCUPIED).sum()) == 1
    # The logged transform puts that pixel's centre on the cell's map-frame centre.
    u, v = OBSTACLE[0], grid.height - 1 - OBSTACLE[1]
    world = translation + matrix @ np.array([u + 0.5, v + 0.5, 0.0])
    assert world[:2] == pytest.approx(grid.cell_to_world(*OBSTACLE))
    # On screen (world y flipped for Rerun's y-down 2D view) the image is not mirrored.
    flip = recorded.static_value("world", "Transform3D:scale")[0]
    assert list(flip) == [1.0, -1.0, 1.0]
    screen = np.diag(flip) @ matrix
    assert screen[0, 0] > 0 and screen[1, 1] > 0


def test_map_transform_with_a_rotated_origin(tmp_path: Path) -> None:
    site = small_site(yaw=math.pi / 3)
    image, translation, matrix = record(tmp_path / "rot.rrd", site, small_frames(2)).map_image()
    grid = site.grid
    for x, y in [(0, 0), OBSTACLE, (11, 7), (5, 3)]:
        u, v = x, grid.height - 1 - y
        world = translation + matrix @ np.array([u + 0.5, v + 0.5, 0.0])
        assert world[:2] == pytest.approx(grid.cell_to_world(x, y), abs=1e-5)
    assert image[grid.height - 1 - OBSTACLE[1], OBSTACLE[0]] == OCCUPIED
    assert image[0, 1] == FREE


def test_site_statics(recorded: Recording) -> None:
    # A static value is one row: the list of its instances.
    assert recorded.static_value("world/stations", "Points2D:labels") == ["press", "charger"]
    ring = recorded.static_value("world/zones", "LineStrips2D:strips")[0]
    assert len(ring) == 4 and ring[0] == ring[-1]        # zones are drawn closed
    assert len(recorded.static_value("world/walkways", "LineStrips2D:strips")) == 1


def test_same_frames_same_content(tmp_path: Path) -> None:
    frames = small_frames()
    a = record(tmp_path / "a.rrd", small_site(), frames, RecorderConfig(flush_ticks=4))
    b = record(tmp_path / "b.rrd", small_site(), frames, RecorderConfig(flush_ticks=4))
    assert a.recording_id == b.recording_id
    assert a.content() == b.content()
    c = record(tmp_path / "c.rrd", small_site(), small_frames(ticks=29),
               RecorderConfig(flush_ticks=4))
    assert c.content() != a.content()


def test_decimation_keeps_every_kth_tick_and_all_events(tmp_path: Path) -> None:
    rec = record(tmp_path / "dec.rrd", None, small_frames(), RecorderConfig(every=3))
    assert rec.get_series(AGV_FOOTPRINT, "Ellipses2D:centers").ticks.tolist() == list(
        range(0, 30, 3))
    assert [e.tick for e in rec.events()] == [5, 5, 20]


def test_series_are_sampled_every_tenth_tick_by_default(tmp_path: Path) -> None:
    rec = record(tmp_path / "series.rrd", None, small_frames())
    for entity in ("kpi/queue_length", "kpi/battery/agv_0"):
        assert rec.get_series(entity, "Scalars:scalars").ticks.tolist() == [0, 10, 20]
    assert rec.row_count(AGV_FOOTPRINT) == 30


def test_candidates_only_when_asked(tmp_path: Path) -> None:
    frames = [TelemetryFrame(0, 0.0, agvs=(
        small_frames(1)[0].agvs[0].__class__(
            "agv_0", 1.0, 1.0, 0.0, 0.4,
            candidates=np.zeros((4, 5, 2)) + np.arange(4)[:, None, None]),))]
    off = record(tmp_path / "off.rrd", None, frames)
    assert off.row_count("world/agvs/candidates") == 0
    on = record(tmp_path / "on.rrd", None, frames, RecorderConfig(candidates=True))
    strips = on.latest_at("world/agvs/candidates", "LineStrips2D:strips", 0)
    assert len(strips) == 4 and strips[3][0] == [3.0, 3.0]


def test_path_cleared_when_it_disappears(tmp_path: Path) -> None:
    frames = small_frames(3)
    no_path = [TelemetryFrame(3, 0.3, agvs=tuple(
        a.__class__(a.id, a.x, a.y, a.theta, a.radius) for a in frames[-1].agvs))]
    gone = [TelemetryFrame(4, 0.4, agvs=())]
    rec = record(tmp_path / "clear.rrd", None, frames + no_path + gone,
                 RecorderConfig(path_every=1))
    assert rec.latest_at("world/agvs/path/agv_0", "LineStrips2D:strips", 2) != []
    assert rec.latest_at("world/agvs/path/agv_0", "LineStrips2D:strips", 3) == []
    assert rec.row_count("world/agvs/path/agv_0") == 2       # set once, cleared once
    assert rec.agv_positions(4) == {}


def test_synthetic_fleet_round_trip(tmp_path: Path) -> None:
    from fleet.viewer.synthetic import FrameSizes, synthetic_frames, synthetic_site

    site = synthetic_site()
    frames = list(synthetic_frames(site, ticks=12, sizes=FrameSizes(agvs=20), seed=4))
    again = list(synthetic_frames(site, ticks=12, sizes=FrameSizes(agvs=20), seed=4))
    assert [(p.x, p.y) for f in frames for p in f.people] == [
        (p.x, p.y) for f in again for p in f.people]
    got = record(tmp_path / "synthetic.rrd", site, frames).agv_positions(11)
    want = {a.id: (float(np.float32(a.x)), float(np.float32(a.y))) for a in frames[11].agvs}
    assert got == want and len(got) == 20


def _walker(ticks: int, step_m: float) -> list[TelemetryFrame]:
    """One AGV walking along x by ``step_m`` a tick; its remaining path starts where it is,
    the waypoints ahead change once, at tick 6."""
    frames = []
    for tick in range(ticks):
        x = 1.0 + step_m * tick
        ahead = [[5.0, 3.0], [9.0, 3.0]] if tick < 6 else [[5.0, 4.0], [9.0, 4.0]]
        path = np.array([[x, 3.0], *ahead])
        frames.append(TelemetryFrame(tick, 0.1 * tick, agvs=(
            AgvView("agv_0", x, 3.0, 0.0, 0.4, path=path),)))
    return frames


def test_a_path_is_logged_again_when_its_waypoints_change_not_its_start(
        tmp_path: Path) -> None:
    # 0.05 m a tick: the start lags by at most 0.3 m before the waypoints change
    rec = record(tmp_path / "walk.rrd", None, _walker(12, 0.05), RecorderConfig(path_every=1))
    series = rec.get_series("world/agvs/path/agv_0", "LineStrips2D:strips")
    assert series.ticks.tolist() == [0, 6]
    assert series.values[1][0] == [[float(np.float32(1.3)), 3.0], [5.0, 4.0], [9.0, 4.0]]


def test_a_path_is_logged_again_once_its_start_trails_its_agv(tmp_path: Path) -> None:
    # 0.2 m a tick: more than 0.5 m behind after 3 ticks
    rec = record(tmp_path / "walk.rrd", None, _walker(6, 0.2), RecorderConfig(path_every=1))
    assert rec.get_series("world/agvs/path/agv_0", "LineStrips2D:strips").ticks.tolist() == [
        0, 3]


def test_paths_are_looked_at_every_path_every_ticks(tmp_path: Path) -> None:
    rec = record(tmp_path / "walk.rrd", None, _walker(12, 0.05), RecorderConfig(path_every=4))
    # the change at tick 6 shows at tick 8, the next multiple of 4
    ticks = rec.get_series("world/agvs/path/agv_0", "LineStrips2D:strips").ticks.tolist()
    assert ticks == [0, 8]
    assert rec.row_count(AGV_FOOTPRINT) == 12


def test_trajectories_cleared_once_not_every_tick(tmp_path: Path) -> None:
    def frame(tick: int, with_traj: bool) -> TelemetryFrame:
        traj = np.array([[1.0, 1.0], [2.0, 1.0]]) if with_traj else None
        return TelemetryFrame(tick, 0.1 * tick, agvs=(
            AgvView("agv_0", 1.0, 1.0, 0.0, 0.4, trajectory=traj),))
    plan = [False, False, True, True, False, False, False]
    rec = record(tmp_path / "traj.rrd", None, [frame(k, w) for k, w in enumerate(plan)])
    series = rec.get_series(AGV_TRAJECTORY, "LineStrips2D:strips")
    # the first (empty) row, the two with a trajectory, one empty row that clears it
    assert series.ticks.tolist() == [0, 2, 3, 4]
    assert [len(v) for v in series.values] == [0, 1, 1, 0]
