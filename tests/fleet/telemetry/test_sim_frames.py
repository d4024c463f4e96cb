"""The simulator's frame builder (``sim.telemetry.FrameBuilder``) on a real world and store."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from fleet.dispatch.store import JobStore
from fleet.jobs import JobSpec, JobState, Load
from fleet.site import load_site
from fleet.telemetry.frames import FleetEvent
from sim.telemetry import FrameBuilder
from sim.world import StepResult, World

SITE = "printing-factory"


@pytest.fixture
def store(tmp_path: Path) -> Iterator[JobStore]:
    with JobStore(tmp_path / "jobs.db") as s:
        yield s


def drive_into_the_wall(world: World) -> StepResult:
    """agv01 of the printing factory faces a wall 10.5 m ahead of its parking spot."""
    result = world.reset(1)
    for _ in range(400):          # bounded: the contact comes at tick 113
        result = world.step({"agv01": (1.0, 0.0)})
        if world.monitor.events:
            return result
    raise AssertionError("agv01 never touched the wall")


def test_a_collision_is_one_event_in_the_next_frame(store: JobStore) -> None:
    site = load_site(SITE)
    world = World(site, agvs=["agv01"])
    builder = FrameBuilder(site, store, {}, world=world)
    hit = drive_into_the_wall(world)
    frame = builder.frame(hit, [])
    collisions = [e for e in frame.events if e.kind == "collision"]
    assert len(collisions) == 1
    event = collisions[0]
    assert event.level == "error" and event.agv_id == "agv01"
    assert event.text.startswith("agv01 hit wall (agv_wall) at (23.2, 12.0) m")
    assert frame.kpis["collisions"] == 1.0
    # the same contact is not reported again; the count stays
    later = builder.frame(world.step({"agv01": (0.0, 0.0)}), [])
    assert [e for e in later.events if e.kind == "collision"] == []
    assert later.kpis["collisions"] == 1.0
    # a reset is a new run: its contacts are counted from zero
    assert builder.frame(world.reset(1), []).kpis["collisions"] == 0.0


def test_job_lines_follow_the_store_after_a_job_event(store: JobStore) -> None:
    site = load_site(SITE)
    world = World(site, agvs=["agv01"])
    builder = FrameBuilder(site, store, {}, world=world)
    result = world.reset(1)
    assert builder.frame(result, []).jobs == ()
    pickup, dropoff = site.stations[0], site.stations[1]
    job = store.submit(JobSpec(pickup=pickup.name, dropoff=dropoff.name,
                               load=Load(mass_kg=100.0)), at=0.0).job
    submitted = FleetEvent(0.0, "job_submitted", f"{job.id} submitted", job_id=job.id)
    frame = builder.frame(result, [submitted])
    assert [(j.job_id, j.state, j.pickup, j.dropoff, j.agv_id) for j in frame.jobs] == [
        (job.id, "QUEUED", (pickup.pose.x, pickup.pose.y), (dropoff.pose.x, dropoff.pose.y),
         None)]
    assert frame.kpis["queue_length"] == 1.0 and frame.events == (submitted,)
    store.transition(job.id, JobState.ASSIGNED, at=1.0, agv="agv01")
    assigned = builder.frame(result, [FleetEvent(1.0, "assignment", "x", job_id=job.id)])
    assert assigned.jobs[0].state == "ASSIGNED" and assigned.jobs[0].agv_id == "agv01"
    assert assigned.kpis["queue_length"] == 0.0
    # events without a job (a charging line) leave the job lines as they were read
    store.transition(job.id, JobState.CANCELLED, at=2.0, reason="test")
    assert builder.frame(result, [FleetEvent(2.0, "charging", "y")]).jobs == assigned.jobs
    assert builder.frame(result, [FleetEvent(2.0, "job_transition", "z",
                                             job_id=job.id)]).jobs == ()
