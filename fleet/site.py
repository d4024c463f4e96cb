"""The site model: map, stations, walkways, people, pallets, fleet, production plan, zones.

A site is one YAML file, validated by pydantic (unknown keys are errors) and
then checked against its map: station names are unique, stations and AGV
start poses lie on free cells with room for the AGV (the largest at a
station, each at its start, no two starts touching), every referenced station
exists, no load outweighs every AGV, walkways and zones lie inside the map.
What needs a search of the map (can an AGV drive there?) is
:func:`fleet.dispatch.site_check.site_problems`'s. Every problem is reported at once in a
:class:`SiteError` that names the file and each field path
(``stations[3] 'P1-feed'.pose``). Units: metres, radians, seconds, kg.

The map is a path relative to the site file (the project's grid format, a
ROS map_server YAML, or a MovingAI ``.map``), optionally with a resolution or
origin override (``map: {path: warehouse.map, resolution: 1.0}``), or the
project's grid format written inline (``map: {resolution: 0.25, size_m: [20,
10], obstacles: [[x0, y0, x1, y1], ...]}`` or ``map: {resolution: 1, rows:
[...]}``).

Example: ``site = load_site("printing-factory"); site.station("P1-feed").pose``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Self

import numpy as np
import numpy.typing as npt
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    GetJsonSchemaHandler,
    NonNegativeFloat,
    PositiveFloat,
    PositiveInt,
    ValidationError,
    WithJsonSchema,
    model_validator,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema

from fleet.energy import EnergyModel
from fleet.errors import FleetError
from fleet.kinds import JobKind, StationKind
from planner.grid import GridMap
from planner.validation import error_reason

__all__ = [
    "SCHEMA_PATH",
    "AgvConfig",
    "AgvSpec",
    "BatterySpec",
    "FleetSpec",
    "JobGenerator",
    "MapSpec",
    "NamedArea",
    "PalletSpec",
    "PeopleSpec",
    "PlanBar",
    "Pose",
    "Site",
    "SiteError",
    "SiteSpec",
    "Station",
    "Walkway",
    "Zone",
    "ZoneKind",
    "bundled_sites",
    "load_site",
    "site_from_data",
    "site_json_schema",
]

SITES_DIR = Path(__file__).resolve().parent / "sites"
SCHEMA_PATH = SITES_DIR / "site.schema.json"
"""The JSON Schema of site files, shipped beside the bundled sites (which name it on their
first line for editors); :func:`site_json_schema` generates it."""


class SiteError(FleetError, ValueError):
    """A site file that cannot be used: every problem, each with its field path.

    Attributes: ``source`` (the file, or a label for inline data) and
    ``problems``, a list of ``(path, message)``.
    """

    def __init__(self, source: str, problems: Sequence[tuple[str, str]]) -> None:
        self.source = source
        self.problems = list(problems)
        lines = [f"  {path}: {msg}" if path else f"  {msg}" for path, msg in self.problems]
        count = len(self.problems)
        head = f"{source}: {count} problem{'s' if count != 1 else ''} in the site"
        super().__init__("\n".join([head, *lines]))


# ---------------------------------------------------------------- value types
def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


Finite = Annotated[float, AfterValidator(_finite)]
Point = tuple[Finite, Finite]


def _rect(v: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = v
    if not (x0 < x1 and y0 < y1):
        raise ValueError(f"a rectangle is [x0, y0, x1, y1] with x0 < x1 and y0 < y1, got {list(v)}")
    return v


Rect = Annotated[tuple[Finite, Finite, Finite, Finite], AfterValidator(_rect)]


def _span(v: tuple[float, float]) -> tuple[float, float]:
    if v[0] > v[1]:
        raise ValueError(f"a range is [min, max] with min <= max, got {list(v)}")
    return v


Span = Annotated[tuple[NonNegativeFloat, NonNegativeFloat], AfterValidator(_span)]
_NAME_PATTERN = r"^[A-Za-z0-9_.:-]+$"
Name = Annotated[str, Field(min_length=1, max_length=64, pattern=_NAME_PATTERN)]
_NAME_SCHEMA: JsonSchemaValue = {"type": "string", "minLength": 1, "maxLength": 64,
                                 "pattern": _NAME_PATTERN}
# a station name, or a list of them (picked from uniformly)
_ONE_OR_MORE_NAMES: JsonSchemaValue = {
    "anyOf": [_NAME_SCHEMA, {"type": "array", "items": _NAME_SCHEMA, "minItems": 1}]}


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Pose(_Model):
    """A pose in the map frame: x, y in metres, theta in radians (0 = +x, counter-clockwise).

    Written in YAML as ``[x, y, theta]`` (or ``[x, y]``, theta 0) or as a mapping.
    """

    x: Finite
    y: Finite
    theta: Finite = 0.0

    @model_validator(mode="before")
    @classmethod
    def _from_list(cls, data: Any) -> Any:
        if isinstance(data, list | tuple):
            if len(data) not in (2, 3):
                raise ValueError(f"a pose is [x, y] or [x, y, theta], got {len(data)} numbers")
            return dict(zip(("x", "y", "theta"), data, strict=False))
        return data

    def xy(self) -> tuple[float, float]:
        """(x, y) in metres."""
        return (self.x, self.y)

    @classmethod
    def __get_pydantic_json_schema__(cls, core: CoreSchema,
                                     handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        # the list form is what site files use; the schema must accept it too
        mapping = handler.resolve_ref_schema(handler(core))
        return {"anyOf": [{"type": "array", "items": {"type": "number"}, "minItems": 2,
                           "maxItems": 3, "description": "[x, y] or [x, y, theta]"},
                          mapping],
                "title": "Pose", "description": mapping.get("description", "")}


# ------------------------------------------------------------------- the map
class MapSpec(_Model):
    """Where the occupancy grid comes from: a file, or the project's grid format inline.

    A string in YAML is taken as ``path``. With ``path``, ``resolution`` and
    ``origin`` override the file's own (a MovingAI map has no resolution: its
    cells are taken as 1 m unless overridden). Without it, the grid is inline:
    ``resolution`` and either ``rows`` (ASCII: ``.`` free, ``#`` occupied,
    ``?`` unknown, top line = highest y) or ``size_m`` with ``obstacles``
    (rectangles [x0, y0, x1, y1] in metres).
    """

    path: str | None = None
    resolution: PositiveFloat | None = None
    origin: tuple[Finite, Finite, Finite] | None = None
    rows: list[str] | None = None
    size_m: tuple[PositiveFloat, PositiveFloat] | None = None
    obstacles: list[Rect] | None = None

    @model_validator(mode="before")
    @classmethod
    def _from_path(cls, data: Any) -> Any:
        return {"path": data} if isinstance(data, str) else data

    @classmethod
    def __get_pydantic_json_schema__(cls, core: CoreSchema,
                                     handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        mapping = handler.resolve_ref_schema(handler(core))
        return {"anyOf": [{"type": "string", "description": "a map file, relative to the site "
                                                           "file"}, mapping],
                "title": "MapSpec", "description": mapping.get("description", "")}

    @model_validator(mode="after")
    def _one_source(self) -> Self:
        if self.path is not None:
            inline = [k for k in ("rows", "size_m", "obstacles") if getattr(self, k) is not None]
            if inline:
                raise ValueError(f"give either path or an inline grid, not both (found path and "
                                 f"{', '.join(inline)})")
            return self
        if self.resolution is None:
            raise ValueError("an inline grid needs resolution (m per cell)")
        if (self.rows is None) == (self.size_m is None):
            raise ValueError("an inline grid needs exactly one of rows or size_m")
        if self.obstacles is not None and self.size_m is None:
            raise ValueError("obstacles go with size_m, not with rows")
        return self


# --------------------------------------------------------------- the places
class Station(_Model):
    """A place where an AGV picks, drops, charges or parks.

    ``service_s`` is the dwell time of a pick or drop there (s; None: the
    agent's default). ``capacity`` is how many loads the station holds at
    once (None: unlimited); the dispatcher may use it to hold back deliveries.
    """

    name: Name
    kind: StationKind
    pose: Pose
    service_s: NonNegativeFloat | None = None
    capacity: PositiveInt | None = None


class Walkway(_Model):
    """A polyline (m) that people walk along between workstations; walkways sharing an
    end point (within 0.3 m) join into one network."""

    name: Name
    points: list[Point] = Field(min_length=2)


class PeopleSpec(_Model):
    """People walking the walkways: each walks a walkway end to end, pauses there for a
    time drawn uniformly from ``pause_s``, then takes a walkway from that end.

    A person stops while an AGV is within ``yield_gap_m`` ahead (edge to edge),
    and turns back after waiting ``patience_s``; one who turned back twice without
    a step between (an AGV each way) walks past an AGV that stands beside the way
    with ``squeeze_gap_m`` to spare (edge to edge, across the way).
    """

    count: int = Field(default=0, ge=0, le=1000)
    speed_mps: PositiveFloat = 1.2
    speed_sd_mps: NonNegativeFloat = 0.1
    pause_s: Span = (5.0, 30.0)
    radius_m: PositiveFloat = 0.3
    yield_gap_m: NonNegativeFloat = 0.5
    patience_s: PositiveFloat = 10.0
    squeeze_gap_m: NonNegativeFloat = 0.2


class NamedArea(_Model):
    """A named axis-aligned rectangle [x0, y0, x1, y1] (m)."""

    name: Name
    rect: Rect


class PalletSpec(_Model):
    """Unknown static obstacles (a pallet left in an aisle): not in the AGVs' map.

    Pallets appear as a Poisson process (``rate_per_h``), stay for an
    exponentially distributed time (mean ``mean_lifetime_s``), measure
    ``size_m`` (turned by a quarter turn half of the time), and lie wholly
    inside one of ``areas`` on free cells, at least ``station_clearance_m``
    from every station, ``min_agv_distance_m`` from every AGV's edge,
    ``min_person_distance_m`` from every person and ``walkway_clearance_m``
    from every walkway. At most ``max_count`` exist at once. With ``passage_m``
    above 0 a pallet cuts no station and no AGV off from another: where a vehicle
    that wide could drive between two of them, it still can (0: no such rule). A pallet
    keeps ``zone_clearance_m`` from every traffic zone's bounding box (an AGV leaving a
    one-lane lane must turn out of its mouth).
    """

    rate_per_h: NonNegativeFloat = 0.0
    mean_lifetime_s: PositiveFloat = 600.0
    size_m: tuple[PositiveFloat, PositiveFloat] = (1.2, 0.8)
    areas: list[NamedArea] = []
    max_count: int = Field(default=5, ge=0, le=1000)
    station_clearance_m: NonNegativeFloat = 1.5
    min_agv_distance_m: NonNegativeFloat = 5.0
    min_person_distance_m: NonNegativeFloat = 1.0
    walkway_clearance_m: NonNegativeFloat = 0.5
    passage_m: NonNegativeFloat = 0.0
    zone_clearance_m: NonNegativeFloat = 0.0

    @model_validator(mode="after")
    def _areas_if_pallets(self) -> Self:
        if self.rate_per_h > 0 and not self.areas:
            raise ValueError("pallets with rate_per_h > 0 need at least one area")
        return self


# ------------------------------------------------------------------ the fleet
class BatterySpec(EnergyModel):
    """The fleet's batteries: the dispatcher's and agents' energy model
    (:class:`fleet.energy.EnergyModel`, every field settable here) plus the charge
    the AGVs start a run with (``initial_soc``, a fraction of ``capacity_wh``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    initial_soc: Annotated[float, Field(ge=0.0, le=1.0)] = 0.8

    def energy_model(self) -> EnergyModel:
        """The energy model alone (without the start charge)."""
        return EnergyModel(**self.model_dump(exclude={"initial_soc"}))


class AgvSpec(_Model):
    """One AGV: its id and where it starts (a pose, or a station's name); the optional
    fields override the fleet's defaults for this AGV."""

    id: Name
    start: Pose | Name
    battery_soc: Annotated[float, Field(ge=0.0, le=1.0)] | None = None
    radius_m: PositiveFloat | None = None
    max_speed_mps: PositiveFloat | None = None
    payload_kg: PositiveFloat | None = None


class FleetSpec(_Model):
    """The AGVs and their shared limits (defaults: the paper's dynamics, Sang et al. 2024)."""

    radius_m: PositiveFloat = 0.5
    max_speed_mps: PositiveFloat = 2.0
    max_reverse_mps: NonNegativeFloat = 0.0
    max_yaw_rate_radps: PositiveFloat = 0.7
    max_accel_mps2: PositiveFloat = 0.4
    max_yaw_accel_radps2: PositiveFloat = 1.7
    payload_kg: PositiveFloat = 1000.0
    sensor_range_m: PositiveFloat = 5.0
    battery: BatterySpec = BatterySpec()
    agvs: list[AgvSpec] = Field(min_length=1)


@dataclass(frozen=True)
class AgvConfig:
    """One AGV with every default applied and its start resolved to a pose (m, m, rad)."""

    id: str
    start: tuple[float, float, float]
    radius_m: float
    max_speed_mps: float
    max_reverse_mps: float
    max_yaw_rate_radps: float
    max_accel_mps2: float
    max_yaw_accel_radps2: float
    payload_kg: float
    sensor_range_m: float
    battery_wh: float
    battery_soc: float


# ------------------------------------------------------------ the production
class JobGenerator(_Model):
    """One recurring transport of the production plan.

    Releases come every ``period_s`` (plus a uniform jitter of +-``jitter_s``,
    first at ``phase_s``, random in [0, period) when not given), or as a
    Poisson process at ``rate_per_h``; exactly one of the two. Each release
    picks one of ``pickup`` and one of ``dropoff`` uniformly. ``priority`` is
    0 (lowest) to 10; the deadline is the release time plus
    ``deadline_slack_s``; ``mass_kg`` is the load (kg, required: the job's load must weigh
    something, and no more than the largest AGV payload).
    """

    name: Name
    kind: JobKind
    pickup: Annotated[list[Name], WithJsonSchema(_ONE_OR_MORE_NAMES)] = Field(min_length=1)
    dropoff: Annotated[list[Name], WithJsonSchema(_ONE_OR_MORE_NAMES)] = Field(min_length=1)
    period_s: PositiveFloat | None = None
    rate_per_h: PositiveFloat | None = None
    jitter_s: NonNegativeFloat = 0.0
    phase_s: NonNegativeFloat | None = None
    priority: int = Field(default=5, ge=0, le=10)
    deadline_slack_s: PositiveFloat
    mass_kg: PositiveFloat

    @model_validator(mode="before")
    @classmethod
    def _one_station_as_list(cls, data: Any) -> Any:
        if isinstance(data, dict):
            data = dict(data)
            for key in ("pickup", "dropoff"):
                if isinstance(data.get(key), str):
                    data[key] = [data[key]]
        return data

    @model_validator(mode="after")
    def _timing(self) -> Self:
        if (self.period_s is None) == (self.rate_per_h is None):
            raise ValueError("give exactly one of period_s (regular) or rate_per_h (Poisson)")
        if self.period_s is None and (self.jitter_s or self.phase_s is not None):
            raise ValueError("jitter_s and phase_s go with period_s, not with rate_per_h")
        if self.period_s is not None and self.jitter_s >= self.period_s / 2:
            raise ValueError(f"jitter_s ({self.jitter_s}) must be below half of period_s "
                             f"({self.period_s}) so that releases keep their order")
        return self

    @property
    def mean_interval_s(self) -> float:
        """Mean time between releases, s."""
        if self.period_s is not None:
            return self.period_s
        assert self.rate_per_h is not None
        return 3600.0 / self.rate_per_h


# ---------------------------------------------------------------- the zones
class ZoneKind(StrEnum):
    """How traffic coordination treats a zone."""

    SINGLE_VEHICLE = "single_vehicle"     # one AGV at a time
    SAME_DIRECTION = "same_direction"     # several, all travelling the same way


class Zone(_Model):
    """A traffic zone: a polygon (>= 3 points, m) or a rectangle [x0, y0, x1, y1] (m)."""

    name: Name
    kind: ZoneKind
    polygon: list[Point] | None = None
    rect: Rect | None = None

    @model_validator(mode="after")
    def _one_shape(self) -> Self:
        if (self.polygon is None) == (self.rect is None):
            raise ValueError("a zone needs exactly one of polygon or rect")
        if self.polygon is not None:
            if len(self.polygon) < 3:
                raise ValueError(f"a zone polygon needs >= 3 points, got {len(self.polygon)}")
            if _polygon_area(np.asarray(self.polygon)) <= 0.0:
                raise ValueError("a zone polygon must enclose an area (points not all on a line)")
        return self

    def vertices(self) -> npt.NDArray[np.float64]:
        """The outline as (K, 2) metres (a rectangle's four corners counter-clockwise)."""
        if self.rect is not None:
            x0, y0, x1, y1 = self.rect
            return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
        return np.asarray(self.polygon, dtype=np.float64)


def _polygon_area(pts: npt.NDArray[np.float64]) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


# ------------------------------------------------------------------ the bar
class PlanBar(_Model):
    """When a fleet "carries the plan" (``agvfleet campaign --check``, ``agvfleet size``),
    besides no collision, no stuck AGV and every job accounted for.

    ``backlog_h``: the jobs still open at the shift's end must be less than this many hours
    of the fleet's work at the rate it finished jobs in the shift (h); a fleet that keeps up
    finishes them at the rate the plan releases them, so the default is one hour of demand.
    ``lead_time_p95_s``: the 95th percentile of the lead times of the jobs done (release to
    drop-off) must be under this (s).
    """

    backlog_h: PositiveFloat = 1.0
    lead_time_p95_s: PositiveFloat = 1800.0


# ----------------------------------------------------------------- the site
class SiteSpec(_Model):
    """A site file as written: see the module docstring and fleet/sites/printing-factory.yaml.

    ``demand_scale`` multiplies every job generator's rate (divides its
    period): 2.0 runs the same plan twice as fast. ``carries_plan`` is the bar a fleet
    must meet to carry the plan (:class:`PlanBar`; its defaults when not given).
    """

    name: Name
    description: str = ""
    map: MapSpec
    stations: list[Station] = Field(min_length=1)
    walkways: list[Walkway] = []
    people: PeopleSpec = PeopleSpec()
    pallets: PalletSpec = PalletSpec()
    fleet: FleetSpec
    production: list[JobGenerator] = []
    demand_scale: PositiveFloat = 1.0
    carries_plan: PlanBar = PlanBar()
    zones: list[Zone] = []


@dataclass(frozen=True, eq=False)
class Site:
    """A validated site with its map loaded.

    ``grid`` is the static map: all that an AGV agent is given (people and
    pallets are never in it). ``source`` is the file the site came from.
    """

    spec: SiteSpec
    grid: GridMap
    source: str

    @property
    def name(self) -> str:
        """The site's name."""
        return self.spec.name

    @property
    def stations(self) -> tuple[Station, ...]:
        """Every station, in file order."""
        return tuple(self.spec.stations)

    @cached_property
    def _by_name(self) -> dict[str, Station]:
        return {s.name: s for s in self.spec.stations}

    def station(self, name: str) -> Station:
        """The station called ``name``; KeyError naming the site if there is none."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"site {self.name!r} has no station {name!r}") from None

    def stations_of(self, kind: StationKind | str) -> tuple[Station, ...]:
        """Every station of one kind, in file order."""
        kind = StationKind(kind)
        return tuple(s for s in self.spec.stations if s.kind is kind)

    @cached_property
    def agvs(self) -> tuple[AgvConfig, ...]:
        """Every AGV of the fleet with defaults applied, in file order."""
        f = self.spec.fleet
        out = []
        for a in f.agvs:
            pose = self.station(a.start).pose if isinstance(a.start, str) else a.start
            out.append(AgvConfig(
                id=a.id, start=(pose.x, pose.y, pose.theta),
                radius_m=a.radius_m or f.radius_m,
                max_speed_mps=a.max_speed_mps or f.max_speed_mps,
                max_reverse_mps=f.max_reverse_mps, max_yaw_rate_radps=f.max_yaw_rate_radps,
                max_accel_mps2=f.max_accel_mps2, max_yaw_accel_radps2=f.max_yaw_accel_radps2,
                payload_kg=a.payload_kg or f.payload_kg, sensor_range_m=f.sensor_range_m,
                battery_wh=f.battery.capacity_wh,
                battery_soc=f.battery.initial_soc if a.battery_soc is None else a.battery_soc))
        return tuple(out)

    @cached_property
    def energy(self) -> EnergyModel:
        """The fleet's energy model (the site file's ``fleet.battery``)."""
        return self.spec.fleet.battery.energy_model()

    def walkway_lines(self) -> tuple[npt.NDArray[np.float64], ...]:
        """Each walkway as a (K, 2) array of metres."""
        return tuple(np.asarray(w.points, dtype=np.float64) for w in self.spec.walkways)

    def with_demand_scale(self, scale: float) -> Site:
        """The same site with every job generator running ``scale`` times as often."""
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"demand scale must be a positive number, got {scale}")
        return Site(self.spec.model_copy(update={"demand_scale": scale}), self.grid, self.source)


def site_json_schema() -> str:
    """The JSON Schema (draft 2020-12) of a site file as text, generated from
    :class:`SiteSpec`: sorted keys, two-space indent, a final newline, as
    :data:`SCHEMA_PATH` holds it. What it cannot say (relations between fields, places
    against the map) :func:`load_site` checks."""
    schema: dict[str, Any] = {"$schema": "https://json-schema.org/draft/2020-12/schema"}
    schema.update(SiteSpec.model_json_schema())
    schema["title"] = "agvfleet site file"
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"


# ------------------------------------------------------------------ loading
def bundled_sites() -> tuple[str, ...]:
    """Names of the sites shipped in fleet/sites/, sorted."""
    return tuple(sorted(p.stem for p in SITES_DIR.glob("*.yaml") if not p.stem.endswith("-map")))


def load_site(path_or_name: str | Path) -> Site:
    """Load and validate a site file, or a bundled site by name (``"printing-factory"``)."""
    path = Path(path_or_name)
    if not path.is_file():
        bundled = SITES_DIR / f"{path_or_name}.yaml"
        if isinstance(path_or_name, str) and "/" not in path_or_name and bundled.is_file():
            path = bundled
        else:
            raise SiteError(str(path_or_name), [("", f"no such site file, nor a bundled site of "
                                                     f"that name (bundled: "
                                                     f"{', '.join(bundled_sites()) or 'none'})")])
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise SiteError(str(path), [("", f"cannot read the file: {exc}")]) from None
    except yaml.YAMLError as exc:
        raise SiteError(str(path), [("", f"not valid YAML{_yaml_where(exc)}")]) from None
    return site_from_data(data, base_dir=path.parent, source=str(path))


def _yaml_where(exc: yaml.YAMLError) -> str:
    """Where and what of a YAML error, on one line: `` at line 2, column 1: expected ...``."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    what = problem or " ".join(str(exc).split())
    return f"{where}: {what}"


