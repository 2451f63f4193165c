"""MAVLink parameter microservice: every tunable of the autopilot's config tree as a parameter.

:data:`PARAM_TABLE` declares each parameter (id ≤ 16 chars, MAV_PARAM_TYPE_REAL32 or _INT32, range,
description, path into :class:`autopilot.config.AutopilotConfig`); defaults are the config's own.
:class:`ParamStore` is the typed view onto the config tree (validated writes, atomic persistence);
:class:`ParamService` speaks the protocol (PARAM_REQUEST_LIST paced, PARAM_REQUEST_READ by id or index,
PARAM_SET always answered with the current value, broadcast). INT32 values travel *bytewise* in the
float field in the px4 profile (AUTOPILOT_VERSION declares PARAM_ENCODE_BYTEWISE), as their float value
(C-cast, PARAM_ENCODE_C_CAST) in the generic one. See docs/gcs-protocols.md, docs/px4-interface.md §4.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.config import CONTROLLER_NAMES, AutopilotConfig
from autopilot.control.types import CHANNELS
from autopilot.mavlink import px4_params
from autopilot.mavlink.param_file import ParamFile
from autopilot.mavlink.px4_params import BATTERY_ACTION_TO_PX4
from autopilot.mavlink.service import Peer, SendFn, addressed_to_us
from autopilot.mavlink.statustext import statustext
from sitl_common.config import ConfigError, from_dict, to_dict

log = logging.getLogger(__name__)

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
INT32 = mavlink2.MAV_PARAM_TYPE_INT32

#: Parameter-id suffix of each per-channel gain, in :data:`CHANNELS` order.
CHANNEL_TAGS = ("X", "Y", "Z", "ROLL", "PITCH", "YAW")
assert len(CHANNEL_TAGS) == len(CHANNELS)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``path`` is the dotted config field, ``index`` the element of a tuple field.

    INT32 parameters map integer and bool fields, string fields through ``choices`` (the value is the
    index), and float fields marked ``whole`` (whole values only: PX4's INT32 seconds, e.g. COM_DL_LOSS_T).
    ``wire_values`` maps an integer field to a numbering of another flight stack's (``(field, wire)``
    pairs; a field value without a pair is sent as itself). ``const`` makes a read-only parameter with no
    config field (``path`` empty): PX4 parameters ground stations check (SYS_AUTOSTART …); a PARAM_SET of
    another value is refused. ``live=False`` marks a value the app applies at the next start.
    """

    id: str
    path: str
    type: int
    min: float
    max: float
    description: str
    index: int | None = None
    choices: tuple[str, ...] = ()
    live: bool = True
    scale: float = 1.0  # wire value = field value * scale (e.g. rad -> deg for PX4-named params)
    wire_values: tuple[tuple[int, int], ...] = ()
    const: float | int | None = None
    whole: bool = False


def _real(pid: str, path: str, lo: float, hi: float, desc: str, index: int | None = None, live: bool = True,
          scale: float = 1.0):
    return ParamSpec(pid, path, REAL32, lo, hi, desc, index, live=live, scale=scale)


def _int(pid: str, path: str, lo: int, hi: int, desc: str, live: bool = True):
    return ParamSpec(pid, path, INT32, lo, hi, desc, live=live)


def _choice(pid: str, path: str, choices: tuple[str, ...], desc: str, live: bool = True):
    return ParamSpec(pid, path, INT32, 0, len(choices) - 1,
                     f"{desc}: " + ", ".join(f"{i}={c}" for i, c in enumerate(choices)), choices=choices, live=live)


def _per_channel(prefix: str, path: str, lo: float, hi: float, desc: str) -> list[ParamSpec]:
    """Six REAL32 parameters ``PREFIX_X … PREFIX_YAW`` for a per-channel 6-tuple."""
    return [_real(f"{prefix}_{tag}", path, lo, hi, f"{desc}, {ch} channel", i)
            for i, (tag, ch) in enumerate(zip(CHANNEL_TAGS, CHANNELS))]


def _per_element(ids: Iterable[str], path: str, lo: float, hi: float, desc: str, names: Iterable[str]):
    return [_real(pid, path, lo, hi, f"{desc} ({name})", i) for i, (pid, name) in enumerate(zip(ids, names))]


_DEG = 180.0 / math.pi  # scale of a parameter in degrees over a field in radians
_POS = 1e-6  # lower bound of a strictly positive gain (the config's validate() enforces > 0)

