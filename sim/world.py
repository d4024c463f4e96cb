"""The simulated world: AGVs, people, pallets, sensors and contacts on a site, in fixed steps.

Example::

    world = World(load_site("printing-factory"), agvs=8)
    obs = world.reset(seed=1)
    obs = world.step({"agv01": (0.5, 0.0)})      # (v m/s, w rad/s) per AGV id
    obs.agvs["agv01"].pose, obs.agvs["agv01"].sensed.xy, obs.collisions, obs.releases

One ``step`` advances ``dt`` seconds (0.1 by default): AGVs follow their
commands within their limits (:mod:`sim.kinematics`; an AGV given no command
is told to stop), people walk (:mod:`sim.people`), pallets come and go
(:mod:`sim.pallets`), contacts are detected (:mod:`sim.collisions`), each AGV
senses its surroundings (:mod:`sim.sensor`), and the production plan releases
its jobs (:mod:`sim.production`). An AGV that would move deeper into a wall
stays where it was (its bumper stops it: velocity zero); an AGV in contact with
anything else has its velocity zeroed. The grid an agent is given,
:attr:`World.static_grid`, is the site's static map: people and pallets are
never in it.

Seeding: ``reset(seed)`` makes the world's generator from ``SeedSequence(seed)``
and spawns child streams in a fixed order, one per source (people, pallets,
production, AGVs), so that a change to one source (one more AGV, say) leaves
the others' draws alone. Units: m, s, rad, m/s, rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from fleet.site import AgvConfig, Site, Zone
from planner.grid import GridMap
from sim.collisions import CollisionEvent, CollisionMonitor
from sim.kinematics import UnicycleLimits, drive
from sim.occupancy import GridFrame, wall_gaps
from sim.pallets import PalletConfig, PalletField
from sim.people import Crowd, CrowdConfig, WalkwayNetwork
from sim.production import JobRelease, ProductionPlan
from sim.sensor import Candidates, SensedKind, SensedPoints, sense

__all__ = ["AgvObservation", "StepResult", "World", "WorldConfig", "WorldState"]

FloatArray = npt.NDArray[np.float64]

# Child streams of the world's seed, in spawn order; append new sources at the end.
STREAMS = ("people", "pallets", "production", "agvs")
# how far beyond a footprint the wall test looks: enough to tell deeper from shallower
_WALL_HORIZON_M = 0.5


@dataclass(frozen=True)
class WorldConfig:
    """Step length (s), sensor range (m; None: each AGV's from the site) and the
    seconds of simulated time after which ``step`` refuses to go on (None: no end)."""

    dt: float = 0.1
    sensor_range_m: float | None = None
    max_time_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {self.dt}")
        if self.sensor_range_m is not None and not self.sensor_range_m >= 0:
            raise ValueError(f"sensor_range_m must be >= 0 metres, got {self.sensor_range_m}")


class AgvObservation(NamedTuple):
    """What one AGV knows after a step: its pose (x m, y m, theta rad), velocity
    (v m/s, w rad/s), what its sensor sees, and whether its bumper is pressed
    (in contact with anything this step)."""

    id: str
    pose: tuple[float, float, float]
    velocity: tuple[float, float]
    sensed: SensedPoints
    bumper: bool


@dataclass(frozen=True)
class StepResult:
    """The outcome of ``reset`` or one ``step``: time (s), tick, observations by AGV id,
    contacts that began in this step, jobs the production plan released in it, and
    the whole world's state for viewers."""

    t: float
    tick: int
    agvs: Mapping[str, AgvObservation]
    collisions: tuple[CollisionEvent, ...]
    releases: tuple[JobRelease, ...]
    state: WorldState


@dataclass(frozen=True, eq=False)
class WorldState:
    """Everything a viewer draws, copied out of the world (read-only arrays).

    AGVs: ``agv_pose`` (N, 3), ``agv_vel`` (N, 2) as (v, w), ``agv_radius`` (N,),
    ``odometer_m`` (N,) metres driven. People: ``person_xy``, ``person_vel``
    (P, 2), ``person_radius`` (P,). Pallets: ``pallet_rects`` (M, 4) [x0, y0, x1, y1].
    """

    t: float
    tick: int
    agv_ids: tuple[str, ...]
    agv_pose: FloatArray
    agv_vel: FloatArray
    agv_radius: FloatArray
    odometer_m: FloatArray
    person_ids: tuple[str, ...]
    person_xy: FloatArray
    person_vel: FloatArray
    person_radius: FloatArray
    pallet_ids: tuple[str, ...]
    pallet_rects: FloatArray


def _frozen(a: npt.ArrayLike) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


class World:
    """One simulated site. See the module docstring."""

    def __init__(self, site: Site, *, agvs: int | Sequence[str] | None = None,
                 config: WorldConfig | None = None) -> None:
        self.site = site
        self.config = config or WorldConfig()
        self.agv_configs = _choose_agvs(site, agvs)
        self.agv_ids = tuple(a.id for a in self.agv_configs)
        self._index = {a: k for k, a in enumerate(self.agv_ids)}
        cfgs = self.agv_configs
        self.radius = _frozen([a.radius_m for a in cfgs])
        self.limits = UnicycleLimits(
            np.array([a.max_speed_mps for a in cfgs]), np.array([a.max_reverse_mps for a in cfgs]),
            np.array([a.max_yaw_rate_radps for a in cfgs]),
            np.array([a.max_accel_mps2 for a in cfgs]),
            np.array([a.max_yaw_accel_radps2 for a in cfgs]))
        ranges = {a.sensor_range_m for a in cfgs}
        self.sensor_range_m = (self.config.sensor_range_m if self.config.sensor_range_m
                               is not None else max(ranges))
        self._frame = GridFrame.of(site.grid)
        self._network = WalkwayNetwork.build(site.walkway_lines())
        self._station_xy = np.array([s.pose.xy() for s in site.stations], dtype=np.float64)
        self._started = False

    # ------------------------------------------------------------- the map
    @property
    def static_grid(self) -> GridMap:
        """The site's static map: the only grid an AGV agent is given."""
        return self.site.grid

    @property
    def dt(self) -> float:
        """The step length, s."""
        return self.config.dt

    # ---------------------------------------------------------------- reset
    def reset(self, seed: int) -> StepResult:
        """Start over at t = 0 with AGVs at their start poses, standing; returns the first
        observations (and any jobs released at t = 0)."""
        if not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        root = np.random.SeedSequence(int(seed))
        self.rng = np.random.Generator(np.random.PCG64(root))
        streams = dict(zip(STREAMS, root.spawn(len(STREAMS)), strict=True))
        spec = self.site.spec
        n = len(self.agv_ids)
        start = np.array([a.start for a in self.agv_configs], dtype=np.float64).reshape(n, 3)
        self.x, self.y, self.theta = start[:, 0].copy(), start[:, 1].copy(), start[:, 2].copy()
        self.v = np.zeros(n)
        self.w = np.zeros(n)
        self.odometer = _frozen(np.zeros(n))
        self.t = 0.0
        self.tick = 0
        p = spec.people
        self.crowd = Crowd(self._network, CrowdConfig(
            count=p.count, speed_mps=p.speed_mps,
            speed_sd_mps=p.speed_sd_mps, pause_s=p.pause_s, radius_m=p.radius_m,
            yield_gap_m=p.yield_gap_m, patience_s=p.patience_s,
            squeeze_gap_m=p.squeeze_gap_m), streams["people"],
            keep_clear_xy=start[:, :2], keep_clear_m=float(self.radius.max(initial=0.0))
            + p.radius_m + 0.5)
        pl = spec.pallets
        self.pallets = PalletField(PalletConfig(
            rate_per_h=pl.rate_per_h, mean_lifetime_s=pl.mean_lifetime_s, size_m=pl.size_m,
            areas=tuple(a.rect for a in pl.areas), max_count=pl.max_count,
            station_clearance_m=pl.station_clearance_m, min_agv_distance_m=pl.min_agv_distance_m,
            min_person_distance_m=pl.min_person_distance_m,
            walkway_clearance_m=pl.walkway_clearance_m, passage_m=pl.passage_m,
            zone_clearance_m=pl.zone_clearance_m),
            self.site.grid, self._station_xy, self.site.walkway_lines(), streams["pallets"],
            zone_boxes=_zone_boxes(spec.zones))
        self.plan = ProductionPlan(spec.production, spec.demand_scale, streams["production"])
        self.monitor = CollisionMonitor(self.agv_ids, self.radius)
        self._person_ids = tuple(self.crowd.ids)
        self._pallet_version = -1
        self._labels: tuple[FloatArray, npt.NDArray[np.int8], npt.NDArray[np.int64],
                            FloatArray] | None = None
        self._xy = start[:, :2].copy()
        self._started = True
        self._walls = wall_gaps(self._frame, self.x, self.y, self.radius, _WALL_HORIZON_M)
        new = self._contacts()
        return self._observe(new, tuple(self.plan.due(0.0)))

    # ----------------------------------------------------------------- step
    def step(self, commands: Mapping[str, tuple[float, float]]) -> StepResult:
        """Advance one ``dt`` with the given (v m/s, w rad/s) per AGV id; others stop."""
        if not self._started:
            raise RuntimeError("World.step before World.reset(seed): reset first")
        cfg = self.config
        if cfg.max_time_s is not None and self.t >= cfg.max_time_s:
            raise RuntimeError(f"the world has reached its end time of {cfg.max_time_s} s")
        n = len(self.agv_ids)
        v_cmd = np.zeros(n)
        w_cmd = np.zeros(n)
        for agv_id, (vc, wc) in commands.items():
            k = self._index.get(agv_id)
            if k is None:
                raise ValueError(f"a command for {agv_id!r}, which is not an AGV of this world "
                                 f"(AGVs: {', '.join(self.agv_ids)})")
            v_cmd[k], w_cmd[k] = vc, wc
        if not (np.isfinite(v_cmd).all() and np.isfinite(w_cmd).all()):
            bad = [self.agv_ids[k] for k in np.flatnonzero(~np.isfinite(v_cmd + w_cmd))]
            raise ValueError(f"commands must be finite numbers (v m/s, w rad/s); not for {bad}")
        dt = cfg.dt
        x, y, theta, v, w = drive(self.x, self.y, self.theta, self.v, self.w, v_cmd, w_cmd,
                                  self.limits, dt)
        walls = wall_gaps(self._frame, x, y, self.radius, _WALL_HORIZON_M)
        # a bumper already against a wall: a move that would go deeper does not happen
        # (the first touch may overlap by up to one step's travel, as a bumper gives)
        deeper = (walls[:, 0] < self._walls[:, 0]) & (self._walls[:, 0] <= 0.0)
        if deeper.any():
            x[deeper], y[deeper], theta[deeper] = self.x[deeper], self.y[deeper], self.theta[deeper]
            v[deeper] = w[deeper] = 0.0
            walls[deeper] = self._walls[deeper]
        # a new array, not in place: snapshots handed out keep their values
        self.odometer = self.odometer + np.abs(v) * dt
        self.odometer.setflags(write=False)
        self.x, self.y, self.theta, self.v, self.w, self._walls = x, y, theta, v, w, walls
        self.tick += 1
        # time as tick x dt, not a running sum, so that long runs do not drift
        self.t = self.tick * dt
        self._xy = agv_xy = np.column_stack((x, y))
        self.crowd.step(dt, agv_xy, self.radius)
        self.pallets.step(self.t, agv_xy, self.radius, self.crowd.xy)
        new = self._contacts()
        return self._observe(new, tuple(self.plan.due(self.t)))

    def _contacts(self) -> list[CollisionEvent]:
        crowd, pallets = self.crowd, self.pallets
        new = self.monitor.update(self.t, self.tick, self._xy, self._walls, crowd.ids, crowd.xy,
                                  crowd.radius, pallets.ids, pallets.rects)
        if self.monitor.in_contact.any():
            # an AGV in contact stops: its bumper cuts the drive
            self.v[self.monitor.in_contact] = 0.0
            self.w[self.monitor.in_contact] = 0.0
        return new

    def _observe(self, new: list[CollisionEvent], releases: tuple[JobRelease, ...]) -> StepResult:
        n = len(self.agv_ids)
        agv_xy = self._xy
        crowd = self.crowd
        if self._pallet_version != self.pallets.version:
            self._pallet_version = self.pallets.version
            self._labels = None
        pal = self.pallets.outline
        m_p, m_s = len(crowd.ids), len(pal)
        if self._labels is None:
            # what each candidate row is, and whose centre: rebuilt only when pallets change
            self._labels = (
                np.concatenate((self.radius, crowd.radius, np.zeros(m_s))),
                np.concatenate((np.full(n, SensedKind.AGV, np.int8),
                                np.full(m_p, SensedKind.PERSON, np.int8),
                                np.full(m_s, SensedKind.PALLET, np.int8))),
                np.concatenate((np.arange(n, dtype=np.int64), np.full(m_p + m_s, -1, np.int64))),
                np.zeros((m_s, 2)))
        radius, kind, owner, still = self._labels
        agv_vel = np.empty((n, 2))
        agv_vel[:, 0] = self.v * np.cos(self.theta)
        agv_vel[:, 1] = self.v * np.sin(self.theta)
        cand = Candidates(xy=np.concatenate((agv_xy, crowd.xy, pal)),
                          vel=np.concatenate((agv_vel, crowd.vel, still)),
                          radius=radius, kind=kind, owner=owner)
        seen = sense(self._frame, agv_xy, cand, self.sensor_range_m)
        pose = _frozen(np.column_stack((self.x, self.y, self.theta)))
        vel = _frozen(np.column_stack((self.v, self.w)))
        poses, vels = pose.tolist(), vel.tolist()
        bumper = self.monitor.in_contact.tolist()
        agvs = {a: AgvObservation(a, tuple(poses[k]), tuple(vels[k]), seen[k], bumper[k])
                for k, a in enumerate(self.agv_ids)}
        pallets = self.pallets
        # no copies: every array here is replaced, never written, by the next step
        state = WorldState(
            t=self.t, tick=self.tick, agv_ids=self.agv_ids, agv_pose=pose, agv_vel=vel,
            agv_radius=self.radius, odometer_m=self.odometer, person_ids=self._person_ids,
            person_xy=crowd.xy, person_vel=crowd.vel, person_radius=crowd.radius,
            pallet_ids=tuple(pallets.ids), pallet_rects=pallets.rects)
        self._last = StepResult(self.t, self.tick, agvs, tuple(new), releases, state)
        return self._last

    # --------------------------------------------------------------- reading
    def state(self) -> WorldState:
        """A read-only snapshot of everything in the world now, for viewers and KPIs."""
        if not self._started:
            raise RuntimeError("World.state before World.reset(seed): reset first")
        return self._last.state

    @property
    def collisions(self) -> list[CollisionEvent]:
        """Every contact episode since reset, in order."""
        return list(self.monitor.events)

    @property
    def min_agv_separation_m(self) -> float:
        """Smallest edge-to-edge gap between two AGVs since reset, m (inf with one AGV)."""
        return self.monitor.min_agv_gap

    @property
    def min_person_separation_m(self) -> float:
        """Smallest edge-to-edge gap between an AGV and a person since reset, m."""
        return self.monitor.min_person_gap


def _zone_boxes(zones: Sequence[Zone]) -> FloatArray:
    """(K, 4) [x0, y0, x1, y1] m: each traffic zone's bounding box."""
    boxes = [np.concatenate([v.min(axis=0), v.max(axis=0)])
             for v in (z.vertices() for z in zones)]
    return np.array(boxes, dtype=np.float64).reshape(-1, 4)


def _choose_agvs(site: Site, agvs: int | Sequence[str] | None) -> tuple[AgvConfig, ...]:
    every = site.agvs
    if agvs is None:
        return every
    if isinstance(agvs, int):
        if not 1 <= agvs <= len(every):
            raise ValueError(f"site {site.name!r} has {len(every)} AGVs; cannot run {agvs}")
        return every[:agvs]
    by_id = {a.id: a for a in every}
    missing = [a for a in agvs if a not in by_id]
    if missing:
        raise ValueError(f"site {site.name!r} has no AGV {missing} (it has "
                         f"{', '.join(by_id)})")
    if len(set(agvs)) != len(agvs) or not agvs:
        raise ValueError(f"AGV ids must be distinct and at least one, got {list(agvs)}")
    return tuple(by_id[a] for a in agvs)
