"""The dispatcher's way out of a deadlock is kept: an AGV sent to a refuge stays there for
``TrafficConfig.evacuation_s``, though the next periods' rules see no reason to yield.

Real world, dispatcher, agents and traffic layer in the lockstep runner, on the open rooms
of the face-to-face site (both AGVs idle: no conflict would keep either aside).
"""

from __future__ import annotations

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
