"""N plants in one pass: the scalar plant's equations on numpy arrays, one lane per flight (pure math, no I/O).

Every per-flight quantity is a ``(N,)`` array and every vector a tuple of them (component-major), so the shared
equations of :mod:`sitl_plant.airframe` -- the derivative of eqs 7-15 and 22, :func:`rk4_step`,
:func:`rotor_wrench`, :func:`held_accelerations`, :func:`drag_force` -- run unchanged on all lanes at once and give
the scalar plant's floats bit for bit (transcendental functions come from :mod:`sitl_common.libm`, which matches
:mod:`math` exactly). What the scalar code does with ``if`` (ground contact, motor saturation, the wind's floors,
the turbulence coefficient cache) is done here with masks.

Each lane starts from a scalar :class:`~sitl_plant.plant.Plant` built from its own :class:`PlantConfig`
(validation, initial state, the ``SeedSequence(seed).spawn(2)`` streams, the turbulence's initial draw), so both
engines start from the same floats and continue the same random streams; per-flight parameters (mass, drag,
motor lag, W20, mean wind, noise...) are arrays. Lanes must share the rates (``sim.control_rate_hz``,
``sim.plant_rate_hz``). :meth:`BatchPlant.keep` drops lanes (a frozen flight costs nothing afterwards).

The sensors are the ones the controller reads: the paper's noisy position and attitude (each tick still consumes
the scalar :class:`~sitl_plant.sensors.Sensors`' whole row of normals, so the stream stays aligned).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sitl_common import libm
from sitl_common.lanes import Lanes, stack
from sitl_plant.airframe import (GROUND_Z_M, AirframeConstants, drag_force, held_accelerations, make_derivative,
                                 rk4_step)
from sitl_plant.config import PlantConfig
from sitl_plant.plant import Plant
from sitl_plant.sensors import _ATT, _POS, _ROW
from sitl_plant.wind import _FILTERS_UV, _FILTERS_W, _LOG_GRID, MAX_ALTITUDE_M, discrete_coefficients, modal_step

Rows = tuple[np.ndarray, ...]  # one (N,) array per vector component

_TWO_PI = 2.0 * math.pi
_KEY_LIMIT = int(746 * _LOG_GRID)
_CHUNK = 64  # ticks of normals drawn per flight at a time (the streams do not depend on the chunking)


def _select(mask: np.ndarray, a: Rows, b: Rows) -> Rows:
    """Per lane: ``a`` where ``mask``, else ``b``."""
    return tuple(np.where(mask, x, y) for x, y in zip(a, b))


# --- attitude helpers (vectorised twins of airframe.quaternion_to_euler and yaw_only) --------------------------


def quaternion_to_euler(q: Rows) -> Rows:
    """Unit quaternions (w, x, y, z) -> ZYX Euler angles (roll, pitch, yaw), rad, as :func:`airframe.quaternion_to_euler`."""
    w, x, y, z = q
    roll = libm.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - x * z)
    pitch = libm.asin(np.minimum(np.maximum(sin_pitch, -1.0), 1.0))
    yaw = libm.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def yaw_only(q: Rows) -> Rows:
    """The level quaternions with the same yaw (roll and pitch zeroed), as :func:`airframe.yaw_only`."""
    w, x, y, z = q
    half_yaw = 0.5 * libm.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    zero = np.zeros_like(w)
    return libm.cos(half_yaw), zero, zero.copy(), libm.sin(half_yaw)


# --- rigid body -----------------------------------------------------------------------------------------------


@dataclass
class BatchAirframeState(Lanes):
    """:class:`~sitl_plant.airframe.AirframeState` of N lanes."""

    position_ned_m: Rows
    velocity_ned_mps: Rows
    quaternion: Rows
    omega_body_rad_s: Rows
    motor_speeds_rad_s: Rows
    on_ground: np.ndarray  # (N,) bool

    _LANES = ("position_ned_m", "velocity_ned_mps", "quaternion", "omega_body_rad_s", "motor_speeds_rad_s",
              "on_ground")


class BatchAirframe(Lanes):
    """N airframes (eqs 7-15, 22, optional motor lag, ground contact) advanced like :class:`Airframe`."""

    _LANES = ("constants", "omega_max_rad_s", "lag", "decay_half", "decay_full", "touchdown_speed_mps")

    def __init__(self, plants: Sequence[Plant]):
        airframes = [p.airframe for p in plants]
        self.constants = AirframeConstants(*(stack([getattr(a.constants, f) for a in airframes])
                                             for f in AirframeConstants._fields))
        self.omega_max_rad_s = stack([a.omega_max_rad_s for a in airframes])
        self.lag = np.array([a.motor_time_constant_s > 0.0 for a in airframes])
        decays = [a._lag_decay(p.dt_s) if a.motor_time_constant_s > 0.0 else (0.0, 0.0)
                  for a, p in zip(airframes, plants)]
        self.decay_half, self.decay_full = stack([d[0] for d in decays]), stack([d[1] for d in decays])
        self.touchdown_speed_mps = np.zeros(len(plants))  # largest speed at a touchdown during the last advance

    def sanitize_command(self, motor_cmd_rad_s: np.ndarray) -> Rows:
        """(4, N) motor speed commands -> four rows in [0, omega_max]; non-finite entries become 0."""
        top = self.omega_max_rad_s
        return tuple(np.where(np.isfinite(v) & (v > 0.0), np.minimum(v, top), 0.0) for v in motor_cmd_rad_s)

    def _lifts_off(self, g_minus_t_per_m: np.ndarray, wind: Rows) -> np.ndarray:
        """Resting level, a lane lifts off when the net vertical force points up: T > m g + drag_z."""
        zero = (0.0, 0.0, 0.0)
        drag_z = drag_force(zero, wind, self.constants.drag_gain_n_per_mps2)[2]
        return self.constants.mass_kg * g_minus_t_per_m + drag_z < 0.0

    def advance(self, state: BatchAirframeState, motor_cmd_rad_s: np.ndarray, wind: Rows, dt: float,
                steps: int) -> BatchAirframeState:
        """``steps`` RK4 steps of ``dt`` s per lane, command and wind held: :meth:`Airframe.advance` on N lanes."""
        c = self.constants
        f = make_derivative(c)
        cmd = self.sanitize_command(motor_cmd_rad_s)
        lagged = bool(self.lag.any())
        if not lagged:
            u_start = u_half = u_end = wind + held_accelerations(cmd, c)
        position, velocity = state.position_ned_m, state.velocity_ned_mps
        quaternion, omega = state.quaternion, state.omega_body_rad_s
        speeds, on_ground = state.motor_speeds_rad_s, state.on_ground
        self.touchdown_speed_mps = np.zeros_like(on_ground, dtype=float)
        h = np.full(on_ground.shape, dt)  # array x array products are cheaper than array x float ones
        for _ in range(steps):
            if lagged:  # exact first-order lag over the step; ideal lanes take the command at once
                lag, dh, df = self.lag, self.decay_half, self.decay_full
                start = _select(lag, speeds, cmd)
                half = _select(lag, tuple(k + (s - k) * dh for s, k in zip(speeds, cmd)), cmd)
                end = _select(lag, tuple(k + (s - k) * df for s, k in zip(speeds, cmd)), cmd)
                u_start = wind + held_accelerations(start, c)
                u_half = wind + held_accelerations(half, c)
                u_end = wind + held_accelerations(end, c)
            else:
                end = cmd
            resting = on_ground & ~self._lifts_off(u_start[4], wind) if on_ground.any() else None
            new_p, new_v, new_q, new_w = rk4_step(f, position, velocity + quaternion + omega, u_start, u_half, u_end,
                                                  h, np.sqrt)
            touched = new_p[2] >= GROUND_Z_M
            if resting is not None:
                touched &= ~resting
            if touched.any():  # touched down: rest level at z = 0, keep yaw
                vn, ve, vd = new_v
                speed = np.sqrt(vn * vn + ve * ve + vd * vd)
                self.touchdown_speed_mps = np.where(touched & (speed > self.touchdown_speed_mps), speed,
                                                    self.touchdown_speed_mps)
                zero = np.zeros_like(vn)
                new_p = (new_p[0], new_p[1], np.where(touched, GROUND_Z_M, new_p[2]))
                new_v = _select(touched, (zero, zero, zero), new_v)
                new_q = _select(touched, yaw_only(new_q), new_q)
                new_w = _select(touched, (zero, zero, zero), new_w)
            if resting is not None and resting.any():  # resting lanes keep their state (motors still evolve)
                new_p = _select(resting, position, new_p)
                new_v = _select(resting, velocity, new_v)
                new_q = _select(resting, quaternion, new_q)
                new_w = _select(resting, omega, new_w)
                on_ground = resting | touched
            else:
                on_ground = touched
            position, velocity, quaternion, omega, speeds = new_p, new_v, new_q, new_w, end
        return BatchAirframeState(position, velocity, quaternion, omega, speeds, on_ground)


# --- wind -----------------------------------------------------------------------------------------------------


class CoefficientTable:
    """The turbulence's exact-discretisation cache for all lanes: a dense table over the span of keys seen.

    Keys are ln Δτ on the 1/256 grid (docs/wind.md); column ``key - base`` holds
    :func:`~sitl_plant.wind.discrete_coefficients` of that key, filled once on first use. The coefficients depend
    on the key only, so one table serves every lane whatever its airspeed and altitude. (Paper flights span
    under 3000 keys; any finite Δτ has |key| < 191 000, so the table stays below 70 MB whatever happens.)
    """

    def __init__(self, filters, width: int):
        self.filters = filters
        self.base = 0
        self.values = np.empty((width, 0))
        self.filled = np.zeros(0, dtype=bool)
        self.fills = 0

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """(width, N) coefficients of the (N,) integer keys."""
        lo, hi = int(keys.min()), int(keys.max())
        size = self.filled.size
        if lo < self.base or hi >= self.base + size:
            if lo < -_KEY_LIMIT or hi > _KEY_LIMIT:  # |ln Δτ| <= 745 for any positive float
                raise ValueError(f"airspeed_mps: must be finite (got a turbulence step key of {lo}..{hi})")
            base = min(lo, self.base if size else lo) - int(_LOG_GRID)  # grow, an e-fold of Δτ to spare
            top = max(hi + 1, self.base + size) + int(_LOG_GRID)
            values, filled = np.empty((self.values.shape[0], top - base)), np.zeros(top - base, dtype=bool)
            values[:, self.base - base:self.base - base + size] = self.values
            filled[self.base - base:self.base - base + size] = self.filled
            self.base, self.values, self.filled = base, values, filled
        cols = keys - self.base
        missing = ~self.filled[cols]
        if missing.any():
            for key in np.unique(keys[missing]).tolist():
                self.values[:, key - self.base] = discrete_coefficients(key, self.filters)
                self.filled[key - self.base] = True
                self.fills += 1
        return self.values[:, cols]


class NormalStream(Lanes):
    """Per lane, the next row of ``width`` unit normals from its Generator, of which the first ``used`` columns
    are kept; a lane without a Generator (``None``) draws nothing and reads zeros.

    Each lane's Generator fills its own (chunk, width) slab at a time, transposed once to rows of lanes; the numbers
    are those the scalar code draws in its own block sizes (a Generator's normals do not depend on how many are
    asked for at once).
    """

    def __init__(self, generators: list, width: int, used: int):
        self.generators, self.width, self.used = generators, width, used
        self.rows = np.zeros((0, used, len(generators)))  # (chunk, used, N): one contiguous (used, N) per tick
        self.next = 0

    def keep(self, lanes: np.ndarray) -> None:
        self.generators = [self.generators[i] for i in lanes]
        self.rows = self.rows[..., lanes]

    def take_row(self) -> np.ndarray:
        """(used, N): the next row of every lane (a view, valid until the next call)."""
        if self.next >= self.rows.shape[0]:
            slabs = np.zeros((len(self.generators), _CHUNK, self.width))
            for i, g in enumerate(self.generators):
                if g is not None:
                    g.standard_normal(out=slabs[i])
            self.rows, self.next = slabs[:, :, :self.used].transpose(1, 2, 0).copy(), 0
        row = self.rows[self.next]
        self.next += 1
        return row


class BatchWind(Lanes):
    """:class:`~sitl_plant.wind.WindModel` (mean + Von Kármán, eqs 23-31) of N lanes, one update per tick."""

    _LANES = ("dt", "mean", "last_wind", "gain_w", "alt_scale", "min_alt", "min_speed", "modes_u", "modes_v",
              "modes_w", "noise")

    def __init__(self, plants: Sequence[Plant]):
        models = [p.wind for p in plants]
        vk = [m.turbulence for m in models]  # read once, at t = 0: the scalar model is the one definition
        self.dt = stack([t.dt for t in vk])
        self.mean = stack([tuple(float(x) for x in m.params.mean_ned_mps) for m in models])
        self.last_wind = stack([m.last_wind for m in models])
        self.gain_w = stack([t._gain_w for t in vk])
        self.alt_scale = stack([t._alt_scale for t in vk])
        self.min_alt = stack([t._min_alt for t in vk])
        self.min_speed = stack([t._min_speed for t in vk])
        self.modes_u, self.modes_v, self.modes_w = (stack([getattr(t, name) for t in vk])
                                                    for name in ("_mu", "_mv", "_mw"))
        # a turbulence-free lane draws nothing (as the scalar model); its zero gain keeps its deviation 0
        self.noise = NormalStream([t._rng if t._sigma_w != 0.0 else None for t in vk], 8, 8)
        # one table per filter pair, shared by every lane
        self.table_uv, self.table_w = CoefficientTable(_FILTERS_UV, 14), CoefficientTable(_FILTERS_W, 9)

    def update(self, position: Rows, velocity: Rows) -> Rows:
        """Advance one tick; return the total wind (wn, we, wd) m/s per lane, as :meth:`WindModel.update`."""
        wn, we, wd = self.last_wind
        rn, re, rd = velocity[0] - wn, velocity[1] - we, velocity[2] - wd
        du, dv, dw = self._turbulence(-position[2], np.sqrt(rn * rn + re * re + rd * rd))
        mn, me, md = self.mean
        wind = (mn + du, me + dv, md + dw)
        self.last_wind = wind
        return wind

    def _turbulence(self, altitude: np.ndarray, airspeed: np.ndarray) -> Rows:
        """:meth:`VonKarmanTurbulence.update` per lane: eqs 27-30 scales, Δτ = dt V / L, modal step, eqs 24-26."""
        h = np.fmin(np.fmax(altitude, self.min_alt), MAX_ALTITUDE_M)  # NaN -> floor too
        speed = np.fmax(airspeed, self.min_speed)
        lost = ~np.isfinite(speed)  # the scalar model refuses a non-finite V: its lanes get a NaN wind (diverged)
        if lost.any():
            speed = np.where(lost, self.min_speed, speed)
        a04 = libm.pow(0.177 + 0.000823 * h * self.alt_scale, 0.4)
        s_uv = self.gain_w / a04
        dtau_uv = self.dt * speed * a04 * a04 * a04 / h
        dtau_w = self.dt * speed / h
        key_uv, key_w = libm.round_log(dtau_uv, _LOG_GRID), libm.round_log(dtau_w, _LOG_GRID)
        self.modes_u, self.modes_v, self.modes_w, deviation = modal_step(
            self.table_uv.lookup(key_uv), self.table_w.lookup(key_w), self.modes_u, self.modes_v, self.modes_w,
            self.noise.take_row(), s_uv, self.gain_w)
        return tuple(np.where(lost, np.nan, d) for d in deviation) if lost.any() else deviation


# --- sensors --------------------------------------------------------------------------------------------------


class BatchSensors(Lanes):
    """The paper's noisy position and attitude of :class:`~sitl_plant.sensors.Sensors`, N lanes (Figure 4):
    ``y = truth + mean + sd * N(0, 1)`` per axis, yaw wrapped to (-pi, pi]."""

    _LANES = ("pos_mean", "pos_sd", "att_mean", "att_sd", "noise")

    def __init__(self, plants: Sequence[Plant]):
        params = [p.sensors.params for p in plants]
        self.pos_mean = stack([s.position_noise_mean_m for s in params])
        self.pos_sd = stack([s.position_noise_std_m for s in params])
        self.att_mean = stack([s.attitude_noise_mean_rad for s in params])
        self.att_sd = stack([s.attitude_noise_std_rad for s in params])
        assert (_POS, _ATT) == (0, 3)  # the columns kept below
        self.noise = NormalStream([p.sensors._rng for p in plants], _ROW, 6)

    def sample(self, position: Rows, euler: Rows) -> tuple[Rows, Rows]:
        """(noisy position NED m, noisy roll/pitch/yaw rad) per lane; consumes one row of every lane's stream."""
        z = self.noise.take_row()
        pm, ps, am, asd = self.pos_mean, self.pos_sd, self.att_mean, self.att_sd
        pn, pe, pd = position
        roll, pitch, yaw = euler
        noisy_yaw = yaw + am + asd * z[5]
        noisy_yaw = np.where(noisy_yaw > math.pi, noisy_yaw - _TWO_PI,
                             np.where(noisy_yaw <= -math.pi, noisy_yaw + _TWO_PI, noisy_yaw))
        return ((pn + pm + ps * z[0], pe + pm + ps * z[1], pd + pm + ps * z[2]),
                (roll + am + asd * z[3], pitch + am + asd * z[4], noisy_yaw))


