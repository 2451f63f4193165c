"""Takeoff (AUTO.TAKEOFF): climb vertically to the takeoff altitude above home, then Hold."""

from __future__ import annotations

from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import INFO, TAKING_OFF, Navigator, NavigatorMode
from autopilot.vehicle.types import Output


class TakeoffMode(NavigatorMode):
    mode = FlightMode.TAKEOFF

    def __init__(self, alt_m: float) -> None:
        super().__init__()
        self.alt_m = alt_m  # above home (NAV_TAKEOFF's altitude, or MIS_TAKEOFF_ALT)

    def on_activation(self, nav: Navigator) -> None:
        self.climb(nav, self.alt_m)

    def climb(self, nav: Navigator, alt_m: float) -> None:
        """(Re)start the climb to ``alt_m`` above home from where the reference is."""
        self.alt_m = alt_m
        self.output = Output.CLOSED_LOOP
        self.landed_hint = TAKING_OFF
        if not nav.in_air:
            nav.rest_at_estimate()
        nav.climb_to(alt_m)

    def on_active(self, nav: Navigator):
        g = nav.guidance
        if g.arrived(nav.t) and nav.near(g.target, nav.config.guidance.acceptance_radius_m):
            nav.announce(INFO, "Takeoff complete")
            return FlightMode.HOLD
        return None


__all__ = ["TakeoffMode"]
