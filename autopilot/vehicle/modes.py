"""Flight modes and their PX4 encoding in HEARTBEAT/DO_SET_MODE (PX4's ``px4_custom_mode.h``).

``custom_mode`` packs ``(main_mode << 16) | (sub_mode << 24)`` (bytes 2 and 3 of the little-endian uint32).
MAVSDK decodes the main mode first and, for AUTO, the sub-mode (``to_flight_mode_from_px4_mode``), and sends a
mode change as DO_SET_MODE with param1 = base mode (CUSTOM_MODE_ENABLED [| SAFETY_ARMED]), param2 = main mode,
param3 = sub mode. pymavlink/MAVProxy use the same numbers (``mavutil.px4_map``, ``interpret_px4_mode``), but only
when HEARTBEAT.autopilot is MAV_AUTOPILOT_PX4.
"""

from __future__ import annotations

import enum

from pymavlink.dialects.v20 import common as mavlink


class Px4MainMode(enum.IntEnum):
    """PX4_CUSTOM_MAIN_MODE."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class Px4AutoSubMode(enum.IntEnum):
    """PX4_CUSTOM_SUB_MODE_AUTO."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    RTGS = 7
    FOLLOW_TARGET = 8
    PRECLAND = 9


class Px4PosctlSubMode(enum.IntEnum):
    """PX4_CUSTOM_SUB_MODE_POSCTL."""

    POSCTL = 0
    ORBIT = 1
    SLOW = 2  # POSCTL_SLOW (PX4 >= 1.15): not offered here


