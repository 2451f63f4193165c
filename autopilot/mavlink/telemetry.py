"""Telemetry to ground stations: a stream scheduler with per-message rates and the message builders.

:class:`StreamScheduler` keeps one interval per streamed message (defaults from ``gcs.rates``, Hz of wall-clock
time; changed by MAV_CMD_SET_MESSAGE_INTERVAL, read back by MAV_CMD_GET_MESSAGE_INTERVAL). Intervals are
clamped to ≥ 10 ms (the 100 Hz loop), so one poll sends each message at most once: the work per loop turn is
bounded by the number of streams.

:class:`TelemetryService` is a MAVLink service (``handles`` / ``handle`` / ``poll``, autopilot.mavlink.service):
it answers TIMESYNC, sends what is due (broadcast to every ground station), sends HEARTBEAT and
EXTENDED_SYS_STATE at once when arming, mode, system status or landed state change, forwards the vehicle's
events (STATUSTEXT, MISSION_ITEM_REACHED) and registers the commands SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL,
REQUEST_MESSAGE, REQUEST_PROTOCOL_VERSION, REQUEST_AUTOPILOT_CAPABILITIES and GET_HOME_POSITION (each copy of a
request gets its message). The builders read a
:class:`autopilot.vehicle.vehicle.VehicleSnapshot`; docs/gcs-telemetry.md lists every field's source.
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass, fields
from typing import Any, Callable, Iterable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.config import GcsRates
from autopilot.guidance.geo import ned_to_geodetic
from autopilot.mavlink.commands import CommandOutcome, CommandRequest, CommandService
from autopilot.mavlink.profile import PROFILES, GcsProfile
from autopilot.mavlink.service import PROTOCOL_CAPABILITIES, SYSTEM_ID, Peer, SendFn
from autopilot.mavlink.statustext import statustext
from autopilot.telemetry.schema import quaternion_wxyz
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.vehicle import GpsFix, VehicleSnapshot
from sitl_common.mavlink_wire import RawMessage

M = mavlink2
MIN_INTERVAL_S = 0.01  #: fastest stream: one message per 10 ms control tick
UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF
INT32_MAX = 2**31 - 1

#: MAVLink version this autopilot speaks (PROTOCOL_VERSION.version: 2.0 → 200; accepts 1.0 input: min 100).
PROTOCOL_VERSION_ID = 300
_PROTOCOL_VERSION_CRC_EXTRA = 217  # minimal.xml's PROTOCOL_VERSION (not in pymavlink 2.4.50's common.py)

#: SYS_STATUS sensor bits this vehicle has (present and enabled); health in :func:`sys_status`.
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS
           | M.MAV_SYS_STATUS_SENSOR_BATTERY | M.MAV_SYS_STATUS_PREARM_CHECK)
#: Control bits, enabled while armed.
CONTROLS = (M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
_IMU = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
        | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)
#: A GPS fix older than this (vehicle time) is not healthy.
GPS_STALE_S = 1.0


@dataclass(frozen=True)
class Stream:
    name: str  # MAVLink message name
    msgid: int
    rate_field: str  # field of GcsRates with its default rate


STREAMS: tuple[Stream, ...] = tuple(Stream(n, getattr(M, f"MAVLINK_MSG_ID_{n}"), f) for n, f in (
    ("HEARTBEAT", "heartbeat_hz"), ("SYS_STATUS", "sys_status_hz"), ("ATTITUDE", "attitude_hz"),
    ("ATTITUDE_QUATERNION", "attitude_quaternion_hz"), ("LOCAL_POSITION_NED", "local_position_ned_hz"),
    ("GLOBAL_POSITION_INT", "global_position_int_hz"), ("GPS_RAW_INT", "gps_raw_int_hz"), ("VFR_HUD", "vfr_hud_hz"),
    ("ALTITUDE", "altitude_hz"), ("HOME_POSITION", "home_position_hz"),
    ("EXTENDED_SYS_STATE", "extended_sys_state_hz"), ("BATTERY_STATUS", "battery_status_hz"),
    ("SYSTEM_TIME", "system_time_hz"), ("WIND_COV", "wind_cov_hz"), ("MISSION_CURRENT", "mission_current_hz"),
    ("HIGHRES_IMU", "highres_imu_hz")))
STREAM_BY_ID = {s.msgid: s for s in STREAMS}
assert {s.rate_field for s in STREAMS} == {f.name for f in fields(GcsRates)}


# ================================================================================================ scheduler
class StreamScheduler:
    """Per-message intervals (s; ``inf`` = off) and next send times, on the caller's monotonic clock.

    The default intervals (``gcs.rates``, or a SET_MESSAGE_INTERVAL without a peer) are the broadcast stream;
    a SET_MESSAGE_INTERVAL from a ground station (``peer``) sets that station's own interval for the message
    (PX4 keeps rates per link): it gets the message on its own schedule and is left out of the broadcast of it
    (:meth:`overridden`), so one station's rate change does not change another's.
    """

    def __init__(self, rates: GcsRates):
        self._default: dict[str, float] = {}
        self._override: dict[str, float] = {}
        self._next: dict[str, float] = {s.name: 0.0 for s in STREAMS}
        self._peer: dict[Peer, dict[str, list[float]]] = {}  # peer → name → [interval, next]
        self.set_rates(rates)

    @staticmethod
    def _interval(rate_hz: float) -> float:
        return math.inf if rate_hz <= 0.0 else max(1.0 / rate_hz, MIN_INTERVAL_S)

    def set_rates(self, rates: GcsRates) -> None:
        """New default rates (parameters); a stream whose default changed drops its SET_MESSAGE_INTERVALs."""
        for s in STREAMS:
            new = self._interval(getattr(rates, s.rate_field))
            if self._default.get(s.name) != new:
                self._default[s.name] = new
                self._override.pop(s.name, None)
                for own in self._peer.values():
                    own.pop(s.name, None)
                self._next[s.name] = 0.0  # the new rate starts now

    def interval_s(self, name: str, peer: Peer | None = None) -> float:
        own = self._peer.get(peer, {}).get(name) if peer is not None else None
        return own[0] if own is not None else self._override.get(name, self._default[name])

    def set_interval(self, msgid: int, interval_us: float, now_s: float = 0.0, peer: Peer | None = None) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: ``interval_us`` > 0 sets it (clamped to ≥ 10 ms), −1 stops the stream,
        0 restores the default — for ``peer`` only, or (None) for the broadcast. Unknown message ids and other
        values → DENIED."""
        stream = STREAM_BY_ID.get(int(msgid)) if math.isfinite(msgid) and msgid == int(msgid) else None
        if stream is None or not math.isfinite(interval_us):
            return M.MAV_RESULT_DENIED
        if interval_us == 0:
            interval = None
        elif interval_us == -1:
            interval = math.inf
        elif interval_us > 0:
            interval = max(interval_us * 1e-6, MIN_INTERVAL_S)
        else:
            return M.MAV_RESULT_DENIED
        if peer is None:
            if interval is None:
                self._override.pop(stream.name, None)
            else:
                self._override[stream.name] = interval
            self._next[stream.name] = now_s  # the new rate starts now
        elif interval is None:
            self._peer.get(peer, {}).pop(stream.name, None)
        else:
            self._peer.setdefault(peer, {})[stream.name] = [interval, now_s]
        return M.MAV_RESULT_ACCEPTED

    def interval_us(self, msgid: int, peer: Peer | None = None) -> int:
        """MESSAGE_INTERVAL.interval_us (as ``peer`` gets it): µs, −1 off, 0 not available (not a stream)."""
        stream = STREAM_BY_ID.get(int(msgid))
        if stream is None:
            return 0
        iv = self.interval_s(stream.name, peer)
        return -1 if math.isinf(iv) else int(round(iv * 1e6))

    def overridden(self, name: str) -> list[Peer]:
        """The ground stations with an interval of their own for ``name`` (left out of its broadcast)."""
        return [peer for peer, own in self._peer.items() if name in own]

    def forget(self, keep) -> None:
        """Drop the intervals of peers not in ``keep`` (ground stations gone)."""
        for peer in [p for p in self._peer if p not in keep]:
            del self._peer[peer]

    @staticmethod
    def _step(next_s: float, iv: float, now_s: float) -> float:
        return next_s + iv if next_s + iv > now_s else now_s + iv  # no catch-up burst after a stall

    def due(self, now_s: float) -> list[str]:
        """Broadcast streams to send now; each is rescheduled one interval on."""
        out = []
        for name, next_s in self._next.items():
            if now_s >= next_s:
                iv = self.interval_s(name)
                if math.isinf(iv):  # off until SET_MESSAGE_INTERVAL or a parameter turns it on again
                    self._next[name] = math.inf
                    continue
                out.append(name)
                self._next[name] = self._step(next_s, iv, now_s)
        return out

    def due_for_peers(self, now_s: float) -> list[tuple[str, Peer]]:
        """(stream, peer) pairs due now on the peers' own intervals."""
        out = []
        for peer, own in self._peer.items():
            for name, entry in own.items():
                iv, next_s = entry
                if now_s >= next_s and not math.isinf(iv):
                    out.append((name, peer))
                    entry[1] = self._step(next_s, iv, now_s)
        return out

    def next_deadline_s(self) -> float:
        own = [e[1] for o in self._peer.values() for e in o.values() if not math.isinf(e[0])]
        return min(min(self._next.values()), min(own, default=math.inf))


