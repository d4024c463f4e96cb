"""Network faults between real processes: a partitioned agent, a partitioned dispatcher, a
slow link. Each process reaches the router through its own loopback :class:`TcpProxy`
(cut = partition, heal, latency), so the faults are those of a broken or slow link, not of a
stopped process.

In the simulator an agent's vehicle is in the world process and its commands go through the
router too: a partitioned agent's vehicle gets no command and stops once the router has
dropped the agent (its 2 s lease), as a real AGV's drive stops when its controller goes
silent. Latency on every link is added the way a real site has it: the dispatcher's and
each agent's link to the fleet are slow, while each agent reaches its vehicle on a session
of its own (``agent --vehicle-connect``) that is not: on a real AGV the agent and its drive
share a computer, and 200 ms between them would be a broken vehicle, not a slow network.
"""

from __future__ import annotations

import itertools
import json
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from agvfleet.netfault import TcpProxy, router_address
from fleet.runtime.simwire import SimObservation, obs_key
from fleet.transport import subscribe_json
from tests.integration.fleet import SITE, Fleet, JobWatch, client, start_fleet, submit
from tests.integration.procs import ProcessPool
from tests.integration.test_runtime_outside_faults import DRIVE_S, LOSS_BOUND_S, States

_AGENTS = ("agv01", "agv02")
# How far (m) a vehicle may still roll once its agent is dropped: its stopping distance.
_STOPPING_M = 1.0


