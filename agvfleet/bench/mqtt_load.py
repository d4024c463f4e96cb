"""A load generator for ``agvfleet bench transport --mqtt``: vendor AGVs' states over MQTT.

    python -m agvfleet.bench.mqtt_load --broker mqtt://127.0.0.1:1883 --site bench.yaml \\
        --agvs 100 --rate 10 --duration 30

As :mod:`agvfleet.bench.state_load`, over an MQTT broker: each of ``--agvs`` serials
(``agv001`` ...) publishes its retained ``connection`` (ONLINE) and ``factsheet`` (pick, drop,
cancelOrder), then a valid VDA 5050 2.1 state ``--rate`` times a second, spread evenly over
each period (QoS 0, as §6.2 says); an order received is reported done in its next state.
It logs ``ready: load`` once subscribed, and one summary line at the end.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections.abc import Sequence

from agvfleet.bench.state_load import MANUFACTURER, IdleFleet, bench_serials
from fleet.kinds import StationKind
from fleet.protocol import ProtocolError, Subtopic
from fleet.protocol.vda5050 import Order
from fleet.protocol.wire import format_timestamp, utc_now
from fleet.runtime.process import stop_on_signals
from fleet.site import load_site
from fleet.transport import configure_process_logging
from fleet.transport.mqtt import MqttClient, VdaAddress, Will, parse_broker_url

__all__ = ["main"]

log = logging.getLogger("agvfleet.bench.mqtt_load")


def _header(serial: str) -> dict[str, object]:
    return {"headerId": 0, "timestamp": format_timestamp(utc_now()), "version": "2.1.0",
            "manufacturer": MANUFACTURER, "serialNumber": serial}


def _factsheet(serial: str) -> bytes:
    actions = [{"actionType": a, "actionScopes": ["NODE"]} for a in ("pick", "drop")]
    actions.append({"actionType": "cancelOrder", "actionScopes": ["INSTANT"]})
    return json.dumps({
        **_header(serial),
        "typeSpecification": {"seriesName": "bench", "agvKinematic": "DIFF",
                              "agvClass": "CARRIER", "maxLoadMass": 1000.0,
                              "localizationTypes": ["NATURAL"],
                              "navigationTypes": ["AUTONOMOUS"]},
        "physicalParameters": {"speedMin": 0.0, "speedMax": 1.5, "accelerationMax": 1.0,
                               "decelerationMax": 1.0, "heightMin": 0.3, "heightMax": 0.5,
                               "width": 0.6, "length": 0.9},
        "protocolLimits": {"maxStringLens": {}, "maxArrayLens": {}, "timing": {
            "minOrderInterval": 0.1, "minStateInterval": 0.05}},
        "protocolFeatures": {"optionalParameters": [], "agvActions": actions},
        "agvGeometry": {}, "loadSpecification": {}}).encode()


def main(argv: Sequence[str] | None = None) -> int:
    """Publish the load (see the module docstring); exit status 0."""
    parser = argparse.ArgumentParser(prog="python -m agvfleet.bench.mqtt_load")
    parser.add_argument("--broker", required=True)
    parser.add_argument("--site", required=True, help="a site file (for parking spots)")
    parser.add_argument("--agvs", type=int, default=100)
    parser.add_argument("--rate", type=float, default=10.0, help="states per AGV per s")
    parser.add_argument("--duration", type=float, default=30.0, help="wall seconds")
    args = parser.parse_args(argv)
    configure_process_logging("load")
    site = load_site(args.site)
    spots = [s.pose.xy() for s in site.stations_of(StationKind.PARKING)]
    serials = bench_serials(args.agvs)
    fleet = IdleFleet(serials, spots, site.name)
    addresses = {s: VdaAddress(MANUFACTURER, s) for s in serials}
    client = MqttClient(parse_broker_url(args.broker), client_id="bench-load",
                        will=Will("bench/load/connection", b"gone"))

    def on_order(topic: str, payload: bytes) -> None:
        try:
            fleet.on_order(topic, Order.from_json(payload))
        except ProtocolError as exc:
            log.warning("load: a bad order: %s", exc)

    for serial in serials:
        client.subscribe(addresses[serial].topic(Subtopic.ORDER), on_order)
    client.connect(timeout_s=10.0)
    for serial in serials:
        connection = {**_header(serial), "connectionState": "ONLINE"}
        client.publish(addresses[serial].topic(Subtopic.CONNECTION),
                       json.dumps(connection).encode(), qos=1, retain=True)
        client.publish(addresses[serial].topic(Subtopic.FACTSHEET), _factsheet(serial),
                       qos=0, retain=True)
    period = 1.0 / args.rate
    log.info("ready: load of %d AGVs at %g Hz for %g s over MQTT", len(serials), args.rate,
             args.duration)
    with stop_on_signals("load") as stop:
        start = time.monotonic()
        sent, worst_lag = 0, 0.0
        step = period / len(serials)
        while not stop.is_set():
            if time.monotonic() - start >= args.duration:
                break
            for k, serial in enumerate(serials):
                due = start + (sent // len(serials)) * period + k * step
                lag = time.monotonic() - due
                if lag < 0:
                    time.sleep(-lag)
                worst_lag = max(worst_lag, lag)
                client.publish(addresses[serial].topic(Subtopic.STATE),
                               fleet.next_payload(serial), qos=0)
            sent += len(serials)
    client.close()
    log.info("load: %d states published, worst lag %.1f ms", sent, 1000 * worst_lag)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
