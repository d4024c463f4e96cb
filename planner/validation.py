"""Human text for pydantic validation errors: where (a field path) and why, one line each.

Every reader of pydantic models (map files here; site files, wire messages and JSON payloads
in ``fleet``) words its problems with these functions, so that a field path and a reason read
the same wherever they are shown:

    nodes[1].sequenceId: Input should be greater than or equal to 0 (got -1)
"""

from __future__ import annotations

from collections.abc import Sequence

from pydantic import ValidationError
from pydantic_core import ErrorDetails

__all__ = ["Loc", "error_path", "error_reason", "one_line", "validation_problems"]

Loc = tuple[int | str, ...]
"""A pydantic error location: field names and list indices, outermost first."""

# Error kinds whose reason is clearer with the value that was given: a wrong type, a text that
# does not parse as one, an enum or literal member, a number out of range or not finite. (Other
# reasons either quote the value already, as the custom validators do, or concern a whole
# object.)
_SHOW_INPUT = (
    "_type", "_parsing", "enum", "greater_than", "less_than", "literal_error", "finite_number",
)
_INPUT_CHARS = 40


def error_path(loc: Loc) -> str:
    """``('nodes', 1, 'sequenceId')`` -> ``nodes[1].sequenceId``; ``""`` for the whole input."""
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text


def error_reason(err: ErrorDetails) -> str:
    """pydantic's message for one error, without its ``Value error, `` prefix, and with the
    given value appended (``... less than or equal to 100 (got 101)``) where it helps."""
    message = str(err["msg"]).removeprefix("Value error, ")
    if any(part in err["type"] for part in _SHOW_INPUT) and "input" in err:
        message += f" (got {_short(err['input'])})"
    return message


def validation_problems(exc: ValidationError) -> list[tuple[str, str]]:
    """Each error of ``exc`` as ``(field path, reason)``, in pydantic's order."""
    return [(error_path(err["loc"]), error_reason(err))
            for err in exc.errors(include_url=False)]


def one_line(problems: ValidationError | Sequence[tuple[str, str]], *,
             whole: str = "(message)") -> str:
    """The first problem as ``path: reason`` and how many others there are:
    ``battery: Field required (and 1 more)``. ``whole`` names a problem of the input as a
    whole (an empty path); ``""`` leaves such a problem as its reason alone."""
    if isinstance(problems, ValidationError):
        problems = validation_problems(problems)
    if not problems:
        return "invalid"
    path, reason = problems[0]
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    head = path or whole
    return f"{head}: {reason}{more}" if head else f"{reason}{more}"


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= _INPUT_CHARS else text[: _INPUT_CHARS - 3] + "..."
