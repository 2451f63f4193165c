"""Typed messages between the autopilot's pure modules (NED world, FRD body, SI units)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

#: Channel order used by every per-channel array (observers, sliding variables, gains).
CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")


Vec3 = Sequence[float]  # three floats: a tuple on the per-tick path, or a (3,) array


@dataclass(slots=True)
class Measurement:
    """What the autopilot measures: the paper's available outputs (position and attitude only)."""

    t_s: float
    position_ned_m: Vec3
    euler_rad: Vec3  # roll, pitch, yaw (ZYX)
    gyro_rad_s: Vec3 | None = None  # body rates, FRD (IMU; not used by the paper's laws)
    accel_mps2: Vec3 | None = None  # specific force, FRD


@dataclass(slots=True)
class Reference:
    """A reference with analytic derivatives (what the ASMC needs as feed-forward).

    Vectors are (3,) arrays where guidance does vector arithmetic on them (waypoint legs) or float tuples where
    they are sampled once per tick (eq 78); every consumer accepts either.
    """

    position_ned_m: Vec3
    velocity_ned_mps: Vec3
    acceleration_ned_mps2: Vec3
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    yaw_acc_rad_s2: float = 0.0


@dataclass(slots=True)
class AttitudeTarget:
    """An attitude setpoint that bypasses the position law (Offboard SET_ATTITUDE_TARGET): desired roll and pitch
    (through the command filters, as the position law's), the yaw reference and the collective thrust."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float
    thrust_n: float


Six = tuple[float, float, float, float, float, float]
_ZEROS6: Six = (0.0,) * 6


@dataclass(slots=True)
class ControllerDiagnostics:
    """Controller internals per channel, in CHANNELS order (logged, telemetered).

    Per-tick outputs are float tuples (one per tick: no per-tick arrays); ``np.asarray`` them as needed.
    """

    z1: Six = _ZEROS6  # observer estimate of the output
    z2: Six = _ZEROS6  # observer estimate of its rate
    z3: Six = _ZEROS6  # total-disturbance estimate (m/s², rad/s²)
    nominal_input: Six = _ZEROS6  # b̂·u (+ known terms) fed to the observer
    sigma: Six = _ZEROS6  # sliding variables (43), (50)
    gain_k1: Six = _ZEROS6  # adaptive gains K1 (47) / ζ1 (84)
    desired_roll_rad: float = 0.0
    desired_pitch_rad: float = 0.0


@dataclass(slots=True)
class Command:
    """Controller output: motor speeds plus the wrench they were allocated from."""

    motor_speeds_rad_s: tuple[float, float, float, float]  # eq 13 numbering
    thrust_n: float  # magnitude along -z_body, >= 0
    torque_nm: tuple[float, float, float]  # roll, pitch, yaw, FRD
    diagnostics: ControllerDiagnostics = field(default_factory=ControllerDiagnostics)
