"""The dispatcher through its facade, driven by scripted agents (no simulator).

Each test submits jobs by hand on a small site and tells the agents when to arrive at
a node and finish its actions (:mod:`tests.fleet.dispatch.harness`); the jobs' histories
in the real SQLite store and the messages the dispatcher sent say what happened. The
sections follow the policy modules: the round, the chores, following states, the
watchdog, the refuges.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from fleet.dispatch.dispatcher import DispatcherConfig
from fleet.dispatch.fleet_view import AgvMode
from fleet.errors import JobRejected, RejectCode
from fleet.jobs import JobSpec, JobState, Load
from fleet.protocol.topics import Subtopic
from fleet.protocol.vda5050 import Order
from fleet.site import Site
from fleet.traffic_rules import rank_key
from tests.fleet.dispatch.harness import Harness, ScriptedAgent
from tests.fleet.dispatch.yard import states_of, transport, yard


def _goal(order: Order) -> str:
    """Where an order ends: its last node."""
    return order.nodes[-1].node_id


def _instant_types(agent: ScriptedAgent) -> list[str]:
    return [a.action_type for a in agent.instant]


def _carry(h: Harness, agent: ScriptedAgent) -> None:
    """The agent drives its job's order through, a state after each step."""
    agent.arrive()
    h.step()                # at the pickup: picking
    agent.finish()
    h.step()                # loaded: on the way to the drop-off
    agent.arrive()
    h.step()                # dropping
    agent.finish()
    h.step()                # dropped: done


def _harness(tmp_path: Path, site: Site | None = None, **kw: Any) -> Harness:
    harness = Harness(site or yard(), tmp_path / "jobs.db", **kw)
    harness.step()
    return harness


# ================================================================= the job API
def test_bad_jobs_are_rejected_with_a_reason_and_nothing_is_stored(h: Harness) -> None:
    cases = [(transport(pickup="NOPE"), RejectCode.UNKNOWN_STATION),
             (transport(dropoff="IN"), RejectCode.UNREACHABLE_STATION),
             (JobSpec(pickup="A", dropoff="B", load=Load(mass_kg=5000)),
              RejectCode.NO_CAPABLE_AGV)]
    for spec, code in cases:
        with pytest.raises(JobRejected) as info:
            h.submit(spec)
        assert info.value.code == code
        assert str(info.value)
    assert h.store.jobs() == []


def test_a_duplicate_client_id_is_stored_once(h: Harness) -> None:
    first = h.dispatcher.submit(transport(client_id="erp-1"), at=0.0)
    again = h.dispatcher.submit(transport(client_id="erp-1"), at=1.0)
    assert again.duplicate and again.job.id == first.job.id
    assert len(h.store.jobs()) == 1


def test_cancelling_before_pickup_stops_the_agv_and_frees_it(h: Harness) -> None:
    job = h.submit(transport())
    h.step()
    agent = h.agent_of(job.id)
    h.step()
    assert h.job(job.id).state is JobState.TO_PICKUP
    h.dispatcher.cancel(job.id, at=h.t)
    assert h.job(job.id).state is JobState.CANCELLED
    h.step()
    assert _instant_types(agent) == ["cancelOrder"]
    h.step()                                  # the agent's next state: its order is over
    assert h.dispatcher.agv(agent.serial).mode is AgvMode.IDLE
    second = h.submit(transport("C", "B"))
    h.step()
    _carry(h, h.agent_of(second.id))
    assert h.job(second.id).state is JobState.DONE


def test_a_job_with_its_load_on_board_cannot_be_cancelled(h: Harness) -> None:
    job = h.submit(transport())
    h.step()
    h.agent_of(job.id).arrive()
    h.step()
    with pytest.raises(JobRejected) as info:
        h.dispatcher.cancel(job.id, at=h.t)
    assert info.value.code == RejectCode.NOT_CANCELLABLE
    assert h.job(job.id).state is JobState.PICKING


def test_a_state_of_an_unknown_agv_is_dropped(h: Harness) -> None:
    stranger = ScriptedAgent("v9", (1.0, 1.0, 0.0), "yard")
    h.dispatcher.on_state(stranger.state(h.t), at=h.t)
    assert h.dispatcher.agv_ids == ("v1", "v2")


