"""N controllers in one pass: observers, ASMC laws and allocation of :mod:`controllers` on numpy arrays.

Layout (:mod:`sitl_common.lanes`): one lane per flight on the last axis; per-channel quantities are ``(6, N)``
arrays in :data:`~autopilot.control.types.CHANNELS` order. Each lane starts from the scalar controller
:func:`~autopilot.control.controllers.make_controller` builds from its own :class:`AutopilotConfig` (the one
definition of every derived constant: observer bandwidths, command-filter coefficients, limits; read from those
objects, this package's siblings, at construction), and every step
below does the scalar code's arithmetic in the scalar code's order, so a lane gives the scalar controller's floats
bit for bit (transcendental functions from :mod:`sitl_common.libm`). Branches become masks; FxtESO's adaptive
sub-stepping (docs/control.md) runs on the lanes that need it only, each with its own sub-step count.

One batch flies one controller kind (``fxteso-asmc``, ``asmc-nodc`` or ``neso-asmc``); gains, nominal model and
limits may differ per lane. Pure math: no I/O, no clocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from autopilot.config import AutopilotConfig
from autopilot.control.asmc import ASMCLaw, CommandFilter, PositionLaw
from autopilot.control.controllers import CascadeController, make_controller
from autopilot.control.fxteso import ERROR_LIMIT, SUBSTEP_RHO, FxtESO
from autopilot.control.neso import NESO
from sitl_common import libm
from sitl_common.lanes import Lanes, stack

_TWO_PI = 2.0 * math.pi


def _channels(controllers: Sequence[CascadeController], get) -> np.ndarray:
    """(6, N) array of ``get(item)`` over each lane's six per-channel items (observers or sliding channels)."""
    return np.array([[float(get(item)) for item in row] for row in controllers], dtype=float).T.copy()


def wrap_pi(angle_rad: np.ndarray) -> np.ndarray:
    """:func:`autopilot.control.asmc.wrap_pi` per element: wrap to (-pi, pi]."""
    a = np.fmod(angle_rad + math.pi, _TWO_PI)
    return np.where(a <= 0.0, a + _TWO_PI, a) - math.pi


def sig_half(x: np.ndarray) -> np.ndarray:
    """sig^½(x) = sqrt(|x|) sign(x) (eqs 46, 83), as :func:`fxteso.sig_half`."""
    return np.copysign(np.sqrt(np.abs(x)), x)


def clamp(x, lo, hi):
    """``lo if x < lo else (hi if x > hi else x)`` per element (NaN passes, as in the scalar ``_clamp``)."""
    return np.minimum(np.maximum(x, lo), hi)


# --- observers (eq 39, eqs 79-82) -----------------------------------------------------------------------------


