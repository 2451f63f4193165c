"""Quadrotor rigid body: paper eqs 7-9, 11-15 and drag eq 22, in NED/FRD with a unit quaternion.

Pure math (no I/O). The state is a :class:`AirframeState` of plain float tuples; one call of
:meth:`Airframe.step` advances it by one fixed RK4 step with the motor command and the wind held.

Equations (NED world, FRD body, q = (w, x, y, z) body->NED, R = R(q)):

    dp/dt = v                                            (eq 7, with v in NED)
    m dv/dt = -T R e3 + m g e3 + delta                   (eqs 8-9 written in the world frame)
    delta_i = -1/2 rho B_i A_i (v_i - w_i)|v_i - w_i|    (eq 22, per inertial axis, w = wind NED)
    dq/dt = 1/2 q (x) (0, omega)                         (replaces the small-angle eq 10)
    J domega/dt = tau - omega x J omega                  (eq 11)
    T = sum T_i, T_i = C_T Omega_i^2, tau_i = C_tau Omega_i^2, tau from eq 13 (eqs 13-15)
    dOmega_i/dt = (Omega_cmd_i - Omega_i) / tau_m        (optional first-order motor lag)

Ground contact (flat ground at z = 0) is a resting mode, see docs/physics.md.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from sitl_plant.config import AirframeParams

GROUND_Z_M = 0.0
_SIN_45 = math.sin(math.pi / 4.0)

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Vec4 = tuple[float, float, float, float]


class AirframeState(NamedTuple):
    """Rigid-body state (plain floats; a NamedTuple because it is created 400 times a second)."""

    position_ned_m: Vec3
    velocity_ned_mps: Vec3
    quaternion: Quat  # (w, x, y, z), body FRD -> world NED, unit norm
    omega_body_rad_s: Vec3  # body rates p, q, r (FRD)
    motor_speeds_rad_s: Vec4  # eq 13 numbering: 1 FL, 2 FR, 3 RR, 4 RL
    on_ground: bool


def _vec3(v: Sequence[float]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


# --- attitude helpers -------------------------------------------------------------------------------


def euler_to_quaternion(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """ZYX Euler angles -> unit quaternion (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def quaternion_to_euler(q: Sequence[float]) -> Vec3:
    """Unit quaternion (w, x, y, z) -> ZYX Euler angles (roll, pitch, yaw) in rad; pitch in [-pi/2, pi/2]."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - x * z)
    pitch = math.asin(1.0 if sin_pitch > 1.0 else -1.0 if sin_pitch < -1.0 else sin_pitch)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def rotation_matrix(q: Sequence[float]) -> np.ndarray:
    """Rotation matrix R (3, 3) body FRD -> world NED of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ])


def rotate_to_body(q: Sequence[float], v_ned: Sequence[float]) -> Vec3:
    """R(q)^T v: a world NED vector expressed in the body FRD frame (plain floats)."""
    w, x, y, z = q
    a, b, c = v_ned
    return ((1.0 - 2.0 * (y * y + z * z)) * a + 2.0 * (x * y + w * z) * b + 2.0 * (x * z - w * y) * c,
            2.0 * (x * y - w * z) * a + (1.0 - 2.0 * (x * x + z * z)) * b + 2.0 * (y * z + w * x) * c,
            2.0 * (x * z + w * y) * a + 2.0 * (y * z - w * x) * b + (1.0 - 2.0 * (x * x + y * y)) * c)


def yaw_only(q: Sequence[float]) -> Quat:
    """The level quaternion with the same yaw as q (roll and pitch zeroed)."""
    w, x, y, z = q
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))


# --- the airframe -----------------------------------------------------------------------------------


