"""Vendor AGVs on a real broker with a real dispatcher: the processes and their watchers.

    broker = MqttBroker.start(tmp_path, users=..., acl=...)
    fleet = start_vendor_fleet(procs, endpoint, tmp_path, broker, vendor={"agv01": "2.1.0"})

The dispatcher runs ``agvfleet dispatcher SITE --mqtt URL --vendor N`` (wall clock), each
vendor AGV is ``python -m tests.vendor_agv`` at its site start pose. Every wait is bounded.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from fleet.site import load_site
from fleet.transport.mqtt import MqttRoster, VdaAddress, mosquitto_acl
from tests.integration.fleet import READY_S, SITE, agvfleet
from tests.integration.procs import ManagedProcess, ProcessPool
from tests.mqtt_broker import MqttBroker

__all__ = ["MANUFACTURER", "VendorFleet", "start_vendor", "start_vendor_fleet", "users_and_acl"]

MANUFACTURER = "vendor"
# Speed of the test's vendor AGVs, m/s: brisk, so that jobs across the factory end soon.
SPEED = 3.0


def users_and_acl(serials: list[str]) -> tuple[dict[str, str], str]:
    """Broker users (dispatcher and one per AGV, password = user + '-pw') and their ACL."""
    users = {"dispatcher": "dispatcher-pw", **{s: f"{s}-pw" for s in serials}}
    roster = MqttRoster("dispatcher", {s: VdaAddress(MANUFACTURER, s) for s in serials})
    return users, mosquitto_acl(roster)


@dataclass
class VendorFleet:
    procs: ProcessPool
    broker: MqttBroker
    endpoint: str
    store: Path
    dispatcher: ManagedProcess
    vendors: dict[str, ManagedProcess] = field(default_factory=dict)
    agents: dict[str, ManagedProcess] = field(default_factory=dict)


def start_vendor(procs: ProcessPool, broker: MqttBroker, serial: str, version: str, *extra: str,
                 pose: tuple[float, float, float] | None = None) -> ManagedProcess:
    """One vendor AGV process at its site start pose (or ``pose``), once connected."""
    if pose is None:
        pose = next(a.start for a in load_site(SITE).agvs if a.id == serial)
    x, y, theta = pose
    return procs.start_python(
        f"vendor-{serial}", "tests.vendor_agv", "--broker", broker.url(serial, f"{serial}-pw"),
        "--manufacturer", MANUFACTURER, "--serial", serial, "--x", str(x), "--y", str(y),
        "--theta", str(theta), "--version", version, "--speed", str(SPEED),
        "--action-s", "0.5", *extra, ready=r"ready: vendor AGV")


def start_vendor_fleet(procs: ProcessPool, endpoint: str, tmp_path: Path, broker: MqttBroker,
                       *, vendor: Mapping[str, str], agents: tuple[str, ...] = (),
                       vendor_args: Mapping[str, tuple[str, ...]] | None = None,
                       vendor_poses: Mapping[str, tuple[float, float, float]] | None = None,
                       absent: int = 0, store: Path | None = None) -> VendorFleet:
    """Router, dispatcher with its MQTT link, the vendor AGVs (serial -> version; each at
    its site start pose, or at ``vendor_poses``), and agvfleet agents (the fleet's first
    AGVs; the vendor ones come after them). ``absent``: vendor AGVs of the fleet after
    those, not started."""
    procs.start_router(endpoint)
    n = len(agents) + len(vendor) + absent
    store = store or tmp_path / "jobs.db"
    dispatcher = agvfleet(
        procs, "dispatcher", "dispatcher", SITE, "--store", str(store), "--agvs", str(n),
        "--mqtt", broker.url("dispatcher", "dispatcher-pw"), "--vendor", str(len(vendor) + absent),
        "--vendor-manufacturer", MANUFACTURER, "--connect", endpoint,
        ready=r"ready: dispatcher", ready_timeout_s=READY_S)
    fleet = VendorFleet(procs, broker, endpoint, store, dispatcher)
    for serial, version in vendor.items():
        fleet.vendors[serial] = start_vendor(procs, broker, serial, version,
                                             *(vendor_args or {}).get(serial, ()),
                                             pose=(vendor_poses or {}).get(serial))
    return fleet
