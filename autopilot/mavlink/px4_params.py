"""The PX4 parameters ground stations read on connect: names, PX4 types, values that pass their checks.

Data, plus small pure helpers; it changes nothing by itself. ``autopilot.mavlink.params.PARAM_TABLE`` is the
vehicle's table; docs/px4-interface.md §4 describes how it should take these entries (the lead's change). Each
:class:`Px4Param` says which client reads it and where (so a test can keep it honest), its PX4 type
(MAV_PARAM_TYPE_INT32 or REAL32 — a client that knows PX4 expects exactly that type), a default that makes the
client's check pass, and, when the vehicle has the quantity, the config field it mirrors (``config_path``, with
``scale`` = wire value / field value as in ``ParamSpec``).

Sources (read, not copied): QGroundControl ``src/AutoPilotPlugins/PX4/*Component.cc`` (``setupComplete()`` of each
setup page, evaluated once the parameters are in: any incomplete page pops "One or more vehicle components require
setup prior to flight", and ``ParameterManager::getParameter`` on a missing name pops "parameters are missing"),
``src/FirmwarePlugin/PX4/PX4BatteryIndicator.qml``, ``src/MissionManager/GeoFenceController.cc``; MAVSDK
``src/mavsdk/plugins/action/action_impl.h`` (MIS_TAKEOFF_ALT, MPC_XY_CRUISE, RTL_RETURN_ALT as floats); PX4
``src/modules/commander/commander_params.yaml``, ``src/modules/navigator/{geofence,rtl}_params.c`` for types, ranges
and enum values (v1.14/1.15 semantics; newer values noted where they differ).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

from pymavlink.dialects.v20 import common as mavlink

INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class Px4Param:
    """One PX4 parameter a client relies on."""

    id: str
    type: int  # PX4's MAV_PARAM_TYPE (INT32 or REAL32)
    default: float | int  # a value that passes the client's check (PX4's default unless the note says why not)
    clients: tuple[str, ...]  # "QGC", "MAVSDK", "MAVProxy", "pymavlink"
    reads: str  # which client code reads it, and what it needs
    config_path: str | None = None  # the AutopilotConfig field it mirrors, if the vehicle has the quantity
    scale: float = 1.0  # wire value = field value * scale
    px4_default: float | int | None = None  # PX4's own default when ``default`` differs from it
    note: str = ""

    @property
    def required(self) -> bool:
        """True when a client reads it without checking that it exists (a missing one raises a popup)."""
        return self.reads.startswith("required")


def _p(pid, ptype, default, clients, reads, config_path=None, scale=1.0, px4_default=None, note=""):
    return Px4Param(pid, ptype, default, tuple(clients.split()), reads, config_path, scale, px4_default, note)


#: PX4 SITL's simulated sensor device ids (any non-zero id passes QGC's Sensors page).
SITL_ACCEL_GYRO_DEVICE_ID = 1310988
SITL_MAG_DEVICE_ID = 197388

PX4_PARAMS: tuple[Px4Param, ...] = (
    # -- QGC setup pages: evaluated on "parameters ready"; any page incomplete → setup popup ---------------------
    _p("SYS_AUTOSTART", INT32, 4001, "QGC",
       "required: AirframeComponent::setupComplete() is SYS_AUTOSTART != 0",
       note="4001 = PX4's 'Generic Quadcopter' airframe (present in QGC's airframe metadata)"),
    _p("CAL_GYRO0_ID", INT32, SITL_ACCEL_GYRO_DEVICE_ID, "QGC",
       "required: SensorsComponent::setupComplete() needs CAL_GYRO0_ID != 0"),
    _p("CAL_ACC0_ID", INT32, SITL_ACCEL_GYRO_DEVICE_ID, "QGC",
       "required: SensorsComponent::setupComplete() needs CAL_ACC0_ID != 0"),
    _p("SYS_HAS_MAG", INT32, 1, "QGC",
       "optional: SensorsComponent reads it if it exists; 0 would skip the CAL_MAG0_ID check",
       note="1: the vehicle has a magnetometer (SYS_STATUS declares 3D_MAG)"),
    _p("CAL_MAG0_ID", INT32, SITL_MAG_DEVICE_ID, "QGC",
       "required: SensorsComponent::setupComplete() needs CAL_MAG0_ID != 0 unless SYS_HAS_MAG = 0"),
    _p("COM_RC_IN_MODE", INT32, 1, "QGC",
       "required: PX4RadioComponent/FlightModesComponent/prerequisiteSetup read it unguarded; == 1 (MAVLink "
       "joystick only) makes Radio and Flight Modes complete without RC_MAP_* calibration",
       px4_default=3, note="PX4: 0 RC only, 1 MAVLink only, 2 RC or MAVLink with fallback, 3 keep first, 4 disabled"),
    _p("BAT1_SOURCE", INT32, 0, "QGC",
       "optional: PowerComponent (QGC >= 4.2) is complete if any BAT1_{SOURCE,V_CHARGED,V_EMPTY,N_CELLS} is "
       "missing, else needs SOURCE == -1 or V_CHARGED, V_EMPTY, N_CELLS all non-zero",
       note="0 = power module (voltage/current measured)"),
    _p("BAT1_V_CHARGED", REAL32, 4.05, "QGC", "optional: PowerComponent (see BAT1_SOURCE), must be != 0",
       note="per-cell voltage [V]; should match the simulated LiPo's full-cell voltage"),
    _p("BAT1_V_EMPTY", REAL32, 3.6, "QGC", "optional: PowerComponent (see BAT1_SOURCE), must be != 0",
       note="per-cell voltage [V] under load"),
    _p("BAT1_N_CELLS", INT32, 4, "QGC", "optional: PowerComponent (see BAT1_SOURCE), must be != 0",
       config_path="battery.cells"),
    # -- QGC Fly view / indicators (read when the user opens them; missing → "missing parameters" popup) ----------
    _p("BAT_LOW_THR", REAL32, 0.15, "QGC", "indicator: PX4BatteryIndicator.qml (Warning Level)",
       config_path="failsafe.battery_low"),
    _p("BAT_CRIT_THR", REAL32, 0.07, "QGC", "indicator: PX4BatteryIndicator.qml (Critical Level)",
       config_path="failsafe.battery_critical"),
    _p("BAT_EMERGEN_THR", REAL32, 0.05, "QGC", "indicator: PX4BatteryIndicator.qml (Emergency Level)",
       note="no config field yet: the emergency level (land now) of PX4's battery failsafe"),
    _p("COM_LOW_BAT_ACT", INT32, 3, "QGC", "indicator: PX4BatteryIndicator.qml (Vehicle Action, enum)",
       config_path="failsafe.battery_action", px4_default=0,
       note="wire value = BATTERY_ACTION_TO_PX4[field]; PX4 enum: 0 Warning, 2 Land, 3 Return at critical then land at emergency (no 1); see BATTERY_ACTION"),
    _p("MPC_XY_VEL_MAX", REAL32, 12.0, "QGC", "optional: maximumHorizontalSpeedMultirotor() (go-to speed slider)",
       config_path="guidance.max_speed_mps"),
    _p("GF_MAX_HOR_DIST", REAL32, 0.0, "QGC", "optional: GeoFenceController (circular fence radius, 0 off)",
       config_path="failsafe.geofence_max_hor_dist_m"),
    _p("GF_MAX_VER_DIST", REAL32, 0.0, "QGC", "optional: GeoFenceController (altitude ceiling above home, 0 off)",
       config_path="failsafe.geofence_max_ver_dist_m"),
    _p("COM_DISARM_LAND", REAL32, 2.0, "QGC", "optional: autoDisarmParameter() (auto-disarm countdown)",
       config_path="commander.disarm_land_s"),
    _p("SYS_HITL", INT32, 0, "QGC", "optional: parametersReadyPreChecks() warns 'HITL is enabled' when 1",
       note="the emulation is SITL: 0"),
    # -- MAVSDK Action (get/set_param_float: a REAL32 parameter is required, INT32 → WrongType) -------------------
    _p("MIS_TAKEOFF_ALT", REAL32, 2.5, "MAVSDK QGC", "optional: Action get/set_takeoff_altitude (float)",
       config_path="commander.takeoff_alt_m"),
    _p("RTL_RETURN_ALT", REAL32, 30.0, "MAVSDK", "optional: Action get/set_return_to_launch_altitude (float)",
       config_path="commander.rtl_return_alt_m", px4_default=60.0,
       note="metres above the return destination (home or rally point)"),
    _p("MPC_XY_CRUISE", REAL32, 5.0, "MAVSDK", "optional: Action get/set_maximum_speed (float)",
       config_path="guidance.cruise_speed_mps"),
    # -- failsafes the issue names (PX4 types; INT32 seconds for COM_DL_LOSS_T) ------------------------------------
    _p("COM_DL_LOSS_T", INT32, 10, "QGC MAVProxy", "settable: GCS link-loss timeout [s]; INT32 in PX4 (5..300)",
       config_path="failsafe.gcs_loss_timeout_s",
       note="today REAL32 in params.py: a PX4-aware client sends PARAM_SET with type INT32 and is refused"),
    _p("NAV_DLL_ACT", INT32, 2, "QGC MAVProxy", "settable: GCS link-loss action (enum)",
       config_path="failsafe.gcs_loss_action", px4_default=0,
       note="PX4 enum 0 Disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm: 0..3 equal ours"),
    _p("COM_OF_LOSS_T", REAL32, 1.0, "MAVSDK QGC", "settable: offboard setpoint-loss timeout [s] (0..60)",
       config_path="failsafe.offboard_loss_timeout_s"),
    _p("COM_OBL_RC_ACT", INT32, 0, "QGC", "settable: offboard-loss action (enum)",
       note="PX4 enum 0 Position, 1 Altitude, 2 Stabilized/Manual, 3 Return, 4 Land, 5 Hold, 6 Terminate, "
            "7 Disarm; Position without live manual control falls back to Hold; the config field "
            "failsafe.offboard_loss_action (0 none, 1 hold, 2 return, 3 land: OFB_LOSS_ACT) needs a value map"),
    _p("COM_RC_LOSS_T", REAL32, 0.5, "QGC", "settable: manual-control (MANUAL_CONTROL) loss timeout [s]",
       config_path="failsafe.manual_loss_timeout_s", note="MANUAL_CONTROL stream loss in Position mode"),
    _p("NAV_RCL_ACT", INT32, 2, "QGC", "settable: manual-control loss action (enum 1 Hold, 2 Return, 3 Land, "
       "5 Terminate, 6 Disarm)", config_path="failsafe.manual_loss_action", px4_default=2,
       note="0..3 equal ours (failsafe.manual_loss_action)"),
    # -- return mode and geofence (issue 10 §3) ---------------------------------------------------------------------
    _p("RTL_DESCEND_ALT", REAL32, 30.0, "QGC", "settable: RTL loiter/descend altitude above destination [m]",
       note="no config field yet"),
    _p("RTL_LAND_DELAY", REAL32, 0.0, "QGC", "settable: RTL delay before landing [s], -1 loiter", note="no config field yet"),
    _p("RTL_MIN_DIST", REAL32, 10.0, "QGC", "settable: inside this horizontal radius the return altitude follows "
       "the RTL_CONE_ANG cone (over the destination: no climb)", config_path="commander.rtl_min_dist_m"),
    _p("RTL_CONE_ANG", INT32, 45, "QGC", "settable: return-altitude cone half angle [deg], 0 off",
       config_path="commander.rtl_cone_angle_deg"),
    _p("RTL_TYPE", INT32, 0, "QGC", "settable: 0 = closest of home and rally points, direct path",
       note="only 0 is emulated"),
    _p("GF_ACTION", INT32, 2, "QGC", "settable: breach action 0 None, 1 Warning, 2 Hold, 3 Return, 4 Terminate, "
       "5 Land", config_path="failsafe.geofence_action", note="4 Terminate is flown as Land (docs/geofence.md)"),
    _p("GF_PREDICT", INT32, 0, "QGC", "settable: predictive breach (experimental in PX4); only 0 is emulated"),
    # -- already in params.py under these names (listed so the mapping is in one place) ----------------------------
    _p("NAV_ACC_RAD", REAL32, 1.0, "QGC", "optional: default acceptance radius [m]",
       config_path="guidance.acceptance_radius_m", px4_default=2.0),
    _p("MPC_Z_VEL_MAX_UP", REAL32, 3.0, "QGC", "optional", config_path="guidance.climb_speed_mps"),
    _p("MPC_Z_VEL_MAX_DN", REAL32, 1.5, "QGC", "optional", config_path="guidance.descent_speed_mps"),
    _p("MPC_TKO_SPEED", REAL32, 1.5, "QGC", "optional", config_path="commander.takeoff_speed_mps"),
    _p("MPC_LAND_SPEED", REAL32, 0.7, "QGC", "optional", config_path="commander.land_speed_mps"),
    _p("COM_DISARM_PRFLT", REAL32, 10.0, "QGC", "optional", config_path="commander.disarm_preflight_s"),
)

BY_ID: dict[str, Px4Param] = {p.id: p for p in PX4_PARAMS}
assert len(BY_ID) == len(PX4_PARAMS), "duplicate PX4 parameter id"

#: Our battery_action (0 warn, 1 hold, 2 return, 3 land) ↔ PX4's COM_LOW_BAT_ACT values.
BATTERY_ACTION_TO_PX4 = {0: 0, 2: 3, 3: 2}
BATTERY_ACTION_FROM_PX4 = {v: k for k, v in BATTERY_ACTION_TO_PX4.items()}
#: NAV_DLL_ACT values the vehicle implements (PX4's 5 Terminate and 6 Disarm are not offered).
GCS_LOSS_ACTIONS = (0, 1, 2, 3)


# ------------------------------------------------------------------------------------------------ helpers
def missing(ids: Iterable[str], table: Iterable[Px4Param] = PX4_PARAMS) -> list[str]:
    """The PX4 parameters of ``table`` absent from ``ids`` (e.g. the ids of params.PARAM_TABLE)."""
    have = set(ids)
    return [p.id for p in table if p.id not in have]


def type_mismatches(types: Mapping[str, int], table: Iterable[Px4Param] = PX4_PARAMS) -> dict[str, tuple[int, int]]:
    """``{id: (our type, PX4 type)}`` for the parameters whose MAV_PARAM_TYPE differs from PX4's."""
    return {p.id: (types[p.id], p.type) for p in table if p.id in types and types[p.id] != p.type}


