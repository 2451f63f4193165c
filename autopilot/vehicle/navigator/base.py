"""What every flight mode shares: the :class:`Navigator` context and the :class:`NavigatorMode` lifecycle.

As PX4's navigator: each mode is a small object the commander activates, runs once per tick and deactivates
(``on_activation`` / ``on_active`` / ``on_inactive``); it owns its phases and moves the reference through the
navigator's :class:`~autopilot.guidance.waypoints.Guidance`. ``on_active`` returns what should happen next:
None (stay), another :class:`FlightMode` to switch to, or :data:`DISARM`. Adding a mode means one new file
with one such class (docs/commander.md, "Adding a mode").
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.config import AutopilotConfig
from autopilot.control.types import Reference
from autopilot.guidance.geo import GeoOrigin
from autopilot.guidance.waypoints import Guidance
from autopilot.vehicle.hover_thrust import HoverThrustEstimator
from autopilot.vehicle.mission import MissionExecutor, whole_number
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.types import Output, StatusEvent, VehicleEstimate

INFO, WARNING, CRITICAL = mavlink.MAV_SEVERITY_INFO, mavlink.MAV_SEVERITY_WARNING, mavlink.MAV_SEVERITY_CRITICAL
TAKING_OFF, LANDING = mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_LANDING


_IDLE = Output.IDLE


class _Disarm:
    def __repr__(self) -> str:
        return "DISARM"


#: ``on_active`` result: the mode is done with the vehicle on the ground (or gave up): disarm now.
DISARM: Final = _Disarm()
Transition = FlightMode | _Disarm | None


class Navigator:
    """The state the modes fly with: time, estimate, home, origin, guidance, the mission, hover thrust, events.

    The commander updates :attr:`t`, :attr:`estimate` and :attr:`in_air` every tick before the active mode
    runs; the modes read them and call the guidance.
    """

    def __init__(self, config: AutopilotConfig, mission: MissionExecutor, hover: HoverThrustEstimator,
                 origin: GeoOrigin | None = None):
        self.config = config
        self.guidance = Guidance(config.guidance)
        self.mission = mission
        self.hover = hover
        self.origin = origin
        self.home_ned_m: np.ndarray | None = None
        self.t = 0.0
        self.estimate: VehicleEstimate | None = None
        self.in_air = False
        self.events: list[StatusEvent] = []
        self.roi_ned_m: np.ndarray | None = None  # DO_SET_ROI_LOCATION: faced in Hold and Mission

    def announce(self, severity: int, text: str) -> None:
        self.events.append(StatusEvent(severity, text[:50]))

    @property
    def home_z_m(self) -> float:
        return float(self.home_ned_m[2]) if self.home_ned_m is not None else 0.0

    def position(self) -> np.ndarray:
        return np.array(self.estimate.position_ned_m, dtype=float)

    def near(self, target, radius_m: float, horizontal: bool = False) -> bool:
        """The estimated position is within ``radius_m`` of ``target`` (horizontally only, if asked)."""
        p = self.estimate.position_ned_m
        dx, dy, dz = p[0] - target[0], p[1] - target[1], p[2] - target[2]
        return (math.hypot(dx, dy) if horizontal else math.sqrt(dx * dx + dy * dy + dz * dz)) <= radius_m

    def reference_point(self) -> np.ndarray:
        """Where the reference is now (its position)."""
        return self.guidance.state(self.t)[0]

    def climb_to(self, alt_m: float) -> None:
        """Vertical climb (or descent) to ``alt_m`` above home at the reference's horizontal position."""
        p = self.reference_point()
        self.guidance.go_to(self.t, [p[0], p[1], self.home_z_m - alt_m],
                            climb_mps=self.config.commander.takeoff_speed_mps)

    def change_speed(self, speed_mps: float, speed_type) -> bool:
        """DO_CHANGE_SPEED (a command or a mission item): type 0/1 horizontal, 2 climb, 3 descent; speed −1 keeps,
        −2 restores the default, else capped at MPC_XY_VEL_MAX. False if the values make no sense."""
        kind = whole_number(speed_type)
        if kind not in (0, 1, 2, 3) or not isinstance(speed_mps, (int, float)) or math.isnan(speed_mps):
            return False
        if speed_mps == -1.0:
            return True
        gp = self.config.guidance
        if speed_mps == -2.0:
            value = (gp.cruise_speed_mps, gp.cruise_speed_mps, gp.climb_speed_mps, gp.descent_speed_mps)[kind]
        elif speed_mps > 0.0 and math.isfinite(speed_mps):
            value = min(speed_mps, gp.max_speed_mps)
        else:
            return False
        key = ("cruise_mps", "cruise_mps", "climb_mps", "descent_mps")[kind]
        self.guidance.set_speeds(self.t, **{key: value})
        return True

    def rest_at_estimate(self) -> None:
        """The reference rests where the vehicle is (on the ground, before a closed-loop stretch)."""
        est = self.estimate
        self.guidance.reset(self.t, est.position_ned_m, est.yaw_rad)

    def brake_at_estimate(self) -> None:
        """The reference takes over from where the vehicle is and how it moves, and brakes to rest (Hold)."""
        est = self.estimate
        self.guidance.reset(self.t, est.position_ned_m, est.yaw_rad, est.velocity_ned_mps)


class NavigatorMode:
    """One flight mode. Subclasses set :attr:`mode` and override the hooks they need.

    :attr:`output` says what the motors do (CLOSED_LOOP in flight, IDLE waiting on the ground, OPEN_LOOP for a
    descent without an estimate); :attr:`landed_hint` refines MAV_LANDED_STATE while in the air (TAKEOFF while
    climbing away, LANDING while coming down).
    """

    mode: FlightMode
    #: the observers start from the configured initial state when this mode's closed loop begins (Offboard
    #: flying a scripted scenario that asks for it); every other mode starts them from the estimate
    observers_from_config = False
    #: an attitude setpoint that replaces the reference for the controller (Offboard's SET_ATTITUDE_TARGET)
    attitude_target = None

    def __init__(self) -> None:
        self.output = Output.CLOSED_LOOP
        self.landed_hint: int | None = None
        self.touched_down = False  # waiting on the ground after a landing (the short auto-disarm delay)

    def on_activation(self, nav: Navigator) -> None:
        """Entered while armed (in the air, or on the ground: the default waits at idle)."""
        if not nav.in_air:
            self.wait_on_ground(nav)

    def on_active(self, nav: Navigator) -> Transition:
        """One tick; returns None to stay, another mode to switch to, or DISARM."""
        return None

    def on_inactive(self, nav: Navigator) -> None:
        """Left (another mode, or disarmed)."""

    def on_touchdown(self, nav: Navigator) -> Transition:
        """The landed detector says the vehicle came down while flying this mode: idle until auto-disarm."""
        self.wait_on_ground(nav, touchdown=True)
        return None

    def reference(self, nav: Navigator) -> Reference:
        return nav.guidance.sample(nav.t)

    def open_loop_thrust_n(self, nav: Navigator) -> float:
        return 0.0

    def wait_on_ground(self, nav: Navigator, touchdown: bool = False) -> None:
        """Motors at idle on the ground until the auto-disarm (``touchdown``: after a landing)."""
        self.output = Output.IDLE
        self.landed_hint = None
        self.touched_down = touchdown

    @property
    def on_ground(self) -> bool:
        return self.output is _IDLE


__all__ = ["Navigator", "NavigatorMode", "DISARM", "Transition", "INFO", "WARNING", "CRITICAL", "TAKING_OFF",
           "LANDING"]
