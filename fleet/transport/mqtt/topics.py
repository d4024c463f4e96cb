"""VDA 5050 topics on an MQTT broker (§6.3 to §6.5 of the specification).

Every AGV is addressed by a :class:`VdaAddress`: ``{interfaceName}/{majorVersion}/
{manufacturer}/{serialNumber}/{topic}``. The interface name (default ``uagv``) and the
manufacturer are per AGV, never hard-coded: a site that owns AGVs of two vendors has two
manufacturers, and a broker may serve two interfaces. Every level is checked by
:func:`fleet.protocol.wire.check_identifier`, so no level can carry ``+``, ``#`` or ``/``
and widen a subscription or reach another AGV's topic.

QoS and retain flags as §6.2 and §6.13/§6.14 say: QoS 0 for ``order``, ``instantActions``,
``state``, ``visualization`` and ``factsheet``, QoS 1 for ``connection``; ``connection``
and ``factsheet`` are retained, so a master control that connects later learns at once
who is there and what each AGV can do.

Example: ``VdaAddress("acme", "agv-07").topic(Subtopic.STATE)`` is
``"uagv/v2/acme/agv-07/state"``.
"""

from __future__ import annotations

from dataclasses import dataclass

from fleet.protocol.errors import KeyExprError
from fleet.protocol.topics import Subtopic
from fleet.protocol.wire import check_identifier

__all__ = ["DEFAULT_INTERFACE", "QOS", "RETAINED", "VdaAddress", "parse_mqtt_topic",
           "subscription"]

DEFAULT_INTERFACE = "uagv"

QOS: dict[Subtopic, int] = {
    Subtopic.ORDER: 0, Subtopic.INSTANT_ACTIONS: 0, Subtopic.STATE: 0,
    Subtopic.VISUALIZATION: 0, Subtopic.FACTSHEET: 0, Subtopic.CONNECTION: 1,
}
"""The QoS level of each topic (§6.2)."""

RETAINED = frozenset({Subtopic.CONNECTION, Subtopic.FACTSHEET})
"""The topics published with the retain flag."""


@dataclass(frozen=True)
class VdaAddress:
    """Where one AGV's topics are: manufacturer, serial number, interface name and the
    major version of the protocol it speaks (``v2`` for 2.0.x and 2.1.x alike)."""

    manufacturer: str
    serial_number: str
    interface_name: str = DEFAULT_INTERFACE
    major_version: str = "v2"

    def __post_init__(self) -> None:
        check_identifier("interfaceName", self.interface_name)
        check_identifier("majorVersion", self.major_version)
        check_identifier("manufacturer", self.manufacturer)
        check_identifier("serialNumber", self.serial_number)

    @property
    def prefix(self) -> str:
        """The topic levels before the last one."""
        return (f"{self.interface_name}/{self.major_version}/{self.manufacturer}/"
                f"{self.serial_number}")

    def topic(self, subtopic: Subtopic) -> str:
        """The MQTT topic of ``subtopic`` of this AGV."""
        return f"{self.prefix}/{Subtopic(subtopic).value}"


def subscription(subtopic: Subtopic, *, interface_name: str = DEFAULT_INTERFACE,
                 major_version: str = "v2") -> str:
    """The MQTT filter for ``subtopic`` of every AGV of one interface."""
    check_identifier("interfaceName", interface_name)
    check_identifier("majorVersion", major_version)
    return f"{interface_name}/{major_version}/+/+/{Subtopic(subtopic).value}"


def parse_mqtt_topic(topic: str) -> tuple[VdaAddress, Subtopic]:
    """The AGV and subtopic of a received topic; KeyExprError if it is not one."""
    parts = topic.split("/")
    if len(parts) != 5:
        raise KeyExprError("topic", topic[:80], "has not the 5 levels of a VDA 5050 topic")
    interface, major, manufacturer, serial, last = parts
    try:
        sub = Subtopic(last)
    except ValueError:
        raise KeyExprError("topic", topic[:80], f"ends in {last[:40]!r}, not a VDA 5050 "
                           "topic") from None
    return VdaAddress(manufacturer, serial, interface, major), sub
