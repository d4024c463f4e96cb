"""Deterministic synthetic sites and frames for recorder benchmarks, tests and screenshots.

Not a simulator: AGVs circle on fixed lanes between the rack rows of a small
hall, people wander on a seeded random walk. It exercises every part of a
TelemetryFrame with the sizes of a busy site (paths that shrink as they are
followed, a fresh DWA trajectory every tick, job lines, KPIs, events) without
needing the simulator.

Example: ``site = synthetic_site(); frames = list(synthetic_frames(site, ticks=100))``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fleet.telemetry.frames import (
    AgvView,
    FleetEvent,
    JobLine,
    PalletView,
    PersonView,
    SiteView,
    StationView,
    TelemetryFrame,
)
from planner.grid import UNKNOWN, GridMap

__all__ = ["FrameSizes", "synthetic_frames", "synthetic_site"]

_STATUSES = ("to_pickup", "picking", "to_dropoff", "dropping", "idle", "charging", "yielding")


@dataclass(frozen=True)
class FrameSizes:
    """How many of each thing a synthetic frame holds, and how long paths are (points)."""

    agvs: int = 20
    people: int = 10
    pallets: int = 5
    jobs: int = 20
    path_points: int = 40
    trajectory_points: int = 20
    candidates: int = 0          # candidate trajectories per AGV


def synthetic_site(width_m: float = 60.0, height_m: float = 40.0,
                   resolution: float = 0.25) -> SiteView:
    """A hall with outer walls, four rack rows, an unknown corner and a few stations."""
    w, h = round(width_m / resolution), round(height_m / resolution)
    blocked = np.zeros((h, w), dtype=bool)
    blocked[:2, :] = blocked[-2:, :] = True
    blocked[:, :2] = blocked[:, -2:] = True
    for k in range(4):           # rack rows, 2 m wide, leaving lanes between
        x0 = round((10.0 + 11.0 * k) / resolution)
        blocked[round(8 / resolution):round(30 / resolution), x0:x0 + round(2 / resolution)] = True
    grid = GridMap.from_blocked(blocked, resolution=resolution, origin=(0.0, 0.0, 0.0),
                                name="synthetic hall")
    cells = grid.cells.copy()
    cells[2:round(5 / resolution), -round(8 / resolution):-2] = UNKNOWN
    grid = grid.with_cells(cells)
    stations = (
        StationView("press_1_feed", "press_feed", 5.0, 35.0),
        StationView("press_2_feed", "press_feed", 15.0, 35.0),
        StationView("cutter", "cutter", 45.0, 35.0),
        StationView("paper_store", "paper_roll_store", 5.0, 4.0),
        StationView("shipping", "shipping_dock", 30.0, 4.0),
        StationView("charger_1", "charger", 55.0, 20.0),
    )
    walkways = (np.array([[3.0, 32.5], [57.0, 32.5]]), np.array([[3.0, 6.0], [57.0, 6.0]]))
    zones = (("ink_room", "hazard", np.array([[50.0, 26.0], [57.0, 26.0], [57.0, 31.0],
                                              [50.0, 31.0]])),)
    return SiteView("synthetic", grid, stations, walkways, zones)


def _lane(k: int, points: int) -> npt.NDArray[np.float64]:
    """A closed loop (points, 2) in metres around rack row k % 4, offset per AGV."""
    cx = 11.0 + 11.0 * (k % 4)
    grow = 0.5 * (k // 4 % 3)
    half_w, half_h = 3.0 + grow, 12.0 + grow
    s = np.linspace(0.0, 2 * math.pi, points, endpoint=False)
    # A rounded rectangle: superellipse with exponent 4.
    c, sn = np.cos(s), np.sin(s)
    x = cx + half_w * np.sign(c) * np.abs(c) ** 0.5
    y = 19.0 + half_h * np.sign(sn) * np.abs(sn) ** 0.5
    return np.column_stack([x, y])


def synthetic_frames(site: SiteView, *, ticks: int, sizes: FrameSizes | None = None,
                     seed: int = 0, dt: float = 0.1) -> Iterator[TelemetryFrame]:
    """``ticks`` frames of ``dt`` seconds each; the same arguments give the same frames."""
    sizes = sizes or FrameSizes()
    rng = np.random.default_rng(seed)
    lanes = [_lane(k, 400) for k in range(sizes.agvs)]
    phase = rng.integers(0, 400, sizes.agvs)
    people = rng.uniform((4.0, 4.0), (56.0, 36.0), (sizes.people, 2))
    pallets = tuple(PalletView(f"pallet_{i}", 4.0 + 10 * i, 20.0, 5.2 + 10 * i, 21.2)
                    for i in range(sizes.pallets))
    stations = [(st.x, st.y) for st in site.stations]
    for tick in range(ticks):
        t = tick * dt
        agvs = []
        for k, lane in enumerate(lanes):
            i = int(phase[k] + tick) % len(lane)
            x, y = lane[i]
            nx, ny = lane[(i + 1) % len(lane)]
            theta = math.atan2(ny - y, nx - x)
            # The remaining path shrinks by one point every 5 ticks, as waypoints are passed.
            start = (i // 5) * 5
            path = np.take(lane, np.arange(start, start + sizes.path_points), axis=0, mode="wrap")
            traj = np.take(lane, np.arange(i, i + sizes.trajectory_points), axis=0, mode="wrap")
            cands = None
            if sizes.candidates:
                spread = np.linspace(-0.3, 0.3, sizes.candidates)[:, None, None]
                cands = traj[None] + spread * np.array([[[-math.sin(theta), math.cos(theta)]]])
            agvs.append(AgvView(
                id=f"agv_{k:02d}", x=float(x), y=float(y), theta=theta, radius=0.45, v=1.0,
                status=_STATUSES[(k + tick // 300) % len(_STATUSES)],
                battery=100.0 - 0.01 * tick - k, job_id=f"job_{k}", path=path,
                trajectory=traj, candidates=cands))
        people = np.clip(people + rng.normal(0.0, 0.05, people.shape), 3.0, 57.0)
        jobs = tuple(
            JobLine(f"job_{j}", "paper_roll", "assigned" if j % 3 else "queued",
                    stations[j % len(stations)], stations[(j + 2) % len(stations)],
                    agv_id=None if j % 3 == 0 else f"agv_{j % max(sizes.agvs, 1):02d}")
            for j in range(sizes.jobs))
        events: tuple[FleetEvent, ...] = ()
        if tick % 10 == 0:
            events = (FleetEvent(t, "assignment", f"job_{tick // 10} assigned to agv_00",
                                 agv_id="agv_00", job_id=f"job_{tick // 10}"),)
        if tick % 70 == 35:
            events += (FleetEvent(t, "yield", "agv_01 yields to agv_02", "warn",
                                  agv_id="agv_01"),)
        yield TelemetryFrame(
            tick=tick, t=t, agvs=tuple(agvs),
            people=tuple(PersonView(f"person_{p}", float(px), float(py))
                         for p, (px, py) in enumerate(people)),
            pallets=pallets, jobs=jobs,
            kpis={"throughput_per_h": 40.0 + 8.0 * math.sin(t / 15.0),
                  "queue_length": float((tick // 25) % 8)},
            events=events)