class BatchObserver(Lanes):
    """Six channels x N lanes of :class:`~autopilot.control.fxteso.ExtendedStateObserver`: the shared
    discretisation (predict the chain exactly with ẑ3 + b̂u held, correct with the interpolated measurement),
    one sub-step per period where the local bandwidth allows it, adaptive sub-steps elsewhere.

    Subclasses give :meth:`injection` and :meth:`bandwidth` on parameter arrays ``p`` of the same shape as the
    error (the whole (6, N) bank, or the flat lanes being sub-stepped).
    """

    _LANES = ("z1", "z2", "z3", "y_prev", "params")
    PARAMS: tuple[str, ...] = ()

    def __init__(self, observers: Sequence[Sequence]):
        self.dt = float(observers[0][0].dt)
        self.z1, self.z2, self.z3 = (_channels(observers, lambda o, i=i: o.state[i]) for i in range(3))
        self.params = {name: _channels(observers, lambda o, n=name: getattr(o, n))
                       for name in self.PARAMS + ("max_substeps",)}
        self.y_prev = np.zeros_like(self.z1)
        self.substeps = 0  # total sub-steps over all lanes in the last update (diagnostics)

    def begin(self, y: np.ndarray) -> None:
        """Record the first samples without integrating: at t_0 the estimate is the initial condition."""
        self.y_prev = y

    def injection(self, e: np.ndarray, p: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def bandwidth(self, e: np.ndarray, p: dict) -> np.ndarray:
        raise NotImplementedError

    def _substep(self, z1, z2, z3, d, bu, y_end, p):
        """One sub-step of ``d`` s: predict exactly for the chain with ẑ3 + b̂u held, then correct with the
        innovation against ``y_end``."""
        w = z3 + bu
        z1 = z1 + d * (z2 + 0.5 * d * w)
        z2 = z2 + d * w
        e = y_end - z1
        g1, g2, g3 = self.injection(np.fmin(np.fmax(e, -ERROR_LIMIT), ERROR_LIMIT), p)
        return z1 + d * g1, z2 + d * g2, z3 + d * g3

    def update(self, y: np.ndarray, bu: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate one period of ``h`` s with ``bu`` held, ending at the samples ``y`` (6, N); (ẑ1, ẑ2, ẑ3)."""
        y_prev, self.y_prev = self.y_prev, y
        p = self.params
        e = y_prev - self.z1
        e = np.fmin(np.fmax(e, -ERROR_LIMIT), ERROR_LIMIT)  # (only |e| matters to the bandwidth)
        multi = (p["max_substeps"] > 1.0) & (SUBSTEP_RHO < h * self.bandwidth(e, p))
        z = self._substep(self.z1, self.z2, self.z3, h, bu, y, p)
        self.substeps = z[0].size
        if multi.any():
            z = self._substeps(np.flatnonzero(multi), y_prev, y, bu, h, z)
        self.z1, self.z2, self.z3 = z
        return z

    def _substeps(self, lanes, y_prev, y, bu, h, z):
        """:meth:`ExtendedStateObserver._substeps` on the flat channel-lanes ``lanes``, each with its own count;
        iterates until the last of them has covered the period."""
        p = {k: v.ravel()[lanes] for k, v in self.params.items()}
        yp = y_prev.ravel()[lanes]
        dy = y.ravel()[lanes] - yp
        b = bu.ravel()[lanes]
        s1, s2, s3 = (self.z1.ravel()[lanes], self.z2.ravel()[lanes], self.z3.ravel()[lanes])
        done = np.zeros(lanes.size)
        n = np.zeros(lanes.size)
        active = np.arange(lanes.size)
        while active.size:
            pa = {k: v[active] for k, v in p.items()}
            d_done = done[active]
            rest = h - d_done
            left = pa["max_substeps"] - n[active]
            e = yp[active] + dy[active] * (d_done / h) - s1[active]
            d = SUBSTEP_RHO / self.bandwidth(np.fmin(np.fmax(e, -ERROR_LIMIT), ERROR_LIMIT), pa)
            with np.errstate(divide="ignore", invalid="ignore"):
                d = np.where(left <= 1.0, rest, np.where(d >= rest, rest, np.maximum(d, rest / left)))
            d_done = np.where(d == rest, h, d_done + d)
            s1[active], s2[active], s3[active] = self._substep(s1[active], s2[active], s3[active], d, b[active],
                                                               yp[active] + dy[active] * (d_done / h), pa)
            done[active] = d_done
            n[active] += 1.0
            active = active[d_done < h]
        self.substeps += int(n.sum()) - lanes.size
        out = []
        for full, sub in zip(z, (s1, s2, s3)):
            full = full.copy()
            full.ravel()[lanes] = sub
            out.append(full)
        return tuple(out)


class BatchFxtESO(BatchObserver):
    """Eq 39 on six channels x N lanes, as :class:`~autopilot.control.fxteso.FxtESO`."""

    PARAMS = ("k1", "k2", "k3", "e1", "e2", "e3", "a1", "a2", "a3", "b1", "b2", "b3", "chi", "_w_kappa", "_w_eps")

    def injection(self, e, p):
        """κ_i sig^α_i(e) + ε_i sig^β_i(e) (+ χ sign(e) for ẑ3), eq 39."""
        m, s = np.abs(e), np.sign(e)
        pw = libm.pow
        return (s * (p["k1"] * pw(m, p["a1"]) + p["e1"] * pw(m, p["b1"])),
                s * (p["k2"] * pw(m, p["a2"]) + p["e2"] * pw(m, p["b2"])),
                s * (p["k3"] * pw(m, p["a3"]) + p["e3"] * pw(m, p["b3"]) + p["chi"]))

    def bandwidth(self, e, p):
        """ω_κ + ω_ε max(|e|, 1)^(β1 − 1) (pow only where |e| > 1: 1^x = 1 exactly)."""
        m = np.maximum(np.abs(e), 1.0)
        scale = np.ones_like(m)
        big = m != 1.0
        if big.any():
            scale[big] = libm.pow(m[big], p["b1"][big] - 1.0)
        return p["_w_kappa"] + p["_w_eps"] * scale


class BatchNESO(BatchObserver):
    """Eqs 79-82 on six channels x N lanes, as :class:`~autopilot.control.neso.NESO`."""

    PARAMS = ("q1", "q2", "q3", "power", "delta", "_linear_slope", "_w")

    def injection(self, e, p):
        """Q_i fal(e), fal of eq 82 with the power l above Λ."""
        f = e * p["_linear_slope"]
        outside = ~((e >= -p["delta"]) & (e <= p["delta"]))
        if outside.any():
            eo = e[outside]
            f[outside] = np.sign(eo) * libm.pow(np.abs(eo), p["power"][outside])
        return p["q1"] * f, p["q2"] * f, p["q3"] * f

    def bandwidth(self, e, p):
        return p["_w"]


# --- sliding mode laws (eqs 43-56, 83-84) ---------------------------------------------------------------------


class BatchSlidingLaws(Lanes):
    """Six :class:`~autopilot.control.asmc.SlidingChannel` x N lanes with their auxiliary laws: eq 46 with the
    adaptive gain eq 47 (ASMC), or the super-twisting eq 83 with eq 84."""

    _LANES = ("lam", "k2", "zeta3", "rate", "mu", "k_min", "gain", "integral", "sigma")

    def __init__(self, controllers: Sequence[CascadeController]):
        chans = [c.position.channels + c.attitude.channels for c in controllers]
        self.twisting = not isinstance(chans[0][0].law, ASMCLaw)
        self.compensate = bool(chans[0][0].compensate)
        adaptive = [[ch.law.k1 if isinstance(ch.law, ASMCLaw) else ch.law.zeta1 for ch in row] for row in chans]
        self.lam = _channels(chans, lambda ch: ch.lam)
        self.k2 = _channels(chans, lambda ch: getattr(ch.law, "k2", 0.0))
        self.zeta3 = _channels(chans, lambda ch: getattr(ch.law, "zeta3", 0.0))
        self.rate, self.mu, self.k_min, self.gain = (_channels(adaptive, lambda g, n=n: getattr(g, n))
                                                     for n in ("rate", "mu", "k_min", "value"))
        self.integral = _channels(chans, lambda ch: getattr(ch.law, "integral", 0.0))
        self.sigma = np.zeros_like(self.lam)

    def acceleration(self, rows: slice, e, e_dot, r_ddot, xi3, dt: float) -> np.ndarray:
        """a = r̈ − λ ė + ν − ξ̂3 for the channels ``rows`` (σ = λ e + ė, eqs 43, 50; ν of eq 46 or 83)."""
        lam = self.lam[rows]
        sigma = lam * e + e_dot
        self.sigma[rows] = sigma
        a = r_ddot - lam * e_dot + self._nu(rows, sigma, dt)
        return a - xi3 if self.compensate else a

    def _nu(self, rows: slice, sigma, dt: float):
        gain = self.gain[rows]
        if self.twisting:  # eq 83: ν = −ζ1 sig^½(σ) + ∫ −(ζ2/2) sign(σ) dt, ζ2 = ζ3 ζ1
            out = -gain * sig_half(sigma) + self.integral[rows]
            self.integral[rows] = self.integral[rows] - dt * 0.5 * self.zeta3[rows] * gain * np.sign(sigma)
        else:  # eq 46: ν = −K1 sig^½(σ) − K2 σ
            out = -gain * sig_half(sigma) - self.k2[rows] * sigma
        self.gain[rows] = self._adapt(gain, rows, sigma, dt)
        return out

    def _adapt(self, k, rows: slice, sigma, dt: float):
        """Eq 47 / 84: K̇1 = k sign(|σ| − μ) while K1 > k_min, K̇1 = k_min at or below it; K1 >= k_min."""
        k_min = self.k_min[rows]
        k = np.where(k > k_min, k + dt * self.rate[rows] * np.sign(np.abs(sigma) - self.mu[rows]), k + dt * k_min)
        return np.fmax(k, k_min)


# --- allocation (eqs 13-15 inverted) --------------------------------------------------------------------------


def _max_scale(base, part, w_max):
    """Largest s in [0, 1] with 0 <= base_i + s part_i <= w_max for all four motors, per lane (base feasible)."""
    s = np.ones_like(w_max)
    for b, p in zip(base, part):
        with np.errstate(divide="ignore", invalid="ignore"):
            room = w_max - b
            s = np.where((p > 0.0) & (room < s * p), np.maximum(room, 0.0) / p, s)
            s = np.where((p < 0.0) & (b < -s * p), np.maximum(b, 0.0) / -p, s)
    return s


def allocate(thrust_n, tau_roll, tau_pitch, tau_yaw, c_t, c_tau, arm, w_max):
    """:meth:`~autopilot.control.allocation.Allocator.allocate` per lane: ((Ω1..Ω4), (T, τφ, τθ, τψ) achieved)."""
    a = np.minimum(np.maximum(thrust_n / c_t, 0.0), 4.0 * w_max) * 0.25
    k_rp = 0.25 / (arm * c_t)
    b, c = tau_roll * k_rp, tau_pitch * k_rp
    d = tau_yaw * 0.25 / c_tau
    rp = (b + c, -b + c, -b - c, b - c)
    yaw = (-d, d, -d, d)
    w = [a + rp[i] + yaw[i] for i in range(4)]
    over = (np.minimum(np.minimum(w[0], w[1]), np.minimum(w[2], w[3])) < 0.0) | \
        (np.maximum(np.maximum(w[0], w[1]), np.maximum(w[2], w[3])) > w_max)
    if over.any():  # saturated lanes: keep thrust, sacrifice yaw first, then scale roll/pitch (yaw off)
        base = [a + rp[i] for i in range(4)]
        feasible = (np.minimum(np.minimum(base[0], base[1]), np.minimum(base[2], base[3])) >= 0.0) & \
            (np.maximum(np.maximum(base[0], base[1]), np.maximum(base[2], base[3])) <= w_max)
        s_yaw = _max_scale(base, yaw, w_max)
        s_rp = _max_scale((a, a, a, a), rp, w_max)
        for i in range(4):
            fixed = np.where(feasible, base[i] + s_yaw * yaw[i], a + s_rp * rp[i])
            fixed = np.minimum(np.maximum(fixed, 0.0), w_max)  # round-off guard
            w[i] = np.where(over, fixed, w[i])
    w1, w2, w3, w4 = w
    omega = (np.sqrt(w1), np.sqrt(w2), np.sqrt(w3), np.sqrt(w4))
    wrench = (c_t * (w1 + w2 + w3 + w4), arm * c_t * (w1 - w2 - w3 + w4), arm * c_t * (w1 + w2 - w3 - w4),
              c_tau * (-w1 + w2 - w3 + w4))
    return omega, wrench


# --- the cascade ----------------------------------------------------------------------------------------------


@dataclass
class BatchCommand:
    """:class:`~autopilot.control.types.Command` and its diagnostics for N lanes."""

    motor_speeds_rad_s: np.ndarray  # (4, N)
    thrust_n: np.ndarray  # (N,)
    torque_nm: np.ndarray  # (3, N)
    z1: np.ndarray  # (6, N) observer estimates of the outputs (yaw wrapped to (-pi, pi])
    z3: np.ndarray  # (6, N) total-disturbance estimates
    nominal_input: np.ndarray  # (6, N) b̂u_k fed to the observers for the coming period
    sigma: np.ndarray  # (6, N) sliding variables
    gain_k1: np.ndarray  # (6, N) adaptive gains K1 / ζ1
    desired_roll_rad: np.ndarray  # (N,)
    desired_pitch_rad: np.ndarray  # (N,)


class BatchController(Lanes):
    """N :class:`~autopilot.control.controllers.CascadeController` of one kind: observers → position law →
    command filters → attitude law → allocation, one :meth:`update` per control tick for every lane."""

    _LANES = ("observers", "laws", "filters", "vehicle", "yaw_unwrapped", "bu", "roll_d", "pitch_d")

    def __init__(self, configs: Sequence[AutopilotConfig]):
        if not configs:
            raise ValueError("configs: need at least one autopilot configuration")
        names = {c.controller.name for c in configs}
        rates = {c.controller.rate_hz for c in configs}
        if len(names) > 1 or len(rates) > 1:
            raise ValueError(f"controller.name, controller.rate_hz: one batch flies one controller at one rate "
                             f"(got {sorted(names)}, {sorted(rates)})")
        self.name = configs[0].controller.name
        built: dict = {}  # flights of a batch mostly share their controller config (seeds live in the plant's)
        ctrls = [self._scalar(c, built) for c in configs]
        self.dt = ctrls[0].dt
        self.observers = (BatchNESO if isinstance(ctrls[0].observers[0], NESO) else BatchFxtESO)(
            [c.observers for c in ctrls])
        assert all(isinstance(o, (FxtESO, NESO)) for o in ctrls[0].observers)
        self.laws = BatchSlidingLaws(ctrls)
        # the roll and pitch command filters of every lane, rows 0 and 1 of (2, N) arrays
        self.filters = CommandFilter.over_lanes([[c.attitude.filters[i] for c in ctrls] for i in (0, 1)])
        pos, alloc = [c.position for c in ctrls], [c.allocator for c in ctrls]
        self.vehicle = {
            "mass": stack([p.mass for p in pos]), "g": stack([p.g for p in pos]),
            "t_min": stack([p.t_min for p in pos]), "t_max": stack([p.t_max for p in pos]),
            "max_tilt": stack([p.max_tilt for p in pos]), "t_hold": stack([p.t_hold for p in pos]),
            "inertia": np.array([c.attitude.inertia for c in ctrls]).T.copy(),  # (3, N)
            "c_t": stack([a.c_t for a in alloc]), "c_tau": stack([a.c_tau for a in alloc]),
            "arm": stack([a.arm for a in alloc]), "w_max": stack([a.w_max for a in alloc]),
        }
        n = len(ctrls)
        self.yaw_unwrapped = np.zeros(n)
        self.bu = np.zeros((6, n))
        self.roll_d, self.pitch_d = np.zeros(n), np.zeros(n)
        self._started = False

    @staticmethod
    def _scalar(config: AutopilotConfig, built: dict) -> CascadeController:
        """A fresh scalar controller for ``config`` (only read: its constants and initial state), one per
        distinct control configuration in ``built``."""
        key = (config.controller, config.fxteso, config.asmc, config.neso, config.vehicle)
        if key not in built:
            built[key] = make_controller(config.controller.name, config)
        return built[key]

    def update(self, position: Sequence[np.ndarray], euler: Sequence[np.ndarray], ref_position, ref_velocity,
               ref_acceleration, yaw_ref) -> BatchCommand:
        """One tick for every lane: measured position (3 rows) and Euler angles (3 rows), the reference
        position/velocity/acceleration (3 rows each, or (3,) shared) and (ψ_d, ψ̇_d, ψ̈_d)."""
        obs, laws, v = self.observers, self.laws, self.vehicle
        dt = self.dt
        roll, pitch, yaw = euler
        if not self._started:
            self._started = True
            z_yaw = obs.z1[5]
            self.yaw_unwrapped = z_yaw + wrap_pi(yaw - z_yaw)
            y = np.stack([position[0], position[1], position[2], roll, pitch, self.yaw_unwrapped])
            obs.begin(y)
            z1, z2, z3 = obs.z1, obs.z2, obs.z3
        else:
            self.yaw_unwrapped = self.yaw_unwrapped + wrap_pi(yaw - self.yaw_unwrapped)
            y = np.stack([position[0], position[1], position[2], roll, pitch, self.yaw_unwrapped])
            z1, z2, z3 = obs.update(y, self.bu, dt)

        # position law, eqs 52-56
        rp = np.asarray(ref_position, dtype=float).reshape(3, -1)
        rv = np.asarray(ref_velocity, dtype=float).reshape(3, -1)
        ra = np.asarray(ref_acceleration, dtype=float).reshape(3, -1)
        ax, ay, az = laws.acceleration(slice(0, 3), z1[:3] - rp, z2[:3] - rv, ra, z3[:3], dt)
        roll_h, pitch_h, yaw_h = z1[3], z1[4], z1[5]
        cr, sr = libm.cos(roll_h), libm.sin(roll_h)  # shared by eq 56 and b̂u below
        cp, sp = libm.cos(pitch_h), libm.sin(pitch_h)
        cy, sy = libm.cos(yaw_h), libm.sin(yaw_h)
        thrust, roll_d, pitch_d = self._position_law(ax, ay, az, cr * cp, cy, sy)

        # command filters and attitude law, eq 45
        (phi_r, theta_r), (phi_rd, theta_rd), (phi_rdd, theta_rdd) = self.filters.update(np.stack([roll_d, pitch_d]),
                                                                                          dt)
        psi_r, psi_rd, psi_rdd = (np.broadcast_to(np.asarray(x, dtype=float), roll.shape) for x in yaw_ref)
        e = np.stack([z1[3] - phi_r, z1[4] - theta_r, wrap_pi(z1[5] - psi_r)])
        e_dot = np.stack([z2[3] - phi_rd, z2[4] - theta_rd, z2[5] - psi_rd])
        a_att = laws.acceleration(slice(3, 6), e, e_dot, np.stack([phi_rdd, theta_rdd, psi_rdd]), z3[3:], dt)
        tau = v["inertia"] * a_att

        omega, (t_a, tr_a, tp_a, ty_a) = allocate(thrust, tau[0], tau[1], tau[2], v["c_t"], v["c_tau"], v["arm"],
                                                  v["w_max"])

        # b̂u_k for the coming period: the wrench the motors will produce, the attitude estimate at t_k
        k = t_a / v["mass"]  # the vehicle model's m_u, g and J, as the position and attitude laws'
        jx, jy, jz = v["inertia"]
        self.bu = np.stack([-k * (cr * sp * cy + sr * sy), -k * (cr * sp * sy - sr * cy), v["g"] - k * cr * cp,
                            tr_a / jx, tp_a / jy, ty_a / jz])
        z1_out = z1.copy()
        z1_out[5] = wrap_pi(z1[5])
        return BatchCommand(motor_speeds_rad_s=np.stack(omega), thrust_n=thrust, torque_nm=tau, z1=z1_out, z3=z3,
                            nominal_input=self.bu, sigma=laws.sigma.copy(), gain_k1=laws.gain.copy(),
                            desired_roll_rad=roll_d, desired_pitch_rad=pitch_d)

    def _position_law(self, ax, ay, az, tilt_cos, c_yaw, s_yaw):
        """:meth:`PositionLaw.update` after the channel accelerations: T (eq 56), φ_d, θ_d (eqs 54-55), from
        cos φ̂ cos θ̂ and cos ψ̂, sin ψ̂."""
        v = self.vehicle
        mass = v["mass"]
        tilt_cos = np.maximum(tilt_cos, PositionLaw.MIN_TILT_COS)
        thrust = clamp(mass * (v["g"] - az) / tilt_cos, v["t_min"], v["t_max"])
        steer = thrust > v["t_hold"]  # below this thrust the tilt cannot steer: hold φ_d, θ_d
        k = mass / np.where(steer, thrust, 1.0)
        lim = v["max_tilt"]
        roll_d = clamp(libm.asin(clamp(k * (c_yaw * ay - s_yaw * ax), -1.0, 1.0)), -lim, lim)
        pitch_d = libm.asin(clamp(-k * (c_yaw * ax + s_yaw * ay) / libm.cos(roll_d), -1.0, 1.0))
        self.roll_d = np.where(steer, roll_d, self.roll_d)
        self.pitch_d = np.where(steer, clamp(pitch_d, -lim, lim), self.pitch_d)
        return thrust, self.roll_d, self.pitch_d


__all__ = ["BatchController", "BatchCommand", "BatchObserver", "BatchFxtESO", "BatchNESO", "BatchSlidingLaws",
           "allocate", "wrap_pi", "sig_half", "clamp"]
