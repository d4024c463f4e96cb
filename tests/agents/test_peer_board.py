"""The peer board: newest report per AGV, a bounded wait for one tick, the table in order."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

import numpy as np

from agents.peer_board import PeerBoard, PeerReport
from agents.traffic_link import IntentBoard
from agents.traffic_model import Intent
from fleet.protocol import HeaderCounter, agv_position, build_visualization
from fleet.protocol.vda5050 import Velocity, Visualization
from fleet.protocol.wire import site_timestamp
from fleet.traffic_rules import rank_key

COUNTER = HeaderCounter()


def _vis(serial: str, t: float, x: float) -> Visualization:
    header = COUNTER.header("agvfleet", serial, "visualization", site_timestamp(t))
    return build_visualization(header, position=agv_position(x, 2.0, 0.5, "site"),
                               velocity=Velocity(vx=0.25, vy=0.0, omega=-0.125))


def test_the_newest_report_wins_and_my_own_is_ignored() -> None:
    board = PeerBoard("agv01", radius_of={"agv02": 0.7})
    assert board.update(_vis("agv02", 1.0, 5.0))
    assert not board.update(_vis("agv02", 0.9, 4.0))   # late and older
    assert not board.update(_vis("agv01", 1.0, 9.0))   # myself
    me = PeerReport(1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    table = board.table(("agv01", "agv02", "agv03"), me, current=True)
    assert table.ids == ("agv01", "agv02")             # agv03 never reported
    assert table.packed[1].tolist()[:6] == [5.0, 2.0, 0.5, 0.25, -0.125, 0.7]
    assert math.isnan(table.stamp[1])
    stamped = board.table(("agv02",), me, current=False)
    assert stamped.stamp[0] == 1.0


def test_waiting_for_a_tick_returns_when_the_peers_report_or_who_is_missing() -> None:
    board = PeerBoard("agv01", radius_of={})
    board.update(_vis("agv02", 0.1, 1.0))
    late = threading.Timer(0.05, board.update, args=(_vis("agv02", 0.2, 1.5),))
    late.start()
    try:
        assert board.wait_for({"agv02"}, t=0.2, timeout_s=5.0, alive=lambda s: True) == []
    finally:
        late.join()
    # agv03 is alive but silent: named after the bound; a gone one is not waited for
    assert board.wait_for({"agv02", "agv03"}, t=0.2, timeout_s=0.05,
                          alive=lambda s: True) == ["agv03"]
    assert board.wait_for({"agv03"}, t=0.2, timeout_s=5.0, alive=lambda s: False) == []
    board.forget("agv02")
    assert board.table(("agv02",), PeerReport(0.2, 0, 0, 0, 0, 0), current=True).ids == ()



def _forgotten_while_waited_for(forget: Callable[[str], None],
                                wait: Callable[[Callable[[str], bool]], list[str]]) -> list[str]:
    """Wait (bound 600 s) in a thread for agv02, which never reports; its token goes and the
    board forgets it: the waiter must wake then, not when its bound runs out. Returns who the
    wait still found missing."""
    gone = threading.Event()
    asked = threading.Event()
    result: list[list[str]] = []

    def alive(serial: str) -> bool:
        asked.set()
        return not gone.is_set()

    waiter = threading.Thread(target=lambda: result.append(wait(alive)), daemon=True)
    waiter.start()
    assert asked.wait(30.0)
    gone.set()                 # the token tracker marks the token gone first ...
    forget("agv02")            # ... then tells the board
    waiter.join(60.0)          # a hang guard only: the wait's own bound is 600 s
    assert not waiter.is_alive(), "the waiter slept through the forget"
    return result[0]


def test_forgetting_a_peer_wakes_a_lockstep_wait_for_it() -> None:
    board = PeerBoard("agv01", radius_of={})
    missing = _forgotten_while_waited_for(
        board.forget,
        lambda alive: board.wait_for({"agv02"}, t=1.0, timeout_s=600.0, alive=alive))
    assert missing == []


def test_forgetting_a_peer_wakes_a_wait_for_its_intent() -> None:
    board = IntentBoard("agv01", name="test")
    no_path = np.zeros((0, 2))
    me = Intent(id="agv01", x=0.0, y=0.0, radius=0.5, path=no_path, route=no_path,
                rank=rank_key(0, None, "agv01"), active=False)
    missing = _forgotten_while_waited_for(
        board.forget,
        lambda alive: board.gather(("agv01", "agv02"), me, tick=3, timeout_s=600.0,
                                   alive=alive)[1])
    assert missing == []
