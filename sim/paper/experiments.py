"""The paper's experiments and the random-map study, as plain functions returning rows.

- :class:`Layout`: a map with its start and goal cells; :func:`layouts` the
  reconstruction of the paper's map and the two paper-style maps.
- :func:`table1`: traditional A* (8-connected, corners allowed, unsmoothed) against
  improved A* (obstacle-rate weight, strict corners, smoothed) on each layout:
  length, search time, nearest obstacle, turns, expansions and the cells expanded.
- :func:`table_dwa`: classic against improved DWA, start to goal with no global
  path, among unknown static obstacles (section 3.2).
- :func:`table3`: improved A* alone (a path follower that senses nothing),
  improved DWA alone and the fusion planner, with unknown static obstacles on
  the global path and one moving obstacle crossing it (Table 3); classic DWA as
  a fourth row.
- :func:`random_study`: the fusion planner against improved and classic DWA on
  seeded random maps (20 x 20 and 50 x 50) with random unknown and moving obstacles.

Every function is deterministic for its seed. Timings (search time) are wall
clock and vary from machine to machine; nothing else does.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from planner.astar import SearchWorkspace
from planner.astar_kernel import N_POS, N_STAMP
from planner.dwa import DwaConfig
from planner.errors import PlannerError
from planner.fusion import FusionPlanner
from planner.global_planner import GlobalPlan, plan_path
from planner.grid import GridMap
from sim.paper.controllers import DwaController, FusionController
from sim.paper.maps import (
    PAPER_GOAL_CELL,
    PAPER_START_CELL,
    RECON_GOAL_CELL,
    RECON_START_CELL,
    paper_map_a,
    paper_map_b,
    paper_map_r,
    random_map,
)
from sim.paper.world import Controller, Episode, Mover, Scenario, run_episode

__all__ = [
    "MET_WITHIN_M",
    "RADIUS",
    "RANDOM_CONTROLLERS",
    "Layout",
    "PlanRow",
    "RunRow",
    "TrialRow",
    "dress",
    "expanded_cells",
    "layouts",
    "obstacles_met",
    "paper_scenario",
    "planned_path",
    "random_study",
    "table1",
    "table3",
    "table_dwa",
]

#: footprint radius of the AGV in every experiment, m
RADIUS = 0.3
#: an obstacle whose gap to the footprint came under this (m) was met on the way
MET_WITHIN_M = 1.0
_TIME_REPEATS = 21
#: the controllers of the random study, in the order they run on each map
RANDOM_CONTROLLERS = ("fusion", "improved DWA", "traditional DWA")


@dataclass(frozen=True, eq=False)
class Layout:
    """A map of the experiments with its start and goal cells (x, y).

    ``reconstruction``: the map stands for the paper's own (its size, start-goal
    distance and path lengths), not only for its style.
    """

    name: str
    grid: GridMap
    start: tuple[int, int] = PAPER_START_CELL
    goal: tuple[int, int] = PAPER_GOAL_CELL
    reconstruction: bool = False

    def poses(self) -> tuple[tuple[float, float, float], tuple[float, float, None]]:
        """Start pose (m, facing the goal) and goal (m, any heading)."""
        s = self.grid.cell_to_world(*self.start)
        g = self.grid.cell_to_world(*self.goal)
        return (s[0], s[1], math.atan2(g[1] - s[1], g[0] - s[0])), (g[0], g[1], None)


def layouts() -> dict[str, Layout]:
    """The reconstruction (``R``) and the paper-style maps ``A`` and ``B``, by name."""
    return {"R": Layout("R", paper_map_r(), RECON_START_CELL, RECON_GOAL_CELL, True),
            "A": Layout("A", paper_map_a()),
            "B": Layout("B", paper_map_b())}


@dataclass(frozen=True, eq=False)
class PlanRow:
    """One global plan of Table 1 (lengths m, times ms, angles degrees)."""

    map_name: str
    method: str
    length_m: float
    search_ms: float
    total_ms: float
    min_clearance_m: float
    turns: int
    total_turn_deg: float
    expanded: int
    plan: GlobalPlan
    expanded_mask: npt.NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class RunRow:
    """One driven run: which controller, its episode, and the fusion's counters."""

    name: str
    episode: Episode
    replans: int = 0
    recoveries: int = 0
    global_path: npt.NDArray[np.float64] | None = None


