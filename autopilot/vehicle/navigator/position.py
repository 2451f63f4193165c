"""Position (PX4's POSCTL): the sticks of a MANUAL_CONTROL stream are velocity setpoints; centred, it holds.

MANUAL_CONTROL (QGroundControl's virtual joystick, MAVSDK's manual_control) carries x (pitch stick, forward +),
y (roll stick, right +), r (yaw stick, clockwise +) in [−1, 1] and z (throttle) in [0, 1], 0.5 centred
(:class:`Sticks`). As PX4's ``FlightTaskManualPosition``: past a dead zone (``guidance.stick_deadzone``,
MPC_HOLD_DZ) and rescaled to full deflection, x/y are the horizontal velocity in the heading frame up to
``max_speed_mps``, the throttle's offset from centre the climb (up to ``climb_speed_mps``) or descent (up to
``descent_speed_mps``), r the yaw rate up to ``yaw_rate_max_rad_s``. The velocities go through a
:class:`~autopilot.guidance.tracking.SetpointTracker`: the reference is smooth and within the limits whatever
the sticks do, and with centred sticks it brakes and holds where it stopped. On the ground it idles until the
throttle asks for a climb; it never goes more than the offboard floor margin below the ground at home.
Without a live stick stream the mode cannot be entered; losing it in flight is the commander's manual-control
loss failsafe (COM_RC_LOSS_T, NAV_RCL_ACT).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import Navigator
from autopilot.vehicle.navigator.offboard import SetpointStream, TrackedMode


class Sticks(NamedTuple):
    """One MANUAL_CONTROL sample, normalised: x, y, r in [−1, 1], throttle z in [0, 1] (0.5 centred)."""

    x: float
    y: float
    z: float
    r: float


CENTRED = Sticks(0.0, 0.0, 0.5, 0.0)


def deadzone(value: float, width: float) -> float:
    """A stick deflection past the dead zone, rescaled so full deflection stays 1 (clipped to [−1, 1])."""
    v = min(max(value, -1.0), 1.0)
    if abs(v) <= width:
        return 0.0
    return math.copysign((abs(v) - width) / (1.0 - width), v)


def stick_velocity(sticks: Sticks, yaw_rad: float, guidance) -> tuple[tuple[float, float, float], float]:
    """(NED velocity setpoint m/s, yaw rate rad/s) for ``sticks`` at heading ``yaw_rad`` (module docstring)."""
    dz = guidance.stick_deadzone
    fwd, right = deadzone(sticks.x, dz), deadzone(sticks.y, dz)
    speed = guidance.max_speed_mps
    norm = math.hypot(fwd, right)
    if norm > 1.0:  # a diagonal full deflection is full speed, not √2 of it
        fwd, right = fwd / norm, right / norm
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    up = deadzone(2.0 * sticks.z - 1.0, dz)
    vz = -up * guidance.climb_speed_mps if up > 0.0 else -up * guidance.descent_speed_mps
    return ((c * fwd - s * right) * speed, (s * fwd + c * right) * speed, vz), \
        deadzone(sticks.r, dz) * guidance.yaw_rate_max_rad_s


class PositionMode(TrackedMode):
    mode = FlightMode.POSCTL

    def __init__(self, sticks: SetpointStream) -> None:
        super().__init__()
        self.sticks = sticks

    def on_active(self, nav: Navigator):
        dt = self.elapsed(nav)
        sticks = self.sticks.latest if self.sticks.alive and self.sticks.latest is not None else CENTRED
        velocity, yaw_rate = stick_velocity(sticks, float(nav.estimate.yaw_rad), nav.config.guidance)
        if self.on_ground:
            if velocity[2] >= 0.0:  # no climb asked: stay on the ground
                return None
            self.lift_off(nav)
        self._ref = self.tracker.step(dt, velocity=velocity, yaw_rate=yaw_rate, floor_z_m=self.floor_z_m(nav))
        return None

    def on_touchdown(self, nav: Navigator):
        self.wait_on_ground(nav, touchdown=True)
        return None


__all__ = ["PositionMode", "Sticks", "CENTRED", "deadzone", "stick_velocity"]
