"""The SQLite job store: write-ahead transitions, recovery after SIGKILL, duplicates, bad files."""

from __future__ import annotations

import os
import selectors
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from fleet.dispatch.store import APPLICATION_ID, SCHEMA_VERSION, Durability, JobStore
from fleet.errors import (
    IllegalTransitionError,
    JobRejected,
    RejectCode,
    StoreError,
    UnknownJobError,
)
from fleet.jobs import TERMINAL_STATES, JobState, Load
from tests.fleet.jobhelpers import PATH_TO, spec, step_args

S = JobState
REPO = Path(__file__).resolve().parents[3]


@pytest.fixture
def store(tmp_path: Path) -> Iterator[JobStore]:
    with JobStore(tmp_path / "jobs.db") as s:
        yield s


def drive(store: JobStore, job_id: str, state: JobState, *, start: float = 1.0) -> None:
    """Bring a stored QUEUED job to ``state`` by legal steps."""
    for i, to in enumerate(PATH_TO[state]):
        store.transition(job_id, to, at=start + i, **step_args(store.get(job_id), to))


def test_submit_stores_a_queued_job_and_its_event(store: JobStore) -> None:
    sub = store.submit(spec(1), at=3.0)
    assert not sub.duplicate
    assert sub.job.id == "job-000001" and sub.job.state is S.QUEUED
    assert store.get("job-000001") == sub.job
    [event] = store.events("job-000001")
    assert (event.from_state, event.to_state, event.at, event.reason) == (None, S.QUEUED, 3.0,
                                                                          "submitted")
    assert store.submit(spec(2), at=4.0).job.id == "job-000002"


def test_file_is_in_wal_mode_with_version_and_application_id(tmp_path: Path) -> None:
    path = tmp_path / "jobs.db"
    JobStore(path).close()
    with sqlite3.connect(path) as db:
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    db.close()
    with pytest.raises(ValueError, match="'fast' is not a valid Durability"):
        JobStore(path, durability="fast")
    JobStore(path, durability=Durability.NORMAL).close()


def test_duplicate_client_id_is_stored_once(store: JobStore) -> None:
    first = store.submit(spec(7), at=1.0)
    store.transition(first.job.id, S.ASSIGNED, at=2.0, agv="agv-1")
    again = store.submit(spec(7), at=5.0)
    assert again.duplicate and again.job.id == first.job.id
    assert again.job.state is S.ASSIGNED, "the duplicate reply shows the job as it is now"
    assert len(store.jobs()) == 1 and len(store.events()) == 2
    with pytest.raises(JobRejected) as info:
        store.submit(spec(7, priority=9), at=6.0)
    assert info.value.code is RejectCode.CLIENT_ID_CONFLICT and first.job.id in info.value.reason
    # no client id: no idempotency, two jobs
    assert store.submit(spec(client_id=None), at=7.0).job.id != store.submit(
        spec(client_id=None), at=7.0).job.id
    assert len(store.jobs()) == 3 and store.find_client_id("client-7") == again.job


def test_transition_writes_state_and_event_in_one_commit(store: JobStore) -> None:
    job_id = store.submit(spec(), at=0.0).job.id
    drive(store, job_id, S.DONE)
    job = store.get(job_id)
    assert job.state is S.DONE and job.version == 6 and job.assigned_agv == "agv-1"
    assert [e.to_state for e in store.events(job_id)] == [S.QUEUED, *PATH_TO[S.DONE]]
    seqs = [e.seq for e in store.events(job_id)]
    assert seqs == sorted(seqs) and len(set(seqs)) == 7
    assert store.verify() == []


