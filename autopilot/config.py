"""The autopilot's one configuration tree (defaults: the paper's Section 5).

Per-channel gains are 6-tuples in :data:`autopilot.control.types.CHANNELS` order
``(x, y, z, roll, pitch, yaw)``. Load with :func:`load_config`; environment variables are
``AUTOPILOT_<SECTION>__<FIELD>``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields
from typing import Literal

from sitl_common.config import ConfigError, check, check_positive, load

Six = tuple[float, float, float, float, float, float]
CONTROLLER_NAMES = ("fxteso-asmc", "asmc-nodc", "neso-asmc")


@dataclass(frozen=True)
class FxtESOGains:
    """FxtESO eq 39. Default ``alpha_rule = "paper"``: the paper's stated α2 = 0.4, α3 = 0.1;
    ``"homogeneous"`` derives α2 = 2α1 − 1, α3 = 3α1 − 2 as the proof needs; β2, β3 always follow β1
    (docs/decisions.md D3)."""

    kappa1: Six = (10.0,) * 6
    kappa2: Six = (25.0,) * 6
    kappa3: Six = (25.0,) * 6
    eps1: Six = (10.0,) * 6
    eps2: Six = (25.0,) * 6
    eps3: Six = (25.0,) * 6
    alpha1: float = 0.75
    beta1: float = 1.2
    alpha_rule: Literal["homogeneous", "paper"] = "paper"
    chi: Six = (0.1,) * 6
    max_substeps: int = 64  # sub-steps per control period when the error is large
    initial_position_ned_m: tuple[float, float, float] = (0.0, 0.0, -0.1)
    initial_euler_rad: tuple[float, float, float] = (0.05, 0.05, 0.1)

    def validate(self) -> None:
        check_positive(self, "kappa1", "kappa2", "kappa3", "eps1", "eps2", "eps3")
        check_positive(self, "chi", allow_zero=True)
        check(2.0 / 3.0 < self.alpha1 < 1.0, "alpha1", "must be in (2/3, 1) so that alpha3 = 3*alpha1-2 > 0",
              self.alpha1)
        check(1.0 < self.beta1 < 1.5, "beta1", "must be in (1, 1.5)", self.beta1)
        check(1 <= self.max_substeps <= 4096, "max_substeps", "must be in [1, 4096]", self.max_substeps)

    @property
    def alphas(self) -> tuple[float, float, float]:
        if self.alpha_rule == "paper":
            return (self.alpha1, 0.4, 0.1)
        return (self.alpha1, 2 * self.alpha1 - 1, 3 * self.alpha1 - 2)

    @property
    def betas(self) -> tuple[float, float, float]:
        return (self.beta1, 2 * self.beta1 - 1, 3 * self.beta1 - 2)


@dataclass(frozen=True)
class ASMCGains:
    """Sliding surfaces (43), (50); auxiliary law (46); adaptive gain (47)."""

    lam: Six = (1.0, 1.0, 2.0, 8.0, 8.0, 2.0)  # λ
    k2: Six = (1.0, 1.0, 2.0, 6.0, 6.0, 0.1)  # K2
    k_rate: Six = (0.2, 0.3, 0.5, 0.5, 0.5, 0.3)  # k, adaptation rate
    mu: Six = (0.05,) * 6  # μ, adaptation threshold
    k_min: Six = (0.01, 0.01, 0.01, 0.1, 0.1, 0.01)
    command_filter_wn_rad_s: float = 20.0  # filter giving φ_d, θ_d and their derivatives (docs/control.md)
    command_filter_zeta: float = 1.0

    def validate(self) -> None:
        check_positive(self, "lam", "k2", "k_rate", "mu", "k_min", "command_filter_wn_rad_s", "command_filter_zeta")


@dataclass(frozen=True)
class NESOGains:
    """NESO-ASMC of Section 5.2, eqs 79-84."""

    q1: Six = (20.0,) * 6
    q2: Six = (247.0,) * 6
    q3: Six = (1500.0,) * 6
    fal_power: Six = (0.7,) * 6  # l
    fal_delta: Six = (0.05,) * 6  # Λ
    zeta3: Six = (0.01, 0.01, 0.2, 0.3, 0.3, 1.0)
    zeta4: Six = (0.5, 0.5, 3.0, 1.0, 1.0, 1.0)
    zeta_min: Six = (0.01, 0.01, 0.1, 0.1, 0.1, 0.1)
    mu: Six = (0.05,) * 6

    def validate(self) -> None:
        check_positive(self, "q1", "q2", "q3", "fal_delta", "zeta3", "zeta4", "zeta_min", "mu")
        check(all(0 < p <= 1 for p in self.fal_power), "fal_power", "must be in (0, 1]", self.fal_power)


@dataclass(frozen=True)
class VehicleModel:
    """What the controller believes about the airframe (m_u, not the plant's m) and its limits."""

    mass_kg: float = 1.75  # m_u, the nominal mass (the plant flies m = 2 kg)
    inertia_kgm2: tuple[float, float, float] = (0.0411, 0.0478, 0.0599)
    arm_length_m: float = 0.225
    thrust_coeff: float = 1.356e-5
    moment_coeff: float = 2.036e-7
    omega_max_rad_s: float = 1000.0
    gravity_mps2: float = 9.81
    thrust_min_n: float = 0.0
    thrust_max_n: float = 30.0  # the paper's |T_h| <= 30 N
    max_tilt_rad: float = math.radians(45.0)
    # Drag model of eq 22 believed by the wind estimate (autopilot/telemetry/schema.py); plant's defaults.
    drag_coeff: tuple[float, float, float] = (0.3, 0.3, 0.5)  # B_x, B_y, B_z
    drag_area_m2: tuple[float, float, float] = (0.1, 0.1, 0.2)  # A_x, A_y, A_z
    air_density_kgm3: float = 1.2
    idle_speed_fraction: float = 0.1  # armed on the ground: motors spin at this fraction of omega_max (MOT_SPIN_ARM)

    def validate(self) -> None:
        check(0.0 <= self.idle_speed_fraction < 0.5, "idle_speed_fraction", "must be in [0, 0.5)",
              self.idle_speed_fraction)
        check_positive(self, "mass_kg", "inertia_kgm2", "arm_length_m", "thrust_coeff", "moment_coeff",
                       "omega_max_rad_s", "gravity_mps2", "thrust_max_n", "max_tilt_rad",
                       "drag_coeff", "drag_area_m2", "air_density_kgm3")
        check_positive(self, "thrust_min_n", allow_zero=True)
        check(self.thrust_min_n < self.thrust_max_n, "thrust_max_n", "must exceed thrust_min_n", self.thrust_max_n)
        weight = self.mass_kg * self.gravity_mps2  # flyable: hover within the thrust limits, rotors lift it
        check(self.thrust_max_n > weight, "thrust_max_n",
              f"must exceed the nominal weight mass_kg*gravity_mps2 = {weight:.4g} N (no hover)", self.thrust_max_n)
        check(self.thrust_min_n < weight, "thrust_min_n",
              f"must be below the nominal weight mass_kg*gravity_mps2 = {weight:.4g} N (no descent)",
              self.thrust_min_n)
        check(4.0 * self.thrust_coeff * self.omega_max_rad_s ** 2 > weight, "thrust_coeff",
              f"4 rotors at omega_max_rad_s must lift the nominal weight {weight:.4g} N", self.thrust_coeff)
        check(self.max_tilt_rad < math.pi / 2, "max_tilt_rad", "must be < pi/2", self.max_tilt_rad)


@dataclass(frozen=True)
class ControlParams:
    name: str = "fxteso-asmc"
    rate_hz: float = 100.0

    def validate(self) -> None:
        check(self.name in CONTROLLER_NAMES, "name", f"unknown controller; choose one of {', '.join(CONTROLLER_NAMES)}",
              self.name)
        check_positive(self, "rate_hz")


@dataclass(frozen=True)
class HilParams:
    """The HIL link to the plant (docs/hil-contract.md; autopilot side in docs/autopilot.md)."""

    plant_host: str = "127.0.0.1"
    plant_port: int = 4560  # PX4's simulator port
    bind_host: str = "0.0.0.0"  # the autopilot's own HIL socket
    bind_port: int = 0  # 0 = any free port
    heartbeat_hz: float = 1.0
    plant_timeout_s: float = 2.0  # no HIL_SENSOR for this long: "plant lost"
    lockstep: bool = True  # set HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP in every reply
    rx_budget: int = 256  # datagrams drained per wake-up (bounds the work a flood can cause)
    restart_margin_s: float = 0.5  # a marked sample must go back more than this to be the plant's restart
    assemble_wait_s: float = 0.05  # wait this long for a HIL_SENSOR's late ATTITUDE/ODOMETRY before rejecting it
    held_run_warn_ticks: int = 10  # a run of this many held ticks (real-time plant) is a warning and a failsafe

    def validate(self) -> None:
        check(0 < self.plant_port < 65536, "plant_port", "must be a UDP port", self.plant_port)
        check(0 <= self.bind_port < 65536, "bind_port", "must be a UDP port (0 = any free port)", self.bind_port)
        check_positive(self, "heartbeat_hz", "plant_timeout_s", "rx_budget", "held_run_warn_ticks")
        check_positive(self, "restart_margin_s", "assemble_wait_s", allow_zero=True)


@dataclass(frozen=True)
class LogParams:
    """Flight logs: autopilot.csv, autopilot_timing.csv, autopilot.tlog in ``dir`` (empty: no files)."""

    dir: str = ""
    tlog: bool = True
    flush_rows: int = 500  # buffered CSV rows per write

    def validate(self) -> None:
        check_positive(self, "flush_rows")


@dataclass(frozen=True)
class RunParams:
    """What the process flies on its own: ``scenario = "paper"`` arms and flies eq 78 in Offboard from the first
    sample (autopilot.guidance.scenarios); the process exits when the scenario ends."""

    scenario: Literal["none", "paper"] = "none"
    duration_s: float = 0.0  # length of the scenario (s of vehicle time); 0 = the scenario's own (paper: 60 s)
    seed: int = 0  # recorded with the logs (the autopilot itself draws no random numbers)

    def validate(self) -> None:
        check(self.seed >= 0, "seed", "must be >= 0", self.seed)
        check(math.isfinite(self.duration_s) and self.duration_s >= 0.0, "duration_s", "must be >= 0 (0: the "
              "scenario's own length)", self.duration_s)


@dataclass(frozen=True)
class ZenohRates:
    """Publication rate per topic of the Zenoh bridge, Hz (wall clock); 0 disables a topic (docs/zenoh.md)."""

    state_hz: float = 50.0
    attitude_hz: float = 50.0
    position_hz: float = 50.0
    estimator_hz: float = 20.0
    controller_hz: float = 20.0
    wind_hz: float = 10.0
    timing_hz: float = 1.0
    status_hz: float = 2.0
    mavlink_hz: float = 10.0  # ceiling per MAVLink message type (sitl/<vehicle>/mavlink/<MSG>)

    def validate(self) -> None:
        check_positive(self, *(f.name for f in fields(self)), allow_zero=True)


@dataclass(frozen=True)
class ZenohParams:
    """Zenoh telemetry bridge (docs/zenoh.md). Default: peer listening on tcp/127.0.0.1:7447, no multicast;
    ``connect`` (or a json5 ``config_file`` / $ZENOH_CONFIG) joins a router instead."""

    enabled: bool = True
    vehicle: str = "1"  # key space sitl/<vehicle>/...
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    config_file: str = ""  # json5 zenoh config; empty: $ZENOH_CONFIG if set, else the built-in default
    queue_size: int = 1024  # bounded publish queue (oldest dropped)
    rates: ZenohRates = field(default_factory=ZenohRates)

    def validate(self) -> None:
        check(bool(re.fullmatch(r"[A-Za-z0-9_-]+", self.vehicle)), "vehicle",
              "must be letters, digits, '_' or '-' (one key chunk)", self.vehicle)
        for name in ("listen", "connect"):
            for i, ep in enumerate(getattr(self, name)):
                check(bool(re.fullmatch(r"[a-z0-9]+/\S+", ep)), f"{name}[{i}]",
                      "must be a zenoh endpoint like tcp/HOST:7447", ep)
        check(1 <= self.queue_size <= 1_000_000, "queue_size", "must be in [1, 1000000]", self.queue_size)


@dataclass(frozen=True)
class GuidanceParams:
    """Smooth references between waypoints (autopilot/guidance/waypoints.py); PX4's parameter in comments."""

    cruise_speed_mps: float = 5.0  # horizontal, MPC_XY_CRUISE
    max_speed_mps: float = 12.0  # cap of DO_CHANGE_SPEED / DO_REPOSITION speeds, MPC_XY_VEL_MAX
    climb_speed_mps: float = 3.0  # MPC_Z_VEL_MAX_UP
    descent_speed_mps: float = 1.5  # MPC_Z_VEL_MAX_DN
    acc_hor_mps2: float = 2.0  # MPC_ACC_HOR
    acc_vert_mps2: float = 1.5  # MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX
    yaw_rate_max_rad_s: float = math.radians(45.0)  # MPC_YAWRAUTO_MAX
    yaw_acc_max_rad_s2: float = math.radians(90.0)
    face_along_track: bool = True  # MPC_YAW_MODE 0: head towards the waypoint when it gives no yaw
    yaw_track_min_dist_m: float = 2.0  # shorter legs keep the heading
    acceptance_radius_m: float = 1.0  # NAV_ACC_RAD, for items that give none
    # streamed setpoints (Offboard, Position mode sticks, Orbit: autopilot/guidance/tracking.py)
    jerk_max_mps3: float = 4.0  # MPC_JERK_AUTO: how fast the tracked reference's acceleration may change
    stick_deadzone: float = 0.1  # MPC_HOLD_DZ: stick deflection (fraction of full) read as centred
    orbit_radius_max_m: float = 1000.0  # MC_ORBIT_RAD_MAX
    orbit_speed_mps: float = 1.0  # DO_ORBIT's speed when it gives none (PX4's FlightTaskOrbit default)

    def validate(self) -> None:
        check_positive(self, "cruise_speed_mps", "max_speed_mps", "climb_speed_mps", "descent_speed_mps",
                       "acc_hor_mps2", "acc_vert_mps2", "yaw_rate_max_rad_s", "yaw_acc_max_rad_s2",
                       "acceptance_radius_m", "jerk_max_mps3", "orbit_radius_max_m", "orbit_speed_mps")
        check(0.0 <= self.stick_deadzone < 0.5, "stick_deadzone", "must be in [0, 0.5)", self.stick_deadzone)
        check(self.orbit_radius_max_m >= 1.0, "orbit_radius_max_m", "must be >= 1 m (the smallest orbit)",
              self.orbit_radius_max_m)
        check_positive(self, "yaw_track_min_dist_m", allow_zero=True)
        check(self.cruise_speed_mps <= self.max_speed_mps, "cruise_speed_mps", "must not exceed max_speed_mps",
              self.cruise_speed_mps)


@dataclass(frozen=True)
class CommanderParams:
    """Modes, arming and landed-state detection (autopilot/vehicle/commander.py, landed.py)."""

    takeoff_alt_m: float = 2.5  # above home, MIS_TAKEOFF_ALT (MAVSDK's set_takeoff_altitude)
    takeoff_speed_mps: float = 1.5  # MPC_TKO_SPEED
    land_speed_mps: float = 0.7  # final descent, MPC_LAND_SPEED
    land_slow_alt_m: float = 4.0  # descend at descent_speed_mps down to this height, MPC_LAND_ALT2
    rtl_return_alt_m: float = 30.0  # RTL_RETURN_ALT (MAVSDK's set_return_to_launch_altitude), above the destination
    rtl_min_dist_m: float = 10.0  # RTL_MIN_DIST: closer (horizontally) to the destination, the return altitude
    # follows the RTL_CONE_ANG cone (over the destination: no climb)
    rtl_cone_angle_deg: int = 45  # RTL_CONE_ANG: half angle of that cone [deg], 0 off (always RTL_RETURN_ALT)
    disarm_land_s: float = 2.0  # auto-disarm after touchdown, COM_DISARM_LAND
    disarm_preflight_s: float = 10.0  # auto-disarm when armed but never took off; 0 = never, COM_DISARM_PRFLT
    land_vz_max_mps: float = 0.25  # landed: |vz| below, LNDMC_Z_VEL_MAX
    land_vxy_max_mps: float = 1.0  # landed: horizontal speed below, LNDMC_XY_VEL_MAX
    land_thrust_ratio: float = 0.5  # landed: thrust below this fraction of the hover thrust
    land_detect_s: float = 1.0  # ... all of it for this long, LNDMC_TRIG_TIME
    land_alt_max_m: float = 2.0  # never "landed" higher than this above home, LNDMC_ALT_MAX
    takeoff_detect_alt_m: float = 0.3  # in air once this far above the ground it stood on
    critical_params_armed: bool = False  # COM_PARAM_ARMED: flight-critical parameters settable while armed

    def validate(self) -> None:
        check_positive(self, "takeoff_alt_m", "takeoff_speed_mps", "land_speed_mps", "land_slow_alt_m",
                       "rtl_return_alt_m", "land_vz_max_mps", "land_vxy_max_mps", "land_thrust_ratio",
                       "land_detect_s", "land_alt_max_m", "takeoff_detect_alt_m")
        check_positive(self, "disarm_land_s", "disarm_preflight_s", "rtl_min_dist_m", allow_zero=True)
        check(0 <= self.rtl_cone_angle_deg <= 90, "rtl_cone_angle_deg", "must be in [0, 90]",
              self.rtl_cone_angle_deg)
        check(self.land_thrust_ratio < 1.0, "land_thrust_ratio", "must be < 1", self.land_thrust_ratio)


#: Failsafe action codes (PX4's NAV_DLL_ACT numbering): 0 none (warn only), 1 hold, 2 return, 3 land.
FAILSAFE_ACTIONS = (0, 1, 2, 3)
#: GF_ACTION values (PX4's): 0 none, 1 warning, 2 hold, 3 return, 4 terminate (flown as land), 5 land.
GEOFENCE_ACTIONS = (0, 1, 2, 3, 4, 5)


@dataclass(frozen=True)
class FailsafeParams:
    """GCS link, sensor stream and battery failsafes (autopilot/vehicle/failsafe.py)."""

    gcs_loss_timeout_s: float = 10.0  # no GCS heartbeat this long: link lost (applied by the app), COM_DL_LOSS_T
    gcs_loss_action: int = 2  # NAV_DLL_ACT: 0 none, 1 hold, 2 return, 3 land
    sensor_timeout_s: float = 0.5  # no fresh measurement this long: sensors lost (applied by the app)
    sensor_loss_descent_mps: float = 1.0  # the open-loop descent speed aimed at
    sensor_loss_thrust_step: float = 0.1  # thrust change, fraction of hover thrust, to reach that speed
    sensor_loss_disarm_factor: float = 2.0  # disarm after factor x (height / speed) + 2 s of open-loop descent
    battery_low: float = 0.15  # remaining fraction: warning, arming refused, BAT_LOW_THR
    battery_critical: float = 0.07  # remaining fraction: battery_action, BAT_CRIT_THR
    battery_action: int = 2  # at critical: 0 warn, 1 hold, 2 return, 3 land
    offboard_loss_timeout_s: float = 1.0  # newest offboard setpoint older than this: stream lost, COM_OF_LOSS_T
    offboard_loss_action: int = 1  # COM_OBL_RC_ACT (here in NAV_DLL_ACT numbering): 0 none, 1 hold, 2 return, 3 land
    manual_loss_timeout_s: float = 0.5  # no MANUAL_CONTROL this long: sticks lost, COM_RC_LOSS_T
    manual_loss_action: int = 2  # NAV_RCL_ACT (in Position mode): 0 none, 1 hold, 2 return, 3 land
    geofence_action: int = 2  # GF_ACTION (PX4's values): 0 none, 1 warning, 2 hold, 3 return, 4 terminate
    # (flown as land), 5 land
    geofence_max_hor_dist_m: float = 0.0  # GF_MAX_HOR_DIST: farthest horizontal distance from home [m], 0 off
    geofence_max_ver_dist_m: float = 0.0  # GF_MAX_VER_DIST: highest height above home [m], 0 off

    def validate(self) -> None:
        check_positive(self, "gcs_loss_timeout_s", "sensor_timeout_s", "sensor_loss_descent_mps",
                       "sensor_loss_thrust_step", "sensor_loss_disarm_factor")
        check(self.gcs_loss_action in FAILSAFE_ACTIONS, "gcs_loss_action", "must be 0 none, 1 hold, 2 return or 3 land",
              self.gcs_loss_action)
        check(self.battery_action in FAILSAFE_ACTIONS, "battery_action", "must be 0 warn, 1 hold, 2 return or 3 land",
              self.battery_action)
        check_positive(self, "offboard_loss_timeout_s", "manual_loss_timeout_s")
        for name in ("offboard_loss_action", "manual_loss_action"):
            check(getattr(self, name) in FAILSAFE_ACTIONS, name, "must be 0 none, 1 hold, 2 return or 3 land",
                  getattr(self, name))
        check(self.geofence_action in GEOFENCE_ACTIONS, "geofence_action",
              "must be 0 none, 1 warning, 2 hold, 3 return, 4 terminate (land) or 5 land", self.geofence_action)
        check_positive(self, "geofence_max_hor_dist_m", "geofence_max_ver_dist_m", allow_zero=True)
        check(self.sensor_loss_thrust_step < 0.5, "sensor_loss_thrust_step", "must be < 0.5",
              self.sensor_loss_thrust_step)
        check(0.0 <= self.battery_critical < self.battery_low < 1.0, "battery_low",
              "must satisfy 0 <= battery_critical < battery_low < 1", self.battery_low)


@dataclass(frozen=True)
class BatteryParams:
    """Simulated battery drained by motor power (autopilot/vehicle/battery.py)."""

    cells: int = 4  # series LiPo cells, BAT1_N_CELLS
    capacity_mah: float = 5000.0  # BAT1_CAPACITY
    internal_resistance_ohm: float = 0.02  # pack, BAT1_R_INTERNAL
    efficiency: float = 0.7  # mechanical rotor power / electrical power (motors + ESCs)
    avionics_current_a: float = 0.5
    min_remaining: float = 0.0  # never drains below this fraction (PX4 SITL's SIM_BAT_MIN_PCT / 100)

    def validate(self) -> None:
        check(1 <= self.cells <= 14, "cells", "must be in [1, 14]", self.cells)
        check_positive(self, "capacity_mah", "efficiency")
        check_positive(self, "internal_resistance_ohm", "avionics_current_a", allow_zero=True)
        check(self.efficiency <= 1.0, "efficiency", "must be <= 1", self.efficiency)
        check(0.0 <= self.min_remaining < 1.0, "min_remaining", "must be in [0, 1)", self.min_remaining)


@dataclass(frozen=True)
class GcsRates:
    """Telemetry stream rates to ground stations, Hz of wall-clock time; 0 disables (docs/gcs-telemetry.md)."""

    heartbeat_hz: float = 1.0
    sys_status_hz: float = 1.0
    attitude_hz: float = 20.0
    attitude_quaternion_hz: float = 10.0
    local_position_ned_hz: float = 10.0
    global_position_int_hz: float = 10.0
    gps_raw_int_hz: float = 2.0
    vfr_hud_hz: float = 4.0
    altitude_hz: float = 4.0
    home_position_hz: float = 0.5
    extended_sys_state_hz: float = 2.0
    battery_status_hz: float = 1.0
    system_time_hz: float = 1.0
    wind_cov_hz: float = 2.0
    mission_current_hz: float = 1.0
    highres_imu_hz: float = 0.0  # off unless asked for (MAVSDK's set_rate_imu: SET_MESSAGE_INTERVAL 105)

    def validate(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            check(0.0 <= value <= 100.0, f.name, "must be in [0, 100] Hz (0 = off)", value)
        check(self.heartbeat_hz >= 0.1, "heartbeat_hz", "must be >= 0.1 Hz (ground stations time out)",
              self.heartbeat_hz)


#: ``gcs.profile`` values: the interface the GCS link presents (autopilot.mavlink.profile).
GCS_PROFILES = ("px4", "generic")


@dataclass(frozen=True)
class GcsParams:
    """Ground-station link (autopilot/mavlink/gcs.py): one UDP socket, PX4 SITL's ports by default."""

    enabled: bool = True
    profile: str = "px4"  # px4: PX4's MAVLink interface emulated (docs/px4-interface.md); generic: today's
    system_id: int = 1  # the vehicle's MAVLink sysid on every link, MAV_SYS_ID (sitl up --vehicles N: 1..N)
    listen_host: str = "127.0.0.1"  # loopback unless configured (compose: 0.0.0.0); docs/security.md
    listen_port: int = 18570  # PX4 SITL's GCS-link port; 0 = any free port; in use: any free port, warned
    outputs: tuple[str, ...] = ("127.0.0.1:14550", "127.0.0.1:14540")  # QGroundControl, MAVSDK/APIs
    max_peers: int = 8  # ground stations that spoke first, answered and sent telemetry
    peer_timeout_s: float = 10.0  # a peer silent this long is forgotten (outputs are always kept)
    rx_budget: int = 16  # datagrams handled per loop turn (bounds how long a flood can delay a HIL reply)
    param_file: str = ""  # accepted PARAM_SETs saved here and reloaded at start; empty: not saved (sitl up saves)
    #: MAVLink 2 signing key file (a passphrase or 64 hex digits; docs/security.md): set → frames signed, unsigned
    #: ones refused; empty: no key until a SETUP_SIGNING from loopback installs one (kept in memory)
    signing_key_file: str = ""
    rates: GcsRates = field(default_factory=GcsRates)

    def validate(self) -> None:
        check(self.profile in GCS_PROFILES, "profile", f"must be one of {', '.join(GCS_PROFILES)}", self.profile)
        check(1 <= self.system_id <= 254, "system_id", "must be in [1, 254] (0 is broadcast, 255 the GCS's)",
              self.system_id)
        check(0 <= self.listen_port < 65536, "listen_port", "must be a UDP port (0 = any free port)",
              self.listen_port)
        for i, out in enumerate(self.outputs):
            host, sep, port = out.rpartition(":")
            check(bool(sep and host and port.isdigit() and 0 < int(port) < 65536), f"outputs[{i}]",
                  "must be HOST:PORT", out)
        check(1 <= self.max_peers <= 64, "max_peers", "must be in [1, 64]", self.max_peers)
        check_positive(self, "peer_timeout_s", "rx_budget")


@dataclass(frozen=True)
class AutopilotConfig:
    controller: ControlParams = field(default_factory=ControlParams)
    fxteso: FxtESOGains = field(default_factory=FxtESOGains)
    asmc: ASMCGains = field(default_factory=ASMCGains)
    neso: NESOGains = field(default_factory=NESOGains)
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    hil: HilParams = field(default_factory=HilParams)
    log: LogParams = field(default_factory=LogParams)
    run: RunParams = field(default_factory=RunParams)
    zenoh: ZenohParams = field(default_factory=ZenohParams)
    guidance: GuidanceParams = field(default_factory=GuidanceParams)
    commander: CommanderParams = field(default_factory=CommanderParams)
    failsafe: FailsafeParams = field(default_factory=FailsafeParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    gcs: GcsParams = field(default_factory=GcsParams)


def load_config(path=None, *, overrides=None, environ=None) -> AutopilotConfig:
    """Defaults < TOML file < ``AUTOPILOT_*`` environment < overrides; raises ConfigError."""
    return load(AutopilotConfig, path, env_prefix="AUTOPILOT", environ=environ, overrides=overrides)


__all__ = ["AutopilotConfig", "ControlParams", "FxtESOGains", "ASMCGains", "NESOGains", "VehicleModel",
           "HilParams", "LogParams", "RunParams", "ZenohParams", "ZenohRates",
           "GuidanceParams", "CommanderParams", "FailsafeParams",
           "BatteryParams", "GcsParams", "GcsRates", "FAILSAFE_ACTIONS", "CONTROLLER_NAMES", "load_config", "ConfigError"]
