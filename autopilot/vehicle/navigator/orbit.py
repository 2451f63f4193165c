"""Orbit (PX4's POSCTL.ORBIT, entered by DO_ORBIT): fly a circle of given radius and speed around a centre.

As PX4's multicopter ``FlightTaskOrbit``: ``|radius|`` is clamped to [1 m, ``guidance.orbit_radius_max_m``]
(MC_ORBIT_RAD_MAX), a positive radius orbits clockwise seen from above (north → east), the speed defaults to
``guidance.orbit_speed_mps`` and is limited so that the centripetal acceleration v²/r stays within
:data:`CENTRIPETAL_FRACTION` of ``acc_hor_mps2``; the altitude is the command's (AMSL). Yaw behaviour
(ORBIT_YAW_BEHAVIOUR): 0 front to the centre (also the default), 1 initial heading, 2 uncontrolled (kept),
3 front tangent to the circle, 4 RC controlled (no sticks here: kept); 5 (QGroundControl's "unchanged") keeps
the previous behaviour. NaN fields keep the orbit flown (a new orbit: centre here, altitude here).

Phases: APPROACH — a straight guidance leg to the nearest point of the circle (radially, at the cruise speed),
turning to the orbit's heading; CIRCLE — the exact circle θ(t) from a cosine speed ramp (tangential acceleration
≤ half of ``acc_hor_mps2``) to the orbit's angular rate, with analytic velocity and acceleration:

    p = c + r (cos θ, sin θ),   v = r θ̇ (−sin θ, cos θ),   a = r θ̈ (−sin θ, cos θ) − r θ̇² (cos θ, sin θ)

A new DO_ORBIT while orbiting brakes along the circle's tangent and approaches the new circle.

A region of interest (DO_SET_ROI_LOCATION, ``nav.roi_ned_m``) overrides the yaw behaviour on the circle: the
heading tracks the bearing to the ROI (its rate as feed-forward, the error closed at :data:`ROI_YAW_GAIN`), within
``yaw_rate_max_rad_s`` and ``yaw_acc_max_rad_s2``, so setting or clearing it never steps the yaw reference (cleared,
the heading is held where it is).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from autopilot.control.types import Reference
from autopilot.guidance.geo import geodetic_to_ned
from autopilot.guidance.waypoints import Profile1D, plan_cruise
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import INFO, Navigator, NavigatorMode
from autopilot.vehicle.navigator.mission import MAX_ITEM_DISTANCE_M
from autopilot.vehicle.types import Output

#: v²/r at most this fraction of the horizontal acceleration limit (the rest is for the speed ramp).
CENTRIPETAL_FRACTION = 0.8
#: The tangential speed ramp accelerates at this fraction of the horizontal acceleration limit.
TANGENTIAL_FRACTION = 0.5
MIN_RADIUS_M = 1.0
#: 1/s: how fast the heading closes its error to the ROI's bearing (on top of the bearing's own rate)
ROI_YAW_GAIN = 2.0
FRONT_TO_CENTRE, INITIAL_HEADING, UNCONTROLLED, FRONT_TANGENT, RC_CONTROLLED, UNCHANGED = range(6)


class OrbitPhase(enum.Enum):
    APPROACH = "approach"
    CIRCLE = "circle"


@dataclass(frozen=True)
class OrbitRequest:
    """A sanitised DO_ORBIT in the local frame."""

    centre_ned_m: tuple[float, float]  # north, east
    z_ned_m: float
    radius_m: float  # > 0, within the limits
    clockwise: bool
    speed_mps: float  # > 0, within the limits
    yaw_behaviour: int


def orbit_speed_limit_mps(radius_m: float, guidance) -> float:
    return min(guidance.max_speed_mps, math.sqrt(CENTRIPETAL_FRACTION * guidance.acc_hor_mps2 * radius_m))


def orbit_request(nav: Navigator, previous: OrbitRequest | None, radius_m: float, speed_mps: float,
                  yaw_behaviour: float, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> OrbitRequest | None:
    """DO_ORBIT's params (p1 radius, p2 speed, p3 yaw behaviour, p5/p6/p7) as an :class:`OrbitRequest`, NaN
    fields from ``previous`` (or here); None if it cannot be flown (no radius, no origin for a position, a
    centre beyond 20 km of home, an unknown yaw behaviour)."""
    g = nav.config.guidance
    if math.isfinite(radius_m) and radius_m != 0.0:
        radius, clockwise = min(max(abs(radius_m), MIN_RADIUS_M), g.orbit_radius_max_m), radius_m > 0.0
    elif previous is not None:
        radius, clockwise = previous.radius_m, previous.clockwise
    else:
        return None
    if math.isfinite(yaw_behaviour) and yaw_behaviour != UNCHANGED:
        if yaw_behaviour not in (FRONT_TO_CENTRE, INITIAL_HEADING, UNCONTROLLED, FRONT_TANGENT, RC_CONTROLLED):
            return None
        behaviour = int(yaw_behaviour)
    else:
        behaviour = previous.yaw_behaviour if previous is not None else FRONT_TO_CENTRE
    here = nav.reference_point()
    centre = previous.centre_ned_m if previous is not None else (float(here[0]), float(here[1]))
    z = previous.z_ned_m if previous is not None else float(here[2])
    if math.isfinite(lat_deg) and math.isfinite(lon_deg) or math.isfinite(alt_amsl_m):
        if nav.origin is None:
            return None
        if math.isfinite(lat_deg) and math.isfinite(lon_deg):
            if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
                return None
            c = geodetic_to_ned(nav.origin, lat_deg, lon_deg, nav.origin.alt_amsl_m)
            centre = (float(c[0]), float(c[1]))
        if math.isfinite(alt_amsl_m):
            z = nav.origin.alt_amsl_m - alt_amsl_m
    home = nav.home_ned_m
    if math.hypot(centre[0] - home[0], centre[1] - home[1]) > MAX_ITEM_DISTANCE_M or z > nav.home_z_m:
        return None
    if math.isfinite(speed_mps) and speed_mps > 0.0:
        speed = speed_mps
    else:
        speed = previous.speed_mps if previous is not None else g.orbit_speed_mps
    speed = min(speed, orbit_speed_limit_mps(radius, g))
    return OrbitRequest(centre, z, radius, clockwise, speed, behaviour)


class OrbitMode(NavigatorMode):
    mode = FlightMode.ORBIT

    def __init__(self, request: OrbitRequest) -> None:
        super().__init__()
        self.request = request
        self.phase: OrbitPhase | None = None
        self._theta: Profile1D | None = None  # θ(τ) of the circle
        self._t0 = 0.0
        self._theta0 = 0.0
        self._yaw_offset = 0.0  # ψ = θ + offset (face the centre / tangent), or the constant heading
        self._follows_theta = False
        self._ref: Reference | None = None
        self._roi_yaw: tuple[float, float, float] | None = None  # (t, yaw, yaw rate) while facing the ROI

    def on_activation(self, nav: Navigator) -> None:
        if not nav.in_air:  # (the commander only enters Orbit in the air)
            self.wait_on_ground(nav)
            return
        self.output = Output.CLOSED_LOOP
        self.start(nav, self.request)

    def start(self, nav: Navigator, request: OrbitRequest) -> None:
        """(Re)start: approach the circle of ``request`` from where the reference is."""
        self.request = request
        g, t = nav.guidance, nav.t
        if self.phase is OrbitPhase.CIRCLE and self._ref is not None:  # brake out of the circle first
            ref = self._ref
            g.reset(t, ref.position_ned_m, float(ref.yaw_rad), ref.velocity_ned_mps)
        p = nav.reference_point()
        cn, ce = request.centre_ned_m
        dn, de = float(p[0]) - cn, float(p[1]) - ce
        theta0 = math.atan2(de, dn) if math.hypot(dn, de) > 1e-3 else float(nav.estimate.yaw_rad) + math.pi
        self._theta0 = theta0
        entry = [cn + request.radius_m * math.cos(theta0), ce + request.radius_m * math.sin(theta0), request.z_ned_m]
        heading = self._heading(theta0, float(nav.estimate.yaw_rad))
        g.go_to(t, entry, yaw_rad=heading, face_track=False)
        self.phase = OrbitPhase.APPROACH
        self._ref = None
        nav.announce(INFO, f"Orbit: r {request.radius_m:.0f} m, {request.speed_mps:.1f} m/s")

    def _heading(self, theta: float, yaw_now: float) -> float | None:
        b = self.request.yaw_behaviour
        if b == FRONT_TO_CENTRE:
            return theta + math.pi
        if b == FRONT_TANGENT:
            return theta + (math.pi / 2 if self.request.clockwise else -math.pi / 2)
        return None  # keep the heading

    def on_active(self, nav: Navigator):
        if self.on_ground:
            return None
        g, t = nav.guidance, nav.t
        if self.phase is OrbitPhase.APPROACH and g.arrived(t):
            req = self.request
            omega = req.speed_mps / req.radius_m * (1.0 if req.clockwise else -1.0)
            alpha = TANGENTIAL_FRACTION * nav.config.guidance.acc_hor_mps2 / req.radius_m
            self._theta = plan_cruise(self._theta0, 0.0, omega, alpha)
            self._t0 = t
            yaw = float(g.yaw_state(t)[0])
            rel = self._heading(self._theta0, yaw)
            # ψ = θ + offset on the heading's own continuous branch (or the heading held)
            self._yaw_offset = yaw - self._theta0 if rel is not None else yaw
            self._follows_theta = rel is not None
            self.phase = OrbitPhase.CIRCLE
        if self.phase is OrbitPhase.CIRCLE:
            ref = self._circle(t)
            if nav.roi_ned_m is not None:
                ref = self._face_roi(nav, ref)
            elif self._roi_yaw is not None:  # the ROI was cleared: hold the heading it left
                self._follows_theta, self._yaw_offset, self._roi_yaw = False, self._roi_yaw[1], None
                ref = self._circle(t)
            self._ref = ref
        return None

    def _face_roi(self, nav: Navigator, ref: Reference) -> Reference:
        """``ref`` with its yaw turned towards the ROI: bearing-rate feed-forward plus ROI_YAW_GAIN × error,
        limited in rate and acceleration; it starts from the circle's own yaw state."""
        g, t = nav.config.guidance, nav.t
        if self._roi_yaw is None:
            self._roi_yaw = (t, float(ref.yaw_rad), float(ref.yaw_rate_rad_s))
        t0, yaw, rate = self._roi_yaw
        dt = t - t0
        pn, pe = float(ref.position_ned_m[0]), float(ref.position_ned_m[1])
        vn, ve = float(ref.velocity_ned_mps[0]), float(ref.velocity_ned_mps[1])
        dn, de = float(nav.roi_ned_m[0]) - pn, float(nav.roi_ned_m[1]) - pe
        d2 = dn * dn + de * de
        if d2 < 1.0:  # over the ROI: no bearing, stop turning
            want = 0.0
        else:
            bearing_rate = (de * vn - dn * ve) / d2
            want = bearing_rate + ROI_YAW_GAIN * math.remainder(math.atan2(de, dn) - yaw, 2.0 * math.pi)
        want = max(-g.yaw_rate_max_rad_s, min(g.yaw_rate_max_rad_s, want))
        step = g.yaw_acc_max_rad_s2 * dt
        new_rate = rate + max(-step, min(step, want - rate))
        acc = (new_rate - rate) / dt if dt > 0.0 else 0.0
        yaw += 0.5 * (rate + new_rate) * dt
        self._roi_yaw = (t, yaw, new_rate)
        return Reference(position_ned_m=ref.position_ned_m, velocity_ned_mps=ref.velocity_ned_mps,
                         acceleration_ned_mps2=ref.acceleration_ned_mps2, yaw_rad=yaw, yaw_rate_rad_s=new_rate,
                         yaw_acc_rad_s2=acc)

    def _circle(self, t: float) -> Reference:
        req = self.request
        th, th_d, th_dd = self._theta.sample(t - self._t0)
        c, s = math.cos(th), math.sin(th)
        r = req.radius_m
        cn, ce = req.centre_ned_m
        v_t, a_t, a_c = r * th_d, r * th_dd, r * th_d * th_d
        if self._follows_theta:
            yaw, yaw_rate, yaw_acc = th + self._yaw_offset, th_d, th_dd
        else:
            yaw, yaw_rate, yaw_acc = self._yaw_offset, 0.0, 0.0
        return Reference(position_ned_m=(cn + r * c, ce + r * s, req.z_ned_m),
                         velocity_ned_mps=(-v_t * s, v_t * c, 0.0),
                         acceleration_ned_mps2=(-a_t * s - a_c * c, a_t * c - a_c * s, 0.0),
                         yaw_rad=yaw, yaw_rate_rad_s=yaw_rate, yaw_acc_rad_s2=yaw_acc)

    def on_touchdown(self, nav: Navigator):
        self.wait_on_ground(nav, touchdown=True)
        return None

    def on_inactive(self, nav: Navigator) -> None:
        ref = self._ref
        if self.phase is OrbitPhase.CIRCLE and ref is not None and not self.on_ground:
            nav.guidance.reset(nav.t, ref.position_ned_m, float(ref.yaw_rad), ref.velocity_ned_mps)

    def reference(self, nav: Navigator) -> Reference:
        if self.phase is OrbitPhase.CIRCLE and self._ref is not None and not self.on_ground:
            return self._ref
        return nav.guidance.sample(nav.t)


__all__ = ["OrbitMode", "OrbitPhase", "OrbitRequest", "orbit_request", "orbit_speed_limit_mps",
           "CENTRIPETAL_FRACTION"]