#: Every tunable of AutopilotConfig, in PARAM_VALUE index order.
PARAM_TABLE: tuple[ParamSpec, ...] = tuple([
    _choice("CTRL_TYPE", "controller.name", CONTROLLER_NAMES, "Controller", live=False),
    _real("CTRL_RATE_HZ", "controller.rate_hz", 10.0, 1000.0, "Control loop rate [Hz]", live=False),
    # FxtESO, eq 39
    *_per_channel("ESO_K1", "fxteso.kappa1", _POS, 1e4, "FxtESO kappa1 (eq 39)"),
    *_per_channel("ESO_K2", "fxteso.kappa2", _POS, 1e5, "FxtESO kappa2 (eq 39)"),
    *_per_channel("ESO_K3", "fxteso.kappa3", _POS, 1e6, "FxtESO kappa3 (eq 39)"),
    *_per_channel("ESO_E1", "fxteso.eps1", _POS, 1e4, "FxtESO epsilon1 (eq 39)"),
    *_per_channel("ESO_E2", "fxteso.eps2", _POS, 1e5, "FxtESO epsilon2 (eq 39)"),
    *_per_channel("ESO_E3", "fxteso.eps3", _POS, 1e6, "FxtESO epsilon3 (eq 39)"),
    _real("ESO_ALPHA1", "fxteso.alpha1", 0.67, 0.99, "FxtESO alpha1, in (2/3, 1) (eq 39)"),
    _real("ESO_BETA1", "fxteso.beta1", 1.01, 1.49, "FxtESO beta1, in (1, 1.5) (eq 39)"),
    _choice("ESO_ALPHA_RULE", "fxteso.alpha_rule", ("homogeneous", "paper"), "FxtESO alpha2/alpha3 rule"),
    *_per_channel("ESO_CHI", "fxteso.chi", 0.0, 10.0, "FxtESO switching threshold chi"),
    _int("ESO_SUBSTEPS", "fxteso.max_substeps", 1, 4096, "FxtESO max sub-steps per control period"),
    *_per_element(("ESO_X0_N", "ESO_X0_E", "ESO_X0_D"), "fxteso.initial_position_ned_m", -1e4, 1e4,
                  "FxtESO initial position [m]", ("north", "east", "down")),
    *_per_element(("ESO_X0_ROLL", "ESO_X0_PITCH", "ESO_X0_YAW"), "fxteso.initial_euler_rad", -math.pi, math.pi,
                  "FxtESO initial attitude [rad]", ("roll", "pitch", "yaw")),
    # ASMC, eqs 43-47, 50
    *_per_channel("ASMC_LAM", "asmc.lam", _POS, 1e3, "ASMC sliding-surface slope lambda (eqs 43, 50)"),
    *_per_channel("ASMC_K2", "asmc.k2", _POS, 1e3, "ASMC gain K2 (eq 46)"),
    *_per_channel("ASMC_KR", "asmc.k_rate", _POS, 1e3, "ASMC adaptation rate k (eq 47)"),
    *_per_channel("ASMC_MU", "asmc.mu", _POS, 10.0, "ASMC adaptation threshold mu (eq 47)"),
    *_per_channel("ASMC_KMIN", "asmc.k_min", _POS, 1e3, "ASMC adaptive-gain floor K1_min (eq 47)"),
    _real("ASMC_CF_WN", "asmc.command_filter_wn_rad_s", _POS, 1e3, "Attitude command filter natural freq [rad/s]"),
    _real("ASMC_CF_ZETA", "asmc.command_filter_zeta", _POS, 10.0, "Attitude command filter damping"),
    # NESO-ASMC, eqs 79-84
    *_per_channel("NESO_Q1", "neso.q1", _POS, 1e4, "NESO gain q1 (eq 79)"),
    *_per_channel("NESO_Q2", "neso.q2", _POS, 1e5, "NESO gain q2 (eq 79)"),
    *_per_channel("NESO_Q3", "neso.q3", _POS, 1e6, "NESO gain q3 (eq 79)"),
    *_per_channel("NESO_FALP", "neso.fal_power", _POS, 1.0, "NESO fal power l (eq 80)"),
    *_per_channel("NESO_FALD", "neso.fal_delta", _POS, 10.0, "NESO fal linear band Lambda (eq 80)"),
    *_per_channel("NESO_Z3", "neso.zeta3", _POS, 1e3, "NESO-ASMC gain zeta3 (eq 84)"),
    *_per_channel("NESO_Z4", "neso.zeta4", _POS, 1e3, "NESO-ASMC gain zeta4 (eq 84)"),
    *_per_channel("NESO_ZMIN", "neso.zeta_min", _POS, 1e3, "NESO-ASMC gain floor zeta_min (eq 84)"),
    *_per_channel("NESO_MU", "neso.mu", _POS, 10.0, "NESO-ASMC adaptation threshold mu (eq 84)"),
    # what the controller believes about the airframe, and its limits
    _real("NOM_MASS", "vehicle.mass_kg", 0.1, 50.0, "Nominal mass m_u [kg]"),
    *_per_element(("NOM_IXX", "NOM_IYY", "NOM_IZZ"), "vehicle.inertia_kgm2", 1e-5, 10.0,
                  "Nominal inertia [kg m^2]", ("x", "y", "z")),
    _real("NOM_ARM_LEN", "vehicle.arm_length_m", 0.01, 5.0, "Arm length l [m]"),
    _real("NOM_CT", "vehicle.thrust_coeff", 1e-9, 1e-2, "Rotor thrust coefficient C_T [N s^2/rad^2]"),
    _real("NOM_CQ", "vehicle.moment_coeff", 1e-11, 1e-3, "Rotor moment coefficient C_tau [N m s^2/rad^2]"),
    # Ω_max is also the HIL normalisation (controls = Ω/Ω_max), which must match the plant's: next start only
    _real("MOT_OMEGA_MAX", "vehicle.omega_max_rad_s", 10.0, 1e4, "Max rotor speed Omega_max [rad/s]", live=False),
    _real("MOT_SPIN_ARM", "vehicle.idle_speed_fraction", 0.0, 0.49, "Armed idle motor speed, x Omega_max"),
    _real("NOM_GRAVITY", "vehicle.gravity_mps2", 9.0, 10.5, "Gravity [m/s^2]"),
    _real("THR_MIN", "vehicle.thrust_min_n", 0.0, 500.0, "Min collective thrust [N]"),
    _real("THR_MAX", "vehicle.thrust_max_n", 0.1, 500.0, "Max collective thrust [N]"),
    _real("MPC_TILTMAX_AIR", "vehicle.max_tilt_rad", 3.0, 88.0, "Max tilt [deg]", scale=_DEG),
    *_per_element(("NOM_DRAG_BX", "NOM_DRAG_BY", "NOM_DRAG_BZ"), "vehicle.drag_coeff", 0.0, 10.0,
                  "Drag coefficient B of eq 22, for the wind estimate", ("x", "y", "z")),
    *_per_element(("NOM_DRAG_AX", "NOM_DRAG_AY", "NOM_DRAG_AZ"), "vehicle.drag_area_m2", _POS, 10.0,
                  "Drag area A of eq 22 [m^2]", ("x", "y", "z")),
    _real("NOM_AIR_RHO", "vehicle.air_density_kgm3", 0.5, 1.5, "Air density [kg/m^3]"),
    # guidance (PX4's names where the units agree)
    _real("MPC_XY_CRUISE", "guidance.cruise_speed_mps", 0.1, 30.0, "Cruise speed between waypoints [m/s]"),
    _real("MPC_XY_VEL_MAX", "guidance.max_speed_mps", 0.1, 30.0, "Max horizontal speed [m/s]"),
    _real("MPC_Z_VEL_MAX_UP", "guidance.climb_speed_mps", 0.1, 10.0, "Max climb speed [m/s]"),
    _real("MPC_Z_VEL_MAX_DN", "guidance.descent_speed_mps", 0.1, 10.0, "Max descent speed [m/s]"),
    _real("MPC_ACC_HOR", "guidance.acc_hor_mps2", 0.1, 20.0, "Horizontal acceleration [m/s^2]"),
    _real("MPC_ACC_VERT", "guidance.acc_vert_mps2", 0.1, 20.0, "Vertical acceleration [m/s^2]"),
    _real("MPC_YAWRAUTO_MAX", "guidance.yaw_rate_max_rad_s", 1.0, 360.0, "Max yaw rate [deg/s]", scale=_DEG),
    _real("MPC_YAWACC_MAX", "guidance.yaw_acc_max_rad_s2", 1.0, 1000.0, "Max yaw acceleration [deg/s^2]",
          scale=_DEG),
    _int("NAV_YAW_TRACK", "guidance.face_along_track", 0, 1, "Face along track when an item gives no yaw (0/1)"),
    _real("NAV_YAW_MIN_DIST", "guidance.yaw_track_min_dist_m", 0.0, 100.0, "Shorter legs keep the heading [m]"),
    _real("NAV_ACC_RAD", "guidance.acceptance_radius_m", 0.05, 100.0, "Default acceptance radius [m]"),
    _real("MPC_JERK_AUTO", "guidance.jerk_max_mps3", 0.5, 80.0, "Jerk limit of streamed setpoints [m/s^3]"),
    _real("MPC_HOLD_DZ", "guidance.stick_deadzone", 0.0, 0.49, "Stick dead zone (fraction of full)"),
    _real("MC_ORBIT_RAD_MAX", "guidance.orbit_radius_max_m", 1.0, 10000.0, "Largest orbit radius [m]"),
    _real("ORBIT_DEF_VEL", "guidance.orbit_speed_mps", 0.1, 20.0, "Orbit speed when DO_ORBIT gives none [m/s]"),
    # commander: modes, arming, landing
    _real("MIS_TAKEOFF_ALT", "commander.takeoff_alt_m", 0.5, 100.0, "Takeoff altitude above home [m]"),
    _real("MPC_TKO_SPEED", "commander.takeoff_speed_mps", 0.1, 10.0, "Takeoff climb speed [m/s]"),
    _real("MPC_LAND_SPEED", "commander.land_speed_mps", 0.1, 5.0, "Final landing descent speed [m/s]"),
    _real("MPC_LAND_ALT2", "commander.land_slow_alt_m", 0.1, 100.0, "Slow down for landing below [m]"),
    _real("RTL_RETURN_ALT", "commander.rtl_return_alt_m", 1.0, 500.0, "Return altitude above the destination [m]"),
    _real("RTL_MIN_DIST", "commander.rtl_min_dist_m", 0.0, 1000.0,
          "Closer to the destination: return altitude on the cone [m]"),
    _int("RTL_CONE_ANG", "commander.rtl_cone_angle_deg", 0, 90, "Return-altitude cone half angle [deg], 0 off"),
    _real("COM_DISARM_LAND", "commander.disarm_land_s", 0.0, 60.0, "Auto-disarm after landing [s]"),
    _real("COM_DISARM_PRFLT", "commander.disarm_preflight_s", 0.0, 600.0,
          "Auto-disarm when armed on the ground [s], 0 never"),
    _real("LNDMC_Z_VEL_MAX", "commander.land_vz_max_mps", 0.01, 5.0, "Landed: vertical speed below [m/s]"),
    _real("LNDMC_XY_VEL_MAX", "commander.land_vxy_max_mps", 0.01, 10.0, "Landed: horizontal speed below [m/s]"),
    _real("LNDMC_THR_RATIO", "commander.land_thrust_ratio", 0.01, 0.99, "Landed: thrust below x hover thrust"),
    _real("LNDMC_TRIG_TIME", "commander.land_detect_s", 0.05, 10.0, "Landed: conditions held for [s]"),
    _real("LNDMC_ALT_MAX", "commander.land_alt_max_m", 0.1, 100.0, "Never landed above this height [m]"),
    _real("LNDMC_TKO_ALT", "commander.takeoff_detect_alt_m", 0.05, 10.0, "In air above this height [m]"),
    _int("COM_PARAM_ARMED", "commander.critical_params_armed", 0, 1,
         "Flight-critical parameters settable while armed (0 refused, 1 allowed)"),
    # failsafes
    _real("COM_DL_LOSS_T", "failsafe.gcs_loss_timeout_s", 1.0, 300.0, "GCS heartbeat loss timeout [s]"),
    _int("NAV_DLL_ACT", "failsafe.gcs_loss_action", 0, 3, "GCS loss action: 0 none, 1 hold, 2 return, 3 land"),
    _real("FS_SENS_TIMEOUT", "failsafe.sensor_timeout_s", 0.02, 10.0, "Sensor stream loss timeout [s]"),
    _real("FS_SENS_DESC_V", "failsafe.sensor_loss_descent_mps", 0.1, 5.0, "Sensor loss open-loop descent [m/s]"),
    _real("FS_SENS_THR_STEP", "failsafe.sensor_loss_thrust_step", 0.0, 0.49,
          "Sensor loss thrust change, x hover thrust"),
    _real("FS_SENS_DISARM_K", "failsafe.sensor_loss_disarm_factor", 0.1, 20.0,
          "Sensor loss: disarm after K x height/speed + 2 s"),
    _real("BAT_LOW_THR", "failsafe.battery_low", 0.0, 0.99, "Battery low: remaining fraction"),
    _real("BAT_CRIT_THR", "failsafe.battery_critical", 0.0, 0.98, "Battery critical: remaining fraction"),
    # PX4's numbers on the wire in both profiles (a parameter file means the same in either): 0 warn, 2 land,
    # 3 return; our 1 (hold) has none and is sent as 1 (a write of 1 is refused)
    ParamSpec("COM_LOW_BAT_ACT", "failsafe.battery_action", INT32, 0, 3,
              "Battery critical action: 0 warn, 2 land, 3 return (PX4's numbers)",
              wire_values=tuple(sorted(BATTERY_ACTION_TO_PX4.items()))),
    _real("COM_OF_LOSS_T", "failsafe.offboard_loss_timeout_s", 0.1, 60.0, "Offboard setpoint loss timeout [s]"),
    _int("OFB_LOSS_ACT", "failsafe.offboard_loss_action", 0, 3, "Offboard loss action: 0 none, 1 hold, 2 return, 3 land"),
    _real("COM_RC_LOSS_T", "failsafe.manual_loss_timeout_s", 0.1, 35.0, "Manual control loss timeout [s]"),
    _int("NAV_RCL_ACT", "failsafe.manual_loss_action", 0, 3, "Manual control loss action: 0 none, 1 hold, 2 return, 3 land"),
    _int("GF_ACTION", "failsafe.geofence_action", 0, 5,
         "Geofence breach action: 0 none, 1 warn, 2 hold, 3 return, 4 terminate (land), 5 land"),
    _real("GF_MAX_HOR_DIST", "failsafe.geofence_max_hor_dist_m", 0.0, 10000.0, "Max distance from home [m], 0 off"),
    _real("GF_MAX_VER_DIST", "failsafe.geofence_max_ver_dist_m", 0.0, 10000.0, "Max height above home [m], 0 off"),
    # crash detection in the vehicle's measurements (vehicle/failure_detector.py; PX4's FD_FAIL_R/FD_FAIL_P in one)
    _real("FD_FAIL_TILT", "failsafe.crash_tilt_deg", 1.0, 180.0, "Crash: measured tilt in the air above [deg]"),
    _real("FD_IMPACT_V", "failsafe.crash_impact_speed_mps", 0.1, 50.0,
          "Crash: a stop at the ground within 1 s of this speed [m/s]"),
    # simulated battery
    _int("BAT1_N_CELLS", "battery.cells", 1, 14, "Series LiPo cells"),
    _real("BAT1_CAPACITY", "battery.capacity_mah", 10.0, 1e6, "Capacity [mAh]"),
    _real("BAT1_R_INTERNAL", "battery.internal_resistance_ohm", 0.0, 1.0, "Pack internal resistance [Ohm]"),
    _real("BAT1_EFFICIENCY", "battery.efficiency", 0.05, 1.0, "Rotor power / electrical power"),
    _real("BAT1_AVION_I", "battery.avionics_current_a", 0.0, 20.0, "Avionics current [A]"),
    _real("SIM_BAT_MIN_PCT", "battery.min_remaining", 0.0, 99.0, "Never drains below [%]", scale=100.0),
    # telemetry rates of the Zenoh bridge (applied when the bridge starts)
    *[_real(pid, f"zenoh.rates.{name}", 0.0, 1000.0, f"Zenoh {name[:-3]} topic rate [Hz], 0 off", live=False)
      for pid, name in (("ZNH_RATE_STATE", "state_hz"), ("ZNH_RATE_ATT", "attitude_hz"),
                        ("ZNH_RATE_POS", "position_hz"), ("ZNH_RATE_EST", "estimator_hz"),
                        ("ZNH_RATE_CTRL", "controller_hz"), ("ZNH_RATE_WIND", "wind_hz"),
                        ("ZNH_RATE_TIMING", "timing_hz"), ("ZNH_RATE_STATUS", "status_hz"),
                        ("ZNH_RATE_MAVLINK", "mavlink_hz"))],
    # MAVLink telemetry stream rates to ground stations (live; SET_MESSAGE_INTERVAL overrides until changed)
    *[_real(pid, f"gcs.rates.{name}", 0.1 if name == "heartbeat_hz" else 0.0, 100.0,
            f"GCS {name[:-3].upper()} stream rate [Hz], 0 off")
      for pid, name in (("TEL_HZ_HEARTBEAT", "heartbeat_hz"), ("TEL_HZ_SYS_STAT", "sys_status_hz"),
                        ("TEL_HZ_ATT", "attitude_hz"), ("TEL_HZ_ATT_Q", "attitude_quaternion_hz"),
                        ("TEL_HZ_LPOS", "local_position_ned_hz"), ("TEL_HZ_GPOS", "global_position_int_hz"),
                        ("TEL_HZ_GPS_RAW", "gps_raw_int_hz"), ("TEL_HZ_VFR_HUD", "vfr_hud_hz"),
                        ("TEL_HZ_ALTITUDE", "altitude_hz"), ("TEL_HZ_HOME", "home_position_hz"),
                        ("TEL_HZ_EXT_STATE", "extended_sys_state_hz"), ("TEL_HZ_BATTERY", "battery_status_hz"),
                        ("TEL_HZ_SYS_TIME", "system_time_hz"), ("TEL_HZ_WIND_COV", "wind_cov_hz"),
                        ("TEL_HZ_MIS_CUR", "mission_current_hz"), ("TEL_HZ_HR_IMU", "highres_imu_hz"))],
])

