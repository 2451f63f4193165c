"""Noisy sensor outputs of the plant's truth (pure math; randomness only from the Generator given).

Outputs (see docs/physics.md):
- position NED and attitude (ZYX Euler) with the paper's Gaussian noise (Section 5, Figure 4):
  ``y = truth + mean + sd * N(0, 1)`` per axis;
- IMU: gyro = body rates FRD + noise; accelerometer = specific force ``R^T (a - g e3)`` FRD + noise
  (at rest on the ground a = 0, so it reads (0, 0, -g));
- magnetometer: the earth field NED rotated into FRD (gauss) + noise;
- barometer: ISA pressure at the altitude above mean sea level ``home_alt - z`` (hPa) + noise, the
  pressure altitude of that noisy pressure (m AMSL) and the air temperature (ISA lapse from the home value);
- GPS at ``gps_rate_hz``: latitude/longitude/altitude from the NED offsets around home (flat earth,
  :func:`ned_to_geodetic`), NED velocity, noise; between fixes the last fix is repeated with
  ``gps_new_fix = False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from sitl_common.geo import EARTH_RADIUS_M, geodetic_to_ned, ned_to_geodetic

from sitl_plant.airframe import rotate_to_body
from sitl_plant.config import SensorParams

#: Earth radius of the flat-earth (local tangent plane) conversion, m (PX4's CONSTANTS_RADIUS_OF_EARTH).
#: International Standard Atmosphere, troposphere.
ISA_SEA_LEVEL_HPA = 1013.25
ISA_SEA_LEVEL_K = 288.15
ISA_LAPSE_K_PER_M = 0.0065
ISA_EXPONENT = 5.25588  # g M / (R L)
_CELSIUS_K = 273.15

# Layout of one row of unit normals drawn per sample (GPS columns used only on a new fix).
_POS, _ATT, _GYRO, _ACC, _MAG, _BARO, _GPS_POS, _GPS_VEL = 0, 3, 6, 9, 12, 15, 16, 19
_ROW = 22
_BLOCK_ROWS = 1024


Vec3 = tuple[float, float, float]


@dataclass(slots=True)
class Measurements:
    """One sample of every sensor at time ``t_s`` (NED world, FRD body, SI units unless named).

    Vectors are plain float tuples (one sample per tick: no per-tick arrays).
    """

    t_s: float
    position_ned_m: Vec3  # noisy position, NED
    euler_rad: Vec3  # noisy roll, pitch, yaw (ZYX); yaw wrapped to (-pi, pi]
    gyro_rad_s: Vec3  # body rates FRD
    accel_mps2: Vec3  # specific force FRD (reads (0, 0, -g) at rest)
    mag_gauss: Vec3  # earth magnetic field in FRD
    pressure_hpa: float  # static pressure
    pressure_altitude_m: float  # ISA pressure altitude of pressure_hpa, m above mean sea level
    temperature_c: float  # air temperature
    gps_lat_deg: float
    gps_lon_deg: float
    gps_alt_m: float  # m above mean sea level
    gps_velocity_ned_mps: Vec3
    gps_new_fix: bool  # True when this sample carries a new GPS fix (at gps_rate_hz)


def isa_pressure_hpa(altitude_amsl_m: float) -> float:
    """ISA static pressure (hPa) at a pressure altitude above mean sea level (m), troposphere."""
    return ISA_SEA_LEVEL_HPA * (1.0 - ISA_LAPSE_K_PER_M * altitude_amsl_m / ISA_SEA_LEVEL_K) ** ISA_EXPONENT


def pressure_altitude_m(pressure_hpa: float) -> float:
    """Inverse of :func:`isa_pressure_hpa`: ISA pressure altitude (m AMSL) of a static pressure (hPa)."""
    ratio = max(pressure_hpa, 1e-6) / ISA_SEA_LEVEL_HPA
    return ISA_SEA_LEVEL_K / ISA_LAPSE_K_PER_M * (1.0 - ratio ** (1.0 / ISA_EXPONENT))


def _floats(v: Any) -> Sequence[float]:
    return v.tolist() if isinstance(v, np.ndarray) else v


class Sensors:
    """Samples all sensors from a truth; noise from ``rng`` only, so the same seed gives the same stream.

    ``sample(truth)`` reads these attributes of ``truth`` (e.g. :class:`sitl_plant.plant.Truth`):
    ``t_s``, ``position_ned_m``, ``velocity_ned_mps``, ``quaternion`` (w, x, y, z body->NED),
    ``euler_rad``, ``omega_body_rad_s`` and ``acceleration_ned_mps2`` (instantaneous, 0 at rest).
    Every sample consumes one fixed-size row of unit normals, so the stream depends on the number of
    samples only.
    """

    def __init__(self, params: SensorParams, rng: np.random.Generator, gravity_mps2: float = 9.81):
        params.validate()
        self.params = params = params.scaled_noise()
        self.gravity_mps2 = float(gravity_mps2)
        self._rng = rng
        self._rows: list[list[float]] = []
        self._next = 0
        self._gps_period_s = 1.0 / params.gps_rate_hz
        self._mag_ned = tuple(float(x) for x in params.mag_field_ned_gauss)
        self._last_fix_index = -1
        self._fix: tuple = ()

    def _noise_row(self) -> list[float]:
        if self._next >= len(self._rows):
            self._rows, self._next = self._rng.standard_normal((_BLOCK_ROWS, _ROW)).tolist(), 0
        row = self._rows[self._next]
        self._next += 1
        return row

    def sample(self, truth: Any) -> Measurements:
        """All sensor outputs at the truth's time; a new GPS fix when a GPS period boundary was crossed."""
        return self.sample_state(truth.t_s, _floats(truth.position_ned_m), _floats(truth.velocity_ned_mps),
                                 _floats(truth.quaternion), _floats(truth.euler_rad),
                                 _floats(truth.omega_body_rad_s), _floats(truth.acceleration_ned_mps2))

    def sample_state(self, t_s: float, position_ned_m: Sequence[float], velocity_ned_mps: Sequence[float],
                     quaternion: Sequence[float], euler_rad: Sequence[float], omega_body_rad_s: Sequence[float],
                     acceleration_ned_mps2: Sequence[float]) -> Measurements:
        """:meth:`sample` from plain float sequences (the plant's fast path)."""
        p = self.params
        z = self._noise_row()
        t = float(t_s)
        pn, pe, pd = position_ned_m
        roll, pitch, yaw = euler_rad
        wx, wy, wz = omega_body_rad_s
        an, ae, ad = acceleration_ned_mps2

        pos_mean, pos_sd = p.position_noise_mean_m, p.position_noise_std_m
        att_mean, att_sd = p.attitude_noise_mean_rad, p.attitude_noise_std_rad
        noisy_yaw = yaw + att_mean + att_sd * z[_ATT + 2]
        if noisy_yaw > math.pi:
            noisy_yaw -= 2.0 * math.pi
        elif noisy_yaw <= -math.pi:
            noisy_yaw += 2.0 * math.pi
        gyro_sd, acc_sd, mag_sd = p.gyro_noise_std_rad_s, p.accel_noise_std_mps2, p.mag_noise_std_gauss
        fx, fy, fz = rotate_to_body(quaternion, (an, ae, ad - self.gravity_mps2))
        mx, my, mz = rotate_to_body(quaternion, self._mag_ned)
        position = (pn + pos_mean + pos_sd * z[_POS], pe + pos_mean + pos_sd * z[_POS + 1],
                    pd + pos_mean + pos_sd * z[_POS + 2])
        euler = (roll + att_mean + att_sd * z[_ATT], pitch + att_mean + att_sd * z[_ATT + 1], noisy_yaw)
        gyro = (wx + gyro_sd * z[_GYRO], wy + gyro_sd * z[_GYRO + 1], wz + gyro_sd * z[_GYRO + 2])
        accel = (fx + acc_sd * z[_ACC], fy + acc_sd * z[_ACC + 1], fz + acc_sd * z[_ACC + 2])
        mag = (mx + mag_sd * z[_MAG], my + mag_sd * z[_MAG + 1], mz + mag_sd * z[_MAG + 2])

        altitude_amsl = p.home_alt_m - pd
        pressure = isa_pressure_hpa(altitude_amsl) + p.baro_noise_std_hpa * z[_BARO]

        fix_index = math.floor(t / self._gps_period_s + 1e-9)
        new_fix = fix_index != self._last_fix_index
        if new_fix:
            self._last_fix_index = fix_index
            self._fix = self._gps_fix(pn, pe, pd, velocity_ned_mps, z)
        lat, lon, alt, gps_velocity = self._fix

        return Measurements(
            t_s=t,
            position_ned_m=position,
            euler_rad=euler,
            gyro_rad_s=gyro,
            accel_mps2=accel,
            mag_gauss=mag,
            pressure_hpa=pressure,
            pressure_altitude_m=pressure_altitude_m(pressure),
            temperature_c=p.temperature_c - ISA_LAPSE_K_PER_M * (altitude_amsl - p.home_alt_m),
            gps_lat_deg=lat,
            gps_lon_deg=lon,
            gps_alt_m=alt,
            gps_velocity_ned_mps=gps_velocity,
            gps_new_fix=new_fix,
        )

    def _gps_fix(self, pn, pe, pd, velocity, z) -> tuple[float, float, float, Vec3]:
        p = self.params
        sd, vel_sd = p.gps_noise_std_m, p.gps_velocity_noise_std_mps
        lat, lon, alt = ned_to_geodetic(pn + sd * z[_GPS_POS], pe + sd * z[_GPS_POS + 1], pd + sd * z[_GPS_POS + 2],
                                        p.home_lat_deg, p.home_lon_deg, p.home_alt_m)
        vn, ve, vd = velocity
        return lat, lon, alt, (vn + vel_sd * z[_GPS_VEL], ve + vel_sd * z[_GPS_VEL + 1], vd + vel_sd * z[_GPS_VEL + 2])


__all__ = ["Measurements", "Sensors", "EARTH_RADIUS_M", "isa_pressure_hpa", "pressure_altitude_m",
           "ned_to_geodetic", "geodetic_to_ned"]
