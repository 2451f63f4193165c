"""The identity the GCS link presents (``gcs.profile``): PX4's MAVLink interface, emulated, or a generic autopilot.

``px4`` (the default) makes every ground station take its PX4 code paths (docs/px4-interface.md §1): HEARTBEAT
autopilot MAV_AUTOPILOT_PX4 with base_mode flags per mode as PX4 sets them, AUTOPILOT_VERSION reporting the PX4
interface level emulated, and the PX4 parameter table (:func:`autopilot.mavlink.params.param_table`). This is
PX4's interface emulated by another autopilot, not PX4: the project's own version travels in
``middleware_sw_version`` and ``flight_custom_version``. ``generic`` is the interface before the PX4 work:
MAV_AUTOPILOT_GENERIC, the AUTO flags in every mode, the package version as flight_sw_version; there, as
pymavlink and MAVProxy expect of a generic quadrotor, integer parameters travel C-cast and mode requests below
65536 are ArduCopter's mode numbers (:data:`autopilot.vehicle.modes.ARDUCOPTER_MODES`).
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.vehicle.modes import FlightMode, base_mode

#: The PX4 release whose interface is emulated: 1.15 is the first with the standard-modes protocol, and QGC's
#: PX4 plugin warns below 1.4.1 (``PX4FirmwarePlugin::_handleAutopilotVersion``).
PX4_VERSION = (1, 15, 0)


def package_version() -> tuple[int, int, int]:
    """The fxt-sitl package version as (major, minor, patch); zeros when it is not installed."""
    try:
        from importlib.metadata import version

        parts = [int(p) for p in version("fxt-sitl").split(".")[:3] if p.isdigit()]
    except Exception:
        parts = []
    major, minor, patch = (parts + [0, 0, 0])[:3]
    return major, minor, patch


def encode_version(major: int, minor: int, patch: int,
                   kind: int = mavlink2.FIRMWARE_VERSION_TYPE_OFFICIAL) -> int:
    """AUTOPILOT_VERSION's ``*_sw_version``: major<<24 | minor<<16 | patch<<8 | FIRMWARE_VERSION_TYPE."""
    return (major & 0xFF) << 24 | (minor & 0xFF) << 16 | (patch & 0xFF) << 8 | (kind & 0xFF)


@dataclass(frozen=True)
class GcsProfile:
    """What HEARTBEAT and AUTOPILOT_VERSION say about the vehicle under one ``gcs.profile``."""

    name: str
    autopilot: int  #: HEARTBEAT.autopilot (MAV_AUTOPILOT)
    mode_flags: bool  #: base_mode carries each mode's flags (PX4) rather than the AUTO flags always

    @property
    def px4(self) -> bool:
        return self.name == "px4"

    def base_mode(self, armed: bool, mode: FlightMode) -> int:
        return base_mode(armed, mode if self.mode_flags else None)

    def capabilities(self, implemented: int) -> int:
        """AUTOPILOT_VERSION.capabilities: ``implemented`` with the parameter encoding of this profile — px4
        PARAM_ENCODE_BYTEWISE (as PX4), generic PARAM_ENCODE_C_CAST (what pymavlink/MAVProxy assume for a
        non-PX4 autopilot; QGC picks its encoding from these bits)."""
        bytewise, c_cast = (mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                            mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        return (implemented & ~(bytewise | c_cast)) | (bytewise if self.px4 else c_cast)

    def flight_sw_version(self) -> int:
        """px4: the PX4 interface level emulated (1.15.0 OFFICIAL); generic: the package version."""
        return encode_version(*(PX4_VERSION if self.px4 else package_version()))

    def middleware_sw_version(self) -> int:
        """The project's own version (both profiles)."""
        return encode_version(*package_version())

    def flight_custom_version(self) -> list[int]:
        """px4: the project's version in bytes 2, 1, 0 (QGC shows them as PX4's custom version); generic: zeros."""
        if not self.px4:
            return [0] * 8
        major, minor, patch = package_version()
        return [patch, minor, major, 0, 0, 0, 0, 0]


PROFILES = {"px4": GcsProfile("px4", mavlink2.MAV_AUTOPILOT_PX4, True),
            "generic": GcsProfile("generic", mavlink2.MAV_AUTOPILOT_GENERIC, False)}


def profile(name: str) -> GcsProfile:
    """The profile named by ``gcs.profile`` (validated by the config; KeyError otherwise)."""
    return PROFILES[name]


__all__ = ["GcsProfile", "PROFILES", "PX4_VERSION", "profile", "package_version", "encode_version"]
