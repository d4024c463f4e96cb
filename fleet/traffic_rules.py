"""Traffic rules that the dispatcher and every agent compute alike: who ranks first, and
the geometry of a zone (its outline, bounding box and axis).

Both sides must agree bit for bit (an agent decides whom it yields to with the same rank
the dispatcher serves leases in), so this is the one definition of each.

Units: metres, seconds of site time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from fleet.polygon_kernel import points_in_polygon
from fleet.site import Zone, ZoneKind

__all__ = ["Rank", "ZoneGeometry", "rank_key"]

Rank = tuple[int, float, str]
"""Who goes first: (-priority, waiting since (s; earlier first), id): smaller goes first."""


def rank_key(priority: int, waiting_since: float | None, agv_id: str) -> Rank:
    """The rank of an AGV: higher job priority first, then the one waiting longest, then id.

    An AGV that is not waiting ranks as if it had started waiting now and later
    than anyone waiting: ``waiting_since`` None sorts after every time.
    """
    return (-int(priority), math.inf if waiting_since is None else float(waiting_since), agv_id)


@dataclass(frozen=True, eq=False)
class ZoneGeometry:
    """A zone's outline (K, 2) m, its kind, and its axis (the unit vector along its length)."""

    name: str
    kind: ZoneKind
    polygon: npt.NDArray[np.float64]
    axis: tuple[float, float]

    @cached_property
    def lo(self) -> npt.NDArray[np.float64]:
        """The lower-left corner of the zone's bounding box (m)."""
        return self.polygon.min(axis=0)  # type: ignore[no-any-return]

    @cached_property
    def hi(self) -> npt.NDArray[np.float64]:
        """The upper-right corner of the zone's bounding box (m)."""
        return self.polygon.max(axis=0)  # type: ignore[no-any-return]

    @classmethod
    def of(cls, zone: Zone) -> ZoneGeometry:
        """The geometry of a site zone; the axis is the polygon's principal direction."""
        pts = zone.vertices()
        centred = pts - pts.mean(axis=0)
        _, vecs = np.linalg.eigh(centred.T @ centred)
        ax = vecs[:, -1]
        # a fixed sign (pointing +x, or +y when vertical) so that every party agrees
        if ax[0] < -1e-12 or (abs(ax[0]) <= 1e-12 and ax[1] < 0):
            ax = -ax
        return cls(zone.name, ZoneKind(zone.kind), pts, (float(ax[0]), float(ax[1])))

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether (x, y) lies inside the outline or within ``margin`` m of it."""
        return bool(points_in_polygon(np.array([[x, y]]), self.polygon, margin)[0])

    def direction_of(self, dx: float, dy: float) -> int:
        """+1 or -1: which way along the zone's axis a motion (dx, dy) goes (0: across)."""
        along = dx * self.axis[0] + dy * self.axis[1]
        return 0 if abs(along) < 1e-9 else (1 if along > 0 else -1)
