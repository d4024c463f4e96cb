"""The simulated vehicles' batteries: what the AGVs really hold, integrated each step.

The world owns the physics of motion; this owns the charge. Each step an AGV
loses its base load over ``dt`` and the traction energy of the distance it
drove (heavier with a load on board), and gains charge while docked and
charging. The arithmetic is :class:`fleet.energy.EnergyModel`'s, so the
dispatcher's estimates and the simulated truth agree by construction; the
agents only read the result (as a real vehicle's battery management system
would report it).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from fleet.energy import EnergyModel

__all__ = ["BatteryBank"]


class BatteryBank:
    """The charge (Wh) of each AGV of a run, in the world's AGV order.

    Example: ``bank = BatteryBank(model, [3840.0, 1680.0]); bank.step(odo, loads, charging, 0.1)``.
    """

    def __init__(self, model: EnergyModel, initial_wh: Sequence[float]) -> None:
        self.model = model
        self.energy_wh = np.clip(np.asarray(initial_wh, dtype=np.float64), 0.0,
                                 model.capacity_wh)
        self.used_wh = np.zeros_like(self.energy_wh)      # total drawn, for the KPIs
        self.charged_wh = np.zeros_like(self.energy_wh)   # total taken from chargers
        self._last_odometer: npt.NDArray[np.float64] | None = None
        self._wh_per_m_empty = model.wh_per_m(0.0)
        self._wh_per_m_per_kg = model.wh_per_m(1.0) - self._wh_per_m_empty

    def step(self, odometer_m: npt.NDArray[np.float64], load_kg: npt.NDArray[np.float64],
             charging: npt.NDArray[np.bool_], dt: float) -> None:
        """Advance ``dt`` seconds given the world's odometers (m), the loads on board (kg)
        and whether each AGV is docked and charging."""
        if self._last_odometer is None:
            self._last_odometer = odometer_m.copy()
        driven = odometer_m - self._last_odometer
        self._last_odometer = odometer_m.copy()
        used = driven * (self._wh_per_m_empty + self._wh_per_m_per_kg * load_kg)
        used += self.model.base_power_w * dt / 3600.0
        docked = np.flatnonzero(charging)
        used[docked] = 0.0
        self.used_wh += used
        self.energy_wh = np.maximum(self.energy_wh - used, 0.0)
        for i in docked:
            before = self.energy_wh[i]
            self.energy_wh[i] = self.model.charge(before, dt)
            self.charged_wh[i] += self.energy_wh[i] - before

    def spend(self, index: int, wh: float) -> None:
        """Draw ``wh`` at once from AGV ``index`` (a pick or drop action's lift)."""
        self.used_wh[index] += wh
        self.energy_wh[index] = max(self.energy_wh[index] - wh, 0.0)