#: Config fields (dotted path, or a whole section) refused while armed unless COM_PARAM_ARMED is 1: what the
#: airframe is believed to be (mass, inertia, geometry, rotor constants, thrust limits), the controller's
#: structure, every failsafe action, timeout and threshold (one write could disable a failsafe), and
#: COM_PARAM_ARMED itself. Gains, speeds and telemetry rates stay live (docs/gcs-protocols.md).
FLIGHT_CRITICAL: frozenset[str] = frozenset({
    "vehicle.mass_kg", "vehicle.inertia_kgm2", "vehicle.arm_length_m", "vehicle.thrust_coeff",
    "vehicle.moment_coeff", "vehicle.omega_max_rad_s", "vehicle.idle_speed_fraction", "vehicle.gravity_mps2",
    "vehicle.thrust_min_n", "vehicle.thrust_max_n",
    "controller", "fxteso.alpha_rule", "fxteso.alpha1", "fxteso.beta1",
    "failsafe",
    "commander.critical_params_armed",
})

#: Config fields whose limits hold between them (the config's cross-field checks): a saved file's values of
#: one group are applied all together or not at all, so refusing one leaves no inconsistent half applied.
PARAM_GROUPS: tuple[tuple[str, ...], ...] = (
    ("vehicle.mass_kg", "vehicle.gravity_mps2", "vehicle.thrust_min_n", "vehicle.thrust_max_n",
     "vehicle.thrust_coeff", "vehicle.omega_max_rad_s"),  # thrust limits about the weight, rotors lift it
    ("failsafe.battery_low", "failsafe.battery_critical"),
    ("guidance.cruise_speed_mps", "guidance.max_speed_mps"),
)


