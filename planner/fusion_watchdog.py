"""The fusion planner's progress watchdog and its recoveries.

Mixed into :class:`~planner.fusion.FusionPlanner` (:class:`Watchdog`). The remaining
path length must fall by ``stuck_progress_m`` every ``stuck_after_s`` (a replan does
not restart the watch); when it does not, the AGV is stuck and recovers in stages
(wait, rotate, back off, replan), the full sequence at most ``max_recoveries`` times
in a row, then by waiting ``blocked_retry_s`` and replanning, for as long as it
takes. Only with ``give_up_after_s`` set does it give up (mode ``failed``) after
that long without progress, saying why.

Units: m, s, rad.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from planner.angles import wrap_angle
from planner.fusion_kernel import first_blocking, nearest_gap

if TYPE_CHECKING:
    from planner.fusion_types import FusionCommand, FusionConfig, Mode

__all__ = ["Watchdog"]

# the watchdog's replan stamps whatever blocks the way, planned round before or not
_NO_DISCS = np.zeros((0, 3))
_NO_DISCS.setflags(write=False)


class Watchdog:
    """The watchdog part of :class:`~planner.fusion.FusionPlanner` (a mixin: the planner's
    state, path and commands)."""

    if TYPE_CHECKING:
        # what this part reads and sets of the planner
        config: FusionConfig
        _mode: Mode
        _path: npt.NDArray[np.float64]
        _index: int
        _recoveries: int
        _streak: int
        _best_remaining: float
        _best_time: float
        _progress_time: float
        _phase_start: float
        _back_from: tuple[float, float] | None
        _failed_reason: str

        @property
        def mode(self) -> Mode: ...
        def _clearance(self, x: float, y: float) -> float: ...
        def _remaining(self, x: float, y: float) -> float: ...
        def _replan(self, xy: tuple[float, float], rows: npt.NDArray[np.float64], t: float,
                    events: list[str], why: str, blocker: int = -1) -> bool: ...
        def _command(self, pose: tuple[float, float, float], vel: tuple[float, float],
                     want: tuple[float, float], mode: Mode, reason: str,
                     events: list[str]) -> FusionCommand: ...

    def _watchdog(self, remaining: float, t: float,
                  events: list[str]) -> Literal["moving", "stuck", "failed"]:
        """Whether the AGV is moving on, stuck now (and a recovery begins) or to give up
        (mode ``failed`` set)."""
        cfg = self.config
        if remaining < self._best_remaining - cfg.stuck_progress_m:
            self._best_remaining = remaining
            self._best_time = self._progress_time = t
            self._streak = 0
            return "moving"
        if t - self._best_time < cfg.stuck_after_s:
            return "moving"
        if self._gave_up(t, remaining, events):
            return "failed"
        self._recoveries += 1
        self._streak += 1
        full = self._streak <= cfg.max_recoveries
        events.append(f"stuck: the remaining path fell by less than {cfg.stuck_progress_m} m "
                      f"in {t - self._best_time:.1f} s ("
                      + (f"recovery {self._streak} of {cfg.max_recoveries}" if full else
                         f"blocked: waiting {cfg.blocked_retry_s:.0f} s, then replanning")
                      + ")")
        return "stuck"

    def _gave_up(self, t: float, remaining: float, events: list[str]) -> bool:
        """With ``give_up_after_s`` set, give up (mode ``failed``) after that long without
        progress; whether it did."""
        limit = self.config.give_up_after_s
        if limit is None or t - self._progress_time < limit:
            return False
        self._mode = "failed"
        self._failed_reason = (f"gave up: no progress for {t - self._progress_time:.0f} s "
                               f"(stuck {self._recoveries} times), {remaining:.1f} m from "
                               f"the goal")
        events.append(self._failed_reason)
        return True

    def _recover(self, pose: tuple[float, float, float], vel: tuple[float, float],
                 rows: npt.NDArray[np.float64], t: float, remaining: float,
                 events: list[str]) -> FusionCommand:
        cfg = self.config
        x, y, th = pose
        elapsed = t - self._phase_start
        full = self._streak <= cfg.max_recoveries
        if self._mode == "waiting":
            if full and elapsed < cfg.wait_s:
                return self._command(pose, vel, (0.0, 0.0), "waiting",
                                     "recovery 1/3: waiting for the way to clear", events)
            if not full and elapsed < cfg.blocked_retry_s:
                return self._command(pose, vel, (0.0, 0.0), "waiting",
                                     "blocked: waiting for the way to clear, then replanning",
                                     events)
            if full:
                self._mode, self._phase_start = "rotating", t
                events.append("recovery: rotating")
                elapsed = 0.0
        if self._mode == "rotating":
            if elapsed < cfg.rotate_s:
                tx, ty = self._path[self._index]
                bearing = wrap_angle(math.atan2(ty - y, tx - x) - th)
                w_cmd = math.copysign(0.5 * cfg.dwa.max_yaw_rate, bearing if bearing else 1.0)
                return self._command(pose, vel, (0.0, w_cmd), "rotating",
                                     "recovery 2/3: rotating in place to look around", events)
            self._mode, self._phase_start = "backing-off", t
            self._back_from = (x, y)
            events.append("recovery: backing off")
        if self._mode == "backing-off":
            assert self._back_from is not None
            moved = math.hypot(x - self._back_from[0], y - self._back_from[1])
            if moved < cfg.back_off_m and self._room_behind(pose, rows) \
                    and t - self._phase_start < cfg.back_off_m / max(
                        cfg.back_off_speed_mps, 1e-3) + 2.0:
                return self._command(pose, vel, (-cfg.back_off_speed_mps, 0.0), "backing-off",
                                     "recovery 3/3: backing off", events)
            if abs(vel[0]) > 1e-3:  # come to rest before planning again
                return self._command(pose, vel, (0.0, 0.0), "backing-off",
                                     "recovery 3/3: stopping after backing off", events)
        self._mode = "tracking"
        blocker = -1 if len(rows) == 0 or len(self._path) == 0 else first_blocking(
            x, y, self._path, self._index, rows, cfg.static_speed_mps,
            cfg.blocked_lookahead_m, cfg.dwa.robot_radius, _NO_DISCS, 0.0)
        found = self._replan((x, y), rows, t, events, "after recovery", blocker=blocker)
        # a new window after a recovery: it moved the AGV, and the plan is new
        self._best_remaining, self._best_time = self._remaining(x, y), t
        if not found and self.mode == "no-path":
            return self._command(pose, vel, (0.0, 0.0), "no-path", self._failed_reason, events)
        return self._command(pose, vel, (0.0, 0.0), "tracking", "recovered: replanned", events)

    def _room_behind(self, pose: tuple[float, float, float],
                     rows: npt.NDArray[np.float64]) -> bool:
        """Whether backing off is free: a footprint's length behind is clear of walls and
        sensed obstacles, and the next few centimetres back do not close in on a wall
        already near."""
        x, y, th = pose
        r_fp = self.config.dwa.guard_radius
        c, s = math.cos(th), math.sin(th)
        bx, by = x - 2.0 * r_fp * c, y - 2.0 * r_fp * s
        here = self._clearance(x, y)
        return (self._clearance(bx, by) > r_fp
                and self._clearance(x - 0.05 * c, y - 0.05 * s) >= min(here, r_fp + 0.05)
                and nearest_gap(bx, by, rows) > r_fp)

