"""The reference trajectory of eq 78 (hover, then a climbing circle with turning heading), NED.

    x_d = 0 (t ≤ 5),      x_d = −∫_5^t sin 0.3(s − 5) ds = (cos 0.3(t − 5) − 1)/0.3      (t > 5)
    y_d = 0 (t ≤ 5),      y_d =  ∫_5^t cos 0.3(s − 5) ds =  sin 0.3(t − 5)/0.3           (t > 5)
    z_d = −2 (t ≤ 10),    z_d = −2 − 0.1 (t − 10)                                         (t > 10)
    ψ_d = 0 (t ≤ 5),      ψ_d = 0.3 (t − 5)                                               (t > 5)

Constant of integration: the integrals start from zero at t = 5 s, so the position is continuous where the
hover ends (any other constant would make the reference jump there); velocity and acceleration still step at
t = 5 s and t = 10 s, as in the paper. Derivatives are analytic; the formulas continue past 60 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.control.types import Reference


@dataclass(frozen=True)
class PaperTrajectory:
    """Eq 78 with its parameters (defaults: the paper's)."""

    hover_until_s: float = 5.0
    climb_from_s: float = 10.0
    omega_rad_s: float = 0.3  # angular rate of the circle (and of the heading)
    hover_altitude_m: float = 2.0  # z_d = −2 m
    climb_rate_mps: float = 0.1
    yaw_rate_rad_s: float = 0.3

    def sample(self, t: float) -> Reference:
        """The reference at time ``t`` s with analytic first and second derivatives (float tuples: one per tick)."""
        t = float(t)
        w = self.omega_rad_s
        if t > self.hover_until_s:
            ph = w * (t - self.hover_until_s)
            c, s = math.cos(ph), math.sin(ph)
            x, y = (c - 1.0) / w, s / w
            vx, vy = -s, c
            axx, ayy = -w * c, -w * s
            yaw, yaw_rate = self.yaw_rate_rad_s * (t - self.hover_until_s), self.yaw_rate_rad_s
        else:
            x = y = vx = vy = axx = ayy = yaw = yaw_rate = 0.0
        if t > self.climb_from_s:
            z, vz = -self.hover_altitude_m - self.climb_rate_mps * (t - self.climb_from_s), -self.climb_rate_mps
        else:
            z, vz = -self.hover_altitude_m, 0.0
        return Reference(position_ned_m=(x, y, z), velocity_ned_mps=(vx, vy, vz),
                         acceleration_ned_mps2=(axx, ayy, 0.0), yaw_rad=yaw, yaw_rate_rad_s=yaw_rate,
                         yaw_acc_rad_s2=0.0)

    def sample_array(self, t) -> dict[str, np.ndarray]:
        """Vectorised :meth:`sample` for an array of times (plots): keys ``position_ned_m``,
        ``velocity_ned_mps``, ``acceleration_ned_mps2`` (N, 3) and ``yaw_rad``, ``yaw_rate_rad_s``,
        ``yaw_acc_rad_s2`` (N,)."""
        t = np.asarray(t, dtype=float)
        w = self.omega_rad_s
        circ = t > self.hover_until_s
        climb = t > self.climb_from_s
        ph = np.where(circ, w * (t - self.hover_until_s), 0.0)
        c, s = np.cos(ph), np.sin(ph)
        zero = np.zeros_like(t)
        pos = np.stack([np.where(circ, (c - 1.0) / w, 0.0), np.where(circ, s / w, 0.0),
                        -self.hover_altitude_m - np.where(climb, self.climb_rate_mps * (t - self.climb_from_s), 0.0)],
                       axis=-1)
        vel = np.stack([np.where(circ, -s, 0.0), np.where(circ, c, 0.0), np.where(climb, -self.climb_rate_mps, 0.0)],
                       axis=-1)
        acc = np.stack([np.where(circ, -w * c, 0.0), np.where(circ, -w * s, 0.0), zero], axis=-1)
        yaw = np.where(circ, self.yaw_rate_rad_s * (t - self.hover_until_s), 0.0)
        yaw_rate = np.where(circ, self.yaw_rate_rad_s, 0.0)
        return {"position_ned_m": pos, "velocity_ned_mps": vel, "acceleration_ned_mps2": acc, "yaw_rad": yaw,
                "yaw_rate_rad_s": yaw_rate, "yaw_acc_rad_s2": zero.copy()}


__all__ = ["PaperTrajectory"]
