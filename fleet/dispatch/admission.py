"""Admission of a job: the checks that decide, before anything is stored, whether a
job can ever be done on this site by this fleet.

A refused job raises :class:`~fleet.errors.JobRejected` with a code from
:class:`~fleet.errors.RejectCode` and a reason a person can act on:
- ``invalid_job``: the payload is not a valid :class:`~fleet.jobs.JobSpec`
  (each wrong field named with its path), or, for a job submitted through the job API
  (:func:`check_submission`), a name holds a control or format character, its release
  time lies beyond :data:`MAX_RELEASE_AHEAD_S` from now or its deadline has passed;
- ``unknown_station``: the site has no station of that name (close names
  suggested);
- ``unreachable_station``: no grid path joins the pickup and the drop-off, a
  station lies inside an obstacle, or no charger can be reached from the
  drop-off;
- ``no_capable_agv``: the load is heavier than every AGV's capacity, or even
  a full battery could not carry it from pickup to drop-off and on to a
  charger with the reserve left.
A job that passes may still wait: the AGVs able to take it may be busy or
need charging, which each dispatch round sees (``RoundResult.unassignable``).

Example::

    spec = parse_job_spec(payload)
    check_job(spec, station_cells=site_cells, travel=travel, capacities_kg=[1200.0] * 8,
              chargers=charger_cells)
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from typing import Any

from pydantic import ValidationError

from fleet.dispatch.travel import Cell, TravelModel
from fleet.energy import EnergyModel
from fleet.errors import JobRejected, RejectCode
from fleet.jobs import JobSpec
from fleet.protocol.jobs_api import unprintable
from planner.errors import InvalidEndpointError
from planner.validation import validation_problems

__all__ = ["MAX_RELEASE_AHEAD_S", "check_job", "check_submission", "parse_job_spec"]

MAX_RELEASE_AHEAD_S = 30 * 24 * 3600.0
"""How far ahead of now (s) a job's release_time may lie: a month of site time. A job
released later than that is a mistake (a time in ms, a year off), and would sit in the
store unreleased for good."""


def parse_job_spec(payload: Mapping[str, Any] | str | bytes) -> JobSpec:
    """A :class:`JobSpec` from a dict or JSON text; raises ``invalid_job`` naming each bad field."""
    try:
        if isinstance(payload, str | bytes):
            return JobSpec.model_validate_json(payload)
        return JobSpec.model_validate(payload)
    except ValidationError as exc:
        problems = "; ".join(f"{path or 'job'}: {reason}"
                             for path, reason in validation_problems(exc))
        raise JobRejected(RejectCode.INVALID_JOB, problems) from exc


def check_submission(spec: JobSpec, *, now: float,
                     ahead_s: float = MAX_RELEASE_AHEAD_S) -> None:
    """Raise ``invalid_job`` for a job submitted at site time ``now``
    (s) whose ``client_id``, ``pickup`` or ``dropoff`` holds a character that would forge or
    disguise a log line (:func:`~fleet.protocol.jobs_api.unprintable`), whose
    ``release_time`` is more than ``ahead_s`` after now, or whose ``deadline`` has already
    passed; return None otherwise. A release time in the past is fine (the load is ready)."""
    for name in ("client_id", "pickup", "dropoff"):
        value = getattr(spec, name)
        bad = unprintable(value) if value is not None else None
        if bad is not None:
            raise JobRejected(RejectCode.INVALID_JOB,
                              f"{name}: holds the character {bad}, which a name may not")
    if spec.release_time > now + ahead_s:
        raise JobRejected(RejectCode.INVALID_JOB,
                          f"release_time: {spec.release_time:g} s is more than "
                          f"{ahead_s / 86400:g} days after now ({now:.0f} s)")
    if spec.deadline is not None and spec.deadline <= now:
        raise JobRejected(RejectCode.INVALID_JOB,
                          f"deadline: {spec.deadline:g} s has passed (now {now:.0f} s)")


def _cell_of(name: str, role: str, station_cells: Mapping[str, Cell]) -> Cell:
    try:
        return station_cells[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(station_cells), n=3)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise JobRejected(RejectCode.UNKNOWN_STATION,
                          f"{role} station {name!r} is not on this site{hint}") from None


def _leg(travel: TravelModel, src: Cell, dst: Cell, what: str) -> tuple[float, float]:
    try:
        return travel.leg(src, dst)
    except InvalidEndpointError as exc:
        raise JobRejected(RejectCode.UNREACHABLE_STATION, f"{what}: {exc}") from exc


def check_job(spec: JobSpec, *, station_cells: Mapping[str, Cell], travel: TravelModel,
              capacities_kg: Iterable[float], chargers: Iterable[Cell] = (),
              energy: EnergyModel | None = None) -> None:
    """Raise :class:`JobRejected` if ``spec`` can never be done; return None if it can.

    ``station_cells`` maps station names to grid cells, ``capacities_kg``
    lists the fleet's AGV capacities, ``chargers`` the charger cells.
    """
    pickup = _cell_of(spec.pickup, "pickup", station_cells)
    dropoff = _cell_of(spec.dropoff, "dropoff", station_cells)
    loaded_m, loaded_s = _leg(travel, pickup, dropoff, f"pickup {spec.pickup!r}")
    if not math.isfinite(loaded_m):
        raise JobRejected(RejectCode.UNREACHABLE_STATION,
                          f"no path from pickup {spec.pickup!r} to dropoff {spec.dropoff!r}")
    charger_legs = [_leg(travel, dropoff, c, f"charger at cell {c}") for c in chargers]
    back_m, back_s = min(charger_legs, default=(0.0, 0.0))
    if not math.isfinite(back_m):
        raise JobRejected(RejectCode.UNREACHABLE_STATION,
                          f"no charger can be reached from dropoff {spec.dropoff!r}")
    capacities = list(capacities_kg)
    heaviest = max(capacities, default=0.0)
    if spec.load.mass_kg > heaviest:
        raise JobRejected(RejectCode.NO_CAPABLE_AGV,
                          f"load of {spec.load.mass_kg:g} kg exceeds every AGV's capacity "
                          f"(largest {heaviest:g} kg of {len(capacities)} AGVs)")
    model = energy or EnergyModel()
    if not model.can_complete(model.capacity_wh, empty_m=0.0, loaded_m=loaded_m,
                              load_kg=spec.load.mass_kg, duration_s=loaded_s,
                              to_charger_m=back_m, to_charger_s=back_s):
        raise JobRejected(RejectCode.NO_CAPABLE_AGV,
                          f"{loaded_m:.0f} m loaded plus {back_m:.0f} m to a charger is beyond "
                          "a full battery with its reserve")
