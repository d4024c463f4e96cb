"""The store against a plain in-memory model: random submissions, transitions and reopens."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from fleet.dispatch.store import Durability, JobStore
from fleet.errors import IllegalTransitionError
from fleet.jobs import OPEN_STATES, Job, JobState, apply_transition
from tests.fleet.jobhelpers import spec


class StoreMachine(RuleBasedStateMachine):
    """Every write goes to the store and to a dict; after any step (and after a
    reopen) the store holds exactly what the dict does."""

    def __init__(self) -> None:
        super().__init__()
        self.folder = Path(tempfile.mkdtemp(prefix="jobstore-"))
        self.path = self.folder / "jobs.db"
        self.store = JobStore(self.path, durability=Durability.NORMAL)
        self.model: dict[str, Job] = {}
        self.n_events = 0
        self.clock = 0.0

    def teardown(self) -> None:
        self.store.close()
        shutil.rmtree(self.folder, ignore_errors=True)

    @rule(client=st.integers(0, 6))
    def submit(self, client: int) -> None:
        self.clock += 1.0
        sub = self.store.submit(spec(client), at=self.clock)
        known = {j.client_id: j for j in self.model.values()}
        assert sub.duplicate == (f"client-{client}" in known)
        if not sub.duplicate:
            self.model[sub.job.id] = sub.job
            self.n_events += 1
        assert sub.job == self.model[sub.job.id]

    @precondition(lambda self: bool(self.model))
    @rule(pick=st.integers(0, 50), to=st.sampled_from(list(JobState)),
          agv=st.sampled_from(["agv-1", "agv-2", None]))
    def move(self, pick: int, to: JobState, agv: str | None) -> None:
        job_id = sorted(self.model)[pick % len(self.model)]
        self.clock += 0.5
        try:
            expected, _ = apply_transition(self.model[job_id], to, at=self.clock, agv=agv,
                                           reason="random")
        except IllegalTransitionError:
            expected = None
        try:
            got = self.store.transition(job_id, to, at=self.clock, agv=agv, reason="random")
        except IllegalTransitionError:
            assert expected is None, "the store refused what the model allows"
            return
        assert got == expected
        self.model[job_id] = got
        self.n_events += 1

    @rule()
    def reopen(self) -> None:
        self.store.close()
        self.store = JobStore(self.path, durability=Durability.NORMAL)

    @invariant()
    def store_equals_model(self) -> None:
        assert {j.id: j for j in self.store.jobs()} == self.model
        assert len(self.store.events()) == self.n_events

    @invariant()
    def recovery_lists_the_open_jobs(self) -> None:
        rec = self.store.recover()
        assert [j.id for j in rec.open_jobs] == sorted(
            k for k, j in self.model.items() if j.state in OPEN_STATES)
        for job in rec.open_jobs:
            assert rec.events[job.id][-1].to_state is job.state
            assert len(rec.events[job.id]) == job.version + 1


StoreMachine.TestCase.settings = settings(max_examples=25, stateful_step_count=30,
                                          deadline=None)
TestStoreMachine = StoreMachine.TestCase
