"""The zenoh bridge of ``agvfleet viewer`` (``FleetBridge``) on a real router, fed by a test
session that publishes what a fleet would: its frames follow the world's clock or the wall
clock, and the stream ends when it should."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Mapping
from datetime import UTC, datetime

import pytest
import zenoh

from fleet.protocol import HeaderCounter, Subtopic, agv_position, agv_topic, build_visualization
from fleet.protocol.vda5050 import Velocity
from fleet.runtime.simwire import SimClock, SimWorld, clock_key, kpis_key, world_key
from fleet.site import Site, load_site
from fleet.telemetry.frames import SiteView, TelemetryFrame
from fleet.transport import serve_bytes, undeclare, wait_until
from fleet.viewer.bridge import BridgeConfig, FleetBridge
from tests.integration.fleet import SITE, client
from tests.integration.procs import ProcessPool

JSON = zenoh.Encoding.APPLICATION_JSON
HEADERS = HeaderCounter()
T0 = datetime(2024, 1, 1, tzinfo=UTC)
BOUND_S = 20.0


class Stream:
    """A bridge's frames, collected on a thread of their own."""

    def __init__(self, bridge: FleetBridge) -> None:
        self.bridge = bridge
        self.stop = threading.Event()
        self.items: list[SiteView | TelemetryFrame] = []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        for item in self.bridge.frames(self.stop):
            with self._cond:
                self.items.append(item)
                self._cond.notify_all()

    def wait_for(self, test: Callable[[list[SiteView | TelemetryFrame]], bool]) -> None:
        with self._cond:
            met = self._cond.wait_for(lambda: test(self.items), BOUND_S)
            assert met, f"not within {BOUND_S} s; got {len(self.items)} items"

    def join(self) -> list[TelemetryFrame]:
        self._thread.join(BOUND_S)
        assert not self._thread.is_alive(), "the stream did not end"
        assert isinstance(self.items[0], SiteView)
        return [f for f in self.items[1:] if isinstance(f, TelemetryFrame)]


@pytest.fixture(scope="module")
def site() -> Site:
    return load_site(SITE)


@pytest.fixture
def sessions(procs: ProcessPool, endpoint: str) -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """(the fleet's session, the bridge's), both on one router."""
    procs.start_router(endpoint)
    with client(endpoint) as fleet, client(endpoint) as viewer:
        yield fleet, viewer


def put(session: zenoh.Session, key: str, payload: bytes) -> None:
    session.put(key, payload, encoding=JSON, congestion_control=zenoh.CongestionControl.BLOCK)


def put_pose(session: zenoh.Session, bridge: FleetBridge, x: float, y: float) -> None:
    """agv01's visualization, once the bridge has taken it in."""
    header = HEADERS.header("agvfleet", "agv01", Subtopic.VISUALIZATION, T0)
    vis = build_visualization(header, position=agv_position(x, y, 0.0, SITE),
                              velocity=Velocity(vx=0.0, vy=0.0, omega=0.0))
    put(session, agv_topic("agvfleet", "agv01", Subtopic.VISUALIZATION), vis.to_json())

    def heard() -> bool:
        pose = bridge.picture.last_pose("agv01")
        return pose is not None and pose[:2] == (x, y)

    wait_until(heard, timeout_s=BOUND_S, what="the bridge hears the visualization")


def put_clock(session: zenoh.Session, tick: int) -> None:
    clock = SimClock(tick=tick, t=0.1 * tick, next_t=0.1 * (tick + 1), dt=0.1, mode="lockstep")
    put(session, clock_key(SITE), clock.to_json())


def test_frames_follow_the_worlds_clock_and_end_with_its_kpis(
        sessions: tuple[zenoh.Session, zenoh.Session], site: Site) -> None:
    fleet, viewer = sessions
    bridge = FleetBridge(viewer, site, BridgeConfig(clock="sim"))
    stream = Stream(bridge)
    stream.wait_for(lambda items: len(items) == 1)            # subscribed, site view out
    # as in lockstep: the world's clock k (and its world message), then the agents' poses k
    for tick in range(4):
        put_clock(fleet, tick)
        # frame k - 1 is made once clock k is heard: wait for it before moving on
        stream.wait_for(lambda items, k=tick: len(items) == 1 + k)
        if tick == 2:
            world = SimWorld(tick=tick, t=0.2, person_ids=("person-0",), person_xy=(3.0, 4.0),
                             person_radius=(0.3,))
            put(fleet, world_key(SITE), world.to_json())
        put_pose(fleet, bridge, 10.0 + tick, 5.0)
    put(fleet, kpis_key(SITE), b"{}")
    frames = stream.join()
    assert [f.tick for f in frames] == [0, 1, 2, 3]
    assert [f.t for f in frames] == [0.0, 0.1, 0.2, 0.30000000000000004]
    # each tick's frame shows the pose published after that tick's clock
    assert [(f.agvs[0].x, f.agvs[0].y) for f in frames] == [
        (10.0, 5.0), (11.0, 5.0), (12.0, 5.0), (13.0, 5.0)]
    # the world's message of tick 2 comes on a key of its own: in frame 2 or, overtaken by
    # clock 3, in frame 3; never before it was published
    assert frames[0].people == frames[1].people == ()
    assert [p.id for p in frames[3].people] == ["person-0"]
    assert bridge.ended == "the world's run is over (it published its KPIs)"


