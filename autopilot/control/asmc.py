"""Adaptive sliding mode laws: sliding surfaces (43), (50); auxiliary laws (46)/(83) with adaptive gains
(47)/(84); attitude law (45); position law (52)-(56) with the desired roll and pitch of the virtual controls.

Every channel (x, y, z, φ, θ, ψ) follows one first-principles law (docs/control.md, docs/decisions.md D4):
with the observer's ẑ1, ẑ2, ẑ3 and the reference r, ṙ, r̈,

    e = ẑ1 − r,  ė = ẑ2 − ṙ,  σ = λ e + ė                                  (43), (50)
    ν = −K1 sig^½(σ) − K2 σ             (46)   or   ν = −ζ1 sig^½(σ) − ∫ ζ2/2 sign(σ) dt   (83)
    a = r̈ − λ ė + ν − ξ̂3                                                   (45), (52)-(53), (56)

so that σ̇ = ν + ξ̃3 (eq 68). The attitude law is τ = J a; the position law turns (a_x, a_y, a_z) into the thrust
magnitude T (along −z_body) and the desired roll/pitch. Pure math, plain floats.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.mathutil import wrap_pi
from autopilot.config import VehicleModel
from autopilot.control.fxteso import sig_half, sign
from autopilot.control.state import Stateful



def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class AdaptiveGain(Stateful):
    """Eq 47 (and eq 84, the same law): K̇1 = k sign(|σ| − μ) while K1 > k_min, K̇1 = k_min at or below it.

    Euler-integrated with the control period; K1(0) = k_min and K1 never drops below k_min.
    """

    def __init__(self, rate: float, mu: float, k_min: float):
        self.rate, self.mu, self.k_min = float(rate), float(mu), float(k_min)
        self.value = self.k_min

    STATE = ("value",)

    def reset(self) -> None:
        self.value = self.k_min

    def _apply_state(self, state) -> None:
        """The carried-over gain, but never below this law's own k_min."""
        super()._apply_state(state)
        self.value = max(float(self.value), self.k_min)

    def step(self, sigma: float, dt: float) -> float:
        """Advance K1 by one period of ``dt`` s for the sliding variable ``sigma``; return the new K1."""
        k, k_min = self.value, self.k_min
        if k > k_min:
            k += dt * self.rate * sign(abs(sigma) - self.mu)
        else:
            k += dt * k_min
        k = self.value = k if k > k_min else k_min
        return k


class ASMCLaw(Stateful):
    """Auxiliary law eq 46: ν = −K1 sig^½(σ) − K2 σ, with K1 adapted by eq 47."""

    PARTS = ("k1",)

    def __init__(self, k2: float, gain: AdaptiveGain):
        self.k2 = float(k2)
        self.k1 = gain

    @property
    def gain(self) -> float:
        return self.k1.value

    def reset(self) -> None:
        self.k1.reset()

    def nu(self, sigma: float, dt: float) -> float:
        """ν for this period (uses the current K1, then advances K1 over ``dt``)."""
        out = -self.k1.value * sig_half(sigma) - self.k2 * sigma
        self.k1.step(sigma, dt)
        return out


class SuperTwistingLaw(Stateful):
    """Auxiliary law eq 83: ν = −ζ1 sig^½(σ) − ∫ (ζ2/2) sign(σ) dt, ζ2 = ζ3 ζ1, ζ1 adapted by eq 84."""

    STATE = ("integral",)
    PARTS = ("zeta1",)

    def __init__(self, zeta3: float, gain: AdaptiveGain):
        self.zeta3 = float(zeta3)
        self.zeta1 = gain
        self.integral = 0.0

    @property
    def gain(self) -> float:
        return self.zeta1.value

    def reset(self) -> None:
        self.zeta1.reset()
        self.integral = 0.0

    def nu(self, sigma: float, dt: float) -> float:
        z1 = self.zeta1.value
        out = -z1 * sig_half(sigma) + self.integral
        self.integral -= dt * 0.5 * self.zeta3 * z1 * sign(sigma)
        self.zeta1.step(sigma, dt)
        return out


class SlidingChannel(Stateful):
    """One channel's sliding surface and commanded acceleration a = r̈ − λ ė + ν − ξ̂3 (``compensate``)."""

    STATE = ("sigma",)
    PARTS = ("law",)

    def __init__(self, lam: float, law: ASMCLaw | SuperTwistingLaw, compensate: bool = True):
        self.lam = float(lam)
        self.law = law
        self.compensate = bool(compensate)
        self.sigma = 0.0

    def reset(self) -> None:
        self.law.reset()
        self.sigma = 0.0

    def acceleration(self, e: float, e_dot: float, r_ddot: float, xi3: float, dt: float) -> float:
        lam = self.lam
        sigma = lam * e + e_dot
        self.sigma = sigma
        a = r_ddot - lam * e_dot + self.law.nu(sigma, dt)
        return a - xi3 if self.compensate else a