def is_flight_critical(spec: ParamSpec) -> bool:
    """Whether ``spec``'s field (or its section) is in :data:`FLIGHT_CRITICAL`."""
    return spec.path in FLIGHT_CRITICAL or spec.path.split(".")[0] in FLIGHT_CRITICAL


def _px4_table() -> tuple[ParamSpec, ...]:
    """PARAM_TABLE as the px4 profile serves it (docs/px4-interface.md §4.3): PX4's types where ours differ
    (COM_DL_LOSS_T INT32), then every parameter of ``px4_params.PX4_PARAMS`` the table lacks, as a read-only
    constant holding the value that passes the client's check (a feature that gives one behaviour adds it to
    PARAM_TABLE on a config field, and the constant gives way)."""
    changes = {"COM_DL_LOSS_T": {"type": INT32, "whole": True,
                                 "description": "GCS heartbeat loss timeout [s], whole seconds"}}
    table = [dataclasses.replace(s, **changes.get(s.id, {})) for s in PARAM_TABLE]
    have = {s.id for s in table}
    table += [ParamSpec(p.id, "", p.type, p.default, p.default, f"PX4 compatibility, read-only ({p.reads})",
                        const=int(p.default) if p.type == INT32 else float(p.default))
              for p in px4_params.PX4_PARAMS if p.id not in have and p.config_path is None]
    return tuple(table)


