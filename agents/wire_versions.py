"""VDA 5050 2.0 and 2.1 on an AGV's side of the wire: what it sends and reads in its version.

The project's models (:mod:`fleet.protocol.vda5050`) are 2.1. An agent that speaks 2.0.x to
its master control writes and reads through this module, which knows where the two
official schemas differ in what an AGV sends or receives:

- the header's ``version`` is the AGV's (``2.0.0``, ``2.1.0``);
- ``nodePosition.allowedDeviationXY`` is ``allowedDeviationXy`` in 2.0 (in the orders it
  reads and in its states' ``nodeStates``); a 2.0 state's ``nodePosition`` requires
  ``theta``, so one without it is left out (the field is optional in a node state);
- an instant action's ``actionType`` is ``actionName`` in the 2.0 schema (the 2.0 text says
  ``actionType``): either is read, ``actionType`` first;
- 2.0 states have no ``maps`` and their errors no ``errorHint``: left out.

Example::

    payload = render(state, version="2.0.0")        # bytes for uagv/v2/.../state
    order = read_order(payload_from_master, version="2.0.0")
"""

from __future__ import annotations

import json
from typing import Any

from fleet.protocol.errors import ProtocolError
from fleet.protocol.vda5050 import (
    Connection,
    Factsheet,
    InstantActions,
    Order,
    State,
    Visualization,
)
from fleet.protocol.wire import MAX_PAYLOAD_BYTES, PROTOCOL_VERSION

__all__ = ["VERSIONS", "Outbound", "read_instant_actions", "read_order", "render",
           "version_of"]

VERSIONS = {"2.0": "2.0.0", "2.1": PROTOCOL_VERSION}
"""The versions an agent speaks, by the name a user gives (``--vda-version``)."""

Outbound = State | Visualization | Connection | Factsheet


def version_of(name: str) -> str:
    """The full version of ``2.0`` or ``2.1`` (or of a full ``2.x.y`` of those);
    ValueError naming the ones spoken."""
    if name in VERSIONS:
        return VERSIONS[name]
    if name in VERSIONS.values():
        return name
    raise ValueError(f"VDA 5050 version {name[:20]!r} is not spoken (give "
                     f"{' or '.join(VERSIONS)})")


def _is_v20(version: str) -> bool:
    return version.startswith("2.0.")


def render(message: Outbound, *, version: str) -> bytes:
    """The JSON bytes of ``message`` in ``version`` (see the module docstring)."""
    if version == PROTOCOL_VERSION:
        return message.to_json()
    data: dict[str, Any] = json.loads(message.to_json())
    data["version"] = version
    if _is_v20(version) and isinstance(message, State):
        data.pop("maps", None)
        for error in data.get("errors") or ():
            error.pop("errorHint", None)
        for node in data.get("nodeStates") or ():
            position = node.get("nodePosition")
            if position is None:
                continue
            if "theta" not in position:
                del node["nodePosition"]
            elif "allowedDeviationXY" in position:
                position["allowedDeviationXy"] = position.pop("allowedDeviationXY")
    out = json.dumps(data, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    if len(out) > MAX_PAYLOAD_BYTES:
        raise ProtocolError(message.message_type, f"message is {len(out)} bytes, more than "
                                                  f"the {MAX_PAYLOAD_BYTES}-byte limit")
    return out


def _load(kind: str, payload: bytes) -> dict[str, Any]:
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ProtocolError(kind, [("payload", f"{len(payload)} bytes, more than "
                                               f"{MAX_PAYLOAD_BYTES}")])
    try:
        data = json.loads(payload)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ProtocolError(kind, [("payload", f"not JSON: {exc}")]) from None
    if not isinstance(data, dict):
        raise ProtocolError(kind, [("payload", "not a JSON object")])
    return data


def read_order(payload: bytes, *, version: str) -> Order:
    """An order from the master control of an AGV of ``version``; ProtocolError if it is
    not a valid one."""
    if not _is_v20(version):
        return Order.from_json(payload)
    data = _load("order", payload)
    for node in data.get("nodes") or ():
        position = node.get("nodePosition") if isinstance(node, dict) else None
        if isinstance(position, dict) and "allowedDeviationXy" in position:
            position["allowedDeviationXY"] = position.pop("allowedDeviationXy")
    return Order.from_json(json.dumps(data))


def read_instant_actions(payload: bytes, *, version: str) -> InstantActions:
    """Instant actions for an AGV of ``version``; ProtocolError if they are not valid."""
    if not _is_v20(version):
        return InstantActions.from_json(payload)
    data = _load("instantActions", payload)
    for action in data.get("actions") or ():
        if isinstance(action, dict) and "actionName" in action:
            name = action.pop("actionName")
            action.setdefault("actionType", name)
    return InstantActions.from_json(json.dumps(data))
