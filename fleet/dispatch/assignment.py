"""One dispatch round: which available AGV takes which open job.

Each round builds a cost matrix of available AGVs x open jobs and solves it
with the Hungarian method (:func:`scipy.optimize.linear_sum_assignment`,
rectangular matrices allowed); :func:`greedy` is the nearest-vehicle baseline.

A pair (AGV i, job j) is **infeasible** when the load is heavier than the
AGV's capacity (``too_heavy``), when the pickup or the drop-off cannot be
reached over the grid (``unreachable``), or when the AGV's battery cannot do
the job and then reach the nearest charger with the reserve (``battery``, see
:meth:`fleet.energy.EnergyModel.can_complete`).

The cost of a feasible pair, in seconds::

    cost_ij = w.time * (finish_ij - now)                      # when the drop is done
            + w.lateness * max(0, finish_ij - deadline_j)      # expected lateness
            - bonus_j
    bonus_j = w.priority * priority_j                          # 30 s per priority point
            + w.urgency * clip(1 - slack_j / w.urgency_horizon_s, 0, 1)
            + w.age * (now - release_j)                        # waiting time: no starvation

where ``finish_ij`` = start (max of now and the AGV's ``available_at``) +
empty run + wait for the release + pick + loaded run + drop, and
``slack_j`` = deadline - now - (pick + loaded run + drop), the time to spare
with an AGV already at the pickup. The per-pair terms choose *which AGV*
serves a job (the earliest finish, with lateness counted five-fold); the
per-job bonus matters when there are more jobs than AGVs and chooses *which
jobs* are served this round (higher priority, tighter deadline, waiting
longer). Priority 100 is worth 300 s of driving; a job due now is worth
600 s more than one with 15 minutes to spare.

The solver first maximises the number of feasible pairs, then minimises the
total cost among those (infeasible entries become a large finite cost, and
pairs that land on one are dropped). Inputs are sorted by id before the
matrix is built, so the result, ties included, does not depend on the order
the caller lists AGVs and jobs in.

Example::

    result = assign(agvs, jobs, travel, now=t, chargers=charger_cells)
    for a in result.assignments:
        store.transition(a.job_id, JobState.ASSIGNED, at=t, agv=a.agv_id)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from types import MappingProxyType
from typing import Final

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from fleet.dispatch.travel import Cell, TravelModel
from fleet.energy import EnergyModel
from fleet.jobs import Job

__all__ = [
    "AgvSnapshot",
    "Assignment",
    "CostTable",
    "CostWeights",
    "Infeasible",
    "OpenJob",
    "Policy",
    "RoundResult",
    "assign",
    "build_costs",
    "greedy",
    "hungarian",
    "solve_min_cost",
]

_F64 = npt.NDArray[np.float64]


class Policy(StrEnum):
    """How a round is solved."""

    HUNGARIAN = "hungarian"
    GREEDY = "greedy"


class Infeasible(StrEnum):
    """Why one AGV cannot take one job this round."""

    TOO_HEAVY = "too_heavy"
    UNREACHABLE = "unreachable"
    BATTERY = "battery"


@dataclass(frozen=True, slots=True)
class AgvSnapshot:
    """An AGV as a round sees it.

    ``cell`` and ``energy_wh`` are where it is and what it holds when it
    becomes free at ``available_at`` (s of site time): for an idle AGV its
    cell and charge now (``available_at`` <= now), for a soon-free one the
    drop-off cell of its current job and its charge after it.
    """

    id: str
    cell: Cell
    energy_wh: float
    capacity_kg: float
    available_at: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.energy_wh) and self.energy_wh >= 0):
            raise ValueError(f"AGV {self.id!r}: energy_wh must be finite and >= 0, "
                             f"got {self.energy_wh}")
        if not (math.isfinite(self.capacity_kg) and self.capacity_kg > 0):
            raise ValueError(f"AGV {self.id!r}: capacity_kg must be > 0, got {self.capacity_kg}")
        if not math.isfinite(self.available_at):
            raise ValueError(f"AGV {self.id!r}: available_at must be finite, "
                             f"got {self.available_at}")


@dataclass(frozen=True, slots=True)
class OpenJob:
    """A job as a round sees it: stations resolved to grid cells."""

    id: str
    pickup: Cell
    dropoff: Cell
    mass_kg: float
    priority: int = 0
    release_time: float = 0.0
    deadline: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise ValueError(f"job {self.id!r}: mass_kg must be > 0, got {self.mass_kg}")
        times = (self.release_time,) + (() if self.deadline is None else (self.deadline,))
        if not all(math.isfinite(t) for t in times):
            raise ValueError(f"job {self.id!r}: release_time and deadline must be finite")

    @classmethod
    def from_job(cls, job: Job, station_cells: Mapping[str, Cell]) -> OpenJob:
        """The view of a stored job; ``station_cells`` maps station names to cells."""
        return cls(job.id, station_cells[job.pickup], station_cells[job.dropoff],
                   job.load.mass_kg, job.priority, job.release_time, job.deadline)


@dataclass(frozen=True, slots=True)
class CostWeights:
    """Weights of the cost (see the module docstring) and the action times it assumes.

    ``pick_s`` / ``drop_s`` (s) are the dwell times of the pick and drop
    actions; they should match the agents'.
    """

    time: float = 1.0                 # per second until the drop is done
    lateness: float = 5.0             # per second after the deadline
    priority: float = 30.0            # seconds per priority point (0..10)
    urgency: float = 600.0            # seconds, for a job with no slack left
    urgency_horizon_s: float = 900.0  # slack beyond which a job is not urgent
    age: float = 0.1                  # per second since release
    pick_s: float = 15.0
    drop_s: float = 15.0

    def __post_init__(self) -> None:
        for name in ("time", "lateness", "priority", "urgency", "age", "pick_s", "drop_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"CostWeights.{name} must be finite and >= 0, got {value}")
        if not self.urgency_horizon_s > 0:
            raise ValueError(f"urgency_horizon_s must be > 0 s, got {self.urgency_horizon_s}")


@dataclass(frozen=True, slots=True)
class Assignment:
    """One AGV given one job, with the round's estimates (s of site time)."""

    agv_id: str
    job_id: str
    cost: float
    pickup_eta: float
    finish_eta: float