# ================================================================================================ builders
def _int_or(x: float, scale: float, missing: int, lo: int, hi: int) -> int:
    if not math.isfinite(x):
        return missing
    return int(min(max(round(x * scale), lo), hi))


def time_boot_ms(snap: VehicleSnapshot) -> int:
    return int(snap.t_s * 1000.0) & 0xFFFFFFFF


def heartbeat(mav, snap: VehicleSnapshot | None, profile: GcsProfile = PROFILES["px4"]):
    """HEARTBEAT: MAV_TYPE_QUADROTOR, the profile's autopilot and base_mode flags, PX4 custom_mode."""
    if snap is None:
        return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, profile.autopilot,
                                    profile.base_mode(False, FlightMode.HOLD), FlightMode.HOLD.custom_mode,
                                    M.MAV_STATE_BOOT)
    return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, profile.autopilot, profile.base_mode(snap.armed, snap.mode),
                                snap.mode.custom_mode, snap.system_status)


def gps_healthy(snap: VehicleSnapshot) -> bool:
    g = snap.gps
    return g is not None and g.fix_type >= 3 and snap.t_s - g.t_s < GPS_STALE_S


def sys_status(mav, snap: VehicleSnapshot, load: float = 0.0, errors_comm: int = 0):
    """SYS_STATUS: sensors present/enabled/healthy (incl. the pre-arm bit and the geofence: present, enabled
    while one is enforced, healthy unless breached), loop load, battery."""
    health = 0
    if snap.sensors_alive:
        health |= _IMU | CONTROLS
        if snap.estimate_valid:
            health |= M.MAV_SYS_STATUS_AHRS
    if gps_healthy(snap):
        health |= M.MAV_SYS_STATUS_SENSOR_GPS
    b = snap.battery
    if b.remaining > snap.battery_low:
        health |= M.MAV_SYS_STATUS_SENSOR_BATTERY
    if snap.prearm_ok:
        health |= M.MAV_SYS_STATUS_PREARM_CHECK
    if not snap.geofence_breached:  # (MAVProxy says "fence breach" when the bit is present and unhealthy)
        health |= M.MAV_SYS_STATUS_GEOFENCE
    present = SENSORS | CONTROLS | M.MAV_SYS_STATUS_GEOFENCE
    enabled = SENSORS | (CONTROLS if snap.armed else 0) | (M.MAV_SYS_STATUS_GEOFENCE if snap.geofence_enabled else 0)
    return mav.sys_status_encode(present, enabled, health & present, _int_or(load, 1000.0, 0, 0, 1000),
                                 _int_or(b.voltage_v, 1000.0, UINT16_MAX, 0, UINT16_MAX - 1),
                                 _int_or(b.current_a, 100.0, -1, -1, INT16_MAX),
                                 _int_or(b.remaining, 100.0, -1, 0, 100), 0, min(errors_comm, UINT16_MAX), 0, 0, 0, 0)