# ==================================================================== the round
def test_a_job_walks_its_whole_lifecycle_in_order_on_the_nearer_agv(h: Harness) -> None:
    job = h.submit(transport())
    h.step()
    assert h.job(job.id).assigned_agv == "v1"      # the nearer AGV took it
    order = h.agents["v1"].orders[-1]
    assert [n.node_id for n in order.nodes][1:] == ["A", "B"]
    _carry(h, h.agents["v1"])
    assert states_of(h.store, job.id) == [
        JobState.QUEUED, JobState.ASSIGNED, JobState.TO_PICKUP, JobState.PICKING,
        JobState.TO_DROPOFF, JobState.DROPPING, JobState.DONE]
    assert h.dispatcher.agv("v1").mode is AgvMode.IDLE
    assert h.dispatcher.counters["assignments"] == 1


def test_one_agv_at_a_time_is_sent_to_a_pickup_station(h: Harness) -> None:
    first = h.submit(transport())
    second = h.submit(transport(dropoff="C"))
    h.run(5.0)
    # both AGVs are free, but only one is sent to A ...
    assert h.job(first.id).state is JobState.TO_PICKUP
    assert h.job(second.id).state is JobState.QUEUED
    agent = h.agent_of(first.id)
    agent.arrive()
    h.run(5.0)
    assert h.job(second.id).state is JobState.QUEUED      # ... picking there still
    agent.finish()
    agent.arrive()
    agent.finish()
    h.run(5.0)                                # done: the next round sends one to A
    assert h.job(first.id).state is JobState.DONE
    assert h.job(second.id).state is JobState.TO_PICKUP


def test_without_the_station_rule_both_agvs_head_for_the_same_pickup(tmp_path: Path) -> None:
    h = _harness(tmp_path, config=DispatcherConfig(one_per_station=False))
    a = h.submit(transport())
    b = h.submit(transport(dropoff="C"))
    h.step()
    assert h.job(a.id).state is not JobState.QUEUED
    assert h.job(b.id).state is not JobState.QUEUED


def test_a_dropoff_station_takes_only_dropoff_queue_agvs_at_once(tmp_path: Path) -> None:
    h = _harness(tmp_path, config=DispatcherConfig(dropoff_queue=1))
    first = h.submit(transport(pickup="A", dropoff="B"))
    second = h.submit(transport(pickup="C", dropoff="B"))
    h.run(3.0)
    states = {h.job(first.id).state, h.job(second.id).state}
    assert states == {JobState.TO_PICKUP, JobState.QUEUED}
    waiting = first if h.job(first.id).state is JobState.QUEUED else second
    going = second if waiting is first else first
    # the waiting job is assigned only once the other has left B's queue (done)
    agent = h.agent_of(going.id)
    agent.arrive()
    agent.finish()
    h.run(3.0)
    agent.arrive()
    h.run(3.0)
    assert h.job(going.id).state is JobState.DROPPING
    assert h.job(waiting.id).state is JobState.QUEUED
    agent.finish()
    h.run(5.0)
    assert h.job(going.id).state is JobState.DONE
    assert h.job(waiting.id).state is JobState.TO_PICKUP


def test_an_agv_bound_to_pick_up_at_a_station_takes_a_place_in_its_dropoff_queue(
        tmp_path: Path) -> None:
    # an AGV picking up at a station is at its dock: one sent to drop off there would wait
    # in front and wall it in
    h = _harness(tmp_path, config=DispatcherConfig(dropoff_queue=1))
    picking = h.submit(transport(pickup="B", dropoff="A"))
    h.run(3.0)
    assert h.job(picking.id).state is JobState.TO_PICKUP
    dropping = h.submit(transport(pickup="C", dropoff="B"))
    h.run(5.0)
    agent = h.agent_of(picking.id)
    agent.arrive()
    h.run(3.0)
    assert h.job(picking.id).state is JobState.PICKING
    assert h.job(dropping.id).state is JobState.QUEUED     # the other AGV is free, yet
    agent.finish()
    agent.arrive()
    agent.finish()
    h.run(5.0)                                             # B left, the drop done
    assert h.job(picking.id).state is JobState.DONE
    assert h.job(dropping.id).state is JobState.TO_PICKUP


