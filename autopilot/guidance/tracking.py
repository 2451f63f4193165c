"""A reference that follows streamed setpoints within the vehicle's limits (pure math, no clock).

Offboard setpoints, Position-mode sticks and the like arrive as targets that may step, jump, be absurdly large
or disagree with the vehicle's limits; the controller must never see any of that. :class:`SetpointTracker`
integrates a reference state (position p, velocity v, acceleration a) that follows whatever target it is given,
one control period at a time, horizontally and vertically apart (as PX4's position controller):

    position target p*:  v_d = v_ff + s(p* − p)     s: the square-root law, |s(e)| = √(2 a_b (|e| − a_b/(2 k_p²)))
                                                    beyond the linear zone |e| < a_b/k_p² (|s| = k_p |e| inside):
                                                    the speed from which braking at a_b stops at the target
    velocity target v*:  v_d = v*
    neither:             v_d = 0                     (brake, then hold where the reference stopped)
    v_d + a_ff/k_v limited: horizontal |·| ≤ v_max, climb ≤ climb speed, descent ≤ descent speed
    a_d = k_v (v_d + a_ff/k_v − v̂),  v̂ = v + a|a|/(2 j): the velocity once a is brought back to 0 at jerk j
    a_d limited:         horizontal |a_d| ≤ acc_hor, vertical ≤ acc_vert
    a ← a + clip(a_d − a, j dt)                      the acceleration never steps: jerk ≤ j (each group)
    v ← v + (a_old + a)/2 dt,  p ← p + (v_old + v)/2 dt

so position and velocity are integrals (never step), the acceleration is rate-limited, and speed and
acceleration stay within the limits whatever arrives. Yaw follows the same law on the wrapped heading error
(rate ≤ yaw_rate_max, acceleration ≤ yaw_acc_max), or a yaw-rate target.
"""

from __future__ import annotations

import math

from autopilot.config import GuidanceParams
from autopilot.control.types import Reference
from autopilot.mathutil import all_finite, wrap_pi

#: Velocity-loop gain k_v (1/s) and position gain k_p (1/s): k_p ≤ k_v/4 keeps the cascade well damped.
K_VELOCITY = 2.0
K_POSITION = 0.5
#: The square-root law brakes at this fraction of the acceleration limit (the rest absorbs the jerk limit).
BRAKE_FRACTION = 0.5
#: Longest step integrated at once (s): a longer gap between ticks is integrated as this.
MAX_STEP_S = 0.1


def _sqrt_law(error: float, k_p: float, a_brake: float) -> float:
    """Speed towards a target ``error`` away: linear near it, the braking-distance speed beyond."""
    d = abs(error)
    linear = a_brake / (k_p * k_p)
    speed = k_p * d if d <= linear else math.sqrt(2.0 * a_brake * (d - 0.5 * linear))
    return math.copysign(speed, error)


