"""Read a Rerun .rrd recording back into plain Python and numpy, with the SDK's reader.

Example::

    rec = read_rrd("run.rrd")
    rec.entity_paths()                      # ['/events/assignment', '/kpi/queue_length', ...]
    rec.row_count("/world/agvs/footprint")  # rows on the tick timeline
    rec.agv_positions(tick=120)             # {'agv_00': (x, y), ...} in metres

Built on ``rerun.chunk.RrdReader`` (rerun-sdk 0.41; the dataframe query API there
needs the optional datafusion package, so chunks are read as Arrow record batches
instead). Values are latest-at: the value of a component at tick N is its last row
at or before N, as the viewer shows it. Spatial values are float32 in a recording
(Rerun's component type), so compare them with ``np.float32(x)``, not ``x``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa  # type: ignore[import-untyped]  # no stubs; rerun-sdk depends on it
from rerun.chunk import RrdReader

from fleet.viewer.entities import (
    AGV_FOOTPRINT,
    AGV_HEADING,
    EVENTS,
    MAP,
    SEQUENCE_TIMELINE,
    TIME_TIMELINE,
)
from fleet.viewer.errors import RecordingReadError

__all__ = ["EventRow", "Recording", "Series", "read_rrd"]


@dataclass(frozen=True)
class EventRow:
    """One text-log row: tick, simulated time (s), kind (entity leaf), level, text."""

    tick: int
    t: float
    kind: str
    level: str
    text: str


@dataclass
class Series:
    """All temporal rows of one component of one entity, sorted by tick (stable)."""

    ticks: npt.NDArray[np.int64]
    times_ns: npt.NDArray[np.int64]
    values: list[Any]


@dataclass
class Recording:
    """A recording read into memory: static values and per-component series."""

    path: Path
    application_id: str
    recording_id: str
    static: dict[tuple[str, str], Any] = field(default_factory=dict)
    series: dict[tuple[str, str], Series] = field(default_factory=dict)
    rows: dict[tuple[str, str], int] = field(default_factory=dict)   # (entity, timeline) -> rows
    timelines: set[str] = field(default_factory=set)                 # every index column seen

    # ---------------------------------------------------------------- queries
    def entity_paths(self) -> list[str]:
        """Every entity with data, sorted (the recording's own ``/__properties`` left out).

    Paths start with ``/``; every query also takes them without it.
    """
        names = {e for e, _c in self.static} | {e for e, _c in self.series}
        return sorted(n for n in names if not n.startswith("/__"))

    def components(self, entity: str) -> list[str]:
        """Component names of one entity (``Archetype:field``), sorted."""
        entity = _norm(entity)
        names = {c for e, c in self.static if e == entity} | {
            c for e, c in self.series if e == entity}
        if not names:
            raise RecordingReadError(f"{self.path}: no entity {entity!r}")
        return sorted(names)

    def row_count(self, entity: str, timeline: str = SEQUENCE_TIMELINE) -> int:
        """Number of rows the entity has on ``timeline`` (0 if it has none there)."""
        self.components(entity)
        return self.rows.get((_norm(entity), timeline), 0)

    def static_value(self, entity: str, component: str) -> Any:
        """The static value of a component: one row, i.e. the list of its instances."""
        entity = _norm(entity)
        try:
            return self.static[(entity, component)]
        except KeyError:
            raise RecordingReadError(
                f"{self.path}: no static {component!r} on {entity!r}") from None

    def get_series(self, entity: str, component: str) -> Series:
        """The temporal rows of one component."""
        entity = _norm(entity)
        try:
            return self.series[(entity, component)]
        except KeyError:
            raise RecordingReadError(
                f"{self.path}: no temporal {component!r} on {entity!r}") from None

    def latest_at(self, entity: str, component: str, tick: int) -> Any:
        """The component's value at ``tick``: its last row at or before it."""
        entity = _norm(entity)
        s = self.get_series(entity, component)
        i = int(np.searchsorted(s.ticks, tick, side="right")) - 1
        if i < 0:
            raise RecordingReadError(
                f"{self.path}: {component!r} on {entity!r} has no row at or before tick {tick}")
        return s.values[i]

    def agv_positions(self, tick: int) -> dict[str, tuple[float, float]]:
        """AGV id -> (x, y) metres at ``tick``: footprint centres, ids from the heading labels."""
        ids = self.latest_at(AGV_HEADING, "Arrows2D:labels", tick)
        centers = self.latest_at(AGV_FOOTPRINT, "Ellipses2D:centers", tick)
        return {agv_id: (float(x), float(y)) for agv_id, (x, y) in zip(ids, centers, strict=True)}

    def events(self) -> list[EventRow]:
        """Every text-log row under ``events/``, in (tick, kind) order."""
        out: list[EventRow] = []
        prefix = f"/{EVENTS}/"
        for (entity, component), s in self.series.items():
            if not entity.startswith(prefix) or component != "TextLog:text":
                continue
            levels = self.get_series(entity, "TextLog:level").values
            kind = entity[len(prefix):]
            out.extend(EventRow(int(k), float(t) * 1e-9, kind, str(lv[0]), str(tx[0]))
                       for k, t, lv, tx in zip(s.ticks, s.times_ns, levels, s.values,
                                               strict=True))
        out.sort(key=lambda e: (e.tick, e.kind))
        return out

    def map_image(self) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float64],
                                 npt.NDArray[np.float64]]:
        """(image (H, W) class ids, translation (3,), matrix (3, 3)) of the occupancy map.

        Pixel (u, v) of the image is at map point ``translation + matrix @ (u, v, 0)``.
        """
        entity = MAP
        fmt = self.static_value(entity, "SegmentationImage:format")[0]
        buffer = np.asarray(self.static_value(entity, "SegmentationImage:buffer")[0],
                            dtype=np.uint8)
        image = buffer.reshape(int(fmt["height"]), int(fmt["width"]))
        translation = np.asarray(self.static_value(entity, "Transform3D:translation")[0],
                                 dtype=np.float64)
        # Rerun stores Mat3x3 column-major.
        matrix = np.asarray(self.static_value(entity, "Transform3D:mat3x3")[0],
                            dtype=np.float64).reshape(3, 3).T
        return image, translation, matrix

    def content(self) -> dict[str, Any]:
        """Everything but Rerun's own row and chunk ids, for comparing two recordings."""
        return {
            "static": {k: _plain(v) for k, v in sorted(self.static.items())},
            "series": {k: (s.ticks.tolist(), s.times_ns.tolist(), [_plain(v) for v in s.values])
                       for k, s in sorted(self.series.items())},
            "rows": dict(sorted(self.rows.items())),
            "timelines": sorted(self.timelines),
        }