def attitude(mav, snap: VehicleSnapshot):
    r, p, y = (float(a) for a in snap.euler_rad)
    wx, wy, wz = (float(w) for w in snap.body_rates_rad_s)
    return mav.attitude_encode(time_boot_ms(snap), r, p, y, wx, wy, wz)


def attitude_quaternion(mav, snap: VehicleSnapshot):
    q = quaternion_wxyz(snap.euler_rad)
    wx, wy, wz = (float(w) for w in snap.body_rates_rad_s)
    return mav.attitude_quaternion_encode(time_boot_ms(snap), *q, wx, wy, wz, [0.0, 0.0, 0.0, 0.0])


def local_position_ned(mav, snap: VehicleSnapshot):
    """LOCAL_POSITION_NED from the estimate; none while it is invalid (the plant gone: no frozen position)."""
    if not snap.estimate_valid:
        return None
    x, y, z = (float(v) for v in snap.position_ned_m)
    vx, vy, vz = (float(v) for v in snap.velocity_ned_mps)
    return mav.local_position_ned_encode(time_boot_ms(snap), x, y, z, vx, vy, vz)


def _heading_deg(snap: VehicleSnapshot) -> float:
    return math.degrees(float(snap.euler_rad[2])) % 360.0


def _relative_alt_m(snap: VehicleSnapshot) -> float:
    home_z = float(snap.home_ned_m[2]) if snap.home_ned_m is not None else 0.0
    return home_z - float(snap.position_ned_m[2])


