"""The dispatcher core: jobs in, VDA 5050 orders out, states in. No transport inside.

One :class:`Dispatcher` serves one site. It is driven from outside, in site
time (s): the simulator's runner calls it in lockstep; the zenoh service calls
it from its callbacks and a timer.

- :meth:`submit` checks a job (known, reachable stations; an AGV that can carry
  it), stores it durably and queues it. Bad input raises
  :class:`~fleet.errors.JobRejected` with a code and a reason; nothing is stored.
- :meth:`tick` runs what is due: a dispatch round (:mod:`fleet.dispatch.rounds`),
  then, every ``chores_period_s``, the chores (charging, parking, re-sending,
  :mod:`fleet.dispatch.chores`), the deadlock refuges (:mod:`fleet.dispatch.refuges`)
  and the progress watchdog (:mod:`fleet.dispatch.watchdog`).
- :meth:`on_state` follows an agent's VDA 5050 state (:mod:`fleet.dispatch.following`):
  order accepted or rejected, pick and drop started and finished, the order done; each
  job transition is written to the store *before* anything acts on it.
- :meth:`command` carries out an operator's command for one AGV (pause, resume, out of
  service, in service, charge now: :mod:`fleet.dispatch.operator`); :meth:`agv_status`
  and :meth:`agv_statuses` tell what the dispatcher knows of each AGV.
- :meth:`on_agent_lost` handles a vanished agent (:func:`fleet.dispatch.watchdog.agent_lost`):
  a job not yet picked up goes back to the queue; a job whose load may be on board goes
  to RECOVERY (never lost, never silently redone).

The class is a facade: what it knows is one :class:`~fleet.dispatch.fleet_state.FleetState`,
and each policy is a module of functions of it. Outgoing messages collect in an outbox
(:meth:`take_outgoing`), events for logs and viewers in :meth:`take_events`.

Reassignment is allowed until pickup. A job assigned to a *soon-free* AGV (one
still finishing its previous drop) waits as that AGV's pending job, and later
rounds may move it to an AGV that becomes free sooner; an AGV driving to a
parking spot is pre-empted (cancelOrder, then the job's order). An order
already sent is taken back only when its AGV is lost or rejects it.

Restart: a dispatcher built on an existing store re-binds every open job to
its AGV and resynchronises from the first state each agent sends (see
:mod:`fleet.dispatch.following`).

Example::

    dispatcher = Dispatcher(site, JobStore(path))
    dispatcher.submit(JobSpec(pickup="roll-store", dropoff="press-1-feed",
                              load=Load(mass_kg=900)), at=0.0)
    dispatcher.tick(0.0)
    for out in dispatcher.take_outgoing(): send(out)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from datetime import datetime

from fleet.dispatch.admission import check_job, check_submission
from fleet.dispatch.chores import (
    care_for_charging,
    care_for_idle,
    lift_expired_blocks,
    resend_if_unheard,
)
from fleet.dispatch.config import DispatcherConfig
from fleet.dispatch.fleet_state import FleetState, Outgoing, log
from fleet.dispatch.fleet_view import AgvMode, AgvRecord
from fleet.dispatch.following import bind_open_jobs, follow_state
from fleet.dispatch.operator import agv_status, carry_out
from fleet.dispatch.recovery import RecoveryOutcome, resolve_recovery
from fleet.dispatch.refuges import break_deadlocks
from fleet.dispatch.rounds import run_round
from fleet.dispatch.sending import send_cancel, send_move
from fleet.dispatch.store import JobStore, Submission
from fleet.dispatch.watchdog import agent_lost, watch_progress
from fleet.energy import EnergyModel
from fleet.errors import AgvCommandRejected, JobRejected, RejectCode
from fleet.jobs import LOAD_MAY_BE_ON_BOARD, Job, JobSpec, JobState
from fleet.protocol.agvs_api import AgvCommandKind, AgvStatus
from fleet.protocol.topics import Subtopic
from fleet.protocol.vda5050 import InstantActions, State
from fleet.protocol.wire import site_timestamp
from fleet.site import AgvConfig, Site
from fleet.telemetry.frames import FleetEvent
from planner.grid import GridMap

__all__ = ["Dispatcher", "DispatcherConfig", "Outgoing"]


class Dispatcher:
    """The transport-free dispatcher of one site (see the module docstring).

    ``agvs`` defaults to the site's fleet, ``travel_grid`` to the site's map inflated by
    the largest AGV radius; ``timestamp`` turns site time (s) into message timestamps;
    ``start_time`` (s) is the site time the dispatcher starts at.
    """

    def __init__(self, site: Site, store: JobStore, *,
                 config: DispatcherConfig | None = None,
                 energy: EnergyModel | None = None,
                 agvs: Sequence[AgvConfig] | None = None,
                 travel_grid: GridMap | None = None,
                 timestamp: Callable[[float], datetime] = site_timestamp,
                 start_time: float = 0.0) -> None:
        fs = self._fleet = FleetState(site, store, config=config, energy=energy, agvs=agvs,
                                      travel_grid=travel_grid, timestamp=timestamp,
                                      start_time=start_time)
        self.site = fs.site
        self.store = fs.store
        self.config = fs.config
        self.energy = fs.energy
        self.grid = fs.grid
        self.travel = fs.travel
        self.orders = fs.orders
        self.traffic = fs.traffic
        self.counters = fs.counters
        bind_open_jobs(fs)

    @property
    def now(self) -> float:
        """The latest site time (s) the dispatcher has been told of."""
        return self._fleet.now

    @now.setter
    def now(self, value: float) -> None:
        self._fleet.now = value

    # ================================================================ job API
    def submit(self, spec: JobSpec, *, at: float) -> Submission:
        """Check (:func:`~fleet.dispatch.admission.check_submission`, then
        :func:`~fleet.dispatch.admission.check_job`), store and queue a job; JobRejected (and
        nothing stored) if it cannot be done. A repeated ``client_id`` is answered with the
        first submission, unchecked."""
        fs = self._fleet
        existing = spec.client_id and fs.store.find_client_id(spec.client_id)
        if not existing:
            # a repeated submission is answered as it was, however late it comes
            check_submission(spec, now=at)
            check_job(spec, station_cells=fs.cells, travel=fs.travel,
                      capacities_kg=[r.config.payload_kg for r in fs.agvs.values()],
                      chargers=[fs.cells[c.name] for c in fs.chargers],
                      energy=fs.energy)
        sub = fs.store.submit(spec, at=at)
        if not sub.duplicate:
            fs.round_needed = True
            fs.event(at, "job_submitted", f"{sub.job.id} {spec.kind} "
                     f"{spec.pickup} -> {spec.dropoff}", job_id=sub.job.id)
        return sub

    def cancel(self, job_id: str, *, at: float) -> Job:
        """Cancel a job not yet picked up; raises JobRejected(not_cancellable) otherwise."""
        fs = self._fleet
        job = fs.store.get(job_id)
        if job.state in LOAD_MAY_BE_ON_BOARD:
            raise JobRejected(RejectCode.NOT_CANCELLABLE,
                              f"job {job_id} is {job.state}: its load may be on board")
        if not job.is_open:
            raise JobRejected(RejectCode.NOT_CANCELLABLE, f"job {job_id} is already {job.state}")
        record = fs.agvs.get(job.assigned_agv or "")
        job = fs.store.transition(job_id, JobState.CANCELLED, at=at, reason="cancelled")
        if record is not None:
            if record.pending_job_id == job_id:
                record.pending_job_id = None
            if record.job_id == job_id:
                send_cancel(fs, record, at)
        fs.event(at, "job_transition", f"{job_id} cancelled", job_id=job_id)
        return job

    def resolve_recovery(self, job_id: str, outcome: RecoveryOutcome | str, *, actor: str,
                         note: str = "", at: float) -> Job:
        """An operator's decision on a job in RECOVERY (see :mod:`fleet.dispatch.recovery`):
        DONE, CANCELLED or FAILED, recorded with ``actor``; its AGV may take jobs again."""
        return resolve_recovery(self._fleet, job_id, outcome, actor=actor, note=note, at=at)

    def job(self, job_id: str) -> Job:
        """The stored job (UnknownJobError if there is none)."""
        return self._fleet.store.get(job_id)

    # ============================================================= AGV views
    @property
    def agv_ids(self) -> tuple[str, ...]:
        """The serial numbers of the fleet, in site order."""
        return tuple(self._fleet.agvs)

    def agv(self, serial: str) -> AgvRecord:
        """The dispatcher's record of one AGV (read it, do not change it)."""
        return self._fleet.agvs[serial]

    def agv_status(self, serial: str) -> AgvStatus:
        """What the AGV API tells of one AGV (AgvCommandRejected ``unknown_agv`` if none)."""
        record = self._fleet.agvs.get(serial)
        if record is None:
            raise AgvCommandRejected("unknown_agv", f"no AGV {serial!r} in this fleet")
        return agv_status(self._fleet, record)

    def agv_statuses(self) -> tuple[AgvStatus, ...]:
        """Every AGV's status, in site order."""
        return tuple(agv_status(self._fleet, r) for r in self._fleet.agvs.values())

    # ======================================================= operators' commands
    def command(self, serial: str, command: AgvCommandKind, *, by: str, at: float,
                reason: str | None = None) -> AgvStatus:
        """Carry out an operator's command for one AGV (:mod:`fleet.dispatch.operator`):
        pause, resume, out of service, in service, charge now; recorded with ``by``.
        AgvCommandRejected, and nothing changed, if it cannot be done."""
        record = carry_out(self._fleet, serial, command, by=by, at=at, reason=reason)
        if command is AgvCommandKind.OUT_OF_SERVICE and record.mode is AgvMode.IDLE:
            # to a parking spot now, not at the next chores
            care_for_idle(self._fleet, record, at)
        return agv_status(self._fleet, record)

    def limit_instant_actions(self, serial: str, refusal: Callable[[str], str | None]) -> None:
        """Ask ``refusal(action_type)`` before an operator's command sends ``serial`` an
        instant action (a vendor AGV does only what its factsheet lists): a reason refuses
        the command (AgvCommandRejected), None lets it through."""
        self._fleet.instant_limits[serial] = refusal

    def take_outgoing(self) -> list[Outgoing]:
        """The messages to send, oldest first; the outbox is emptied."""
        fs = self._fleet
        out, fs.outbox = fs.outbox, []
        return out

    def take_events(self) -> list[FleetEvent]:
        """Events since the last call, oldest first."""
        fs = self._fleet
        out, fs.events = fs.events, []
        return out

    # ================================================================ states
    def on_state(self, state: State, *, at: float) -> None:
        """Follow one agent's state: job transitions (stored first), freed AGVs, errors."""
        fs = self._fleet
        record = fs.agvs.get(state.serial_number)
        if record is None:
            log.warning("state from unknown AGV %r dropped", state.serial_number)
            return
        fs.now = max(fs.now, at)
        follow_state(fs, record, state, at)

    def on_agent_lost(self, serial: str, *, at: float) -> None:
        """The agent's liveliness token is gone: requeue or flag its job, free what it held."""
        record = self._fleet.agvs.get(serial)
        if record is None or record.mode is AgvMode.LOST:
            return
        agent_lost(self._fleet, record, at)

    # ================================================================= ticks
    def tick(self, now: float, *, round_now: bool = False) -> list[Outgoing]:
        """Run what is due at site time ``now`` (s) and return the outbox; ``round_now``: a
        round, if one is needed, however recent the last one (a job just submitted)."""
        fs = self._fleet
        fs.now = now
        if fs.round_needed and (round_now or now - fs.last_round >= fs.config.round_period_s):
            run_round(fs, now)
        # the per-AGV chores need no finer grain than the states that feed them
        if now - fs.last_chores < fs.config.chores_period_s:
            return self.take_outgoing()
        fs.last_chores = now
        lift_expired_blocks(fs, now)
        if fs.config.coordination:
            break_deadlocks(fs, now)
        for record in fs.agvs.values():
            if record.mode is AgvMode.IDLE and record.pending_job_id is None:
                care_for_idle(fs, record, now)
            elif record.mode is AgvMode.CHARGING:
                care_for_charging(fs, record, now)
            resend_if_unheard(fs, record, now)
            watch_progress(fs, record, now)
        return self.take_outgoing()

    # ============================================================ by hand
    def send_move(self, serial: str, goals: Sequence[tuple[str, float, float]], *,
                  at: float) -> None:
        """Send an AGV with no job through (node id, x m, y m) goals (a manual move)."""
        send_move(self._fleet, self._fleet.agvs[serial], goals, at=at)

    def send_instant(self, serial: str, message: InstantActions) -> None:
        """Queue an instant-actions message built elsewhere (traffic coordination)."""
        self._fleet.outbox.append(Outgoing(serial, Subtopic.INSTANT_ACTIONS, message))
