"""Offboard (PX4's OFFBOARD): fly references that come from outside the navigator.

Two kinds of source. A :class:`ReferenceSource` gives the reference for each tick, ``sample(t_s)`` with ``t_s`` the seconds since
the mode started, or None once it has nothing more to fly. The scripted scenarios are such sources
(:mod:`autopilot.guidance.scenarios`: the paper's eq 78 flight), flown with the same commander, failsafes,
landed detection and logs as every other mode — the way PX4 flies an offboard computer's setpoints. The
reference is flown exactly as given (no smoothing): a scenario's steps are part of the experiment. When the
source ends the vehicle holds where the reference stopped ("Scenario complete"); on leaving, the guidance
takes over from the last reference (position, velocity and heading), so the hand-over never steps.

The setpoints a ground station streams (SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, SET_ATTITUDE_TARGET,
:mod:`autopilot.mavlink.setpoints`) are the other: each becomes an :class:`OffboardTarget` in the local NED
frame (:func:`local_target`, the frames as PX4 reads them) on a :class:`SetpointStream`, and
:class:`StreamedOffboardMode` flies the newest one through a :class:`~autopilot.guidance.tracking.SetpointTracker`,
so whatever arrives (steps, huge values) the reference stays smooth and within the guidance limits, never more
than :data:`FLOOR_MARGIN_M` below the ground at home. A position, velocity or acceleration target flies the
position law; an attitude target (attitude or body rates, and thrust) skips it
(:meth:`~autopilot.control.controllers.CascadeController.update_attitude`). On the ground the vehicle idles
until a target asks it up; a target on the ground lands it (touchdown, idle, auto-disarm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from autopilot.control.types import AttitudeTarget, Reference
from autopilot.guidance.geo import geodetic_to_ned
from autopilot.guidance.tracking import SetpointTracker
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import INFO, TAKING_OFF, Navigator, NavigatorMode
from autopilot.vehicle.navigator.mission import MAX_ITEM_DISTANCE_M
from autopilot.vehicle.types import Output


class ReferenceSource(Protocol):
    """What Offboard flies (RotorPy's template: one small object per trajectory)."""

    name: str
    #: start the observers from the controller's configured initial state (the paper's initial conditions)
    #: instead of from the vehicle's estimate when the mode begins
    observers_from_config: bool

    def sample(self, t_s: float) -> Reference | None:
        """The reference ``t_s`` seconds after the mode started, or None when the source is done."""


class OffboardMode(NavigatorMode):
    mode = FlightMode.OFFBOARD

    def __init__(self, source: ReferenceSource) -> None:
        super().__init__()
        self.source = source
        self.observers_from_config = bool(source.observers_from_config)
        self.finished = False
        self.t_rel_s = 0.0  # the source's time at the last tick
        self._t0 = 0.0
        self._last: Reference | None = None

    def on_activation(self, nav: Navigator) -> None:
        self.output = Output.CLOSED_LOOP  # offboard flies from the ground too
        self._t0 = nav.t
        self._last = None

    def on_active(self, nav: Navigator):
        self.t_rel_s = nav.t - self._t0
        ref = self.source.sample(self.t_rel_s)
        if ref is None:
            self.finished = True
            nav.announce(INFO, f"Scenario {self.source.name} complete")
            return FlightMode.HOLD
        self._last = ref
        return None

    def on_inactive(self, nav: Navigator) -> None:
        ref = self._last
        if ref is not None:  # the guidance takes over from where the reference is, moving as it moves
            nav.guidance.reset(nav.t, ref.position_ned_m, float(ref.yaw_rad), ref.velocity_ned_mps)

    def on_touchdown(self, nav: Navigator):
        return None  # the source decides; the auto-disarm still applies once landed after a flight

    def reference(self, nav: Navigator) -> Reference:
        return self._last if self._last is not None else nav.guidance.sample(nav.t)


# ============================================================================ streamed setpoints (MAVLink)
#: The reference never goes further than this below the ground at home (a target on or under the ground lands
#: the vehicle: the controller pushes gently into the ground and the land detector sees it).
FLOOR_MARGIN_M = 0.5
#: Highest target accepted above home (m), as the takeoff's limit.
MAX_TARGET_ALT_M = 10_000.0
#: A target asks a vehicle on the ground to take off: a climb of more than this (m/s), or to a point higher
#: than the takeoff detection height above it.
CLIMB_DEMAND_MPS = 0.1


@dataclass(frozen=True)
class AttitudeSetpoint:
    """SET_ATTITUDE_TARGET in the vehicle's terms: attitude (ZYX Euler, rad) or None, body rates (FRD, rad/s)
    or None, thrust (normalised collective 0..1) or None (keep the hover thrust)."""

    euler_rad: tuple[float, float, float] | None
    body_rates_rad_s: tuple[float, float, float] | None
    thrust: float | None


@dataclass(frozen=True)
class OffboardTarget:
    """One offboard setpoint in the local NED frame; None: not given (the type mask ignored it)."""

    position_ned_m: tuple[float, float, float] | None = None
    velocity_ned_mps: tuple[float, float, float] | None = None
    acceleration_ned_mps2: tuple[float, float, float] | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    attitude: AttitudeSetpoint | None = None


class SetpointStream:
    """The newest setpoint of one stream and whether the stream is alive. The MAVLink service pushes setpoints
    and decides liveness on its own (wall) clock, as the app does for the GCS link; the modes only read."""

    __slots__ = ("latest", "alive", "count")

    def __init__(self) -> None:
        self.latest = None
        self.alive = False
        self.count = 0

    def push(self, value) -> None:
        self.latest = value
        self.alive = True
        self.count += 1


#: Frames of a position target (MAV_FRAME as PX4 reads them in SET_POSITION_TARGET_*).
LOCAL, LOCAL_OFFSET, BODY, BODY_OFFSET, GLOBAL_AMSL, GLOBAL_RELATIVE = (
    "local", "local_offset", "body", "body_offset", "global_amsl", "global_relative")


def _rotate_heading(v, yaw: float):
    """Forward/right/down → north/east/down by the heading only (PX4's BODY_NED)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def local_target(nav: Navigator, frame: str, position=None, velocity=None, acceleration=None,
                 yaw_rad: float | None = None, yaw_rate_rad_s: float | None = None) -> OffboardTarget | None:
    """An offboard setpoint given in ``frame`` as an :class:`OffboardTarget` in the local NED frame, with the
    estimate of the last tick (body frames: rotated by its heading; offsets: from its position); a global
    ``position`` is (lat °, lon °, alt m: AMSL or above home). None when it cannot be placed (no estimate, no
    origin for a global target, a horizontal target beyond 20 km of home)."""
    est = nav.estimate
    if est is None or not math.isfinite(sum(est.position_ned_m)):
        return None
    yaw, here = float(est.yaw_rad), tuple(float(c) for c in est.position_ned_m)
    if frame in (BODY, BODY_OFFSET):
        velocity = None if velocity is None else _rotate_heading(velocity, yaw)
        acceleration = None if acceleration is None else _rotate_heading(acceleration, yaw)
        position = None if position is None or frame == BODY else _rotate_heading(position, yaw)
    if position is not None:
        if frame in (LOCAL_OFFSET, BODY_OFFSET):
            position = (here[0] + position[0], here[1] + position[1], here[2] + position[2])
        elif frame in (GLOBAL_AMSL, GLOBAL_RELATIVE):
            lat, lon, alt = position
            home = nav.home_ned_m
            if nav.origin is None or home is None or not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                return None
            amsl = alt if frame == GLOBAL_AMSL else nav.origin.alt_amsl_m - float(home[2]) + alt
            position = tuple(float(c) for c in geodetic_to_ned(nav.origin, lat, lon, amsl))
        home = nav.home_ned_m if nav.home_ned_m is not None else here
        if math.hypot(position[0] - home[0], position[1] - home[1]) > MAX_ITEM_DISTANCE_M:
            return None
        position = (position[0], position[1], max(position[2], float(home[2]) - MAX_TARGET_ALT_M))
    return OffboardTarget(position, velocity, acceleration, yaw_rad, yaw_rate_rad_s)


def _euler_rates(roll: float, pitch: float, p: float, q: float, r: float) -> tuple[float, float, float]:
    """ZYX Euler angle rates from body rates (FRD)."""
    sr, cr = math.sin(roll), math.cos(roll)
    cp = max(math.cos(pitch), 0.1)
    tp = math.sin(pitch) / cp
    return p + (q * sr + r * cr) * tp, q * cr - r * sr, (q * sr + r * cr) / cp


class TrackedMode(NavigatorMode):
    """A mode whose reference is a :class:`SetpointTracker` following streamed setpoints (Offboard's, Position's
    sticks): it starts from the guidance's reference (in the air) or waits at idle (on the ground, until
    :meth:`lift_off`); on leaving, the guidance takes over from the last reference, so neither hand-over steps."""

    def __init__(self) -> None:
        super().__init__()
        self.tracker: SetpointTracker | None = None
        self._t = 0.0
        self._ref: Reference | None = None

    def on_activation(self, nav: Navigator) -> None:
        self.tracker = SetpointTracker(nav.config.guidance)
        self._t = nav.t
        if nav.in_air:
            ref = nav.guidance.sample(nav.t)  # from where the reference is, moving as it moves
            self.tracker.reset(ref.position_ned_m, float(ref.yaw_rad), ref.velocity_ned_mps,
                               ref.acceleration_ned_mps2, float(ref.yaw_rate_rad_s))
            self.output = Output.CLOSED_LOOP
        else:
            self.wait_on_ground(nav)

    def elapsed(self, nav: Navigator) -> float:
        """Seconds since the last tick (and the in-air landed state refreshed)."""
        dt, self._t = nav.t - self._t, nav.t
        if nav.in_air and not self.on_ground:
            self.landed_hint = None
        return dt

    def lift_off(self, nav: Navigator) -> None:
        """From idle on the ground to flying, the reference starting at rest where the vehicle stands."""
        est = nav.estimate
        self.tracker.reset(est.position_ned_m, float(est.yaw_rad))
        self.output, self.landed_hint, self.touched_down = Output.CLOSED_LOOP, TAKING_OFF, False

    def floor_z_m(self, nav: Navigator) -> float:
        return nav.home_z_m + FLOOR_MARGIN_M

    def on_inactive(self, nav: Navigator) -> None:
        ref = self._ref
        if ref is not None and not self.on_ground:
            nav.guidance.reset(nav.t, ref.position_ned_m, float(ref.yaw_rad), ref.velocity_ned_mps)

    def reference(self, nav: Navigator) -> Reference:
        return self._ref if self._ref is not None and not self.on_ground else nav.guidance.sample(nav.t)


class StreamedOffboardMode(TrackedMode):
    """OFFBOARD flying the newest setpoint of a ground station's stream (module docstring)."""

    mode = FlightMode.OFFBOARD

    def __init__(self, stream: SetpointStream) -> None:
        super().__init__()
        self.stream = stream
        self.attitude_target: AttitudeTarget | None = None
        self._rate_attitude: list[float] | None = None  # the attitude integrated from body-rate setpoints

    def on_active(self, nav: Navigator):
        dt = self.elapsed(nav)
        target: OffboardTarget | None = self.stream.latest
        if self.on_ground:
            if target is None or not self._asks_up(nav, target):
                return None
            self.lift_off(nav)
        if target is not None and target.attitude is not None:
            self._fly_attitude(nav, target.attitude, dt)
            return None
        self.attitude_target = self._rate_attitude = None
        if target is None:
            self._ref = self.tracker.step(dt, floor_z_m=self.floor_z_m(nav))
        else:
            floor, position = self.floor_z_m(nav), target.position_ned_m
            if position is not None and position[2] > nav.home_z_m - nav.config.commander.takeoff_detect_alt_m:
                position = (position[0], position[1], floor)  # on (or under) the ground: land there
            self._ref = self.tracker.step(dt, position=position, velocity=target.velocity_ned_mps,
                                          acceleration=target.acceleration_ned_mps2, yaw=target.yaw_rad,
                                          yaw_rate=target.yaw_rate_rad_s, floor_z_m=floor)
        return None

    def _asks_up(self, nav: Navigator, target: OffboardTarget) -> bool:
        """The target wants a vehicle standing on the ground in the air."""
        z = float(nav.estimate.position_ned_m[2])
        if target.attitude is not None:
            thrust = target.attitude.thrust
            return thrust is not None and thrust * nav.config.vehicle.thrust_max_n > nav.hover.thrust_n
        if target.position_ned_m is not None:
            return target.position_ned_m[2] < z - nav.config.commander.takeoff_detect_alt_m
        for vec in (target.velocity_ned_mps, target.acceleration_ned_mps2):
            if vec is not None:
                return vec[2] < -CLIMB_DEMAND_MPS
        return False

    def _fly_attitude(self, nav: Navigator, sp: AttitudeSetpoint, dt: float) -> None:
        est = nav.estimate
        vehicle = nav.config.vehicle
        thrust = nav.hover.thrust_n if sp.thrust is None else sp.thrust * vehicle.thrust_max_n
        if sp.euler_rad is not None:
            roll, pitch, yaw = sp.euler_rad
            self._rate_attitude = None
            yaw_rate = sp.body_rates_rad_s[2] if sp.body_rates_rad_s is not None else 0.0
        else:  # body rates: integrate the desired attitude, from level at the current heading
            att = self._rate_attitude or [0.0, 0.0, float(est.yaw_rad)]
            rates = _euler_rates(att[0], att[1], *sp.body_rates_rad_s)
            lim = vehicle.max_tilt_rad
            att = [min(max(att[0] + rates[0] * dt, -lim), lim), min(max(att[1] + rates[1] * dt, -lim), lim),
                   att[2] + rates[2] * dt]
            self._rate_attitude = att
            roll, pitch, yaw = att
            yaw_rate = rates[2]
        self.attitude_target = AttitudeTarget(roll, pitch, yaw, yaw_rate, thrust)
        # the position reference follows the vehicle, so a hand-over to a position target never steps
        self.tracker.reset(est.position_ned_m, float(est.yaw_rad), est.velocity_ned_mps)
        self._ref = self.tracker.reference()

    def on_touchdown(self, nav: Navigator):
        target = self.stream.latest
        if target is None or not self._asks_up(nav, target):
            self.attitude_target = None
            self.wait_on_ground(nav, touchdown=True)
        return None


__all__ = ["OffboardMode", "ReferenceSource", "TrackedMode", "StreamedOffboardMode", "SetpointStream", "OffboardTarget",
           "AttitudeSetpoint", "local_target", "FLOOR_MARGIN_M", "LOCAL", "LOCAL_OFFSET", "BODY", "BODY_OFFSET",
           "GLOBAL_AMSL", "GLOBAL_RELATIVE"]
