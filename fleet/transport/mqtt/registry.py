"""The AGVs a master control serves over MQTT: one YAML file per site.

::

    # mqtt-agvs.yaml
    agvs:
      - serial: agv-05            # the site's AGV of that id (its size, speeds, start)
        manufacturer: acme        # the third level of its topics
        interface: uagv           # optional (default uagv)
        user: acme-agv-05         # optional: its broker login (default: the serial number)

The protocol version (2.0.x or 2.1.x) is not written here: each AGV says it in the header
of its ``connection`` and ``factsheet``, and is answered in it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import yaml

from fleet.protocol.errors import KeyExprError
from fleet.transport.errors import TransportConfigError
from fleet.transport.mqtt.acl import MqttRoster
from fleet.transport.mqtt.topics import DEFAULT_INTERFACE, VdaAddress

__all__ = ["MqttAgv", "load_registry", "roster_of"]


@dataclass(frozen=True)
class MqttAgv:
    """One AGV on the broker: its topics and its login."""

    address: VdaAddress
    user: str

    @property
    def serial(self) -> str:
        return self.address.serial_number


def load_registry(path: Path) -> tuple[MqttAgv, ...]:
    """The AGVs of a registry file; TransportConfigError naming the file and entry."""
    try:
        data = yaml.safe_load(path.read_text("utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise TransportConfigError(f"cannot read the AGV registry {path}: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("agvs"), list):
        raise TransportConfigError(f"AGV registry {path}: expected a mapping with a list 'agvs'")
    agvs: list[MqttAgv] = []
    for i, entry in enumerate(data["agvs"]):
        where = f"AGV registry {path}, agvs[{i}]"
        if not isinstance(entry, dict) or set(entry) - {"serial", "manufacturer", "interface",
                                                          "user"}:
            raise TransportConfigError(f"{where}: expected serial, manufacturer and optionally "
                                       "interface and user")
        try:
            address = VdaAddress(str(entry.get("manufacturer", "")), str(entry.get("serial", "")),
                                 str(entry.get("interface", DEFAULT_INTERFACE)))
        except KeyExprError as exc:
            raise TransportConfigError(f"{where}: {exc}") from None
        agvs.append(MqttAgv(address, str(entry.get("user", address.serial_number))))
    serials = [a.serial for a in agvs]
    if len(set(serials)) != len(serials):
        twice = next(s for s in serials if serials.count(s) > 1)
        raise TransportConfigError(f"AGV registry {path}: serial {twice!r} is listed twice")
    return tuple(agvs)


def roster_of(master: str, agvs: Iterable[MqttAgv]) -> MqttRoster:
    """The broker's roster for a master control and these AGVs."""
    listed = tuple(agvs)
    interfaces = tuple(sorted({a.address.interface_name for a in listed})) or (
        DEFAULT_INTERFACE,)
    return MqttRoster(master, {a.user: a.address for a in listed}, interfaces=interfaces)
