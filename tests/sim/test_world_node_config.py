"""The world node's configuration refuses what it cannot run, naming it."""

from __future__ import annotations

import pytest

from sim.world_node import WorldNodeConfig


def test_releases_without_agvfleets_dispatcher_are_refused() -> None:
    with pytest.raises(ValueError, match="releases need agvfleet's dispatcher"):
        WorldNodeConfig(agvs=1, releases=True, dispatcher=False)
    assert not WorldNodeConfig(agvs=1, releases=False, dispatcher=False).dispatcher