@dataclass(frozen=True)
class CostTable:
    """The round's matrix: rows are AGVs, columns jobs, both sorted by id.

    ``cost`` is ``inf`` where the pair is infeasible and ``why`` then says
    which :class:`Infeasible` reason (the first that applies, in the order
    unreachable, too_heavy, battery); ``why`` is "" for feasible pairs.
    """

    agv_ids: tuple[str, ...]
    job_ids: tuple[str, ...]
    cost: _F64
    pickup_eta: _F64
    finish_eta: _F64
    why: npt.NDArray[np.str_]
    order: tuple[int, ...]  # column indices in greedy's job order

    def reasons(self, job_index: int) -> frozenset[Infeasible]:
        """Why no row can take column ``job_index`` (empty if some row can)."""
        col = self.why[:, job_index]
        if len(col) == 0 or np.isfinite(self.cost[:, job_index]).any():
            return frozenset()
        return frozenset(Infeasible(str(w)) for w in col)


@dataclass(frozen=True)
class RoundResult:
    """What a round decided.

    ``unassignable`` maps each job that no available AGV could take to the
    reasons (over all AGVs of the round); a job left out only because AGVs
    ran short is in neither.
    """

    assignments: tuple[Assignment, ...]
    unassignable: Mapping[str, frozenset[Infeasible]] = field(
        default_factory=lambda: MappingProxyType({}))

    @property
    def total_cost(self) -> float:
        """Sum of the chosen pairs' costs (s)."""
        return float(sum(a.cost for a in self.assignments))


_NO_CHARGER: Final = (0.0, 0.0)