def test_illegal_or_unknown_transition_writes_nothing(store: JobStore) -> None:
    job_id = store.submit(spec(), at=0.0).job.id
    drive(store, job_id, S.PICKING)
    before, events = store.get(job_id), store.events()
    with pytest.raises(IllegalTransitionError, match=r"PICKING -> QUEUED"):
        store.transition(job_id, S.QUEUED, at=9.0)
    with pytest.raises(IllegalTransitionError, match="needs a reason"):
        store.transition(job_id, S.RECOVERY, at=9.0)
    with pytest.raises(UnknownJobError, match="no job 'job-999999'"):
        store.transition("job-999999", S.ASSIGNED, at=9.0, agv="agv-1")
    with pytest.raises(UnknownJobError):
        store.get("job-999999")
    assert store.get(job_id) == before and store.events() == events


def test_transitions_check_the_stored_state_not_the_callers_copy(tmp_path: Path) -> None:
    path = tmp_path / "jobs.db"
    with JobStore(path) as a, JobStore(path) as b:
        job_id = a.submit(spec(), at=0.0).job.id
        stale = b.get(job_id)
        drive(a, job_id, S.PICKING)
        assert stale.state is S.QUEUED
        with pytest.raises(IllegalTransitionError, match="PICKING -> ASSIGNED"):
            b.transition(job_id, S.ASSIGNED, at=10.0, agv="agv-2")
        assert b.get(job_id).state is S.PICKING


def test_queries_a_dispatcher_uses(store: JobStore) -> None:
    states = [S.QUEUED, S.ASSIGNED, S.TO_PICKUP, S.TO_DROPOFF, S.DONE, S.RECOVERY, S.CANCELLED]
    ids = {}
    for n, state in enumerate(states):
        ids[state] = store.submit(spec(n), at=0.0).job.id
        drive(store, ids[state], state)
    assert [j.state for j in store.open_jobs()] == [s for s in states if s not in TERMINAL_STATES]
    assert [j.id for j in store.by_state(S.TO_PICKUP)] == [ids[S.TO_PICKUP]]
    assert {j.id for j in store.jobs([S.DONE, S.CANCELLED])} == {ids[S.DONE], ids[S.CANCELLED]}
    on_agv1 = {j.id for j in store.by_agv("agv-1")}
    assert on_agv1 == {ids[s] for s in (S.ASSIGNED, S.TO_PICKUP, S.TO_DROPOFF, S.RECOVERY)}
    assert ids[S.DONE] in {j.id for j in store.by_agv("agv-1", open_only=False)}
    assert store.by_agv("agv-9") == []
    assert store.counts() == dict.fromkeys(states, 1)
    last = store.events()[-1].seq
    store.transition(ids[S.QUEUED], S.CANCELLED, at=50.0, reason="operator")
    [new] = store.events(after_seq=last)
    assert (new.job_id, new.to_state, new.reason) == (ids[S.QUEUED], S.CANCELLED, "operator")


def test_reopened_store_recovers_every_job_and_event(tmp_path: Path) -> None:
    path = tmp_path / "jobs.db"
    with JobStore(path) as first:
        for n, state in enumerate(PATH_TO):
            drive(first, first.submit(spec(n), at=0.0).job.id, state)
        jobs, events = first.jobs(), first.events()
    with JobStore(path) as again:
        assert again.jobs() == jobs and again.events() == events
        assert {j.state for j in again.open_jobs()} == set(PATH_TO) - TERMINAL_STATES
        assert again.verify() == []
        # ids keep counting after a restart
        assert again.submit(spec(99), at=100.0).job.id == f"job-{len(jobs) + 1:06d}"


def test_advance_to_catches_up_recording_every_step(store: JobStore) -> None:
    job_id = store.submit(spec(), at=0.0).job.id
    drive(store, job_id, S.TO_PICKUP)
    job = store.advance_to(job_id, S.TO_DROPOFF, at=30.0, reason="resync from agv state")
    assert job.state is S.TO_DROPOFF and job.assigned_agv == "agv-1"
    tail = store.events(job_id)[-2:]
    assert [(e.from_state, e.to_state, e.at) for e in tail] == [
        (S.TO_PICKUP, S.PICKING, 30.0), (S.PICKING, S.TO_DROPOFF, 30.0)]
    assert store.advance_to(job_id, S.TO_DROPOFF, at=31.0) == job
    with pytest.raises(IllegalTransitionError, match="cannot be reached forwards"):
        store.advance_to(job_id, S.TO_PICKUP, at=31.0)
    fresh = store.submit(spec(2), at=0.0).job.id
    with pytest.raises(IllegalTransitionError, match="needs an agv"):
        store.advance_to(fresh, S.TO_PICKUP, at=1.0)
    assert store.get(fresh).version == 0, "a failed catch-up writes none of its steps"
    assert store.verify() == []


