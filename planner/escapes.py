"""Escapes of the fusion planner: out of a margin, and turning past people at rest.

Two ways out of a standstill the DWA alone would keep, mixed into
:class:`~planner.fusion.FusionPlanner` (:class:`Escapes`):

- **Out of a margin.** An AGV at rest inside its safety margin by a wall, or within
  a margin of its guard radius from a sensed obstacle at rest (a pallet), whose DWA
  would have it stand (every forward arc starts along the heading and closes in on
  the obstacle, and the heading term keeps it facing its target), first backs out
  of the margin: it turns to the heading nearest its target within
  ``ESCAPE_CONE_RAD`` of the way its room (the smaller of the walls' clearance and
  the gap to the nearest obstacle at rest) grows fastest, and drives on to a point
  ``ESCAPE_M`` along it until it is a margin clear of the guard radius (or has gone
  that far, or ``ESCAPE_S`` have passed).
- **Past people at rest.** An AGV that the people cap holds at rest beside a person
  at rest whom its way passes abeam first turns on the spot, the least it can, to
  put them behind (:meth:`Escapes._heading_past_people`).

Units: m, s, rad.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from planner.angles import wrap_angle
from planner.fusion_kernel import agile_speed, nearest_gap

if TYPE_CHECKING:
    from planner.fusion_types import FusionConfig

__all__ = [
    "ESCAPE_CONE_RAD",
    "ESCAPE_M",
    "ESCAPE_PROBE_M",
    "ESCAPE_S",
    "ESCAPE_WHAT",
    "PAST_PEOPLE_RAD",
    "PAST_PEOPLE_TURN_RAD",
    "PAST_PEOPLE_WHAT",
    "Escapes",
]

# out of a margin: headings up to this far (rad) from the room's steepest rise move away
# from the wall or obstacle to first order; the point driven to lies this far (m) along
# the one chosen, given up after this long (s); the room's slope is probed this far (m)
# either side (the refined field is bilinear in 0.25 m cells)
ESCAPE_CONE_RAD = math.radians(75.0)
ESCAPE_M = 0.6
ESCAPE_S = 15.0
ESCAPE_PROBE_M = 0.05
ESCAPE_WHAT = "out of a margin"
# past a person at rest: the angle (rad) beyond square to them, and the heading error
# (rad) left to the DWA
PAST_PEOPLE_RAD = math.radians(6.0)
PAST_PEOPLE_TURN_RAD = math.radians(2.0)
PAST_PEOPLE_WHAT = "past a person at rest"


class Escapes:
    """The escapes part of :class:`~planner.fusion.FusionPlanner` (a mixin: the planner's
    config and clearance; the escape in progress)."""

    if TYPE_CHECKING:
        # what this part reads (and, for the escape in progress, sets) of the planner
        config: FusionConfig
        # the point driven to, from where, since when (m, m, m, m, s)
        _escape: tuple[float, float, float, float, float] | None

        def _clearance(self, x: float, y: float) -> float: ...

    def _standing(self, rows: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """The sensed obstacles at rest (slower than ``static_speed_mps``) among ``rows``."""
        if len(rows) == 0:
            return rows
        return rows[np.hypot(rows[:, 2], rows[:, 3]) <= self.config.static_speed_mps]

    def _room(self, x: float, y: float, standing: npt.NDArray[np.float64]) -> float:
        """The smaller of the walls' clearance and the gap to the nearest standing sensed
        obstacle's edge at (x, y) (m, both from the centre): what backing out grows."""
        return min(self._clearance(x, y), nearest_gap(x, y, standing))

    def _in_a_margin(self, x: float, y: float, rows: npt.NDArray[np.float64]) -> bool:
        """Whether the AGV is within a safety margin of its guarded footprint from a wall
        or from a standing sensed obstacle (asked only where its DWA would have it stand):
        an AGV at rest a few centimetres outside the guard radius of a pallet's or a rack's
        corner, its target past it, scores standing (the gap it keeps) above every arc that
        closes in by a hair, and stands."""
        dwa = self.config.dwa
        margin = dwa.guard_radius + dwa.safety_margin
        return (self._clearance(x, y) < margin
                or nearest_gap(x, y, self._standing(rows)) < margin)

    def _begin_escape(self, x: float, y: float, target: tuple[float, float],
                      rows: npt.NDArray[np.float64], t: float,
                      events: list[str]) -> tuple[float, float] | None:
        """Start backing out of a margin (see the module docstring); the point to drive
        to, or None where the room (:meth:`_room`) has no direction to grow in."""
        standing = self._standing(rows)
        h = ESCAPE_PROBE_M
        gx = self._room(x + h, y, standing) - self._room(x - h, y, standing)
        gy = self._room(x, y + h, standing) - self._room(x, y - h, standing)
        if math.hypot(gx, gy) < 1e-6:
            return None
        up = math.atan2(gy, gx)
        off = wrap_angle(math.atan2(target[1] - y, target[0] - x) - up)
        heading = up + min(max(off, -ESCAPE_CONE_RAD), ESCAPE_CONE_RAD)
        c, s = math.cos(heading), math.sin(heading)
        here = self._room(x, y, standing)
        # the first steps must gain room; what lies farther on is the DWA's to avoid
        if self._room(x + 2.0 * h * c, y + 2.0 * h * s, standing) <= here:
            return None
        ex, ey = x + ESCAPE_M * c, y + ESCAPE_M * s
        self._escape = (ex, ey, x, y, t)
        what = "a wall" if self._clearance(x, y) <= here else "an obstacle at rest"
        events.append(f"inside the margin by {what} ({here:.3f} m): "
                      f"backing out towards ({ex:.2f}, {ey:.2f})")
        return ex, ey

    def _escape_point(self, x: float, y: float, rows: npt.NDArray[np.float64],
                      t: float) -> tuple[float, float] | None:
        """The point an escape from a margin drives to, or None (none, or over)."""
        if self._escape is None:
            return None
        ex, ey, x0, y0, t0 = self._escape
        dwa = self.config.dwa
        if (self._room(x, y, self._standing(rows)) >= dwa.guard_radius + dwa.safety_margin
                or math.hypot(x - x0, y - y0) >= ESCAPE_M or t - t0 > ESCAPE_S):
            self._escape = None
            return None
        return ex, ey

    def _holding_people(self, x: float, y: float, heading: float,
                        rows: npt.NDArray[np.float64],
                        agility: npt.NDArray[np.float64]) -> list[float]:
        """The bearings (rad) of the agile obstacles at rest whose speed cap
        (:func:`~planner.fusion_kernel.agile_speed`, one at a time) holds the AGV at
        (x, y), facing ``heading``, to a creep."""
        cfg = self.config
        dwa = cfg.dwa
        at_rest = np.hypot(rows[:, 2], rows[:, 3]) <= cfg.static_speed_mps
        return [math.atan2(rows[o, 1] - y, rows[o, 0] - x)
                for o in np.flatnonzero(at_rest & (agility > 0.0))
                if agile_speed(x, y, heading, rows[o:o + 1], agility[o:o + 1],
                               dwa.robot_radius, cfg.agile_margin_m, cfg.agile_yield_m,
                               dwa.max_accel, dwa.control_period, dwa.max_speed)
                <= cfg.creep_speed_mps]

    def _heading_past_people(self, x: float, y: float, heading: float, towards: float,
                             rows: npt.NDArray[np.float64], agility: npt.NDArray[np.float64],
                             limit: float) -> float | None:
        """The heading (rad) nearest ``towards`` (the target's bearing) that puts every
        person at rest who holds the AGV still, facing ``heading`` or ``towards``, at least
        ``PAST_PEOPLE_RAD`` behind its centre line, where the cap sets no limit; None
        when nobody holds it so, or no heading within ``limit`` of the target clears them.

        The cap, from the heading of the moment, holds an AGV still that came to rest at
        its margin from a person at rest whom its path passes abeam: with the target a
        hair ahead of square to the person, every forward arc closes in on them (beside
        the pause spot at a walkway's end, one person after another may stand there)."""
        held = sorted(set(self._holding_people(x, y, heading, rows, agility)
                          + self._holding_people(x, y, towards, rows, agility)))
        if not held:
            return None
        clear = 0.5 * math.pi + PAST_PEOPLE_RAD
        best: float | None = None
        for h in [towards] + [b + side * clear for b in held for side in (1.0, -1.0)]:
            off = abs(wrap_angle(h - towards))
            if off <= limit and all(abs(wrap_angle(h - o)) >= clear - 1e-9 for o in held) \
                    and (best is None or off < abs(wrap_angle(best - towards))):
                best = h
        return best