def build_costs(agvs: Sequence[AgvSnapshot], jobs: Sequence[OpenJob], travel: TravelModel, *,
                now: float, energy: EnergyModel | None = None, chargers: Iterable[Cell] = (),
                weights: CostWeights | None = None) -> CostTable:
    """The cost matrix of one round (see the module docstring).

    ``chargers`` are the charger cells an AGV must still reach after the
    drop-off; with none given, only the reserve is checked. Raises
    ValueError on duplicate AGV or job ids.
    """
    energy = energy or EnergyModel()
    w = weights or CostWeights()
    agv_list = sorted(agvs, key=lambda a: a.id)
    job_list = sorted(jobs, key=lambda j: j.id)
    for kind, ids in (("AGV", [a.id for a in agv_list]), ("job", [j.id for j in job_list])):
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            raise ValueError(f"duplicate {kind} ids in one round: {dup}")
    charger_cells = tuple(chargers)
    n_a, n_j = len(agv_list), len(job_list)

    # Jobs share a few stations: each leg is looked up once per distinct station
    # (pair), and one field per pickup answers every AGV at once.
    agv_cells = np.array([a.cell for a in agv_list], dtype=np.int64).reshape(-1, 2)
    from_agvs: dict[Cell, tuple[_F64, _F64]] = {}
    loaded: dict[tuple[Cell, Cell], tuple[float, float]] = {}
    to_charger: dict[Cell, tuple[float, float]] = {}
    empty_m, empty_s = np.empty((n_a, n_j)), np.empty((n_a, n_j))
    loaded_m, loaded_s, charger_m, charger_s = (np.empty(n_j) for _ in range(4))
    for k, job in enumerate(job_list):
        if job.pickup not in from_agvs:
            from_agvs[job.pickup] = travel.legs(agv_cells, job.pickup)
        empty_m[:, k], empty_s[:, k] = from_agvs[job.pickup]
        route = (job.pickup, job.dropoff)
        if route not in loaded:
            loaded[route] = travel.leg(*route)
        loaded_m[k], loaded_s[k] = loaded[route]
        if job.dropoff not in to_charger:
            to_charger[job.dropoff] = min((travel.leg(job.dropoff, c) for c in charger_cells),
                                          default=_NO_CHARGER)
        charger_m[k], charger_s[k] = to_charger[job.dropoff]
    mass = np.array([j.mass_kg for j in job_list], dtype=np.float64)
    release = np.array([j.release_time for j in job_list], dtype=np.float64)
    deadline = np.array([math.inf if j.deadline is None else j.deadline for j in job_list])
    actions_s = w.pick_s + w.drop_s
    start = np.maximum(now, np.array([a.available_at for a in agv_list]))[:, None]
    # unreachable legs are inf and make inf - inf = nan here; those pairs are
    # marked infeasible below, whatever their arithmetic gave
    with np.errstate(invalid="ignore"):
        slack = deadline - now - (actions_s + loaded_s)
        urgency = np.where(np.isinf(deadline), 0.0,
                           np.clip(1.0 - slack / w.urgency_horizon_s, 0.0, 1.0))
        bonus = (w.priority * np.array([j.priority for j in job_list], dtype=np.float64)
                 + w.urgency * urgency + w.age * np.maximum(now - release, 0.0))
        pickup_eta = start + empty_s
        finish = np.maximum(pickup_eta, release[None, :]) + actions_s + loaded_s[None, :]
        lateness = np.maximum(finish - deadline[None, :], 0.0)
        cost = w.time * (finish - now) + w.lateness * lateness - bonus[None, :]
        duration = finish - start
        need_wh = (energy.wh_per_m() * (empty_m + charger_m[None, :])
                   + np.array([energy.wh_per_m(m) for m in mass])[None, :] * loaded_m[None, :]
                   + energy.base_power_w * (duration + charger_s[None, :]) / 3600.0
                   + 2 * energy.action_wh)
        have_wh = np.array([a.energy_wh for a in agv_list])[:, None]
        battery_ok = have_wh - need_wh >= energy.reserve_wh

    capacity = np.array([a.capacity_kg for a in agv_list])[:, None]
    heavy = mass[None, :] > capacity
    unreachable = ~(np.isfinite(empty_m) & np.isfinite(loaded_m)[None, :]
                    & np.isfinite(charger_m)[None, :])
    low = ~battery_ok
    why = np.full((n_a, n_j), "", dtype="<U11")
    # the last write wins: the most basic reason is the one reported
    why[low] = Infeasible.BATTERY.value
    why[heavy] = Infeasible.TOO_HEAVY.value
    why[unreachable] = Infeasible.UNREACHABLE.value
    cost = np.where(why == "", cost, np.inf)

    # greedy serves the most important jobs first
    order = sorted(range(n_j), key=lambda k: (-job_list[k].priority, deadline[k],
                                              release[k], job_list[k].id))
    return CostTable(tuple(a.id for a in agv_list), tuple(j.id for j in job_list), cost,
                     pickup_eta, finish, why, tuple(order))