class FlightMode(enum.Enum):
    """The commander's modes: value = (PX4 main mode, sub mode, PX4 name, MAVSDK FlightMode name, tag).

    DESCEND is the open-loop descent of the sensor-loss failsafe; like PX4's Descend nav state it is reported
    as AUTO.LAND (so it cannot be requested by a code of its own). OFFBOARD flies references from a source
    outside the navigator: a scripted scenario (``autopilot --scenario paper``), as PX4 flies an offboard
    computer's setpoints, or the setpoints a ground station streams (SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET).
    POSCTL (PX4's Position mode) is flown with MANUAL_CONTROL sticks; ORBIT (PX4's POSCTL sub-mode 1, reported
    by MAVSDK and pymavlink as Posctl/POSCTL) is entered by DO_ORBIT only.
    """

    HOLD = (Px4MainMode.AUTO, Px4AutoSubMode.LOITER, "AUTO.LOITER", "Hold", "hold")
    TAKEOFF = (Px4MainMode.AUTO, Px4AutoSubMode.TAKEOFF, "AUTO.TAKEOFF", "Takeoff", "takeoff")
    MISSION = (Px4MainMode.AUTO, Px4AutoSubMode.MISSION, "AUTO.MISSION", "Mission", "mission")
    RETURN = (Px4MainMode.AUTO, Px4AutoSubMode.RTL, "AUTO.RTL", "ReturnToLaunch", "return")
    LAND = (Px4MainMode.AUTO, Px4AutoSubMode.LAND, "AUTO.LAND", "Land", "land")
    DESCEND = (Px4MainMode.AUTO, Px4AutoSubMode.LAND, "AUTO.LAND", "Land", "descend")
    OFFBOARD = (Px4MainMode.OFFBOARD, 0, "OFFBOARD", "Offboard", "offboard")
    POSCTL = (Px4MainMode.POSCTL, 0, "POSCTL", "Posctl", "position")
    ORBIT = (Px4MainMode.POSCTL, Px4PosctlSubMode.ORBIT, "POSCTL.ORBIT", "Posctl", "orbit")

    @property
    def main_mode(self) -> int:
        return int(self.value[0])

    @property
    def sub_mode(self) -> int:
        return int(self.value[1])

    @property
    def px4_name(self) -> str:
        return self.value[2]

    @property
    def mavsdk_name(self) -> str:
        return self.value[3]

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of this mode."""
        return encode_custom_mode(self.main_mode, self.sub_mode)


#: Modes a ground station may select (DESCEND only comes from the failsafe).
SELECTABLE_MODES = (FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.MISSION, FlightMode.RETURN, FlightMode.LAND,
                    FlightMode.OFFBOARD, FlightMode.POSCTL)

#: ArduCopter's mode numbers (pymavlink ``mode_mapping_acm``) as the generic profile maps them: what pymavlink and
#: MAVProxy send a MAV_AUTOPILOT_GENERIC quadrotor (SET_MODE custom_mode, DO_SET_MODE param2). Any other → refused.
ARDUCOPTER_MODES = {3: FlightMode.MISSION,  # AUTO
                    4: FlightMode.HOLD,  # GUIDED (no guided mode here: hold where it is)
                    5: FlightMode.HOLD,  # LOITER
                    6: FlightMode.RETURN,  # RTL
                    9: FlightMode.LAND,  # LAND
                    16: FlightMode.POSCTL,  # POSHOLD
                    17: FlightMode.HOLD,  # BRAKE
                    21: FlightMode.RETURN}  # SMART_RTL

#: Extra names accepted by :func:`mode_from_name` (pymavlink's ``px4_map`` keys), normalised.
_ALIASES = {"loiter": FlightMode.HOLD, "rtl": FlightMode.RETURN, "return": FlightMode.RETURN}


def _normalised(name: str) -> str:
    return "".join(c for c in name.lower() if c.isalnum())


def encode_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """PX4 ``custom_mode``: main mode in byte 2, sub mode in byte 3."""
    if not (0 <= main_mode <= 255 and 0 <= sub_mode <= 255):
        raise ValueError(f"main_mode/sub_mode: must be bytes (got {main_mode!r}, {sub_mode!r})")
    return (int(main_mode) << 16) | (int(sub_mode) << 24)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main mode, sub mode) of a PX4 ``custom_mode``."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


def mode_from_px4(main_mode: int, sub_mode: int) -> FlightMode | None:
    """The selectable mode with these PX4 codes, or None (e.g. MANUAL, OFFBOARD, AUTO.READY)."""
    for mode in SELECTABLE_MODES:
        if mode.main_mode == int(main_mode) and mode.sub_mode == int(sub_mode):
            return mode
    return None


def mode_from_name(name: str) -> FlightMode | None:
    """Mode from a PX4 name ("AUTO.RTL"), a MAVSDK name ("ReturnToLaunch") or a pymavlink name ("RTL")."""
    key = _normalised(name)
    for mode in SELECTABLE_MODES:
        if key in (_normalised(mode.px4_name), _normalised(mode.mavsdk_name), mode.name.lower()):
            return mode
    return _ALIASES.get(key)


_CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_AUTO_FLAGS = mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED \
    | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
_POSCTL_FLAGS = mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED \
    | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED


def base_mode(armed: bool, mode: FlightMode | None = None) -> int:
    """HEARTBEAT.base_mode: CUSTOM_MODE_ENABLED, SAFETY_ARMED when armed, and the mode's flags as PX4 sets them
    (``get_mavlink_navigation_mode``): Position and Orbit MANUAL_INPUT|STABILIZE|GUIDED, every AUTO mode and
    Offboard AUTO|STABILIZE|GUIDED. ``mode`` None: the AUTO flags whatever the mode (the generic profile).
    HIL_ENABLED is never set (QGC would drop its Sensors page, MAVSDK copy it into every DO_SET_MODE)."""
    flags = _POSCTL_FLAGS if mode is FlightMode.POSCTL or mode is FlightMode.ORBIT else _AUTO_FLAGS
    return _CUSTOM | flags | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)


__all__ = ["Px4MainMode", "Px4AutoSubMode", "Px4PosctlSubMode", "FlightMode", "SELECTABLE_MODES", "encode_custom_mode",
           "decode_custom_mode", "mode_from_px4", "ARDUCOPTER_MODES", "mode_from_name", "base_mode"]