def test_a_parking_agv_is_pre_empted_for_a_job(h: Harness) -> None:
    h.run(12.0)                               # idle for park_after_s: both sent to park
    agent = h.agents["v1"]
    assert [_goal(o) for o in agent.orders] == ["P1"]
    job = h.submit(transport())
    h.step()
    assert h.job(job.id).assigned_agv == "v1"
    assert _instant_types(agent) == ["cancelOrder"]        # first the park order ends ...
    h.step()
    assert [_goal(o) for o in agent.orders] == ["P1", "B"]  # ... then the job's follows
    h.step()
    assert h.job(job.id).state is JobState.TO_PICKUP


def test_a_pending_job_moves_to_an_agv_free_sooner(tmp_path: Path) -> None:
    # v2 is busy with a job and is assigned the next one (pending) as the only AGV; v1,
    # back online nearer, takes it over (with no bonus for staying: the yard is small)
    h = _harness(tmp_path, config=DispatcherConfig(stickiness_s=0.0))
    h.dispatcher.on_agent_lost("v1", at=h.t)
    first = h.submit(transport("C", "A"))
    h.step(silent=("v1",))
    v2 = h.agents["v2"]
    v2.arrive()
    v2.finish()
    h.step(silent=("v1",))
    assert h.job(first.id).state is JobState.TO_DROPOFF
    second = h.submit(transport("C", "B"))
    h.run(3.0, silent=("v1",))
    assert h.dispatcher.agv("v2").pending_job_id == second.id
    h.run(3.0)                                  # v1 reports again, free
    assert h.job(second.id).assigned_agv == "v1"
    assert h.dispatcher.agv("v2").pending_job_id is None
    assert h.dispatcher.counters["reassignments"] == 1


# =================================================================== the chores
def test_a_low_battery_sends_the_agv_to_the_charger_until_charged(tmp_path: Path) -> None:
    site = yard(battery={"initial_soc": 0.25, "capacity_wh": 4800})
    h = _harness(tmp_path, site, agvs=1)
    agent = h.agents["v1"]
    assert [_goal(o) for o in agent.orders] == ["CH"]
    assert h.dispatcher.agv("v1").mode is AgvMode.CHARGING
    agent.run_order()                         # at the charger, charging
    h.run(30.0)
    assert h.dispatcher.agv("v1").mode is AgvMode.CHARGING and agent.charging
    agent.battery_percent = 85.0
    h.step()
    assert _instant_types(agent) == ["stopCharging"]
    h.step()
    assert not agent.charging
    assert h.dispatcher.agv("v1").mode is AgvMode.IDLE


def test_a_low_battery_waits_on_a_parking_spot_while_every_charger_is_taken(
        tmp_path: Path) -> None:
    # not where it happens to be, perhaps in front of a dock
    site = yard(battery={"initial_soc": 0.25, "capacity_wh": 4800})
    h = _harness(tmp_path, site)
    assert [_goal(o) for o in h.agents["v1"].orders] == ["CH"]
    assert h.agents["v2"].orders == []
    h.run(12.0)
    assert [_goal(o) for o in h.agents["v2"].orders] == ["P2"]
    h.agents["v2"].run_order()
    h.run(20.0)
    assert [_goal(o) for o in h.agents["v2"].orders] == ["P2"]   # waits there
    assert h.dispatcher.agv("v2").mode is AgvMode.IDLE


def test_idle_agvs_go_to_free_parking_spots_one_each(h: Harness) -> None:
    h.run(5.0)
    assert h.agents["v1"].orders == [] and h.agents["v2"].orders == []
    h.run(7.0)                                # idle for park_after_s
    assert [_goal(o) for o in h.agents["v1"].orders] == ["P1"]
    assert [_goal(o) for o in h.agents["v2"].orders] == ["P2"]
    for agent in h.agents.values():
        agent.run_order()
    h.run(30.0)
    assert all(len(a.orders) == 1 for a in h.agents.values())   # parked: they stay


def test_a_spot_another_agv_stands_on_is_not_free(tmp_path: Path) -> None:
    # v2 stands on P1 from the start (no order holds the spot); P1 is v1's nearest spot,
    # and sending it there would leave it backing off in front of v2 for ever
    site = yard(agvs=[{"id": "v1", "start": [4.0, 5.0, 0.0]},
                       {"id": "v2", "start": [4.0, 8.0, 0.0]}])
    h = _harness(tmp_path, site)
    h.run(12.0)
    assert [_goal(o) for o in h.agents["v1"].orders] == ["P2"]
    assert h.agents["v2"].orders == []


