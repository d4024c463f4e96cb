"""Named errors of the telemetry layer (recorder, reader, viewer plumbing); free of rerun."""

from __future__ import annotations

__all__ = ["RecordingReadError", "TelemetryError", "ViewerError"]


class TelemetryError(ValueError):
    """A frame or site that cannot be logged: says which object and which field."""


class RecordingReadError(TelemetryError):
    """An .rrd file that cannot be read, or lacks the entity or component asked for."""


class ViewerError(TelemetryError):
    """The Rerun viewer could not be found, started or reached."""
