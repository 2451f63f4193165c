"""Landed-state detector: on the ground or in the air, from the estimate and the commanded thrust.

As PX4's multicopter land detector: *in air* once the vehicle has climbed ``takeoff_detect_alt_m`` above the
ground it stood on; *landed* again after ``land_detect_s`` with no vertical motion, little horizontal motion and
a thrust well below hover (a controller pushing into the ground), and never higher than ``land_alt_max_m``
above home (so a hover in an updraft is not a landing). Disarmed is always landed. Pure logic: the caller
passes the time.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.config import CommanderParams


class LandedDetector:
    def __init__(self, params: CommanderParams):
        self.params = params
        self.landed = True
        self.ground_z_m = 0.0
        self._since_s: float | None = None

    def reset(self, ground_z_m: float) -> None:
        """Standing on the ground at NED z = ``ground_z_m``."""
        self.landed = True
        self.ground_z_m = float(ground_z_m)
        self._since_s = None

    def update(self, t_s: float, armed: bool, position_ned_m, velocity_ned_mps, thrust_n: float,
               hover_thrust_n: float, home_z_m: float) -> bool:
        """Advance to ``t_s``; returns ``landed``."""
        z = float(position_ned_m[2])
        p = self.params
        if not armed:
            self.reset(z)
            return True
        if self.landed:
            self.ground_z_m = max(self.ground_z_m, z)  # the lowest point it stood on
            if self.ground_z_m - z >= p.takeoff_detect_alt_m:
                self.landed = False
                self._since_s = None
            return self.landed
        resting = (abs(float(velocity_ned_mps[2])) < p.land_vz_max_mps
                   and math.hypot(float(velocity_ned_mps[0]), float(velocity_ned_mps[1])) < p.land_vxy_max_mps
                   and thrust_n < p.land_thrust_ratio * hover_thrust_n
                   and home_z_m - z < p.land_alt_max_m)
        if not resting:
            self._since_s = None
        elif self._since_s is None:
            self._since_s = t_s
        elif t_s - self._since_s >= p.land_detect_s:
            self.reset(z)
        return self.landed


__all__ = ["LandedDetector"]
