"""The other AGVs as their VDA 5050 visualization messages show them.

    board = PeerBoard("agv01", radius_of={"agv02": 0.5})
    board.update(visualization)                      # from a zenoh thread
    board.wait_for({"agv02"}, t=12.3, timeout_s=1.0, alive=lambda s: True)
    peers = board.table(("agv01", "agv02"), me=(x, y, th, v, w), current=True)

Each AGV's newest report is kept (an older one arriving late is ignored). A row's stamp is
the report's site time (s), or NaN (current) when ``current`` is asked for: a lockstep tick
waits until every peer has reported for this very tick, so the table is as the world was.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import NamedTuple

import numpy as np

from agents.observation import Peers
from fleet.protocol.vda5050 import Visualization
from fleet.protocol.wire import SITE_EPOCH, site_timestamp

__all__ = ["PeerBoard", "PeerReport"]


class PeerReport(NamedTuple):
    """One AGV's last report: site time (s), x m, y m, theta rad, v m/s, w rad/s."""

    t: float
    x: float
    y: float
    theta: float
    v: float
    w: float


class PeerBoard:
    """The newest report of every other AGV; thread-safe (see the module docstring)."""

    def __init__(self, me: str, *, radius_of: Mapping[str, float],
                 default_radius: float = 0.5) -> None:
        self.me = me
        self._radius = dict(radius_of)
        self._default_radius = default_radius
        self._cond = threading.Condition()
        self._reports: dict[str, PeerReport] = {}

    def update(self, vis: Visualization) -> bool:
        """Take a visualization message; False if it is not newer than the last of its AGV."""
        serial = vis.serial_number
        pos, vel = vis.agv_position, vis.velocity
        if serial == self.me or pos is None:
            return False
        t = (vis.timestamp - SITE_EPOCH).total_seconds()
        report = PeerReport(t, pos.x, pos.y, pos.theta,
                            (vel.vx or 0.0) if vel is not None else 0.0,
                            (vel.omega or 0.0) if vel is not None else 0.0)
        with self._cond:
            last = self._reports.get(serial)
            if last is not None and last.t > report.t:
                return False
            self._reports[serial] = report
            self._cond.notify_all()
        return True

    def forget(self, serial: str) -> None:
        """Drop an AGV (its token is gone), and wake whoever waits for it: the token tracker
        has marked it gone, so a wait for it ends now rather than at its bound."""
        with self._cond:
            self._reports.pop(serial, None)
            self._cond.notify_all()

    def wait_for(self, serials: Collection[str], *, t: float, timeout_s: float,
                 alive: Callable[[str], bool]) -> list[str]:
        """Wait until each AGV of ``serials`` that is ``alive`` has reported for site time
        ``t`` (or later); returns those still missing when the bound runs out."""
        stamp = site_timestamp(t)
        wanted = [s for s in serials if s != self.me]

        def missing() -> list[str]:
            out = []
            for serial in wanted:
                report = self._reports.get(serial)
                if (report is None or site_timestamp(report.t) < stamp) and alive(serial):
                    out.append(serial)
            return out

        with self._cond:
            self._cond.wait_for(lambda: not missing(), timeout_s)
            return missing()

    def table(self, order: Sequence[str], me: PeerReport, *, current: bool) -> Peers:
        """The peers in ``order`` (this AGV's row from ``me``); AGVs never heard are left out.
        ``current``: stamp every row NaN (as of now) instead of its report's time."""
        with self._cond:
            rows = [(s, me if s == self.me else self._reports.get(s)) for s in order]
        known = [(s, r) for s, r in rows if r is not None]
        n = len(known)
        pose = np.empty((n, 3))
        twist = np.empty((n, 2))
        radius = np.empty(n)
        stamps = np.full(n, math.nan)
        for k, (serial, r) in enumerate(known):
            pose[k] = (r.x, r.y, r.theta)
            twist[k] = (r.v, r.w)
            radius[k] = self._radius.get(serial, self._default_radius)
            if not current:
                stamps[k] = r.t
        return Peers.from_arrays([s for s, _ in known], pose, twist, radius,
                                 None if current else stamps)
