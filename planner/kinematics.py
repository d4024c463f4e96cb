"""Unicycle kinematics: exact constant-(v, w) arcs, vectorised rollouts, command limits.

A pose is ``(x m, y m, theta rad)`` in the map frame; ``v`` is the forward speed
(m/s) and ``w`` the yaw rate (rad/s, counter-clockwise positive). Holding
``(v, w)`` for a time ``t`` moves the vehicle along a circular arc of radius
``v / w`` (a straight line when ``w == 0``); the functions here integrate that
arc exactly rather than by Euler steps, so a rollout's accuracy does not depend
on its step.

The chord form is used throughout: over a time ``t`` the vehicle moves by the
chord ``v t sinc(w t / 2)`` in the direction ``theta + w t / 2``. It is exact and,
unlike ``(v / w)(sin(theta + w t) - sin(theta))``, stays accurate as ``w -> 0``.

Example: ``arc_pose(0.0, 0.0, 0.0, 1.0, 0.5, 2.0)`` is the pose after 2 s on a
2 m radius left turn.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from planner.angles import wrap_angle

__all__ = [
    "arc_pose",
    "limit_command",
    "rollout",
    "rollouts",
    "sinc_half",
    "wrap_angle",
    "wrap_angle_jit",
]

# Below this |w t / 2| the Taylor series of sin(u)/u is exact to double precision.
_SINC_TAYLOR = 1e-4


@numba.njit(cache=True)
def sinc_half(u: float) -> float:
    """``sin(u) / u`` with its limit 1 at 0 (unnormalised sinc)."""
    if abs(u) < _SINC_TAYLOR:
        return 1.0 - u * u / 6.0
    return math.sin(u) / u


wrap_angle_jit = numba.njit(cache=True, inline="always")(wrap_angle)
""":func:`~planner.angles.wrap_angle` compiled, for kernels (one body, two callers)."""


@numba.njit(cache=True)
def arc_pose(x: float, y: float, theta: float, v: float, w: float,
             t: float) -> tuple[float, float, float]:
    """The pose after holding ``(v m/s, w rad/s)`` for ``t`` s from ``(x, y, theta)``.

    Exact for the unicycle model; the heading is not wrapped (it is
    ``theta + w t``), so that a caller can tell how far the vehicle has turned.
    """
    half = 0.5 * w * t
    chord = v * t * sinc_half(half)
    return (x + chord * math.cos(theta + half), y + chord * math.sin(theta + half),
            theta + w * t)


def _check_pose(pose: tuple[float, float, float] | npt.ArrayLike) -> tuple[float, float, float]:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"a pose must be three finite numbers (x m, y m, theta rad), got {pose!r}")
    return (float(p[0]), float(p[1]), float(p[2]))


def rollout(pose: tuple[float, float, float] | npt.ArrayLike, v: float, w: float, *,
            dt: float, steps: int) -> npt.NDArray[np.float64]:
    """Poses ``(steps + 1, 3)`` at times ``0, dt, ..., steps * dt`` (s) on one arc."""
    out: npt.NDArray[np.float64] = rollouts(pose, np.array([v]), np.array([w]), dt=dt,
                                            steps=steps)[0]
    return out


def rollouts(pose: tuple[float, float, float] | npt.ArrayLike, v: npt.ArrayLike,
             w: npt.ArrayLike, *, dt: float, steps: int) -> npt.NDArray[np.float64]:
    """Poses ``(K, steps + 1, 3)`` for K constant commands ``v[k], w[k]`` from one pose.

    Row ``[k, i]`` is the pose at ``i * dt`` seconds; row ``[k, 0]`` is ``pose``.
    Vectorised over commands and times (numpy), exact for each arc.
    """
    x, y, th = _check_pose(pose)
    vs = np.asarray(v, dtype=np.float64).reshape(-1)
    ws = np.asarray(w, dtype=np.float64).reshape(-1)
    if vs.shape != ws.shape:
        raise ValueError(f"v and w need the same length, got {vs.shape} and {ws.shape}")
    if not (np.isfinite(vs).all() and np.isfinite(ws).all()):
        raise ValueError("commands v and w must be finite")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"rollout step dt must be positive seconds, got {dt}")
    if steps < 0:
        raise ValueError(f"rollout steps must be >= 0, got {steps}")
    t = np.arange(steps + 1, dtype=np.float64) * dt
    half = 0.5 * ws[:, None] * t[None, :]
    # np.sinc is sin(pi x)/(pi x): rescale to sin(u)/u
    chord = vs[:, None] * t[None, :] * np.sinc(half / math.pi)
    out = np.empty((len(vs), steps + 1, 3))
    out[:, :, 0] = x + chord * np.cos(th + half)
    out[:, :, 1] = y + chord * np.sin(th + half)
    out[:, :, 2] = th + 2.0 * half
    return out


def limit_command(v_cmd: float, w_cmd: float, v: float, w: float, *, dt: float,
                  max_accel: float, max_yaw_accel: float, v_range: tuple[float, float],
                  max_yaw_rate: float) -> tuple[float, float]:
    """The velocities a vehicle at ``(v, w)`` reaches after ``dt`` s when asked for
    ``(v_cmd, w_cmd)``: clipped to the acceleration window and the speed limits.

    ``max_accel`` (m/s^2) and ``max_yaw_accel`` (rad/s^2) bound the change per
    period; ``v_range`` (m/s) and ``max_yaw_rate`` (rad/s) bound the result.
    """
    values = (v_cmd, w_cmd, v, w, dt, max_accel, max_yaw_accel, *v_range, max_yaw_rate)
    if not all(math.isfinite(q) for q in values):
        raise ValueError(f"limit_command needs finite numbers, got {values}")
    if dt <= 0 or max_accel < 0 or max_yaw_accel < 0 or max_yaw_rate < 0:
        raise ValueError("dt must be > 0 and acceleration and rate limits >= 0")
    if v_range[0] > v_range[1]:
        raise ValueError(f"v_range must be (low, high) with low <= high, got {v_range}")
    dv, dw = max_accel * dt, max_yaw_accel * dt
    v_new = min(max(v_cmd, v - dv), v + dv)
    w_new = min(max(w_cmd, w - dw), w + dw)
    return (min(max(v_new, v_range[0]), v_range[1]),
            min(max(w_new, -max_yaw_rate), max_yaw_rate))