class Airframe:
    """6-DOF quadrotor with X rotors (eq 13), optional motor lag, drag eq 22 and ground contact."""

    def __init__(self, params: AirframeParams):
        params.validate()
        self.params = params
        p = params
        self.mass_kg = p.mass_kg
        self.gravity_mps2 = p.gravity_mps2
        self.omega_max_rad_s = p.omega_max_rad_s
        self.motor_time_constant_s = p.motor_time_constant_s
        c = self.constants = airframe_constants(p)
        self._inertia = c.inertia_kgm2
        # drag eq 22 as force per (m/s)^2 per axis: 1/2 rho B_i A_i
        self.drag_gain_n_per_mps2: Vec3 = c.drag_gain_n_per_mps2
        self._thrust_coeff = c.thrust_coeff
        self._roll_pitch_arm = c.roll_pitch_arm  # l sin(pi/4) C_T
        self._moment_coeff = c.moment_coeff
        self._lag_cache: tuple[float, float, float] | None = None  # (dt, e^{-dt/2tau}, e^{-dt/tau})
        self._command_cache: tuple | None = None  # (command tuple, sanitised speeds, accelerations)
        self._derivative = make_derivative(c)

    # -- construction and inputs --

    def initial_state(self, position_ned_m: Sequence[float] = (0.0, 0.0, 0.0),
                      euler_rad: Sequence[float] = (0.0, 0.0, 0.0)) -> AirframeState:
        """At rest with motors stopped; z >= 0 (at or below the ground) starts resting on the ground, level."""
        x, y, z = (float(c) for c in position_ned_m)
        q = euler_to_quaternion(*(float(a) for a in euler_rad))
        on_ground = z >= GROUND_Z_M
        if on_ground:
            z, q = GROUND_Z_M, yaw_only(q)
        return AirframeState((x, y, z), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), on_ground)

    def sanitize_command(self, motor_cmd_rad_s: Sequence[float]) -> Vec4:
        """Four motor speed commands as floats in [0, omega_max]; non-finite entries become 0."""
        values = motor_cmd_rad_s.tolist() if isinstance(motor_cmd_rad_s, np.ndarray) else motor_cmd_rad_s
        if len(values) != 4:
            raise ValueError(f"motor_cmd_rad_s: expected 4 motor speeds, got {len(values)}")
        top = self.omega_max_rad_s
        out = []
        for v in values:
            v = float(v)
            out.append(0.0 if not math.isfinite(v) or v <= 0.0 else top if v > top else v)
        return tuple(out)  # type: ignore[return-value]

    def wrench(self, motor_speeds_rad_s: Sequence[float]) -> tuple[float, Vec3]:
        """Total thrust T (N, along -z_body) and body torques (N m) of four motor speeds, eqs 13-15."""
        return rotor_wrench(motor_speeds_rad_s, self.constants)

    def drag_force_ned(self, velocity_ned_mps: Sequence[float], wind_ned_mps: Sequence[float]) -> Vec3:
        """Drag eq 22 per inertial axis from the velocity relative to the wind, N."""
        return drag_force(velocity_ned_mps, wind_ned_mps, self.drag_gain_n_per_mps2)

    def acceleration_ned(self, state: AirframeState, wind_ned_mps: Sequence[float]) -> Vec3:
        """Instantaneous acceleration dv/dt (m/s^2, NED) at a state with its motor speeds; 0 while resting."""
        if state.on_ground:
            return (0.0, 0.0, 0.0)
        wind = _vec3(wind_ned_mps)
        speeds, cache = state.motor_speeds_rad_s, self._command_cache
        accelerations = cache[2] if cache is not None and cache[1] is speeds else self._accelerations(speeds)
        k = self._derivative(*state.velocity_ned_mps, *state.quaternion, *state.omega_body_rad_s, wind + accelerations)
        return (k[0], k[1], k[2])

    # -- integration --

    def step(self, state: AirframeState, motor_cmd_rad_s: Sequence[float], wind_ned_mps: Sequence[float],
             dt: float) -> AirframeState:
        """Advance one fixed RK4 step of dt seconds, motor command and wind NED (m/s) held over the step."""
        wind = wind_ned_mps if type(wind_ned_mps) is tuple else _vec3(wind_ned_mps)
        if self.motor_time_constant_s > 0.0:
            decay_half, decay_full = self._lag_decay(dt)
            cmd = self.sanitize_command(motor_cmd_rad_s)
            start = state.motor_speeds_rad_s
            half = tuple(c + (s - c) * decay_half for s, c in zip(start, cmd))
            end = tuple(c + (s - c) * decay_full for s, c in zip(start, cmd))
            u_start = wind + self._accelerations(start)
            u_half = wind + self._accelerations(half)
            u_end = wind + self._accelerations(end)
        else:
            end, accelerations = self._ideal_motors(motor_cmd_rad_s)
            u_start = u_half = u_end = wind + accelerations

        if state.on_ground and not self._lifts_off(u_start[4], wind):
            return state._replace(motor_speeds_rad_s=end)

        position, velocity, quaternion, omega = rk4_step(
            self._derivative, state.position_ned_m, state.velocity_ned_mps + state.quaternion + state.omega_body_rad_s,
            u_start, u_half, u_end, dt)
        if position[2] >= GROUND_Z_M:  # touched down: rest level at z = 0, keep yaw
            return AirframeState((position[0], position[1], GROUND_Z_M), (0.0, 0.0, 0.0), yaw_only(quaternion),
                                 (0.0, 0.0, 0.0), end, True)
        return AirframeState(position, velocity, quaternion, omega, end, False)

    def advance(self, state: AirframeState, motor_cmd_rad_s: Sequence[float], wind_ned_mps: Sequence[float],
                dt: float, steps: int) -> AirframeState:
        """``steps`` RK4 steps of ``dt`` s with the command and wind held: exactly ``steps`` calls of :meth:`step`.

        In free flight with ideal motors (the common case) the loop keeps the rigid state as plain tuples
        between the steps instead of building a state object each time.
        """
        if self.motor_time_constant_s > 0.0 or state.on_ground:
            for _ in range(steps):
                state = self.step(state, motor_cmd_rad_s, wind_ned_mps, dt)
            return state
        wind = wind_ned_mps if type(wind_ned_mps) is tuple else _vec3(wind_ned_mps)
        speeds, accelerations = self._ideal_motors(motor_cmd_rad_s)
        u = wind + accelerations
        rk4, f = rk4_step, self._derivative
        position = state.position_ned_m
        velocity, quaternion, omega = state.velocity_ned_mps, state.quaternion, state.omega_body_rad_s
        for done in range(1, steps + 1):
            position, velocity, quaternion, omega = rk4(f, position, velocity + quaternion + omega, u, u, u, dt)
            if position[2] >= GROUND_Z_M:  # touched down: rest level at z = 0, keep yaw (as in step) ...
                state = AirframeState((position[0], position[1], GROUND_Z_M), (0.0, 0.0, 0.0), yaw_only(quaternion),
                                      (0.0, 0.0, 0.0), speeds, True)
                for _ in range(steps - done):  # ... and the rest of the tick may lift off again
                    state = self.step(state, motor_cmd_rad_s, wind_ned_mps, dt)
                return state
        return AirframeState(position, velocity, quaternion, omega, speeds, False)

    def _ideal_motors(self, motor_cmd_rad_s):
        """Sanitised speeds and their accelerations; cached for the same command tuple (held over a tick)."""
        cache = self._command_cache
        if cache is not None and cache[0] is motor_cmd_rad_s:
            return cache[1], cache[2]
        speeds = self.sanitize_command(motor_cmd_rad_s)
        accelerations = self._accelerations(speeds)
        if isinstance(motor_cmd_rad_s, tuple):  # immutable: safe to recognise by identity
            self._command_cache = (motor_cmd_rad_s, speeds, accelerations)
        return speeds, accelerations

    def _accelerations(self, motor_speeds):
        """Held inputs of the derivative from motor speeds: (-2T/m, g - T/m, tau_x/Jxx, tau_y/Jyy, tau_z/Jzz)."""
        return held_accelerations(motor_speeds, self.constants)

    def _lifts_off(self, g_minus_t_per_m: float, wind) -> bool:
        """Resting level, the vehicle lifts off when the net vertical force points up: T > m g + drag_z."""
        drag_z = self.drag_force_ned((0.0, 0.0, 0.0), wind)[2]
        return self.mass_kg * g_minus_t_per_m + drag_z < 0.0

    def _lag_decay(self, dt: float) -> tuple[float, float]:
        """Exact first-order lag over dt/2 and dt: e^{-dt/(2 tau)}, e^{-dt/tau} (cached per dt)."""
        cache = self._lag_cache
        if cache is None or cache[0] != dt:
            tau = self.motor_time_constant_s
            cache = self._lag_cache = (dt, math.exp(-0.5 * dt / tau), math.exp(-dt / tau))
        return cache[1], cache[2]


