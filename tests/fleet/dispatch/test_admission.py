"""Job admission: each rejection code with a reason, on a real grid."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fleet.dispatch.admission import check_job, parse_job_spec
from fleet.dispatch.travel import TravelCache
from fleet.energy import EnergyModel
from fleet.errors import JobRejected, RejectCode
from fleet.jobs import Load
from planner import GridMap
from tests.fleet.jobhelpers import spec

STATIONS = {"roll-store": (2, 2), "press-1-feed": (30, 4), "cage": (45, 4), "wall": (40, 4),
            "charger-1": (2, 8)}


def travel() -> TravelCache:
    blocked = np.zeros((10, 48), bool)
    blocked[:, 40] = True  # the cage beyond x = 40 has no door
    return TravelCache(GridMap.from_blocked(blocked, resolution=0.5, name="hall"))


def check(**over: object) -> None:
    kwargs: dict[str, object] = {"station_cells": STATIONS, "travel": travel(),
                                 "capacities_kg": [1200.0, 1500.0],
                                 "chargers": [STATIONS["charger-1"]]}
    job = over.pop("job", spec())
    kwargs.update(over)
    check_job(job, **kwargs)  # type: ignore[arg-type]


def test_a_good_job_passes() -> None:
    check()


def test_unknown_station_suggests_close_names() -> None:
    with pytest.raises(JobRejected) as info:
        check(job=spec(dropoff="press-1-fed"))
    assert info.value.code is RejectCode.UNKNOWN_STATION
    assert "dropoff station 'press-1-fed' is not on this site; did you mean 'press-1-feed'" in str(
        info.value)
    with pytest.raises(JobRejected, match=r"pickup station 'nowhere' is not on this site$"):
        check(job=spec(pickup="nowhere"))


@pytest.mark.parametrize(("over", "message"), [
    ({"job": spec(dropoff="cage")}, "no path from pickup 'roll-store' to dropoff 'cage'"),
    ({"job": spec(dropoff="wall")}, r"source cell \(40, 4\) is blocked"),
    ({"chargers": [STATIONS["cage"]]}, "no charger can be reached from dropoff"),
])
def test_unreachable_stations(over: dict[str, object], message: str) -> None:
    with pytest.raises(JobRejected, match=message) as info:
        check(**over)
    assert info.value.code is RejectCode.UNREACHABLE_STATION


def test_no_capable_agv() -> None:
    with pytest.raises(JobRejected, match="1600 kg exceeds every AGV's capacity") as info:
        check(job=spec(load=Load(mass_kg=1600.0)))
    assert info.value.code is RejectCode.NO_CAPABLE_AGV
    with pytest.raises(JobRejected, match="largest 0 kg of 0 AGVs"):
        check(capacities_kg=[])
    tiny = EnergyModel(capacity_wh=5.0)  # the reserve alone leaves nothing to drive on
    with pytest.raises(JobRejected, match="beyond a full battery") as info:
        check(energy=tiny)
    assert info.value.code is RejectCode.NO_CAPABLE_AGV


def test_invalid_payload_names_each_field() -> None:
    good = spec().model_dump(mode="json")
    assert parse_job_spec(good) == spec()
    assert parse_job_spec(json.dumps(good)) == spec()
    bad = {**good, "priority": "urgent", "load": {"mass_kg": -3}}
    with pytest.raises(JobRejected) as info:
        parse_job_spec(bad)
    assert info.value.code is RejectCode.INVALID_JOB
    assert "priority: Input should be a valid integer" in info.value.reason
    assert "load.mass_kg: Input should be greater than 0" in info.value.reason
    with pytest.raises(JobRejected, match=r"invalid_job: .*Invalid JSON"):
        parse_job_spec(b"{not json")
    with pytest.raises(JobRejected, match="same station"):
        parse_job_spec({**good, "dropoff": good["pickup"]})