#: The px4 profile's parameters (see :func:`_px4_table`).
PX4_PARAM_TABLE: tuple[ParamSpec, ...] = _px4_table()


def param_table(profile: str) -> tuple[ParamSpec, ...]:
    """The parameters a ``gcs.profile`` serves: px4 → :data:`PX4_PARAM_TABLE`, generic → :data:`PARAM_TABLE`."""
    return PX4_PARAM_TABLE if profile == "px4" else PARAM_TABLE


#: Config fields (dotted path, or a whole section) that are deliberately not parameters -> why.
NOT_PARAMETERS: dict[str, str] = {
    "hil": "plant link of the process (addresses, ports, lockstep): fixed when the process starts",
    "log": "where and how the process writes its logs",
    "run": "what the process flies by itself (scenario, seed): a command-line choice",
    "zenoh.enabled": "Zenoh session set-up, fixed when the process starts",
    "zenoh.vehicle": "Zenoh key space, fixed when the process starts",
    "zenoh.listen": "Zenoh endpoints, fixed when the process starts",
    "zenoh.connect": "Zenoh endpoints, fixed when the process starts",
    "zenoh.config_file": "Zenoh configuration file",
    "zenoh.queue_size": "Zenoh publish queue, allocated when the bridge starts",
    "gcs.enabled": "GCS link set-up, fixed when the process starts",
    "gcs.profile": "the interface the GCS link presents (px4 or generic), fixed when the process starts",
    "gcs.system_id": "the vehicle's MAVLink identity (PX4's MAV_SYS_ID), fixed when the process starts: a flag "
                     "(--sysid; sitl up --vehicles sets 1..N), not a saved parameter that could clone a vehicle",
    "gcs.listen_host": "GCS link address, fixed when the process starts",
    "gcs.listen_port": "GCS link port, fixed when the process starts",
    "gcs.outputs": "GCS link destinations, fixed when the process starts",
    "gcs.max_peers": "GCS peer table, allocated when the link starts",
    "gcs.peer_timeout_s": "GCS peer bookkeeping of the link",
    "gcs.rx_budget": "GCS link receive budget, fixed when the process starts",
    "gcs.param_file": "where the parameters themselves are saved",
    "gcs.signing_key_file": "a secret: MAVLink signing keys are set by SETUP_SIGNING, never read back",
}


def config_leaves(tree: Any, prefix: str = "") -> list[tuple[str, int | None]]:
    """Every scalar leaf of a config tree as (dotted path, tuple index or None)."""
    out: list[tuple[str, int | None]] = []
    for f in dataclasses.fields(tree):
        value = getattr(tree, f.name)
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            out += config_leaves(value, path + ".")
        elif isinstance(value, tuple):
            out += [(path, i) for i in range(len(value))]
        else:
            out.append((path, None))
    return out


def uncovered_fields(config: Any, table: Iterable[ParamSpec] = PARAM_TABLE) -> list[str]:
    """Config leaves that are neither a parameter nor listed in :data:`NOT_PARAMETERS`."""
    covered = {(s.path, s.index) for s in table}
    return [p if i is None else f"{p}[{i}]" for p, i in config_leaves(config)
            if (p, i) not in covered and p not in NOT_PARAMETERS and p.split(".")[0] not in NOT_PARAMETERS]


def _field(tree: Any, path: str) -> Any:
    for key in path.split("."):
        tree = getattr(tree, key)
    return tree


def _replaced(tree: Any, parent: str, changes: list[tuple[ParamSpec, Any]]) -> Any:
    """``tree`` with fields of the dataclass at ``parent`` changed; that dataclass is rebuilt and validated."""
    keys = parent.split(".") if parent else []
    nodes = [tree]
    for key in keys:
        nodes.append(getattr(nodes[-1], key))
    data = to_dict(nodes[-1])
    for spec, value in changes:
        leaf = spec.path.rpartition(".")[2]
        if spec.index is None:
            data[leaf] = value
        else:
            data[leaf] = list(data[leaf])
            data[leaf][spec.index] = value
    try:
        new = from_dict(type(nodes[-1]), data)
    except ConfigError as exc:
        raise ConfigError(f"{parent}.{exc}" if parent else str(exc)) from None
    for key, node in zip(reversed(keys), reversed(nodes[:-1])):
        new = dataclasses.replace(node, **{key: new})
    return new


def check_table(table: Iterable[ParamSpec], config: Any) -> None:
    """Raise ValueError for a malformed table (long or duplicate id, bad path, bad type)."""
    seen: set[str] = set()
    for s in table:
        if not (0 < len(s.id) <= 16) or not s.id.isascii() or s.id in seen:
            raise ValueError(f"parameter {s.id!r}: id must be unique ASCII of 1-16 characters")
        seen.add(s.id)
        if s.const is not None:
            if s.path or s.type != (INT32 if isinstance(s.const, int) else REAL32):
                raise ValueError(f"parameter {s.id}: a constant has no config field and its own type")
            continue
        try:
            value = _field(config, s.path)
        except AttributeError:
            raise ValueError(f"parameter {s.id}: no config field {s.path}") from None
        if s.index is not None:
            if not isinstance(value, tuple) or not 0 <= s.index < len(value):
                raise ValueError(f"parameter {s.id}: {s.path}[{s.index}] does not exist")
            value = value[s.index]
        kind = INT32 if isinstance(value, (bool, int, str)) else REAL32
        if (s.type != kind and not (s.whole and s.type == INT32 and s.scale == 1.0)) \
                or (isinstance(value, str) and value not in s.choices):
            raise ValueError(f"parameter {s.id}: type does not match {s.path} ({value!r})")


