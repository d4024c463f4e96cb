"""What every wire message shares: the JSON codec, the size limit, timestamps and identifiers.

Two base classes, one codec:

- :class:`WireModel` for VDA 5050 messages: camelCase field names on the wire
  (``sequence_id`` in Python is ``sequenceId`` in JSON), optional fields are
  *absent* rather than ``null`` (the official schemas give no field a null type).
- :class:`ApiModel` for the fleet's own job API: snake_case on the wire, ``null``
  accepted for an optional field (what a hand-written client tends to send).

Both are frozen pydantic models. ``msg.to_json()`` gives the bytes to publish;
``Model.from_json(payload)`` parses received bytes and raises
:class:`~fleet.protocol.errors.ProtocolError` (never a pydantic error) for anything
that is not a valid message. Parsing is strict: a number is not a string, ``1`` is
not ``true``, an unknown field is an error (VDA 5050 §6.1.1: the AGV may not
ignore a field it receives, so a field it does not know makes the message unusable),
NaN and infinities are refused (§6.1.4).

Payloads larger than :data:`MAX_PAYLOAD_BYTES` (1 MiB) are refused before parsing, on
receipt and on sending. VDA 5050 leaves the maximum to the integrator (§6.1.2); the
largest message this project builds (an order across the whole bundled site, or a
state with every node of it) is a few tens of kilobytes, so 1 MiB leaves room while
keeping one bad publisher from making every subscriber parse megabytes.

Timestamps are written as ISO 8601 UTC with milliseconds and ``Z``
(``2017-04-15T11:40:03.120Z``, the form of §6.4 with one more digit). Received
timestamps may carry any RFC 3339 offset; they are converted to UTC and cut to
whole milliseconds, so that a message survives a round trip unchanged.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from datetime import UTC, datetime, timedelta, timezone
from typing import Annotated, ClassVar, Self

from pydantic import (
    AfterValidator,
    AwareDatetime,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainSerializer,
    ValidationError,
    ValidationInfo,
    model_validator,
)
from pydantic.alias_generators import to_camel
from pydantic_core import PydanticCustomError

from fleet.protocol.errors import KeyExprError, ProtocolError
from planner.validation import error_path, error_reason

__all__ = [
    "ID_CHARACTERS",
    "MAX_ID_LENGTH",
    "MAX_PAYLOAD_BYTES",
    "PROTOCOL_VERSION",
    "SITE_EPOCH",
    "UINT32_MAX",
    "ApiModel",
    "Identifier",
    "Timestamp",
    "UInt32",
    "WireModel",
    "check_identifier",
    "format_timestamp",
    "parse_timestamp",
    "site_timestamp",
    "utc_now",
    "wire_name",
]

MAX_PAYLOAD_BYTES = 1 << 20
"""Largest payload sent or accepted, in bytes (1 MiB)."""

PROTOCOL_VERSION = "2.1.0"
"""The VDA 5050 version this project speaks; written into every header."""

UINT32_MAX = 2**32 - 1

MAX_ID_LENGTH = 128
"""Longest identifier allowed in a key expression (manufacturer, serial number, site, job id)."""

ID_CHARACTERS = "A-Z a-z 0-9 _ - . :"
"""The characters VDA 5050 recommends for IDs (§6.1.2) and requires of serial numbers (§6.3)."""

_ID_RE = re.compile(r"[A-Za-z0-9_.:\-]+")

SITE_EPOCH = datetime(2024, 1, 1, tzinfo=UTC)
"""The wall-clock instant of site time 0 s in simulated runs (any fixed instant keeps runs
reproducible; this one is easy to read in logs)."""

# RFC 3339 date-time: the date, 'T', the time with optional fraction, 'Z' or an offset.
_TIMESTAMP_RE = re.compile(
    r"(\d{4})-(\d{2})-(\d{2})[Tt](\d{2}):(\d{2}):(\d{2})(?:\.(\d{1,9}))?([Zz]|[+-]\d{2}:\d{2})"
)


# -- identifiers ----------------------------------------------------------------------------


def check_identifier(what: str, value: str) -> str:
    """Return ``value`` if it can be one level of a key expression, else raise KeyExprError.

    Allowed: 1 to :data:`MAX_ID_LENGTH` characters from :data:`ID_CHARACTERS`. This keeps
    out every character zenoh or MQTT gives a meaning to ('/', '*', '$', '#', '?', '@'),
    spaces and control characters. ``what`` names the identifier in the error
    (``"serialNumber"``, ``"site"``...).
    """
    if not isinstance(value, str):
        raise KeyExprError(what, repr(value), "is not a string")
    if not value:
        raise KeyExprError(what, value, "is empty")
    if len(value) > MAX_ID_LENGTH:
        raise KeyExprError(what, value[:20] + "...", f"is longer than {MAX_ID_LENGTH} characters")
    if not _ID_RE.fullmatch(value):
        bad = next(c for c in value if not _ID_RE.fullmatch(c))
        raise KeyExprError(what, value, f"contains {bad!r}; use only {ID_CHARACTERS}")
    return value


def _identifier(value: str) -> str:
    try:
        return check_identifier("identifier", value)
    except KeyExprError as exc:
        # pydantic adds the field path; keep only the reason
        raise ValueError(exc.problems[0][1]) from None


Identifier = Annotated[str, AfterValidator(_identifier)]
"""A string usable as one key-expression level (see :func:`check_identifier`)."""

UInt32 = Annotated[int, Field(ge=0, le=UINT32_MAX)]
"""VDA 5050's uint32: headerId, orderUpdateId, sequenceId."""


