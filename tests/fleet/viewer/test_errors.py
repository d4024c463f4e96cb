"""Bad frames, bad configuration and bad files give named errors that say what and where."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from fleet.telemetry.frames import (
    AgvView,
    FleetEvent,
    PalletView,
    PersonView,
    SiteView,
    TelemetryFrame,
)
from fleet.viewer.errors import RecordingReadError, TelemetryError
from fleet.viewer.rerun_log import FleetRecorder, RecorderConfig
from fleet.viewer.rrd_read import read_rrd
from tests.fleet.viewer.helpers import small_frames, small_site


def agv(**changes: object) -> AgvView:
    return dataclasses.replace(AgvView("agv_0", 1.0, 1.0, 0.0, 0.4), **changes)


@pytest.fixture
def recorder(tmp_path: Path) -> Iterator[FleetRecorder]:
    rec = FleetRecorder(save=tmp_path / "bad.rrd", recording_id="test-errors")
    yield rec
    rec.close()


@pytest.mark.parametrize(("frame", "message"), [
    (TelemetryFrame(0, 0.0, agvs=(agv(status="napping"),)), "AGV 'agv_0': status 'napping'"),
    (TelemetryFrame(0, 0.0, agvs=(agv(x=float("nan")),)), "AGV 'agv_0' at tick 0: pose"),
    (TelemetryFrame(1, 0.1, agvs=(agv(battery=float("nan")),)),
     "AGV 'agv_0' at tick 1: pose, radius or battery"),
    (TelemetryFrame(10, 1.0, agvs=(agv(battery=float("inf")),)),
     "AGV 'agv_0' at tick 10: pose, radius or battery"),
    (TelemetryFrame(0, 0.0, agvs=(agv(), agv())), "AGV id 'agv_0' appears more than once"),
    (TelemetryFrame(0, 0.0, agvs=(agv(id="agv 0"),)), "AGV id 'agv 0' cannot name an entity"),
    (TelemetryFrame(0, 0.0, agvs=(agv(path=np.zeros((3, 3))),)),
     "AGV 'agv_0': path must be a (K, 2) array, got (3, 3)"),
    (TelemetryFrame(0, 0.0, agvs=(agv(trajectory=np.zeros(4)),)),
     "AGV 'agv_0': trajectory must be a (K, 2) array"),
    (TelemetryFrame(0, float("inf")), "frame tick 0: time inf s"),
    (TelemetryFrame(0, 0.0, events=(FleetEvent(0.0, "yield", "x", level="panic"),)),
     "event 'yield' at t=0.0 s: level 'panic'"),
    (TelemetryFrame(0, 0.0, events=(FleetEvent(0.0, "a/b", "x"),)),
     "event kind 'a/b' cannot name an entity"),
    (TelemetryFrame(0, 0.0, kpis={"queue length": 1.0}), "KPI 'queue length' cannot name"),
    (TelemetryFrame(0, 0.0, pallets=(PalletView("pal", 2.0, 0.0, 1.0, 1.0),)),
     "pallet 'pal' at tick 0: needs finite x0 <= x1"),
    (TelemetryFrame(0, 0.0, people=(PersonView("p", float("nan"), 0.0),)),
     "a person at tick 0 has a non-finite position"),
])
def test_bad_frames(recorder: FleetRecorder, frame: TelemetryFrame, message: str) -> None:
    with pytest.raises(TelemetryError) as err:
        recorder.log_frame(frame)
    assert message in str(err.value)


def test_candidates_shape(tmp_path: Path) -> None:
    with FleetRecorder(save=tmp_path / "c.rrd", recording_id="c",
                       config=RecorderConfig(candidates=True)) as rec, \
            pytest.raises(TelemetryError, match="candidates must be a \\(C, K, 2\\) array"):
        rec.log_frame(TelemetryFrame(0, 0.0, agvs=(agv(candidates=np.zeros((4, 2))),)))


def test_ticks_must_not_go_back(recorder: FleetRecorder) -> None:
    recorder.log_frame(TelemetryFrame(5, 0.5))
    with pytest.raises(TelemetryError, match="frame tick 4 comes after tick 5"):
        recorder.log_frame(TelemetryFrame(4, 0.4))


def test_bad_site_geometry(recorder: FleetRecorder) -> None:
    site = small_site()
    with pytest.raises(TelemetryError, match="walkway 0: needs a \\(2\\+, 2\\) array"):
        recorder.log_site(dataclasses.replace(site, walkways=(np.zeros((1, 2)),)))
    with pytest.raises(TelemetryError, match="zone 'z': needs a \\(3\\+, 2\\) array"):
        recorder.log_site(SiteView("s", site.grid, zones=(("z", "k", np.zeros((2, 2))),)))
    with pytest.raises(TelemetryError, match="zone 'z': has non-finite"):
        recorder.log_site(SiteView("s", site.grid, zones=(
            ("z", "k", np.array([[0, 0], [1, 0], [np.nan, 1]])),)))


def test_closed_recorder(tmp_path: Path) -> None:
    rec = FleetRecorder(save=tmp_path / "closed.rrd", recording_id="closed")
    rec.close()
    rec.close()            # closing twice is harmless
    with pytest.raises(TelemetryError, match="FleetRecorder is closed"):
        rec.log_frame(small_frames(1)[0])


def test_needs_a_sink(tmp_path: Path) -> None:
    with pytest.raises(TelemetryError, match="needs a sink"):
        FleetRecorder(recording_id="nowhere")
    with pytest.raises(TelemetryError, match="its directory does not exist"):
        FleetRecorder(save=tmp_path / "no" / "such.rrd", recording_id="nowhere")
    with pytest.raises(TelemetryError, match="cannot open the recording's sinks"):
        FleetRecorder(connect="ftp://not-a-viewer", recording_id="nowhere")


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"every": 0}, "every must be >= 1 tick, got 0"),
    ({"flush_ticks": -1}, "flush_ticks must be >= 1 tick, got -1"),
    ({"series_every": 0}, "series_every must be >= 1 tick, got 0"),
    ({"path_every": 0}, "path_every must be >= 1 tick, got 0"),
])
def test_bad_config(kwargs: dict[str, int], message: str) -> None:
    with pytest.raises(TelemetryError, match=message):
        RecorderConfig(**kwargs)


def test_reader_errors(tmp_path: Path) -> None:
    with pytest.raises(RecordingReadError, match="no such recording file"):
        read_rrd(tmp_path / "missing.rrd")
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording at all")
    with pytest.raises(RecordingReadError, match=r"junk\.rrd: not a readable \.rrd file"):
        read_rrd(junk)
    path = tmp_path / "ok.rrd"
    with FleetRecorder(save=path, recording_id="ok") as rec:
        rec.log_frame(small_frames(1)[0])
    got = read_rrd(path)
    with pytest.raises(RecordingReadError, match="no entity '/nowhere'"):
        got.components("nowhere")
    with pytest.raises(RecordingReadError, match="no temporal 'Points2D:radii' on '/world/x'"):
        got.get_series("world/x", "Points2D:radii")
    with pytest.raises(RecordingReadError, match="no static"):
        got.static_value("world/agvs/footprint", "Ellipses2D:centers")
    with pytest.raises(RecordingReadError, match="no row at or before tick -1"):
        got.latest_at("world/agvs/footprint", "Ellipses2D:centers", -1)
