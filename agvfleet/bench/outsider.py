"""An outside client that watches the fleet and keeps up badly: a process for
``agvfleet bench observers`` and the tests.

    python -m agvfleet.bench.outsider --connect tcp/127.0.0.1:7447 --mode slow
    python -m agvfleet.bench.outsider --connect tcp/127.0.0.1:7447 --mode hung
    python -m agvfleet.bench.outsider --mqtt mqtt://127.0.0.1:1883 --mode hung

It subscribes to ``--key`` on a zenoh router or, with ``--mqtt``, an MQTT broker
(``uagv/v2/**`` or ``#`` by default, as a monitoring tool that checks every VDA 5050 message
would; ``**`` for everything the fleet sends over zenoh) and logs ``ready: outsider`` once
subscribed. ``slow``: its callback takes ``--delay-ms`` (20 ms by default) per message;
``hung``: its callback never returns after the first message (a frozen viewer). Either way it
reads far fewer messages than a lockstep fleet sends, so the queue toward it fills. It logs
``first message on KEY`` when the first one comes, and ``stopping after N messages`` on
SIGTERM.
``--user``/``--password-file`` log it in to a router that asks for a password.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import time
from types import FrameType

from fleet.transport import Credentials, make_config, open_session, undeclare, wait_for_router
from fleet.transport.mqtt.client import MqttClient, parse_broker_url

__all__ = ["main"]

log = logging.getLogger("outsider")

# How long opening waits for the router, s (it may still be starting).
_CONNECT_TIMEOUT_S = 120.0


def main(argv: list[str] | None = None) -> int:
    """Watch the fleet badly until SIGTERM; 0 after a clean stop."""
    parser = argparse.ArgumentParser(prog="outsider")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--connect", help="a zenoh router's endpoint")
    where.add_argument("--mqtt", metavar="URL", help="an MQTT broker's URL instead")
    parser.add_argument("--mode", choices=("slow", "hung"), required=True)
    parser.add_argument("--delay-ms", type=float, default=20.0)
    parser.add_argument("--key", default=None,
                        help="what to watch (default uagv/v2/** on zenoh, # on MQTT)")
    parser.add_argument("--user", default=None)
    parser.add_argument("--password-file", default=None)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stdout,
                        format="%(asctime)s outsider %(levelname)s %(message)s")
    stop = threading.Event()
    frozen = threading.Event()   # never set: the hung callback waits on it for ever

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    received = 0

    def on_message(key: str) -> None:
        nonlocal received
        received += 1
        if received == 1:
            log.info("first message on %s", key)
        if args.mode == "hung":
            log.info("hanging in the callback")
            frozen.wait()
        time.sleep(args.delay_ms / 1000)

    def wait_for_stop(key: str) -> None:
        log.info("ready: outsider (%s) on %s", args.mode, key)
        while not stop.wait(0.5):
            pass
        log.info("stopping after %d messages", received)
        if args.mode == "hung":
            # the callback thread never returns: leave without undeclaring (it would wait)
            sys.stdout.flush()
            os._exit(0)

    if args.mqtt is not None:
        key = args.key or "#"
        client = MqttClient(parse_broker_url(args.mqtt), client_id=f"outsider-{args.mode}")
        client.connect(timeout_s=_CONNECT_TIMEOUT_S)
        client.subscribe(key, lambda topic, payload: on_message(topic))
        wait_for_stop(key)
        client.close()
        return 0
    key = args.key or "uagv/v2/**"
    credentials = (Credentials.from_file(args.user, args.password_file)
                   if args.user and args.password_file else None)
    config = make_config(connect=[args.connect], credentials=credentials,
                         connect_timeout_s=_CONNECT_TIMEOUT_S)
    with open_session(config, name="outsider") as session:
        wait_for_router(session, timeout_s=_CONNECT_TIMEOUT_S)
        subscriber = session.declare_subscriber(key, lambda sample: on_message(
            str(sample.key_expr)))
        wait_for_stop(key)
        undeclare(subscriber)
    return 0


if __name__ == "__main__":
    sys.exit(main())
