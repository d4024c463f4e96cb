"""The traffic coordination messages (fleet.protocol.traffic): every message survives the
trip bit for bit, and each kind of bad payload (unknown field, NaN, negative tick, too long
a path, a bad serial in a key) is refused with a one-line error naming the field or level."""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from fleet.protocol import ApiError, ApiErrorCode, KeyExprError, ProtocolError
from fleet.protocol.traffic import (
    MAX_PATH_POINTS,
    ChainZone,
    LeaseQuery,
    LeaseReply,
    TrafficIntent,
    WaitReport,
    misaddressed,
    serial_of_traffic_key,
    traffic_intent_key,
    traffic_intent_pattern,
    traffic_lease_key,
    traffic_lease_pattern,
    traffic_waits_key,
    traffic_waits_pattern,
)
from tests.strategies import build, ids, opt, tuples

SETTINGS = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SITE = "plant"

# Every finite double, subnormals and -0.0 included: the lockstep needs them all exact.
floats = st.floats(allow_nan=False, allow_infinity=False)
seconds = st.floats(min_value=0.0, allow_nan=False, allow_infinity=False)
ticks = st.integers(min_value=0, max_value=2**53)
priorities = st.integers(min_value=-1_000_000, max_value=1_000_000)
zones = st.text(min_size=1, max_size=16)


@st.composite
def flat_paths(draw: st.DrawFn) -> tuple[float, ...]:
    points = draw(st.integers(0, 12))
    return tuple(draw(st.lists(floats, min_size=2 * points, max_size=2 * points)))


@st.composite
def intents(draw: st.DrawFn) -> TrafficIntent:
    serial = draw(ids)
    return TrafficIntent(
        serial=serial, tick=draw(ticks), t=draw(seconds), x=draw(floats), y=draw(floats),
        radius=draw(st.floats(min_value=1e-9, max_value=100.0)), path=draw(flat_paths()),
        route=draw(flat_paths()), priority=draw(priorities), waiting_since=draw(opt(seconds)),
        active=draw(st.booleans()), yielding_to=draw(opt(ids.filter(lambda s: s != serial))),
        no_refuge=draw(st.booleans()), zones_held=draw(tuples(zones)),
        zones_wanted=draw(tuples(zones)))


chains = st.lists(st.tuples(zones, st.sampled_from([-1, 0, 1])), max_size=4,
                  unique_by=lambda c: c[0]).map(
    lambda cs: tuple(ChainZone.model_validate({"zone": z, "direction": d}) for z, d in cs))
queries = build(LeaseQuery, serial=ids, tick=ticks, t=seconds, releases=tuples(zones),
                chain=chains, waiting_since=opt(seconds))
errors = build(ApiError, code=st.sampled_from(list(ApiErrorCode)),
               message=st.text(min_size=1, max_size=20), field=opt(st.text(max_size=8)))
replies = build(LeaseReply, serial=ids, tick=ticks, granted=st.booleans(),
                priority=priorities, error=opt(errors))
reports = build(WaitReport, serial=ids, tick=ticks, t=seconds, waits_for=tuples(ids),
                priority=priorities, waiting_since=opt(seconds),
                yields=st.integers(min_value=0, max_value=10**6))

MESSAGES: dict[str, st.SearchStrategy[Any]] = {
    "TrafficIntent": intents(), "LeaseQuery": queries, "LeaseReply": replies,
    "WaitReport": reports,
}

# One valid payload of each message, for the refusals below.
VALID: dict[type[Any], dict[str, Any]] = {
    TrafficIntent: {"serial": "a", "tick": 3, "t": 0.3, "x": 1.5, "y": -2.0, "radius": 0.5,
                    "path": [1.5, -2.0, 2.0, -2.0], "route": [1.5, -2.0],
                    "waiting_since": 0.1},
    LeaseQuery: {"serial": "a", "tick": 3, "t": 0.3, "releases": ["lane"],
                 "chain": [{"zone": "cross", "direction": 1}], "waiting_since": 0.1},
    LeaseReply: {"serial": "a", "tick": 3, "granted": True, "priority": 2},
    WaitReport: {"serial": "a", "tick": 3, "t": 0.3, "waits_for": ["b"], "waiting_since": 0.1,
                 "yields": 1},
}


