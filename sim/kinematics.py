"""Unicycle kinematics for every AGV at once: velocity limits and exact arc integration.

The world holds each AGV's velocity ``(v, w)`` constant through one step of
``dt`` seconds. At the start of the step the commanded velocity is clipped to
the speed limits and then moved towards from the current velocity by at most
the acceleration limits times ``dt`` (the dynamic window of the DWA assumes
the same). The pose then follows the exact circular arc of that velocity:

    x' = x + v dt sinc(w dt / 2) cos(theta + w dt / 2)
    y' = y + v dt sinc(w dt / 2) sin(theta + w dt / 2)
    theta' = theta + w dt

which is the closed form ``x' = x + v/w (sin(theta') - sin(theta))`` written so
that it stays exact, and free of 0/0, as ``w -> 0``. The loops are numba
kernels: at fleet sizes numpy's per-call overhead would cost more than the
arithmetic. Units: m, rad, s, m/s,
rad/s, m/s^2, rad/s^2. Arrays are float64 of shape (N,).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from planner.angles import wrap_angle as planner_wrap_angle
from planner.kinematics import wrap_angle_jit

__all__ = ["UnicycleLimits", "drive", "integrate_arcs", "limit_velocities", "wrap_angle"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class UnicycleLimits:
    """Per-AGV limits as (N,) arrays; defaults are the paper's (Sang et al. 2024, Table 2).

    Example: ``UnicycleLimits.uniform(3, v_max=1.5)``.

    Attributes:
        v_max: forward speed limit, m/s.
        v_reverse: reverse speed limit (>= 0), m/s; v is clipped to [-v_reverse, v_max].
        w_max: yaw-rate limit, rad/s; w is clipped to [-w_max, w_max].
        a_max: linear acceleration (and braking) limit, m/s^2.
        alpha_max: angular acceleration limit, rad/s^2.
    """

    v_max: FloatArray
    v_reverse: FloatArray
    w_max: FloatArray
    a_max: FloatArray
    alpha_max: FloatArray

    def __post_init__(self) -> None:
        n = None
        for name in ("v_max", "v_reverse", "w_max", "a_max", "alpha_max"):
            arr = np.array(getattr(self, name), dtype=np.float64).reshape(-1)
            if n is None:
                n = arr.shape[0]
            if arr.shape[0] != n:
                raise ValueError(f"limit {name} has {arr.shape[0]} entries, expected {n}")
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ValueError(f"limit {name} must be finite and >= 0, got {arr}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def uniform(cls, n: int, *, v_max: float = 2.0, v_reverse: float = 0.0, w_max: float = 0.7,
                a_max: float = 0.4, alpha_max: float = 1.7) -> UnicycleLimits:
        """The same limits for ``n`` AGVs."""
        def full(value: float) -> FloatArray:
            return np.full(n, value, dtype=np.float64)
        return cls(full(v_max), full(v_reverse), full(w_max), full(a_max), full(alpha_max))


@numba.njit(cache=True)
def _limit(v_cmd: FloatArray, w_cmd: FloatArray, v_now: FloatArray, w_now: FloatArray,
           v_max: FloatArray, v_rev: FloatArray, w_max: FloatArray, a_max: FloatArray,
           alpha_max: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    n = v_cmd.shape[0]
    v = np.empty(n)
    w = np.empty(n)
    for k in range(n):
        vk = min(max(v_cmd[k], -v_rev[k]), v_max[k])
        wk = min(max(w_cmd[k], -w_max[k]), w_max[k])
        dv = a_max[k] * dt
        dw = alpha_max[k] * dt
        v[k] = min(max(vk, v_now[k] - dv), v_now[k] + dv)
        w[k] = min(max(wk, w_now[k] - dw), w_now[k] + dw)
    return v, w


@numba.njit(cache=True)
def _arcs(x: FloatArray, y: FloatArray, theta: FloatArray, v: FloatArray, w: FloatArray,
          dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    n = x.shape[0]
    xo = np.empty(n)
    yo = np.empty(n)
    to = np.empty(n)
    for k in range(n):
        half = 0.5 * w[k] * dt
        # sin(u)/u, by its series where the quotient would lose digits
        sinc = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
        chord = v[k] * dt * sinc
        mid = theta[k] + half
        xo[k] = x[k] + chord * math.cos(mid)
        yo[k] = y[k] + chord * math.sin(mid)
        to[k] = wrap_angle_jit(theta[k] + 2.0 * half)
    return xo, yo, to


def _f64(a: npt.ArrayLike) -> FloatArray:
    out: FloatArray = np.ascontiguousarray(a, dtype=np.float64).reshape(-1)
    return out


def limit_velocities(v_cmd: npt.ArrayLike, w_cmd: npt.ArrayLike, v_now: npt.ArrayLike,
                     w_now: npt.ArrayLike, limits: UnicycleLimits,
                     dt: float) -> tuple[FloatArray, FloatArray]:
    """The velocities actually driven this step, given commands and the current velocities.

    Speed limits first (what the drive allows at all), then the acceleration
    window around the current velocity (what it can reach within ``dt``).
    """
    arrs = [_f64(a) for a in (v_cmd, w_cmd, v_now, w_now)]
    if any(a.shape != limits.v_max.shape for a in arrs):
        raise ValueError(f"velocities must have one entry per AGV ({limits.v_max.shape[0]})")
    vc, wc, vn, wn = arrs
    v, w = _limit(vc, wc, vn, wn, limits.v_max, limits.v_reverse, limits.w_max, limits.a_max,
                  limits.alpha_max, float(dt))
    return v, w


def integrate_arcs(x: npt.ArrayLike, y: npt.ArrayLike, theta: npt.ArrayLike, v: npt.ArrayLike,
                   w: npt.ArrayLike, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Poses after driving ``(v, w)`` for ``dt`` s along exact arcs; theta wrapped to [-pi, pi)."""
    arrs = [_f64(a) for a in (x, y, theta, v, w)]
    if len({a.shape for a in arrs}) != 1:
        raise ValueError(f"poses and velocities must be (N,) arrays of one length, got "
                         f"{[a.shape for a in arrs]}")
    xa, ya, ta, va, wa = arrs
    xo, yo, to = _arcs(xa, ya, ta, va, wa, float(dt))
    return xo, yo, to


def drive(x: FloatArray, y: FloatArray, theta: FloatArray, v_now: FloatArray,
          w_now: FloatArray, v_cmd: FloatArray, w_cmd: FloatArray, limits: UnicycleLimits,
          dt: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """One world step for every AGV: :func:`limit_velocities`, then :func:`integrate_arcs`.

    Returns new ``(x, y, theta, v, w)``. The world's hot path: the inputs must
    already be float64 (N,) arrays (no conversion is done); shapes are checked.
    """
    n = limits.v_max.shape[0]
    if any(a.shape != (n,) or a.dtype != np.float64
           for a in (x, y, theta, v_now, w_now, v_cmd, w_cmd)):
        raise ValueError(f"drive needs float64 arrays of shape ({n},)")
    v, w = _limit(v_cmd, w_cmd, v_now, w_now, limits.v_max, limits.v_reverse, limits.w_max,
                  limits.a_max, limits.alpha_max, float(dt))
    xo, yo, to = _arcs(x, y, theta, v, w, float(dt))
    return xo, yo, to, v, w


def wrap_angle(a: npt.ArrayLike) -> FloatArray:
    """Angles wrapped to [-pi, pi), rad (:func:`planner.angles.wrap_angle` over an array)."""
    return planner_wrap_angle(np.asarray(a, dtype=np.float64))
