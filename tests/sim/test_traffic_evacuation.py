"""The dispatcher's way out of a deadlock is kept: an AGV sent to a refuge stays there for
``TrafficConfig.evacuation_s``, though the next periods' rules see no reason to yield.

Real world, dispatcher, agents and traffic layer in the lockstep runner, on the open rooms
of the face-to-face site (both AGVs idle: no conflict would keep either aside).
"""

from __future__ import annotations

import math
from pathlib import Path

from sim.runner import FleetRunner, RunConfig
from tests.sim import traffic_sites as sites


def test_an_evacuated_agv_keeps_to_its_refuge_for_evacuation_s(tmp_path: Path) -> None:
    runner = FleetRunner(sites.face_to_face(zones=False),
                         RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "jobs.db"))
    try:
        runner.start()
        for _ in range(10):
            runner.step()
        agent = runner.traffic["a"]
        keep_s = agent.config.evacuation_s
        t0 = runner.last.t
        assert agent.evacuate(t0, {"b": runner.traffic["b"].intent(t0)})
        assert agent.mode == "refuge"
        modes = []
        while runner.last.t < t0 + keep_s + 5.0:
            runner.step()
            modes.append((runner.last.t - t0, agent.mode))
        kept = [m for dt, m in modes if dt < keep_s - 0.5]
        after = [m for dt, m in modes if dt > keep_s + 1.0]
        assert kept and set(kept) == {"refuge"}
        # then the usual rules decide again: nobody needs it out of the way
        assert after and after[-1] == "go"
        assert agent.waits_for == ()
        assert runner.world.collisions == []
    finally:
        runner.close()


def test_no_refuge_is_chosen_where_people_stop(tmp_path: Path) -> None:
    # Where a walkway ends (a press operators' niche) is no refuge: people walking there
    # stop for the AGV, and it finds no way out past them. Here AGV a stands on a walkway's
    # end and is sent to a refuge with nobody to keep clear of: without the rule the
    # nearest refuge is where it stands.
    c = 4.0
    site = sites._site(
        "operator-stand", (24.0, 8.0),
        [[7.0, 0.0, 17.0, c - sites.HALF], [7.0, c + sites.HALF, 17.0, 8.0]],
        [{"id": "a", "start": [3.0, c, 0.0]}, {"id": "b", "start": [22.0, c, 3.14]}],
        walkways=[{"name": "to-the-stand", "points": [[3.0, 7.5], [3.0, c]]}])
    runner = FleetRunner(site, RunConfig(agvs=2, hours=1.0, store_path=tmp_path / "jobs.db"))
    try:
        runner.start()
        runner.step()
        agent = runner.traffic["a"]
        t0 = runner.last.t
        assert agent.evacuate(t0, {})
        goal = agent.controller._detour
        assert goal is not None
        stop_m = agent.config.people_stop_m
        assert math.hypot(goal.x - 3.0, goal.y - c) >= stop_m
        assert math.hypot(goal.x - 3.0, goal.y - 7.5) >= stop_m
        # and it drives there
        for _ in range(2000):                      # bounded; 30 s of site time is less
            if runner.last.t >= t0 + 30.0:
                break
            runner.step()
        x, y, _ = runner.controllers["a"].pose
        assert math.hypot(x - goal.x, y - goal.y) < 0.5
        assert runner.world.collisions == []
    finally:
        runner.close()
