"""The plant's one configuration tree (defaults: the paper's Section 5).

Load with :func:`load_config`; TOML sections mirror the dataclasses, environment variables
are ``SITL_PLANT_<SECTION>__<FIELD>`` (e.g. ``SITL_PLANT_WIND__INTENSITY=moderate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

from sitl_common.config import ConfigError, check, check_positive, load

KNOT_MPS = 0.514444
W20_PRESETS_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}


@dataclass(frozen=True)
class AirframeParams:
    """Rigid body, rotors and drag (eqs 7-15, 22)."""

    mass_kg: float = 2.0
    inertia_kgm2: tuple[float, float, float] = (0.0411, 0.0478, 0.0599)  # Jxx, Jyy, Jzz
    arm_length_m: float = 0.225
    thrust_coeff: float = 1.356e-5  # C_T, N/(rad/s)^2
    moment_coeff: float = 2.036e-7  # C_tau, N m/(rad/s)^2
    omega_max_rad_s: float = 1000.0
    motor_time_constant_s: float = 0.0  # first-order motor lag; 0 = ideal motors
    drag_coeff: tuple[float, float, float] = (0.3, 0.3, 0.5)  # B_x, B_y, B_z
    drag_area_m2: tuple[float, float, float] = (0.1, 0.1, 0.2)  # A_x, A_y, A_z
    air_density_kgm3: float = 1.2
    gravity_mps2: float = 9.81

    def validate(self) -> None:
        check_positive(self, "mass_kg", "inertia_kgm2", "arm_length_m", "thrust_coeff", "moment_coeff",
                       "omega_max_rad_s", "air_density_kgm3", "gravity_mps2")
        check_positive(self, "motor_time_constant_s", "drag_coeff", "drag_area_m2", allow_zero=True)


@dataclass(frozen=True)
class WindParams:
    """Mean wind + Von Karman turbulence (eqs 23-31)."""

    mean_ned_mps: tuple[float, float, float] = (-8.0, 10.0, 6.0)
    intensity: Literal["none", "light", "moderate", "severe", "custom"] = "severe"
    w20_kt: float = 45.0  # used when intensity == "custom"
    altitude_units: Literal["paper", "handbook"] = "paper"  # paper: metres into eqs 27-30; handbook: feet
    min_altitude_m: float = 3.048  # MIL-HDBK-1797 floors altitude at 10 ft
    min_airspeed_mps: float = 1.0  # keeps L/V finite when hovering in still air
    # two-sided intensity of the forming filters' white noise: pi gives PSD |H|^2, sigma of eqs 29-30;
    # 1.0 = unit-power noise (Simulink style), every sigma x 1/sqrt(pi); see docs/wind.md
    white_noise_intensity: float = math.pi

    def validate(self) -> None:
        check_positive(self, "w20_kt", "min_altitude_m", "min_airspeed_mps", "white_noise_intensity",
                       allow_zero=False)

    @property
    def w20_mps(self) -> float:
        """W20 (wind speed at 20 ft) in m/s; 0 when turbulence is off."""
        if self.intensity == "none":
            return 0.0
        kt = self.w20_kt if self.intensity == "custom" else W20_PRESETS_KT[self.intensity]
        return kt * KNOT_MPS


@dataclass(frozen=True)
class SensorParams:
    """Noise of the outputs (defaults: the paper's Figure 4) and of the IMU, baro, mag, GPS."""

    position_noise_mean_m: float = 0.005
    position_noise_std_m: float = 0.001
    attitude_noise_mean_rad: float = 0.001
    attitude_noise_std_rad: float = 0.001
    gyro_noise_std_rad_s: float = 0.003
    accel_noise_std_mps2: float = 0.05
    baro_noise_std_hpa: float = 0.01
    mag_noise_std_gauss: float = 0.002
    gps_noise_std_m: float = 0.3
    gps_velocity_noise_std_mps: float = 0.05
    gps_rate_hz: float = 10.0
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    temperature_c: float = 15.0
    mag_field_ned_gauss: tuple[float, float, float] = (0.21, 0.015, 0.43)  # near Zurich
    # multiplies every noise mean and standard deviation above (y - truth scales by it); 0 = perfect sensors
    noise_scale: float = 1.0

    def validate(self) -> None:
        check_positive(self, "noise_scale", allow_zero=True)
        check_positive(self, "position_noise_std_m", "attitude_noise_std_rad", "gyro_noise_std_rad_s",
                       "accel_noise_std_mps2", "baro_noise_std_hpa", "mag_noise_std_gauss",
                       "gps_noise_std_m", "gps_velocity_noise_std_mps", allow_zero=True)
        check_positive(self, "gps_rate_hz")
        check(-90.0 <= self.home_lat_deg <= 90.0, "home_lat_deg", "must be within [-90, 90]", self.home_lat_deg)
        check(-180.0 <= self.home_lon_deg <= 180.0, "home_lon_deg", "must be within [-180, 180]", self.home_lon_deg)

    def scaled_noise(self) -> "SensorParams":
        """These parameters with every noise mean and sd multiplied by ``noise_scale`` (then 1)."""
        if self.noise_scale == 1.0:
            return self
        return replace(self, noise_scale=1.0, **{name: getattr(self, name) * self.noise_scale
                                                 for name in _NOISE_FIELDS})


_NOISE_FIELDS = ("position_noise_mean_m", "position_noise_std_m", "attitude_noise_mean_rad", "attitude_noise_std_rad",
                 "gyro_noise_std_rad_s", "accel_noise_std_mps2", "baro_noise_std_hpa", "mag_noise_std_gauss",
                 "gps_noise_std_m", "gps_velocity_noise_std_mps")


@dataclass(frozen=True)
class SimParams:
    """Rates, duration and the seed every random stream derives from."""

    control_rate_hz: float = 100.0
    plant_rate_hz: float = 400.0
    seed: int = 0
    initial_position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def validate(self) -> None:
        check_positive(self, "control_rate_hz", "plant_rate_hz")
        ratio = self.plant_rate_hz / self.control_rate_hz
        check(ratio >= 1 and math.isclose(ratio, round(ratio), abs_tol=1e-9), "plant_rate_hz",
              f"must be a whole multiple of control_rate_hz ({self.control_rate_hz:g} Hz)", self.plant_rate_hz)
        check(self.seed >= 0, "seed", "must be >= 0", self.seed)

    @property
    def substeps(self) -> int:
        return int(round(self.plant_rate_hz / self.control_rate_hz))


#: The plant's clocks (docs/hil-contract.md §Clocks).
CLOCKS = ("lockstep", "paced", "realtime")


@dataclass(frozen=True)
class LinkParams:
    """The plant's MAVLink HIL edge (see docs/hil-contract.md)."""

    listen_host: str = "127.0.0.1"  # loopback unless configured (compose: 0.0.0.0)
    listen_port: int = 4560
    # lockstep: step on each reply, as fast as both processes go; paced: lockstep paced to the wall clock at
    # speed_factor (PX4's lockstep with PX4_SIM_SPEED_FACTOR); realtime: free-running, a late reply is a held tick
    clock: Literal["lockstep", "paced", "realtime"] = "lockstep"
    speed_factor: float = 1.0  # wall-clock pacing factor of paced and realtime, like PX4_SIM_SPEED_FACTOR
    peer_timeout_s: float = 2.0
    resend_interval_s: float = 0.5  # while no reply: resend the current tick's packets (2 Hz)
    takeover_silence_s: float = 2.0  # another autopilot takes over only after the peer was silent this long
    restart_on_peer_change: bool = False  # a new autopilot address restarts the flight from t = 0
    held_run_warn_ticks: int = 10  # realtime: this many held ticks in a row give one warning line per run
    rx_budget: int = 256  # datagrams drained per socket read burst (bounds work per wait)
    duration_s: float = 0.0  # stop after this much simulated time; 0 = run until signalled

    def validate(self) -> None:
        check(0 <= self.listen_port < 65536, "listen_port", "must be a UDP port (0 = any free port)",
              self.listen_port)
        check_positive(self, "speed_factor", "peer_timeout_s", "resend_interval_s", "takeover_silence_s",
                       "held_run_warn_ticks", "rx_budget")
        check_positive(self, "duration_s", allow_zero=True)

    @property
    def lockstep(self) -> bool:
        """The plant waits for each tick's reply (lockstep and paced)."""
        return self.clock != "realtime"

    @property
    def paced(self) -> bool:
        """Ticks follow the wall clock (paced and realtime)."""
        return self.clock != "lockstep"


@dataclass(frozen=True)
class CrashParams:
    """What the plant's truth calls a crash (counted, one line each, in plant_summary.json)."""

    tilt_limit_deg: float = 60.0  # body z-axis this far from the vertical, in the air
    impact_speed_mps: float = 2.5  # touching the ground faster than this (speed just before contact)

    def validate(self) -> None:
        check(0.0 < self.tilt_limit_deg <= 180.0, "tilt_limit_deg", "must be within (0, 180]", self.tilt_limit_deg)
        check_positive(self, "impact_speed_mps")


@dataclass(frozen=True)
class LogParams:
    """The plant's logs (docs/hil-contract.md): plant.csv, plant_timing.csv, plant.tlog, plant_summary.json."""

    dir: str = ""  # empty: no log files (the summary is still printed)
    flush_rows: int = 1000  # buffered rows per write
    tlog: bool = True

    def validate(self) -> None:
        check_positive(self, "flush_rows")


@dataclass(frozen=True)
class PlantConfig:
    airframe: AirframeParams = field(default_factory=AirframeParams)
    wind: WindParams = field(default_factory=WindParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    sim: SimParams = field(default_factory=SimParams)
    link: LinkParams = field(default_factory=LinkParams)
    crash: CrashParams = field(default_factory=CrashParams)
    log: LogParams = field(default_factory=LogParams)


def load_config(path=None, *, overrides=None, environ=None) -> PlantConfig:
    """Defaults < TOML file < ``SITL_PLANT_*`` environment < overrides; raises ConfigError."""
    return load(PlantConfig, path, env_prefix="SITL_PLANT", environ=environ, overrides=overrides)


__all__ = ["AirframeParams", "WindParams", "SensorParams", "SimParams", "LinkParams", "CrashParams", "CLOCKS",
           "LogParams", "PlantConfig",
           "load_config", "ConfigError", "KNOT_MPS", "W20_PRESETS_KT"]
