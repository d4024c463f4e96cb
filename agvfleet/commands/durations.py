"""One duration syntax for every command line option: ``600s``, ``10m``, ``8h``, ``1h30m``.

A bare number is seconds. Units: ``ms``, ``s``, ``m`` (minutes), ``h``, ``d``; parts may be
chained largest first (``1h30m``). :func:`parse_duration` gives seconds; :func:`duration_arg`
is its argparse ``type=``; :func:`format_duration` writes seconds back in the same syntax.
"""

from __future__ import annotations

import argparse
import math
import re

__all__ = ["duration_arg", "duration_or_zero_arg", "format_duration", "parse_duration"]

_UNIT_S = {"ms": 0.001, "s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}
_PART = re.compile(r"(\d+(?:\.\d*)?|\.\d+)(ms|s|m|h|d)")
_ORDER = ["d", "h", "m", "s", "ms"]


def parse_duration(text: str) -> float:
    """Seconds in ``text`` (``"10m"`` -> 600.0); ValueError with the accepted forms if bad."""
    cleaned = text.strip().lower()
    try:
        seconds = float(cleaned)
    except ValueError:
        seconds = _parse_parts(cleaned, text)
    if not math.isfinite(seconds) or seconds <= 0:
        raise ValueError(f"duration {text!r} must be a positive time, e.g. 600s, 10m or 8h")
    return seconds


def _parse_parts(cleaned: str, text: str) -> float:
    position, total, last_rank = 0, 0.0, -1
    for match in _PART.finditer(cleaned):
        rank = _ORDER.index(match.group(2))
        if match.start() != position or rank <= last_rank:
            break
        total += float(match.group(1)) * _UNIT_S[match.group(2)]
        position, last_rank = match.end(), rank
    if position != len(cleaned) or not cleaned:
        raise ValueError(f"duration {text!r} is not a time: write e.g. 600s, 10m, 8h or 1h30m")
    return total


def duration_arg(text: str) -> float:
    """argparse ``type=`` for a duration option: seconds, or argparse's one-line error."""
    try:
        return parse_duration(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def duration_or_zero_arg(text: str) -> float:
    """argparse ``type=`` for a duration that may also be ``0`` (none at all)."""
    try:
        if float(text.strip()) == 0:
            return 0.0
    except ValueError:
        pass
    return duration_arg(text)


def format_duration(seconds: float) -> str:
    """``seconds`` in the syntax :func:`parse_duration` reads (``5400`` -> ``"1h30m"``)."""
    if seconds < 1:
        return f"{seconds * 1000:g}ms"
    parts: list[str] = []
    rest = seconds
    for unit in ("d", "h", "m"):
        whole = int(rest // _UNIT_S[unit])
        if whole:
            parts.append(f"{whole}{unit}")
            rest -= whole * _UNIT_S[unit]
    if rest > 1e-9 or not parts:
        parts.append(f"{rest:g}s")
    return "".join(parts)