# --- the equations, shared with the batch engine -----------------------------------------------------
# Plain arithmetic only, so every function below also runs on numpy arrays of N airframes element by element
# (sitl_plant/batch.py) and gives the same floats as here.


class AirframeConstants(NamedTuple):
    """What eqs 7-15 and 22 need from :class:`AirframeParams`, derived once (floats, or (N,) arrays per field)."""

    mass_kg: float
    gravity_mps2: float
    inertia_kgm2: Vec3  # Jxx, Jyy, Jzz
    thrust_coeff: float  # C_T
    roll_pitch_arm: float  # l sin(pi/4) C_T
    moment_coeff: float  # C_tau
    drag_gain_n_per_mps2: Vec3  # 1/2 rho B_i A_i, eq 22
    neg_drag_per_kg: Vec3  # -1/2 rho B_i A_i / m
    gyroscopic: Vec3  # (Jyy - Jzz)/Jxx, (Jzz - Jxx)/Jyy, (Jxx - Jyy)/Jzz, eq 11


def airframe_constants(p: AirframeParams) -> AirframeConstants:
    jxx, jyy, jzz = p.inertia_kgm2
    return AirframeConstants(
        mass_kg=p.mass_kg, gravity_mps2=p.gravity_mps2, inertia_kgm2=(jxx, jyy, jzz), thrust_coeff=p.thrust_coeff,
        roll_pitch_arm=p.arm_length_m * _SIN_45 * p.thrust_coeff, moment_coeff=p.moment_coeff,
        drag_gain_n_per_mps2=tuple(0.5 * p.air_density_kgm3 * b * a  # type: ignore[arg-type]
                                   for b, a in zip(p.drag_coeff, p.drag_area_m2)),
        neg_drag_per_kg=tuple(-0.5 * p.air_density_kgm3 * b * a / p.mass_kg  # type: ignore[arg-type]
                              for b, a in zip(p.drag_coeff, p.drag_area_m2)),
        gyroscopic=((jyy - jzz) / jxx, (jzz - jxx) / jyy, (jxx - jyy) / jzz))