class Poses:
    """The simulated vehicle's poses (x, y in m) by wall time, from the world's observations."""

    def __init__(self, session: zenoh.Session, serial: str, *, site: str = SITE) -> None:
        self._lock = threading.Lock()
        self.seen: list[tuple[float, float, float]] = []
        self._sub = subscribe_json(session, obs_key(site, serial), SimObservation,
                                   self._on_obs, name="test")

    def _on_obs(self, key: str, obs: SimObservation) -> None:
        with self._lock:
            self.seen.append((time.monotonic(), obs.pose[0], obs.pose[1]))

    def travelled(self, start: float, end: float) -> float:
        """Path length (m) between wall times ``start`` and ``end`` (monotonic s)."""
        with self._lock:
            points = [(x, y) for t, x, y in self.seen if start <= t <= end]
        return sum(((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5
                   for (x0, y0), (x1, y1) in itertools.pairwise(points))

    def max_x(self, start: float, end: float) -> float:
        """The easternmost x (m) between wall times ``start`` and ``end`` (monotonic s)."""
        with self._lock:
            return max((x for t, x, _ in self.seen if start <= t <= end), default=-1.0)

    def close(self) -> None:
        self._sub.undeclare()


@pytest.fixture
def proxies(endpoint: str) -> Iterator[dict[str, TcpProxy]]:
    """One proxy to the test's router for each agent, the dispatcher and the world."""
    made = {name: TcpProxy(router_address(endpoint))
            for name in (*_AGENTS, "dispatcher", "world")}
    try:
        yield made
    finally:
        for proxy in made.values():
            proxy.close()


def _fleet(procs: ProcessPool, endpoint: str, tmp_path: Path,
           proxies: dict[str, TcpProxy], *agent_args: str) -> Fleet:
    return start_fleet(procs, endpoint, tmp_path, agents=_AGENTS, speedup=5.0,
                       connect={name: p.endpoint for name, p in proxies.items()},
                       report=tmp_path / "kpis.json", agent_args=agent_args)


def _agv_contacts(fleet: Fleet, tmp_path: Path) -> int:
    """Stop the world and count the contacts between AGVs in the KPIs it writes as it stops.

    Contacts with walls are not counted here: in real time on a busy machine the world steps
    on while an agent's period is late, which no network fault causes."""
    assert fleet.world is not None
    fleet.world.signal(signal.SIGTERM)
    assert fleet.world.popen.wait(60) == 0, fleet.world.describe()
    kpis: dict[str, Any] = json.loads((tmp_path / "kpis.json").read_text(encoding="utf-8"))
    return int(kpis["collisions_by_kind"]["agv_agv"])


def _job_under_way(session: zenoh.Session, jobs: JobWatch, procs: ProcessPool,
                   state: str) -> tuple[str, str]:
    """Submit RS1 -> P1-feed and wait until it is in ``state``; the job and its AGV."""
    job = submit(session, "RS1", "P1-feed")
    status = jobs.wait(job, {state}, timeout_s=2 * DRIVE_S, procs=procs)
    assert status.assigned_agv is not None
    return job, status.assigned_agv


def _partitioned(fleet: Fleet, proxy: TcpProxy, seconds: float, *,
                 serial: str) -> tuple[int, float, float]:
    """Cut ``proxy`` for ``seconds``, waiting meanwhile for the dispatcher to lose ``serial``;
    the dispatcher log's length before the cut, when it was lost and when healed (monotonic
    s)."""
    mark = len(fleet.dispatcher.log_text())
    cut_at = time.monotonic()
    proxy.cut()
    try:
        fleet.dispatcher.wait_for_log(rf"agent {serial} lost", timeout_s=LOSS_BOUND_S + 2.0,
                                      start=mark)
        lost_at = time.monotonic()
        time.sleep(max(0.0, seconds - (lost_at - cut_at)))
    finally:
        proxy.heal()
    return mark, lost_at, time.monotonic()


# the 60 s partition runs with the slow tests (pytest -m slow): it adds a minute of waiting
@pytest.mark.parametrize("seconds", [10.0, pytest.param(60.0, marks=pytest.mark.slow)])
def test_an_agent_partitioned_before_its_pick_is_replaced_and_the_job_done_once(
    procs: ProcessPool, endpoint: str, tmp_path: Path, proxies: dict[str, TcpProxy],
    seconds: float,
) -> None:
    fleet = _fleet(procs, endpoint, tmp_path, proxies)
    with client(endpoint) as session, JobWatch(session) as jobs:
        job, victim = _job_under_way(session, jobs, procs, "TO_PICKUP")
        other = next(s for s in _AGENTS if s != victim)
        watched, poses = States(session, victim), Poses(session, victim)
        mark, lost_at, healed_at = _partitioned(fleet, proxies[victim], seconds, serial=victim)
        back = len(watched.seen)
        fleet.dispatcher.wait_for_log(rf"{victim} resynchronised", timeout_s=DRIVE_S,
                                      start=mark)
        done = jobs.wait(job, {"DONE"}, timeout_s=3 * DRIVE_S, procs=procs)
        states = [s.value for s in jobs.states(job)]
        after = watched.seen[back:]
        watched.close()
        poses.close()
    # while cut off, the vehicle stood still after its stopping distance
    assert poses.travelled(lost_at + 1.0, healed_at) < _STOPPING_M
    assert done.assigned_agv == other, states
    assert states.count("PICKING") == 1, states
    assert not any(s.loads for s in after), "the partitioned AGV picked its old job's load"
    assert _agv_contacts(fleet, tmp_path) == 0


def test_a_partition_that_heals_in_the_middle_of_a_pick_leaves_one_truth(
    procs: ProcessPool, endpoint: str, tmp_path: Path, proxies: dict[str, TcpProxy],
) -> None:
    fleet = _fleet(procs, endpoint, tmp_path, proxies)
    with client(endpoint) as session, JobWatch(session) as jobs:
        job, victim = _job_under_way(session, jobs, procs, "PICKING")
        mark, _, _ = _partitioned(fleet, proxies[victim], 5.0, serial=victim)
        # lost with the load maybe on board: neither requeued nor guessed, but held
        assert "RECOVERY" in [s.value for s in jobs.states(job)]
        fleet.dispatcher.wait_for_log(rf"{victim} resynchronised \(reports order {job}-1\)",
                                      timeout_s=DRIVE_S, start=mark)
        fleet.dispatcher.wait_for_log(rf"{job} resumes on {victim}", timeout_s=5.0,
                                      start=mark)
        done = jobs.wait(job, {"DONE"}, timeout_s=3 * DRIVE_S, procs=procs)
        seen = jobs.history[job]
    states = [s.state.value for s in seen]
    # the AGV that came back finished its own pick and delivered: the one truth of both
    assert done.assigned_agv == victim, states
    assert {s.assigned_agv for s in seen if s.assigned_agv is not None} == {victim}, states
    assert states.count("PICKING") == 1, states
    assert _agv_contacts(fleet, tmp_path) == 0


def test_a_dispatcher_partitioned_from_everyone_finds_the_fleet_as_it_left_it(
    procs: ProcessPool, endpoint: str, tmp_path: Path, proxies: dict[str, TcpProxy],
) -> None:
    fleet = _fleet(procs, endpoint, tmp_path, proxies)
    with client(endpoint) as session, JobWatch(session) as jobs:
        job, victim = _job_under_way(session, jobs, procs, "TO_PICKUP")
        watched, poses = States(session, victim), Poses(session, victim)
        mark = len(fleet.dispatcher.log_text())
        cut_at = time.monotonic()
        proxies["dispatcher"].cut()
        time.sleep(10.0)
        proxies["dispatcher"].heal()
        healed_at = time.monotonic()
        during = list(watched.seen)
        done = jobs.wait(job, {"DONE"}, timeout_s=3 * DRIVE_S, procs=procs)
        states = [s.value for s in jobs.states(job)]
        watched.close()
        poses.close()
        log = fleet.dispatcher.log_text()[mark:]
    assert _agv_contacts(fleet, tmp_path) == 0
    # the agent drove on along the base it had been given, and only that
    assert poses.travelled(cut_at, healed_at) > 1.0
    assert during and {s.order_id for s in during} == {f"{job}-1"}
    # the dispatcher knew that it was the one cut off: nobody lost, nothing requeued
    assert "lost" not in log, log
    assert done.assigned_agv == victim
    assert states.count("PICKING") == 1 and "QUEUED" not in states[1:], states


# a bound for the two drives 200 ms late on a busy 2-core box, s
@pytest.mark.timeout(600)
def test_200_ms_on_every_link_of_the_fleet_is_slow_not_lost(
    procs: ProcessPool, endpoint: str, tmp_path: Path, proxies: dict[str, TcpProxy],
) -> None:
    # the dispatcher's link and each agent's link to the fleet 200 ms late, each way; the
    # agents reach their vehicles directly
    for name in ("dispatcher", *_AGENTS):
        proxies[name].latency_s = 0.2
    fleet = _fleet(procs, endpoint, tmp_path, proxies, "--vehicle-connect", endpoint)
    with client(endpoint) as session, JobWatch(session) as jobs:
        mark = len(fleet.dispatcher.log_text())
        first = submit(session, "RS1", "P1-feed")
        second = submit(session, "RS3", "CUT-in")
        for job in (first, second):
            jobs.wait(job, {"DONE"}, timeout_s=4 * DRIVE_S, procs=procs)
        picks = {job: [s.value for s in jobs.states(job)].count("PICKING")
                 for job in (first, second)}
        log = fleet.dispatcher.log_text()[mark:]
    assert _agv_contacts(fleet, tmp_path) == 0
    assert picks == {first: 1, second: 1}
    assert "lost" not in log and "RECOVERY" not in log, log


_LONG_LANE = Path(__file__).parent / "data" / "long-lane.yaml"
_LANE_WEST_M = 40.0     # where the long-lane site's one-lane aisle begins, x in m


def test_without_its_dispatcher_an_agent_enters_no_zone_it_holds_no_lease_for(
    procs: ProcessPool, endpoint: str, tmp_path: Path, proxies: dict[str, TcpProxy],
) -> None:
    fleet = start_fleet(procs, endpoint, tmp_path, agents=("a",), speedup=5.0,
                        connect={"dispatcher": proxies["dispatcher"].endpoint},
                        report=tmp_path / "kpis.json", site=str(_LONG_LANE))
    site = "long-lane"
    with client(endpoint) as session, JobWatch(session, site=site) as jobs:
        job = submit(session, "W", "E", site=site)
        jobs.wait(job, {"TO_PICKUP"}, timeout_s=DRIVE_S, procs=procs)
        poses = Poses(session, "a", site=site)
        # the order is on board, the aisle's lease not asked for yet (it is 37 m away)
        proxies["dispatcher"].cut()
        cut_at = time.monotonic()
        time.sleep(20.0)        # 100 site s: time enough to reach the aisle and wait there
        held_at = time.monotonic()
        proxies["dispatcher"].heal()
        done = jobs.wait(job, {"DONE"}, timeout_s=3 * DRIVE_S, procs=procs)
        poses.close()
    east, radius = poses.max_x(cut_at, held_at), 0.5
    # it drove its order towards the aisle and stopped before it, not in it
    assert 20.0 < east < _LANE_WEST_M - radius, east
    assert poses.max_x(held_at, time.monotonic()) > _LANE_WEST_M
    assert done.state.value == "DONE"
    assert _agv_contacts(fleet, tmp_path) == 0