def solve_min_cost(cost: npt.ArrayLike) -> list[tuple[int, int]]:
    """Row-column pairs of a rectangular cost matrix, ``inf`` marking forbidden pairs.

    Maximises the number of allowed pairs, then minimises their total cost.
    Rows or columns left over stay unpaired. Pairs come sorted by row.
    """
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 2:
        raise ValueError(f"a cost matrix must be 2-D, got shape {c.shape}")
    if np.isnan(c).any() or np.isneginf(c).any():
        raise ValueError("a cost matrix may hold finite costs and +inf only")
    allowed = np.isfinite(c)
    if c.size == 0 or not allowed.any():
        return []
    # Shift allowed costs to >= 1 and price a forbidden pair above any k allowed
    # ones: fewer forbidden pairs always wins, ties among those go to cost.
    shifted = c - c[allowed].min() + 1.0
    k = min(c.shape)
    big = k * float(shifted[allowed].max()) + 1.0
    rows, cols = linear_sum_assignment(np.where(allowed, shifted, big))
    return [(int(r), int(q)) for r, q in zip(rows, cols, strict=True) if allowed[r, q]]


def _assignment(table: CostTable, i: int, k: int) -> Assignment:
    return Assignment(table.agv_ids[i], table.job_ids[k], float(table.cost[i, k]),
                      float(table.pickup_eta[i, k]), float(table.finish_eta[i, k]))


def hungarian(table: CostTable) -> list[Assignment]:
    """The round's optimal assignment (most pairs, then least total cost), by AGV id."""
    return [_assignment(table, i, k) for i, k in solve_min_cost(table.cost)]


def greedy(table: CostTable) -> list[Assignment]:
    """The nearest-vehicle baseline: jobs in order of importance (priority, then
    deadline, release, id), each to the free feasible AGV that would finish it
    first (ties to the lower AGV id)."""
    free = np.ones(len(table.agv_ids), dtype=bool)
    chosen: list[Assignment] = []
    for k in table.order:
        candidates = np.where(free & np.isfinite(table.cost[:, k]))[0]
        if len(candidates) == 0:
            continue
        # argmin returns the first minimum: rows are sorted by id
        i = int(candidates[np.argmin(table.finish_eta[candidates, k])])
        free[i] = False
        chosen.append(_assignment(table, i, k))
    return sorted(chosen, key=lambda a: a.agv_id)


def assign(agvs: Sequence[AgvSnapshot], jobs: Sequence[OpenJob], travel: TravelModel, *,
           now: float, policy: Policy | str = Policy.HUNGARIAN, energy: EnergyModel | None = None,
           chargers: Iterable[Cell] = (), weights: CostWeights | None = None) -> RoundResult:
    """Decide one round: build the costs and solve them with ``policy``."""
    table = build_costs(agvs, jobs, travel, now=now, energy=energy, chargers=chargers,
                        weights=weights)
    solver = hungarian if Policy(policy) is Policy.HUNGARIAN else greedy
    pairs = tuple(solver(table))
    unassignable = {job_id: reasons for k, job_id in enumerate(table.job_ids)
                    if (reasons := table.reasons(k))}
    return RoundResult(pairs, MappingProxyType(unassignable))