# ------------------------------------------------------------------ bad files
def test_garbage_file_is_a_store_error_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "notes.db"
    path.write_bytes(b"this is not a database, just some text\n" * 200)
    with pytest.raises(StoreError, match="not a usable SQLite database") as info:
        JobStore(path)
    assert info.value.path == str(path) and str(path) in str(info.value)
    assert path.read_bytes().startswith(b"this is not"), "the file was changed"


def test_foreign_sqlite_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "crm.db"
    with sqlite3.connect(path) as db:
        db.execute("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)")
    db.close()
    with pytest.raises(StoreError, match=r"not an agvfleet job store .*tables: customers"):
        JobStore(path)


def test_newer_or_unknown_schema_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "jobs.db"
    JobStore(path).close()
    with sqlite3.connect(path) as db:
        db.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    db.close()
    with pytest.raises(StoreError, match=f"schema version {SCHEMA_VERSION + 1} is newer"):
        JobStore(path)
    with sqlite3.connect(path) as db:
        db.execute("PRAGMA user_version=0")
    db.close()
    with pytest.raises(StoreError, match="unknown schema version 0"):
        JobStore(path)


def test_damaged_pages_are_detected(tmp_path: Path) -> None:
    path = tmp_path / "jobs.db"
    with JobStore(path) as s:
        for n in range(300):
            s.submit(spec(n), at=float(n))
    data = bytearray(path.read_bytes())
    assert len(data) > 4 * 4096
    data[3 * 4096:3 * 4096 + 300] = b"\xff" * 300  # scribble over one b-tree page
    path.write_bytes(bytes(data))
    with pytest.raises(StoreError, match="corrupt"):
        JobStore(path)


def test_bad_paths_and_closed_store(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="is not a regular file"):
        JobStore(tmp_path)
    with pytest.raises(StoreError, match="does not exist"):
        JobStore(tmp_path / "missing" / "jobs.db")
    (tmp_path / "empty.db").write_bytes(b"")
    with JobStore(tmp_path / "empty.db") as s:  # an empty file is a new store
        assert s.jobs() == []
    s.close()
    with pytest.raises(StoreError, match="closed"):
        s.get("job-000001")


def test_memory_store_works_without_a_file() -> None:
    with JobStore(":memory:") as s:
        job_id = s.submit(spec(), at=0.0).job.id
        drive(s, job_id, S.DONE)
        assert s.verify() == [] and s.path == ":memory:"


# ------------------------------------------------------------------- threads
def test_threads_share_one_store(tmp_path: Path) -> None:
    with JobStore(tmp_path / "jobs.db", durability="normal") as s:
        errors: list[BaseException] = []

        def work(k: int) -> None:
            try:
                for i in range(25):
                    job_id = s.submit(spec(1000 * k + i), at=0.0).job.id
                    drive(s, job_id, S.DONE if i % 2 else S.RECOVERY)
            except BaseException as exc:  # handed to the main thread
                errors.append(exc)

        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        assert not errors and not any(t.is_alive() for t in threads)
        jobs = s.jobs()
        assert len(jobs) == 100 and len({j.id for j in jobs}) == 100
        assert s.counts() == {S.DONE: 4 * 12, S.RECOVERY: 4 * 13}
        assert s.verify() == []


