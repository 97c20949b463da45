"""The battery, with the planner's energy model (paper eqs. 3-5).

Energy is charged for two things only, exactly as the planner counts it:
``move_j_per_m`` (e_mo) per *horizontal* metre flown, and ``hover_j_per_s`` per
second spent airborne and stationary (waypoint holds, loiters, delays). The
planner's e_p is J per measurement; with a hover of ``hover_s`` seconds per
measurement, ``hover_j_per_s = e_p / hover_s`` makes a flight cost what its plan
says. The capacity is e_eta.

The paper leaves climbs and descents free; a rotorcraft is not, so the flight
model (:mod:`sitl.vehicle`) charges ``hover_j_per_s`` for them too, and a
flight costs its plan plus the hover energy of its vertical time.

Reported like a real battery: a 4S LiPo of nominal 14.8 V (3.7 V per cell),
so the capacity in mAh is ``capacity_j / (14.8 V * 3.6 J/mWh)``. The
terminal voltage falls linearly from 16.8 V (4.2 V per cell, full) to 13.2 V
(3.3 V per cell, empty) with the energy left; the current is power / voltage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.types import EnergyModel

__all__ = ["CELLS", "DEFAULT_HOVER_S", "NOMINAL_V", "BatteryModel"]

CELLS = 4
NOMINAL_V = 3.7 * CELLS
_FULL_V_PER_CELL = 4.2
_EMPTY_V_PER_CELL = 3.3
_J_PER_MAH_PER_V = 3.6  # 1 mAh at 1 V is 3.6 J

DEFAULT_HOVER_S = 2.0
"""The planner's default hover time per measurement (``PlanParams.hover_s``)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class BatteryModel:
    """Energy prices and capacity, all in joules."""

    move_j_per_m: float = 13.19
    hover_j_per_s: float = 308.71 / DEFAULT_HOVER_S
    capacity_j: float = 300_000.0
    reserve_j: float = 0.0

    def __post_init__(self) -> None:
        for name in ("move_j_per_m", "hover_j_per_s", "capacity_j", "reserve_j"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"battery {name} must be a finite number >= 0")
        if self.capacity_j <= 0:
            raise ValueError("battery capacity_j must be > 0")

    @classmethod
    def from_energy_model(
        cls, energy: EnergyModel, *, hover_s: float = DEFAULT_HOVER_S
    ) -> BatteryModel:
        """The battery that makes a flight cost what ``energy`` plans for it."""
        return cls(
            move_j_per_m=energy.move_j_per_m,
            hover_j_per_s=energy.measure_j / hover_s,
            capacity_j=energy.budget_j,
        )

    def cost_j(self, *, horizontal_m: float, hover_s: float) -> float:
        """Energy of flying ``horizontal_m`` and hovering ``hover_s``."""
        return self.move_j_per_m * horizontal_m + self.hover_j_per_s * hover_s

    def remaining_j(self, consumed_j: float) -> float:
        return max(0.0, self.capacity_j - consumed_j)

    def remaining_pct(self, consumed_j: float) -> int:
        """Whole percent remaining, 0..100 (BATTERY_STATUS ``battery_remaining``)."""
        return math.floor(100.0 * self.remaining_j(consumed_j) / self.capacity_j)

    @property
    def capacity_mah(self) -> float:
        """The capacity as BATT_CAPACITY / BAT1_CAPACITY report it."""
        return self.capacity_j / (NOMINAL_V * _J_PER_MAH_PER_V)

    def consumed_mah(self, consumed_j: float) -> float:
        """Charge drawn at the nominal voltage (BATTERY_STATUS ``current_consumed``)."""
        return consumed_j / (NOMINAL_V * _J_PER_MAH_PER_V)

    def voltage_v(self, consumed_j: float) -> float:
        """Terminal voltage: linear in the energy left, 16.8 V full to 13.2 V empty."""
        frac = self.remaining_j(consumed_j) / self.capacity_j
        per_cell = _EMPTY_V_PER_CELL + (_FULL_V_PER_CELL - _EMPTY_V_PER_CELL) * frac
        return CELLS * per_cell