def qgc_setup_incomplete(values: Mapping[str, float | int]) -> list[str]:
    """QGroundControl's PX4 setup pages that would be incomplete for these parameter values (empty list: no popup).

    Mirrors the ``setupComplete()`` logic of QGC's PX4 components; a parameter those read without an existence
    check is reported as missing, which QGC also pops up."""
    out: list[str] = []

    def need(pid: str) -> float | None:
        if pid not in values:
            out.append(f"missing parameter {pid}")
            return None
        return values[pid]

    if need("SYS_AUTOSTART") == 0:
        out.append("Airframe: SYS_AUTOSTART is 0")
    for pid in ("CAL_GYRO0_ID", "CAL_ACC0_ID"):
        if need(pid) == 0:
            out.append(f"Sensors: {pid} is 0")
    if values.get("SYS_HAS_MAG", 1) != 0 and need("CAL_MAG0_ID") == 0:
        out.append("Sensors: CAL_MAG0_ID is 0")
    rc_mode = need("COM_RC_IN_MODE")
    if rc_mode is not None and rc_mode != 1:
        for pid in ("RC_MAP_ROLL", "RC_MAP_PITCH", "RC_MAP_YAW", "RC_MAP_THROTTLE"):
            if need(pid) == 0:
                out.append(f"Radio: {pid} is 0")
        if need("RC_MAP_MODE_SW") == 0 and values.get("RC_MAP_FLTMODE", 0) == 0:
            out.append("Flight Modes: no mode switch mapped")
    power = ("BAT1_SOURCE", "BAT1_V_CHARGED", "BAT1_V_EMPTY", "BAT1_N_CELLS")
    if all(pid in values for pid in power) and values["BAT1_SOURCE"] != -1:
        for pid in power[1:]:
            if values[pid] == 0:
                out.append(f"Power: {pid} is 0")
    return out


def defaults() -> dict[str, float | int]:
    """``{id: default}`` of the table (what a fresh vehicle would report)."""
    return {p.id: p.default for p in PX4_PARAMS}


__all__ = ["Px4Param", "PX4_PARAMS", "BY_ID", "INT32", "REAL32", "BATTERY_ACTION_TO_PX4", "BATTERY_ACTION_FROM_PX4",
           "GCS_LOSS_ACTIONS", "SITL_ACCEL_GYRO_DEVICE_ID", "SITL_MAG_DEVICE_ID", "missing", "type_mismatches",
           "qgc_setup_incomplete", "defaults"]