# ------------------------------------------------------- recovery after SIGKILL
WRITER = """
import sys
from fleet.jobs import JobSpec, JobState, Load
from fleet.dispatch.store import JobStore
from tests.fleet.jobhelpers import PATH_TO, step_args
path, rnd, durability = sys.argv[1], int(sys.argv[2]), sys.argv[3]
store = JobStore(path, durability=durability)
cycle = [JobState.DONE, JobState.RECOVERY, JobState.CANCELLED, JobState.TO_DROPOFF]
t = 1000.0 * rnd
for i in range(100000):
    spec = JobSpec(client_id=f"r{rnd}-{i}", pickup="roll-store", dropoff=f"press-{i % 4}",
                   priority=i % 7, load=Load(mass_kg=500.0 + i % 300))
    job = store.submit(spec, at=t).job
    print("job", job.id, 0, flush=True)
    for to in PATH_TO[cycle[i % 4]]:
        t += 0.5
        job = store.transition(job.id, to, at=t, **step_args(job, to))
        print("job", job.id, job.version, flush=True)
"""


def _run_and_kill(path: Path, rnd: int, durability: str, lines: int,
                  delay_s: float) -> dict[str, int]:
    """Run the writer, SIGKILL it ``delay_s`` after its ``lines``-th acknowledged commit;
    return what it acknowledged."""
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(rnd), durability],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    acked: dict[str, int] = {}
    assert proc.stdout is not None
    selector = selectors.DefaultSelector()
    selector.register(proc.stdout, selectors.EVENT_READ)
    try:
        for _ in range(lines):
            if not selector.select(timeout=60):
                pytest.fail("the writer stopped writing")
            line = proc.stdout.readline()
            if not line:
                assert proc.stderr is not None
                pytest.fail(f"the writer died: {proc.stderr.read()}")
            _, job_id, version = line.split()
            acked[job_id] = int(version)
        # a random pause, so that the kill is not tied to the moment after a print
        time.sleep(delay_s)
    finally:
        # killed while it keeps writing: the kill lands anywhere in a transaction
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        selector.close()
        proc.stdout.close()
        if proc.stderr is not None:
            proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    return acked


@pytest.mark.parametrize("durability", ["full", "normal"])
def test_store_survives_sigkill_of_its_writer(tmp_path: Path, durability: str) -> None:
    path = tmp_path / "jobs.db"
    rng = np.random.default_rng(4)
    acked: dict[str, int] = {}
    for rnd in range(5):
        acked |= _run_and_kill(path, rnd, durability, lines=int(rng.integers(60, 200)),
                               delay_s=float(rng.uniform(0.0, 0.004)))
        with JobStore(path) as s:
            assert s.verify() == [], "a torn transaction: job and events disagree"
            stored = {j.id: j for j in s.jobs()}
            for job_id, version in acked.items():
                # committed before it was acknowledged; may have gone one commit further
                assert job_id in stored, f"{job_id} was acknowledged and is lost"
                assert stored[job_id].version >= version
            assert len(s.events()) == sum(j.version + 1 for j in stored.values())
            # what a restarted dispatcher resumes: every open job with its whole history;
            # a job whose load may be on board is among them
            rec = s.recover()
            open_ids = {j.id for j in rec.open_jobs}
            assert open_ids == {j.id for j in stored.values() if j.is_open}
            assert all(j.id in open_ids for j in stored.values() if j.state is S.RECOVERY)
            assert all(len(rec.events[j.id]) == j.version + 1 for j in rec.open_jobs)
            assert rec.last_seq == s.events()[-1].seq
            assert len({j.client_id for j in stored.values()}) == len(stored)
    # the store goes on working where the killed writers left it
    with JobStore(path) as s:
        n = len(s.jobs())
        assert s.submit(spec(client_id="after"), at=1e6).job.id == f"job-{n + 1:06d}"
        assert s.submit(spec(client_id="r0-0", dropoff="press-0", priority=0,
                             load=Load(mass_kg=500.0), deadline=None),
                        at=1e6).duplicate
