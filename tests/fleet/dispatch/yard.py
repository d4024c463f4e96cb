"""The small site the dispatcher tests share, and their job and history helpers.

A 20 x 10 m floor: pickup and drop-off stations along its sides (A, B, C), one charger
(CH), two parking spots (P1, P2), and a station walled into a closed box (IN, which no
AGV can reach); two AGVs, v1 nearer A, v2 nearer C.
"""

from __future__ import annotations

from typing import Any

from fleet.dispatch.store import JobStore
from fleet.jobs import JobSpec, JobState, Load
from fleet.site import Site, site_from_data

__all__ = ["states_of", "transport", "yard"]

_STATIONS = [
    {"name": "A", "kind": "paper_roll_store", "pose": [2.0, 2.0, 0.0], "service_s": 3},
    {"name": "B", "kind": "press_feed", "pose": [18.0, 2.0, 0.0], "service_s": 3},
    {"name": "C", "kind": "cutter", "pose": [18.0, 8.0, 0.0], "service_s": 3},
    {"name": "CH", "kind": "charger", "pose": [10.0, 9.0, 0.0]},
    {"name": "P1", "kind": "parking", "pose": [4.0, 8.0, 0.0]},
    {"name": "P2", "kind": "parking", "pose": [6.0, 8.0, 0.0]},
    {"name": "IN", "kind": "cutter", "pose": [10.0, 5.0, 0.0]},   # walled in: unreachable
]


def yard(**fleet: Any) -> Site:
    """The yard; ``fleet`` overrides fields of its fleet (``agvs``, ``battery``...)."""
    data: dict[str, Any] = {
        "name": "yard",
        # a 20 x 10 m floor with a closed 2 x 2 m box around station IN
        "map": {"resolution": 0.25, "size_m": [20.0, 10.0],
                "obstacles": [[8.5, 3.5, 11.5, 3.75], [8.5, 6.25, 11.5, 6.5],
                              [8.5, 3.75, 8.75, 6.25], [11.25, 3.75, 11.5, 6.25]]},
        "stations": _STATIONS,
        "fleet": {"payload_kg": 1000, "agvs": [{"id": "v1", "start": [4.0, 5.0, 0.0]},
                                                {"id": "v2", "start": [15.0, 8.0, 0.0]}],
                  **fleet},
    }
    return site_from_data(data, source="<yard>")


def transport(pickup: str = "A", dropoff: str = "B", **kw: Any) -> JobSpec:
    """A 200 kg transport from ``pickup`` to ``dropoff``."""
    return JobSpec(pickup=pickup, dropoff=dropoff, load=Load(mass_kg=200), **kw)


def states_of(store: JobStore, job_id: str) -> list[JobState]:
    """The states a job went through, oldest first."""
    return [e.to_state for e in store.events(job_id)]