@dataclass(frozen=True)
class TrialRow:
    """One random-map trial of one controller: map ``trial`` of its size drawn from
    ``seed``; ``dressed`` False: the same map driven again without its unknown discs and
    movers (see :func:`random_study`)."""

    size: int
    trial: int
    controller: str
    obstacle_rate: float
    reached: bool
    collisions: int
    length_m: float
    time_s: float
    contacts: tuple[str, ...] = ()
    contact_speeds: tuple[float, ...] = ()
    discs_met: int = 0
    movers_met: int = 0
    dressed: bool = True
    seed: int = 1

    @property
    def success(self) -> bool:
        """Reached the goal without a single collision."""
        return self.reached and self.collisions == 0


def _median_ms(fn: Callable[[], GlobalPlan], attr: str) -> float:
    times: list[float] = [getattr(fn(), attr) for _ in range(_TIME_REPEATS)]
    return statistics.median(times) * 1e3


def expanded_cells(grid: GridMap, plan: Callable[[SearchWorkspace], GlobalPlan]
                   ) -> npt.NDArray[np.bool_]:
    """The cells (``[y, x]``) a search expanded: ``plan`` runs it in a fresh workspace,
    whose node table then marks every node taken off the open list as closed."""
    ws = SearchWorkspace.for_grid(grid)
    plan(ws)
    nodes = ws.nodes
    # a fresh workspace has run one query: every node it touched bears the newest stamp
    closed = (nodes[:, N_STAMP] == nodes[:, N_STAMP].max()) & (nodes[:, N_POS] < 0)
    mask: npt.NDArray[np.bool_] = closed.reshape(grid.height + 2, grid.width + 2)[1:-1, 1:-1]
    return mask.copy()


def table1(maps: dict[str, Layout]) -> list[PlanRow]:
    """Traditional against improved A* on each layout, its start cell to its goal cell."""
    rows = []
    for name, lay in maps.items():
        for method, kw in (("traditional A*", {"method": "astar", "corners": "allow",
                                               "smooth": False}),
                           ("improved A*", {"method": "improved", "corners": "strict",
                                            "smooth": True})):
            def plan(ws: SearchWorkspace | None = None, kw: dict[str, object] = kw,
                     lay: Layout = lay) -> GlobalPlan:
                return plan_path(lay.grid, lay.start, lay.goal, workspace=ws,
                                 **kw)  # type: ignore[arg-type]

            p = plan()
            rows.append(PlanRow(name, method, p.metrics.length_m,
                                _median_ms(plan, "search_time_s"), _median_ms(plan, "time_s"),
                                p.metrics.min_clearance_m, p.metrics.turns,
                                math.degrees(p.metrics.total_turn_rad), p.expanded, p,
                                expanded_cells(lay.grid, plan)))
    return rows


