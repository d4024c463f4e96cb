"""The durable job store: one SQLite file in WAL mode, written ahead of every action.

Every submission and transition is one SQLite transaction that writes both
the job's new current state (``jobs``) and an event row (``events``: job id,
from, to, time, agv, reason). The method returns only after COMMIT, so a
caller that acts on the returned job (sends an order, replies to a client)
acts on something already on disk. A store opened on an existing file has
every committed job and event: nothing is cached in the process.

Durability. The journal is a write-ahead log (WAL): readers never block the
writer, and a process killed at any point leaves either the whole
transaction or none of it. ``synchronous`` decides what survives a power cut
or an OS crash (a killed process loses nothing committed in either mode):
- ``Durability.FULL`` (the default, for the dispatcher service): the WAL is
  fsynced at every commit, so a committed transition survives a power cut.
  The dispatcher sends orders to real vehicles after each commit; losing the
  last ASSIGNED record on a power cut could hand one load to two AGVs, which
  is worth one fsync (about a millisecond on an SSD) per transition.
- ``Durability.NORMAL`` (for simulations and tests that make many jobs): no
  fsync per commit; a power cut may lose the last commits but never corrupts
  the file. A simulated shift is re-run, not recovered.
``":memory:"`` opens a private in-memory store (no file, no WAL) for
throw-away runs.

Schema. ``PRAGMA application_id`` marks the file as an agvfleet job store and
``PRAGMA user_version`` holds the schema version. An empty file becomes a new
store; a file of another application, of a newer schema, or one that fails
SQLite's ``quick_check`` raises :class:`~fleet.errors.StoreError` naming the
file, and is left untouched.

Threads. One connection, shared by every thread, guarded by a re-entrant
lock that each public method holds for its whole transaction: the zenoh
service may call the store from its callback threads directly. Calls are
short (one transaction); a caller must not hold the store across a blocking
wait. Across processes, SQLite's own locking serialises writers
(``BEGIN IMMEDIATE``, with a busy timeout), and each transition re-reads the
job inside its transaction, so two writers cannot both move the same job.

One dispatcher per store. Readers (reports, tests, an operator's look) may open a store
beside a running dispatcher, but two dispatchers on one store would both assign and send
orders. The dispatcher holds a :class:`StoreLock` on the store while it runs: an exclusive
``flock`` on ``{store}.lock``, which names its holder (pid, host, since when). A second
dispatcher is refused with :class:`StoreLockedError` naming that holder, or, as a standby,
waits for the lock. The kernel drops the lock when its process ends however it ends
(SIGKILL included), so a killed dispatcher never blocks its restart; the file left behind
is only a note. ``flock`` is local to one host: the store and its lock belong on a local
disk, not a network share.

Example::

    with JobStore(tmp_path / "jobs.db") as store:
        sub = store.submit(JobSpec(client_id="erp-17", pickup="rolls", dropoff="press-1",
                                   load=Load(mass_kg=900)), at=0.0)
        store.transition(sub.job.id, JobState.ASSIGNED, at=1.0, agv="agv-3")
"""

from __future__ import annotations

import fcntl
import itertools
import json
import os
import socket
import sqlite3
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path
from types import MappingProxyType, TracebackType
from typing import Final

from pydantic import ValidationError

from fleet.errors import (
    IllegalTransitionError,
    JobRejected,
    RejectCode,
    StoreError,
    UnknownJobError,
)
from fleet.jobs import (
    OPEN_STATES,
    Job,
    JobEvent,
    JobSpec,
    JobState,
    apply_transition,
    forward_path,
)

__all__ = [
    "APPLICATION_ID",
    "SCHEMA_VERSION",
    "Durability",
    "JobStore",
    "Recovery",
    "StoreLock",
    "StoreLockedError",
    "Submission",
]

APPLICATION_ID: Final = 0x41475646  # "AGVF"
SCHEMA_VERSION: Final = 2