def global_position_int(mav, snap: VehicleSnapshot):
    """GLOBAL_POSITION_INT from the estimate about the GPS-learned origin (None before the origin is known)."""
    if snap.origin is None or not snap.estimate_valid:
        return None
    lat, lon, alt = ned_to_geodetic(snap.origin, snap.position_ned_m)
    vx, vy, vz = (_int_or(float(v), 100.0, 0, -32767, 32767) for v in snap.velocity_ned_mps)
    return mav.global_position_int_encode(time_boot_ms(snap), int(round(lat * 1e7)), int(round(lon * 1e7)),
                                          int(round(alt * 1000.0)), int(round(_relative_alt_m(snap) * 1000.0)),
                                          vx, vy, vz, _int_or(_heading_deg(snap), 100.0, UINT16_MAX, 0, 35999))


def gps_raw_int(mav, snap: VehicleSnapshot):
    """GPS_RAW_INT: the plant's GPS solution as received (HIL_GPS), NO_GPS before the first one, NO_FIX (no
    satellites) once the last is older than GPS_STALE_S (the plant gone: no frozen fix)."""
    g: GpsFix | None = snap.gps
    t_us = int(snap.t_s * 1e6)
    if g is None:
        return mav.gps_raw_int_encode(t_us, M.GPS_FIX_TYPE_NO_GPS, 0, 0, 0, UINT16_MAX, UINT16_MAX, UINT16_MAX,
                                      UINT16_MAX, 255)
    fresh = snap.t_s - g.t_s < GPS_STALE_S
    return mav.gps_raw_int_encode(
        int(g.t_s * 1e6), g.fix_type if fresh else M.GPS_FIX_TYPE_NO_FIX, int(round(g.lat_deg * 1e7)),
        int(round(g.lon_deg * 1e7)),
        int(round(g.alt_amsl_m * 1000.0)), _int_or(g.eph_m, 100.0, UINT16_MAX, 0, UINT16_MAX - 1),
        _int_or(g.epv_m, 100.0, UINT16_MAX, 0, UINT16_MAX - 1),
        _int_or(g.ground_speed_mps, 100.0, UINT16_MAX, 0, UINT16_MAX - 1),
        _int_or(g.course_deg, 100.0, UINT16_MAX, 0, 35999), min(g.satellites, 254) if fresh else 0)


