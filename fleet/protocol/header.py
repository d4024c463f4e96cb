"""The protocol header: headerId counted per topic, plus timestamp, version and the AGV's names.

VDA 5050 §6.4: "The headerId is defined per topic and incremented by 1 with each
sent (but not necessarily received) message." A topic is one AGV's key expression,
so the dispatcher keeps one count per AGV per subtopic and each agent one per
subtopic. Counts start at 0 and wrap to 0 after the uint32 maximum.

Example::

    counter = HeaderCounter()
    header = counter.header("acme", "agv-07", Subtopic.STATE, site_timestamp(12.5))
    state = build_state(header, ...)

Thread-safe: zenoh callbacks may publish from several threads.
"""

from __future__ import annotations

import threading
from datetime import datetime
from typing import TypedDict

from fleet.protocol.topics import Subtopic, agv_topic
from fleet.protocol.wire import PROTOCOL_VERSION, UINT32_MAX

__all__ = ["HeaderCounter", "HeaderFields"]


class HeaderFields(TypedDict):
    """The header of a message, as keyword arguments of any message model."""

    header_id: int
    timestamp: datetime
    version: str
    manufacturer: str
    serial_number: str


class HeaderCounter:
    """Hands out the next headerId of each topic."""

    def __init__(self) -> None:
        self._next: dict[str, int] = {}
        self._lock = threading.Lock()
        # topics already built and checked, by their parts: an agent asks once a second
        self._topics: dict[tuple[str, str, Subtopic | str], str] = {}

    def next_id(self, topic: str) -> int:
        """The headerId for the next message on ``topic`` (a full key expression)."""
        with self._lock:
            value = self._next.get(topic, 0)
            self._next[topic] = 0 if value >= UINT32_MAX else value + 1
            return value

    def peek(self, topic: str) -> int:
        """The headerId the next message on ``topic`` will get, without taking it."""
        with self._lock:
            return self._next.get(topic, 0)

    def header(
        self,
        manufacturer: str,
        serial_number: str,
        subtopic: Subtopic | str,
        timestamp: datetime,
    ) -> HeaderFields:
        """The full header for the next message of that AGV on ``subtopic``.

        Raises KeyExprError if the manufacturer or serial number cannot be a topic level.
        """
        parts = (manufacturer, serial_number, subtopic)
        topic = self._topics.get(parts)
        if topic is None:
            topic = self._topics[parts] = agv_topic(manufacturer, serial_number, subtopic)
        return HeaderFields(
            header_id=self.next_id(topic),
            timestamp=timestamp,
            version=PROTOCOL_VERSION,
            manufacturer=manufacturer,
            serial_number=serial_number,
        )