_SCHEMA: Final = """
CREATE TABLE jobs (
    seq          INTEGER PRIMARY KEY AUTOINCREMENT,
    id           TEXT NOT NULL UNIQUE,
    client_id    TEXT UNIQUE,
    state        TEXT NOT NULL,
    assigned_agv TEXT,
    version      INTEGER NOT NULL,
    updated_at   REAL NOT NULL,
    body         TEXT NOT NULL            -- the Job as JSON (pydantic)
);
CREATE INDEX jobs_by_state ON jobs(state);
CREATE INDEX jobs_by_agv ON jobs(assigned_agv);
CREATE TABLE events (
    seq        INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id     TEXT NOT NULL REFERENCES jobs(id),
    from_state TEXT,                      -- NULL for the submission
    to_state   TEXT NOT NULL,
    at         REAL NOT NULL,
    agv        TEXT,
    reason     TEXT,
    actor      TEXT                       -- who decided it (an operator), NULL for the dispatcher
);
CREATE INDEX events_by_job ON events(job_id, seq);
"""
_TABLES: Final = frozenset({"jobs", "events"})
# how many parsed jobs a store keeps by their JSON (JobStore._parse)
_PARSED_JOBS: Final = 512
_OPEN_SQL: Final = "(" + ",".join(f"'{s.value}'" for s in sorted(OPEN_STATES)) + ")"


class StoreLockedError(StoreError):
    """Another process holds the store's lock: ``holder`` says who (pid, host, since)."""

    def __init__(self, path: str | Path, holder: str) -> None:
        self.holder = holder
        super().__init__(path, f"held by another dispatcher ({holder}); one dispatcher per "
                               "store: stop that one, or start this one with --standby")


class StoreLock:
    """The exclusive claim of one dispatcher on a store file (see the module docstring).

    ``owner`` is written into the lock file with the pid, host and time, for whoever is
    refused. Use it as a context manager (:meth:`acquire` without waiting), or call
    :meth:`acquire` and :meth:`release`.
    """

    def __init__(self, store_path: str | Path, *, owner: str = "dispatcher") -> None:
        self.store = Path(store_path)
        self.path = Path(f"{store_path}.lock")
        self.owner = owner
        self._fd: int | None = None

    def holder(self) -> str:
        """What the lock file says of its holder ('unknown' if it says nothing)."""
        try:
            text = self.path.read_text(encoding="utf-8", errors="replace").strip()
        except OSError:
            return "unknown"
        return text.splitlines()[0][:200] if text else "unknown"

    def _try(self, fd: int) -> bool:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        return True

    def acquire(self, *, wait: bool = False, poll_s: float = 0.5,
                on_wait: Callable[[str], None] | None = None,
                stop: Callable[[], bool] | None = None) -> bool:
        """Take the lock; raise :class:`StoreLockedError` naming the holder if another has it.

        With ``wait``, wait for it instead (a standby): ``on_wait(holder)`` is called once,
        the lock is tried every ``poll_s`` s, and ``stop()`` true gives up (returns False).
        """
        store = self.store
        if not self.path.parent.is_dir():
            raise StoreError(store, f"folder {self.path.parent} does not exist")
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise StoreError(store, f"cannot open its lock file {self.path}: {exc}") from exc
        told = False
        while not self._try(fd):
            if not wait:
                holder = self.holder()
                os.close(fd)
                raise StoreLockedError(store, holder)
            if not told and on_wait is not None:
                on_wait(self.holder())
            told = True
            if stop is not None and stop():
                os.close(fd)
                return False
            time.sleep(poll_s)
        since = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        note = f"{self.owner} pid {os.getpid()} on {socket.gethostname()} since {since}\n"
        os.ftruncate(fd, 0)
        os.pwrite(fd, note.encode(), 0)
        self._fd = fd
        return True

    def release(self) -> None:
        """Give the lock up (the file stays: it is only a note). Idempotent."""
        if self._fd is not None:
            with_fd, self._fd = self._fd, None
            os.ftruncate(with_fd, 0)
            fcntl.flock(with_fd, fcntl.LOCK_UN)
            os.close(with_fd)

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def __enter__(self) -> StoreLock:
        self.acquire()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()


