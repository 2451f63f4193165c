"""Smooth references between waypoints: straight legs with cosine speed ramps (pure math, no clock).

Every move is a straight leg ``p(t) = p0 + u s(t)`` whose path coordinate ``s`` follows a 1-D speed profile
made of *segments*: a cosine ramp from speed ``va`` to ``vb`` over ``T = π|vb − va| / (2 a_max)``

    v(τ) = va + (vb − va)(1 − cos(πτ/T))/2,   a(τ) = (vb − va) π/(2T) sin(πτ/T),   |a| ≤ a_max,

or a cruise at constant speed. The acceleration is zero at both ends of a ramp, so within a leg position,
velocity and acceleration are continuous and the jerk is bounded. A move from rest to rest over ``d`` cruises at
``min(v_max, sqrt(2 a_max d / π))``. Legs stop at each waypoint (stop-and-go). A new target given while moving
starts from the current reference state: along the current direction of motion the speed is re-planned, any
other direction first brakes to rest on the current line, so the position and velocity references never step.
Speeds and accelerations are limited per component (horizontal cruise, climb, descent; horizontal/vertical
acceleration). Yaw (continuous, not wrapped; the attitude law wraps the error) follows the same 1-D profiles
with yaw rate/acceleration limits, towards the waypoint's yaw or along the track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.mathutil import wrap_pi
from autopilot.config import GuidanceParams
from autopilot.control.types import Reference

_EPS = 1e-9


def ramp_duration_s(dv: float, a_max: float) -> float:
    """Duration of a cosine speed ramp changing the speed by ``dv`` with peak acceleration ``a_max``."""
    return math.pi * abs(dv) / (2.0 * a_max)


@dataclass(frozen=True)
class Segment:
    """One segment of a 1-D profile: cosine ramp from ``v_start`` to ``v_end`` (signed) or a cruise if equal."""

    v_start: float
    v_end: float
    duration_s: float  # math.inf only for a final cruise

    def state(self, tau: float) -> tuple[float, float, float]:
        """(distance, speed, acceleration) ``tau`` seconds into the segment."""
        va, vb, T = self.v_start, self.v_end, self.duration_s
        if va == vb or T <= 0.0:
            return va * tau, va, 0.0
        w = math.pi / T
        dv = vb - va
        return (va * tau + 0.5 * dv * (tau - math.sin(w * tau) / w),
                va + 0.5 * dv * (1.0 - math.cos(w * tau)),
                0.5 * dv * w * math.sin(w * tau))

    @property
    def distance(self) -> float:
        return self.state(self.duration_s)[0] if math.isfinite(self.duration_s) else math.inf


class Profile1D:
    """``x(τ)`` from ``x0`` through ``segments``; holds the end point (at rest) after the last finite segment."""

    def __init__(self, x0: float, segments: list[Segment]):
        self.x0 = float(x0)
        self.segments = [p for p in segments if p.duration_s > 0.0]
        self._starts: list[tuple[float, float]] = []  # (τ at start, x at start) of each segment
        tau, x = 0.0, self.x0
        for p in self.segments:
            self._starts.append((tau, x))
            tau += p.duration_s
            if math.isfinite(p.duration_s):
                x += p.distance
        self.duration_s = tau
        self.x_end = x

    def sample(self, tau: float) -> tuple[float, float, float]:
        """(x, ẋ, ẍ) at ``tau`` seconds from the profile's start (clamped to [0, end])."""
        if not self.segments or tau <= 0.0:
            v0 = self.segments[0].v_start if self.segments else 0.0
            return self.x0, v0, 0.0
        if tau >= self.duration_s:
            return self.x_end, self.segments[-1].v_end, 0.0
        for (t0, x0), p in zip(reversed(self._starts), reversed(self.segments)):
            if tau >= t0:
                s, v, a = p.state(tau - t0)
                return x0 + s, v, a
        raise AssertionError("unreachable")  # pragma: no cover