# -- timestamps -----------------------------------------------------------------------------


def format_timestamp(when: datetime) -> str:
    """``when`` as the wire string: ISO 8601, UTC, milliseconds, 'Z'.

    Example: ``format_timestamp(site_timestamp(3.25))`` is ``"2024-01-01T00:00:03.250Z"``.
    """
    if when.tzinfo is None:
        raise ValueError("timestamp must be timezone-aware (UTC)")
    utc = when.astimezone(UTC)
    return utc.strftime("%Y-%m-%dT%H:%M:%S.") + f"{utc.microsecond // 1000:03d}Z"


def parse_timestamp(text: str) -> datetime:
    """An RFC 3339 date-time string as an aware UTC datetime cut to milliseconds.

    Raises ValueError naming what is wrong (a missing time zone, an impossible date).
    """
    match = _TIMESTAMP_RE.fullmatch(text)
    if match is None:
        raise ValueError(
            f"{text[:40]!r} is not an ISO 8601 UTC timestamp like '2017-04-15T11:40:03.120Z'"
        )
    year, month, day, hour, minute, second, fraction, zone = match.groups()
    micro = int((fraction or "0").ljust(6, "0")[:6])
    if zone in ("Z", "z"):
        tz = UTC
    else:
        sign = 1 if zone[0] == "+" else -1
        offset = timedelta(hours=int(zone[1:3]), minutes=int(zone[4:6]))
        if offset >= timedelta(hours=24):
            raise ValueError(f"{text[:40]!r} has an impossible UTC offset")
        tz = timezone(sign * offset)
    try:
        when = datetime(
            int(year), int(month), int(day), int(hour), int(minute), int(second), micro, tzinfo=tz
        )
    except ValueError as exc:
        raise ValueError(f"{text[:40]!r} is not a real date and time: {exc}") from None
    return _to_millis(when)


