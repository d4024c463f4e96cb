"""A whole fleet of real processes for the runtime's integration tests, and ways to watch it.

    fleet = start_fleet(procs, endpoint, tmp_path, agents=("agv01", "agv02"))
    with client(endpoint) as session, JobWatch(session) as jobs:
        job_id = submit(session, "RS3", "CUT-in")
        jobs.wait(job_id, {"TO_PICKUP"}, timeout_s=30)

Every wait is bounded; a process that dies fails the wait with its log (see ``procs``).
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

import zenoh

from agvfleet.launch import AGVFLEET
from fleet.jobs import JobState
from fleet.protocol import JobStatus, JobSubmit, JobSubmitReply, jobs_status_pattern
from fleet.protocol import jobs_submit_key as submit_key
from fleet.transport import (
    JsonSubscriber,
    make_config,
    open_session,
    query_json,
    subscribe_json,
    wait_for_router,
)
from tests.integration.procs import ManagedProcess, ProcessPool

__all__ = ["SITE", "Fleet", "JobWatch", "agvfleet", "client", "start_fleet", "submit"]

SITE = "printing-factory"
# Bound on a node becoming ready, s: interpreter start, imports, numba caches, on 2 busy cores.
READY_S = 120.0


def agvfleet(procs: ProcessPool, name: str, *args: str, ready: str | None = None,
             ready_timeout_s: float = READY_S) -> ManagedProcess:
    """Start ``agvfleet ARGS`` (the console command, not ``-m agvfleet.cli``: see AGVFLEET)."""
    return procs.start(name, [*AGVFLEET, *args], ready=ready, ready_timeout_s=ready_timeout_s)


@dataclass
class Fleet:
    """The processes of one fleet and where its store is."""

    procs: ProcessPool
    endpoint: str
    store: Path
    agvs: int
    dispatcher: ManagedProcess
    agents: dict[str, ManagedProcess]
    world: ManagedProcess | None = None
    extra: list[ManagedProcess] = field(default_factory=list)
    # where a process connects when not to the router itself (a proxy), by process name
    connect: Mapping[str, str] = field(default_factory=dict)
    site: str = SITE   # a bundled site's name or a site file

    def endpoint_of(self, name: str) -> str:
        """The endpoint process ``name`` ("dispatcher", "world", an agent's serial) uses."""
        return self.connect.get(name, self.endpoint)

    def start_dispatcher(self) -> ManagedProcess:
        """(Re)start the dispatcher on the fleet's store, once it is ready."""
        self.dispatcher = agvfleet(
            self.procs, "dispatcher", "dispatcher", self.site, "--clock", "sim", "--store",
            str(self.store), "--agvs", str(self.agvs), "--connect",
            self.endpoint_of("dispatcher"),
            ready=r"ready: dispatcher", ready_timeout_s=READY_S)
        return self.dispatcher


def start_fleet(procs: ProcessPool, endpoint: str, tmp_path: Path, *,
                agents: tuple[str, ...] = ("agv01", "agv02"), mode: str = "realtime",
                speedup: float = 10.0, releases: bool = False, duration: float = 3600.0,
                seed: int = 1, world: bool = True,
                connect: Mapping[str, str] | None = None,
                report: Path | None = None, site: str = SITE,
                agent_args: Sequence[str] = ()) -> Fleet:
    """Router, dispatcher (sim clock), agents and world, each once ready; ``connect`` names
    the processes that reach the router another way (through a proxy) and that way; the
    world writes its KPIs to ``report`` as it stops; ``agent_args`` go to every agent."""
    procs.start_router(endpoint)
    fleet = Fleet(procs, endpoint, tmp_path / "jobs.db", len(agents),
                  dispatcher=None,  # type: ignore[arg-type]
                  agents={}, connect=dict(connect or {}), site=site)
    fleet.start_dispatcher()
    started = {s: agvfleet(procs, f"agent-{s}", "agent", "--serial", s, "--site", site,
                           "--agvs", str(len(agents)), "--connect", fleet.endpoint_of(s),
                           *agent_args)
               for s in agents}
    for process in started.values():
        process.wait_for_log(r"ready: agent", timeout_s=READY_S)
    fleet.agents = started
    if world:
        args = ["world", site, "--agvs", str(len(agents)), "--seed", str(seed), "--mode",
                mode, "--speedup", str(speedup), "--duration", str(duration),
                "--connect", fleet.endpoint_of("world")]
        if not releases:
            args.append("--no-releases")
        if report is not None:
            args += ["--report", str(report)]
        fleet.world = agvfleet(procs, "world", *args, ready=r"ready: world")
    return fleet


@contextlib.contextmanager
def client(endpoint: str) -> Iterator[zenoh.Session]:
    """A test's own zenoh session, connected."""
    with open_session(make_config(connect=[endpoint], connect_timeout_s=10.0),
                      name="test") as session:
        wait_for_router(session, timeout_s=10.0)
        yield session


def submit(session: zenoh.Session, pickup: str, dropoff: str, *, mass_kg: float = 500.0,
           client_id: str | None = None, site: str = SITE) -> str:
    """Submit a job through the job API of ``site``; its id."""
    request = JobSubmit.model_validate({"pickup": pickup, "dropoff": dropoff,
                                        "client_id": client_id,
                                        "load": {"mass_kg": mass_kg, "type": "pallet"}})
    reply = query_json(session, submit_key(site), JobSubmitReply, request=request.to_json(),
                       timeout_s=10.0, service="the dispatcher")
    assert reply.job_id is not None, reply.error
    return reply.job_id


class JobWatch:
    """Every job state the dispatcher of ``site`` publishes, in order of arrival."""

    def __init__(self, session: zenoh.Session, *, site: str = SITE) -> None:
        self._session = session
        self._site = site
        self._cond = threading.Condition()
        self.history: dict[str, list[JobStatus]] = {}
        self._sub: JsonSubscriber[JobStatus] | None = None

    def __enter__(self) -> JobWatch:
        self._sub = subscribe_json(self._session, jobs_status_pattern(self._site), JobStatus,
                                   self._on_job, name="test")
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._sub is not None:
            self._sub.undeclare()

    def _on_job(self, key: str, job: JobStatus) -> None:
        with self._cond:
            self.history.setdefault(job.id, []).append(job)
            self._cond.notify_all()

    def latest(self, job_id: str) -> JobStatus | None:
        with self._cond:
            seen = self.history.get(job_id)
            return seen[-1] if seen else None

    def wait(self, job_id: str, states: set[str], *, timeout_s: float,
             procs: ProcessPool | None = None) -> JobStatus:
        """Wait until the job's latest state is one of ``states``; AssertionError (with the
        processes' logs) when the bound runs out."""
        def reached() -> bool:
            seen = self.history.get(job_id, [])
            return bool(seen) and seen[-1].state.value in states

        with self._cond:
            if self._cond.wait_for(reached, timeout_s):
                return self.history[job_id][-1]
            got = [j.state.value for j in self.history.get(job_id, [])]
        logs = "" if procs is None else "\n" + procs.report()
        raise AssertionError(f"{job_id} did not reach {sorted(states)} within {timeout_s:g} s; "
                             f"it went {got}{logs}")

    def wait_seen(self, job_id: str, state: str, *, after: int, timeout_s: float,
                  procs: ProcessPool | None = None) -> JobStatus:
        """Wait until the job has been in ``state`` at some point after its ``after``-th
        published state (it may have moved on since)."""
        def hit() -> JobStatus | None:
            seen = self.history.get(job_id, [])[after:]
            return next((j for j in seen if j.state.value == state), None)

        with self._cond:
            found = self._cond.wait_for(hit, timeout_s)
            if found is not None:
                return found
            got = [j.state.value for j in self.history.get(job_id, [])[after:]]
        logs = "" if procs is None else "\n" + procs.report()
        raise AssertionError(f"{job_id} was not {state} within {timeout_s:g} s; "
                             f"it went {got}{logs}")

    def states(self, job_id: str) -> list[JobState]:
        with self._cond:
            return [j.state for j in self.history.get(job_id, [])]
