"""The three controllers of Section 5 behind one interface, picked by name.

* ``fxteso-asmc`` -- FxtESO (eq 39) on all six channels, ASMC (eqs 43-47, 50-56) with disturbance compensation;
* ``asmc-nodc``   -- the same observers and laws without the ξ̂3 compensation (Table 1's "w/o DC");
* ``neso-asmc``   -- NESO (eqs 79-82) with the adaptive super-twisting law (eqs 83-84), with compensation.

One tick k (docs/control.md): the six observers integrate the last period with the nominal input b̂u_{k−1}
they were promised and correct with y_k; the position law gives T_k, φ_d, θ_d; the command filters and the
attitude law give τ_k; the allocator gives the motor speeds; finally b̂u_k is formed from the wrench the motors
will actually produce and the attitude estimate at t_k. ``diagnostics.nominal_input`` is that b̂u_k, so the true
total disturbance over [t_k, t_k+1] is ``a_true − nominal_input``.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from autopilot.config import CONTROLLER_NAMES, AutopilotConfig
from autopilot.control.allocation import Allocator
from autopilot.control.asmc import (AdaptiveGain, ASMCLaw, AttitudeLaw, CommandFilter, PositionLaw, SlidingChannel,
                                    SuperTwistingLaw, wrap_pi)
from autopilot.control.fxteso import ExtendedStateObserver, fxteso_for_channel
from autopilot.control.neso import neso_for_channel
from autopilot.control.state import Stateful
from autopilot.control.types import AttitudeTarget, Command, ControllerDiagnostics, Measurement, Reference
from sitl_common.config import ConfigError

#: A gap between two samples longer than this many control periods is integrated as this many.
MAX_GAP_PERIODS = 10


class Controller(Protocol):
    name: str

    def update(self, t: float, meas: Measurement, ref: Reference) -> Command: ...

    def reset(self) -> None: ...


def _vec3(value, field: str) -> tuple[float, float, float]:
    """Three finite floats from an array-like, or ValueError naming ``field``."""
    try:
        x, y, z = value.tolist() if type(value) is np.ndarray else value
        x, y, z = float(x), float(y), float(z)
    except (TypeError, ValueError):
        raise ValueError(f"{field}: expected 3 numbers (got {value!r})") from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{field}: non-finite value {[x, y, z]!r}")
    return x, y, z


def _scalar(value, field: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{field}: expected a number (got {value!r})") from None
    if not math.isfinite(v):
        raise ValueError(f"{field}: non-finite value {v!r}")
    return v


def _checked_inputs(t, meas: Measurement, ref: Reference) -> tuple:
    """(t, position, euler, ref position, velocity, acceleration, (ψ_d, ψ̇_d, ψ̈_d)) as finite floats, or
    ValueError naming the first bad field."""
    return (_scalar(t, "t"), _vec3(meas.position_ned_m, "measurement.position_ned_m"),
            _vec3(meas.euler_rad, "measurement.euler_rad"), _vec3(ref.position_ned_m, "reference.position_ned_m"),
            _vec3(ref.velocity_ned_mps, "reference.velocity_ned_mps"),
            _vec3(ref.acceleration_ned_mps2, "reference.acceleration_ned_mps2"),
            (_scalar(ref.yaw_rad, "reference.yaw_rad"), _scalar(ref.yaw_rate_rad_s, "reference.yaw_rate_rad_s"),
             _scalar(ref.yaw_acc_rad_s2, "reference.yaw_acc_rad_s2")))


def _listed(value):
    return value.tolist() if type(value) is np.ndarray else value


def _inputs(t, meas: Measurement, ref: Reference) -> tuple:
    """:func:`_checked_inputs`, fast when all is well (every tick): one finiteness test of the sum of all
    19 numbers (NaN or ±inf anywhere makes ``total − total`` NaN); anything odd goes the checked way."""
    try:
        pos, eul = tuple(_listed(meas.position_ned_m)), tuple(_listed(meas.euler_rad))
        rpos, rvel = tuple(_listed(ref.position_ned_m)), tuple(_listed(ref.velocity_ned_mps))
        racc = tuple(_listed(ref.acceleration_ned_mps2))
        yaw_ref = (ref.yaw_rad, ref.yaw_rate_rad_s, ref.yaw_acc_rad_s2)
        total = sum((t, *pos, *eul, *rpos, *rvel, *racc, *yaw_ref))
        if total - total == 0.0 and len(pos) == len(eul) == len(rpos) == len(rvel) == len(racc) == 3:
            return t, pos, eul, rpos, rvel, racc, yaw_ref
    except (AttributeError, TypeError):
        pass
    return _checked_inputs(t, meas, ref)


class CascadeController(Stateful):
    """Observers → position law → command filters → attitude law → allocation (see module docstring).

    ``export_state()`` / ``import_state()`` carry the dynamic state (observers, sliding variables, adaptive
    gains, integrals, command filters, desired attitude, clock) into a controller built alike with other gains.
    """

    STATE = ("_t_prev", "_yaw_unwrapped", "_bu")
    PARTS = ("observers", "position", "attitude")

    def __init__(self, name: str, config: AutopilotConfig, observers: list[ExtendedStateObserver],
                 position: PositionLaw, attitude: AttitudeLaw, allocator: Allocator):
        self.name = name
        self.dt = 1.0 / config.controller.rate_hz
        self.observers = observers
        self.position = position
        self.attitude = attitude
        self.allocator = allocator
        self._laws = position.channels + attitude.channels
        v = config.vehicle
        self._mass, self._g = float(v.mass_kg), float(v.gravity_mps2)
        self._inertia = tuple(float(j) for j in v.inertia_kgm2)
        self.reset()

    def reset(self) -> None:
        for obs in self.observers:
            obs.reset()
        self.position.reset()
        self.attitude.reset()
        self._t_prev: float | None = None
        self._yaw_unwrapped = 0.0
        self._bu = (0.0,) * 6

    def update(self, t: float, meas: Measurement, ref: Reference) -> Command:
        t, pos, euler, rpos, rvel, racc, yaw_ref = _inputs(t, meas, ref)
        est, dt = self._observe(t, pos, euler)
        att = est[3:]
        thrust, roll_d, pitch_d = self.position.update(est[:3], tuple(zip(rpos, rvel, racc)),
                                                       (att[0][0], att[1][0], att[2][0]), dt)
        return self._attitude_and_motors(est, dt, thrust, roll_d, pitch_d, yaw_ref)

    def update_attitude(self, t: float, meas: Measurement, target: AttitudeTarget) -> Command:
        """One tick flying an attitude setpoint (Offboard SET_ATTITUDE_TARGET): the observers as in
        :meth:`update`, the position law skipped; the desired roll and pitch (limited to the maximum tilt) go
        through the command filters to the attitude law (eq 45), the thrust (limited) straight to the motors."""
        t, pos, euler = (_scalar(t, "t"), _vec3(meas.position_ned_m, "measurement.position_ned_m"),
                         _vec3(meas.euler_rad, "measurement.euler_rad"))
        roll_d, pitch_d, yaw_d, yaw_rate_d, thrust = (
            _scalar(getattr(target, f), f"attitude_target.{f}")
            for f in ("roll_rad", "pitch_rad", "yaw_rad", "yaw_rate_rad_s", "thrust_n"))
        est, dt = self._observe(t, pos, euler)
        law = self.position
        lim = law.max_tilt
        return self._attitude_and_motors(est, dt, min(max(thrust, law.t_min), law.t_max),
                                         min(max(roll_d, -lim), lim), min(max(pitch_d, -lim), lim),
                                         (yaw_d, yaw_rate_d, 0.0))

    def _observe(self, t: float, pos, euler) -> tuple[list, float]:
        """Advance the six observers to ``t`` with the measured position and attitude: ((ẑ1, ẑ2, ẑ3) per
        channel, the period integrated)."""
        roll, pitch, yaw = euler
        obs = self.observers
        if self._t_prev is None:
            dt = self.dt
            z_yaw = obs[5].z1
            self._yaw_unwrapped = z_yaw + wrap_pi(yaw - z_yaw)
            ys = (pos[0], pos[1], pos[2], roll, pitch, self._yaw_unwrapped)
            for o, y in zip(obs, ys):
                o.begin(y)
            est = [o.state for o in obs]
        else:
            dt = t - self._t_prev
            if not dt > 0.0:
                raise ValueError(f"t: must increase from one update to the next (got {t!r} after {self._t_prev!r})")
            if abs(dt - self.dt) <= 1e-6 * self.dt:
                dt = self.dt  # the nominal period up to round-off of the caller's clock
            dt = min(dt, MAX_GAP_PERIODS * self.dt)
            self._yaw_unwrapped += wrap_pi(yaw - self._yaw_unwrapped)
            ys = (pos[0], pos[1], pos[2], roll, pitch, self._yaw_unwrapped)
            est = [o.update(y, bu, dt) for o, y, bu in zip(obs, ys, self._bu)]
        self._t_prev = t
        return est, dt

    def _attitude_and_motors(self, est, dt: float, thrust: float, roll_d: float, pitch_d: float,
                             yaw_ref) -> Command:
        """Attitude law and allocation; then b̂u_k for the coming period: the wrench the motors will produce,
        the attitude estimate at t_k."""
        att = est[3:]
        roll_h, pitch_h, yaw_h = att[0][0], att[1][0], att[2][0]
        tau = self.attitude.update(att, roll_d, pitch_d, yaw_ref, dt)
        omega, (t_a, tr_a, tp_a, ty_a) = self.allocator.allocate(thrust, tau[0], tau[1], tau[2])

        cr, sr = math.cos(roll_h), math.sin(roll_h)
        cp, sp = math.cos(pitch_h), math.sin(pitch_h)
        cy, sy = math.cos(yaw_h), math.sin(yaw_h)
        k = t_a / self._mass
        jx, jy, jz = self._inertia
        bu = (-k * (cr * sp * cy + sr * sy), -k * (cr * sp * sy - sr * cy), self._g - k * cr * cp,
              tr_a / jx, tp_a / jy, ty_a / jz)
        self._bu = bu

        z1, z2, z3 = zip(*est)
        laws = self._laws
        diag = ControllerDiagnostics(z1=(*z1[:5], wrap_pi(z1[5])), z2=z2, z3=z3, nominal_input=bu,
                                     sigma=tuple([ch.sigma for ch in laws]),
                                     gain_k1=tuple([ch.law.gain for ch in laws]),
                                     desired_roll_rad=roll_d, desired_pitch_rad=pitch_d)
        return Command(motor_speeds_rad_s=omega, thrust_n=thrust, torque_nm=tau, diagnostics=diag)


def make_controller(name: str, config: AutopilotConfig) -> CascadeController:
    """Build controller ``name`` (one of CONTROLLER_NAMES) from ``config``; unknown name → ConfigError."""
    if name not in CONTROLLER_NAMES:
        raise ConfigError(f"controller.name: unknown controller; choose one of {', '.join(CONTROLLER_NAMES)} "
                          f"(got {name!r})")
    dt = 1.0 / config.controller.rate_hz
    fx, am, ne = config.fxteso, config.asmc, config.neso
    z1_0 = tuple(fx.initial_position_ned_m) + tuple(fx.initial_euler_rad)
    if name == "neso-asmc":
        observers = [neso_for_channel(ne, i, dt, z1_0[i], fx.max_substeps) for i in range(6)]
        laws = [SuperTwistingLaw(ne.zeta3[i], AdaptiveGain(ne.zeta4[i], ne.mu[i], ne.zeta_min[i])) for i in range(6)]
    else:
        observers = [fxteso_for_channel(fx, i, dt, z1_0[i]) for i in range(6)]
        laws = [ASMCLaw(am.k2[i], AdaptiveGain(am.k_rate[i], am.mu[i], am.k_min[i])) for i in range(6)]
    compensate = name != "asmc-nodc"
    channels = [SlidingChannel(am.lam[i], laws[i], compensate) for i in range(6)]
    filters = (CommandFilter(am.command_filter_wn_rad_s, am.command_filter_zeta, dt),
               CommandFilter(am.command_filter_wn_rad_s, am.command_filter_zeta, dt))
    position = PositionLaw(config.vehicle, tuple(channels[:3]))
    attitude = AttitudeLaw(config.vehicle.inertia_kgm2, tuple(channels[3:]), filters)
    return CascadeController(name, config, observers, position, attitude, Allocator(config.vehicle))


__all__ = ["Controller", "CascadeController", "make_controller", "MAX_GAP_PERIODS"]
