"""The dispatcher's traffic desk: zone leases (single-vehicle, same-direction) and the
wait-for graph."""

from __future__ import annotations

import pytest

from fleet.dispatch.traffic import FleetTraffic, WaitForGraph, ZoneManager, rank_key
from fleet.site import Zone, ZoneKind

LANE = Zone(name="lane", kind=ZoneKind.SAME_DIRECTION, rect=(0.0, 0.0, 10.0, 1.75))
CROSSING = Zone(name="crossing", kind=ZoneKind.SINGLE_VEHICLE, rect=(10.0, 0.0, 13.0, 3.0))


def _ask(zones: ZoneManager, agv: str, chain: list[tuple[str, int]], at: float = 0.0) -> bool:
    return zones.request(agv, chain, rank=rank_key(0, None, agv), at=at)


def test_a_single_vehicle_zone_takes_one_agv_at_a_time() -> None:
    zones = ZoneManager([LANE, CROSSING])
    assert _ask(zones, "a", [("crossing", 0)])
    assert not _ask(zones, "b", [("crossing", 0)])
    zones.release("a", "crossing")
    assert _ask(zones, "b", [("crossing", 0)])
    assert dict(zones.holders("crossing")) == {"b": 0}


def test_a_same_direction_zone_takes_followers_but_not_oncoming_agvs() -> None:
    zones = ZoneManager([LANE])
    assert _ask(zones, "a", [("lane", +1)])
    assert _ask(zones, "b", [("lane", +1)])
    assert not _ask(zones, "c", [("lane", -1)])
    assert zones.blockers("c") == ("a", "b")


def test_a_chain_is_leased_whole_or_not_at_all() -> None:
    zones = ZoneManager([LANE, CROSSING])
    assert _ask(zones, "a", [("crossing", 0)])
    assert not _ask(zones, "b", [("lane", +1), ("crossing", 0)])
    assert "b" not in zones.holders("lane")


def test_a_holder_that_turns_back_keeps_its_lease_and_newcomers_stay_out() -> None:
    # a and b follow each other into the lane; a must back out (a refuge behind it): it is
    # in there and refusing it would leave it standing in the lane for ever
    zones = ZoneManager([LANE])
    assert _ask(zones, "a", [("lane", +1)]) and _ask(zones, "b", [("lane", +1)])
    assert _ask(zones, "a", [("lane", -1)], at=1.0)
    assert dict(zones.holders("lane")) == {"a": -1, "b": +1}
    # with both directions inside, nobody else may enter either way
    assert not _ask(zones, "c", [("lane", +1)], at=2.0)
    assert not _ask(zones, "d", [("lane", -1)], at=2.0)
    zones.release("a", "lane")
    assert _ask(zones, "c", [("lane", +1)], at=3.0)


def test_an_unknown_zone_is_named_and_nothing_changes() -> None:
    zones = ZoneManager([LANE])
    with pytest.raises(KeyError, match="no zone 'nowhere'"):
        _ask(zones, "a", [("lane", +1), ("nowhere", 0)])
    assert dict(zones.holders("lane")) == {}


def test_a_cycle_of_waits_is_a_deadlock_and_forgetting_an_agv_breaks_it() -> None:
    waits = WaitForGraph()
    waits.report("a", ["b"])
    waits.report("b", ["c"])
    waits.report("c", ["a"])
    waits.report("d", ["a"])
    assert [sorted(c) for c in waits.cycles()] == [["a", "b", "c"]]
    waits.forget("b")
    assert waits.cycles() == []


def test_the_desk_adds_zone_holders_to_whom_a_waiting_agv_waits_for() -> None:
    desk = FleetTraffic([CROSSING])
    assert desk.serve("a", (), [("crossing", 0)], priority=0, waiting_since=None, at=0.0)
    assert not desk.serve("b", (), [("crossing", 0)], priority=0, waiting_since=0.0, at=0.0)
    desk.report("b", [], rank_key(0, 0.0, "b"))
    desk.report("a", ["b"], rank_key(0, None, "a"))
    assert [sorted(c) for c in desk.waits.cycles()] == [["a", "b"]]


