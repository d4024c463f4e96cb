"""One set of dynamic obstacles from what the sensor sees and what the other AGVs report.

The DWA predicts every obstacle along its velocity over its horizon
(:mod:`planner.dwa`), so the other AGVs go in as discs with their footprint
radius and their world-frame velocity ``v (cos theta, sin theta)``. A report
that is older than now (its ``stamp``) is first carried forward to now on its
own arc (at most ``max_extrapolation_s``): a state message may be a few tenths
of a second old.

An AGV the sensor also sees would be counted twice. The sensed point wins (it
is this period's measurement, the one a safety scanner acts on) and the
report is dropped when a sensed point lies within ``dedup_m`` of it: with
kinds, only points of kind :data:`~agents.observation.AGV_KIND`; without,
any sensed disc (radius > 0): two bodies whose centres are that close would
overlap, so they are one. A report that could not come into contact within
the horizon (``horizon_s`` x (own top speed + its speed), beyond both radii
and the margin) is left out: it cannot change the DWA's choice, and every
obstacle costs the planners time each period. Every obstacle is made
``margin_m`` larger (see :class:`MergeConfig`). A sensed person (kind
:data:`PERSON_KIND`) gets the agility ``person_speed_mps``: a person may turn or
step out at walking speed whatever their velocity now, and the fusion planner
keeps a speed from which the AGV stands before one could reach it.

Example::

    merger = ObstacleMerger(horizon_s=3.0, speed_mps=2.0, radius_m=0.5)  # one per controller
    obs = merger.merge(sensed, peers, me=(x, y), skip="agv03", t=12.3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from agents.errors import AgentInputError
from agents.observation import AGV_KIND, Peers, SensedLike
from planner.dwa import Obstacles
from planner.kinematics import arc_pose

__all__ = ["PERSON_KIND", "MergeConfig", "ObstacleMerger", "merge_obstacles"]

PERSON_KIND = 1
"""The kind code of a sensed person (``sim.sensor.SensedKind.PERSON``; part of the
observation's contract, like :data:`~agents.observation.AGV_KIND`)."""

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class MergeConfig:
    """How reports are merged with sensed points (m, s); see the module docstring.

    ``margin_m`` is added to every obstacle's radius: the DWA admits any trajectory that
    stays clear of contact, and skims past by millimetres; the margin keeps a gap that
    absorbs a stale report or a turn the straight-line prediction did not foresee.
    ``person_speed_mps``: the agility of a sensed person (m/s; see the module docstring).
    """

    dedup_m: float = 0.5
    max_extrapolation_s: float = 1.0
    margin_m: float = 0.1
    person_speed_mps: float = 1.3

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0):
                raise AgentInputError(f"MergeConfig.{name} must be a finite number >= 0, "
                                      f"got {value}")


_EMPTY_KIND = np.zeros(0, np.int8)
_NONE = Obstacles.none()


@numba.njit(cache=True)
def _merge_into(sxy: FloatArray, svel: FloatArray, srad: FloatArray,
                skind: npt.NDArray[np.int8], kinded: bool, peers: FloatArray, skip: int,
                x: float, y: float, t: float, horizon: float, speed: float, own_r: float,
                dedup: float, max_dt: float, margin: float, person: float, out: FloatArray,
                agility: FloatArray, fleet: npt.NDArray[np.bool_]) -> int:
    """Write x, y, vx, vy, radius rows into ``out``, their agility into ``agility`` and
    whether each is an AGV of the fleet into ``fleet`` (sensed first); the number
    written."""
    n_s = sxy.shape[0]
    for i in range(n_s):
        out[i, 0], out[i, 1] = sxy[i, 0], sxy[i, 1]
        out[i, 2], out[i, 3] = svel[i, 0], svel[i, 1]
        out[i, 4] = srad[i] + margin
        agility[i] = person if kinded and skind[i] == PERSON_KIND else 0.0
        fleet[i] = kinded and skind[i] == AGV_KIND
    k = n_s
    for j in range(peers.shape[0]):
        if j == skip:
            continue
        qx, qy, qh = peers[j, 0], peers[j, 1], peers[j, 2]
        v, w, r, stamp = peers[j, 3], peers[j, 4], peers[j, 5], peers[j, 6]
        if not math.isnan(stamp):
            age = min(max(t - stamp, 0.0), max_dt)
            if age > 0.0:
                qx, qy, qh = arc_pose(qx, qy, qh, v, w, age)
        dx, dy = qx - x, qy - y
        far = horizon * (speed + abs(v)) + r + own_r + margin
        if dx * dx + dy * dy > far * far:
            continue
        seen = False
        for i in range(n_s):
            if kinded:
                if skind[i] != AGV_KIND:
                    continue
            elif srad[i] <= 0.0:
                continue
            ex, ey = sxy[i, 0] - qx, sxy[i, 1] - qy
            if ex * ex + ey * ey < dedup * dedup:
                seen = True
                break
        if not seen:
            out[k, 0], out[k, 1] = qx, qy
            out[k, 2], out[k, 3] = v * math.cos(qh), v * math.sin(qh)
            out[k, 4] = r + margin
            agility[k] = 0.0
            fleet[k] = True
            k += 1
    return int(k)


