"""The autopilot side of the HIL contract (docs/hil-contract.md; decisions in docs/autopilot.md).

:class:`HilLink` is a MAVLink service (``handles`` / ``handle(msg, peer, now_s)`` / ``poll(now_s)``, as in
:mod:`autopilot.mavlink.service`) for the plant link:

- it keeps the recent ATTITUDE and ODOMETRY by time and, on each HIL_SENSOR (id 0), assembles the tick's
  :class:`HilSample` from the ATTITUDE whose ``time_boot_ms`` and the ODOMETRY whose ``time_usec`` match
  that HIL_SENSOR's ``time_usec`` (position and attitude are the paper's measured outputs, HIL_SENSOR the
  IMU); parts reordered behind their HIL_SENSOR are waited for up to ``hil.assemble_wait_s``;
- it asks its client for one control step and replies with exactly one HIL_ACTUATOR_CONTROLS echoing
  the HIL_SENSOR's ``time_usec`` (``controls[0..3] = Ω_i/Ω_max`` ∈ [0, 1], ``mode`` = custom-mode flag |
  armed bit as PX4 sends it, ``flags`` = LOCKSTEP);
- time semantics (docs/hil-contract.md §Time and restarts): a HIL_SENSOR repeated with the same
  ``time_usec`` (the plant resending after a lost reply) gets the same reply again without a second
  control step; a sample older than the last tick (late, duplicated, reordered) is dropped and counted,
  never acted on; the flight restarts (:meth:`HilClient.hil_reset`) only when the plant says so —
  ODOMETRY's ``reset_counter`` moving on, or HIL_SENSOR's restart marker (``HIL_SENSOR_UPDATED_RESET``)
  on a time more than ``hil.restart_margin_s`` back;
- a sample whose matching ATTITUDE/ODOMETRY is missing or holds a non-finite value is *rejected*: the
  controller is not stepped, the client decides what to fly (see :class:`HilClient`);
- free-running real time: the plant's held-tick report (NAMED_VALUE_INT ``SIM_HELD``) is counted, and a
  run of ``hil.held_run_warn_ticks`` held ticks gives one warning line and :meth:`HilClient.hil_held`;
- HEARTBEAT to the plant: every :data:`CONNECT_HEARTBEAT_S` until the plant's first data arrives (and again
  while it is lost), so a plant started at the same moment starts flying within that interval, then at
  ``heartbeat_hz``; "plant lost"/"plant back" lines, drop counters.

The app feeds it CRC-checked frames (:meth:`HilLink.handle_frame`): the tick's ATTITUDE, ODOMETRY and
HIL_SENSOR are read as ``struct`` wire tuples (no pymavlink message object on the sensor→actuator path) and
the reply is framed straight from its values; :meth:`HilLink.handle` takes message objects (the service
interface) and does the same.

Time-semantics settings come from the config's ``hil`` table (:class:`autopilot.config.HilParams`):
``restart_margin_s``, ``assemble_wait_s``, ``held_run_warn_ticks``.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, NamedTuple, Protocol

import numpy as np

from autopilot.config import HilParams
from autopilot.control.types import Measurement
from autopilot.mathutil import all_finite
from autopilot.vehicle.vehicle import GpsFix
from sitl_common.hil_contract import (ATTITUDE, HEARTBEAT, HELD_TICKS_NAME, HIL_ACTUATOR_CONTROLS, HIL_GPS,
                                     HIL_SENSOR, NAMED_VALUE_INT, ODOMETRY, SENSOR_RESET_FLAG)
from sitl_common.mavlink_wire import MAGIC_V2, FrameEncoder, Layout, Peer, layout, mavlink

#: Reasons a sample is rejected (counted in ``HilLink.rejected``).
REJECT_KINDS = ("non_finite", "missing_attitude", "missing_odometry", "bad_odometry_frame")
#: Valid frames the link ignores (counted in ``HilLink.ignored``).
IGNORE_KINDS = ("foreign_source", "other_imu", "duplicate_sensor", "late_sample", "duplicate_sample",
                "stale_epoch", "unhandled_type")
_KEEP_PARTS = 8  # ATTITUDE/ODOMETRY kept per kind, by time (a tick needs the newest; the rest is reordering)

MODE_FLAG_CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # PX4 sets it in every HIL_ACTUATOR_CONTROLS
MODE_FLAG_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
FLAG_LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
_ZEROS16 = [0.0] * 16
#: HEARTBEAT interval (s) while no plant data has arrived yet or the plant is lost: a plant that starts at
#: the same moment as the autopilot (or restarts) gets its peer within this time instead of up to 1 s.
CONNECT_HEARTBEAT_S = 0.02

# Where the fields the link reads sit in the contract's wire tuples (Layout.unpack).
_ATT_TIME, _ATT_EULER = ATTITUDE.index("time_boot_ms"), ATTITUDE.index("roll")  # roll, pitch, yaw follow
_ODO_TIME, _ODO_POS, _ODO_FRAME = ODOMETRY.index("time_usec"), ODOMETRY.index("x"), ODOMETRY.index("frame_id")
_ODO_RESET = ODOMETRY.index("reset_counter")
_SEN_TIME, _SEN_ACC, _SEN_GYRO = HIL_SENSOR.index("time_usec"), HIL_SENSOR.index("xacc"), HIL_SENSOR.index("xgyro")
_SEN_ID, _SEN_FIELDS = HIL_SENSOR.index("id"), HIL_SENSOR.index("fields_updated")
_NVI_TIME, _NVI_VALUE, _NVI_NAME = (NAMED_VALUE_INT.index(f) for f in ("time_boot_ms", "value", "name"))
_PACKER = FrameEncoder(0, 0)  # frames for message objects handed to HilLink.handle (never sent)
# HIL_ACTUATOR_CONTROLS in wire order: time_usec, flags, controls[16], mode (framed by FrameEncoder.frame)
assert (HIL_ACTUATOR_CONTROLS.index("flags"), HIL_ACTUATOR_CONTROLS.index("controls"),
        HIL_ACTUATOR_CONTROLS.index("mode")) == (1, 2, 18)


class HilSample(NamedTuple):
    """One control tick's inputs (a per-tick message). ``measurement`` is None when the sample was rejected (see
    ``rejected``); ``gps`` is the GPS fix (HIL_GPS) that arrived with this tick, if one did."""

    time_usec: int
    measurement: Measurement | None
    rejected: str | None = None
    gps: GpsFix | None = None


class Actuation(NamedTuple):
    """What the client flies this tick: four motor speeds (rad/s, eq 13 numbering) and the arming state."""

    motor_speeds_rad_s: tuple[float, float, float, float] | np.ndarray
    armed: bool


class HilClient(Protocol):
    """The vehicle behind the link (the app's flight core).

    Optional, called only if the client has it: ``hil_held(run_ticks, total_ticks)``: the plant
    (free-running real time, docs/hil-contract.md §Clocks) flew ``run_ticks`` ticks in a row
    with a held command — replies too late — once per run, when it reaches ``hil.held_run_warn_ticks``;
    ``total_ticks`` is the plant's count so far. A STATUSTEXT and a failsafe belong there.
    """

    def hil_tick(self, sample: HilSample) -> Actuation:
        """One control step for a new tick (called once per distinct HIL_SENSOR time)."""

    def hil_replied(self, sample: HilSample, recv_ns: int, computed_ns: int, reply_ns: int) -> None:
        """Post-reply work for the tick (logs, telemetry): off the sensor→actuator path."""

    def hil_reset(self) -> None:
        """The plant restarted its flight (its restart marker, never a late packet): reset controller,
        observers, scenario — the vehicle is at its start again."""


_GPS = {name: HIL_GPS.index(name) for name in ("time_usec", "lat", "lon", "alt", "eph", "epv", "vel", "vn", "ve", "vd",
                                                "cog", "fix_type", "satellites_visible")}
_UINT16_MAX = 0xFFFF


def gps_fix_from_hil_gps(wire: tuple) -> GpsFix:
    """A HIL_GPS wire tuple (the plant's GPS solution) → :class:`GpsFix` (UINT16_MAX fields → NaN)."""
    def get(name: str):
        return wire[_GPS[name]]

    def cm(v: int) -> float:
        return math.nan if v == _UINT16_MAX else v / 100.0
    return GpsFix(t_s=get("time_usec") * 1e-6, lat_deg=get("lat") * 1e-7, lon_deg=get("lon") * 1e-7,
                  alt_amsl_m=get("alt") * 1e-3, fix_type=int(get("fix_type")),
                  satellites=int(get("satellites_visible")), eph_m=cm(get("eph")), epv_m=cm(get("epv")),
                  velocity_ned_mps=(get("vn") / 100.0, get("ve") / 100.0, get("vd") / 100.0),
                  ground_speed_mps=cm(get("vel")), course_deg=cm(get("cog")))


def controls_from_speeds(motor_speeds_rad_s, omega_max_rad_s: float) -> tuple[list[float], int]:
    """``controls[0..15]`` with ``controls[i] = Ω_i/Ω_max`` clamped to [0, 1]; non-finite → 0.

    Returns the 16 controls and how many values had to be replaced (non-finite) — never NaN on the wire.
    """
    controls = list(_ZEROS16)
    bad = 0
    for i, w in enumerate(motor_speeds_rad_s):
        u = float(w) / omega_max_rad_s
        if u != u or u in (math.inf, -math.inf):
            bad += 1
            u = 0.0
        controls[i] = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
    return controls, bad


class HilLink:
    """The autopilot's half of the lockstep HIL contract (one instance per plant)."""

    handles = frozenset({"ATTITUDE", "ODOMETRY", "HIL_SENSOR", "HIL_GPS", "NAMED_VALUE_INT", "HEARTBEAT"})

    def __init__(self, params: HilParams, plant: Peer, omega_max_rad_s: float, client: HilClient,
                 send_frame: Callable[[bytes, Peer], Any], log: Callable[[str], None],
                 clock_ns: Callable[[], int] = time.perf_counter_ns, timer=None,
                 encoder: FrameEncoder | None = None) -> None:
        """``send_frame(frame, peer)`` sends one MAVLink 2 frame; ``encoder`` frames them (default: ids 1/1)."""
        self.params = params
        self.plant = plant
        self.omega_max_rad_s = omega_max_rad_s
        self.client = client
        self._send_frame = send_frame
        self.encoder = encoder or FrameEncoder(1, 1)
        self._log = log
        self._clock_ns = clock_ns
        self.timer = timer  # an autopilot.timing.TickTimer (optional)
        self._restart_margin_us = int(params.restart_margin_s * 1e6)
        self._assemble_wait_s = float(params.assemble_wait_s)
        self._held_warn = int(params.held_run_warn_ticks)
        self.armed = False  # arming state last sent (HEARTBEAT base_mode)
        self.rejected = {k: 0 for k in REJECT_KINDS}
        self.ignored = {k: 0 for k in IGNORE_KINDS}
        self.non_finite_commands = 0
        self.ticks = 0
        self.resets = 0
        self.held_ticks = 0  # the plant's held-tick count (real time), as last reported
        self.held_runs = 0  # runs of held ticks that reached held_run_warn_ticks
        self.max_held_run = 0
        self._gps: GpsFix | None = None  # a HIL_GPS fix not yet handed over with a sample
        self.heartbeats = 0
        # wire tuples of the recent ATTITUDE (by time_boot_ms) and ODOMETRY (by time_usec), oldest first
        self._attitudes: dict[int, tuple] = {}
        self._odometries: dict[int, tuple] = {}
        self._epoch: int | None = None  # ODOMETRY.reset_counter of the current flight
        self._last_time_usec: int | None = None  # the newest HIL_SENSOR time accepted (stepped or waiting)
        self._last_accept_s = 0.0  # wall clock (the loop's now_s) of that HIL_SENSOR
        self._pending: tuple | None = None  # (t_us, sensor wire, recv_ns, give-up time s): waiting for parts
        self._last_reply: tuple | None = None  # wire values of the last HIL_ACTUATOR_CONTROLS
        self._held_report: tuple[int, int] | None = None  # (time_boot_ms, count) of the plant's SIM_HELD
        self._held_run = 0
        self._last_rx_s: float | None = None
        self._plant_lost = False
        self._waiting_reported = False
        self._start_s: float | None = None
        self._next_heartbeat_s = 0.0
        self._warned: set[str] = set()

    # --- service interface -------------------------------------------------------------------------------
    def handle_frame(self, lay: Layout, frame: bytes, peer: Peer, now_s: float) -> None:
        """One CRC-checked frame from the HIL socket (the fast path: wire tuples, no message objects)."""
        if not self._from_plant(peer, now_s):
            return
        if lay is HIL_SENSOR:
            self._on_sensor(lay.unpack(frame), now_s)
        elif lay is ATTITUDE:
            att = lay.unpack(frame)
            self._keep(self._attitudes, att[_ATT_TIME], att, 1000, "ATTITUDE", now_s)
        elif lay is ODOMETRY:
            self._on_odometry(lay.unpack(frame), now_s)
        elif lay is HIL_GPS:
            self._gps = gps_fix_from_hil_gps(lay.unpack(frame))
        elif lay is NAMED_VALUE_INT:
            wire = lay.unpack(frame)
            if wire[_NVI_NAME].rstrip(b"\x00") == HELD_TICKS_NAME:
                self._held_report = (wire[_NVI_TIME], wire[_NVI_VALUE])
            else:
                self._count_ignored("unhandled_type", "NAMED_VALUE_INT other than SIM_HELD on the HIL link")
        elif lay is not HEARTBEAT:
            self._count_ignored("unhandled_type", f"{lay.name} on the HIL link")

    def handle(self, msg: Any, peer: Peer, now_s: float) -> None:
        """:meth:`handle_frame` for a pymavlink message object (the service interface): its own MAVLink 2
        frame when it came off the wire, else the frame it packs to."""
        lay = layout(type(msg).id)
        if lay is None:
            if self._from_plant(peer, now_s):
                self._count_ignored("unhandled_type", f"{msg.get_type()} on the HIL link")
            return
        frame = msg.get_msgbuf()
        if not frame or frame[0] != MAGIC_V2:
            frame = _PACKER.pack(msg)
        self.handle_frame(lay, bytes(frame), peer, now_s)

    def _from_plant(self, peer: Peer, now_s: float) -> bool:
        if peer != self.plant:
            self._count_ignored("foreign_source", f"HIL traffic from {peer[0]}:{peer[1]}, not the plant")
            return False
        if self._last_rx_s is None:
            self._next_heartbeat_s = now_s + 1.0 / self.params.heartbeat_hz  # connected: the normal rate
        self._last_rx_s = now_s
        if self._plant_lost:
            self._plant_lost = False
            self._next_heartbeat_s = now_s + 1.0 / self.params.heartbeat_hz
            self._log(f"plant back at {peer[0]}:{peer[1]}")
        return True

    def heartbeat_interval_s(self) -> float:
        """1/heartbeat_hz while the plant talks; :data:`CONNECT_HEARTBEAT_S` before it first did and while lost."""
        normal = 1.0 / self.params.heartbeat_hz
        return normal if self.plant_alive else min(normal, CONNECT_HEARTBEAT_S)

    def poll(self, now_s: float) -> None:
        if self._start_s is None:
            self._start_s = now_s
        if self._pending is not None and now_s >= self._pending[3]:
            self._complete(now_s, give_up=True)  # a part never came: the sample is rejected, the tick answered
        if now_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = now_s + self.heartbeat_interval_s()
            self.send_heartbeat()
        timeout = self.params.plant_timeout_s
        if self._last_rx_s is None:
            if not self._waiting_reported and now_s - self._start_s >= timeout:
                self._waiting_reported = True
                self._log(f"no plant at {self.plant[0]}:{self.plant[1]} yet; sending HEARTBEAT every "
                          f"{self.heartbeat_interval_s() * 1e3:.0f} ms and waiting")
        elif not self._plant_lost and now_s - self._last_rx_s >= timeout:
            self._plant_lost = True
            self._next_heartbeat_s = now_s  # the fast rate from now on, so a restarted plant finds us at once
            self._log(f"plant lost: nothing from {self.plant[0]}:{self.plant[1]} for {timeout:g} s; "
                      f"still sending HEARTBEAT (every {self.heartbeat_interval_s() * 1e3:.0f} ms), "
                      f"will resume when it returns")

    def next_deadline_s(self) -> float:
        """When :meth:`poll` next has work (the event loop blocks until then at most)."""
        if self._pending is not None:
            return min(self._next_heartbeat_s, self._pending[3])
        return self._next_heartbeat_s

    @property
    def plant_alive(self) -> bool:
        return self._last_rx_s is not None and not self._plant_lost

    # --- messages -----------------------------------------------------------------------------------------
    def send_heartbeat(self) -> None:
        base_mode = MODE_FLAG_CUSTOM | (MODE_FLAG_ARMED if self.armed else 0)
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        # wire order: custom_mode, type, autopilot, base_mode, system_status, mavlink_version
        self._send_frame(self.encoder.frame(HEARTBEAT, 0, mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC,
                                            base_mode, state, 3), self.plant)
        self.heartbeats += 1

    def _send_reply(self, values: tuple) -> None:
        """HIL_ACTUATOR_CONTROLS from (time_usec, flags, controls[16], mode), framed with a fresh sequence."""
        t_us, flags, controls, mode = values
        self._send_frame(self.encoder.frame(HIL_ACTUATOR_CONTROLS, t_us, flags, *controls, mode), self.plant)

    # --- time semantics (docs/hil-contract.md §Time and restarts) -------------------------------------------
    def _keep(self, parts: dict[int, tuple], key: int, wire: tuple, unit_us: int, kind: str, now_s: float) -> None:
        """Keep an ATTITUDE (``key`` in ms) or ODOMETRY (µs) by its time. One older than the last tick, or of
        a tick already answered, is counted: it can only ever match a HIL_SENSOR of its own time, i.e. one
        that the plant's restart marker admits again."""
        last = self._last_time_usec
        if last is not None:
            if key < last // unit_us:
                self._count_ignored("late_sample", f"{kind} older than the last tick (late, duplicated or "
                                                   "reordered): not used")
            elif key == last // unit_us and not self._waiting_for(last):
                self._count_ignored("duplicate_sample", f"{kind} of a tick already answered: not used")
        parts.pop(key, None)
        parts[key] = wire
        if len(parts) > _KEEP_PARTS:
            del parts[next(iter(parts))]
        if self._pending is not None and self._pending[0] // unit_us == key:
            self._complete(now_s, give_up=False)

    def _waiting_for(self, t_us: int) -> bool:
        return self._pending is not None and self._pending[0] == t_us

    def _on_odometry(self, odo: tuple, now_s: float) -> None:
        counter = odo[_ODO_RESET]
        if self._epoch is None:
            if self._last_time_usec is None or odo[_ODO_TIME] >= self._last_time_usec:
                self._epoch = counter
        elif counter != self._epoch:
            if 0 < (counter - self._epoch) % 256 < 128:  # moved on (mod 256): the plant restarted its flight
                self._restart(f"ODOMETRY reset_counter {self._epoch} -> {counter}")
                self._epoch = counter
            else:
                self._count_ignored("stale_epoch", f"ODOMETRY of an earlier flight (reset_counter {counter}, "
                                                   f"now {self._epoch}): not used")
        self._keep(self._odometries, odo[_ODO_TIME], odo, 1, "ODOMETRY", now_s)

    def _on_sensor(self, sensor: tuple, now_s: float) -> None:
        recv_ns = self._clock_ns()
        if sensor[_SEN_ID] != 0:
            self._count_ignored("other_imu", f"HIL_SENSOR id {sensor[_SEN_ID]} (only IMU 0 drives the loop)")
            return
        t_us = sensor[_SEN_TIME]
        last = self._last_time_usec
        if last is not None and t_us <= last:
            if t_us == last:  # the plant resent this tick (or the network repeated it): same reply, no step
                self._count_ignored("duplicate_sensor", "HIL_SENSOR repeated (lost reply?): reply resent")
                if self._last_reply is not None and not self._waiting_for(t_us):
                    self._send_reply(self._last_reply)
                return
            marked = sensor[_SEN_FIELDS] & SENSOR_RESET_FLAG
            silent_s = now_s - self._last_accept_s
            if not marked or (last - t_us <= self._restart_margin_us and silent_s < self.params.plant_timeout_s):
                self._count_ignored("late_sample", "HIL_SENSOR older than the last tick (late, duplicated or "
                                                   "reordered): dropped, not answered")
                return
            self._restart(f"restart marker at t = {t_us / 1e6:.3f} s after {last / 1e6:.3f} s")
            odo = self._odometries.get(t_us)
            self._epoch = None if odo is None else odo[_ODO_RESET]  # a new plant process counts from 0 again
        if self._pending is not None:
            self._complete(now_s, give_up=True)  # a newer tick came first: answer the waiting one as it is
        self._last_time_usec = t_us
        self._last_accept_s = now_s
        self._pending = (t_us, sensor, recv_ns, now_s + self._assemble_wait_s)
        self._complete(now_s, give_up=False)

    def _restart(self, reason: str) -> None:
        self.resets += 1
        self._log(f"physics reset: the plant restarted its flight ({reason}); controller, observers and "
                  f"scenario restarted")
        self._pending = None
        self._last_time_usec = None
        self._last_reply = None
        self._held_report = None
        self._held_run = 0
        self.held_ticks = 0
        self.client.hil_reset()

    def _complete(self, now_s: float, give_up: bool) -> None:
        """Step the waiting tick if its ATTITUDE and ODOMETRY are in (or ``give_up``: as it is, rejected)."""
        t_us, sensor, recv_ns, _ = self._pending
        att = self._attitudes.get(t_us // 1000)
        odo = self._odometries.get(t_us)
        if odo is not None and self._epoch is None:
            self._epoch = odo[_ODO_RESET]
        if odo is not None and odo[_ODO_RESET] != self._epoch:
            odo = None
        if (att is None or odo is None) and not give_up:
            return
        self._pending = None
        self._step(t_us, sensor, recv_ns, att, odo)

    def _step(self, t_us: int, sensor: tuple, recv_ns: int, att: tuple | None, odo: tuple | None) -> None:
        self._note_held(t_us)
        sample = self._assemble(t_us, sensor, att, odo)
        act = self.client.hil_tick(sample)
        computed_ns = self._clock_ns()
        controls, bad = controls_from_speeds(act.motor_speeds_rad_s, self.omega_max_rad_s)
        if bad:
            self.non_finite_commands += bad
            self._warn_once("non_finite_command", "controller produced a non-finite motor command; sent 0")
        armed = bool(act.armed)
        if not armed:
            controls = _ZEROS16
        reply = (t_us, FLAG_LOCKSTEP if self.params.lockstep else 0, controls,
                 MODE_FLAG_CUSTOM | (MODE_FLAG_ARMED if armed else 0))
        self._send_reply(reply)
        reply_ns = self._clock_ns()
        if armed != self.armed:
            self.armed = armed
            self.send_heartbeat()  # announce the new arming state at once
        self._last_reply = reply
        self.ticks += 1
        if self.timer is not None:
            self.timer.record(t_us, recv_ns, computed_ns, reply_ns)
        self.client.hil_replied(sample, recv_ns, computed_ns, reply_ns)

    def _note_held(self, t_us: int) -> None:
        """The plant's held-tick report that came with this tick: count it, follow the run of held ticks."""
        report = self._held_report
        grew = 0
        if report is not None and report[0] == t_us // 1000:
            grew = max(0, report[1] - self.held_ticks)
            self.held_ticks = max(self.held_ticks, report[1])
        if not grew:
            self._held_run = 0
            return
        before = self._held_run
        self._held_run += grew
        self.max_held_run = max(self.max_held_run, self._held_run)
        if before < self._held_warn <= self._held_run:
            self.held_runs += 1
            self._log(f"warning: the plant flew {self._held_run} ticks in a row with a held command (t = "
                      f"{t_us / 1e6:.2f} s, {self.held_ticks} so far): replies too late for real time")
            on_held = getattr(self.client, "hil_held", None)
            if on_held is not None:
                on_held(self._held_run, self.held_ticks)

    def _assemble(self, t_us: int, sensor: tuple, att: tuple | None, odo: tuple | None) -> HilSample:
        if att is None:
            return self._reject(t_us, "missing_attitude", "no ATTITUDE for this HIL_SENSOR time")
        if odo is None:
            return self._reject(t_us, "missing_odometry", "no ODOMETRY for this HIL_SENSOR time")
        if odo[_ODO_FRAME] != mavlink.MAV_FRAME_LOCAL_NED:
            return self._reject(t_us, "bad_odometry_frame",
                                f"ODOMETRY frame_id {odo[_ODO_FRAME]}, expected LOCAL_NED")
        values = (*odo[_ODO_POS:_ODO_POS + 3], *att[_ATT_EULER:_ATT_EULER + 3], *sensor[_SEN_GYRO:_SEN_GYRO + 3],
                  *sensor[_SEN_ACC:_SEN_ACC + 3])
        if not all_finite(values):
            return self._reject(t_us, "non_finite", "non-finite measurement rejected (not flown)")
        meas = Measurement(t_s=t_us * 1e-6, position_ned_m=values[0:3], euler_rad=values[3:6],
                           gyro_rad_s=values[6:9], accel_mps2=values[9:12])  # float tuples (per-tick message)
        gps, self._gps = self._gps, None
        return HilSample(t_us, meas, gps=gps)

    # --- bookkeeping --------------------------------------------------------------------------------------
    def _reject(self, t_us: int, kind: str, text: str) -> HilSample:
        self.rejected[kind] += 1
        self._warn_once(kind, text)
        return HilSample(t_us, None, kind)

    def _count_ignored(self, kind: str, text: str) -> None:
        self.ignored[kind] += 1
        self._warn_once(kind, text)

    def _warn_once(self, kind: str, text: str) -> None:
        if kind not in self._warned:
            self._warned.add(kind)
            self._log(f"warning: {text} (counted as {kind!r}; further ones silently)")

    def counters(self) -> dict:
        return {"ticks": self.ticks, "resets": self.resets, "rejected": dict(self.rejected),
                "ignored": dict(self.ignored), "non_finite_commands": self.non_finite_commands,
                "heartbeats": self.heartbeats, "held_ticks": self.held_ticks, "held_runs": self.held_runs,
                "max_held_run": self.max_held_run}


__all__ = ["HilLink", "HilSample", "Actuation", "HilClient", "REJECT_KINDS", "IGNORE_KINDS", "gps_fix_from_hil_gps",
           "controls_from_speeds", "FLAG_LOCKSTEP", "MODE_FLAG_ARMED", "MODE_FLAG_CUSTOM", "CONNECT_HEARTBEAT_S"]