def test_an_order_the_agent_never_got_is_sent_again(h: Harness) -> None:
    job = h.submit(transport())
    h.agents["v1"].lose_next = 1
    h.step()
    assert h.job(job.id).state is JobState.ASSIGNED
    h.run(4.0)
    assert h.agents["v1"].orders == []
    h.run(2.0)                                # resend_after_s
    sent = [o.message for o in h.sent if o.serial == "v1" and o.subtopic is Subtopic.ORDER]
    assert len(sent) == 2 and sent[0].order_id == sent[1].order_id
    h.step()
    assert h.job(job.id).state is JobState.TO_PICKUP


# ====================================================== following states
def test_a_rejected_order_gives_its_job_back_to_the_queue(tmp_path: Path) -> None:
    h = _harness(tmp_path, agvs=1)
    job = h.submit(transport())
    h.step()
    agent = h.agents["v1"]
    agent.reject()
    h.step()
    assert h.dispatcher.counters["orders_rejected"] == 1
    assert states_of(h.store, job.id)[:3] == [JobState.QUEUED, JobState.ASSIGNED,
                                            JobState.QUEUED]
    h.run(3.0)                                # not to the AGV that just refused it
    assert len(agent.orders) == 1
    h.run(h.dispatcher.config.rejection_hold_s)   # a later round gives it out again
    jobs_orders = {o.order_id for o in agent.orders if o.order_id.startswith(job.id)}
    assert h.job(job.id).attempt == 2 and len(jobs_orders) == 2
    _carry(h, agent)
    assert h.job(job.id).state is JobState.DONE


def test_an_agv_that_rejects_every_order_is_not_sent_it_in_a_loop(tmp_path: Path) -> None:
    h = _harness(tmp_path, agvs=1)
    job = h.submit(transport())
    agent = h.agents["v1"]
    hold = h.dispatcher.config.rejection_hold_s
    rejected: set[str] = set()
    for _ in range(int(16 * hold)):           # 16 holds of site time, one step a second
        if agent.order_id and agent.order_id not in rejected:
            rejected.add(agent.order_id)
            agent.reject()
        h.run(1.0)
    # holds of 1, 2, 4 and 8 times rejection_hold_s (the job's order, then parking orders
    # as the job waits for another AGV): six orders at most, not one a round
    orders = {o.order_id for o in agent.orders}
    assert 3 <= len(orders) <= 6
    assert h.dispatcher.counters["orders_rejected"] == len(rejected) >= len(orders) - 1
    assert h.job(job.id).state in (JobState.QUEUED, JobState.ASSIGNED, JobState.TO_PICKUP)


def test_a_failed_pick_queues_the_job_again(tmp_path: Path) -> None:
    h = _harness(tmp_path, agvs=1)
    job = h.submit(transport())
    h.step()
    agent = h.agents["v1"]
    agent.arrive()
    agent.fail()
    h.step()
    assert states_of(h.store, job.id)[-1] is JobState.QUEUED
    assert h.dispatcher.counters["recoveries"] == 0


def test_a_failed_drop_sends_the_job_to_recovery(tmp_path: Path) -> None:
    h = _harness(tmp_path, agvs=1)
    job = h.submit(transport())
    h.step()
    agent = h.agents["v1"]
    agent.arrive()
    agent.finish()
    h.step()
    agent.arrive()
    agent.fail()
    h.step()
    assert h.job(job.id).state is JobState.RECOVERY
    assert h.dispatcher.counters["recoveries"] == 1
    h.run(10.0)
    assert h.job(job.id).state is JobState.RECOVERY         # no round redoes it


def test_a_dispatcher_restarted_on_the_store_resynchronises(h: Harness) -> None:
    job = h.submit(transport())
    h.step()
    agent = h.agent_of(job.id)
    agent.arrive()
    h.step()
    assert h.job(job.id).state is JobState.PICKING
    h.restart()                               # a new dispatcher on the same store
    agent.finish()
    h.step()
    assert h.job(job.id).state is JobState.TO_DROPOFF
    agent.arrive()
    agent.finish()
    h.run(3.0)
    history = states_of(h.store, job.id)
    assert history.count(JobState.DONE) == 1 and history[-1] is JobState.DONE
    assert history.count(JobState.PICKING) == 1       # not picked up twice
    assert h.job(job.id).attempt == 1
    assert len(agent.orders) == 1                     # nor sent again


