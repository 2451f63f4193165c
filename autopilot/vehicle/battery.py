"""A simple LiPo battery drained by the rotors' mechanical power (pure: the caller passes dt).

Rotor i absorbs ``P_i = τ_i Ω_i = C_τ Ω_i³`` (eq 13's drag torque times speed). The pack delivers
``P_el = Σ P_i / η`` plus the avionics; with open-circuit voltage ``V_oc(SoC)`` (a 4S-style per-cell curve times
the cell count) and internal resistance ``R`` the current solves ``I (V_oc − I R) = P_el``:

    I = (V_oc − sqrt(V_oc² − 4 R P_el)) / (2 R),    V = V_oc − I R.

Charge drawn is ``∫ I dt``; remaining = 1 − used / capacity (floored at ``min_remaining``). At the paper's
hover (Ω ≈ 601 rad/s, 2 kg) that is ≈ 261 W, ≈ 16 A from 4S: a 5000 mAh pack lasts ≈ 17 minutes.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from autopilot.config import BatteryParams

#: Open-circuit voltage of one LiPo cell against state of charge (typical discharge curve, V).
CELL_OCV_SOC = (0.0, 0.05, 0.10, 0.20, 0.40, 0.60, 0.80, 1.00)
CELL_OCV_V = (3.30, 3.55, 3.65, 3.72, 3.79, 3.87, 4.00, 4.20)


def cell_open_circuit_v(state_of_charge: float) -> float:
    """Open-circuit cell voltage (V) at a state of charge in [0, 1] (piecewise linear, increasing)."""
    soc = min(max(state_of_charge, 0.0), 1.0)
    i = min(max(bisect.bisect_right(CELL_OCV_SOC, soc), 1), len(CELL_OCV_SOC) - 1)
    s0, s1, v0, v1 = CELL_OCV_SOC[i - 1], CELL_OCV_SOC[i], CELL_OCV_V[i - 1], CELL_OCV_V[i]
    return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)


@dataclass(frozen=True)
class BatteryState:
    voltage_v: float  # pack terminal voltage
    current_a: float
    remaining: float  # fraction in [0, 1]
    used_mah: float
    power_w: float  # electrical power drawn
    cells: int

    @property
    def cell_voltage_v(self) -> float:
        return self.voltage_v / self.cells


class Battery:
    """``update(dt_s, motor_speeds_rad_s) -> BatteryState``; ``moment_coeff`` is C_τ (N·m/(rad/s)²)."""

    def __init__(self, params: BatteryParams, moment_coeff: float):
        if not (math.isfinite(moment_coeff) and moment_coeff > 0.0):
            raise ValueError(f"moment_coeff: must be > 0 (got {moment_coeff!r})")
        self.params = params
        self.moment_coeff = float(moment_coeff)
        self.used_mah = 0.0
        self.state = self._state(self.params.cells * cell_open_circuit_v(1.0), 0.0, 0.0)

    @property
    def remaining(self) -> float:
        p = self.params
        return max(p.min_remaining, 1.0 - self.used_mah / p.capacity_mah)

    def rotor_power_w(self, motor_speeds_rad_s) -> float:
        """Mechanical power the rotors absorb, Σ C_τ |Ω_i|³ (W)."""
        total = 0.0
        for w in motor_speeds_rad_s:
            w = abs(float(w))
            if w < math.inf:  # NaN and inf spin nothing
                total += w * w * w
        return self.moment_coeff * total

    def update(self, dt_s: float, motor_speeds_rad_s) -> BatteryState:
        """Drain for ``dt_s`` seconds at these motor speeds; returns the new state."""
        return self.drain(dt_s, self.rotor_power_w(motor_speeds_rad_s))

    def drain(self, dt_s: float, rotor_power_w: float) -> BatteryState:
        """Drain for ``dt_s`` seconds at this mean rotor power (W); returns the new state."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s: must be a finite duration >= 0 (got {dt_s!r})")
        p = self.params
        v_oc = p.cells * cell_open_circuit_v(self.remaining)
        power = rotor_power_w / p.efficiency + p.avionics_current_a * v_oc
        current = self._current_a(v_oc, power)
        self.used_mah = min(self.used_mah + current * dt_s / 3.6, p.capacity_mah * (1.0 - p.min_remaining))
        self.state = self._state(v_oc, current, power)
        return self.state

    def _current_a(self, v_oc: float, power_w: float) -> float:
        r = self.params.internal_resistance_ohm
        if r <= 0.0:
            return power_w / v_oc
        disc = v_oc * v_oc - 4.0 * r * power_w
        return (v_oc - math.sqrt(max(disc, 0.0))) / (2.0 * r)  # beyond max power: the max-power current

    def _state(self, v_oc: float, current_a: float, power_w: float) -> BatteryState:
        """Terminal voltage under this step's load (from the open-circuit voltage the current was solved with)."""
        v = v_oc - current_a * self.params.internal_resistance_ohm
        return BatteryState(voltage_v=v, current_a=current_a, remaining=self.remaining, used_mah=self.used_mah,
                            power_w=power_w, cells=self.params.cells)


__all__ = ["Battery", "BatteryState", "cell_open_circuit_v", "CELL_OCV_SOC", "CELL_OCV_V"]
