"""Row buffers that leave as one ``send_columns`` call per entity.

Logging 20 AGVs row by row costs ~0.2 ms per archetype per tick in the SDK's
Python layer; buffering rows and sending them as columns costs ~0.03 ms per tick
for the same data (measured on rerun-sdk 0.41), so the recorder only appends
numpy arrays per tick and converts to Arrow once per flush.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa  # type: ignore[import-untyped]  # no stubs; rerun-sdk depends on it
import rerun as rr

from fleet.viewer.entities import SEQUENCE_TIMELINE, TIME_TIMELINE

__all__ = ["RowBuffer", "SeriesBuffer", "StripBuffer", "nanos"]

# Arrow type of one LineStrip2D component: list<fixed_size_list<float32, 2>>.
_STRIP_TYPE: pa.DataType = rr.components.LineStrip2DBatch._ARROW_DATATYPE


def nanos(t: float) -> int:
    """Seconds to integer nanoseconds, rounded.

    The SDK's numeric ``TimeColumn(duration=...)`` path truncates ``t * 1e9``
    (0.3 s becomes 299 999 999 ns), so the recorder hands it nanoseconds itself.
    """
    return round(t * 1e9)


class RowBuffer:
    """Rows of one entity waiting to be sent: (tick, time) per row, arrays per field.

    Every row holds ``count`` instances; each field holds one array (or list of
    strings) of ``count`` items per row, or a single item per row when the field
    is a splat (see :meth:`send`).
    """

    __slots__ = ("counts", "entity", "fields", "ticks", "times_ns")

    def __init__(self, entity: str) -> None:
        self.entity = entity
        self.ticks: list[int] = []
        self.times_ns: list[int] = []
        self.counts: list[int] = []
        self.fields: dict[str, list[Any]] = {}

    def __len__(self) -> int:
        return len(self.ticks)

    def add(self, tick: int, t_ns: int, count: int, **fields: Any) -> None:
        """Append one row of ``count`` instances."""
        self.ticks.append(tick)
        self.times_ns.append(t_ns)
        self.counts.append(count)
        for name, value in fields.items():
            self.fields.setdefault(name, []).append(value)

    def indexes(self) -> list[rr.TimeColumn]:
        """The two timeline columns of the buffered rows."""
        return [
            rr.TimeColumn(SEQUENCE_TIMELINE, sequence=np.asarray(self.ticks, dtype=np.int64)),
            rr.TimeColumn(
                TIME_TIMELINE,
                duration=np.asarray(self.times_ns, dtype=np.int64).astype("timedelta64[ns]"),
            ),
        ]

    def column(self, name: str) -> Any:
        """All rows of one field joined: an ndarray, or a flat list for string fields."""
        parts = self.fields[name]
        if parts and isinstance(parts[0], list):
            return [item for part in parts for item in part]
        return np.concatenate(parts) if parts else np.zeros((0,))

    def send(self, rec: rr.RecordingStream, archetype: Any) -> None:
        """Send all rows as ``archetype.columns(...)`` partitioned by instance count; clear."""
        if not self.ticks:
            return
        try:
            kwargs = {name: self.column(name) for name in self.fields}
            columns = archetype.columns(**kwargs).partition(self.counts)
            rr.send_columns(self.entity, indexes=self.indexes(), columns=columns, recording=rec)
        finally:
            # Rows that failed to convert are dropped, not retried at every later flush.
            self.clear()

    def clear(self) -> None:
        """Forget the buffered rows."""
        self.ticks.clear()
        self.times_ns.clear()
        self.counts.clear()
        self.fields.clear()


class StripBuffer(RowBuffer):
    """Rows of line strips: each row is a list of (K, 2) polylines, sent as LineStrips2D."""

    __slots__ = ("points", "strip_lengths")

    def __init__(self, entity: str) -> None:
        super().__init__(entity)
        self.points: list[npt.NDArray[np.float64]] = []
        self.strip_lengths: list[int] = []

    def add_strips(
        self, tick: int, t_ns: int, strips: Sequence[npt.NDArray[np.float64]], **fields: Any
    ) -> None:
        """Append one row holding ``strips`` ((K, 2) arrays) and per-strip ``fields``.
        """
        self.add(tick, t_ns, len(strips), **fields)
        if strips:
            # One copy per row: the caller may reuse its arrays after this call.
            self.points.append(np.concatenate(strips))
            self.strip_lengths.extend([len(strip) for strip in strips])

    def send_strips(self, rec: rr.RecordingStream) -> None:
        """Send all rows as LineStrips2D columns; clear."""
        if not self.ticks:
            return
        try:
            self._send_strips(rec)
        finally:
            self.clear()

    def _send_strips(self, rec: rr.RecordingStream) -> None:
        # One cast for the whole flush instead of one per strip.
        flat = (np.concatenate(self.points).astype(np.float32, copy=False) if self.points
                else np.zeros((0, 2), dtype=np.float32))
        offsets = np.zeros(len(self.strip_lengths) + 1, dtype=np.int32)
        np.cumsum(self.strip_lengths, out=offsets[1:])
        values = pa.FixedSizeListArray.from_arrays(
            pa.array(flat.ravel(), type=pa.float32()), type=_STRIP_TYPE.value_type)
        strips = pa.ListArray.from_arrays(pa.array(offsets), values, type=_STRIP_TYPE)
        # An Arrow array of the component's own type passes through the SDK unconverted.
        kwargs = {name: self.column(name) for name in self.fields}
        columns = rr.LineStrips2D.columns(strips=strips, **kwargs).partition(self.counts)
        rr.send_columns(self.entity, indexes=self.indexes(), columns=columns, recording=rec)

    def clear(self) -> None:
        """Forget the buffered rows and points."""
        super().clear()
        self.points.clear()
        self.strip_lengths.clear()


class SeriesBuffer:
    """One scalar per key per row (battery per AGV), sent as one Scalars entity per key.

    Rows are kept as (keys, values) so a tick costs one append, whatever the number
    of keys; the split into ``prefix/<key>`` entities happens once per flush.
    """

    __slots__ = ("prefix", "rows", "ticks", "times_ns")

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.ticks: list[int] = []
        self.times_ns: list[int] = []
        self.rows: list[tuple[tuple[str, ...], npt.NDArray[np.float64]]] = []

    def __len__(self) -> int:
        return len(self.ticks)

    def add(self, tick: int, t_ns: int, keys: tuple[str, ...],
            values: npt.NDArray[np.float64]) -> None:
        """Append one row: ``values[i]`` belongs to ``keys[i]``."""
        self.ticks.append(tick)
        self.times_ns.append(t_ns)
        self.rows.append((keys, values))

    def send(self, rec: rr.RecordingStream) -> None:
        """Send one Scalars column per key; clear."""
        if not self.ticks:
            return
        try:
            ticks = np.asarray(self.ticks, dtype=np.int64)
            times = np.asarray(self.times_ns, dtype=np.int64).astype("timedelta64[ns]")
            for key, rows, values in self._by_key():
                rr.send_columns(
                    f"{self.prefix}/{key}",
                    indexes=[rr.TimeColumn(SEQUENCE_TIMELINE, sequence=ticks[rows]),
                             rr.TimeColumn(TIME_TIMELINE, duration=times[rows])],
                    columns=rr.Scalars.columns(scalars=values),
                    recording=rec)
        finally:
            self.ticks.clear()
            self.times_ns.clear()
            self.rows.clear()

    def _by_key(self) -> list[tuple[str, npt.NDArray[np.intp], npt.NDArray[np.float64]]]:
        """(key, row indices, values) per key, first-seen key order.

        Consecutive rows with the same keys (the usual case: a fixed fleet) are
        stacked into one matrix, so the work is per run of rows, not per value.
        """
        rows_of: dict[str, list[npt.NDArray[np.intp]]] = {}
        values_of: dict[str, list[npt.NDArray[np.float64]]] = {}
        start = 0
        while start < len(self.rows):
            keys = self.rows[start][0]
            stop = start + 1
            while stop < len(self.rows) and self.rows[stop][0] == keys:
                stop += 1
            block = np.vstack([v for _k, v in self.rows[start:stop]]).reshape(stop - start, -1)
            index = np.arange(start, stop)
            for j, key in enumerate(keys):
                rows_of.setdefault(key, []).append(index)
                values_of.setdefault(key, []).append(block[:, j])
            start = stop
        return [(key, np.concatenate(rows_of[key]), np.concatenate(values_of[key]))
                for key in rows_of]
