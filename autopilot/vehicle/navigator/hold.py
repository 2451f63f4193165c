"""Hold (PX4's AUTO.LOITER): brake and hold the stop point, or fly to a point given by DO_REPOSITION and hold
there; on the ground, wait at idle."""

from __future__ import annotations

from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import Navigator, NavigatorMode
from autopilot.vehicle.types import Output


class HoldMode(NavigatorMode):
    mode = FlightMode.HOLD

    def on_activation(self, nav: Navigator) -> None:
        if not nav.in_air:
            self.wait_on_ground(nav)
            return
        self.output = Output.CLOSED_LOOP
        self.landed_hint = None
        nav.guidance.hold(nav.t)

    def go_to(self, nav: Navigator, target_ned_m, speed_mps: float | None, yaw_rad: float | None) -> None:
        """DO_REPOSITION: fly to ``target_ned_m`` and hold there."""
        self.output = Output.CLOSED_LOOP
        nav.guidance.go_to(nav.t, target_ned_m, speed_mps=speed_mps, yaw_rad=yaw_rad)


__all__ = ["HoldMode"]
