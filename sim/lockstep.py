"""The world's side of a lockstep run, shared by the in-process runner and the world node.

:class:`sim.runner.FleetRunner` (one process) and :class:`sim.world_node.WorldNode` (over
zenoh) keep the same books with the same code, so that one site, seed and fleet give the
same KPIs in both:

- :func:`release_spec`: the job a production-plan release becomes;
- :class:`FleetLedger`: the batteries (integrated from the world's odometers and what each
  agent has on board and whether it charges), the busy ticks, charger visits, releases and
  rejections, the trajectory digest, and :meth:`FleetLedger.kpis` at the end.

Example::

    ledger = FleetLedger(site, agv_configs, dt=0.1)
    result = world.step(commands)
    ledger.integrate(result.state, load_kg, charging)     # arrays in the world's AGV order
    ledger.count_busy(busy)
    kpis = ledger.kpis(..., jobs=store.jobs(), counters=dispatcher.counters, end=3600.0)
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fleet.jobs import Job, JobSpec, Load
from fleet.site import AgvConfig, Site
from sim.battery import BatteryBank
from sim.kpi import Kpis, summarise_jobs
from sim.production import JobRelease
from sim.world import World, WorldState

__all__ = ["FleetLedger", "RunLabels", "release_spec", "traffic_extra"]

# KPI fields that differ from run to run of one seed: kept out of the digest.
_WALL_FIELDS = ("wall_seconds", "real_time_factor")


def traffic_extra(counters: Mapping[str, int]) -> dict[str, float]:
    """The KPIs' ``extra`` of a coordinated run, from the dispatcher's counters merged with
    its traffic desk's (``deadlocks_detected``, ``zone_leases``): the same for the runner
    and the world node, so that both runtimes report the same figures."""
    return {"deadlocks_detected": float(counters["deadlocks_detected"]),
            "evacuations": float(counters.get("evacuations", 0)),
            "no_route_refuges": float(counters.get("no_route_refuges", 0)),
            "parking_abandoned": float(counters.get("parking_abandoned", 0)),
            "ways_blocked": float(counters.get("ways_blocked", 0)),
            "zone_leases": float(counters["zone_leases"])}


def release_spec(release: JobRelease) -> JobSpec:
    """The job a release of the production plan is submitted as."""
    return JobSpec(client_id=release.client_id, kind=release.kind, pickup=release.pickup,
                   dropoff=release.dropoff, priority=release.priority,
                   release_time=release.release_t, deadline=release.deadline_t,
                   load=Load(mass_kg=release.mass_kg, type=str(release.kind)))


@dataclass(frozen=True)
class RunLabels:
    """What a run was, for the KPI record: seed, policy name, coordination on or off."""

    seed: int
    policy: str
    coordination: bool


class FleetLedger:
    """The world-side books of one run, in the world's AGV order (see the module docstring)."""

    def __init__(self, site: Site, agvs: Sequence[AgvConfig], *, dt: float) -> None:
        self.site = site
        self.ids = tuple(a.id for a in agvs)
        self.dt = float(dt)
        self.battery = BatteryBank(site.energy, [a.battery_wh * a.battery_soc for a in agvs])
        self.busy_ticks = np.zeros(len(self.ids))
        self.charging_visits = 0
        self.released = 0
        self.rejected = 0
        self._was_charging = np.zeros(len(self.ids), dtype=bool)
        self._hash = hashlib.sha256()

    def integrate(self, state: WorldState, load_kg: npt.NDArray[np.float64],
                  charging: npt.NDArray[np.bool_]) -> None:
        """One step of the batteries after the world's step to ``state``; ``load_kg`` and
        ``charging`` are what the agents hold now (after the messages they were sent)."""
        self.battery.step(state.odometer_m, load_kg, charging, self.dt)
        self.charging_visits += int(np.count_nonzero(charging & ~self._was_charging))
        self._was_charging = charging
        self._hash.update(state.agv_pose.tobytes())

    def count_busy(self, busy: Sequence[bool] | npt.NDArray[np.bool_]) -> None:
        """Add one tick to each AGV that was busy in it."""
        self.busy_ticks += np.asarray(busy, dtype=bool)

    def energy_wh(self, index: int) -> float:
        """AGV ``index``'s charge now, Wh."""
        return float(self.battery.energy_wh[index])

    def kpis(self, labels: RunLabels, *, world: World, jobs: list[Job],
             counters: Mapping[str, int], end: float, wall: float) -> Kpis:
        """The run's KPIs at site time ``end`` (s) after ``wall`` seconds of wall time."""
        summary = summarise_jobs(jobs, now=end)
        by_state: dict[str, int] = summary["by_state"]  # type: ignore[assignment]
        open_states: dict[str, int] = summary["open"]  # type: ignore[assignment]
        counts = world.monitor.counts()
        state = world.state()
        ticks = max(round(end / self.dt), 1)
        return Kpis(
            site=self.site.name, agvs=len(self.ids), seed=labels.seed,
            policy=labels.policy, coordination=labels.coordination,
            sim_seconds=end, wall_seconds=wall,
            jobs_released=self.released, jobs_rejected=self.rejected,
            jobs_completed=by_state.get("DONE", 0), jobs_failed=by_state.get("FAILED", 0),
            jobs_cancelled=by_state.get("CANCELLED", 0),
            jobs_in_recovery=by_state.get("RECOVERY", 0),
            backlog=sum(open_states.values()), backlog_by_state=open_states,
            # a world stopped at tick 0 has done nothing in no time: 0 per hour
            completed_per_hour=by_state.get("DONE", 0) / (end / 3600.0) if end > 0 else 0.0,
            lead_time_mean_s=float(summary["lead_mean"]),  # type: ignore[arg-type]
            lead_time_p95_s=float(summary["lead_p95"]),  # type: ignore[arg-type]
            late_jobs=int(summary["late"]),  # type: ignore[call-overload]
            utilisation=float(self.busy_ticks.mean() / ticks),
            distance_m=float(state.odometer_m.sum()),
            energy_wh=float(self.battery.used_wh.sum()),
            charged_wh=float(self.battery.charged_wh.sum()),
            charging_visits=self.charging_visits,
            collisions=int(sum(counts.values())), collisions_by_kind=dict(counts),
            min_agv_separation_m=world.min_agv_separation_m,
            min_person_separation_m=world.min_person_separation_m,
            stuck_events=counters.get("stuck_events", 0),
            orders_rejected=counters.get("orders_rejected", 0),
            # an unresolved deadlock is a stuck event: an AGV with a job and no progress for
            # over 120 s
            deadlocks_unresolved=counters.get("stuck_events", 0),
        )

    def digest(self, kpis: Kpis) -> str:
        """The trajectory-and-KPI digest (sha256 hex) of the run, wall-clock figures left out."""
        stable = {k: v for k, v in kpis.as_dict().items() if k not in _WALL_FIELDS}
        self._hash.update(repr(sorted(stable.items())).encode())
        return self._hash.hexdigest()
