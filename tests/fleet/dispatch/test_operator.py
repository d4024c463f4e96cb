"""The operators' commands on a real Dispatcher with scripted agents: pause and resume,
out of service and back, charge now, the AGV status, and refusals that change nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from fleet.dispatch.fleet_view import AgvMode
from fleet.errors import AgvCommandRejected
from fleet.jobs import JobState
from fleet.protocol.agvs_api import AgvCommandKind as Cmd
from fleet.protocol.topics import Subtopic
from fleet.protocol.vda5050 import InstantActions
from tests.fleet.dispatch.harness import Harness
from tests.fleet.dispatch.yard import transport, yard


def _instant_types(h: Harness, serial: str) -> list[str]:
    return [a.action_type for a in h.agents[serial].instant]


def test_pause_sends_start_pause_and_keeps_jobs_away(h: Harness) -> None:
    status = h.dispatcher.command("v1", Cmd.PAUSE, by="alice", at=h.t)
    h.deliver()
    assert status.paused and _instant_types(h, "v1") == ["startPause"]
    assert status.commands[-1].by == "alice" and status.commands[-1].command is Cmd.PAUSE
    # a job next to v1 goes to v2: the paused AGV is given nothing
    job = h.submit(transport("A", "B"))
    h.step()
    assert h.job(job.id).assigned_agv == "v2"
    # pausing again sends nothing more, but is recorded
    h.dispatcher.command("v1", Cmd.PAUSE, by="bob", at=h.t)
    h.deliver()
    assert _instant_types(h, "v1") == ["startPause"]
    assert [c.by for c in h.dispatcher.agv_status("v1").commands] == ["alice", "bob"]


def test_resume_sends_stop_pause_and_rounds_use_it_again(h: Harness) -> None:
    h.dispatcher.command("v2", Cmd.PAUSE, by="alice", at=h.t)
    h.dispatcher.command("v1", Cmd.OUT_OF_SERVICE, by="alice", at=h.t)
    h.deliver()
    job = h.submit(transport("C", "B"))
    h.step()
    assert h.job(job.id).state is JobState.QUEUED          # nobody may take it
    status = h.dispatcher.command("v2", Cmd.RESUME, by="alice", at=h.t)
    h.step()
    assert not status.paused and _instant_types(h, "v2") == ["startPause", "stopPause"]
    assert h.job(job.id).assigned_agv == "v2"


def test_out_of_service_parks_an_idle_agv_and_in_service_brings_it_back(h: Harness) -> None:
    job = h.submit(transport("A", "B"))
    h.step()
    owner = h.job(job.id).assigned_agv
    assert owner is not None
    other = "v2" if owner == "v1" else "v1"
    status = h.dispatcher.command(other, Cmd.OUT_OF_SERVICE, by="shift lead", at=h.t,
                                  reason="bumper damaged")
    h.deliver()
    assert status.out_of_service and status.mode == AgvMode.PARKING.value
    orders = h.agents[other].orders
    assert orders and orders[-1].nodes[-1].node_id.startswith("P")
    assert status.commands[-1].reason == "bumper damaged"
    # back in service: idle again once parked, and rounds may use it
    h.agents[other].run_order()
    h.step()
    back = h.dispatcher.command(other, Cmd.IN_SERVICE, by="shift lead", at=h.t)
    assert not back.out_of_service
    second = h.submit(transport("C", "B"))
    h.run(3.0)
    assert h.job(second.id).assigned_agv in ("v1", "v2")


def test_out_of_service_gives_back_a_pending_job(tmp_path: Path) -> None:
    h = Harness(yard(), tmp_path / "jobs.db", agvs=1)
    try:
        h.step()
        first = h.submit(transport("A", "B"))
        h.step()
        agent = h.agent_of(first.id)
        agent.arrive()
        h.step()
        agent.finish()
        h.step()                                   # loaded, on the way to B: soon free
        assert h.job(first.id).state is JobState.TO_DROPOFF
        second = h.submit(transport("C", "A"))
        h.step()
        assert h.dispatcher.agv("v1").pending_job_id == second.id
        status = h.dispatcher.command("v1", Cmd.OUT_OF_SERVICE, by="ops", at=h.t)
        assert status.pending_job_id is None and status.job_id == first.id
        assert h.job(second.id).state is JobState.QUEUED
        # it finishes the job it carries, then parks instead of taking the next
        agent.run_order()
        h.run(2.0)
        assert h.job(first.id).state is JobState.DONE
        assert h.job(second.id).state is JobState.QUEUED
        assert h.dispatcher.agv("v1").mode is AgvMode.PARKING
    finally:
        h.close()


def test_charge_now_sends_an_idle_agv_to_the_charger(h: Harness) -> None:
    status = h.dispatcher.command("v1", Cmd.CHARGE, by="ops", at=h.t)
    out = h.deliver()
    assert status.mode == AgvMode.CHARGING.value
    assert [o.subtopic for o in out] == [Subtopic.ORDER]
    assert h.agents["v1"].orders[-1].nodes[-1].node_id == "CH"
    # charging already: asked again, nothing more is sent
    h.dispatcher.command("v1", Cmd.CHARGE, by="ops", at=h.t)
    assert h.deliver() == []


def test_charge_now_is_refused_for_an_agv_on_a_job(h: Harness) -> None:
    job = h.submit(transport("A", "B"))
    h.step()
    owner = h.job(job.id).assigned_agv
    assert owner is not None
    before = h.dispatcher.agv_status(owner)
    with pytest.raises(AgvCommandRejected, match="cannot go to charge now") as info:
        h.dispatcher.command(owner, Cmd.CHARGE, by="ops", at=h.t)
    assert info.value.code == "command_refused"
    assert h.deliver() == [] and h.dispatcher.agv_status(owner) == before


def test_unknown_agv_is_refused(h: Harness) -> None:
    with pytest.raises(AgvCommandRejected, match="no AGV 'v9'") as info:
        h.dispatcher.command("v9", Cmd.PAUSE, by="ops", at=h.t)
    assert info.value.code == "unknown_agv"
    with pytest.raises(AgvCommandRejected):
        h.dispatcher.agv_status("v9")
    assert h.deliver() == []


def test_a_lost_agv_cannot_be_paused(h: Harness) -> None:
    h.dispatcher.on_agent_lost("v2", at=h.t)
    h.deliver()
    with pytest.raises(AgvCommandRejected, match="it is lost"):
        h.dispatcher.command("v2", Cmd.PAUSE, by="ops", at=h.t)
    status = h.dispatcher.agv_status("v2")
    assert status.connection == "lost" and not status.paused and status.commands == ()


def test_status_tells_pose_battery_job_and_connection(tmp_path: Path) -> None:
    harness = Harness(yard(), tmp_path / "jobs.db")
    try:
        fresh = harness.dispatcher.agv_status("v1")
        assert fresh.connection == "unknown" and fresh.x is None and fresh.last_state_at is None
        harness.step()
        job = harness.submit(transport("A", "B"))
        harness.step()
        owner = harness.job(job.id).assigned_agv
        assert owner is not None
        status = harness.dispatcher.agv_status(owner)
        assert status.connection == "online" and status.job_id == job.id
        assert status.x is not None and 0.0 <= status.battery_percent <= 100.0
        assert status.order_id and status.last_state_at == pytest.approx(harness.t)
        assert [s.serial for s in harness.dispatcher.agv_statuses()] == ["v1", "v2"]
        msgs = [o.message for o in harness.sent if isinstance(o.message, InstantActions)]
        assert msgs == []
    finally:
        harness.close()
