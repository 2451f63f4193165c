"""Land: approach the landing point at the current altitude, descend fast to MPC_LAND_ALT2, then slowly to
touchdown and wait at idle for the auto-disarm. :class:`Landing` is the shared sequence (Land, Return and
a mission's NAV_LAND item all end with it); :class:`LandMode` is the mode that flies it on its own.
"""

from __future__ import annotations

import enum

from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import INFO, LANDING, Navigator, NavigatorMode
from autopilot.vehicle.types import Output


class LandingPhase(enum.Enum):
    APPROACH = "approach"  # to the landing point (or braking to rest) at the current altitude
    FAST = "fast"  # descent at the descent speed down to land_slow_alt_m
    DESCENT = "descent"  # final descent at the land speed until touchdown
    TOUCHDOWN = "touchdown"  # landed: idle until the auto-disarm


class Landing:
    """The landing sequence, driven by its owner mode (``begin`` once, ``step`` every tick)."""

    def __init__(self, announce: bool = False) -> None:
        self.phase: LandingPhase | None = None
        self._announce = announce  # "Landing" when the descent starts (the Land mode's own message)

    def begin(self, nav: Navigator, at_ned_m=None) -> None:
        """Fly (or brake) to above ``at_ned_m`` at the current altitude (None: here), then descend."""
        g = nav.guidance
        if at_ned_m is None:
            g.hold(nav.t)
        else:
            p = nav.reference_point()
            g.go_to(nav.t, [at_ned_m[0], at_ned_m[1], p[2]])
        self.phase = LandingPhase.APPROACH

    def step(self, nav: Navigator) -> None:
        g, t, c = nav.guidance, nav.t, nav.config.commander
        if self.phase is LandingPhase.APPROACH and g.arrived(t):
            p = nav.reference_point()
            slow_z = nav.home_z_m - c.land_slow_alt_m
            if p[2] < slow_z - 0.1:
                g.go_to(t, [p[0], p[1], slow_z])
                self.phase = LandingPhase.FAST
            else:
                g.descend(t, c.land_speed_mps)
                self.phase = LandingPhase.DESCENT
            if self._announce:
                nav.announce(INFO, "Landing")
        elif self.phase is LandingPhase.FAST and g.arrived(t):
            g.descend(t, c.land_speed_mps)
            self.phase = LandingPhase.DESCENT

    def touchdown(self) -> None:
        self.phase = LandingPhase.TOUCHDOWN

    @property
    def descending(self) -> bool:
        return self.phase in (LandingPhase.FAST, LandingPhase.DESCENT)


class LandMode(NavigatorMode):
    """AUTO.LAND: land here (NAV_LAND, or the failsafes' LAND action)."""

    mode = FlightMode.LAND

    def __init__(self) -> None:
        super().__init__()
        self.landing = Landing(announce=True)

    def on_activation(self, nav: Navigator) -> None:
        if not nav.in_air:
            self.wait_on_ground(nav, touchdown=True)
            return
        self.output = Output.CLOSED_LOOP
        self.landing.begin(nav)

    def on_active(self, nav: Navigator):
        if not self.on_ground:
            self.landing.step(nav)
            self.landed_hint = LANDING if self.landing.descending else None
        return None

    def on_touchdown(self, nav: Navigator):
        self.landing.touchdown()
        self.wait_on_ground(nav, touchdown=True)
        return None


__all__ = ["Landing", "LandingPhase", "LandMode"]