class Durability(StrEnum):
    """What a commit survives: see the module docstring."""

    FULL = "full"
    NORMAL = "normal"


@dataclass(frozen=True)
class Recovery:
    """What a restarted dispatcher resumes from: every open job and its history."""

    open_jobs: tuple[Job, ...]
    events: Mapping[str, tuple[JobEvent, ...]]   # job id -> its events, in commit order
    last_seq: int                                # the newest event's seq (0 if none)


@dataclass(frozen=True, slots=True)
class Submission:
    """The stored job, and whether it was already there under the same client_id."""

    job: Job
    duplicate: bool


class JobStore:
    """Jobs and their events in one SQLite file; see the module docstring.

    Args:
        path: the store file (made if missing or empty), or ``":memory:"``.
        durability: FULL (fsync per commit) or NORMAL.
        id_prefix: job ids are ``f"{id_prefix}{n:06d}"``, n counting from 1 in
            submission order, so one run's ids are the same every time.
        busy_timeout_s: how long to wait for another process's write lock.
    """

    def __init__(self, path: str | Path, *, durability: Durability | str = Durability.FULL,
                 id_prefix: str = "job-", busy_timeout_s: float = 5.0) -> None:
        self._memory = str(path) == ":memory:"
        self._path = str(path) if self._memory else str(Path(path))
        self._durability = Durability(durability)
        self._prefix = id_prefix
        self._lock = threading.RLock()
        # the jobs last parsed, by their stored JSON: a dispatcher reads an open job on
        # every state of its AGV, and the body changes only with a transition. A Job is
        # frozen and changed only by copy (fleet.jobs), so one object may be handed out
        # again; cleared when full
        self._parsed: dict[str, Job] = {}
        if not self._memory:
            where = Path(self._path)
            if where.exists() and not where.is_file():
                raise StoreError(self._path, "is not a regular file")
            if not where.parent.is_dir():
                raise StoreError(self._path, f"folder {where.parent} does not exist")
        try:
            self._db: sqlite3.Connection | None = sqlite3.connect(
                self._path, isolation_level=None, check_same_thread=False,
                timeout=busy_timeout_s)
        except sqlite3.Error as exc:
            raise StoreError(self._path, f"cannot open: {exc}") from exc
        try:
            self._set_up()
        except StoreError:
            self._close_quietly()
            raise
        except sqlite3.DatabaseError as exc:
            self._close_quietly()
            raise StoreError(self._path, f"not a usable SQLite database ({exc})") from exc

    # ------------------------------------------------------------------ set-up
    def _set_up(self) -> None:
        db = self._conn
        app_id, version, tables = self._identity()
        if app_id == 0 and version == 0 and not tables:
            self._create()
            app_id, version, tables = self._identity()
        if app_id != APPLICATION_ID:
            listed = ", ".join(sorted(tables)) or "none"
            raise StoreError(self._path, f"not an agvfleet job store (application_id "
                             f"{app_id:#x}, tables: {listed})")
        if version > SCHEMA_VERSION:
            raise StoreError(self._path, f"schema version {version} is newer than this "
                             f"agvfleet supports ({SCHEMA_VERSION}); upgrade agvfleet")
        if version == 1 and tables >= _TABLES:
            self._upgrade_from_1()
            app_id, version, tables = self._identity()
        if version != SCHEMA_VERSION or not tables >= _TABLES:
            raise StoreError(self._path, f"unknown schema version {version} "
                             f"(tables: {', '.join(sorted(tables)) or 'none'})")
        problems = [row[0] for row in db.execute("PRAGMA quick_check")]
        if problems != ["ok"]:
            raise StoreError(self._path, "corrupt: " + "; ".join(problems[:5]))
        if not self._memory:
            mode = db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StoreError(self._path, f"cannot switch to WAL mode (got {mode!r})")
        db.execute(f"PRAGMA synchronous={self._durability.value.upper()}")
        db.execute("PRAGMA foreign_keys=ON")

    def _identity(self) -> tuple[int, int, set[str]]:
        db = self._conn
        app_id = int(db.execute("PRAGMA application_id").fetchone()[0])
        version = int(db.execute("PRAGMA user_version").fetchone()[0])
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")
                  if not str(r[0]).startswith("sqlite_")}
        return app_id, version, tables

    def _create(self) -> None:
        db = self._conn
        if not self._memory:
            # set before the first table: WAL cannot be entered inside a transaction
            db.execute("PRAGMA journal_mode=WAL")
        db.execute("BEGIN IMMEDIATE")
        try:
            # another process may have made it between our look and our lock
            app_id, _, tables = self._identity()
            if app_id == 0 and not tables:
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        db.execute(statement)
                db.execute(f"PRAGMA application_id={APPLICATION_ID}")
                db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise

    def _upgrade_from_1(self) -> None:
        """Schema 1 -> 2: events gain ``actor`` (NULL for every event before), and each job's
        priority goes from the old 0..1000 scale, on which a site's priority p was 10 p, to
        the one scale 0..10 (p; an old priority over 100 becomes 10)."""
        db = self._conn
        db.execute("BEGIN IMMEDIATE")
        try:
            # another process may have upgraded it between our look and our lock
            if int(db.execute("PRAGMA user_version").fetchone()[0]) == 1:
                db.execute("ALTER TABLE events ADD COLUMN actor TEXT")
                rows = db.execute("SELECT id, body FROM jobs").fetchall()
                for job_id, body in rows:
                    data = json.loads(body)
                    old = data.get("priority")
                    if isinstance(old, int | float) and old > 0:
                        data["priority"] = min(10, round(old / 10))
                        db.execute("UPDATE jobs SET body = ? WHERE id = ?",
                                   (json.dumps(data, separators=(",", ":")), job_id))
                db.execute("PRAGMA user_version=2")
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise

    # --------------------------------------------------------------- plumbing
    @property
    def path(self) -> str:
        """The store file (or ``":memory:"``)."""
        return self._path

    @property
    def _conn(self) -> sqlite3.Connection:
        if self._db is None:
            raise StoreError(self._path, "the store is closed")
        return self._db

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction under the lock: committed on success, rolled back on error."""
        with self._lock:
            db = self._conn
            try:
                db.execute("BEGIN IMMEDIATE")
            except sqlite3.Error as exc:
                raise StoreError(self._path, f"cannot start a write: {exc}") from exc
            try:
                yield db
            except BaseException:
                db.execute("ROLLBACK")
                raise
            try:
                db.execute("COMMIT")
            except sqlite3.Error as exc:
                if db.in_transaction:
                    db.execute("ROLLBACK")
                raise StoreError(self._path, f"commit failed, nothing written: {exc}") from exc

    def _parse(self, body: str, where: str) -> Job:
        job = self._parsed.get(body)
        if job is not None:
            return job
        try:
            job = Job.model_validate_json(body)
        except ValidationError as exc:
            raise StoreError(self._path, f"{where} is unreadable: {exc}") from exc
        if len(self._parsed) >= _PARSED_JOBS:
            self._parsed.clear()
        self._parsed[body] = job
        return job

    def _load(self, db: sqlite3.Connection, job_id: str) -> Job:
        row = db.execute("SELECT body FROM jobs WHERE id = ?", (job_id,)).fetchone()
        if row is None:
            raise UnknownJobError(job_id, self._path)
        return self._parse(row[0], f"job {job_id!r}")

    def _query(self, sql: str, args: tuple[object, ...] = ()) -> list[Job]:
        with self._lock:
            try:
                rows = self._conn.execute(sql, args).fetchall()
            except sqlite3.DatabaseError as exc:
                raise StoreError(self._path, f"read failed: {exc}") from exc
        return [self._parse(r[0], f"job {r[1]!r}") for r in rows]

    @staticmethod
    def _insert_event(db: sqlite3.Connection, event: JobEvent) -> JobEvent:
        cursor = db.execute(
            "INSERT INTO events (job_id, from_state, to_state, at, agv, reason, actor) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (event.job_id, None if event.from_state is None else event.from_state.value,
             event.to_state.value, event.at, event.agv, event.reason, event.actor))
        seq = cursor.lastrowid
        assert seq is not None
        return JobEvent(event.job_id, event.from_state, event.to_state, event.at, event.agv,
                        event.reason, seq, event.actor)

    @staticmethod
    def _save(db: sqlite3.Connection, job: Job) -> None:
        db.execute("UPDATE jobs SET state = ?, assigned_agv = ?, version = ?, updated_at = ?, "
                   "body = ? WHERE id = ?",
                   (job.state.value, job.assigned_agv, job.version, job.updated_at,
                    job.model_dump_json(), job.id))

    # ----------------------------------------------------------------- writes
    def submit(self, spec: JobSpec, *, at: float) -> Submission:
        """Store a new QUEUED job at time ``at`` (s), once per ``client_id``.

        A spec whose ``client_id`` is already stored returns that job with
        ``duplicate=True`` (nothing written) if the contents match, and raises
        :class:`JobRejected` (``client_id_conflict``) if they differ.
        """
        spec = spec.spec()
        with self._write() as db:
            if spec.client_id is not None:
                row = db.execute("SELECT body, id FROM jobs WHERE client_id = ?",
                                 (spec.client_id,)).fetchone()
                if row is not None:
                    existing = self._parse(row[0], f"job {row[1]!r}")
                    if existing.spec() != spec:
                        raise JobRejected(RejectCode.CLIENT_ID_CONFLICT,
                                          f"client_id {spec.client_id!r} is job {existing.id} "
                                          "with other contents")
                    return Submission(existing, duplicate=True)
            seq = int(db.execute("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs").fetchone()[0])
            job = Job.new(f"{self._prefix}{seq:06d}", spec, at=at)
            db.execute("INSERT INTO jobs (seq, id, client_id, state, assigned_agv, version, "
                       "updated_at, body) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                       (seq, job.id, job.client_id, job.state.value, None, job.version,
                        job.updated_at, job.model_dump_json()))
            self._insert_event(db, JobEvent(job.id, None, JobState.QUEUED, job.created_at,
                                            reason="submitted"))
        return Submission(job, duplicate=False)

    def transition(self, job_id: str, to: JobState, *, at: float, agv: str | None = None,
                   reason: str | None = None, actor: str | None = None) -> Job:
        """Move a job to ``to`` at ``at`` (s) and return it, after the commit; ``actor``
        (who decided it) is recorded with the event.

        The rules are :func:`fleet.jobs.apply_transition`'s, checked against
        the stored state (never the caller's copy). Raises
        :class:`IllegalTransitionError` or :class:`UnknownJobError` with
        nothing written.
        """
        with self._write() as db:
            job, event = apply_transition(self._load(db, job_id), JobState(to), at=at, agv=agv,
                                          reason=reason, actor=actor)
            self._save(db, job)
            self._insert_event(db, event)
        return job

    def advance_to(self, job_id: str, to: JobState, *, at: float, agv: str | None = None,
                   reason: str | None = None) -> Job:
        """Step a job forwards to ``to`` through every intermediate state, in one commit.

        For catching up with a vehicle that got ahead of the store (after a
        dispatcher restart the agent's state shows the pick finished): each
        step is recorded as its own event, at time ``at``, with ``reason``.
        ``agv`` is needed only if the path passes through ASSIGNED. A job
        already in ``to`` is returned unchanged. Raises
        :class:`IllegalTransitionError` if ``to`` is not ahead of the job.
        """
        with self._write() as db:
            job = self._load(db, job_id)
            try:
                steps = forward_path(job.state, JobState(to))
            except ValueError as exc:
                raise IllegalTransitionError(job.id, job.state, to, str(exc)) from exc
            for step in steps:
                job, event = apply_transition(
                    job, step, at=at, agv=agv if step is JobState.ASSIGNED else None,
                    reason=reason)
                self._insert_event(db, event)
            if steps:
                self._save(db, job)
        return job

    def load_taken(self, job_id: str, agv: str, *, at: float, reason: str) -> Job:
        """The job's load was picked by ``agv`` on an attempt the job no longer runs (an AGV
        that came back after its job went to another): in one commit, the job is assigned to
        ``agv`` again if it is not yet picked up (the load is there, not at the pickup),
        stepped to PICKING, and sent to RECOVERY with ``reason``, each step an event at
        ``at`` (s). A job already picked up (by another AGV too) goes to RECOVERY as it is;
        one in RECOVERY is returned unchanged. Raises :class:`IllegalTransitionError` for a
        job that is over.
        """
        with self._write() as db:
            job = self._load(db, job_id)
            if job.state is JobState.RECOVERY:
                return job
            if not job.is_open:
                raise IllegalTransitionError(job.id, job.state, JobState.RECOVERY,
                                             "the job is over")
            steps: list[tuple[JobState, str | None]] = []
            if job.state in (JobState.QUEUED, JobState.ASSIGNED, JobState.TO_PICKUP):
                if job.assigned_agv != agv:
                    steps.append((JobState.ASSIGNED, agv))
                    steps += [(s, None) for s in forward_path(JobState.ASSIGNED,
                                                              JobState.PICKING)]
                else:
                    steps += [(s, None) for s in forward_path(job.state, JobState.PICKING)]
            steps.append((JobState.RECOVERY, None))
            for step, who in steps:
                job, event = apply_transition(job, step, at=at, agv=who, reason=reason)
                self._insert_event(db, event)
            self._save(db, job)
        return job

    # ------------------------------------------------------------------ reads
    def get(self, job_id: str) -> Job:
        """The job with this id; raises :class:`UnknownJobError`."""
        with self._lock:
            return self._load(self._conn, job_id)

    def find_client_id(self, client_id: str) -> Job | None:
        """The job submitted with this client_id, if any."""
        jobs = self._query("SELECT body, id FROM jobs WHERE client_id = ?", (client_id,))
        return jobs[0] if jobs else None

    def jobs(self, states: Iterable[JobState] | None = None) -> list[Job]:
        """Every job (or those in ``states``), in submission order."""
        if states is None:
            return self._query("SELECT body, id FROM jobs ORDER BY seq")
        wanted = sorted({JobState(s).value for s in states})
        marks = ",".join("?" * len(wanted))
        return self._query(f"SELECT body, id FROM jobs WHERE state IN ({marks}) ORDER BY seq",
                           tuple(wanted))

    def open_jobs(self) -> list[Job]:
        """Jobs not DONE, FAILED or CANCELLED (RECOVERY included), in submission order:
        what a restarted dispatcher resumes."""
        return self._query(f"SELECT body, id FROM jobs WHERE state IN {_OPEN_SQL} ORDER BY seq")

    def by_state(self, state: JobState) -> list[Job]:
        """Jobs in one state, in submission order."""
        return self.jobs((state,))

    def by_agv(self, agv: str, *, open_only: bool = True) -> list[Job]:
        """Jobs assigned to ``agv`` (open ones only, unless told), in submission order."""
        extra = f" AND state IN {_OPEN_SQL}" if open_only else ""
        return self._query(f"SELECT body, id FROM jobs WHERE assigned_agv = ?{extra} "
                           "ORDER BY seq", (agv,))

    def events(self, job_id: str | None = None, *, after_seq: int = 0) -> list[JobEvent]:
        """Events of one job (or of all jobs) with ``seq > after_seq``, in commit order."""
        if job_id is None:
            return self._events("seq > ?", (after_seq,))
        return self._events("seq > ? AND job_id = ?", (after_seq, job_id))

    def _events(self, where: str, args: tuple[object, ...]) -> list[JobEvent]:
        sql = ("SELECT seq, job_id, from_state, to_state, at, agv, reason, actor FROM events "
               f"WHERE {where} ORDER BY seq")
        with self._lock:
            try:
                rows = self._conn.execute(sql, args).fetchall()
            except sqlite3.DatabaseError as exc:
                raise StoreError(self._path, f"read failed: {exc}") from exc
        try:
            return [JobEvent(job_id=j, from_state=None if f is None else JobState(f),
                             to_state=JobState(t), at=float(a), agv=g, reason=r, seq=int(q),
                             actor=w)
                    for q, j, f, t, a, g, r, w in rows]
        except ValueError as exc:
            raise StoreError(self._path, f"an event row is unreadable: {exc}") from exc

    def recover(self) -> Recovery:
        """Every open job (RECOVERY included) with its events, read as one snapshot."""
        with self._lock:
            db = self._conn
            db.execute("BEGIN")  # one read transaction: no commit lands between the reads
            try:
                jobs = self.open_jobs()
                events = self._events(f"job_id IN (SELECT id FROM jobs WHERE state IN "
                                      f"{_OPEN_SQL})", ())
                last = int(db.execute("SELECT COALESCE(MAX(seq), 0) FROM events").fetchone()[0])
            finally:
                db.execute("COMMIT")
        by_job: dict[str, list[JobEvent]] = {j.id: [] for j in jobs}
        for event in events:
            by_job[event.job_id].append(event)
        return Recovery(tuple(jobs), MappingProxyType({k: tuple(v) for k, v in by_job.items()}),
                        last)

    def counts(self) -> dict[JobState, int]:
        """How many jobs are in each state (states with none are left out)."""
        with self._lock:
            rows = self._conn.execute("SELECT state, COUNT(*) FROM jobs GROUP BY state")
            return {JobState(s): int(n) for s, n in rows}

    def verify(self) -> list[str]:
        """Cross-checks of jobs against events; an empty list when consistent.

        Each job's events must start with its submission, chain (each one's
        from is the previous one's to), end in the job's state, and number its
        ``version`` + 1.
        """
        problems: list[str] = []
        by_job: dict[str, list[JobEvent]] = {}
        for event in self.events():
            by_job.setdefault(event.job_id, []).append(event)
        for job in self.jobs():
            chain = by_job.pop(job.id, [])
            if not chain or chain[0].from_state is not None:
                problems.append(f"{job.id}: no submission event")
                continue
            for prev, nxt in itertools.pairwise(chain):
                if nxt.from_state != prev.to_state:
                    problems.append(f"{job.id}: event {nxt.seq} starts from {nxt.from_state}, "
                                    f"previous ended in {prev.to_state}")
            if chain[-1].to_state != job.state:
                problems.append(f"{job.id}: state {job.state} but last event says "
                                f"{chain[-1].to_state}")
            if len(chain) != job.version + 1:
                problems.append(f"{job.id}: version {job.version} but {len(chain)} events")
        problems += [f"{job_id}: events of a job that is not stored" for job_id in by_job]
        return problems

    # ---------------------------------------------------------------- closing
    def close(self) -> None:
        """Close the file; later calls raise :class:`StoreError`. Idempotent."""
        with self._lock:
            self._close_quietly()

    def _close_quietly(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None

    def __enter__(self) -> JobStore:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"JobStore({self._path!r}, durability={self._durability.value!r})"