def vfr_hud(mav, snap: VehicleSnapshot):
    """VFR_HUD: airspeed = |v − wind estimate| (ground speed while no wind is estimated), heading, throttle %."""
    v = np.asarray(snap.velocity_ned_mps, float)
    w = snap.wind_ned_mps
    air = v - w if w is not None and np.all(np.isfinite(w)) else v
    alt = snap.origin.alt_amsl_m - float(snap.position_ned_m[2]) if snap.origin is not None else -float(
        snap.position_ned_m[2])
    throttle = _int_or(snap.thrust_n / snap.thrust_max_n, 100.0, 0, 0, 100)
    return mav.vfr_hud_encode(float(np.linalg.norm(air)), float(math.hypot(v[0], v[1])),
                              int(_heading_deg(snap)) % 360, throttle, alt, -float(v[2]))


def altitude(mav, snap: VehicleSnapshot):
    """ALTITUDE: monotonic/local = −z, AMSL about the origin, relative to home; terrain unknown (NaN)."""
    local = -float(snap.position_ned_m[2])
    amsl = snap.origin.alt_amsl_m + local if snap.origin is not None else math.nan
    return mav.altitude_encode(int(snap.t_s * 1e6), local, amsl, local, _relative_alt_m(snap), math.nan, math.nan)


def home_position(mav, snap: VehicleSnapshot):
    if snap.home_geodetic is None or snap.home_ned_m is None:
        return None
    lat, lon, alt = snap.home_geodetic
    x, y, z = (float(v) for v in snap.home_ned_m)
    return mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
                                    x, y, z, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(snap.t_s * 1e6))


def extended_sys_state(mav, snap: VehicleSnapshot):
    return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, snap.landed_state)


def battery_status(mav, snap: VehicleSnapshot):
    """BATTERY_STATUS: cells of equal voltage (mV, 1-10 then voltages_ext), current cA, drawn mAh, %, s left."""
    b = snap.battery
    cell_mv = _int_or(b.cell_voltage_v, 1000.0, UINT16_MAX, 0, UINT16_MAX - 1)
    cells = [cell_mv if i < b.cells else UINT16_MAX for i in range(10)]
    ext = [cell_mv if 10 + i < b.cells else 0 for i in range(4)]
    capacity_mah = b.used_mah / max(1.0 - b.remaining, 1e-9) if b.remaining < 1.0 else math.nan
    left_s = (b.remaining * capacity_mah / 1000.0 / b.current_a * 3600.0
              if b.current_a > 0.1 and math.isfinite(capacity_mah) else 0.0)
    if b.remaining <= snap.battery_critical:
        state = M.MAV_BATTERY_CHARGE_STATE_CRITICAL
    elif b.remaining <= snap.battery_low:
        state = M.MAV_BATTERY_CHARGE_STATE_LOW
    else:
        state = M.MAV_BATTERY_CHARGE_STATE_OK
    return mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, INT16_MAX, cells,
                                     _int_or(b.current_a, 100.0, -1, -1, INT16_MAX),
                                     _int_or(b.used_mah, 1.0, -1, 0, INT32_MAX), -1,
                                     _int_or(b.remaining, 100.0, -1, 0, 100), _int_or(left_s, 1.0, 0, 0, INT32_MAX),
                                     state, ext, 0, 0)


#: HIGHRES_IMU.fields_updated: accelerometer and gyro (x, y, z), absolute pressure, pressure altitude, temperature.
HIGHRES_IMU_FIELDS = 0b111111 | 1 << 9 | 1 << 11 | 1 << 12


def highres_imu(mav, snap: VehicleSnapshot):
    """HIGHRES_IMU (MAVSDK's ``telemetry.imu()``, ``set_rate_imu``): the IMU sample flown (specific force and body
    rates, FRD), the pressure of the ISA standard atmosphere at the estimated altitude (hPa; the plant's
    barometer is not forwarded) and its temperature; no magnetometer (NaN, not in fields_updated). None before
    the first IMU sample."""
    if snap.accel_frd_mps2 is None:
        return None
    ax, ay, az = (float(a) for a in snap.accel_frd_mps2)
    gx, gy, gz = (float(w) for w in snap.body_rates_rad_s)
    alt = (snap.origin.alt_amsl_m if snap.origin is not None else 0.0) - float(snap.position_ned_m[2])
    temp_k = 288.15 - 0.0065 * alt
    pressure_hpa = 1013.25 * (temp_k / 288.15) ** 5.25588
    nan = math.nan
    return mav.highres_imu_encode(int(snap.t_s * 1e6), ax, ay, az, gx, gy, gz, nan, nan, nan, pressure_hpa, 0.0,
                                  alt, temp_k - 273.15, HIGHRES_IMU_FIELDS, 0)


