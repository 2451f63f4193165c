"""Descend: the open-loop descent of the sensor-loss (and control-loss) failsafe, reported as AUTO.LAND like
PX4's Descend nav state.

Without a trusted estimate the controller cannot fly: the vehicle is held level (zero torque) and only the
collective thrust is set. From the last trusted vertical speed the thrust changes by ±step·hover to reach the
descent speed (accelerating at step·g, since hover thrust = m g), then holds the learned hover thrust; after
a generous time to reach the ground (``sensor_loss_disarm_factor`` × height / speed + 2 s) it disarms.
"""

from __future__ import annotations

import math

from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import DISARM, INFO, LANDING, Navigator, NavigatorMode
from autopilot.vehicle.types import Output


class DescendMode(NavigatorMode):
    mode = FlightMode.DESCEND

    def __init__(self) -> None:
        super().__init__()
        self._t1 = self._t_disarm = 0.0
        self._thrust1_n = 0.0

    def on_activation(self, nav: Navigator) -> None:
        fp, est, t = nav.config.failsafe, nav.estimate, nav.t
        self.output = Output.OPEN_LOOP
        self.landed_hint = LANDING
        vz0 = float(est.velocity_ned_mps[2])
        vz0 = vz0 if math.isfinite(vz0) else 0.0
        z = float(est.position_ned_m[2])
        height = max(0.0, nav.home_z_m - z) if math.isfinite(z) else nav.config.commander.rtl_return_alt_m
        dv = fp.sensor_loss_descent_mps - vz0  # > 0: descend faster (less thrust)
        accel = fp.sensor_loss_thrust_step * nav.config.vehicle.gravity_mps2
        self._t1 = t + abs(dv) / accel
        self._thrust1_n = nav.hover.thrust_n * (1.0 - math.copysign(fp.sensor_loss_thrust_step, dv))
        self._t_disarm = self._t1 + fp.sensor_loss_disarm_factor * height / fp.sensor_loss_descent_mps + 2.0

    def on_active(self, nav: Navigator):
        if nav.t >= self._t_disarm:
            nav.announce(INFO, "Open-loop descent over, disarmed")
            return DISARM
        return None

    def on_touchdown(self, nav: Navigator):
        return None  # the estimate is not trusted: keep the descent thrust until the timer disarms

    def open_loop_thrust_n(self, nav: Navigator) -> float:
        return self._thrust1_n if nav.t < self._t1 else nav.hover.thrust_n


__all__ = ["DescendMode"]