def rotor_wrench(motor_speeds_rad_s, c: AirframeConstants):
    """Total thrust T (N, along -z_body) and body torques (N m) of four motor speeds, eqs 13-15."""
    s1, s2, s3, s4 = (w * w for w in motor_speeds_rad_s)
    arm = c.roll_pitch_arm
    return c.thrust_coeff * (s1 + s2 + s3 + s4), (arm * (s1 - s2 - s3 + s4), arm * (s1 + s2 - s3 - s4),
                                                  c.moment_coeff * (-s1 + s2 - s3 + s4))


def held_accelerations(motor_speeds_rad_s, c: AirframeConstants):
    """Held inputs of the derivative from motor speeds: (-2T/m, g - T/m, tau_x/Jxx, tau_y/Jyy, tau_z/Jzz)."""
    thrust, (tx, ty, tz) = rotor_wrench(motor_speeds_rad_s, c)
    jxx, jyy, jzz = c.inertia_kgm2
    thrust_per_mass = thrust / c.mass_kg
    return (-2.0 * thrust_per_mass, c.gravity_mps2 - thrust_per_mass, tx / jxx, ty / jyy, tz / jzz)


def drag_force(velocity_ned_mps, wind_ned_mps, drag_gain_n_per_mps2):
    """Drag eq 22 per inertial axis from the velocity relative to the wind, N."""
    kx, ky, kz = drag_gain_n_per_mps2
    ux = velocity_ned_mps[0] - wind_ned_mps[0]
    uy = velocity_ned_mps[1] - wind_ned_mps[1]
    uz = velocity_ned_mps[2] - wind_ned_mps[2]
    return (-kx * ux * abs(ux), -ky * uy * abs(uy), -kz * uz * abs(uz))


