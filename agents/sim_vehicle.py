"""A simulated vehicle: readings from the world node, commands to it, over zenoh.

    with SimVehicle(session, site="printing-factory", serial="agv01") as vehicle:
        reading = vehicle.read(timeout_s=1.0)
        vehicle.command(VehicleCommand(reading.tick, 0.5, 0.0))

It subscribes to ``fleet/{site}/sim/agv/{serial}/obs`` (validated; a bad or stale
observation is dropped with a log line) and publishes on ``.../command``. Only the newest
observation is kept: a lockstep world waits for the command before it steps, so an older
one is left behind only when the world stopped waiting for this agent.
"""

from __future__ import annotations

import logging
import threading
from types import TracebackType

import numpy as np
import zenoh

from agents.observation import Sensed
from agents.vehicle import LockstepTick, VehicleCommand, VehicleReading
from fleet.runtime.simwire import SimCommand, SimObservation, command_key, obs_key
from fleet.transport import JsonSubscriber, subscribe_json

__all__ = ["SimVehicle"]

log = logging.getLogger("agents.sim_vehicle")


def reading_of(obs: SimObservation) -> VehicleReading:
    """The vehicle reading an observation message carries."""
    s = obs.sensed
    k = len(s.radius)
    sensed = Sensed(np.asarray(s.xy, dtype=np.float64).reshape(k, 2),
                    np.asarray(s.vel, dtype=np.float64).reshape(k, 2),
                    np.asarray(s.radius, dtype=np.float64),
                    np.asarray(s.kind, dtype=np.int8))
    sync = None
    if obs.mode == "lockstep":
        sync = LockstepTick(obs.tick, obs.roster, obs.dispatcher, obs.step)
    return VehicleReading(obs.t, obs.pose, obs.velocity, sensed, obs.battery_wh, obs.tick,
                          sync)


class SimVehicle:
    """The :class:`agents.vehicle.Vehicle` of one AGV of a simulated site."""

    def __init__(self, session: zenoh.Session, *, site: str, serial: str,
                 name: str = "agent") -> None:
        self.serial = serial
        self._session = session
        self._name = name
        self._command_key = command_key(site, serial)
        self._obs_key = obs_key(site, serial)
        self._cond = threading.Condition()
        self._newest: SimObservation | None = None
        self._last_tick = -1
        self._subscriber: JsonSubscriber[SimObservation] | None = None

    def __enter__(self) -> SimVehicle:
        self._subscriber = subscribe_json(self._session, self._obs_key, SimObservation,
                                          self._on_obs, name=self._name)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None

    def _on_obs(self, key: str, obs: SimObservation) -> None:
        if obs.serial != self.serial:
            log.warning("%s: dropped an observation of %s sent to %s", self._name, obs.serial,
                        self.serial)
            return
        with self._cond:
            newest = self._newest
            stale = obs.tick <= self._last_tick or (newest is not None
                                                    and obs.tick <= newest.tick)
            # a world that starts again begins at tick 0
            if stale and obs.tick != 0:
                log.warning("%s: dropped an observation of old tick %d", self._name, obs.tick)
                return
            self._newest = obs
            self._cond.notify_all()

    def read(self, timeout_s: float) -> VehicleReading | None:
        """The newest observation not yet read (see :meth:`agents.vehicle.Vehicle.read`)."""
        with self._cond:
            if self._newest is None and not self._cond.wait_for(
                    lambda: self._newest is not None, timeout_s):
                return None
            obs = self._newest
            assert obs is not None
            self._newest = None
            self._last_tick = obs.tick
        return reading_of(obs)

    def command(self, command: VehicleCommand) -> None:
        """Send the command for the tick just read."""
        message = SimCommand(tick=command.tick, serial=self.serial, v=command.v, w=command.w,
                             load_kg=command.load_kg, charging=command.charging,
                             busy=command.busy)
        self._session.put(self._command_key, message.to_json(),
                          encoding=zenoh.Encoding.APPLICATION_JSON,
                          congestion_control=zenoh.CongestionControl.BLOCK)
