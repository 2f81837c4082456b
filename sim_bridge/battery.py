"""The flight pack: a LiPo's open-circuit voltage from its state of charge and the sag I·R under
load (the hexacopter's battery, ``sim_bridge.vehicle.Hexacopter.battery``)."""

from __future__ import annotations

import math

from mission.airframe import Airframe

__all__ = ["Battery", "lipo_ocv"]

# Normalised LiPo open-circuit curve (state of charge -> (V - V_empty) / (V_full - V_empty)).
_LIPO_SOC = (0.0, 0.05, 0.10, 0.20, 0.40, 0.60, 0.80, 0.90, 1.0)
_LIPO_V = (0.0, 0.143, 0.257, 0.343, 0.429, 0.529, 0.686, 0.814, 1.0)


def lipo_ocv(soc: float, cell_empty_v: float, cell_full_v: float) -> float:
    """Open-circuit voltage of one LiPo cell (V) at state of charge ``soc`` in [0, 1]."""
    s = min(max(soc, 0.0), 1.0)
    for i in range(1, len(_LIPO_SOC)):
        if s <= _LIPO_SOC[i]:
            s0, s1 = _LIPO_SOC[i - 1], _LIPO_SOC[i]
            v0, v1 = _LIPO_V[i - 1], _LIPO_V[i]
            frac = v0 + (v1 - v0) * (s - s0) / (s1 - s0)
            return cell_empty_v + frac * (cell_full_v - cell_empty_v)
    return cell_full_v


class Battery:
    """A LiPo pack: open-circuit voltage from the state of charge, sag I·R under load.

    ``step(power_w, dt)`` draws electrical power P (W) for dt (s): the current solves
    P = (E − I R) I, the terminal voltage is E − I R, charge and energy are integrated.
    """

    def __init__(self, af: Airframe, soc: float = 1.0) -> None:
        b = af.battery
        self.cells = b.cells
        self.capacity_c = b.capacity_mah * 3.6  # coulomb
        self.cell_full_v = b.cell_full_v
        self.cell_empty_v = b.cell_empty_v
        self.r_ohm = b.internal_resistance_ohm * b.cells
        self.soc = float(soc)
        self._ocv_soc = math.nan
        self._ocv = 0.0
        self.current_a = 0.0
        self.energy_j = 0.0
        self.voltage_v = self.open_circuit_v()

    def open_circuit_v(self) -> float:
        """Pack open-circuit voltage (V) (cached: the state of charge moves by ppm per step)."""
        if not abs(self.soc - self._ocv_soc) <= 1e-5:  # (NaN at start: compute)
            self._ocv_soc = self.soc
            self._ocv = self.cells * lipo_ocv(self.soc, self.cell_empty_v, self.cell_full_v)
        return self._ocv

    def set_soc(self, soc: float) -> None:
        """Set the state of charge (0..1), e.g. for a low-battery fault."""
        self.soc = min(max(float(soc), 0.0), 1.0)
        self.voltage_v = self.open_circuit_v() - self.current_a * self.r_ohm

    def step(self, power_w: float, dt: float) -> None:
        """Draw ``power_w`` (W) for ``dt`` (s)."""
        e = self.open_circuit_v()
        p = max(power_w, 0.0)
        if self.r_ohm > 0:
            disc = e * e - 4.0 * self.r_ohm * p
            # beyond the pack's maximum power the current is capped at E/(2R)
            i = (e - math.sqrt(disc)) / (2 * self.r_ohm) if disc > 0 else e / (2 * self.r_ohm)
        else:
            i = p / e if e > 0 else 0.0
        self.current_a = i
        self.voltage_v = e - i * self.r_ohm
        self.energy_j += self.voltage_v * i * dt
        self.soc = max(self.soc - i * dt / self.capacity_c, 0.0)