def test_a_restarted_dispatcher_sends_an_assigned_job_the_agent_never_got(
        h: Harness) -> None:
    job = h.submit(transport())
    h.agents["v1"].lose_next = 1
    h.step()
    assert h.job(job.id).state is JobState.ASSIGNED
    h.restart()
    h.step()
    assert len(h.agents["v1"].orders) == 1
    h.step()
    assert h.job(job.id).state is JobState.TO_PICKUP


# ================================================================= the watchdog
def test_lost_before_pickup_is_requeued_and_done_by_the_other_agv(h: Harness) -> None:
    job = h.submit(transport())
    h.step()
    h.step()
    assert h.job(job.id).state is JobState.TO_PICKUP
    lost = h.job(job.id).assigned_agv
    assert lost is not None
    h.dispatcher.on_agent_lost(lost, at=h.t)
    assert h.job(job.id).state is JobState.QUEUED
    assert h.dispatcher.counters["agents_lost"] == 1
    h.run(3.0, silent=(lost,))
    other = h.agent_of(job.id)
    assert other.serial != lost
    _carry(h, other)
    done = h.job(job.id)
    assert done.state is JobState.DONE and done.attempt == 2


def test_lost_with_the_load_on_board_goes_to_recovery_not_back_to_the_queue(
        h: Harness) -> None:
    job = h.submit(transport())
    h.step()
    agent = h.agent_of(job.id)
    agent.arrive()
    agent.finish()
    h.step()
    assert h.job(job.id).state is JobState.TO_DROPOFF
    h.dispatcher.on_agent_lost(agent.serial, at=h.t)
    stored = h.job(job.id)
    assert stored.state is JobState.RECOVERY and stored.failure_reason
    h.run(20.0, silent=(agent.serial,))       # no later round redoes it
    assert h.job(job.id).state is JobState.RECOVERY
    assert JobState.QUEUED not in states_of(h.store, job.id)[1:]
    # back online, still carrying the load: the job resumes and ends once
    agent.arrive()
    agent.finish()
    h.run(3.0)
    history = states_of(h.store, job.id)
    assert history[-1] is JobState.DONE and history.count(JobState.DONE) == 1


def test_an_agv_making_no_progress_is_flagged_once(tmp_path: Path) -> None:
    h = _harness(tmp_path, agvs=1, config=DispatcherConfig(stuck_after_s=30.0))
    job = h.submit(transport())
    h.run(25.0)                               # the agent never leaves
    assert h.dispatcher.counters["stuck_events"] == 0
    h.run(60.0)
    assert h.dispatcher.counters["stuck_events"] == 1
    stuck = [e for e in h.dispatcher.take_events() if e.kind == "stuck"]
    assert len(stuck) == 1 and stuck[0].job_id == job.id


def test_dwelling_for_a_pick_is_progress(tmp_path: Path) -> None:
    h = _harness(tmp_path, agvs=1, config=DispatcherConfig(stuck_after_s=30.0))
    h.submit(transport())
    h.step()
    h.agents["v1"].arrive()                   # picking, for long
    h.run(90.0)
    assert h.dispatcher.counters["stuck_events"] == 0


def test_a_way_to_a_spot_that_stays_blocked_is_given_up(h: Harness) -> None:
    h.run(12.0)
    h.agents["v2"].run_order()                # v2 parks on P2; v1 never gets to P1
    h.run(150.0)
    counters = h.dispatcher.counters
    assert counters["parking_abandoned"] == 1
    events = [e for e in h.dispatcher.take_events() if e.kind == "parking_abandoned"]
    assert events and events[0].agv_id == "v1" and "P1" in events[0].text
    assert _instant_types(h.agents["v1"]) == ["cancelOrder"]
    # the spot it gave up is not chosen for it again (spot_retry_s): it stays idle,
    # P2 being taken, and is not sent back to P1 to give it up once more
    h.run(300.0)
    assert counters["parking_abandoned"] == 1
    assert [_goal(o) for o in h.agents["v1"].orders] == ["P1"]
    assert h.dispatcher.agv("v1").reserved is None