def plan_move(x0: float, v0: float, x1: float, v_max: float, a_max: float) -> Profile1D:
    """From ``x0`` moving at ``v0`` to rest at ``x1``: cosine ramps (|ẍ| ≤ a_max), cruise ≤ max(v_max, |v0|).

    If the target is behind or closer than the stopping distance ``π v0² / (4 a_max)``, brake to rest first and
    then move back. Closed form for the cruise speed: the two ramps cover ``π(2 vp² − v0²)/(4 a_max)``.
    """
    if not (v_max > 0.0 and a_max > 0.0):
        raise ValueError(f"v_max and a_max must be > 0 (got {v_max!r}, {a_max!r})")
    d = x1 - x0
    direction = 1.0 if d > 0.0 else -1.0 if d < 0.0 else (1.0 if v0 >= 0.0 else -1.0)
    dist = abs(d)
    vt = v0 * direction  # speed towards the target
    stop_dist = math.pi * v0 * v0 / (4.0 * a_max)
    if abs(v0) > _EPS and (vt < 0.0 or stop_dist > dist + 1e-12):
        brake = Segment(v0, 0.0, ramp_duration_s(v0, a_max))
        x_stop = x0 + brake.distance
        rest = plan_move(x_stop, 0.0, x1, v_max, a_max)
        return Profile1D(x0, [brake] + rest.segments)
    if dist <= _EPS and abs(v0) <= _EPS:
        return Profile1D(x0, [])
    vt = max(vt, 0.0)
    vp = v_max if vt > v_max else min(v_max, math.sqrt((4.0 * a_max * dist / math.pi + vt * vt) / 2.0))
    ramps = math.pi * (abs(vp * vp - vt * vt) + vp * vp) / (4.0 * a_max)  # both ramps move forwards
    cruise_s = max(0.0, dist - ramps) / vp if vp > _EPS else 0.0
    s = direction
    return Profile1D(x0, [Segment(s * vt, s * vp, ramp_duration_s(vp - vt, a_max)),
                          Segment(s * vp, s * vp, cruise_s),
                          Segment(s * vp, 0.0, ramp_duration_s(vp, a_max))])


def plan_cruise(x0: float, v0: float, v_target: float, a_max: float) -> Profile1D:
    """From ``x0`` at speed ``v0``, ramp to ``v_target`` and keep it for ever (e.g. a landing descent)."""
    return Profile1D(x0, [Segment(v0, v_target, ramp_duration_s(v_target - v0, a_max)),
                          Segment(v_target, v_target, math.inf)])


@dataclass(frozen=True)
class Leg:
    """A straight leg ``p(t) = p0 + u s(t − t0)`` starting at ``t0_s``."""

    t0_s: float
    p0: np.ndarray
    u: np.ndarray
    profile: Profile1D

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, v, a = self.profile.sample(t_s - self.t0_s)
        return self.p0 + self.u * s, self.u * v, self.u * a

    @property
    def t_end_s(self) -> float:
        return self.t0_s + self.profile.duration_s

    @property
    def end(self) -> np.ndarray:
        return self.p0 + self.u * self.profile.x_end


def _component_limit(u: np.ndarray, horizontal: float, up: float, down: float) -> float:
    """Largest value along unit vector ``u`` whose horizontal part ≤ horizontal and vertical ≤ up/down."""
    uh = math.hypot(u[0], u[1])
    lim = math.inf
    if uh > _EPS:
        lim = horizontal / uh
    if abs(u[2]) > _EPS:
        lim = min(lim, (down if u[2] > 0.0 else up) / abs(u[2]))
    return lim