def system_time(mav, snap: VehicleSnapshot, unix_us: int):
    return mav.system_time_encode(int(unix_us), time_boot_ms(snap))


def wind_cov(mav, snap: VehicleSnapshot):
    """WIND_COV: the felt wind (eq 22 inverted on the drag part of z3, autopilot.vehicle.vehicle), NED m/s;
    NaN on the ground (no estimate). var_horiz/var_vert carry the 1-STD variability (m/s), as the spec says."""
    w = snap.wind_ned_mps
    alt = snap.origin.alt_amsl_m - float(snap.position_ned_m[2]) if snap.origin is not None else math.nan
    if w is None or not snap.armed:
        return mav.wind_cov_encode(int(snap.t_s * 1e6), math.nan, math.nan, math.nan, math.nan, math.nan, alt,
                                   math.nan, math.nan)
    return mav.wind_cov_encode(int(snap.t_s * 1e6), float(w[0]), float(w[1]), float(w[2]),
                               snap.wind_std_horizontal_mps, snap.wind_std_vertical_mps, alt, math.nan, math.nan)


def autopilot_version(mav, system_id: int = SYSTEM_ID, profile: GcsProfile = PROFILES["px4"]):
    """AUTOPILOT_VERSION: capabilities = service.PROTOCOL_CAPABILITIES (what is implemented; the parameter encoding
    bit per profile); versions per profile
    (px4: flight_sw_version 1.15.0, the PX4 interface emulated; the project's own in middleware_sw_version and
    flight_custom_version)."""
    zeros8 = [0] * 8
    return mav.autopilot_version_encode(profile.capabilities(PROTOCOL_CAPABILITIES), profile.flight_sw_version(),
                                        profile.middleware_sw_version(), 0, 0, profile.flight_custom_version(),
                                        zeros8, zeros8, 0, 0, system_id, [0] * 18)


def protocol_version() -> RawMessage:
    """PROTOCOL_VERSION (id 300): version 200, min 100, max 200; spec/library hashes unknown (zeros)."""
    payload = struct.pack("<HHH8s8s", 200, 100, 200, bytes(8), bytes(8))
    return RawMessage("PROTOCOL_VERSION", PROTOCOL_VERSION_ID, _PROTOCOL_VERSION_CRC_EXTRA, payload)


# ================================================================================================ the service
SnapshotFn = Callable[[], "VehicleSnapshot | None"]