def test_a_deadlock_that_forms_again_soon_is_the_same_and_the_next_agv_moves() -> None:
    desk = FleetTraffic([], resolve_within_s=60.0, settle_s=3.0, recur_s=60.0)
    ranks = {"a": rank_key(5, None, "a"), "b": rank_key(0, None, "b")}   # b ranks lower

    def waits(cycle: bool) -> None:
        desk.report("a", ["b"] if cycle else [], ranks["a"])
        desk.report("b", ["a"] if cycle else [], ranks["b"])

    waits(True)
    assert desk.resolve(0.0) == []                   # settling
    first = desk.resolve(3.0)
    assert [e.agv_id for e in first] == ["b"]        # the lower rank goes first
    waits(False)                                     # b went to its refuge ...
    assert desk.resolve(10.0) == []
    waits(True)                                      # ... and came back: same deadlock
    assert desk.resolve(12.0) == []                  # instructed 9 s ago: not yet again
    again = desk.resolve(18.0)
    assert [e.agv_id for e in again] == ["a"]        # this time the other one
    assert (desk.deadlocks_detected, desk.deadlocks_resolved) == (1, 0)
    waits(False)
    desk.resolve(20.0)
    assert desk.deadlocks_resolved == 0              # not gone for recur_s yet
    desk.resolve(80.0)
    assert (desk.deadlocks_detected, desk.deadlocks_resolved) == (1, 1)


def test_an_agv_that_no_longer_asks_for_a_zone_keeps_nobody_out_of_it() -> None:
    # a higher-ranked request that its AGV has given up must not keep the AGVs waiting for
    # a free zone behind it
    desk = FleetTraffic([CROSSING])
    assert desk.serve("a", (), [("crossing", 0)], priority=0, waiting_since=None, at=0.0)
    # b (high priority) asks while a is in there, then turns elsewhere: asks for nothing
    assert not desk.serve("b", (), [("crossing", 0)], priority=900, waiting_since=1.0, at=1.0)
    assert not desk.serve("c", (), [("crossing", 0)], priority=0, waiting_since=1.0, at=1.0)
    assert desk.serve("b", (), [], priority=900, waiting_since=None, at=2.0)
    desk.serve("a", ("crossing",), [], priority=0, waiting_since=None, at=3.0)
    assert desk.serve("c", (), [("crossing", 0)], priority=0, waiting_since=1.0, at=3.0)
    assert dict(desk.zones.holders("crossing")) == {"c": 0}
    assert "b" not in desk.zones.waiting()


def test_forgetting_a_lost_agv_frees_its_leases_requests_and_waits() -> None:
    desk = FleetTraffic([CROSSING, LANE])
    assert desk.serve("a", (), [("crossing", 0)], priority=0, waiting_since=None, at=0.0)
    assert not desk.serve("b", (), [("crossing", 0)], priority=0, waiting_since=0.0, at=0.0)
    desk.report("b", [], rank_key(0, 0.0, "b"))
    desk.report("a", ["b"], rank_key(0, None, "a"))
    assert desk.waits.cycles() == [["a", "b"]]
    # a is lost while it holds the crossing and waits for b
    desk.forget("a")
    assert dict(desk.zones.holders("crossing")) == {}
    assert desk.waits.cycles() == [] and "a" not in desk.ranks
    assert desk.serve("b", (), [("crossing", 0)], priority=0, waiting_since=0.0, at=1.0)
    # forgetting a waiting AGV drops its request: it keeps nobody out any longer
    assert not desk.serve("c", (), [("crossing", 0)], priority=900, waiting_since=1.0, at=1.0)
    desk.forget("c")
    assert "c" not in desk.zones.waiting()
    desk.serve("b", ("crossing",), [], priority=0, waiting_since=None, at=2.0)
    assert desk.serve("d", (), [("crossing", 0)], priority=0, waiting_since=None, at=2.0)