def site_from_data(data: Any, *, base_dir: str | Path = ".", source: str = "<site>") -> Site:
    """Validate site data (as parsed from YAML); map paths are taken relative to ``base_dir``."""
    if not isinstance(data, dict):
        raise SiteError(source, [("", f"a site file is a mapping of keys, got "
                                      f"{type(data).__name__}")])
    try:
        spec = SiteSpec.model_validate(data)
    except ValidationError as exc:
        # the members of a union fail at one path: one line, the alternatives joined
        merged: dict[str, list[str]] = {}
        for e in exc.errors():
            reason = "missing: the field is required" if e["type"] == "missing" else \
                error_reason(e)
            merged.setdefault(_loc_path(e["loc"], data), []).append(reason)
        raise SiteError(source, [(path, "; or ".join(msgs))
                                 for path, msgs in merged.items()]) from None
    grid = _load_grid(spec.map, Path(base_dir), source)
    problems = list(_check(spec, grid))
    if problems:
        raise SiteError(source, problems)
    return Site(spec, grid, source)


def _loc_path(loc: tuple[int | str, ...], data: Any) -> str:
    """``('stations', 3, 'kind')`` -> ``stations[3] 'P1-feed'.kind``: list items named
    by their ``name`` or ``id`` where the raw data has one."""
    out = ""
    node = data
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
            node = node[part] if isinstance(node, list) and part < len(node) else None
            if isinstance(node, dict):
                label = node.get("name", node.get("id"))
                if isinstance(label, str):
                    out += f" {label!r}"
        else:
            if "-" in part or "[" in part or part[:1].isupper():
                continue   # pydantic's names for union members (Pose, constrained-str), not fields
            out += f".{part}" if out else part
            node = node.get(part) if isinstance(node, dict) else None
    return out


