"""Hold (PX4's AUTO.LOITER): brake and hold the stop point, or fly to a point given by DO_REPOSITION and hold
there; on the ground, wait at idle. Entered by a command or a failsafe it brakes from where the vehicle **is**
(its estimate), as PX4's Hold/Pause; handed over by another mode at its end (a takeoff done, a mission finished)
it holds that mode's reference."""

from __future__ import annotations

from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import Navigator, NavigatorMode
from autopilot.vehicle.types import Output


class HoldMode(NavigatorMode):
    mode = FlightMode.HOLD

    def __init__(self, at_estimate: bool = True) -> None:
        super().__init__()
        self.at_estimate = at_estimate

    def on_activation(self, nav: Navigator) -> None:
        if not nav.in_air:
            self.wait_on_ground(nav)
            return
        self.output = Output.CLOSED_LOOP
        self.landed_hint = None
        if self.at_estimate:
            nav.brake_at_estimate()
        else:
            nav.guidance.hold(nav.t)

    def go_to(self, nav: Navigator, target_ned_m, speed_mps: float | None, yaw_rad: float | None) -> None:
        """DO_REPOSITION: fly to ``target_ned_m`` and hold there."""
        self.output = Output.CLOSED_LOOP
        nav.guidance.go_to(nav.t, target_ned_m, speed_mps=speed_mps, yaw_rad=yaw_rad)


__all__ = ["HoldMode"]