def _to_millis(when: datetime) -> datetime:
    utc = when.astimezone(UTC)
    return utc.replace(microsecond=utc.microsecond // 1000 * 1000)


def _timestamp_in(value: object) -> object:
    return parse_timestamp(value) if isinstance(value, str) else value


Timestamp = Annotated[
    AwareDatetime,
    BeforeValidator(_timestamp_in),
    AfterValidator(_to_millis),
    PlainSerializer(format_timestamp, return_type=str, when_used="json"),
]
"""An aware UTC datetime, whole milliseconds; written as ``YYYY-MM-DDTHH:mm:ss.fffZ``."""


def site_timestamp(seconds: float, epoch: datetime = SITE_EPOCH) -> datetime:
    """The header timestamp for site time ``seconds`` (s since the run started).

    Simulated runs stamp messages with site time so that a seeded run writes the same
    bytes every time; real deployments use :func:`utc_now`.
    """
    return _to_millis(epoch + timedelta(seconds=seconds))


def utc_now() -> datetime:
    """The current wall-clock time, UTC, whole milliseconds."""
    return _to_millis(datetime.now(UTC))


# -- field names ----------------------------------------------------------------------------

# Wire names that camelCase cannot derive from a Python name.
_SPECIAL_NAMES: Mapping[str, str] = {
    "allowed_deviation_xy": "allowedDeviationXY",
    "envelopes2d": "envelopes2d",  # camelCase would give envelopes2D
    "envelopes3d": "envelopes3d",
}


def wire_name(name: str) -> str:
    """The JSON name of a VDA 5050 field: camelCase, with the spec's few irregular names."""
    return _SPECIAL_NAMES.get(name) or to_camel(name)


# -- the codec ------------------------------------------------------------------------------

_WIRE_CONTEXT = {"wire": True}


class _Codec(BaseModel):
    """to_json / from_json shared by both message families."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        allow_inf_nan=False,
        validate_by_name=True,
        validate_by_alias=True,
        serialize_by_alias=True,
    )

    message_type: ClassVar[str] = "wire"
    """The message's name in errors and logs (``"order"``, ``"JobSubmit"``...)."""

    def to_json(self) -> bytes:
        """The wire bytes: UTF-8 JSON, optional fields that are unset left out."""
        data = self.model_dump_json(by_alias=True, exclude_none=True).encode("utf-8")
        if len(data) > MAX_PAYLOAD_BYTES:
            raise ProtocolError(
                self.message_type,
                f"message is {len(data)} bytes, more than the {MAX_PAYLOAD_BYTES}-byte limit",
            )
        return data

    @classmethod
    def from_json(cls, payload: bytes | bytearray | memoryview | str) -> Self:
        """Parse and validate received bytes; raise ProtocolError saying what was wrong."""
        if isinstance(payload, str):
            text = payload
            size = len(payload.encode("utf-8", errors="surrogatepass"))
        else:
            raw = bytes(payload)
            size = len(raw)
            if size > MAX_PAYLOAD_BYTES:
                raise _too_large(cls.message_type, size)
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                bad = f"byte 0x{raw[exc.start]:02x} at offset {exc.start}"
                text_error = f"payload is not UTF-8 text ({bad})"
                raise ProtocolError(cls.message_type, text_error) from None
        if size > MAX_PAYLOAD_BYTES:
            raise _too_large(cls.message_type, size)
        try:
            return cls.model_validate_json(
                text, strict=True, by_alias=True, by_name=False, context=_WIRE_CONTEXT
            )
        except ValidationError as exc:
            raise ProtocolError(cls.message_type, describe_validation_error(exc)) from None


def _too_large(message_type: str, size: int) -> ProtocolError:
    return ProtocolError(
        message_type, f"payload is {size} bytes, more than the {MAX_PAYLOAD_BYTES}-byte limit"
    )


class WireModel(_Codec):
    """Base of the VDA 5050 messages and their parts: camelCase names, no nulls on the wire."""

    model_config = ConfigDict(alias_generator=wire_name)

    @model_validator(mode="after")
    def _refuse_nulls(self, info: ValidationInfo) -> Self:
        # No field of the official schemas may be null: an unset optional field is absent.
        # (An after-check, because a before-validator would turn JSON arrays into Python
        # lists, which strict tuple fields then refuse.)
        if info.context and info.context.get("wire"):
            for name in self.model_fields_set:
                if getattr(self, name) is None:
                    alias = type(self).model_fields[name].alias or name
                    raise PydanticCustomError(
                        "null_field",
                        "field '{key}' is null; leave an unset optional field out instead",
                        {"key": alias},
                    )
        return self


class ApiModel(_Codec):
    """Base of the job-API messages: snake_case names, null allowed for an unset field."""


# -- error text -----------------------------------------------------------------------------


def describe_validation_error(exc: ValidationError) -> list[tuple[str, str]]:
    """Each problem of a pydantic ValidationError as ``(wire path, reason)``, for humans."""
    problems: list[tuple[str, str]] = []
    for err in exc.errors(include_url=False):
        path = error_path(err["loc"])
        kind = err["type"]
        if kind == "json_invalid":
            detail = err.get("ctx", {}).get("error", err["msg"])
            problems.append(("", f"payload is not valid JSON: {detail}"))
            continue
        if kind == "missing":
            reason = "required field is missing"
        elif kind == "extra_forbidden":
            reason = "unknown field"
        else:
            if kind == "model_type" and not path:
                err = err.copy()
                err["msg"] = "payload must be a JSON object"
            reason = error_reason(err)
        problems.append((path, reason))
    return problems