def _load_grid(spec: MapSpec, base_dir: Path, source: str) -> GridMap:
    # imported here: the loaders pull in PIL, which a site that never loads a map can skip
    from planner.errors import MapFormatError
    from planner.maps import grid_from_ascii, grid_from_rectangles, load_map

    if spec.path is None:
        assert spec.resolution is not None
        origin = spec.origin or (0.0, 0.0, 0.0)
        try:
            if spec.rows is not None:
                return grid_from_ascii(spec.rows, resolution=spec.resolution, origin=origin,
                                       name=f"{source}#map")
            assert spec.size_m is not None
            return grid_from_rectangles(spec.size_m, spec.obstacles or [],
                                        resolution=spec.resolution, origin=origin,
                                        name=f"{source}#map")
        except ValueError as exc:
            raise SiteError(source, [("map", str(exc))]) from None
    path = (base_dir / spec.path).resolve()
    if not path.is_file():
        raise SiteError(source, [("map.path", f"no such map file: {path}")])
    try:
        grid = load_map(path)
    except MapFormatError as exc:
        raise SiteError(source, [("map.path", str(exc))]) from None
    if spec.resolution is not None or spec.origin is not None:
        grid = GridMap(grid.cells, resolution=spec.resolution or grid.resolution,
                       origin=spec.origin or grid.origin, name=grid.name,
                       unknown_is_obstacle=grid.unknown_is_obstacle)
    return grid


