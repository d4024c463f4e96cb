"""``python -m tests.vendor_agv --broker URL --manufacturer M --serial S --x X --y Y ...``:
one vendor-style AGV as a process of its own (stopped cleanly by SIGTERM, killed by SIGKILL).
Logs ``ready: vendor AGV`` once connected."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from tests.vendor_agv.agv import VendorAgv, VendorSpec


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="vendor_agv")
    p.add_argument("--broker", required=True)
    p.add_argument("--manufacturer", required=True)
    p.add_argument("--serial", required=True)
    p.add_argument("--x", type=float, required=True)
    p.add_argument("--y", type=float, required=True)
    p.add_argument("--theta", type=float, default=0.0)
    p.add_argument("--version", default="2.1.0", choices=("2.0.0", "2.1.0"))
    p.add_argument("--interface", default="uagv")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--action-s", type=float, default=1.0)
    p.add_argument("--state-every", type=float, default=30.0)
    p.add_argument("--vis-every", type=float, default=1.0)
    p.add_argument("--actions", default=None, help="comma-separated action types it lists")
    p.add_argument("--reject-all", action="store_true")
    p.add_argument("--see", action="store_true")
    a = p.parse_args(argv)
    spec = VendorSpec(broker=a.broker, manufacturer=a.manufacturer, serial=a.serial, x=a.x,
                      y=a.y, theta=a.theta, version=a.version, interface=a.interface,
                      speed=a.speed, action_s=a.action_s, state_every_s=a.state_every,
                      vis_every_s=a.vis_every,
                      reject_all=a.reject_all, see=a.see)
    if a.actions is not None:
        spec.actions = tuple(x for x in a.actions.split(",") if x)
    agv = VendorAgv(spec)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    agv.start()
    print(f"ready: vendor AGV {a.serial} ({a.version})", flush=True)
    stop.wait()
    agv.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