def _bits(value: Any) -> Any:
    """``value`` with every float as its IEEE 754 bits (``==`` holds 0.0 == -0.0)."""
    if isinstance(value, float):
        return struct.pack("<d", value)
    if isinstance(value, dict):
        return {k: _bits(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_bits(v) for v in value]
    return value


def _refusal(model: type[Any], body: dict[str, Any] | bytes) -> ProtocolError:
    """The error ``model.from_json`` raises for ``body``; it is one line naming the model."""
    payload = body if isinstance(body, bytes) else json.dumps(body).encode()
    with pytest.raises(ProtocolError) as info:
        model.from_json(payload)
    text = str(info.value)
    assert text.startswith(f"invalid {model.message_type} message: "), text
    assert "\n" not in text and "pydantic" not in text
    return info.value


def _with(model: type[Any], **changes: Any) -> dict[str, Any]:
    return {**VALID[model], **changes}


# ------------------------------------------------------------------ round trips
@pytest.mark.parametrize("name", MESSAGES)
def test_each_message_round_trips_bit_for_bit(name: str) -> None:
    @SETTINGS
    @given(MESSAGES[name])
    def check(message: Any) -> None:
        payload = message.to_json()
        back = type(message).from_json(payload)
        assert back == message
        assert _bits(back.model_dump()) == _bits(message.model_dump())
        assert back.to_json() == payload                 # and the bytes are stable

    check()


def test_floats_that_print_long_come_back_exact() -> None:
    hard = (0.1 + 0.2, 5e-324, -0.0, 1.7976931348623157e308, 2.0**-1022, math.pi * 1e-300)
    message = TrafficIntent(serial="a", tick=1, t=hard[0], x=hard[2], y=hard[1], radius=0.5,
                            path=hard[:6], route=hard[3:5], waiting_since=hard[3])
    back = TrafficIntent.from_json(message.to_json())
    assert _bits(back.path) == _bits(hard) and math.copysign(1.0, back.x) == -1.0
    assert _bits((back.t, back.y, back.waiting_since)) == _bits((hard[0], hard[1], hard[3]))


def test_unset_optional_fields_are_left_out_and_defaults_come_back() -> None:
    reply = LeaseReply(serial="a", tick=0)
    assert json.loads(reply.to_json()) == {"serial": "a", "tick": 0, "granted": False,
                                           "priority": 0}
    query = LeaseQuery.from_json(b'{"serial": "a", "tick": 0, "t": 0, "waiting_since": null}')
    assert (query.releases, query.chain, query.waiting_since) == ((), (), None)


# ------------------------------------------------------------------ refusals
@pytest.mark.parametrize("model", list(VALID), ids=lambda m: m.message_type)
def test_every_valid_template_parses(model: type[Any]) -> None:
    assert model.from_json(json.dumps(VALID[model])).serial == "a"


@pytest.mark.parametrize("model", list(VALID), ids=lambda m: m.message_type)
def test_an_unknown_field_is_refused_by_name(model: type[Any]) -> None:
    error = _refusal(model, _with(model, zone_lease="lane"))
    assert (error.field, error.reason) == ("zone_lease", "unknown field")


def test_an_unknown_field_inside_a_chain_zone_is_refused_where_it_is() -> None:
    error = _refusal(LeaseQuery, _with(LeaseQuery, chain=[
        {"zone": "cross", "direction": 1}, {"zone": "lane", "direction": -1, "speed": 1.0}]))
    assert (error.field, error.reason) == ("chain[1].speed", "unknown field")


@pytest.mark.parametrize("direction", [1.0, True, 2, -2, "1"])
def test_a_chain_zone_direction_other_than_minus_one_zero_or_one_is_refused(
        direction: object) -> None:
    error = _refusal(LeaseQuery, _with(LeaseQuery, chain=[
        {"zone": "lane", "direction": direction}]))
    assert error.field == "chain[0].direction"


NON_FINITE: list[tuple[type[Any], str, bytes]] = [
    (TrafficIntent, "t", b"NaN"), (TrafficIntent, "x", b"NaN"), (TrafficIntent, "y", b"-Infinity"),
    (TrafficIntent, "radius", b"NaN"), (TrafficIntent, "waiting_since", b"Infinity"),
    (LeaseQuery, "t", b"NaN"), (LeaseQuery, "waiting_since", b"NaN"),
    (WaitReport, "t", b"NaN"), (WaitReport, "waiting_since", b"Infinity"),
]


@pytest.mark.parametrize(("model", "name", "literal"), NON_FINITE,
                         ids=[f"{m.message_type}.{n}" for m, n, _ in NON_FINITE])
def test_nan_and_infinity_are_refused_on_receipt(model: type[Any], name: str,
                                                 literal: bytes) -> None:
    body = json.dumps(_with(model, **{name: 12345.5})).encode()
    error = _refusal(model, body.replace(b"12345.5", literal))
    assert error.field == name and "finite number" in error.reason


@pytest.mark.parametrize("where", ["path", "route"])
def test_nan_inside_a_path_is_refused_with_its_index(where: str) -> None:
    body = json.dumps(_with(TrafficIntent, **{where: [1.0, 2.0, 12345.5, 4.0]})).encode()
    error = _refusal(TrafficIntent, body.replace(b"12345.5", b"NaN"))
    assert error.field == f"{where}[2]" and "finite number" in error.reason


def test_nan_is_refused_when_a_message_is_built() -> None:
    # the sending side too: an agent never publishes a NaN it computed
    with pytest.raises(ValidationError, match="finite number"):
        TrafficIntent(serial="a", tick=1, t=0.1, x=math.nan, y=0.0, radius=0.5)
    with pytest.raises(ValidationError, match="finite number"):
        WaitReport(serial="a", tick=1, t=math.inf)


@pytest.mark.parametrize("model", [TrafficIntent, LeaseQuery, LeaseReply, WaitReport],
                         ids=lambda m: m.message_type)
def test_a_negative_tick_is_refused(model: type[Any]) -> None:
    error = _refusal(model, _with(model, tick=-1))
    assert error.field == "tick" and "greater than or equal to 0" in error.reason
    assert "(got -1)" in error.reason


@pytest.mark.parametrize(("model", "name", "value"), [
    (TrafficIntent, "t", -0.1), (TrafficIntent, "waiting_since", -1.0),
    (TrafficIntent, "radius", 0.0), (LeaseQuery, "t", -1e-9), (WaitReport, "yields", -1),
    (TrafficIntent, "tick", 1.0), (TrafficIntent, "active", 1), (LeaseQuery, "tick", "3"),
])
def test_negative_times_and_wrong_types_are_refused(model: type[Any], name: str,
                                                    value: object) -> None:
    assert _refusal(model, _with(model, **{name: value})).field == name


def test_a_path_of_max_points_is_taken_and_one_more_is_refused() -> None:
    full = [0.25] * (2 * MAX_PATH_POINTS)
    assert len(TrafficIntent.from_json(json.dumps(_with(TrafficIntent, path=full))).path) \
        == 2 * MAX_PATH_POINTS
    for where in ("path", "route"):
        error = _refusal(TrafficIntent, _with(TrafficIntent, **{where: [*full, 1.0, 2.0]}))
        assert error.field == where
        assert f"at most {2 * MAX_PATH_POINTS} items" in error.reason


def test_a_path_of_half_a_point_is_refused() -> None:
    error = _refusal(TrafficIntent, _with(TrafficIntent, route=[1.0, 2.0, 3.0]))
    assert "route must hold x, y pairs, got 3 numbers" in str(error)


def test_a_message_naming_too_many_zones_or_agvs_is_refused() -> None:
    many = [f"z{k}" for k in range(257)]
    assert _refusal(TrafficIntent, _with(TrafficIntent, zones_wanted=many)).field \
        == "zones_wanted"
    assert _refusal(LeaseQuery, _with(LeaseQuery, releases=many)).field == "releases"
    assert _refusal(WaitReport, _with(WaitReport, waits_for=[f"a{k}" for k in range(1001)])
                    ).field == "waits_for"


def test_inconsistent_contents_are_refused_with_the_reason() -> None:
    assert "a cannot yield to itself" in str(
        _refusal(TrafficIntent, _with(TrafficIntent, yielding_to="a")))
    twice = [{"zone": "lane", "direction": 1}, {"zone": "lane", "direction": -1}]
    assert "chain names a zone twice" in str(_refusal(LeaseQuery, _with(LeaseQuery,
                                                                        chain=twice)))
    error = _refusal(LeaseQuery, _with(LeaseQuery, chain=[{"zone": "lane", "direction": 2}]))
    assert error.field == "chain[0].direction" and "(got 2)" in error.reason
    assert _refusal(LeaseQuery, _with(LeaseQuery, releases=[""])).field == "releases[0]"
    error = _refusal(LeaseReply, _with(LeaseReply, error={"code": "bogus", "message": "x"}))
    assert error.field == "error.code"


@pytest.mark.parametrize("bad", ["agv/1", "*", "", "a b", "$*", "x" * 129])
def test_a_serial_that_cannot_be_a_key_level_is_refused_in_a_message(bad: str) -> None:
    for model in (TrafficIntent, LeaseQuery, LeaseReply, WaitReport):
        assert _refusal(model, _with(model, serial=bad)).field == "serial"
    assert _refusal(WaitReport, _with(WaitReport, waits_for=["b", bad])).field == "waits_for[1]"
    assert _refusal(TrafficIntent, _with(TrafficIntent, yielding_to=bad)).field == "yielding_to"


@pytest.mark.parametrize("payload", [b"", b"[]", b"{", b"\xff\xfe", b"null", b'"a"'])
def test_payloads_that_are_no_object_are_refused(payload: bytes) -> None:
    for model in (TrafficIntent, LeaseQuery, LeaseReply, WaitReport):
        _refusal(model, payload)


# ------------------------------------------------------------------ keys
def test_keys_and_patterns() -> None:
    assert traffic_intent_key(SITE, "agv01") == "fleet/plant/traffic/agv01/intent"
    assert traffic_lease_key(SITE, "agv01") == "fleet/plant/traffic/agv01/lease"
    assert traffic_waits_key(SITE, "agv01") == "fleet/plant/traffic/agv01/waits"
    assert traffic_intent_pattern(SITE) == "fleet/plant/traffic/*/intent"
    assert traffic_lease_pattern(SITE) == "fleet/plant/traffic/*/lease"
    assert traffic_waits_pattern(SITE) == "fleet/plant/traffic/*/waits"
    for make in (traffic_intent_key, traffic_lease_key, traffic_waits_key):
        assert serial_of_traffic_key(make(SITE, "agv-1.a:b_c")) == "agv-1.a:b_c"


@pytest.mark.parametrize("bad", ["agv/1", "*", "**", "", "a b", "agv$*", "#"])
def test_a_key_cannot_be_built_with_a_bad_serial(bad: str) -> None:
    for make in (traffic_intent_key, traffic_lease_key, traffic_waits_key):
        with pytest.raises(KeyExprError, match=r"^invalid serialNumber: ") as info:
            make(SITE, bad)
        assert info.value.what == "serialNumber"


def test_a_key_cannot_be_built_with_a_bad_site() -> None:
    for make in (traffic_intent_key, traffic_lease_pattern, traffic_waits_pattern):
        with pytest.raises(KeyExprError, match=r"^invalid site: 'my plant' contains ' '"):
            make("my plant", *(["a"] if make is traffic_intent_key else []))


@pytest.mark.parametrize("key", [
    "fleet/plant/traffic/agv01", "fleet/plant/traffic/agv01/intent/x", "fleet/plant/jobs/a/b",
    "uagv/plant/traffic/a/intent", "fleet/plant/traffic/a/bogus", "fleet/plant/traffic/**",
    "fleet/**/lease", "",
])
def test_a_key_of_another_shape_has_no_serial(key: str) -> None:
    assert serial_of_traffic_key(key) is None


@pytest.mark.parametrize(("key", "what", "reason"), [
    ("fleet/plant/traffic/*/lease", "serialNumber", "'*' contains '*'"),
    ("fleet/plant/traffic//intent", "serialNumber", "'' is empty"),
    ("fleet/plant/traffic/a b/waits", "serialNumber", "'a b' contains ' '"),
    ("fleet/plant/traffic/agv$*/lease", "serialNumber", "'agv$*' contains '$'"),
    ("fleet/*/traffic/agv01/lease", "site", "'*' contains '*'"),
    ("fleet/**/traffic/agv01/intent", "site", "'**' contains '*'"),
])
def test_a_traffic_key_with_a_bad_level_says_which_and_why(key: str, what: str,
                                                           reason: str) -> None:
    with pytest.raises(KeyExprError) as info:
        serial_of_traffic_key(key)
    assert info.value.what == what
    assert str(info.value).startswith(f"invalid {what}: {reason}")


def test_a_message_on_another_agvs_key_is_misaddressed_and_says_why() -> None:
    assert misaddressed(traffic_intent_key(SITE, "a"), "a") is None
    assert misaddressed(traffic_waits_key(SITE, "b"), "a") \
        == "fleet/plant/traffic/b/waits is not a traffic key of a"
    assert misaddressed("fleet/plant/jobs/a/intent", "a") \
        == "fleet/plant/jobs/a/intent is not a traffic key of a"
    assert misaddressed("fleet/plant/traffic/a b/intent", "a") == (
        "fleet/plant/traffic/a b/intent: invalid serialNumber: 'a b' contains ' '; "
        "use only A-Z a-z 0-9 _ - . :")