def _along(world: npt.NDArray[np.float64], s: float) -> tuple[npt.NDArray[np.float64],
                                                              npt.NDArray[np.float64]]:
    """The point at arc length ``s`` (m) on a polyline, and the unit tangent there."""
    seg = np.diff(world, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
    u = seg[i] / max(lens[i], 1e-12)
    return world[i] + u * (s - cum[i]), u


def dress(grid: GridMap, world_path: npt.NDArray[np.float64], *,
          unknown_at: tuple[float, ...], unknown_radius: float, movers_at: tuple[float, ...],
          mover_speeds: tuple[float, ...], mover_offsets_s: tuple[float, ...] = (),
          cruise_mps: float = 1.0) -> tuple[npt.NDArray[np.float64], tuple[Mover, ...]]:
    """Unknown discs on the path and movers crossing it, at fractions of its length.

    An unknown disc goes at the nearest point (within 15 % of the length) where the
    known map leaves room to pass beside it; a fraction with no such point gets
    none. A mover crosses the path square to it, 3 m either side, timed to be on
    the path when an AGV cruising at ``cruise_mps`` gets there (plus its offset).
    """
    seg = np.diff(world_path, axis=0)
    length = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    discs = []
    for frac in unknown_at:
        best = None
        for ds in np.arange(0.0, 0.15 * length, 0.1):
            for s in (frac * length + ds, frac * length - ds):
                if not 1.5 <= s <= length - 1.5:
                    continue
                p, _ = _along(world_path, s)
                if grid.clearance_at(float(p[0]), float(p[1])) >= unknown_radius + 2 * RADIUS + 0.1:
                    best = p
                    break
            if best is not None:
                break
        if best is not None:
            discs.append((float(best[0]), float(best[1]), unknown_radius))
    movers = []
    for i, (frac, speed) in enumerate(zip(movers_at, mover_speeds, strict=True)):
        s = frac * length
        p, u = _along(world_path, s)
        n = np.array([-u[1], u[0]])
        a, b = p - 3.0 * n, p + 3.0 * n
        arrive = s / cruise_mps + (mover_offsets_s[i] if i < len(mover_offsets_s) else 0.0)
        period = 2 * 6.0 / speed
        # at t = arrive the mover has gone 3 m from a: it is on the path
        phase = (3.0 / speed - arrive) % period
        movers.append(Mover((float(a[0]), float(a[1])), (float(b[0]), float(b[1])), speed,
                            0.3, phase))
    return np.array(discs).reshape(-1, 3), tuple(movers)


def planned_path(grid: GridMap, start: tuple[float, float, float],
                 goal: tuple[float, float, float | None]) -> npt.NDArray[np.float64]:
    """The key points (m) the fusion planner would follow from ``start``, before it has
    sensed anything: the improved A* path as the AGV will drive it."""
    probe = FusionPlanner(grid, goal)
    return probe.step(start, (0.0, 0.0), None, t=0.0).decision.path


def paper_scenario(lay: Layout, *, unknown: bool, mover: bool) -> Scenario:
    """The paper's set-up on ``lay``: three unknown discs on the global path, one person
    crossing it at 0.5 m/s, from the layout's start cell to its goal cell."""
    grid = lay.grid
    start, goal = lay.poses()
    discs, movers = dress(grid, planned_path(grid, start, goal),
                          unknown_at=(0.3, 0.55, 0.8) if unknown else (),
                          unknown_radius=0.4, movers_at=(0.45,) if mover else (),
                          mover_speeds=(0.5,) if mover else ())
    return Scenario(grid, start, goal, unknown=discs, movers=movers, name=grid.name)


def _run(name: str, scn: Scenario, ctl: Controller, max_time_s: float) -> RunRow:
    ep = run_episode(scn, ctl, radius=RADIUS, max_time_s=max_time_s)
    if isinstance(ctl, FusionController):
        return RunRow(name, ep, ctl.planner.replans, ctl.planner.recoveries, ctl.first_path)
    return RunRow(name, ep)


def table_dwa(lay: Layout, *, max_time_s: float = 120.0) -> list[RunRow]:
    """Classic against improved DWA, start to goal, among the unknown static discs."""
    grid = lay.grid
    scn = paper_scenario(lay, unknown=True, mover=False)
    return [_run("traditional DWA", scn, DwaController(grid, scn.goal,
                                                      config=DwaConfig(mode="classic")),
                 max_time_s),
            _run("improved DWA", scn, DwaController(grid, scn.goal, config=DwaConfig()),
                 max_time_s)]


def table3(lay: Layout, *, max_time_s: float = 120.0) -> list[RunRow]:
    """Improved A* alone, improved DWA alone, fusion (and classic DWA), unknown + moving."""
    grid = lay.grid
    scn = paper_scenario(lay, unknown=True, mover=True)
    return [
        _run("improved A* alone", scn, FusionController(grid, scn.goal, blind=True),
             max_time_s),
        _run("improved DWA alone", scn, DwaController(grid, scn.goal, config=DwaConfig()),
             max_time_s),
        _run("fusion (improved A* + improved DWA)", scn, FusionController(grid, scn.goal),
             max_time_s),
        _run("traditional DWA alone", scn,
             DwaController(grid, scn.goal, config=DwaConfig(mode="classic")), max_time_s),
    ]


def _random_scenario(rng: np.random.Generator, size: int) -> Scenario | None:
    rate = float(rng.uniform(0.10, 0.25))
    start, goal = (1, 1), (size - 2, size - 2)
    grid = random_map(rng, size, rate, start, goal, name=f"random-{size}")
    try:
        plan_path(grid.inflate(RADIUS), start, goal, method="improved")
    except PlannerError:
        return None
    s, g = grid.cell_to_world(*start), grid.cell_to_world(*goal)
    start_pose, goal_pose = (s[0], s[1], math.pi / 4), (g[0], g[1], None)
    world = planned_path(grid, start_pose, goal_pose)
    n_unknown, n_movers = (2, 1) if size <= 20 else (5, 3)
    discs, movers = dress(
        grid, world,
        unknown_at=tuple(float(f) for f in np.sort(rng.uniform(0.2, 0.85, n_unknown))),
        unknown_radius=float(rng.uniform(0.3, 0.5)),
        movers_at=tuple(float(f) for f in rng.uniform(0.2, 0.8, n_movers)),
        mover_speeds=tuple(float(v) for v in rng.uniform(0.3, 0.8, n_movers)),
        mover_offsets_s=tuple(float(o) for o in rng.uniform(-3.0, 3.0, n_movers)))
    return Scenario(grid, start_pose, goal_pose, unknown=discs, movers=movers,
                    name=grid.name)


def obstacles_met(scn: Scenario, ep: Episode, *, within_m: float = MET_WITHIN_M
                  ) -> tuple[int, int]:
    """How many of the scenario's unknown discs and movers the AGV of ``ep`` came within
    ``within_m`` of (gap between the footprint's edge and the obstacle's, m): the ones it
    had to deal with, which differ between controllers that take different ways."""
    xy = ep.poses[:, :2]
    discs = 0
    for ux, uy, ur in scn.unknown:
        gap = np.hypot(xy[:, 0] - ux, xy[:, 1] - uy) - ur - RADIUS
        discs += bool(gap.size and gap.min() < within_m)
    movers = 0
    for m, mover in enumerate(scn.movers):
        track = ep.mover_tracks[:, m, :]
        gap = np.hypot(xy[:, 0] - track[:, 0], xy[:, 1] - track[:, 1]) - mover.radius - RADIUS
        movers += bool(gap.size and gap.min() < within_m)
    return discs, movers


def random_study(maps_per_size: int, *, sizes: tuple[int, ...] = (20, 50),
                 seeds: tuple[int, ...] = (1,), clear_pairs: bool = False,
                 progress: Callable[[str], None] | None = None) -> list[TrialRow]:
    """The fusion planner against improved and classic DWA on ``maps_per_size`` random maps
    of each size for each of ``seeds`` (the controllers of :data:`RANDOM_CONTROLLERS`, on
    the same maps).

    Map ``i`` of size ``n`` comes from its own child stream of its seed, so adding maps
    or seeds never changes the others. Time limits: 6 s per metre of map side. With
    ``clear_pairs``, a map on which the fusion and improved DWA both succeeded is driven
    again by those two without its unknown discs and movers (rows with ``dressed``
    False): what dealing with them cost each, measured on the same map.
    """
    if not seeds:
        raise ValueError("the random study needs at least one seed")
    rows: list[TrialRow] = []
    for seed in seeds:
        root = np.random.SeedSequence(seed)
        for size, seq in zip(sizes, root.spawn(len(sizes)), strict=True):
            for trial, child in enumerate(seq.spawn(maps_per_size)):
                rng = np.random.default_rng(child)
                scn = None
                for _ in range(50):  # bounded: a map without a path is drawn again
                    scn = _random_scenario(rng, size)
                    if scn is not None:
                        break
                if scn is None:
                    continue
                t0 = time.perf_counter()
                rows += _study_map(scn, size, seed, trial, clear_pairs=clear_pairs)
                if progress is not None:
                    progress(f"seed {seed}, {size} x {size} map {trial + 1}/{maps_per_size} "
                             f"({time.perf_counter() - t0:.1f} s)")
    return rows


def _study_map(scn: Scenario, size: int, seed: int, trial: int, *, clear_pairs: bool
               ) -> list[TrialRow]:
    """Each controller of :data:`RANDOM_CONTROLLERS` on one random map; with
    ``clear_pairs``, a map the fusion and improved DWA both succeeded on is driven again
    by those two without its unknown discs and movers."""
    ctls: tuple[Controller, ...] = (
        FusionController(scn.grid, scn.goal),
        DwaController(scn.grid, scn.goal, config=DwaConfig()),
        DwaController(scn.grid, scn.goal, config=DwaConfig(mode="classic")))
    done = {name: _trial(scn, size, seed, trial, name, ctl, dressed=True)
            for name, ctl in zip(RANDOM_CONTROLLERS, ctls, strict=True)}
    rows = list(done.values())
    if clear_pairs and done["fusion"].success and done["improved DWA"].success:
        clear = replace(scn, unknown=np.zeros((0, 3)), movers=())
        rows.append(_trial(clear, size, seed, trial, "fusion",
                           FusionController(clear.grid, clear.goal), dressed=False))
        rows.append(_trial(clear, size, seed, trial, "improved DWA",
                           DwaController(clear.grid, clear.goal, config=DwaConfig()),
                           dressed=False))
    return rows


def _trial(scn: Scenario, size: int, seed: int, trial: int, name: str, ctl: Controller, *,
           dressed: bool) -> TrialRow:
    """One controller's drive on one random map (6 s per metre of map side)."""
    ep = run_episode(scn, ctl, radius=RADIUS, max_time_s=6.0 * size)
    discs, movers = obstacles_met(scn, ep)
    return TrialRow(size, trial, name, scn.grid.obstacle_rate, ep.reached, ep.collisions,
                    ep.length_m, ep.time_s, ep.contacts, ep.contact_speeds, discs, movers,
                    dressed, seed)