def rk4_step(f, position, rigid, u1, u2, u4, h, sqrt=math.sqrt):
    """Classic RK4 on the rigid state (v, q, omega); position by RK4's own quadrature of dp/dt = v.

    With dp/dt = v, the four RK4 slopes of p are the stage velocities, so
    p' = p + h v + h^2/6 (k1_v + k2_v + k3_v) is exactly RK4 applied to p. q is renormalised.
    Slopes k1..k4 are named a_*, b_*, c_*, d_* (unrolled on purpose: this runs 24 000 times per
    simulated minute, and plain float locals are the fastest Python has).
    """
    h2 = 0.5 * h
    vn, ve, vd, qw, qx, qy, qz, wx, wy, wz = rigid
    a_vn, a_ve, a_vd, a_qw, a_qx, a_qy, a_qz, a_wx, a_wy, a_wz = f(vn, ve, vd, qw, qx, qy, qz, wx, wy, wz, u1)
    b_vn, b_ve, b_vd, b_qw, b_qx, b_qy, b_qz, b_wx, b_wy, b_wz = f(
        vn + h2 * a_vn, ve + h2 * a_ve, vd + h2 * a_vd, qw + h2 * a_qw, qx + h2 * a_qx, qy + h2 * a_qy,
        qz + h2 * a_qz, wx + h2 * a_wx, wy + h2 * a_wy, wz + h2 * a_wz, u2)
    c_vn, c_ve, c_vd, c_qw, c_qx, c_qy, c_qz, c_wx, c_wy, c_wz = f(
        vn + h2 * b_vn, ve + h2 * b_ve, vd + h2 * b_vd, qw + h2 * b_qw, qx + h2 * b_qx, qy + h2 * b_qy,
        qz + h2 * b_qz, wx + h2 * b_wx, wy + h2 * b_wy, wz + h2 * b_wz, u2)
    d_vn, d_ve, d_vd, d_qw, d_qx, d_qy, d_qz, d_wx, d_wy, d_wz = f(
        vn + h * c_vn, ve + h * c_ve, vd + h * c_vd, qw + h * c_qw, qx + h * c_qx, qy + h * c_qy,
        qz + h * c_qz, wx + h * c_wx, wy + h * c_wy, wz + h * c_wz, u4)
    h6 = h / 6.0
    hh6 = h * h6
    px, py, pz = position
    position = (px + h * vn + hh6 * (a_vn + b_vn + c_vn),
                py + h * ve + hh6 * (a_ve + b_ve + c_ve),
                pz + h * vd + hh6 * (a_vd + b_vd + c_vd))
    velocity = (vn + h6 * (a_vn + 2.0 * (b_vn + c_vn) + d_vn),
                ve + h6 * (a_ve + 2.0 * (b_ve + c_ve) + d_ve),
                vd + h6 * (a_vd + 2.0 * (b_vd + c_vd) + d_vd))
    qw = qw + h6 * (a_qw + 2.0 * (b_qw + c_qw) + d_qw)
    qx = qx + h6 * (a_qx + 2.0 * (b_qx + c_qx) + d_qx)
    qy = qy + h6 * (a_qy + 2.0 * (b_qy + c_qy) + d_qy)
    qz = qz + h6 * (a_qz + 2.0 * (b_qz + c_qz) + d_qz)
    inv_norm = 1.0 / sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    quaternion = (qw * inv_norm, qx * inv_norm, qy * inv_norm, qz * inv_norm)
    omega = (wx + h6 * (a_wx + 2.0 * (b_wx + c_wx) + d_wx),
             wy + h6 * (a_wy + 2.0 * (b_wy + c_wy) + d_wy),
             wz + h6 * (a_wz + 2.0 * (b_wz + c_wz) + d_wz))
    return position, velocity, quaternion, omega



def make_derivative(c: AirframeConstants):
    """Build f(vn, ve, vd, qw, qx, qy, qz, wx, wy, wz, u) = d/dt of the rigid state (v NED, q, omega).

    u = (wind n, e, d m/s; -2T/m, g - T/m m/s^2; tau_i/J_ii rad/s^2), see :func:`held_accelerations`,
    held over the stage. The airframe's constants live in the closure (fast local access).
    """
    neg_drag_n, neg_drag_e, neg_drag_d = c.neg_drag_per_kg
    gyro_x, gyro_y, gyro_z = c.gyroscopic

    def derivative(vn, ve, vd, qw, qx, qy, qz, wx, wy, wz, u):
        wind_n, wind_e, wind_d, neg_two_t_per_m, g_minus_t_per_m, ang_acc_x, ang_acc_y, ang_acc_z = u
        rel_n, rel_e, rel_d = vn - wind_n, ve - wind_e, vd - wind_d  # air-relative velocity
        half_wx, half_wy, half_wz = 0.5 * wx, 0.5 * wy, 0.5 * wz
        return (
            # dv/dt = -(T/m) R e3 + g e3 + delta/m; R e3 = (2(xz + wy), 2(yz - wx), 1 - 2(x^2 + y^2)); eq 22 drag
            neg_two_t_per_m * (qx * qz + qw * qy) + neg_drag_n * rel_n * abs(rel_n),
            neg_two_t_per_m * (qy * qz - qw * qx) + neg_drag_e * rel_e * abs(rel_e),
            g_minus_t_per_m - neg_two_t_per_m * (qx * qx + qy * qy) + neg_drag_d * rel_d * abs(rel_d),
            # quaternion kinematics dq/dt = 1/2 q (x) (0, omega)
            -qx * half_wx - qy * half_wy - qz * half_wz,
            qw * half_wx + qy * half_wz - qz * half_wy,
            qw * half_wy + qz * half_wx - qx * half_wz,
            qw * half_wz + qx * half_wy - qy * half_wx,
            # Euler's equations eq 11 with J diagonal (eq 12): domega/dt = J^-1 (tau - omega x J omega)
            ang_acc_x + gyro_x * wy * wz,
            ang_acc_y + gyro_y * wz * wx,
            ang_acc_z + gyro_z * wx * wy,
        )

    return derivative


__all__ = ["Airframe", "AirframeState", "AirframeConstants", "GROUND_Z_M", "airframe_constants", "drag_force",
           "euler_to_quaternion", "held_accelerations", "make_derivative", "quaternion_to_euler", "rk4_step",
           "rotation_matrix", "rotate_to_body", "rotor_wrench", "yaw_only"]
