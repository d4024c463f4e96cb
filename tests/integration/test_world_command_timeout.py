"""The realtime world brakes a vehicle whose agent falls silent, as a real drive stops when its
controller does: a real world process, the test playing the agent over a real router.

The test answers each observation of agv01 with a slow circle (0.2 m/s, 0.4 rad/s: it stays
within a metre of its start) for the first 3 s of site time, then sends nothing more while
its liveliness token stays: an agent that is late or hung, not one that is gone. With the
default command timeout (0.5 s of site time) the vehicle has stopped 2 s later; with a timeout
of an hour it still drives on the last command, as every realtime vehicle did before.
"""

from __future__ import annotations

import threading

import pytest
import zenoh

from fleet.protocol.topics import Subtopic, agv_topic
from fleet.runtime.simwire import SimCommand, SimObservation, command_key, obs_key
from fleet.transport import publish_json, subscribe_json, undeclare
from tests.integration.fleet import SITE, agvfleet, client
from tests.integration.procs import ProcessPool

_SERIAL = "agv01"
_ANSWER_UNTIL_S = 3.0     # site time the test answers until, s
_LOOK_AT_S = 5.0          # site time the vehicle's speed is read at, s
_V, _W = 0.2, 0.4         # the circle it is told to drive, m/s and rad/s
# Bound on the world's start and on reaching site time _LOOK_AT_S at 5x, wall s.
_BOUND_S = 120.0


class _SilentAgent:
    """Answers agv01's observations until ``_ANSWER_UNTIL_S``, then keeps still; notes the
    vehicle's speed at ``_LOOK_AT_S``."""

    def __init__(self, session: zenoh.Session) -> None:
        self._session = session
        self.speed_after: float | None = None
        self.answered = 0
        self.done = threading.Event()
        self._sub = subscribe_json(session, obs_key(SITE, _SERIAL), SimObservation,
                                   self._on_obs, name="test agent")

    def _on_obs(self, key: str, obs: SimObservation) -> None:
        if obs.t < _ANSWER_UNTIL_S:
            publish_json(self._session, command_key(SITE, _SERIAL),
                         SimCommand(tick=obs.tick, serial=_SERIAL, v=_V, w=_W))
            self.answered += 1
        elif obs.t >= _LOOK_AT_S and not self.done.is_set():
            self.speed_after = abs(obs.velocity[0])
            self.done.set()

    def close(self) -> None:
        undeclare(self._sub)


@pytest.mark.parametrize(("timeout", "stopped"), [("500ms", True), ("1h", False)])
def test_a_vehicle_brakes_when_its_agent_falls_silent(procs: ProcessPool, endpoint: str,
                                                      timeout: str, stopped: bool) -> None:
    procs.start_router(endpoint)
    with client(endpoint) as session:
        token = session.liveliness().declare_token(
            agv_topic("agvfleet", _SERIAL, Subtopic.CONNECTION))
        agent = _SilentAgent(session)
        try:
            agvfleet(procs, "world", "world", SITE, "--agvs", "1", "--mode", "realtime",
                     "--speedup", "5", "--duration", "60", "--no-dispatcher",
                     "--command-timeout", timeout, "--connect", endpoint,
                     ready=r"ready: world", ready_timeout_s=_BOUND_S)
            assert agent.done.wait(_BOUND_S), "the world never reached the look-at time"
        finally:
            agent.close()
            token.undeclare()
    assert agent.answered > 0          # it drove on the test's commands first
    assert agent.speed_after is not None
    if stopped:
        assert agent.speed_after < 0.01
    else:
        assert agent.speed_after == pytest.approx(_V, abs=0.02)