# ------------------------------------------------------- checks with the map
def _check(spec: SiteSpec, grid: GridMap) -> Iterator[tuple[str, str]]:
    """Relations between fields, and geometry against the map: (path, message) pairs."""
    for field, items, key in (("stations", spec.stations, "name"),
                              ("fleet.agvs", spec.fleet.agvs, "id"),
                              ("production", spec.production, "name"),
                              ("zones", spec.zones, "name")):
        labels = [getattr(item, key) for item in items]
        first: dict[str, int] = {}
        for i, label in enumerate(labels):
            if label in first:
                yield (f"{field}[{i}] {label!r}.{key}", f"duplicate {key} (also {field}"
                                                        f"[{first[label]}])")
            first.setdefault(label, i)
    names = {st.name for st in spec.stations}
    fleet = spec.fleet
    # the dispatcher plans on the map inflated by the largest radius: a station must fit it
    widest = max(a.radius_m or fleet.radius_m for a in fleet.agvs)
    for i, st in enumerate(spec.stations):
        where = f"stations[{i}] {st.name!r}.pose"
        problems = list(_free_pose(grid, st.pose, where, f"station {st.name!r}"))
        yield from problems
        if not problems:
            yield from _fits(grid, st.pose, widest, where, f"station {st.name!r}",
                             "the largest AGV")
    for i, agv in enumerate(fleet.agvs):
        where = f"fleet.agvs[{i}] {agv.id!r}.start"
        if isinstance(agv.start, str):
            if agv.start not in names:
                yield (where, f"no station named {agv.start!r}")
        else:
            problems = list(_free_pose(grid, agv.start, where, f"AGV {agv.id!r} start"))
            yield from problems
            if not problems:
                yield from _fits(grid, agv.start, agv.radius_m or fleet.radius_m, where,
                                 f"AGV {agv.id!r} start", "its footprint")
    yield from _unique_starts(spec)
    heaviest = max(a.payload_kg or fleet.payload_kg for a in fleet.agvs)
    for i, gen in enumerate(spec.production):
        where = f"production[{i}] {gen.name!r}"
        if gen.mass_kg > heaviest:
            yield (f"{where}.mass_kg", f"a load of {gen.mass_kg:g} kg is heavier than any AGV "
                                       f"can carry (largest payload {heaviest:g} kg)")
        for key in ("pickup", "dropoff"):
            for j, st_name in enumerate(getattr(gen, key)):
                if st_name not in names:
                    yield (f"{where}.{key}[{j}]", f"no station named {st_name!r}")
        if set(gen.pickup) & set(gen.dropoff):
            yield (where, f"a station is both pickup and drop-off: "
                          f"{sorted(set(gen.pickup) & set(gen.dropoff))}")

    for i, walk in enumerate(spec.walkways):
        where = f"walkways[{i}] {walk.name!r}.points"
        for j, p in enumerate(walk.points):
            if not _inside(grid, p):
                yield (f"{where}[{j}]", f"point {list(p)} lies outside the map")
        for j, (a, b) in enumerate(zip(walk.points, walk.points[1:], strict=False)):
            if a == b:
                yield (f"{where}[{j + 1}]", "repeats the point before it")
            elif _inside(grid, a) and _inside(grid, b) and (cell := _first_wall(grid, a, b)):
                yield (f"{where}[{j}]", f"the segment to point {j + 1} crosses an obstacle at "
                                        f"cell {cell}: people cannot walk through it")
    if spec.people.count and not spec.walkways:
        yield ("people.count", f"{spec.people.count} people need at least one walkway")
    for i, area in enumerate(spec.pallets.areas):
        x0, y0, x1, y1 = area.rect
        if not all(_inside(grid, c) for c in ((x0, y0), (x1, y1), (x0, y1), (x1, y0))):
            yield (f"pallets.areas[{i}] {area.name!r}.rect", "rectangle reaches outside the map")
    for i, zone in enumerate(spec.zones):
        if not all(_inside(grid, (float(x), float(y))) for x, y in zone.vertices()):
            yield (f"zones[{i}] {zone.name!r}.{'rect' if zone.rect else 'polygon'}",
                   "zone reaches outside the map")