# --- the plant ------------------------------------------------------------------------------------------------


@dataclass
class BatchTruth(Lanes):
    """The part of :class:`~sitl_plant.plant.Truth` the batch engine records, N lanes."""

    t_s: float
    position_ned_m: Rows
    velocity_ned_mps: Rows
    quaternion: Rows
    euler_rad: Rows
    wind_ned_mps: Rows  # held over the last tick
    on_ground: np.ndarray
    mean_acceleration_ned_mps2: Rows  # (v(t) - v(t - T_ctrl)) / T_ctrl
    touchdown_speed_mps: np.ndarray  # largest speed at a touchdown during the last tick, 0 if none

    _LANES = ("position_ned_m", "velocity_ned_mps", "quaternion", "euler_rad", "wind_ned_mps", "on_ground",
              "mean_acceleration_ned_mps2", "touchdown_speed_mps")


class BatchPlant(Lanes):
    """N plants: ``measure()`` then ``step(motor_speeds)`` per control tick, as :class:`~sitl_plant.plant.Plant`."""

    _LANES = ("airframe", "wind", "sensors", "state", "_truth")

    def __init__(self, configs: Sequence[PlantConfig]):
        if not configs:
            raise ValueError("configs: need at least one plant configuration")
        plants = [Plant(c) for c in configs]  # validates each; the scalar start is the one definition
        rates = {(c.sim.control_rate_hz, c.sim.plant_rate_hz) for c in configs}
        if len(rates) > 1:
            raise ValueError(f"sim.control_rate_hz, sim.plant_rate_hz: one batch flies one pair of rates "
                             f"(got {sorted(rates)})")
        first = plants[0]
        self.substeps, self.dt_s, self.control_period_s = first.substeps, first.dt_s, first.control_period_s
        self.plant_rate_hz = configs[0].sim.plant_rate_hz
        self.airframe = BatchAirframe(plants)
        self.wind = BatchWind(plants)
        self.sensors = BatchSensors(plants)
        s = [p.state for p in plants]
        self.state = BatchAirframeState(*(stack([getattr(x, f) for x in s]) for f in
                                          ("position_ned_m", "velocity_ned_mps", "quaternion", "omega_body_rad_s",
                                           "motor_speeds_rad_s")), np.array([x.on_ground for x in s]))
        self._steps = 0
        zero = np.zeros(len(plants))
        self._truth = self._make_truth((zero, zero.copy(), zero.copy()), self.wind.last_wind, zero.copy())

    @property
    def size(self) -> int:
        return self.state.on_ground.size

    @property
    def truth(self) -> BatchTruth:
        return self._truth

    def measure(self) -> tuple[Rows, Rows]:
        """The noisy position (NED m) and attitude (rad) of every lane at the current time."""
        return self.sensors.sample(self.state.position_ned_m, self._truth.euler_rad)

    def step(self, motor_cmd_rad_s: np.ndarray) -> BatchTruth:
        """Advance one control tick with the (4, N) motor speed commands (rad/s, eq 13 numbering) held."""
        state = self.state
        v0 = state.velocity_ned_mps
        wind = self.wind.update(state.position_ned_m, v0)
        state = self.state = self.airframe.advance(state, motor_cmd_rad_s, wind, self.dt_s, self.substeps)
        self._steps += self.substeps
        period = self.control_period_s
        mean_acc = tuple((b - a) / period for a, b in zip(v0, state.velocity_ned_mps))
        self._truth = self._make_truth(mean_acc, wind, self.airframe.touchdown_speed_mps)
        return self._truth

    def _make_truth(self, mean_acceleration: Rows, wind: Rows, touchdown: np.ndarray) -> BatchTruth:
        s = self.state
        return BatchTruth(self._steps / self.plant_rate_hz, s.position_ned_m, s.velocity_ned_mps, s.quaternion,
                          quaternion_to_euler(s.quaternion), wind, s.on_ground, mean_acceleration, touchdown)


__all__ = ["BatchPlant", "BatchTruth", "BatchAirframe", "BatchAirframeState", "BatchWind", "BatchSensors",
           "CoefficientTable", "NormalStream", "quaternion_to_euler", "yaw_only"]