class SetResult(NamedTuple):
    accepted: bool
    reason: str = ""


OnChange = Callable[[AutopilotConfig, ParamSpec], "bool | None"]


class ParamStore:
    """The parameters as a typed, validated view onto an :class:`AutopilotConfig`.

    ``config`` is the live tree (replaced, never mutated, on each accepted write). ``on_change(new_config,
    spec)`` is called before a write takes effect and may veto it by returning False; ``warn(line)`` gets each
    warning (from the writer thread too; default: the logging module). ``armed()`` says whether
    the vehicle is armed: then :data:`FLIGHT_CRITICAL` parameters are refused unless COM_PARAM_ARMED is 1.
    Accepted writes are persisted to ``path`` (:class:`autopilot.mavlink.param_file.ParamFile`: atomic, fsynced,
    on a writer thread) and reloaded at construction on top of the given config: any file content gives a
    warning line or values, never an exception; bad entries are skipped by name, a :data:`PARAM_GROUPS` group
    as a whole.
    """

    def __init__(self, config: AutopilotConfig | None = None, path: str | os.PathLike | None = None, *,
                 table: Iterable[ParamSpec] = PARAM_TABLE, on_change: OnChange | None = None,
                 armed: Callable[[], bool] | None = None, warn: Callable[[str], None] | None = None):
        self.config = config if config is not None else AutopilotConfig()
        self.specs: tuple[ParamSpec, ...] = tuple(table)
        check_table(self.specs, self.config)
        self._index = {s.id: i for i, s in enumerate(self.specs)}
        self.path = Path(path) if path is not None else None
        self.on_change = on_change
        self.armed: Callable[[], bool] = armed or (lambda: False)
        self._persisted: dict[str, float | int] = {}
        self.version = 0  # accepted writes so far
        self._submitted = 0  # the version last handed to the file
        self._tickets: collections.deque[tuple[int, int]] = collections.deque()  # (file ticket, version)
        self._saved = 0
        self.warnings: list[str] = []
        self._emit = warn
        self._skips = 0
        self.file = ParamFile(self.path, self._warn) if self.path is not None else None
        if self.file is not None:
            self._load(self.file.load())

    def __len__(self) -> int:
        return len(self.specs)

    def index_of(self, param_id: str) -> int | None:
        return self._index.get(param_id)

    def value(self, index: int) -> float | int:
        """Current value of parameter ``index`` as the wire sees it (int for INT32, float for REAL32)."""
        s = self.specs[index]
        if s.const is not None:
            return s.const
        v = _field(self.config, s.path)
        if s.index is not None:
            v = v[s.index]
        if s.choices:
            return s.choices.index(v)
        if s.wire_values:
            return dict(s.wire_values).get(int(v), int(v))
        return int(round(v)) if s.type == INT32 else float(v) * s.scale

    def get(self, param_id: str) -> float | int:
        index = self.index_of(param_id)
        if index is None:
            raise KeyError(param_id)
        return self.value(index)

    def set(self, param_id: str, value: float | int, *, persist: bool = True) -> SetResult:
        """Validate and apply one write; when accepted, persist it now (``persist``) or at :meth:`save`."""
        index = self.index_of(param_id)
        if index is None:
            return SetResult(False, f"{param_id}: unknown parameter")
        spec = self.specs[index]
        if spec.const is not None:
            return SetResult(value == spec.const, "" if value == spec.const else f"{spec.id}: read-only")
        try:
            new_config = self._with(self.config, {spec.id: value})
        except ConfigError as exc:
            return SetResult(False, str(exc))
        if new_config == self.config:
            return SetResult(True)  # the value it has: nothing to apply or save (allowed armed too)
        if is_flight_critical(spec) and self.armed() and not self.config.commander.critical_params_armed:
            return SetResult(False, f"{spec.id}: refused while armed (COM_PARAM_ARMED 0)")
        if self.on_change is not None and self.on_change(new_config, spec) is False:
            return SetResult(False, f"{spec.id}: refused by the vehicle now")
        self.config = new_config
        self._persisted[spec.id] = self.value(index)
        self.version += 1
        if persist:
            self.flush()
        return SetResult(True)

    # -- persistence -------------------------------------------------------------------------------

    @property
    def dirty(self) -> bool:
        """Accepted writes not yet on disk."""
        return self.saved_version < self.version

    @property
    def saved_version(self) -> int:
        """Every accepted write up to this :attr:`version` is on disk (or failed to be, warned)."""
        if self.file is None:
            return self.version
        done = self.file.completed
        while self._tickets and self._tickets[0][0] <= done:
            self._saved = self._tickets.popleft()[1]
        return self._saved

    def save(self) -> None:
        """Hand the accepted values to the writer thread if any changed since the last hand-over (never blocks)."""
        if self.file is not None and self._submitted < self.version:
            self._tickets.append((self.file.submit(self._persisted), self.version))
            self._submitted = self.version

    def flush(self, timeout_s: float = 5.0) -> None:
        """Save and wait until the file holds every accepted value (a failure is warned; values stay applied)."""
        self.save()
        if self.file is not None:
            self.file.flush(timeout_s)

    def close(self) -> None:
        """Flush and stop the writer thread."""
        self.save()
        if self.file is not None:
            self.file.close()

    # -- conversion and validation ------------------------------------------------------------------

    def _field_value(self, spec: ParamSpec, value: Any) -> Any:
        """Check a wire (or file) value against the spec; return what the config field holds."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{spec.id}: expected a number (got {_short(value)})")
        try:
            number = float(value)
        except OverflowError:  # an integer past float range (a file can hold one)
            raise ConfigError(f"{spec.id}: must be in [{spec.min:g}, {spec.max:g}] (got {_short(value)})") from None
        if not math.isfinite(number):
            raise ConfigError(f"{spec.id}: must be finite (got {value!r})")
        if spec.type == INT32 and number != int(number):
            raise ConfigError(f"{spec.id}: must be an integer (got {value!r})")
        if not spec.min <= number <= spec.max:
            raise ConfigError(f"{spec.id}: must be in [{spec.min:g}, {spec.max:g}] (got {_short(value)})")
        if spec.choices:
            return spec.choices[int(number)]
        if spec.const is not None:
            if number != spec.const:
                raise ConfigError(f"{spec.id}: read-only ({spec.const!r})")
            return spec.const
        if spec.wire_values:
            by_wire = {w: f for f, w in spec.wire_values}
            if int(number) not in by_wire:
                raise ConfigError(f"{spec.id}: must be one of {sorted(by_wire)} (got {value!r})")
            return by_wire[int(number)]
        current = _field(self.config, spec.path)
        current = current[spec.index] if spec.index is not None else current
        if isinstance(current, bool):
            return bool(number)
        if isinstance(current, float):  # (an INT32 parameter on a float field: whole values, checked above)
            return number / spec.scale
        return int(number) if spec.type == INT32 else number / spec.scale

    def _with(self, config: AutopilotConfig, values: dict[str, float | int]) -> AutopilotConfig:
        """A validated copy of ``config`` with parameter ``values`` applied (ConfigError names the field).

        Only the dataclasses holding the changed fields are rebuilt and validated (their ``validate()``
        covers the cross-field limits); the rest of the tree is shared: < 1 ms per write, not ~5 ms.
        """
        groups: dict[str, list[tuple[ParamSpec, Any]]] = {}
        for pid, value in values.items():
            spec = self.specs[self._index[pid]]
            if spec.const is not None:
                self._field_value(spec, value)  # (nothing to change; a different value is refused)
                continue
            groups.setdefault(spec.path.rpartition(".")[0], []).append((spec, self._field_value(spec, value)))
        for parent, changes in groups.items():
            config = _replaced(config, parent, changes)
        return config

    def _warn(self, text: str) -> None:
        """One line: kept in :attr:`warnings` and given to ``warn`` (else the logging module)."""
        self.warnings.append(text)
        if self._emit is not None:
            self._emit(text)
        else:
            log.warning("params: %s", text)

    def _skipped(self, text: str) -> None:
        """A warning line per skipped entry, the first :data:`MAX_SKIP_LINES`; then one line counting the rest."""
        self._skips += 1
        if self._skips <= MAX_SKIP_LINES:
            self._warn(f"{self.path}: {text}")

    def _load(self, values: dict[str, Any]) -> None:
        """Apply a saved table: all together, else group by group (:data:`PARAM_GROUPS`) and one by one until
        nothing more applies. Whatever is skipped is named, and the file is kept aside before it is rewritten."""
        known = {}
        for pid, value in values.items():
            if pid in self._index:
                known[pid] = value
            else:
                self._skipped(f"{_short(pid)}: unknown parameter, skipped")
        try:
            self.config = self._with(self.config, known)
            self._persisted.update(known)
        except ConfigError:
            self._load_in_units(known)
        if self._skips > MAX_SKIP_LINES:
            self._warn(f"{self.path}: {self._skips - MAX_SKIP_LINES} more entries skipped")
        if len(self._persisted) < len(values):
            self.file.keep_aside(f"{len(values) - len(self._persisted)} of its entries not applied")

    def _load_in_units(self, known: dict[str, Any]) -> None:
        for pid in list(known):  # a value bad on its own (type, range) is skipped alone, not with its group
            try:
                self._field_value(self.specs[self._index[pid]], known[pid])
            except ConfigError as exc:
                self._skipped(f"{exc}, skipped")
                del known[pid]
        by_path = {}
        for pid in known:
            by_path.setdefault(self.specs[self._index[pid]].path, []).append(pid)
        units: list[tuple[str, ...]] = []
        grouped: set[str] = set()
        for group in PARAM_GROUPS:
            ids = tuple(pid for path in group for pid in by_path.get(path, ()))
            if ids:
                units.append(ids)
                grouped.update(ids)
        units += [(pid,) for pid in known if pid not in grouped]
        errors: dict[tuple[str, ...], ConfigError] = {}
        progress = True
        while units and progress:  # until nothing more applies (limits may need an order)
            errors, progress = {}, False
            for unit in list(units):
                try:
                    self.config = self._with(self.config, {pid: known[pid] for pid in unit})
                except ConfigError as exc:
                    errors[unit] = exc
                    continue
                self._persisted.update({pid: known[pid] for pid in unit})
                units.remove(unit)
                progress = True
        for unit, exc in errors.items():
            together = f" ({', '.join(unit)} skipped together)" if len(unit) > 1 else ""
            self._skipped(f"{exc}, skipped{together}")


MAX_SKIP_LINES = 20  # skipped entries of a saved file named one per line; the rest counted in one


def _short(value: Any, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters (a file may hold a 400-digit number or a long string)."""
    try:
        text = repr(value)
    except ValueError:  # an int past the interpreter's str() digit limit
        return f"an integer of {value.bit_length()} bits"
    return text if len(text) <= limit else text[:limit - 3] + "..."


