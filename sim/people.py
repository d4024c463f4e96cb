"""People walking the site's walkways: seeded, vectorised, never in the AGVs' map.

Each walkway is walked in either direction, so the network is a set of
directed routes (a walkway forwards or backwards) joined at their end points
(ends within ``JOIN_TOLERANCE_M`` are one node). A person walks a route to
its end at their own speed, pauses there, then takes a route leaving that
node, chosen uniformly (turning back is one of the choices). A person stops
while an AGV's footprint is within the yield gap ahead of them, and after
waiting ``patience_s`` turns back along the route. One who has turned back
twice without a step between (an AGV each way, both waiting for them) walks
past an AGV that stands beside the way with ``squeeze_gap_m`` to spare, as
people do: only one across the way stops them then. Each person draws from a
child stream of their own, so adding a person does not change the others'
choices. Units: m, s, m/s.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

__all__ = ["JOIN_TOLERANCE_M", "Crowd", "CrowdConfig", "WalkwayNetwork"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

JOIN_TOLERANCE_M = 0.3


@dataclass(frozen=True)
class CrowdConfig:
    """How people walk: count, speed (mean and spread, m/s), pause range (s), radius (m),
    the gap (m, edge to edge) at which an AGV ahead stops them, the wait (s) after
    which they turn back, and the room (m, edge to edge, across the way) with which one
    blocked both ways walks past an AGV beside the way."""

    count: int = 0
    speed_mps: float = 1.2
    speed_sd_mps: float = 0.1
    pause_s: tuple[float, float] = (5.0, 30.0)
    radius_m: float = 0.3
    yield_gap_m: float = 0.5
    patience_s: float = 10.0
    squeeze_gap_m: float = 0.2


@dataclass(frozen=True, eq=False)
class WalkwayNetwork:
    """The walkways as directed routes over flattened segments.

    ``seg_a[k]`` is segment k's start, ``seg_u[k]`` its unit direction,
    ``seg_len[k]`` its length; route r runs over segments ``first[r]`` to
    ``last[r]`` from node ``start_node[r]`` to ``end_node[r]``;
    ``seg_reverse[k]`` is the same stretch walked the other way, and
    ``leaving[n]`` the routes that start at node n.
    """

    seg_a: FloatArray
    seg_u: FloatArray
    seg_len: FloatArray
    seg_route: IntArray
    seg_reverse: IntArray
    first: IntArray
    last: IntArray
    start_node: IntArray
    end_node: IntArray
    leaving: tuple[tuple[int, ...], ...]

    @classmethod
    def build(cls, walkways: Sequence[FloatArray]) -> WalkwayNetwork:
        """The network of (K, 2) polylines (m); raises ValueError on a degenerate walkway."""
        nodes: list[FloatArray] = []

        def node_of(p: FloatArray) -> int:
            for k, q in enumerate(nodes):
                if float(np.hypot(*(p - q))) <= JOIN_TOLERANCE_M:
                    return k
            nodes.append(p)
            return len(nodes) - 1

        seg_a: list[FloatArray] = []
        seg_u: list[FloatArray] = []
        seg_len: list[float] = []
        seg_route: list[int] = []
        seg_reverse: list[int] = []
        first: list[int] = []
        last: list[int] = []
        start_node: list[int] = []
        end_node: list[int] = []
        for w, line in enumerate(walkways):
            pts = np.asarray(line, dtype=np.float64)
            if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] != 2:
                raise ValueError(f"walkway {w} must be a (K >= 2, 2) polyline, got {pts.shape}")
            lens = np.hypot(*np.diff(pts, axis=0).T)
            if np.any(lens <= 0):
                raise ValueError(f"walkway {w} has a zero-length segment")
            a, b = node_of(pts[0]), node_of(pts[-1])
            for direction, seq in ((0, pts), (1, pts[::-1])):
                r = 2 * w + direction
                first.append(len(seg_a))
                for p, q in itertools.pairwise(seq):
                    d = q - p
                    n = float(np.hypot(*d))
                    seg_a.append(p)
                    seg_u.append(d / n)
                    seg_len.append(n)
                    seg_route.append(r)
                last.append(len(seg_a) - 1)
                start_node.append(a if direction == 0 else b)
                end_node.append(b if direction == 0 else a)
            m = len(lens)
            f0, f1 = first[-2], first[-1]
            # segment i forwards is segment m-1-i backwards
            seg_reverse += [f1 + m - 1 - i for i in range(m)] + [f0 + m - 1 - i for i in range(m)]
        leaving = tuple(tuple(r for r, s in enumerate(start_node) if s == n)
                        for n in range(len(nodes)))
        return cls(_points(seg_a), _points(seg_u), np.asarray(seg_len, dtype=np.float64),
                   _ints(seg_route), _ints(seg_reverse), _ints(first), _ints(last),
                   _ints(start_node), _ints(end_node), leaving)


def _points(xs: list[FloatArray]) -> FloatArray:
    return np.asarray(xs, dtype=np.float64).reshape(-1, 2)


def _ints(xs: list[int]) -> IntArray:
    return np.asarray(xs, dtype=np.int64)


@numba.njit(cache=True)
def _walk(pause: FloatArray, wait: FloatArray, s: FloatArray, speed: FloatArray,
          seg: IntArray, seg_u: FloatArray, xy: FloatArray, r: float, agv_xy: FloatArray,
          agv_r: FloatArray, gap: float, dt: float, turned: npt.NDArray[np.bool_],
          squeeze: npt.NDArray[np.bool_], squeeze_gap: float) -> npt.NDArray[np.bool_]:
    """One step of everyone's pausing, yielding and walking, in place; returns who walked.
    A walking step clears ``turned``, and ``squeeze`` once no AGV is within the yield gap
    ahead; one with ``squeeze`` is stopped only by an AGV ahead less than ``squeeze_gap``
    (edge to edge) off the line of their way."""
    n = xy.shape[0]
    walking = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if pause[i] > 0.0:
            pause[i] -= dt
            wait[i] = 0.0
            continue
        ux = seg_u[seg[i], 0]
        uy = seg_u[seg[i], 1]
        blocked = False       # by an AGV ahead (within the yield gap)
        across = False        # by one of them less than the squeeze gap off the way's line
        for j in range(agv_xy.shape[0]):
            dx = agv_xy[j, 0] - xy[i, 0]
            dy = agv_xy[j, 1] - xy[i, 1]
            # only an AGV ahead stops a person: one behind is left to avoid them
            if dx * ux + dy * uy > 0.0 and math.sqrt(dx * dx + dy * dy) - r - agv_r[j] < gap:
                blocked = True
                if abs(dx * uy - dy * ux) - r - agv_r[j] < squeeze_gap:
                    across = True
                    break
        if across or (blocked and not squeeze[i]):
            wait[i] += dt
        else:
            wait[i] = 0.0
            turned[i] = False
            if not blocked:
                squeeze[i] = False      # past them: the usual rule again
            s[i] += speed[i] * dt
            walking[i] = True
    return walking


@numba.njit(cache=True)
def _place_all(seg: IntArray, s: FloatArray, speed: FloatArray, walking: npt.NDArray[np.bool_],
               seg_a: FloatArray, seg_u: FloatArray) -> tuple[FloatArray, FloatArray]:
    n = seg.shape[0]
    xy = np.empty((n, 2))
    vel = np.zeros((n, 2))
    for i in range(n):
        k = seg[i]
        xy[i, 0] = seg_a[k, 0] + seg_u[k, 0] * s[i]
        xy[i, 1] = seg_a[k, 1] + seg_u[k, 1] * s[i]
        if walking[i]:
            vel[i, 0] = seg_u[k, 0] * speed[i]
            vel[i, 1] = seg_u[k, 1] * speed[i]
    return xy, vel


class Crowd:
    """People on a walkway network, advanced by :meth:`step`.

    Example: ``crowd = Crowd(WalkwayNetwork.build(lines), cfg, seed_seq); crowd.step(0.1, xy, r)``.
    ``xy`` and ``vel`` are read-only (P, 2) arrays in m and m/s; ``ids`` are
    ``person-0``, ``person-1``, ...
    """

    def __init__(self, network: WalkwayNetwork, config: CrowdConfig,
                 seed: np.random.SeedSequence, *, keep_clear_xy: FloatArray | None = None,
                 keep_clear_m: float = 0.0) -> None:
        if config.count and not len(network.first):
            raise ValueError(f"{config.count} people need at least one walkway")
        self.net = network
        self.config = config
        n = config.count
        self.ids = [f"person-{k}" for k in range(n)]
        self.radius = np.full(n, config.radius_m)
        self.radius.setflags(write=False)
        self._rngs = [np.random.Generator(np.random.PCG64(s)) for s in seed.spawn(n)]
        self.route = np.zeros(n, np.int64)
        self.seg = np.zeros(n, np.int64)
        self.s = np.zeros(n)
        self.pause = np.zeros(n)
        self.wait = np.zeros(n)
        self.speed = np.zeros(n)
        self.turned = np.zeros(n, dtype=np.bool_)     # turned back, no step since
        self.squeeze = np.zeros(n, dtype=np.bool_)    # turned back twice: squeezes past
        keep = np.zeros((0, 2)) if keep_clear_xy is None else np.asarray(keep_clear_xy)
        for k, rng in enumerate(self._rngs):
            self.speed[k] = max(0.3, rng.normal(config.speed_mps, config.speed_sd_mps))
            self._place(k, rng, keep, keep_clear_m)
        self.xy = np.zeros((n, 2))
        self.vel = np.zeros((n, 2))
        self._update_positions(np.zeros(n, dtype=bool))

    def _place(self, k: int, rng: np.random.Generator, keep: FloatArray, clear: float) -> None:
        """Start person k at a random point of the network (length-weighted), away from
        ``keep`` points where possible (bounded tries)."""
        net = self.net
        weights = net.seg_len / net.seg_len.sum()
        for _ in range(50):
            seg = int(rng.choice(len(weights), p=weights))
            s = float(rng.uniform(0.0, net.seg_len[seg]))
            p = net.seg_a[seg] + net.seg_u[seg] * s
            if not len(keep) or float(np.min(np.hypot(*(keep - p).T))) >= clear:
                break
        self.seg[k], self.s[k], self.route[k] = seg, s, net.seg_route[seg]

    def step(self, dt: float, agv_xy: FloatArray, agv_r: FloatArray) -> None:
        """Advance everyone by ``dt`` seconds, yielding to AGVs at ``agv_xy`` (N, 2)."""
        cfg, net = self.config, self.net
        if not len(self.ids):
            return
        walking = _walk(self.pause, self.wait, self.s, self.speed, self.seg, net.seg_u,
                        self.xy, cfg.radius_m, agv_xy, agv_r, cfg.yield_gap_m, dt,
                        self.turned, self.squeeze, cfg.squeeze_gap_m)
        if self.wait.max() > cfg.patience_s:
            for k in np.flatnonzero(self.wait > cfg.patience_s).tolist():
                self._turn_back(k)
        over = self.s > net.seg_len[self.seg]
        if over.any():
            for k in np.flatnonzero(over).tolist():
                self._advance(k)
        self._update_positions(walking)

    def _turn_back(self, k: int) -> None:
        seg = int(self.seg[k])
        rev = int(self.net.seg_reverse[seg])
        self.s[k] = self.net.seg_len[seg] - self.s[k]
        self.seg[k], self.route[k] = rev, self.net.seg_route[rev]
        self.wait[k] = 0.0
        # blocked this way too, having turned from the other: walled in by two AGVs that
        # each wait for the person to go (a standoff for the rest of the shift otherwise)
        self.squeeze[k] = self.turned[k]
        self.turned[k] = True

    def _advance(self, k: int) -> None:
        """Carry person k past the end of their segment: into the next one, or to the end
        of the route, where they pause and choose where to go next."""
        net = self.net
        while self.s[k] > net.seg_len[self.seg[k]]:
            seg, route = int(self.seg[k]), int(self.route[k])
            if seg < net.last[route]:
                self.s[k] -= net.seg_len[seg]
                self.seg[k] = seg + 1
                continue
            lo, hi = self.config.pause_s
            rng = self._rngs[k]
            self.pause[k] = float(rng.uniform(lo, hi))
            options = net.leaving[int(net.end_node[route])]
            nxt = options[int(rng.integers(len(options)))]
            # wait at the node: the start of the next route is the end of this one
            self.route[k], self.seg[k], self.s[k] = nxt, net.first[nxt], 0.0
            self.turned[k] = self.squeeze[k] = False
            break

    def _update_positions(self, walking: npt.NDArray[np.bool_]) -> None:
        self.xy, self.vel = _place_all(self.seg, self.s, self.speed, walking, self.net.seg_a,
                                       self.net.seg_u)
        self.xy.setflags(write=False)
        self.vel.setflags(write=False)