def read_rrd(path: str | Path) -> Recording:
    """Read the first recording store of an .rrd file."""
    path = Path(path)
    if not path.is_file():
        raise RecordingReadError(f"{path}: no such recording file")
    try:
        reader = RrdReader(path)
        stores = reader.recordings()
    except Exception as exc:  # the SDK raises bare ValueError/OSError/IOError variants
        raise RecordingReadError(f"{path}: not a readable .rrd file ({exc})") from exc
    if not stores:
        raise RecordingReadError(f"{path}: holds no recording (only blueprints?)")
    store = stores[0]
    rec = Recording(path, store.application_id, store.recording_id)
    pending: dict[tuple[str, str], list[tuple[npt.NDArray[np.int64], npt.NDArray[np.int64],
                                              list[Any]]]] = {}
    for chunk in reader.stream(store=store):
        _add_chunk(rec, pending, chunk.entity_path, chunk.is_static, chunk.to_record_batch())
    for key, parts in pending.items():
        ticks = np.concatenate([p[0] for p in parts])
        times = np.concatenate([p[1] for p in parts])
        values = [v for p in parts for v in p[2]]
        order = np.argsort(ticks, kind="stable")
        rec.series[key] = Series(ticks[order], times[order], [values[i] for i in order])
    return rec


def _add_chunk(rec: Recording, pending: dict[tuple[str, str], list[Any]], entity: str,
               static: bool, batch: pa.RecordBatch) -> None:
    """File one chunk's rows under (entity, component)."""
    data = [f.name for f in batch.schema
            if (f.metadata or {}).get(b"rerun:kind") == b"data"]
    if static:
        for name in data:
            column = batch.column(name)
            # The last row wins, as the viewer does with repeated static logs.
            rec.static[(entity, name)] = _row_values(column)[-1]
        return
    names = batch.schema.names
    rec.timelines.update(f.name for f in batch.schema
                         if (f.metadata or {}).get(b"rerun:kind") == b"index")
    if SEQUENCE_TIMELINE not in names:
        return           # rows on other timelines only: not written by the fleet recorder
    ticks = np.asarray(batch.column(SEQUENCE_TIMELINE).to_numpy(zero_copy_only=False),
                       dtype=np.int64)
    if TIME_TIMELINE in names:
        times = batch.column(TIME_TIMELINE).cast(pa.int64()).to_numpy(zero_copy_only=False)
        times = np.asarray(times, dtype=np.int64)
    else:
        times = np.zeros(len(ticks), dtype=np.int64)
    for timeline in (SEQUENCE_TIMELINE, TIME_TIMELINE):
        if timeline in names:
            key = (entity, timeline)
            rec.rows[key] = rec.rows.get(key, 0) + batch.num_rows
    for name in data:
        column = batch.column(name)
        valid = np.asarray(column.is_valid().to_numpy(zero_copy_only=False), dtype=bool)
        values = _row_values(column)
        keep = np.flatnonzero(valid)
        pending.setdefault((entity, name), []).append(
            (ticks[keep], times[keep], [values[i] for i in keep]))


def _row_values(column: pa.Array) -> list[Any]:
    """One Python value per row: numeric fixed-size lists as (k, n) arrays, else plain lists."""
    if isinstance(column, pa.ChunkedArray):
        column = column.combine_chunks()
    item = column.type.value_type if pa.types.is_list(column.type) else None
    if item is not None and pa.types.is_fixed_size_list(item) and (
            pa.types.is_floating(item.value_type) or pa.types.is_integer(item.value_type)):
        width = item.list_size
        offsets = column.offsets.to_numpy()
        flat = column.values.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)
        return [flat[offsets[i]:offsets[i + 1]] for i in range(len(column))]
    if item is not None and (pa.types.is_floating(item) or pa.types.is_integer(item)):
        offsets = column.offsets.to_numpy()
        flat = column.values.to_numpy(zero_copy_only=False)
        return [flat[offsets[i]:offsets[i + 1]] for i in range(len(column))]
    return list(column.to_pylist())


def _norm(entity: str) -> str:
    """Entity paths as the recording spells them: with a leading slash."""
    return "/" + entity.lstrip("/")


def _plain(value: Any) -> Any:
    """A comparable form of one row value (arrays become nested lists)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value