def _expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: Taylor series after scaling, then squaring (no SciPy import,
    which would cost the autopilot ~0.2 s of start-up for this one 4×4)."""
    norm = float(np.abs(a).sum(axis=0).max())
    squarings = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.0 else 0
    scaled = a / 2.0**squarings
    term = result = np.eye(len(a))
    for k in range(1, 20):  # ‖scaled‖ ≤ 1/2: the remainder is below 1e-22
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


class CommandFilter(Stateful):
    """Second-order command filter r'' = ωn² (u − r) − 2 ζ ωn r', discretised exactly for an input
    interpolated linearly between samples (first-order hold, so r̈ has no jumps at the samples).

    Gives the desired roll/pitch of the position loop and the derivatives the attitude law (45) needs but
    the asin of eqs 54-55 does not provide analytically.
    """

    STATE = ("r", "r_dot", "_u_prev")

    def __init__(self, wn_rad_s: float, zeta: float, dt: float):
        self.wn, self.zeta = float(wn_rad_s), float(zeta)
        self._set_dt(dt)
        self.reset()

    def _set_dt(self, dt: float) -> None:
        wn, z = self.wn, self.zeta
        m = np.zeros((4, 4))  # states r, ṙ, u, u̇ (u̇ held over the period)
        m[0, 1] = 1.0
        m[1, 0], m[1, 1], m[1, 2] = -wn * wn, -2.0 * z * wn, wn * wn
        m[2, 3] = 1.0
        e = _expm(m * dt)
        self._coef = tuple(float(v) for v in (e[0, 0], e[0, 1], e[0, 2], e[0, 3], e[1, 0], e[1, 1], e[1, 2], e[1, 3]))
        self._dt = dt

    def reset(self, value: float = 0.0) -> None:
        self.r, self.r_dot = float(value), 0.0
        self._u_prev: float | None = None

    @classmethod
    def over_lanes(cls, filters) -> "CommandFilter":
        """One filter that advances many at once (the batch engine's lanes, autopilot/control/batch.py): its
        coefficients and state become arrays shaped like ``filters``, a nested sequence of filters at one period,
        and :meth:`update` -- plain arithmetic -- then takes and returns arrays of that shape."""
        grid = np.array(filters, dtype=object)
        flat = grid.ravel().tolist()
        if len({f._dt for f in flat}) > 1:
            raise ValueError("filters: must share one period")
        out = cls.__new__(cls)
        out.wn, out.zeta, out.r, out.r_dot = (np.array([getattr(f, n) for f in flat]).reshape(grid.shape)
                                              for n in ("wn", "zeta", "r", "r_dot"))
        out._coef = tuple(np.array(c).reshape(grid.shape) for c in zip(*(f._coef for f in flat)))
        out._dt, out._u_prev = flat[0]._dt, None
        return out

    def keep(self, lanes) -> None:
        """Of a filter :meth:`over_lanes`, keep the lanes ``lanes`` (indices into the last axis)."""
        self.wn, self.zeta, self.r, self.r_dot = (a[..., lanes] for a in (self.wn, self.zeta, self.r, self.r_dot))
        self._coef = tuple(c[..., lanes] for c in self._coef)
        if self._u_prev is not None:
            self._u_prev = self._u_prev[..., lanes]

    def update(self, u: float, dt: float) -> tuple[float, float, float]:
        """Advance over ``dt`` s to the new input sample ``u``; return (r, ṙ, r̈) at the end."""
        if abs(dt - self._dt) > 1e-9 * self._dt:
            self._set_dt(dt)
        u0 = u if self._u_prev is None else self._u_prev
        self._u_prev = u
        slope = (u - u0) / dt
        a00, a01, a02, a03, a10, a11, a12, a13 = self._coef
        r, rd = self.r, self.r_dot
        r, rd = (a00 * r + a01 * rd + a02 * u0 + a03 * slope, a10 * r + a11 * rd + a12 * u0 + a13 * slope)
        self.r, self.r_dot = r, rd
        return r, rd, self.wn * (self.wn * (u - r) - 2.0 * self.zeta * rd)


class PositionLaw(Stateful):
    """Eqs 52-56 (re-derived for T ≥ 0 and the standard rotation, docs/decisions.md D1, D2, D4, D7).

    Nominal model: ẍ = −(T/m_u)(cφ sθ cψ + sφ sψ) + ξ3x, ÿ = −(T/m_u)(cφ sθ sψ − sφ cψ) + ξ3y,
    z̈ = g − (T/m_u) cφ cθ + ξ3z. With the channel accelerations a = (a_x, a_y, a_z):
    T = m_u (g − a_z)/(cφ̂ cθ̂) clamped to [T_min, T_max];
    φ_d = asin((m_u/T)(cψ a_y − sψ a_x)),  θ_d = asin(−(m_u/T)(cψ a_x + sψ a_y)/cφ_d), ψ = ψ̂.
    """

    #: Smallest cφ̂ cθ̂ used in eq 56 (guards the division at extreme estimated tilt).
    MIN_TILT_COS = 0.1
    STATE = ("roll_d", "pitch_d")
    PARTS = ("channels",)

    def __init__(self, vehicle: VehicleModel, channels: tuple[SlidingChannel, SlidingChannel, SlidingChannel]):
        self.mass = float(vehicle.mass_kg)
        self.g = float(vehicle.gravity_mps2)
        self.t_min, self.t_max = float(vehicle.thrust_min_n), float(vehicle.thrust_max_n)
        self.max_tilt = float(vehicle.max_tilt_rad)
        self.t_hold = 0.01 * self.mass * self.g  # below this thrust the tilt cannot steer: hold φ_d, θ_d
        self.channels = channels
        self.reset()

    def reset(self) -> None:
        for ch in self.channels:
            ch.reset()
        self.roll_d = 0.0
        self.pitch_d = 0.0

    def update(self, est, ref, attitude: tuple[float, float, float], dt: float) -> tuple[float, float, float]:
        """``est``: ((ẑ1, ẑ2, ẑ3) for x, y, z); ``ref``: ((r, ṙ, r̈) for x, y, z); ``attitude``: (φ̂, θ̂, ψ̂).

        Return (T N, φ_d rad, θ_d rad).
        """
        (x1, x2, x3), (y1, y2, y3), (z1, z2, z3) = est
        (rx, rvx, rax), (ry, rvy, ray), (rz, rvz, raz) = ref
        cx, cy, cz = self.channels
        ax = cx.acceleration(x1 - rx, x2 - rvx, rax, x3, dt)
        ay = cy.acceleration(y1 - ry, y2 - rvy, ray, y3, dt)
        az = cz.acceleration(z1 - rz, z2 - rvz, raz, z3, dt)
        roll, pitch, yaw = attitude
        tilt_cos = math.cos(roll) * math.cos(pitch)
        if tilt_cos < self.MIN_TILT_COS:
            tilt_cos = self.MIN_TILT_COS
        thrust = _clamp(self.mass * (self.g - az) / tilt_cos, self.t_min, self.t_max)
        if thrust > self.t_hold:
            k = self.mass / thrust
            c_yaw, s_yaw = math.cos(yaw), math.sin(yaw)
            lim = self.max_tilt
            roll_d = _clamp(math.asin(_clamp(k * (c_yaw * ay - s_yaw * ax), -1.0, 1.0)), -lim, lim)
            pitch_d = math.asin(_clamp(-k * (c_yaw * ax + s_yaw * ay) / math.cos(roll_d), -1.0, 1.0))
            self.roll_d, self.pitch_d = roll_d, _clamp(pitch_d, -lim, lim)
        return thrust, self.roll_d, self.pitch_d


class AttitudeLaw(Stateful):
    """Eq 45: τ = J (r̈ − λ ė + ν − ξ̂3) per axis, with φ_d, θ_d through command filters and the yaw reference
    (ψ_d, ψ̇_d, ψ̈_d) from the trajectory; the yaw error is wrapped to (−π, π]."""

    STATE = ("reference",)
    PARTS = ("channels", "filters")

    def __init__(self, inertia_kgm2: tuple[float, float, float],
                 channels: tuple[SlidingChannel, SlidingChannel, SlidingChannel],
                 filters: tuple[CommandFilter, CommandFilter]):
        self.inertia = tuple(float(j) for j in inertia_kgm2)
        self.channels = channels
        self.filters = filters
        self.reset()

    def reset(self) -> None:
        for ch in self.channels:
            ch.reset()
        for f in self.filters:
            f.reset()
        self.reference = ((0.0, 0.0, 0.0),) * 3

    def update(self, est, roll_d: float, pitch_d: float, yaw_ref: tuple[float, float, float],
               dt: float) -> tuple[float, float, float]:
        """``est``: ((ẑ1, ẑ2, ẑ3) for φ, θ, ψ); returns (τφ, τθ, τψ) N m."""
        roll_ref, pitch_ref = self.filters[0].update(roll_d, dt), self.filters[1].update(pitch_d, dt)
        self.reference = (roll_ref, pitch_ref, yaw_ref)
        (phi1, phi2, phi3), (theta1, theta2, theta3), (psi1, psi2, psi3) = est  # (ẑ1, ẑ2, ẑ3) per axis
        (phi_r, phi_rd, phi_rdd), (theta_r, theta_rd, theta_rdd), (psi_r, psi_rd, psi_rdd) = self.reference
        c_roll, c_pitch, c_yaw = self.channels
        jx, jy, jz = self.inertia
        return (jx * c_roll.acceleration(phi1 - phi_r, phi2 - phi_rd, phi_rdd, phi3, dt),
                jy * c_pitch.acceleration(theta1 - theta_r, theta2 - theta_rd, theta_rdd, theta3, dt),
                jz * c_yaw.acceleration(wrap_pi(psi1 - psi_r), psi2 - psi_rd, psi_rdd, psi3, dt))

    @property
    def sigmas(self) -> tuple[float, float, float]:
        return tuple(ch.sigma for ch in self.channels)


__all__ = ["wrap_pi", "AdaptiveGain", "ASMCLaw", "SuperTwistingLaw", "SlidingChannel", "CommandFilter",
           "PositionLaw", "AttitudeLaw"]