def test_a_pickup_whose_way_stays_blocked_is_given_back_and_done_once_clear(
        tmp_path: Path) -> None:
    cfg = DispatcherConfig(no_route_after_s=30.0, blocked_retry_s=100.0)
    h = _harness(tmp_path, agvs=1, config=cfg)
    job = h.submit(transport())
    h.step()
    agent = h.agents["v1"]
    agent.no_route()
    h.run(25.0)
    counters = h.dispatcher.counters
    assert counters["ways_blocked"] == 0
    h.run(10.0)
    assert counters["ways_blocked"] == 1
    events = [e for e in h.dispatcher.take_events() if e.kind == "way_blocked"]
    assert len(events) == 1 and events[0].agv_id == "v1" and "A" in events[0].text
    # coordination on, it is sent to a refuge too (nobody waits for it here)
    assert _instant_types(agent) == ["goToRefuge", "cancelOrder"]
    assert counters["no_route_refuges"] == 1
    agent.no_route(False)
    h.step()
    # the cancel reached v1: the job is queued again and v1 is free, not stuck with it
    assert h.job(job.id).state is JobState.QUEUED
    assert h.dispatcher.agv("v1").job_id is None
    # no AGV is sent to A while the block stands (blocked_retry_s)
    h.run(90.0)
    assert h.job(job.id).state is JobState.QUEUED
    h.run(15.0)
    assert h.job(job.id).state is JobState.TO_PICKUP
    _carry(h, agent)
    assert h.job(job.id).state is JobState.DONE
    assert counters["stuck_events"] == 0


# =================================================================== the refuges
def test_a_loaded_agv_with_no_route_is_sent_to_a_refuge_clear_of_those_waiting(
        h: Harness) -> None:
    job = h.submit(transport())
    h.step()
    agent = h.agent_of(job.id)
    agent.arrive()
    agent.finish()
    agent.no_route()
    h.dispatcher.traffic.report("v2", ["v1"], rank_key(0, h.t, "v2"))
    h.run(50.0)
    refuges = [a for a in agent.instant if a.action_type == "goToRefuge"]
    assert len(refuges) == 1
    assert {p.key: p.value for p in refuges[0].action_parameters or ()} == {"awayFrom": "v2"}
    h.run(45.0)                               # again every no_route_after_s while it lasts
    assert h.dispatcher.counters["no_route_refuges"] == 2
    assert h.dispatcher.counters["ways_blocked"] == 0     # a load on board goes nowhere else
    assert h.job(job.id).state is JobState.TO_DROPOFF


def test_a_deadlock_sends_one_of_its_agvs_to_a_refuge(h: Harness) -> None:
    traffic = h.dispatcher.traffic
    for agv, other in (("v1", "v2"), ("v2", "v1")):
        traffic.report(agv, [other], rank_key(0, 0.0, agv))
    h.run(5.0)                                # the cycle stands for settle_s
    assert h.dispatcher.counters["evacuations"] == 1
    sent = [(s, a) for s, agent in h.agents.items() for a in agent.instant
            if a.action_type == "goToRefuge"]
    assert len(sent) == 1
    serial, action = sent[0]
    other = "v2" if serial == "v1" else "v1"
    assert {p.key: p.value for p in action.action_parameters or ()} == {"awayFrom": other}
    assert any(e.kind == "deadlock_resolved" for e in h.dispatcher.take_events())


def test_without_coordination_no_refuge_is_sent(tmp_path: Path) -> None:
    h = _harness(tmp_path, config=DispatcherConfig(coordination=False))
    for agv, other in (("v1", "v2"), ("v2", "v1")):
        h.dispatcher.traffic.report(agv, [other], rank_key(0, 0.0, agv))
    h.run(10.0)
    assert h.dispatcher.counters["evacuations"] == 0
    assert all(a.instant == [] for a in h.agents.values())


def test_a_bad_dispatcher_config_is_refused_with_the_field_named() -> None:
    with pytest.raises(ValueError, match="dropoff_queue"):
        DispatcherConfig(dropoff_queue=-1)
    with pytest.raises(ValueError, match="occupied_m"):
        DispatcherConfig(occupied_m=float("nan"))
    with pytest.raises(ValueError, match="spot_retry_s"):
        DispatcherConfig(spot_retry_s=-1.0)
    with pytest.raises(ValueError, match="no_route_after_s"):
        DispatcherConfig(no_route_after_s=0.0)
    with pytest.raises(ValueError, match="blocked_retry_s"):
        DispatcherConfig(blocked_retry_s=-1.0)