def _clip_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    if n > limit:
        s = limit / n
        return x * s, y * s
    return x, y


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class SetpointTracker:
    """``reset(...)`` at the current reference, then ``step(dt, position=, velocity=, acceleration=, yaw=,
    yaw_rate=)`` once per tick → :class:`Reference`. Targets are NED (m, m/s, m/s²), yaw in rad (continuous)."""

    def __init__(self, params: GuidanceParams):
        self.params = params
        self.reset((0.0, 0.0, 0.0), 0.0)

    def reset(self, position_ned_m, yaw_rad: float, velocity_ned_mps=(0.0, 0.0, 0.0),
              acceleration_ned_mps2=(0.0, 0.0, 0.0), yaw_rate_rad_s: float = 0.0) -> None:
        """Start from this reference state (e.g. the guidance's, so the hand-over never steps)."""
        def vec(value) -> list[float]:
            out = [float(c) for c in value]
            return out if all_finite(out) else [0.0, 0.0, 0.0]

        self.p, self.v, self.a = vec(position_ned_m), vec(velocity_ned_mps), vec(acceleration_ned_mps2)
        self.yaw = float(yaw_rad) if math.isfinite(yaw_rad) else 0.0
        self.yaw_rate = float(yaw_rate_rad_s) if math.isfinite(yaw_rate_rad_s) else 0.0
        self.yaw_acc = 0.0

    def reference(self) -> Reference:
        return Reference(position_ned_m=tuple(self.p), velocity_ned_mps=tuple(self.v),
                         acceleration_ned_mps2=tuple(self.a), yaw_rad=self.yaw, yaw_rate_rad_s=self.yaw_rate,
                         yaw_acc_rad_s2=self.yaw_acc)

    @property
    def at_rest(self) -> bool:
        """Speed, acceleration and yaw rate all (nearly) zero."""
        return (math.sqrt(sum(c * c for c in self.v)) < 0.05 and math.sqrt(sum(c * c for c in self.a)) < 0.05
                and abs(self.yaw_rate) < 0.01)

    def step(self, dt: float, *, position=None, velocity=None, acceleration=None, yaw: float | None = None,
             yaw_rate: float | None = None, floor_z_m: float | None = None) -> Reference:
        """Advance ``dt`` s towards the given targets (None, or any non-finite component: not given).
        ``floor_z_m``: the reference never goes below this NED z (the descent slows to stop on it)."""
        dt = _clip(float(dt), 0.0, MAX_STEP_S) if math.isfinite(dt) else 0.0
        position = tuple(position) if position is not None and all_finite(position) else None
        velocity = tuple(velocity) if velocity is not None and all_finite(velocity) else None
        acceleration = tuple(acceleration) if acceleration is not None and all_finite(acceleration) else None
        if floor_z_m is not None and position is not None and position[2] > floor_z_m:
            position = (position[0], position[1], floor_z_m)
        if dt > 0.0:
            self._translate(dt, position, velocity, acceleration, floor_z_m)
            self._turn(dt, yaw if yaw is not None and math.isfinite(yaw) else None,
                       yaw_rate if yaw_rate is not None and math.isfinite(yaw_rate) else None)
        return self.reference()

    # -- translation -------------------------------------------------------------------------------------
    def _translate(self, dt: float, position, velocity, acceleration, floor_z_m: float | None) -> None:
        g = self.params
        p, v, a = self.p, self.v, self.a
        v_ff = tuple(velocity) if velocity is not None else (0.0, 0.0, 0.0)
        a_ff = tuple(acceleration) if acceleration is not None else (0.0, 0.0, 0.0)
        j = g.jerk_max_mps3
        # the velocity each axis group aims at; an acceleration feed-forward a_ff joins it as a_ff / k_v, so
        # that within the limits a_d = a_ff + k_v (v_d − v̂) and no feed-forward can push past them
        if position is not None:
            ex, ey, ez = position[0] - p[0], position[1] - p[1], position[2] - p[2]
            eh = math.hypot(ex, ey)
            sh = _sqrt_law(eh, K_POSITION, BRAKE_FRACTION * g.acc_hor_mps2)
            vdx, vdy = (v_ff[0] + sh * ex / eh, v_ff[1] + sh * ey / eh) if eh > 1e-9 else v_ff[:2]
            vdz = v_ff[2] + _sqrt_law(ez, K_POSITION, BRAKE_FRACTION * g.acc_vert_mps2)
        elif velocity is not None:
            vdx, vdy, vdz = v_ff
        elif acceleration is not None:  # acceleration alone: from the velocity it has
            vdx, vdy, vdz = v
        else:
            vdx = vdy = vdz = 0.0
        vdx, vdy = _clip_norm(vdx + a_ff[0] / K_VELOCITY, vdy + a_ff[1] / K_VELOCITY, g.max_speed_mps)
        vdz = _clip(vdz + a_ff[2] / K_VELOCITY, -g.climb_speed_mps, g.descent_speed_mps)
        if floor_z_m is not None:  # no faster down than stops on the floor
            vdz = min(vdz, _sqrt_law(floor_z_m - p[2], K_POSITION, BRAKE_FRACTION * g.acc_vert_mps2))
        # the acceleration that gets there, seen from where the velocity goes once a is brought back to 0
        lead_h = math.hypot(a[0], a[1]) / (2.0 * j)
        adx, ady = _clip_norm(K_VELOCITY * (vdx - (v[0] + a[0] * lead_h)),
                              K_VELOCITY * (vdy - (v[1] + a[1] * lead_h)), g.acc_hor_mps2)
        adz = _clip(K_VELOCITY * (vdz - (v[2] + a[2] * abs(a[2]) / (2.0 * j))), -g.acc_vert_mps2, g.acc_vert_mps2)
        # bounded jerk (horizontally and vertically apart, so each group's lead above is exact)
        dx, dy = _clip_norm(adx - a[0], ady - a[1], j * dt)
        dz = _clip(adz - a[2], -j * dt, j * dt)
        a_new = [a[0] + dx, a[1] + dy, a[2] + dz]
        v_new = [v[i] + 0.5 * (a[i] + a_new[i]) * dt for i in range(3)]
        self.p = [p[i] + 0.5 * (v[i] + v_new[i]) * dt for i in range(3)]
        self.v, self.a = v_new, a_new

    # -- heading -----------------------------------------------------------------------------------------
    def _turn(self, dt: float, yaw: float | None, yaw_rate: float | None) -> None:
        g = self.params
        acc_max = g.yaw_acc_max_rad_s2
        j = 4.0 * acc_max  # reaches the yaw acceleration limit in a quarter of a second
        if yaw is not None:
            rate_d = _sqrt_law(wrap_pi(yaw - self.yaw), K_POSITION * 2.0, BRAKE_FRACTION * acc_max)
        elif yaw_rate is not None:
            rate_d = yaw_rate
        else:
            rate_d = 0.0
        rate_d = _clip(rate_d, -g.yaw_rate_max_rad_s, g.yaw_rate_max_rad_s)
        lead = abs(self.yaw_acc) / (2.0 * j)
        acc_d = _clip(K_VELOCITY * (rate_d - (self.yaw_rate + self.yaw_acc * lead)), -acc_max, acc_max)
        acc = self.yaw_acc + _clip(acc_d - self.yaw_acc, -j * dt, j * dt)
        rate = self.yaw_rate + 0.5 * (self.yaw_acc + acc) * dt
        self.yaw += 0.5 * (self.yaw_rate + rate) * dt
        self.yaw_rate, self.yaw_acc = rate, acc


__all__ = ["SetpointTracker", "K_VELOCITY", "K_POSITION"]
