"""Small sites and frames with known values for the telemetry tests."""

from __future__ import annotations

import numpy as np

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
from planner.grid import OCCUPIED, UNKNOWN, GridMap

OBSTACLE = (9, 1)        # cell (x, y) that is occupied
UNKNOWN_CELL = (0, 7)    # cell (x, y) that is unknown


def small_site(yaw: float = 0.0) -> SiteView:
    """A 12 x 8 grid of 0.5 m cells, origin (1, 2) m: one obstacle, one unknown cell."""
    cells = np.zeros((8, 12), dtype=np.uint8)
    cells[OBSTACLE[1], OBSTACLE[0]] = OCCUPIED
    cells[UNKNOWN_CELL[1], UNKNOWN_CELL[0]] = UNKNOWN
    grid = GridMap(cells, resolution=0.5, origin=(1.0, 2.0, yaw), name="small")
    return SiteView(
        "small", grid,
        stations=(StationView("press", "press_feed", 2.0, 3.0),
                  StationView("charger", "charger", 6.0, 5.0)),
        walkways=(np.array([[1.0, 2.5], [7.0, 2.5]]),),
        zones=(("ink", "hazard", np.array([[5.0, 4.0], [6.0, 4.0], [6.0, 5.0]])),))


def agv_xy(i: int, tick: int) -> tuple[float, float]:
    """Where AGV i is at a tick (m)."""
    return (1.0 + 0.1 * tick + i, 3.0 + 0.5 * i)


def small_frames(ticks: int = 30, agvs: int = 3) -> list[TelemetryFrame]:
    """Frames with known AGV positions; AGV 0's path changes every 10 ticks, AGV 2 has none."""
    frames = []
    for tick in range(ticks):
        views = []
        for i in range(agvs):
            x, y = agv_xy(i, tick)
            path = None
            if i != 2:
                k = tick // 10 if i == 0 else 0
                path = (np.array([[2.0, 2.0], [8.0 - k, 6.0], [9.0, 6.0]]) if i == 0
                        else np.array([[1.0, 1.0], [2.0, 2.0]]))
            views.append(AgvView(
                f"agv_{i}", x, y, theta=0.1 * i, radius=0.4, status="to_pickup",
                battery=90.0 - i - 0.01 * tick, path=path,
                trajectory=np.array([[x, y], [x + 0.2, y]])))
        events: tuple[FleetEvent, ...] = ()
        if tick == 5:
            events = (FleetEvent(0.5, "assignment", "job_1 to agv_0", agv_id="agv_0"),
                      FleetEvent(0.5, "collision", "agv_1 hit a pallet", "error"))
        if tick == 20:
            events = (FleetEvent(2.0, "yield", "agv_1 yields", "warn"),)
        frames.append(TelemetryFrame(
            tick=tick, t=0.1 * tick, agvs=tuple(views),
            people=(PersonView("p1", 3.0, 4.0 + 0.01 * tick),),
            pallets=(PalletView("pal", 4.0, 4.0, 4.5, 5.0),) if tick < 15 else (),
            jobs=(JobLine("job_1", "paper_roll", "assigned", (2.0, 3.0), (6.0, 5.0), "agv_0"),),
            kpis={"throughput_per_h": float(tick), "queue_length": float(tick % 4)},
            events=events))
    return frames
