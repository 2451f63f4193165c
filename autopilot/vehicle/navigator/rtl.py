"""Return (AUTO.RTL), as PX4 v1.14/1.15 with RTL_TYPE 0: fly to the closest of home and the rally points, at the
return altitude, and land there.

The destination is chosen on activation (:func:`autopilot.vehicle.rally.return_destination`). The return altitude
is PX4's ``RTL::calculate_return_alt_from_cone_half_angle`` (:func:`return_altitude_z`): RTL_RETURN_ALT above the
destination, but closer than RTL_MIN_DIST on a cone of half angle RTL_CONE_ANG over it, and never below the
current altitude — so a vehicle over home does not climb first. Already within the acceptance radius of the
destination it lands where it is.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import INFO, LANDING, Navigator, NavigatorMode
from autopilot.vehicle.navigator.landing import Landing
from autopilot.vehicle.rally import return_destination
from autopilot.vehicle.types import Output


class ReturnPhase(enum.Enum):
    CLIMB = "climb"
    CRUISE = "cruise"
    LAND = "land"


def return_altitude_z(dest_z_m: float, distance_m: float, current_z_m: float, return_alt_m: float,
                      min_dist_m: float, cone_angle_deg: float, acceptance_radius_m: float) -> float:
    """The NED z (down, m) to return at: ``distance_m`` is horizontal to the destination at ``dest_z_m``.

    Heights above the destination, PX4's rule: within the acceptance radius 2·d; within RTL_MIN_DIST
    min(RTL_RETURN_ALT, d / tan(RTL_CONE_ANG)) but at least 2·NAV_ACC_RAD; farther (or cone 0) RTL_RETURN_ALT;
    never below the current altitude."""
    height = return_alt_m
    if cone_angle_deg > 0.0:
        if distance_m <= acceptance_radius_m:
            height = 2.0 * distance_m
        elif distance_m <= min_dist_m:
            height = min(return_alt_m, distance_m / math.tan(math.radians(cone_angle_deg)))
            height = max(height, 2.0 * acceptance_radius_m)
    return min(dest_z_m - height, current_z_m)


class ReturnMode(NavigatorMode):
    mode = FlightMode.RETURN

    def __init__(self) -> None:
        super().__init__()
        self.phase: ReturnPhase | None = None
        self.landing = Landing()
        self.destination: np.ndarray | None = None  # NED m: home or a rally point
        self.rally_index = -1  # which rally point (−1: home)

    def on_activation(self, nav: Navigator) -> None:
        if not nav.in_air:
            self.wait_on_ground(nav, touchdown=True)
            return
        self.output = Output.CLOSED_LOOP
        g, c = nav.guidance, nav.config
        here = nav.position()
        self.destination, self.rally_index = return_destination(nav.mission.rally, nav.origin, nav.home_ned_m, here)
        dest = self.destination
        d = math.hypot(here[0] - dest[0], here[1] - dest[1])
        if d <= c.guidance.acceptance_radius_m:
            self.phase = ReturnPhase.LAND
            self.landing.begin(nav)
            return
        p = nav.reference_point()
        cc = c.commander
        z = return_altitude_z(float(dest[2]), d, float(p[2]), cc.rtl_return_alt_m, cc.rtl_min_dist_m,
                              cc.rtl_cone_angle_deg, c.guidance.acceptance_radius_m)
        g.go_to(nav.t, [p[0], p[1], z], face_track=False)
        self.phase = ReturnPhase.CLIMB
        nav.announce(INFO, "Returning to launch" if self.rally_index < 0
                     else f"Returning to rally point {self.rally_index}")

    def on_active(self, nav: Navigator):
        if self.on_ground:
            return None
        g, t = nav.guidance, nav.t
        if self.phase is ReturnPhase.CLIMB and g.arrived(t):
            dest = self.destination
            g.go_to(t, [dest[0], dest[1], g.target[2]])
            self.phase = ReturnPhase.CRUISE
        elif self.phase is ReturnPhase.CRUISE and g.arrived(t) and \
                nav.near(g.target, nav.config.guidance.acceptance_radius_m, horizontal=True):
            self.phase = ReturnPhase.LAND
            self.landing.begin(nav, self.destination)
        elif self.phase is ReturnPhase.LAND:
            self.landing.step(nav)
        self.landed_hint = LANDING if self.landing.descending else None
        return None

    def on_touchdown(self, nav: Navigator):
        self.landing.touchdown()
        self.wait_on_ground(nav, touchdown=True)
        return None


__all__ = ["ReturnMode", "ReturnPhase", "return_altitude_z"]
