"""Return (AUTO.RTL): climb to RTL_RETURN_ALT if lower, fly home at that altitude, land there.

Already within the acceptance radius of home it lands at once, without the climb (PX4's RTL_MIN_DIST
behaviour: a vehicle over home does not climb to its return altitude first).
"""

from __future__ import annotations

import enum
import math

from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import INFO, LANDING, Navigator, NavigatorMode
from autopilot.vehicle.navigator.landing import Landing
from autopilot.vehicle.types import Output


class ReturnPhase(enum.Enum):
    CLIMB = "climb"
    CRUISE = "cruise"
    LAND = "land"


class ReturnMode(NavigatorMode):
    mode = FlightMode.RETURN

    def __init__(self) -> None:
        super().__init__()
        self.phase: ReturnPhase | None = None
        self.landing = Landing()

    def on_activation(self, nav: Navigator) -> None:
        if not nav.in_air:
            self.wait_on_ground(nav, touchdown=True)
            return
        self.output = Output.CLOSED_LOOP
        g, home = nav.guidance, nav.home_ned_m
        p = nav.reference_point()
        if math.hypot(p[0] - home[0], p[1] - home[1]) <= nav.config.guidance.acceptance_radius_m:
            self.phase = ReturnPhase.LAND
            self.landing.begin(nav)
            return
        z = min(float(p[2]), nav.home_z_m - nav.config.commander.rtl_return_alt_m)
        g.go_to(nav.t, [p[0], p[1], z], face_track=False)
        self.phase = ReturnPhase.CLIMB
        nav.announce(INFO, "Returning to launch")

    def on_active(self, nav: Navigator):
        if self.on_ground:
            return None
        g, t = nav.guidance, nav.t
        if self.phase is ReturnPhase.CLIMB and g.arrived(t):
            home = nav.home_ned_m
            g.go_to(t, [home[0], home[1], g.target[2]])
            self.phase = ReturnPhase.CRUISE
        elif self.phase is ReturnPhase.CRUISE and g.arrived(t) and \
                nav.near(g.target, nav.config.guidance.acceptance_radius_m, horizontal=True):
            self.phase = ReturnPhase.LAND
            self.landing.begin(nav, nav.home_ned_m)
        elif self.phase is ReturnPhase.LAND:
            self.landing.step(nav)
        self.landed_hint = LANDING if self.landing.descending else None
        return None

    def on_touchdown(self, nav: Navigator):
        self.landing.touchdown()
        self.wait_on_ground(nav, touchdown=True)
        return None


__all__ = ["ReturnMode", "ReturnPhase"]