class TelemetryService:
    """Streams, TIMESYNC answers, event forwarding and the telemetry commands (see the module docstring).

    ``snapshot()`` gives the vehicle now; ``mission_current()`` the MISSION_CURRENT message (the mission
    service's); ``status()`` optional ``{"load": 0..1, "errors_comm": n}`` for SYS_STATUS; ``unix_time_us()``
    the wall clock for SYSTEM_TIME.
    """

    handles = frozenset({"TIMESYNC"})

    def __init__(self, send: SendFn, mav, rates: GcsRates, snapshot: SnapshotFn, *,
                 mission_current: Callable[[], Any] | None = None, status: Callable[[], dict] | None = None,
                 unix_time_us: Callable[[], int] = lambda: time.time_ns() // 1000,
                 destinations: Callable[[], list[Peer]] | None = None, profile: GcsProfile = PROFILES["px4"]):
        self._send = send
        self.destinations = destinations  # the ground stations a broadcast reaches (per-station intervals)
        self.profile = profile
        self.mav = mav
        self.scheduler = StreamScheduler(rates)
        self.snapshot = snapshot
        self.mission_current = mission_current
        self.status = status
        self.unix_time_us = unix_time_us
        self._last_state: tuple | None = None
        self._last_landed: int | None = None
        #: REQUEST_MESSAGE answers other services give: {msgid: fn(request, peer | None) -> result}
        self.requestable: dict[int, Callable[[CommandRequest, "Peer | None"], Any]] = {}
        self.counters = {"sent": 0, "timesync": 0, "events": 0, "requested": 0}

    # -- the service interface ----------------------------------------------------------------------
    def handle(self, msg, peer: Peer, now_s: float) -> None:
        if msg.get_type() == "TIMESYNC" and msg.tc1 == 0:  # a request: answer with our time (ns), echo ts1
            snap = self.snapshot()
            t_ns = int(snap.t_s * 1e9) if snap is not None else int(now_s * 1e9)
            self.counters["timesync"] += 1
            self._send(self.mav.timesync_encode(max(t_ns, 1), msg.ts1), peer)

    def poll(self, now_s: float) -> None:
        snap = self.snapshot()
        if snap is not None:
            state = (snap.armed, snap.mode.custom_mode, snap.system_status)
            if state != self._last_state:  # arming / mode / status change: tell the ground at once
                self._last_state = state
                self._emit("HEARTBEAT", snap, None)
            if snap.landed_state != self._last_landed:
                self._last_landed = snap.landed_state
                self._emit("EXTENDED_SYS_STATE", snap, None)
        sched = self.scheduler
        for name in sched.due(now_s):
            own = sched.overridden(name)
            if own and self.destinations is not None:  # those stations have their own interval for it
                msg = self.build(name, snap)
                for peer in self.destinations():
                    if msg is not None and peer not in own:
                        self.counters["sent"] += 1
                        self._send(msg, peer)
            else:
                self._emit(name, snap, None)
        pairs = sched.due_for_peers(now_s)
        if pairs:
            live = set(self.destinations()) if self.destinations is not None else None
            for name, peer in pairs:
                if live is None or peer in live:
                    self._emit(name, snap, peer)
            if live is not None:
                sched.forget(live)

    def next_deadline_s(self) -> float:
        return self.scheduler.next_deadline_s()

    def set_rates(self, rates: GcsRates) -> None:
        self.scheduler.set_rates(rates)

    # -- events ------------------------------------------------------------------------------------------
    def publish_events(self, events: Iterable, reached: Iterable[int] = ()) -> None:
        """STATUSTEXT for each event (severity, text) and MISSION_ITEM_REACHED for each seq, broadcast."""
        for ev in events:
            self.counters["events"] += 1
            self._send(statustext(self.mav, ev.severity, ev.text), None)
        for seq in reached:
            self._send(self.mav.mission_item_reached_encode(int(seq)), None)

    # -- building ----------------------------------------------------------------------------------------
    def build(self, name: str, snap: VehicleSnapshot | None = None):
        """The message ``name`` now, or None if it cannot be built yet (no vehicle state, no home, …)."""
        mav = self.mav
        if name == "HEARTBEAT":
            return heartbeat(mav, snap, self.profile)
        if name == "AUTOPILOT_VERSION":
            return autopilot_version(mav, mav.srcSystem, self.profile)
        if name == "PROTOCOL_VERSION":
            return protocol_version()
        if name == "MISSION_CURRENT":
            return self.mission_current() if self.mission_current is not None else None
        if snap is None:
            return None
        if name == "SYS_STATUS":
            st = self.status() if self.status is not None else {}
            return sys_status(mav, snap, st.get("load", 0.0), st.get("errors_comm", 0))
        if name == "SYSTEM_TIME":
            return system_time(mav, snap, self.unix_time_us())
        builder = _BUILDERS.get(name)
        return builder(mav, snap) if builder is not None else None

    def _emit(self, name: str, snap, peer: Peer | None) -> bool:
        msg = self.build(name, snap)
        if msg is None:
            return False
        self.counters["sent"] += 1
        self._send(msg, peer)
        return True

    # -- commands ----------------------------------------------------------------------------------------
    def register_commands(self, commands: CommandService, now: Callable[[], float] = time.monotonic) -> None:
        self._now = now
        commands.register(M.MAV_CMD_SET_MESSAGE_INTERVAL, self._cmd_set_interval)
        # the requests answer every copy (docs/px4-interface.md §1.2: MAVSDK asks twice, the same bytes)
        commands.register(M.MAV_CMD_GET_MESSAGE_INTERVAL, self._cmd_get_interval, repeatable=True)
        commands.register(M.MAV_CMD_REQUEST_MESSAGE, self._cmd_request_message, repeatable=True)
        commands.register(M.MAV_CMD_REQUEST_PROTOCOL_VERSION, self._cmd_request_named("PROTOCOL_VERSION"),
                          repeatable=True)
        commands.register(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, self._cmd_request_named("AUTOPILOT_VERSION"),
                          repeatable=True)
        # MAVProxy asks every 2 s until a HOME_POSITION arrives (TEMPORARILY_REJECTED before home exists)
        commands.register(M.MAV_CMD_GET_HOME_POSITION, self._cmd_request_named("HOME_POSITION"), repeatable=True)

    def _cmd_set_interval(self, req: CommandRequest) -> int:
        """For the ground station that asks (PX4 keeps rates per link), when the link knows its stations."""
        peer = req.peer if self.destinations is not None else None
        return self.scheduler.set_interval(req.param(1), req.param(2), self._now(), peer)

    def _cmd_get_interval(self, req: CommandRequest):
        msgid = req.param(1)
        if not (math.isfinite(msgid) and msgid == int(msgid) and int(msgid) in STREAM_BY_ID):
            return M.MAV_RESULT_DENIED
        peer = req.peer if self.destinations is not None else None
        reply = self.mav.message_interval_encode(int(msgid), self.scheduler.interval_us(int(msgid), peer))
        return CommandOutcome(M.MAV_RESULT_ACCEPTED, after_ack=lambda: self._send(reply, req.peer))

    def _cmd_request_message(self, req: CommandRequest):
        """MAV_CMD_REQUEST_MESSAGE: param1 message id; param7 2 = broadcast the answer, else to the requester.
        Not a message of ours → DENIED; ours but not available yet (e.g. HOME_POSITION before home) →
        TEMPORARILY_REJECTED."""
        msgid = req.param(1)
        if not (math.isfinite(msgid) and msgid == int(msgid)):
            return M.MAV_RESULT_DENIED
        msgid = int(msgid)
        if msgid in self.requestable:
            return self.requestable[msgid](req, None if req.param(7) == 2 else req.peer)
        name = {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "AUTOPILOT_VERSION",
                PROTOCOL_VERSION_ID: "PROTOCOL_VERSION"}.get(msgid) or getattr(STREAM_BY_ID.get(msgid), "name", None)
        if name is None:
            return M.MAV_RESULT_DENIED
        return self._answer_with(name, None if req.param(7) == 2 else req.peer)

    def _cmd_request_named(self, name: str):
        return lambda req: self._answer_with(name, req.peer)

    def _answer_with(self, name: str, peer: Peer | None):
        msg = self.build(name, self.snapshot())
        if msg is None:
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        self.counters["requested"] += 1
        return CommandOutcome(M.MAV_RESULT_ACCEPTED, after_ack=lambda: self._send(msg, peer))


_BUILDERS: dict[str, Callable] = {
    "ATTITUDE": attitude, "ATTITUDE_QUATERNION": attitude_quaternion, "LOCAL_POSITION_NED": local_position_ned,
    "GLOBAL_POSITION_INT": global_position_int, "GPS_RAW_INT": gps_raw_int, "VFR_HUD": vfr_hud,
    "ALTITUDE": altitude, "HOME_POSITION": home_position, "EXTENDED_SYS_STATE": extended_sys_state,
    "BATTERY_STATUS": battery_status, "WIND_COV": wind_cov, "HIGHRES_IMU": highres_imu,
}


__all__ = ["STREAMS", "STREAM_BY_ID", "Stream", "StreamScheduler", "TelemetryService", "RawMessage",
           "protocol_version", "autopilot_version", "heartbeat", "sys_status", "battery_status", "wind_cov",
           "statustext", "MIN_INTERVAL_S", "PROTOCOL_VERSION_ID"]
