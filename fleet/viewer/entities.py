"""Where fleet telemetry lives in a Rerun recording, and how it is coloured; free of rerun.

The recorder, the reader, the tests and the simulator runner share these names, so
the runner can name a recording (:func:`recording_id_for`) and the tests can look up
entities without importing the viewer library.

Layout (all spatial entities under ``world``, in the site's map frame, metres)::

    world                    static y-flip, so the map frame's y axis points up on screen
    world/map                occupancy image (class ids FREE/OCCUPIED/UNKNOWN)
    world/stations           labelled points
    world/walkways           line strips
    world/zones              closed line strips, labelled
    world/agvs/footprint     one ellipse per AGV (centre, radius, colour by status, label = id)
    world/agvs/heading       one arrow per AGV
    world/agvs/path          remaining global paths (logged when they change)
    world/agvs/trajectory    the DWA's chosen trajectories
    world/agvs/candidates    the DWA's candidate trajectories (off by default)
    world/people             points with radii
    world/pallets            boxes (logged when they change)
    world/jobs               arrows from pickup to drop-off (logged when they change)
    kpi/<name>               one scalar series per KPI
    kpi/battery/<agv id>     battery per AGV, percent
    events/<kind>            text log rows with a level
"""

from __future__ import annotations

import re
import uuid
from typing import Final

import numpy as np
import numpy.typing as npt

from fleet.viewer.errors import TelemetryError

__all__ = [
    "AGV_CANDIDATES",
    "AGV_FOOTPRINT",
    "AGV_HEADING",
    "AGV_PATH",
    "AGV_STATUSES",
    "AGV_TRAJECTORY",
    "APPLICATION_ID",
    "BATTERY",
    "EVENTS",
    "EVENT_LEVELS",
    "JOBS",
    "KPI",
    "MAP",
    "PALLETS",
    "PEOPLE",
    "SEQUENCE_TIMELINE",
    "STATIONS",
    "TIME_TIMELINE",
    "WALKWAYS",
    "WORLD",
    "ZONES",
    "check_path_part",
    "recording_id_for",
    "status_colors",
]

APPLICATION_ID: Final = "agvfleet"

# Timelines: simulated seconds (a Rerun duration) and control ticks (a sequence).
TIME_TIMELINE: Final = "sim_time"
SEQUENCE_TIMELINE: Final = "tick"

WORLD: Final = "world"
MAP: Final = "world/map"
STATIONS: Final = "world/stations"
WALKWAYS: Final = "world/walkways"
ZONES: Final = "world/zones"
AGV_FOOTPRINT: Final = "world/agvs/footprint"
AGV_HEADING: Final = "world/agvs/heading"
AGV_PATH: Final = "world/agvs/path"
AGV_TRAJECTORY: Final = "world/agvs/trajectory"
AGV_CANDIDATES: Final = "world/agvs/candidates"
PEOPLE: Final = "world/people"
PALLETS: Final = "world/pallets"
JOBS: Final = "world/jobs"
KPI: Final = "kpi"
BATTERY: Final = "kpi/battery"
EVENTS: Final = "events"

# Status word -> RGBA. Moving states are blues and greens, handling states teal, trouble red.
_STATUS_RGBA: Final[dict[str, tuple[int, int, int, int]]] = {
    "idle": (150, 150, 150, 255),
    "to_pickup": (50, 120, 230, 255),
    "picking": (0, 170, 170, 255),
    "to_dropoff": (40, 170, 70, 255),
    "dropping": (0, 140, 110, 255),
    "charging": (240, 200, 0, 255),
    "parking": (120, 100, 200, 255),
    "yielding": (255, 140, 0, 255),
    "stuck": (230, 80, 40, 255),
    "error": (220, 0, 0, 255),
    "lost": (120, 0, 0, 255),
}
AGV_STATUSES: Final = tuple(_STATUS_RGBA)
_STATUS_TABLE: Final = np.array(list(_STATUS_RGBA.values()), dtype=np.uint8)
_STATUS_INDEX: Final = {name: i for i, name in enumerate(_STATUS_RGBA)}

# Frame levels -> the Rerun TextLog level words.
EVENT_LEVELS: Final[dict[str, str]] = {"info": "INFO", "warn": "WARN", "error": "ERROR"}

_PATH_PART: Final = re.compile(r"[A-Za-z0-9_.\-]+")

# A fixed namespace: the same seed and scenario name give the same recording id everywhere.
_RECORDING_NS: Final = uuid.UUID("6c1f8a52-3d0e-4b9a-9a57-5f0c2a4e7d11")


def recording_id_for(seed: int, scenario: str = "") -> str:
    """The recording id of a simulator run: a UUID derived from the seed and scenario name.

    Example: ``recording_id_for(1, "demo")`` is the same string in every process.
    """
    return str(uuid.uuid5(_RECORDING_NS, f"agvfleet:{scenario}:{int(seed)}"))


def status_colors(statuses: list[str], ids: list[str]) -> npt.NDArray[np.uint8]:
    """RGBA colours (N, 4) for AGV status words; an unknown word is a TelemetryError."""
    try:
        index = [_STATUS_INDEX[s] for s in statuses]
    except KeyError:
        bad = next(i for i, s in enumerate(statuses) if s not in _STATUS_INDEX)
        raise TelemetryError(
            f"AGV {ids[bad]!r}: status {statuses[bad]!r} is not one of {', '.join(AGV_STATUSES)}"
        ) from None
    return _STATUS_TABLE[index]


def check_path_part(what: str, name: str) -> str:
    """``name`` if it is usable as one entity-path part (letters, digits, ``_.-``)."""
    if not _PATH_PART.fullmatch(name):
        raise TelemetryError(
            f"{what} {name!r} cannot name an entity: use letters, digits, '_', '.' or '-'"
        )
    return name