def test_a_world_clock_that_goes_back_ends_the_stream(
        sessions: tuple[zenoh.Session, zenoh.Session], site: Site) -> None:
    fleet, viewer = sessions
    bridge = FleetBridge(viewer, site, BridgeConfig(clock="sim"))
    stream = Stream(bridge)
    stream.wait_for(lambda items: len(items) == 1)
    for tick in (0, 1, 2, 2):
        put_clock(fleet, tick)
    stream.wait_for(lambda items: len(items) == 3)
    put_clock(fleet, 0)
    frames = stream.join()
    assert [f.tick for f in frames] == [0, 1, 2]
    assert bridge.ended == "the world's clock went back from tick 2 to 0 (a new run)"


def test_wall_clock_frames_and_an_agent_lost(
        sessions: tuple[zenoh.Session, zenoh.Session], site: Site) -> None:
    fleet, viewer = sessions
    bridge = FleetBridge(viewer, site, BridgeConfig(clock="wall", period_s=0.05,
                                                    duration_s=60.0))
    token = fleet.liveliness().declare_token(agv_topic("agvfleet", "agv01", Subtopic.CONNECTION))
    stream = Stream(bridge)
    stream.wait_for(lambda items: len(items) >= 1)
    put_pose(fleet, bridge, 7.0, 8.0)
    stream.wait_for(lambda items: any(
        isinstance(f, TelemetryFrame) and f.agvs and f.agvs[0].x == 7.0 for f in items))
    undeclare(token)
    stream.wait_for(lambda items: any(
        isinstance(f, TelemetryFrame) and f.agvs and f.agvs[0].status == "lost"
        for f in items))
    stream.stop.set()
    frames = stream.join()
    ticks = [f.tick for f in frames]
    assert ticks == sorted(set(ticks)) and ticks[0] == 0
    assert all(f.t == pytest.approx(0.05 * f.tick) for f in frames)
    events = [(e.kind, e.text) for f in frames for e in f.events]
    assert events == [("agent_online", "agv01 online"),
                      ("agent_lost", "agv01 lost (its connection token is gone)")]
    assert bridge.ended == "stopped"


def test_wall_clock_frames_end_after_the_duration(
        sessions: tuple[zenoh.Session, zenoh.Session], site: Site) -> None:
    _fleet, viewer = sessions
    bridge = FleetBridge(viewer, site, BridgeConfig(clock="wall", period_s=0.05,
                                                    duration_s=0.5))
    frames = Stream(bridge).join()
    assert frames[-1].t - frames[0].t == pytest.approx(0.5)
    assert bridge.ended == "0.5 s of site time recorded"


def test_auto_clock_takes_the_worlds_if_one_answers(
        sessions: tuple[zenoh.Session, zenoh.Session], site: Site) -> None:
    fleet, viewer = sessions
    # no world: the wall clock, after the probe
    alone = FleetBridge(viewer, site, BridgeConfig(probe_s=0.3, duration_s=0.2))
    Stream(alone).join()
    assert alone.ended == "0.2 s of site time recorded"

    def answer(key: str, payload: bytes, parameters: Mapping[str, str]) -> bytes:
        return SimClock(tick=0, t=0.0, next_t=0.1, dt=0.1, mode="lockstep").to_json()

    queryable = serve_bytes(fleet, clock_key(SITE), answer, name="test world")
    try:
        bridge = FleetBridge(viewer, site, BridgeConfig(probe_s=BOUND_S))
        stream = Stream(bridge)
        stream.wait_for(lambda items: len(items) == 1)
        for tick in range(3):
            put_clock(fleet, tick)
        # clocks and KPIs come on keys of their own, in any order: the KPIs once tick 2 is in
        stream.wait_for(lambda items: len(items) == 3)
        put(fleet, kpis_key(SITE), b"{}")
        assert [f.tick for f in stream.join()] == [0, 1, 2]
    finally:
        queryable.undeclare()
