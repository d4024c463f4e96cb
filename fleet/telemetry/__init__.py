"""Fleet telemetry as plain data: frames, events and the site view (no rerun here).

The Rerun recorder and bridge that log them are :mod:`fleet.viewer`.
"""