# -- wire encoding (bytewise, or C-cast in the generic profile) ---------------------------------------

def encode_value(value: float | int, param_type: int, c_cast: bool = False) -> float:
    """The float carried in PARAM_VALUE.param_value: REAL32 as is, INT32 bytewise (its bits) or, ``c_cast``
    (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST, the generic profile), the integer's float value."""
    if param_type == INT32 and not c_cast:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_value(wire: float, param_type: int, c_cast: bool = False) -> float | int:
    """Inverse of :func:`encode_value` (C-cast: a whole float is that integer; any other value is returned as the
    float, which the store refuses for an INT32)."""
    if param_type == INT32 and not c_cast:
        return struct.unpack("<i", struct.pack("<f", wire))[0]
    if param_type == INT32 and math.isfinite(wire) and wire == int(wire):
        return int(wire)
    return wire


def _param_id(msg) -> str:
    pid = msg.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return pid.split("\x00", 1)[0]


class _ListJob:
    __slots__ = ("next_index",)

    def __init__(self) -> None:
        self.next_index = 0


class ParamService:
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET over a :class:`ParamStore`.

    The list goes out paced at ``list_rate_hz`` values per second (token bucket, bursts of at most
    ``burst``), to the requesting peer; a new request from the same peer restarts it. Writes are echoed
    to every ground station (broadcast) with the value now held: the new one, or the unchanged one when
    refused (NaN, out of range, wrong type, config validation, flight-critical while armed, vetoed; a refusal
    also broadcasts a STATUSTEXT with its reason). Unknown ids are ignored (stable
    spec: no PARAM_VALUE exists to send; PARAM_ERROR is still work-in-progress) and counted. Writes are
    handled at most ``max_set_rate_hz`` per second (beyond: dropped and counted, the sender retries), so a
    flood cannot stall the loop. An accepted write is acknowledged only once it is on disk: :meth:`poll` hands
    the values to the store's writer thread and sends the PARAM_VALUE when the write (write + fsync +
    rename) is done, so an acknowledged value survives a kill -9 and the loop never waits for the disk.
    """

    handles = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})

    def __init__(self, send: SendFn, mav, store: ParamStore, *, list_rate_hz: float = 400.0, burst: int = 8,
                 max_set_rate_hz: float = 100.0, c_cast: bool = False):
        self._send = send
        self.c_cast = c_cast  #: INT32 values as their float value (the generic profile) rather than bytewise
        self.mav = mav
        self.store = store
        self.list_rate_hz = list_rate_hz
        self.burst = burst
        self.max_set_rate_hz = max_set_rate_hz
        self._set_tokens: dict[Peer, list[float]] = {}  # per peer [tokens, last refill s]: one flood starves no other
        self._acks: collections.deque[tuple[int, int]] = collections.deque()  # (store version, index) once saved
        self._jobs: dict[Peer, _ListJob] = {}
        self._tokens = float(burst)
        self._last_poll_s: float | None = None
        self.counters = {"unknown_id": 0, "refused": 0, "accepted": 0, "bad_index": 0, "rate_limited": 0}
        self.last_refusal = ""

    def value_message(self, index: int):
        s = self.store.specs[index]
        wire = encode_value(self.store.value(index), s.type, self.c_cast)
        return self.mav.param_value_encode(s.id.encode("ascii"), wire, s.type, len(self.store), index)

    def handle(self, msg, peer: Peer, now_s: float) -> None:
        if not addressed_to_us(msg, self.mav.srcSystem):
            return
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            self._jobs.pop(peer, None)
            self._jobs[peer] = _ListJob()
            if len(self._jobs) > 16:  # bounded: drop the oldest request
                self._jobs.pop(next(iter(self._jobs)))
        elif kind == "PARAM_REQUEST_READ":
            index = msg.param_index if msg.param_index >= 0 else self.store.index_of(_param_id(msg))
            if index is None or index >= len(self.store):
                self.counters["bad_index" if msg.param_index >= 0 else "unknown_id"] += 1
                return
            self._send(self.value_message(index), peer)
        elif kind == "PARAM_SET":
            bucket = self._set_tokens.pop(peer, None) or [self.max_set_rate_hz, now_s]
            self._set_tokens[peer] = bucket  # most recent last; bounded like the list jobs
            if len(self._set_tokens) > 16:
                self._set_tokens.pop(next(iter(self._set_tokens)))
            bucket[0] = min(self.max_set_rate_hz, bucket[0] + (now_s - bucket[1]) * self.max_set_rate_hz)
            bucket[1] = now_s
            if bucket[0] < 1.0:  # a flood: dropped (the sender retries), the loop keeps its time
                self.counters["rate_limited"] += 1
                return
            bucket[0] -= 1.0
            self._set(msg)

    def _set(self, msg) -> None:
        pid = _param_id(msg)
        index = self.store.index_of(pid)
        if index is None:
            self.counters["unknown_id"] += 1
            return
        spec = self.store.specs[index]
        # C-cast: a REAL32 PARAM_SET of an INT32 is its value, as ArduPilot reads it (MAVProxy and pymavlink send
        # a non-PX4 vehicle's integers as REAL32 floats); a fraction is then refused by the store
        c_cast_float = self.c_cast and spec.type == INT32 and msg.param_type == REAL32
        if msg.param_type != spec.type and not c_cast_float:
            result = SetResult(False, f"{pid}: wrong type {msg.param_type} (expected {spec.type})")
        else:
            result = self.store.set(pid, decode_value(msg.param_value, spec.type, self.c_cast),
                                    persist=False)
        self.counters["accepted" if result.accepted else "refused"] += 1
        if not result.accepted:
            self.last_refusal = result.reason
            log.info("PARAM_SET refused: %s", result.reason)
            self._send(statustext(self.mav, mavlink2.MAV_SEVERITY_WARNING, result.reason), None)
        if self.store.saved_version < self.store.version:  # acknowledged once on disk (from poll)
            self._acks.append((self.store.version, index))
        else:
            self._send(self.value_message(index), None)

    def next_deadline_s(self) -> float:
        """Soon while an acknowledgement waits for the disk (the writer thread cannot wake the loop)."""
        return (self._last_poll_s or 0.0) + 0.002 if self._acks else math.inf

    def poll(self, now_s: float) -> None:
        if self._last_poll_s is not None:
            dt = now_s - self._last_poll_s
            self._tokens = min(self.burst, self._tokens + dt * self.list_rate_hz)
        self._last_poll_s = now_s
        if self._acks:
            self.store.save()  # coalesced: what was accepted since the last hand-over, in one write
            saved = self.store.saved_version
            while self._acks and self._acks[0][0] <= saved:
                self._send(self.value_message(self._acks.popleft()[1]), None)
        while self._jobs and self._tokens >= 1.0:
            peer, job = next(iter(self._jobs.items()))
            self._send(self.value_message(job.next_index), peer)
            self._tokens -= 1.0
            job.next_index += 1
            if job.next_index >= len(self.store):
                del self._jobs[peer]
            else:  # round robin between requesting peers
                self._jobs[peer] = self._jobs.pop(peer)


__all__ = ["ParamSpec", "PARAM_TABLE", "PX4_PARAM_TABLE", "param_table", "NOT_PARAMETERS", "FLIGHT_CRITICAL",
           "PARAM_GROUPS", "is_flight_critical", "ParamStore", "ParamService", "SetResult",
           "encode_value", "decode_value", "uncovered_fields", "check_table", "REAL32", "INT32", "CHANNEL_TAGS"]
