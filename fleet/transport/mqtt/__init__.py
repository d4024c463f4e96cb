"""VDA 5050 over MQTT: the transport of vendor AGVs, beside zenoh.

A transport seam rather than a bridge process: the dispatcher's MQTT service
(:mod:`fleet.dispatch.vendor.service`) and the tests' vendor-style AGVs use this package
directly, with no second copy of any message in between.

- :mod:`~fleet.transport.mqtt.topics`: topic names per AGV, QoS and retain flags (§6.2);
- :mod:`~fleet.transport.mqtt.client`: one connection (paho-mqtt), last will, reconnection;
- :mod:`~fleet.transport.mqtt.acl`: the broker's access control list for a fleet;
- :mod:`~fleet.transport.mqtt.registry`: the AGVs on the broker (a YAML file per site).
"""

from __future__ import annotations

from fleet.transport.mqtt.acl import MqttRoster, mosquitto_acl
from fleet.transport.mqtt.client import (
    BrokerUrl,
    MqttAuthError,
    MqttClient,
    MqttConnectError,
    Will,
    parse_broker_url,
)
from fleet.transport.mqtt.registry import MqttAgv, load_registry, roster_of
from fleet.transport.mqtt.topics import (
    DEFAULT_INTERFACE,
    QOS,
    RETAINED,
    VdaAddress,
    parse_mqtt_topic,
    subscription,
)

__all__ = [
    "DEFAULT_INTERFACE",
    "QOS",
    "RETAINED",
    "BrokerUrl",
    "MqttAgv",
    "MqttAuthError",
    "MqttClient",
    "MqttConnectError",
    "MqttRoster",
    "VdaAddress",
    "Will",
    "load_registry",
    "mosquitto_acl",
    "parse_broker_url",
    "parse_mqtt_topic",
    "roster_of",
    "subscription",
]