def _inside(grid: GridMap, p: tuple[float, float]) -> bool:
    """Whether a map-frame point lies on the map (its edges included)."""
    fx, fy = grid.world_to_cell_float(*p)
    return -0.5 <= fx <= grid.width - 0.5 and -0.5 <= fy <= grid.height - 0.5


def _first_wall(grid: GridMap, a: tuple[float, float],
                b: tuple[float, float]) -> tuple[int, int] | None:
    """The first blocked cell on segment a-b (sampled at a quarter cell), or None."""
    n = max(2, math.ceil(math.dist(a, b) / (grid.resolution / 4)) + 1)
    for t in np.linspace(0.0, 1.0, n):
        cx, cy = grid.world_to_cell(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        if grid.in_bounds(cx, cy) and grid.blocked[cy, cx]:
            return (cx, cy)
    return None


def _free_pose(grid: GridMap, pose: Pose, path: str, what: str) -> Iterator[tuple[str, str]]:
    cx, cy = grid.world_to_cell(pose.x, pose.y)
    if not grid.in_bounds(cx, cy):
        yield (path, f"{what} at ({pose.x}, {pose.y}) m lies outside the map "
                     f"({grid.size_m[0]} x {grid.size_m[1]} m)")
    elif grid.blocked[cy, cx]:
        yield (path, f"{what} at ({pose.x}, {pose.y}) m is inside an obstacle: cell ({cx}, {cy}) "
                     f"is not free")


def _fits(grid: GridMap, pose: Pose, radius: float, path: str, what: str,
          whose: str) -> Iterator[tuple[str, str]]:
    """A disc of ``radius`` (m) at a free pose that touches a wall: at the cell centre (what
    the inflated map blocks) or at the point itself (what the world's collisions see)."""
    cx, cy = grid.world_to_cell(pose.x, pose.y)
    gap = min(float(grid.clearance[cy, cx]), grid.clearance_at(pose.x, pose.y))
    if gap <= radius:
        yield (path, f"{what} at ({pose.x}, {pose.y}) m is {gap:.2f} m from a wall: "
                     f"{whose} (radius {radius:g} m) does not fit there")


def _unique_starts(spec: SiteSpec) -> Iterator[tuple[str, str]]:
    """AGVs whose footprints overlap where they start (a collision before the first step)."""
    fleet = spec.fleet
    stations = {s.name: s for s in spec.stations}
    placed: list[tuple[str, tuple[float, float], float]] = []
    for i, agv in enumerate(fleet.agvs):
        if isinstance(agv.start, str):
            if agv.start not in stations:
                continue
            xy = stations[agv.start].pose.xy()
        else:
            xy = agv.start.xy()
        radius = agv.radius_m or fleet.radius_m
        for other, oxy, oradius in placed:
            if xy == oxy:
                yield (f"fleet.agvs[{i}] {agv.id!r}.start",
                       f"starts where AGV {other!r} starts, at {list(xy)} m")
                break
            if math.dist(xy, oxy) < radius + oradius:
                yield (f"fleet.agvs[{i}] {agv.id!r}.start",
                       f"starts {math.dist(xy, oxy):.2f} m from AGV {other!r}, closer than "
                       f"their radii ({radius:g} + {oradius:g} m): they would touch")
                break
        placed.append((agv.id, xy, radius))
