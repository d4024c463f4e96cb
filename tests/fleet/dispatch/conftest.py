"""Fixtures of the dispatcher's tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.fleet.dispatch.harness import Harness
from tests.fleet.dispatch.yard import yard


@pytest.fixture
def h(tmp_path: Path) -> Iterator[Harness]:
    """A harness on the yard, its two AGVs each having reported once (idle, pose known)."""
    harness = Harness(yard(), tmp_path / "jobs.db")
    harness.step()
    yield harness
    harness.close()
