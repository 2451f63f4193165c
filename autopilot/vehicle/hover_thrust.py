"""Hover-thrust estimator (PX4's ``mc_hover_thrust_estimator``, simplified): the collective thrust that holds
the vehicle in the air, learned while it hovers under closed-loop control.

It starts at the nominal m_u·g and low-passes the commanded thrust (time constant ``tau_s``) over ticks that
are a steady hover: in the air, flying the controller, speed under ``MAX_SPEED_MPS`` and a reference
acceleration under ``MAX_REFERENCE_ACC_MPS2``. Its users: the open-loop descent of the sensor-loss failsafe
(which must know what thrust hovers), the landed detector (a thrust well below hover means resting on the
ground) and the wind estimate (the true mass m ≈ T_hover / g). Pure: the caller passes dt.
"""

from __future__ import annotations

import math

#: Steady hover: the estimated speed below this (m/s) ...
MAX_SPEED_MPS = 0.5
#: ... and the reference acceleration below this (m/s²).
MAX_REFERENCE_ACC_MPS2 = 0.2
#: Time constant of the low-pass (s).
TAU_S = 2.0


class HoverThrustEstimator:
    """``update(dt_s, thrust_n, speed_mps, reference_acc_mps2)``; :attr:`thrust_n` is the estimate (N)."""

    def __init__(self, nominal_thrust_n: float, tau_s: float = TAU_S):
        self.thrust_n = float(nominal_thrust_n)
        self.tau_s = float(tau_s)

    def update(self, dt_s: float, thrust_n: float, speed_mps: float, reference_acc_mps2: float) -> None:
        """One closed-loop tick in the air; learns only when it is a steady hover."""
        if dt_s > 0.0 and speed_mps < MAX_SPEED_MPS and reference_acc_mps2 < MAX_REFERENCE_ACC_MPS2 \
                and math.isfinite(thrust_n):
            self.thrust_n += min(1.0, dt_s / self.tau_s) * (thrust_n - self.thrust_n)


__all__ = ["HoverThrustEstimator", "MAX_SPEED_MPS", "MAX_REFERENCE_ACC_MPS2", "TAU_S"]