class Guidance:
    """Reference generator for the commander: ``go_to``, ``hold``, ``descend``; ``sample(t)`` → Reference.

    Speeds are the defaults of ``params`` until changed (``set_speeds``; DO_CHANGE_SPEED).
    """

    def __init__(self, params: GuidanceParams):
        self.params = params
        self.cruise_speed_mps = params.cruise_speed_mps
        self.climb_speed_mps = params.climb_speed_mps
        self.descent_speed_mps = params.descent_speed_mps
        self._legs: list[Leg] = []
        self._yaw = Profile1D(0.0, [])
        self._yaw_t0 = 0.0
        self._hold = np.zeros(3)
        self._goal: dict | None = None  # the last go_to's arguments, for a re-plan on a speed change
        self.target = np.zeros(3)

    # -- state ------------------------------------------------------------------------------------------
    def reset(self, t_s: float, position_ned_m, yaw_rad: float, velocity_ned_mps=None) -> None:
        """Forget every move: rest at ``position_ned_m`` with heading ``yaw_rad`` (e.g. on the ground), or,
        given ``velocity_ned_mps``, brake from that motion to rest (taking over a vehicle already moving)."""
        self._legs = []
        self._hold = np.array(position_ned_m, dtype=float)
        self.target = self._hold.copy()
        self._yaw = Profile1D(float(yaw_rad), [])
        self._yaw_t0 = t_s
        self._goal = None
        if velocity_ned_mps is not None and np.all(np.isfinite(velocity_ned_mps)):
            v = np.array(velocity_ned_mps, dtype=float)
            if float(np.linalg.norm(v)) > 1e-6:
                self._legs = [self._brake_leg(t_s, self._hold, v)]
                self.target = self._legs[0].end

    def state(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) references at ``t_s``."""
        for leg in reversed(self._legs):
            if t_s >= leg.t0_s:
                return leg.sample(t_s)
        if self._legs:
            return self._legs[0].sample(t_s)
        return self._hold.copy(), np.zeros(3), np.zeros(3)

    def yaw_state(self, t_s: float) -> tuple[float, float, float]:
        return self._yaw.sample(t_s - self._yaw_t0)

    @property
    def yaw_goal_rad(self) -> float:
        """The heading the yaw reference is turning to (or holds)."""
        return self._yaw.x_end

    def turn_to(self, t_s: float, yaw_rad: float) -> None:
        """Turn the heading to ``yaw_rad`` from the current yaw state (rate and acceleration limited); the
        position reference is untouched (a region of interest to face)."""
        self._turn_to(t_s, yaw_rad)

    def sample(self, t_s: float) -> Reference:
        p, v, a = self.state(t_s)
        yaw, yaw_rate, yaw_acc = self.yaw_state(t_s)
        return Reference(position_ned_m=p, velocity_ned_mps=v, acceleration_ned_mps2=a,
                         yaw_rad=yaw, yaw_rate_rad_s=yaw_rate, yaw_acc_rad_s2=yaw_acc)

    def arrived(self, t_s: float) -> bool:
        """The position and yaw references have come to rest at their targets."""
        end = self._legs[-1].t_end_s if self._legs else -math.inf
        return t_s >= end and t_s - self._yaw_t0 >= self._yaw.duration_s

    # -- moves --------------------------------------------------------------------------------------------
    def go_to(self, t_s: float, target_ned_m, *, speed_mps: float | None = None, climb_mps: float | None = None,
              descent_mps: float | None = None, yaw_rad: float | None = None, face_track: bool | None = None) -> None:
        """Fly a straight leg to ``target_ned_m`` and stop there.

        ``speed_mps`` caps the horizontal speed (default: the cruise speed), ``climb_mps``/``descent_mps`` the
        vertical one. Heading: ``yaw_rad`` if given, else along the track (if ``face_track``, default
        ``params.face_along_track``) for legs longer than ``params.yaw_track_min_dist_m``, else unchanged.
        """
        self._goal = dict(target_ned_m=np.array(target_ned_m, dtype=float), speed_mps=speed_mps,
                          climb_mps=climb_mps, descent_mps=descent_mps, yaw_rad=yaw_rad, face_track=face_track)
        self._plan_goal(t_s)

    def _plan_goal(self, t_s: float) -> None:
        g = self._goal
        target = g["target_ned_m"]
        horizontal = self.cruise_speed_mps if g["speed_mps"] is None else g["speed_mps"]
        up = self.climb_speed_mps if g["climb_mps"] is None else g["climb_mps"]
        down = self.descent_speed_mps if g["descent_mps"] is None else g["descent_mps"]
        legs, start = self._brake_unless_towards(t_s, target)
        t0 = legs[-1].t_end_s if legs else t_s
        d = target - start[0]
        length = float(np.linalg.norm(d))
        if length > _EPS:
            u = d / length
            v0 = float(start[1] @ u)
            profile = plan_move(0.0, v0, length, _component_limit(u, horizontal, up, down),
                                _component_limit(u, self.params.acc_hor_mps2, self.params.acc_vert_mps2,
                                                 self.params.acc_vert_mps2))
            legs.append(Leg(t0, start[0], u, profile))
        self._legs = legs
        if not legs:
            self._hold = target.copy()
        self.target = target.copy()
        face = self.params.face_along_track if g["face_track"] is None else g["face_track"]
        if g["yaw_rad"] is not None and math.isfinite(g["yaw_rad"]):
            self._turn_to(t_s, g["yaw_rad"])
        elif face and math.hypot(d[0], d[1]) >= self.params.yaw_track_min_dist_m:
            self._turn_to(t_s, math.atan2(d[1], d[0]))

    def hold(self, t_s: float) -> None:
        """Brake to rest (on the current line) and hold the stop point; the heading finishes its turn."""
        p, v, _ = self.state(t_s)
        legs, _ = self._brake_unless_towards(t_s, None)
        self._legs = legs
        self._hold = p
        self.target = legs[-1].end if legs else p
        self._goal = None

    def descend(self, t_s: float, speed_mps: float) -> None:
        """Descend vertically at ``speed_mps`` for ever (a landing; the commander stops it at touchdown)."""
        p, v, _ = self.state(t_s)
        legs: list[Leg] = []
        if math.hypot(v[0], v[1]) > 1e-6:
            legs, _ = self._brake_unless_towards(t_s, None)
            p, v = legs[-1].end, np.zeros(3)
        t0 = legs[-1].t_end_s if legs else t_s
        legs.append(Leg(t0, p, np.array([0.0, 0.0, 1.0]), plan_cruise(0.0, float(v[2]), speed_mps,
                                                                        self.params.acc_vert_mps2)))
        self._legs = legs
        self.target = p.copy()
        self._goal = None

    def set_speeds(self, t_s: float, *, cruise_mps: float | None = None, climb_mps: float | None = None,
                   descent_mps: float | None = None) -> None:
        """Change the default speeds (DO_CHANGE_SPEED); a leg in flight is re-planned from the current state."""
        if cruise_mps is not None:
            self.cruise_speed_mps = cruise_mps
        if climb_mps is not None:
            self.climb_speed_mps = climb_mps
        if descent_mps is not None:
            self.descent_speed_mps = descent_mps
        if self._goal is not None and not self.arrived(t_s):
            self._plan_goal(t_s)

    def restore_speeds(self) -> None:
        self.cruise_speed_mps = self.params.cruise_speed_mps
        self.climb_speed_mps = self.params.climb_speed_mps
        self.descent_speed_mps = self.params.descent_speed_mps

    # -- helpers ------------------------------------------------------------------------------------------
    def _brake_unless_towards(self, t_s: float, target) -> tuple[list[Leg], tuple[np.ndarray, np.ndarray]]:
        """Legs that bring the current motion to rest unless it already heads straight for ``target``.

        Returns the braking legs (maybe none) and the (position, velocity) the next leg starts from.
        """
        p, v, _ = self.state(t_s)
        speed = float(np.linalg.norm(v))
        if speed <= 1e-6:
            return [], (p, np.zeros(3))
        if target is not None:
            d = target - p
            dist = float(np.linalg.norm(d))
            if dist > _EPS and float(v @ d) / (speed * dist) > 1.0 - 1e-9:
                return [], (p, v)
        leg = self._brake_leg(t_s, p, v)
        return [leg], (leg.end, np.zeros(3))

    def _brake_leg(self, t_s: float, p: np.ndarray, v: np.ndarray) -> Leg:
        """Cosine ramp from velocity ``v`` to rest along its own direction."""
        speed = float(np.linalg.norm(v))
        u = v / speed
        a_lim = _component_limit(u, self.params.acc_hor_mps2, self.params.acc_vert_mps2, self.params.acc_vert_mps2)
        return Leg(t_s, p, u, Profile1D(0.0, [Segment(speed, 0.0, ramp_duration_s(speed, a_lim))]))

    def _turn_to(self, t_s: float, yaw_target_rad: float) -> None:
        yaw, rate, _ = self.yaw_state(t_s)
        goal = yaw + wrap_pi(yaw_target_rad - yaw)
        self._yaw = plan_move(yaw, rate, goal, self.params.yaw_rate_max_rad_s, self.params.yaw_acc_max_rad_s2)
        self._yaw_t0 = t_s


__all__ = ["Segment", "Profile1D", "plan_move", "plan_cruise", "Leg", "Guidance", "wrap_pi", "ramp_duration_s"]
