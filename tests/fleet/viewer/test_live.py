"""The fleet picture of the zenoh bridge, fed the wire's own messages (no zenoh needed)."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import pytest

from agents.errors import AgentErrorType, agent_error
from fleet.jobs import Job, JobSpec, JobState, Load, transition
from fleet.protocol import (
    HeaderCounter,
    JobStatus,
    ProtocolError,
    Subtopic,
    agv_position,
    battery_state,
    build_connection,
    build_state,
    build_visualization,
)
from fleet.protocol.vda5050 import (
    ConnectionState,
    Error,
    ErrorLevel,
    Info,
    InfoLevel,
    State,
    Velocity,
    Visualization,
)
from fleet.runtime.simwire import AgentPath, SimWorld
from fleet.site import Site, load_site
from fleet.viewer.live import FleetPicture, safe_id, status_of
from sim.world import World
from sim.world_node import world_message

T0 = datetime(2024, 1, 1, tzinfo=UTC)
HEADERS = HeaderCounter()


@pytest.fixture(scope="module")
def site() -> Site:
    return load_site("printing-factory")


def state(serial: str = "agv01", *, charge: float = 80.0, charging: bool = False,
          errors: tuple[Error, ...] = (), paused: bool = False,
          info: tuple[Info, ...] | None = None) -> State:
    header = HEADERS.header("agvfleet", serial, Subtopic.STATE, T0)
    return build_state(header, position=agv_position(3.0, 4.0, 0.5, "printing-factory"),
                       battery=battery_state(charge, charging=charging), errors=errors,
                       information=info, paused=paused)


def vis(x: float, y: float, theta: float = 0.0, serial: str = "agv01") -> Visualization:
    header = HEADERS.header("agvfleet", serial, Subtopic.VISUALIZATION, T0)
    return build_visualization(header, position=agv_position(x, y, theta, "printing-factory"),
                               velocity=Velocity(vx=0.5, vy=0.0, omega=0.1))


def new_job(site: Site) -> Job:
    spec = JobSpec(pickup=site.stations[0].name, dropoff=site.stations[1].name,
                   load=Load(mass_kg=100.0))
    return Job.new("job-000001", spec, at=0.0)


def kinds(picture: FleetPicture, tick: int = 0, t: float = 0.0) -> list[tuple[str, str, str]]:
    return [(e.kind, e.level, e.text) for e in picture.frame(tick, t).events]


def test_status_words() -> None:
    assert status_of(None) == "idle"
    assert status_of(state()) == "idle"
    assert status_of(state(charging=True)) == "charging"
    assert status_of(state(paused=True)) == "yielding"
    holding = (Info(info_type="holding", info_description="zone Z1", info_level=InfoLevel.INFO),)
    assert status_of(state(info=holding)) == "yielding"
    stuck = agent_error(AgentErrorType.NO_ROUTE, "no path to node n1")
    assert status_of(state(errors=(stuck,))) == "stuck"
    fatal = agent_error(AgentErrorType.LOAD_HANDLING, "drop failed", level=ErrorLevel.FATAL)
    assert status_of(state(errors=(fatal,))) == "error"
    assert status_of(state(), lost=True) == "lost"


def test_an_agv_is_drawn_from_its_visualization_and_state(site: Site) -> None:
    picture = FleetPicture(site)
    picture.on_state("agv01", state(charge=61.5))
    frame = picture.frame(0, 0.0)
    (agv,) = frame.agvs
    # the state's pose until a visualization comes
    assert (agv.x, agv.y, agv.theta, agv.battery, agv.status) == (3.0, 4.0, 0.5, 61.5, "idle")
    assert agv.radius == site.agvs[0].radius_m
    picture.on_visualization("agv01", vis(7.0, 8.0, 1.0))
    picture.on_path(AgentPath(serial="agv01", t=0.1, points=(7.0, 8.0, 9.0, 8.0, 9.0, 10.0)))
    (agv,) = picture.frame(1, 0.1).agvs
    assert (agv.x, agv.y, agv.theta, agv.v, agv.w) == (7.0, 8.0, 1.0, 0.5, 0.1)
    assert agv.path is not None and agv.path.tolist() == [[7.0, 8.0], [9.0, 8.0], [9.0, 10.0]]
    # an empty path (order done) is no path
    picture.on_path(AgentPath(serial="agv01", t=0.2, points=()))
    assert picture.frame(2, 0.2).agvs[0].path is None


def test_an_older_state_does_not_overwrite_a_newer_one(site: Site) -> None:
    picture = FleetPicture(site)
    old, new = state(charge=90.0), state(charge=50.0)
    picture.on_state("agv01", new)
    picture.on_state("agv01", old)
    assert picture.frame(0, 0.0).agvs[0].battery == 50.0


def test_an_agv_never_located_is_not_drawn_and_ids_are_path_safe(site: Site) -> None:
    picture = FleetPicture(site)
    picture.on_token("agv02", True)
    picture.on_visualization("robot:7", vis(1.0, 2.0, serial="robot:7"))
    frame = picture.frame(0, 0.0)
    assert [a.id for a in frame.agvs] == ["robot_7"]
    assert frame.agvs[0].radius == 0.5                  # not a site AGV: the default
    assert safe_id("a:b/c") == "a_b_c"


def test_job_events_and_lines(site: Site) -> None:
    picture = FleetPicture(site)
    job = new_job(site)
    picture.on_job(JobStatus.from_job(job))
    frame = picture.frame(0, 0.0)
    assert [(e.kind, e.text) for e in frame.events] == [
        ("job_submitted", f"job-000001 generic {job.pickup} -> {job.dropoff}")]
    (line,) = frame.jobs
    p, d = site.station(job.pickup).pose, site.station(job.dropoff).pose
    assert (line.pickup, line.dropoff, line.agv_id) == ((p.x, p.y), (d.x, d.y), None)
    assert frame.kpis["queue_length"] == 1.0
    job = transition(job, JobState.ASSIGNED, at=1.0, agv="agv01")
    picture.on_job(JobStatus.from_job(job))
    picture.on_job(JobStatus.from_job(job))               # a repeat says nothing
    frame = picture.frame(10, 1.0)
    assert [(e.kind, e.text, e.agv_id) for e in frame.events] == [
        ("assignment", "job-000001 -> agv01", "agv01")]
    assert frame.jobs[0].agv_id == "agv01" and frame.kpis["queue_length"] == 0.0
    for to in (JobState.TO_PICKUP, JobState.PICKING, JobState.TO_DROPOFF, JobState.DROPPING,
               JobState.DONE):
        job = transition(job, to, at=2.0, agv="agv01")
        picture.on_job(JobStatus.from_job(job))
    frame = picture.frame(7200, 720.0)
    assert [e.text for e in frame.events] == [
        "job-000001 ASSIGNED -> TO_PICKUP", "job-000001 TO_PICKUP -> PICKING",
        "job-000001 PICKING -> TO_DROPOFF", "job-000001 TO_DROPOFF -> DROPPING",
        "job-000001 DROPPING -> DONE"]
    assert frame.jobs == ()
    # one job done in 720 s since the first frame: 5 per hour
    assert frame.kpis["jobs_done"] == 1.0 and frame.kpis["throughput_per_h"] == 5.0
    assert picture.frame(7201, 720.1).events == ()


def test_a_failed_job_is_a_warning_with_its_reason(site: Site) -> None:
    picture = FleetPicture(site)
    job = transition(new_job(site), JobState.ASSIGNED, at=1.0, agv="agv01")
    job = transition(job, JobState.TO_PICKUP, at=2.0, agv="agv01")
    job = transition(job, JobState.PICKING, at=3.0, agv="agv01")
    picture.seed_jobs([JobStatus.from_job(job)])           # open before the viewer came
    assert kinds(picture) == [] and len(picture.frame(1, 0.1).jobs) == 1
    job = transition(job, JobState.RECOVERY, at=4.0, agv="agv01", reason="agv01 lost")
    picture.on_job(JobStatus.from_job(job))
    assert kinds(picture, 2, 0.2) == [
        ("job_transition", "warn", "job-000001 PICKING -> RECOVERY (agv01 lost)")]


def test_agents_lost_and_gone_offline(site: Site) -> None:
    picture = FleetPicture(site)
    picture.on_visualization("agv01", vis(1.0, 1.0))
    picture.on_path(AgentPath(serial="agv01", t=0.0, points=(1.0, 1.0, 5.0, 5.0)))
    picture.on_token("agv01", True)
    picture.on_token("agv01", True)
    assert kinds(picture) == [("agent_online", "info", "agv01 online")]
    picture.on_token("agv01", False)
    frame = picture.frame(1, 0.1)
    assert [(e.kind, e.level) for e in frame.events] == [("agent_lost", "warn")]
    assert frame.agvs[0].status == "lost" and frame.agvs[0].path is None
    assert frame.kpis["agents_online"] == 0.0
    picture.on_token("agv01", True)
    picture.on_connection("agv01", build_connection(
        HEADERS.header("agvfleet", "agv01", Subtopic.CONNECTION, T0), ConnectionState.OFFLINE))
    picture.on_token("agv01", False)
    assert kinds(picture, 2, 0.2) == [("agent_online", "info", "agv01 online"),
                                      ("agent_offline", "info", "agv01 went offline")]


def test_a_rejected_order_is_one_event(site: Site) -> None:
    picture = FleetPicture(site)
    refused = Error(error_type="orderError", error_description="node n9 is in a wall",
                    error_level=ErrorLevel.WARNING)
    picture.on_state("agv01", state(errors=(refused,)))
    picture.on_state("agv01", state(errors=(refused,)))
    assert kinds(picture) == [
        ("order_rejected", "warn", "agv01 rejected order -: node n9 is in a wall")]
    picture.on_state("agv01", state())
    picture.on_state("agv01", state(errors=(refused,)))   # again after it was cleared
    assert [k for k, _l, _t in kinds(picture, 1, 0.1)] == ["order_rejected"]


def test_yields_from_the_holding_info(site: Site) -> None:
    picture = FleetPicture(site)
    holding = (Info(info_type="holding", info_description="zone Z1 held by agv02",
                    info_level=InfoLevel.INFO),)
    picture.on_state("agv01", state(info=holding))
    picture.on_state("agv01", state(info=holding))
    assert kinds(picture) == [("yield", "info", "agv01 holds: zone Z1 held by agv02")]


def test_people_pallets_and_contacts_of_the_world(site: Site) -> None:
    picture = FleetPicture(site)
    picture.on_world(SimWorld(tick=3, t=0.3, person_ids=("person-0", "person-1"),
                              person_xy=(1.0, 2.0, 3.0, 4.0), person_radius=(0.3, 0.25),
                              pallet_ids=("pallet-0",), pallet_rects=(5.0, 5.0, 6.0, 6.5),
                              contacts=("agv_person agv01 person-1 3.00 4.00",)))
    frame = picture.frame(3, 0.3)
    assert [(p.id, p.x, p.y, p.radius) for p in frame.people] == [
        ("person-0", 1.0, 2.0, 0.3), ("person-1", 3.0, 4.0, 0.25)]
    assert [(p.id, p.x0, p.y0, p.x1, p.y1) for p in frame.pallets] == [
        ("pallet-0", 5.0, 5.0, 6.0, 6.5)]
    assert [(e.kind, e.level, e.text, e.agv_id) for e in frame.events] == [
        ("collision", "error", "agv01 hit person-1 (agv_person) at (3.00, 4.00) m", "agv01")]
    assert frame.kpis["collisions"] == 1.0
    pallets = frame.pallets
    picture.on_world(SimWorld(tick=4, t=0.4, pallet_ids=("pallet-0",),
                              pallet_rects=(5.0, 5.0, 6.0, 6.5)))
    later = picture.frame(4, 0.4)
    assert later.pallets is pallets and later.people == ()   # unchanged pallets: one tuple


def test_a_job_at_an_unknown_station_is_not_drawn(site: Site) -> None:
    picture = FleetPicture(site)
    spec = JobSpec(pickup="nowhere", dropoff=site.stations[1].name, load=Load(mass_kg=1.0))
    picture.on_job(JobStatus.from_job(Job.new("job-000009", spec, at=0.0)))
    frame = picture.frame(0, 0.0)
    assert frame.jobs == () and frame.kpis["queue_length"] == 1.0


@pytest.mark.parametrize(("fields", "message"), [
    ({"person_ids": ["person-0"], "person_xy": [1.0], "person_radius": [0.3]},
     "1 people need 2P xy and P radius values, got 1 and 1"),
    ({"pallet_ids": ["pallet-0"], "pallet_rects": [0.0, 0.0, 1.0]},
     "1 pallets need 4M rect values, got 3"),
    ({"person_ids": ["a/b"], "person_xy": [1.0, 2.0], "person_radius": [0.3]}, "person_ids"),
    ({"person_ids": ["p"], "person_xy": [1.0, 2.0], "person_radius": [-0.3]}, "person_radius"),
])
def test_a_bad_world_message_is_refused_with_what_is_wrong(fields: dict[str, object],
                                                           message: str) -> None:
    payload = json.dumps({"tick": 1, "t": 0.1, **fields})
    with pytest.raises(ProtocolError, match="SimWorld") as caught:
        SimWorld.from_json(payload)
    assert message in str(caught.value)


def test_the_world_nodes_message_round_trips(site: Site) -> None:
    world = World(site, agvs=["agv01"])
    result = world.reset(1)
    for _ in range(50):
        result = world.step({"agv01": (0.5, 0.0)})
    message = SimWorld.from_json(world_message(result).to_json())
    picture = FleetPicture(site)
    picture.on_world(message)
    people = picture.frame(result.tick, result.t).people
    assert [(p.id, p.x, p.y) for p in people] == [
        (pid, float(x), float(y)) for pid, (x, y) in zip(result.state.person_ids,
                                                         result.state.person_xy, strict=True)]