class ObstacleMerger:
    """Merges sensed points and reports into one :class:`~planner.dwa.Obstacles` per period,
    in a buffer of its own that it reuses: the obstacles it returns are valid until its
    next :meth:`merge` (a planner step uses them and keeps none).

    ``horizon_s`` is the DWA's prediction time, ``speed_mps`` the AGV's top speed and
    ``radius_m`` its footprint: together they say which reports can matter.
    """

    def __init__(self, config: MergeConfig | None = None, *, horizon_s: float = 3.0,
                 speed_mps: float = 2.0, radius_m: float = 0.5) -> None:
        for name, value in (("horizon_s", horizon_s), ("speed_mps", speed_mps),
                            ("radius_m", radius_m)):
            if not (math.isfinite(value) and value >= 0):
                raise AgentInputError(f"ObstacleMerger: {name} must be a finite number >= 0, "
                                      f"got {value}")
        self.config = config if config is not None else MergeConfig()
        self._reach = (float(horizon_s), float(speed_mps), float(radius_m))
        self._out = np.empty((32, 5))
        self._agility = np.empty(32)
        self._fleet = np.empty(32, dtype=np.bool_)

    def merge(self, sensed: SensedLike | None, peers: Peers, *, me: tuple[float, float],
              skip: str | None = None, t: float = 0.0) -> Obstacles:
        """The sensed discs plus the reported AGVs (not ``skip``, not already sensed, in
        reach). ``me`` is the sensing AGV's position (m), ``t`` now (s, for carrying stale
        reports forward). Sensed arrays: float64 (K, 2), (K, 2), (K,), kinds (K,) if any."""
        cfg = self.config
        kind: npt.NDArray[np.int8] | None = None
        if sensed is None:
            sxy, svel, srad = _NONE.xy, _NONE.velocity, _NONE.radius
        else:
            sxy, svel, srad = sensed.xy, sensed.vel, sensed.radius
            kind = getattr(sensed, "kind", None)
        n_s, n_p = len(sxy), len(peers)
        if n_s == 0 and (n_p == 0 or (n_p == 1 and skip in peers.index)):
            return _NONE
        out, agility, fleet = self._out, self._agility, self._fleet
        if len(out) < n_s + n_p:
            out = self._out = np.empty((2 * (n_s + n_p), 5))
            agility = self._agility = np.empty(2 * (n_s + n_p))
            fleet = self._fleet = np.empty(2 * (n_s + n_p), dtype=np.bool_)
        skip_row = peers.index.get(skip, -1) if skip is not None else -1
        k = _merge_into(sxy, svel, srad, kind if kind is not None else _EMPTY_KIND,
                        kind is not None, peers.packed, skip_row, me[0], me[1], t,
                        *self._reach, cfg.dedup_m, cfg.max_extrapolation_s, cfg.margin_m,
                        cfg.person_speed_mps, out, agility, fleet)
        if k == 0:
            return _NONE
        return Obstacles.from_rows(out[:k], agility[:k], fleet[:k])


def merge_obstacles(sensed: SensedLike | None, peers: Peers, *, me: tuple[float, float],
                    skip: str | None = None, t: float = 0.0, config: MergeConfig | None = None,
                    horizon_s: float = 3.0, speed_mps: float = 2.0,
                    radius_m: float = 0.5) -> Obstacles:
    """:meth:`ObstacleMerger.merge` into fresh arrays (for one-off use; a controller keeps
    an :class:`ObstacleMerger`)."""
    merger = ObstacleMerger(config, horizon_s=horizon_s, speed_mps=speed_mps, radius_m=radius_m)
    obs = merger.merge(sensed, peers, me=me, skip=skip, t=t)
    if not len(obs):
        return obs
    return Obstacles.from_rows(obs.packed().copy(),
                               None if obs.agility is None else obs.agility.copy(),
                               None if obs.fleet is None else obs.fleet.copy())
