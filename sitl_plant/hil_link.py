"""The plant's MAVLink HIL edge: UDP socket, codec and the lockstep / real-time tick loop.

The contract is docs/hil-contract.md (PX4's simulator conventions). Per control tick k the plant sends, one
MAVLink 2 frame per datagram and in this order, ATTITUDE, ODOMETRY, [HIL_GPS when the sensors have a new
fix], HIL_SENSOR, all stamped with the simulation time t_k = k·period (``time_usec`` in µs, ATTITUDE's
``time_boot_ms`` = t_k // 1000). It steps the physics over [t_k, t_k+1] with the motor speeds of the
HIL_ACTUATOR_CONTROLS whose ``time_usec`` echoes t_k:

- lockstep (default): it waits for that reply (resending the tick at 2 Hz and reporting a lost peer), so a
  run is deterministic and as fast as both processes allow;
- paced: lockstep paced to the wall clock (PX4's lockstep with PX4_SIM_SPEED_FACTOR): tick k is sent at the
  absolute monotonic deadline ``base + k·period/speed_factor``, and never before the reply to tick k−1 — a
  slow autopilot slows simulated time down (ticks late, speed factor achieved) instead of flying held
  commands; still deterministic;
- real time (free-running): ticks at the same deadlines; a reply that has not arrived by the next deadline
  is a deadline miss and the previous command is flown again (a *held* tick, reported to the autopilot);
  a reply that arrives late is applied when it arrives, as PX4's simulators do.

One autopilot per flight: another address takes over only after the current one has been silent for
``link.takeover_silence_s``. The plant's truth is watched for crashes (:mod:`sitl_plant.crash`).

Everything that arrives goes through the shared MAVLink codec (:mod:`sitl_common.mavlink_wire`, the
same one the autopilot uses); bad input is dropped and counted per kind (:data:`BAD_INPUT`), with one
warning line per kind. The critical path (reply received → step → sample → encode → send) holds no
message objects and no log formatting: replies are read with one ``struct`` unpack, log rows are kept as
references and formatted while the autopilot computes.
"""

from __future__ import annotations

import math
import os
import select
import time
from array import array
from collections import Counter
from typing import Any, Callable, NamedTuple, Sequence

from sitl_common.hil_contract import (ATTITUDE, HEARTBEAT, HELD_TICKS_NAME, HIL_ACTUATOR_CONTROLS, HIL_GPS,
                                     HIL_SENSOR, NAMED_VALUE_INT, ODOMETRY, SENSOR_RESET_FLAG)
from sitl_common.mavlink_wire import (DROP_REASONS, DatagramDecoder, FrameEncoder, Layout, MavlinkSocket,
                                      TlogWriter, mavlink)
from sitl_common.tickloop import IdleCollector
from sitl_plant.airframe import euler_to_quaternion
from sitl_plant.config import PlantConfig
from sitl_common.crash import Crash, crash_summary
from sitl_plant.crash import CrashDetector
from sitl_plant.flightlog import PlantFlightLog, PlantTimingLog, timing_summary

SIM_SYSTEM_ID = 1
SIM_COMPONENT_ID = mavlink.MAV_COMP_ID_IMU  # 200, as PX4's Gazebo/jMAVSim simulator plugins (autopilot: 1/1)
NUM_MOTORS = 4

# HIL_SENSOR.fields_updated bits (HIL_SENSOR_UPDATED_FLAGS); every bit of each group the plant fills.
FIELDS_ACCEL = 0b111  # xacc, yacc, zacc
FIELDS_GYRO = 0b111 << 3  # xgyro, ygyro, zgyro
FIELDS_MAG = 0b111 << 6  # xmag, ymag, zmag
FIELDS_BARO = (1 << 9) | (1 << 11) | (1 << 12)  # abs_pressure, pressure_alt, temperature (PX4 needs all three)
FIELDS_DIFF_PRESSURE = 1 << 10  # not filled: no airspeed sensor on a quadrotor
HIL_SENSOR_FIELDS = FIELDS_ACCEL | FIELDS_GYRO | FIELDS_MAG | FIELDS_BARO  # 0x1BFF

ARMED_FLAG = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # HIL_ACTUATOR_CONTROLS.mode
LOCKSTEP_FLAG = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP  # HIL_ACTUATOR_CONTROLS.flags
COVARIANCE_UNKNOWN = (math.nan,) + (0.0,) * 20  # MAVLink: "if unknown, assign NaN to the first element"
_NAN6 = (math.nan,) * 6

# Where the fields the plant reads sit in the contract's wire tuples.
_HAC_TIME = HIL_ACTUATOR_CONTROLS.index("time_usec")
_HAC_CONTROLS = HIL_ACTUATOR_CONTROLS.index("controls")
_HAC_MODE = HIL_ACTUATOR_CONTROLS.index("mode")
_HAC_FLAGS = HIL_ACTUATOR_CONTROLS.index("flags")
_HEARTBEAT_TYPE = HEARTBEAT.index("type")

#: Kinds of dropped or corrected input, each reported once (first occurrence) and counted. The wire-level
#: kinds are the codec's (:data:`sitl_common.mavlink_wire.DROP_KINDS`, the same names as the autopilot's).
BAD_INPUT: dict[str, str] = {
    **DROP_REASONS,
    "unexpected_msg": "MAVLink message the plant does not take",
    "gcs_heartbeat": "HEARTBEAT from a ground station (only an autopilot can be the peer)",
    "not_from_peer": "HIL_ACTUATOR_CONTROLS from an address that is not the peer",
    "not_peer_heartbeat": "HEARTBEAT from another autopilot while the peer is talking (it takes over only after "
                          "the peer has been silent for link.takeover_silence_s)",
    "stale_reply": "HIL_ACTUATOR_CONTROLS whose time_usec is not the current tick's",
    "nonfinite_control": "non-finite actuator control (flown as 0)",
    "clamped_control": "actuator control outside [0, 1] (clamped)",
    "no_lockstep_flag": "HIL_ACTUATOR_CONTROLS without the LOCKSTEP flag (accepted)",
    "send_error": "UDP send failed",
    "recv_error": "UDP receive failed",
}


class InputCounters:
    """Per-kind counts of bad input; the first occurrence of each kind prints one warning line.

    The codec counts its own kinds (``DatagramDecoder.drops``) and reports the first of each through
    :meth:`first_drop`; :meth:`totals` merges both.
    """

    def __init__(self, emit: Callable[[str], None]):
        self.counts: Counter[str] = Counter()
        self._emit = emit
        self._warned: set[str] = set()

    def _warn(self, kind: str, detail: str = "") -> None:
        if kind not in self._warned:
            self._warned.add(kind)
            self._emit(f"warning: {BAD_INPUT[kind]} [{kind}]{': ' + detail if detail else ''}; dropped/corrected "
                       "and counted (further ones silently; totals in the summary)")

    def first_drop(self, kind: str, detail: str) -> None:
        """``DatagramDecoder``'s ``on_first_drop`` callback."""
        self._warn(kind, detail)

    def add(self, kind: str, n: int = 1) -> None:
        if n <= 0:
            return
        self._warn(kind)
        self.counts[kind] += n

    def totals(self, decoder_drops: dict[str, int]) -> dict[str, int]:
        """Every kind seen so far (the codec's and the plant's), sorted by name."""
        merged = Counter({k: v for k, v in decoder_drops.items() if v})
        merged.update(self.counts)
        return dict(sorted(merged.items()))


def decode_controls(controls: Sequence[float], mode: int, omega_max_rad_s: float
                    ) -> tuple[tuple[float, ...], bool, int, int]:
    """HIL_ACTUATOR_CONTROLS → (motor speeds rad/s, armed, #non-finite, #clamped).

    controls[0..3] = Ω_i/Ω_max for motors 1-4 (eq 13 numbering). Disarmed → zeros. A non-finite value flies
    as 0, a value outside [0, 1] is clamped.
    """
    armed = bool(mode & ARMED_FLAG)
    if not armed:
        return (0.0,) * NUM_MOTORS, False, 0, 0
    out = []
    nonfinite = clamped = 0
    for c in controls[:NUM_MOTORS]:
        c = float(c)
        if not math.isfinite(c):
            nonfinite += 1
            c = 0.0
        elif c < 0.0 or c > 1.0:
            clamped += 1
            c = 0.0 if c < 0.0 else 1.0
        out.append(c * omega_max_rad_s)
    return tuple(out), True, nonfinite, clamped


def _clamp_int(x: float, lo: int, hi: int) -> int:
    if not math.isfinite(x):
        return 0
    return max(lo, min(hi, int(round(x))))


class TickEncoder:
    """Measurements of one tick → the MAVLink 2 frames of the contract, in order (values in wire order)."""

    def __init__(self, encoder: FrameEncoder):
        self._encoder = encoder
        self.reset_counter = 0  # ODOMETRY.reset_counter; incremented when the flight restarts
        self._odometry_tail: tuple = ()
        self._tail_counter = -1

    def _odometry_after_q(self) -> tuple:
        """ODOMETRY's wire values after ``q``: unmeasured velocities, unknown covariances, frames, counters."""
        if self._tail_counter != self.reset_counter:
            self._tail_counter = self.reset_counter
            self._odometry_tail = (*_NAN6, *COVARIANCE_UNKNOWN, *COVARIANCE_UNKNOWN, mavlink.MAV_FRAME_LOCAL_NED,
                                   mavlink.MAV_FRAME_BODY_FRD, self.reset_counter % 256,
                                   mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 0)
        return self._odometry_tail

    def encode(self, t_us: int, meas: Any, *, restart: bool = False, held_ticks: int | None = None) -> list[bytes]:
        """The tick's frames; ``restart``: the first tick of a flight (HIL_SENSOR carries the restart marker),
        ``held_ticks``: the held-tick report (NAMED_VALUE_INT, before HIL_SENSOR) to send with it."""
        frame = self._encoder.frame
        roll, pitch, yaw = meas.euler_rad
        p, q, r = meas.gyro_rad_s
        x, y, z = meas.position_ned_m
        frames = [
            frame(ATTITUDE, t_us // 1000, roll, pitch, yaw, p, q, r),
            frame(ODOMETRY, t_us, x, y, z, *euler_to_quaternion(roll, pitch, yaw), *self._odometry_after_q()),
        ]
        if meas.gps_new_fix:
            frames.append(self._hil_gps(t_us, meas))
        if held_ticks is not None:
            frames.append(frame(NAMED_VALUE_INT, t_us // 1000, held_ticks, HELD_TICKS_NAME))
        ax, ay, az = meas.accel_mps2
        mx, my, mz = meas.mag_gauss
        fields = HIL_SENSOR_FIELDS | SENSOR_RESET_FLAG if restart else HIL_SENSOR_FIELDS
        frames.append(frame(HIL_SENSOR, t_us, ax, ay, az, p, q, r, mx, my, mz, float(meas.pressure_hpa), 0.0,
                            float(meas.pressure_altitude_m), float(meas.temperature_c), fields, 0))
        return frames

    def _hil_gps(self, t_us: int, meas: Any) -> bytes:
        vn, ve, vd = (float(v) for v in meas.gps_velocity_ned_mps)
        speed = math.hypot(vn, ve)
        cog = math.degrees(math.atan2(ve, vn)) % 360.0 if math.isfinite(speed) else math.nan
        return self._encoder.frame(
            HIL_GPS, t_us,
            _clamp_int(float(meas.gps_lat_deg) * 1e7, -900000000, 900000000),
            _clamp_int(float(meas.gps_lon_deg) * 1e7, -1800000000, 1800000000),
            _clamp_int(float(meas.gps_alt_m) * 1000.0, -2**31, 2**31 - 1),  # mm, MSL
            100, 100,  # eph, epv: HDOP, VDOP x100 (1.0)
            _clamp_int(speed * 100.0, 0, 65534),  # ground speed cm/s
            _clamp_int(vn * 100.0, -32767, 32767), _clamp_int(ve * 100.0, -32767, 32767),
            _clamp_int(vd * 100.0, -32767, 32767),
            _clamp_int(cog * 100.0, 0, 35999),  # course over ground, cdeg
            3, 10, 0, 0)  # fix_type 3D, satellites_visible, id, yaw (0 = not available)


class PlantLink:
    """The plant's UDP socket (:class:`MavlinkSocket`): non-blocking, drained in bounded bursts, every frame
    classified by the shared decoder, waits in ``select`` together with a wake-up fd (signals)."""

    def __init__(self, host: str, port: int, counters: InputCounters, *, rx_budget: int = 256,
                 tlog: TlogWriter | None = None, wake_fd: int | None = None):
        self.counters = counters
        self.encoder = FrameEncoder(SIM_SYSTEM_ID, SIM_COMPONENT_ID)
        self.decoder = DatagramDecoder(counters.first_drop)
        self.socket = MavlinkSocket((host, port), self.encoder, self.decoder, tlog)
        self._budget = rx_budget
        self._wake_fd = wake_fd
        self._rlist = [self.socket.sock] if wake_fd is None else [self.socket.sock, wake_fd]

    @property
    def tlog(self) -> TlogWriter | None:
        return self.socket.tlog

    @tlog.setter
    def tlog(self, tlog: TlogWriter | None) -> None:
        self.socket.tlog = tlog

    @property
    def address(self) -> tuple[str, int]:
        return self.socket.address

    def bad_input(self) -> dict[str, int]:
        """Counts of every kind of bad input so far (the codec's drops and the plant's own kinds)."""
        return self.counters.totals(self.decoder.drops)

    def send(self, frames: Sequence[bytes], addr: tuple[str, int]) -> int:
        """Send each frame as one datagram, back to back; → monotonic ns when the last one (HIL_SENSOR) was
        handed to the socket."""
        sent = self.socket.send_frames(frames, addr)
        if sent < len(frames):
            self.counters.add("send_error", len(frames) - sent)
        return self.socket.last_handed_ns

    def receive(self, timeout_s: float, until_ns: float | None = None, stop_on: Layout | None = None
                ) -> list[tuple[Layout, bytes, Any, int]]:
        """Wait up to ``timeout_s`` (no busy spin), then drain at most ``rx_budget`` datagrams, stopping early
        once the monotonic clock passes ``until_ns`` (a deadline is never late because of a flood) or after a
        frame of type ``stop_on`` (the awaited reply: it is handled at once, the rest at the next call).

        → [(layout, frame, source address, monotonic receive ns)] of the valid MAVLink 2 frames; bad pieces
        are counted. Returns early (possibly empty) when the wake-up fd (signals) becomes readable.
        """
        try:
            ready, _, _ = select.select(self._rlist, (), (), max(0.0, timeout_s))
        except InterruptedError:
            return []
        if not ready:
            return []
        if self._wake_fd is not None and self._wake_fd in ready:
            try:
                os.read(self._wake_fd, 512)
            except OSError:
                pass
        errors = self.socket.recv_errors
        frames = self.socket.receive_frames(self._budget, until_ns, stop_on, defer_tlog=True)
        if self.socket.recv_errors != errors:
            self.counters.add("recv_error", self.socket.recv_errors - errors)
        return frames

    def close(self) -> None:
        self.socket.close()


class Reply(NamedTuple):
    """An accepted HIL_ACTUATOR_CONTROLS for the current tick."""

    t_us: int
    motor_cmd_rad_s: tuple[float, ...]
    armed: bool
    recv_ns: int


class PlantRunner:
    """The tick loop: plant ↔ link, lockstep, paced or free-running real time (module docstring,
    docs/hil-contract.md).

    ``plant`` has ``reset()``, ``measure()``, ``step(motor_cmd_rad_s) -> Truth`` and ``truth``.
    """

    def __init__(self, plant: Any, link: PlantLink, config: PlantConfig, emit: Callable[[str], None], *,
                 flightlog: PlantFlightLog | None = None, timing_log: PlantTimingLog | None = None):
        self.plant = plant
        self.link = link
        self.emit = emit
        self.flightlog = flightlog
        self.timing_log = timing_log
        self.counters = link.counters
        lp = config.link
        self.clock = lp.clock
        self.lockstep = lp.lockstep  # wait for each tick's reply (lockstep, paced)
        self.paced = lp.paced  # ticks on wall-clock deadlines (paced, realtime)
        self.realtime = not lp.lockstep  # free-running: a late reply is a held tick
        self.rate_hz = config.sim.control_rate_hz
        self.speed_factor = lp.speed_factor if self.paced else None
        self.period_ns = 1e9 / self.rate_hz / (lp.speed_factor if self.paced else 1.0)
        self.n_ticks = int(round(lp.duration_s * self.rate_hz)) if lp.duration_s > 0 else 0
        self.omega_max = config.airframe.omega_max_rad_s
        self._timeout_ns = int(lp.peer_timeout_s * 1e9)
        self._resend_ns = int(lp.resend_interval_s * 1e9)
        self._takeover_ns = int(lp.takeover_silence_s * 1e9)
        self._held_warn = lp.held_run_warn_ticks
        self._restart_on_change = lp.restart_on_peer_change
        self.encoder = TickEncoder(link.encoder)
        self.crash_detector = CrashDetector(config.crash)
        self.gc = IdleCollector()
        self.stop = False
        self.peer: tuple[str, int] | None = None
        self.k = 0
        self.ticks = 0  # ticks stepped over the whole run (restarts included)
        self.misses = 0
        self.resends = 0
        self.peer_losses = 0
        self.restarts = 0
        self.late_ticks = 0  # paced: ticks sent after their deadline because the previous reply came late
        self.rebases = 0  # paced: the schedule restarted from now (more than one tick behind: no catch-up)
        self.late_replies = 0  # realtime: replies applied after their deadline (flown from their arrival on)
        self.held_ticks = 0
        self.held_runs = 0  # runs of held ticks that reached held_run_warn_ticks
        self.max_held_run = 0
        self.crashes: list[Crash] = []
        self._held_run = 0
        self._held_reported = 0
        # every tick's stamps for the summary's statistics, 16 bytes a tick (a list of Python numbers took ~70:
        # 24 MB an hour of sitl up, the soak's whole RSS growth)
        self._send_log = array("d")
        self._reply_log = array("d")
        self._lost = False
        self._awaiting = False
        self._restart = False
        self._last_reply_ns = 0
        self._last_heartbeat_ns = 0
        self._last_peer_rx_ns = 0  # any frame from the peer: the takeover rule's "silent"
        self._cmd: tuple[float, ...] = (0.0,) * NUM_MOTORS
        self._armed = False
        self._cmd_t_us = -1  # time_usec of the reply whose command is flown (realtime: late ones apply if newer)
        self._start_ns = 0
        self._wall_s = 0.0

    # --- one tick -------------------------------------------------------------------------------
    def _t_us(self, k: int) -> int:
        return int(round(k * 1e6 / self.rate_hz))

    def _prepare_tick(self) -> None:
        """Sample the sensors at t_k and encode the tick's frames (sent at the tick's start)."""
        self.t_us = self._t_us(self.k)
        self._truth = self.plant.truth
        self._meas = self.plant.measure()
        self.frames = self.encoder.encode(self.t_us, self._meas, restart=self.k == 0, held_ticks=self._held_report())
        self._tick_resends = 0

    def _held_report(self) -> int | None:
        """The held-tick count to send with this tick (real time): when it changed, and once a second."""
        if not self.realtime or self.held_ticks == 0:
            return None
        if self.held_ticks == self._held_reported and self.k % max(1, int(round(self.rate_hz))):
            return None
        self._held_reported = self.held_ticks
        return self.held_ticks

    def _send_tick(self) -> int:
        self._sent_ns = self.link.send(self.frames, self.peer)
        return self._sent_ns

    def _resend_tick(self) -> None:
        self.resends += 1
        self._tick_resends += 1
        self._sent_ns = self.link.send(self.frames, self.peer)

    def _advance(self, reply: Reply | None, first_send_ns: int, deadline_ns: float, missed: bool) -> None:
        """Step the physics over [t_k, t_k+1] with the reply's command (or the held one), prepare k+1.

        The log rows of tick k are stored as references (the plant's truth and measurement objects are new
        every tick) and formatted later, while the autopilot computes (:meth:`CsvLog.idle`).
        """
        held = reply is None
        if reply is not None:
            self._cmd, self._armed, self._cmd_t_us = reply.motor_cmd_rad_s, reply.armed, reply.t_us
        t0 = time.monotonic_ns()
        t_us = self.t_us
        stepped = self.plant.step(self._cmd)
        if self.flightlog is not None:
            self.flightlog.record(t_us, self._truth, stepped, self._cmd, self._armed, held, self._meas)
        crash = self.crash_detector.update(self._truth, stepped)
        if crash is not None:
            self.crashes.append(crash)
            lim = self.crash_detector.params
            self.emit(f"crash at t = {crash.t_s:.2f} s: {crash.describe(lim.tilt_limit_deg, lim.impact_speed_mps)} "
                      f"(crash {len(self.crashes)})")
        self._count_held(held)
        tick_resends = self._tick_resends
        self.k += 1
        self._prepare_tick()
        reply_ns = math.nan if reply is None else float(reply.recv_ns)
        self._send_log.append(first_send_ns)
        self._reply_log.append(reply_ns)
        if self.timing_log is not None:
            self.timing_log.record(self.ticks, t_us, first_send_ns - self._start_ns, reply_ns - self._start_ns,
                                   deadline_ns - self._start_ns if self.paced else math.nan, missed,
                                   tick_resends, time.monotonic_ns() - t0)
        self.ticks += 1

    def _count_held(self, held: bool) -> None:
        if not held:
            self._held_run = 0
            return
        self.held_ticks += 1
        self._held_run += 1
        self.max_held_run = max(self.max_held_run, self._held_run)
        if self._held_run == self._held_warn:
            self.held_runs += 1
            self.emit(f"warning: {self._held_run} ticks in a row flown with a held command (no reply in time) at "
                      f"t = {self.t_us / 1e6:.2f} s: the autopilot cannot keep up with real time (run "
                      f"{self.held_runs}; reported to it as {HELD_TICKS_NAME.decode()})")

    # --- input handling -------------------------------------------------------------------------
    def _handle(self, lay: Layout, frame: bytes, addr: tuple[str, int], recv_ns: int,
                want_t_us: int | None) -> Reply | None:
        if addr == self.peer:
            self._last_peer_rx_ns = recv_ns
        if lay is HIL_ACTUATOR_CONTROLS:
            if addr != self.peer:
                self.counters.add("not_from_peer")
                return None
            wire = lay.unpack(frame)
            t_us = wire[_HAC_TIME]
            on_time = want_t_us is not None and t_us == want_t_us
            late = self.realtime and self._cmd_t_us < t_us < self.t_us
            if not on_time and not late:
                self.counters.add("stale_reply")
                return None
            if not wire[_HAC_FLAGS] & LOCKSTEP_FLAG and self.lockstep:
                self.counters.add("no_lockstep_flag")
            cmd, armed, nonfinite, clamped = decode_controls(wire[_HAC_CONTROLS:_HAC_CONTROLS + NUM_MOTORS],
                                                             wire[_HAC_MODE], self.omega_max)
            if nonfinite or clamped:
                self.counters.add("nonfinite_control", nonfinite)
                self.counters.add("clamped_control", clamped)
            if late:  # PX4's simulators fly an actuator message from when it arrives: the held command
                self.late_replies += 1
                self._cmd, self._armed, self._cmd_t_us = cmd, armed, t_us
                self._last_reply_ns = recv_ns  # late, but not lost
                return None
            return Reply(t_us, cmd, armed, recv_ns)
        if lay is HEARTBEAT:
            if lay.unpack(frame)[_HEARTBEAT_TYPE] == mavlink.MAV_TYPE_GCS:
                self.counters.add("gcs_heartbeat")
            elif addr == self.peer:
                self._last_heartbeat_ns = recv_ns
            elif self.peer is None or recv_ns - self._last_peer_rx_ns >= self._takeover_ns:
                self._take_over(addr, recv_ns)
            else:
                self.counters.add("not_peer_heartbeat")
            return None
        self.counters.add("unexpected_msg")
        return None

    def _take_over(self, addr: tuple[str, int], now_ns: int) -> None:
        old, self.peer = self.peer, addr
        silent_s = (now_ns - self._last_peer_rx_ns) / 1e9
        self._last_reply_ns = self._last_heartbeat_ns = self._last_peer_rx_ns = now_ns
        if old is None:
            self.emit(f"autopilot at {addr[0]}:{addr[1]}: starting at t = {self.t_us / 1e6:.3f} s")
            return
        self.emit(f"autopilot at {addr[0]}:{addr[1]} takes over from {old[0]}:{old[1]} (silent for {silent_s:.1f} s)")
        if self._lost:
            self._lost = False
        if self._restart_on_change:
            self._restart = True
        elif self._awaiting:
            self._resend_tick()

    def _pump(self, until_ns: float, want_t_us: int | None) -> Reply | None:
        """Serve the socket until a burst arrives or ``until_ns``; → the reply for ``want_t_us`` if it came."""
        reply = None
        wanted = None if want_t_us is None else HIL_ACTUATOR_CONTROLS
        for lay, frame, addr, recv_ns in self.link.receive((until_ns - time.monotonic_ns()) * 1e-9, until_ns, wanted):
            r = self._handle(lay, frame, addr, recv_ns, want_t_us)
            if r is not None and reply is None:
                reply = r
                want_t_us = None  # a second copy of the same reply is stale
        return reply

    def _idle_until(self, deadline_ns: float) -> None:
        """Serve the socket until the tick's deadline (select timeouts, no spin)."""
        while not self.stop and not self._restart:
            now = time.monotonic_ns()
            if now >= deadline_ns:
                return
            self._pump(deadline_ns, None)

    def _await_reply(self, deadline_ns: float | None) -> Reply | None:
        """Wait for the reply to the current tick; None when ``deadline_ns`` passes (real time) or on stop."""
        self._awaiting = True
        try:
            while not self.stop and not self._restart:
                now = time.monotonic_ns()
                pacing = deadline_ns is not None and not self._lost
                if pacing and now >= deadline_ns:
                    if now - self._last_reply_ns < self._timeout_ns:
                        return None
                    self._declare_lost(now)
                    continue
                wake = [self._sent_ns + self._resend_ns] if not pacing else [deadline_ns]
                if not self._lost:
                    wake.append(self._last_reply_ns + self._timeout_ns)
                reply = self._pump(min(wake), self.t_us)
                if reply is not None:
                    if self._lost:
                        self._lost = False
                        self.emit(f"autopilot at {self.peer[0]}:{self.peer[1]} is back "
                                  f"after {(reply.recv_ns - self._last_reply_ns) / 1e9:.1f} s; resuming")
                    self._last_reply_ns = reply.recv_ns
                    return reply
                now = time.monotonic_ns()
                if not pacing and now >= self._sent_ns + self._resend_ns:
                    self._resend_tick()
                    self.gc.idle()  # a long wait (peer slow or lost): collection must not stall
                if not self._lost and now >= self._last_reply_ns + self._timeout_ns:
                    self._declare_lost(now)
            return None
        finally:
            self._awaiting = False

    def _declare_lost(self, now_ns: int) -> None:
        self._lost = True
        self.peer_losses += 1
        hb = (now_ns - self._last_heartbeat_ns) / 1e9
        self.emit(f"autopilot at {self.peer[0]}:{self.peer[1]} lost: no HIL_ACTUATOR_CONTROLS for "
                  f"t = {self.t_us} us in {(now_ns - self._last_reply_ns) / 1e9:.1f} s (last HEARTBEAT "
                  f"{hb:.1f} s ago); simulation paused, resending the tick every "
                  f"{self._resend_ns / 1e9:.1f} s")

    def describe_clock(self) -> str:
        """The clock in words, as the start line gives it."""
        if self.clock == "lockstep":
            return "lockstep"
        mode = "paced lockstep" if self.lockstep else "real time"
        return f"{mode}, speed factor {self.speed_factor:g}"

    def _wait_for_peer(self) -> bool:
        host, port = self.link.address
        self.emit(f"listening on {host}:{port} ({self.describe_clock()}); waiting for an autopilot HEARTBEAT")
        self.gc.start()  # start-up objects frozen, automatic collection off: collected in idle time
        note_ns = time.monotonic_ns()
        while not self.stop and self.peer is None:
            self._pump(time.monotonic_ns() + 1e9, None)
            self.gc.idle()
            if time.monotonic_ns() - note_ns > 10e9:
                note_ns = time.monotonic_ns()
                self.emit(f"still waiting for an autopilot HEARTBEAT on {host}:{port}")
        return self.peer is not None

    # --- the run --------------------------------------------------------------------------------
    def _restart_flight(self) -> None:
        self._restart = False
        self.restarts += 1
        self.encoder.reset_counter += 1
        self.plant.reset()
        self.crash_detector.reset()
        self.k = 0
        self._cmd, self._armed, self._cmd_t_us = (0.0,) * NUM_MOTORS, False, -1
        self._held_run = 0
        self._prepare_tick()
        self.emit(f"flight restarted from t = 0 for the new autopilot (restart {self.restarts})")

    def run(self) -> dict[str, Any]:
        """Run until ``duration_s`` of simulated time has been stepped, or ``stop`` is set; → summary."""
        self.k = 0
        self._prepare_tick()
        try:
            if self._wait_for_peer():
                self._start_ns = time.monotonic_ns()  # wall time and plant_timing.csv count from the first tick
                self._loop()
                self._wall_s = (time.monotonic_ns() - self._start_ns) * 1e-9
        finally:
            self.gc.stop()
        return self.summary()

    def _format_logs(self) -> None:
        """Turn the stored log rows into text (and write every ``flush_rows``), collect garbage
        (:class:`~sitl_common.tickloop.IdleCollector`): done while the loop waits."""
        for log in (self.flightlog, self.timing_log):
            if log is not None:
                log.idle()
        self.gc.idle()

    def _deadline(self, base_ns: float | None) -> tuple[float, float]:
        """(base, deadline of tick k) on the monotonic clock; paced lockstep more than one tick behind starts
        the schedule again from now (simulated time slows down, no catch-up burst)."""
        now = time.monotonic_ns()
        if base_ns is None:
            base_ns = now - self.k * self.period_ns
        deadline_ns = base_ns + self.k * self.period_ns
        if self.lockstep and now - deadline_ns > self.period_ns:
            self.rebases += 1
            base_ns, deadline_ns = now - self.k * self.period_ns, now
        return base_ns, deadline_ns

    def _loop(self) -> None:
        """Lockstep: send, format the logs while the autopilot computes (it runs on the other core), await
        the reply, step. Paced and real time: format the logs right after the step, in the wait for the next
        deadline — not after the send, where the autopilot, often woken on the plant's own core, would
        wait for the formatting to finish — send at the deadline, await the reply (real time: until the
        next deadline), step."""
        base_ns: float | None = None
        while not self.stop and (self.n_ticks == 0 or self.k < self.n_ticks):
            deadline_ns = math.nan
            if self.paced:
                self._format_logs()
                base_ns, deadline_ns = self._deadline(base_ns)
                self._idle_until(deadline_ns)
            if self._restart:
                self._restart_flight()
                base_ns = None
                continue
            if self.stop:
                break
            first_send_ns = self._send_tick()
            if not self.paced:
                self._format_logs()
            losses = self.peer_losses
            reply = self._await_reply(deadline_ns + self.period_ns if self.realtime else None)
            if self._restart:
                self._restart_flight()
                base_ns = None
                continue
            if reply is None and self.stop:
                break
            missed = self.realtime and (reply is None or self.peer_losses != losses)
            self.misses += int(missed)
            if self.peer_losses != losses:
                base_ns = None  # the peer came back after a pause: pace from now on
            elif self.paced and self.lockstep and reply.recv_ns > deadline_ns + self.period_ns:
                self.late_ticks += 1  # the next tick goes out after its deadline: simulated time slows down
            self._advance(reply, first_send_ns, deadline_ns, missed)

    def summary(self) -> dict[str, Any]:
        out = timing_summary(self._send_log, self._reply_log, self.misses, self.period_ns, self.paced)
        sim_s = self.ticks / self.rate_hz
        rtf = sim_s / self._wall_s if self._wall_s > 0 else None
        params = self.crash_detector.params
        out.update({
            "mode": self.clock,
            "sim_time_s": sim_s,
            "wall_time_s": self._wall_s,
            "realtime_factor": rtf,
            "speed_factor": self.speed_factor,  # asked (paced, realtime); None in lockstep
            "speed_factor_achieved": rtf if self.paced else None,
            "late_ticks": self.late_ticks,
            "rebases": self.rebases,
            "late_replies": self.late_replies,
            "held_ticks": self.held_ticks,
            "held_runs": self.held_runs,
            "max_held_run": self.max_held_run,
            "resends": self.resends,
            "peer_losses": self.peer_losses,
            "restarts": self.restarts,
            **crash_summary(self.crashes, params.tilt_limit_deg, params.impact_speed_mps),
            "bad_input": self.link.bad_input(),
            "gc_collections": list(self.gc.collections),  # by generation, run in idle time
        })
        return out


def format_summary(s: dict[str, Any]) -> list[str]:
    """Human-readable lines of :meth:`PlantRunner.summary`."""

    def stats(d: dict[str, float] | None) -> str:
        if not d:
            return "n/a"
        return "p50 {p50:.3f}  p90 {p90:.3f}  p99 {p99:.3f}  max {max:.3f} ms".format(**d)

    rtf = s["realtime_factor"]
    lines = [f"summary ({s['mode']}): {s['ticks']} ticks, {s['sim_time_s']:.2f} s simulated in "
             f"{s['wall_time_s']:.2f} s wall" + (f" ({rtf:.1f}x real time)" if rtf else ""),
             f"  sensor->actuator round trip: {stats(s['rtt_ms'])}"]
    if s["mode"] != "lockstep":
        lines.append(f"  tick-period error: {stats(s['period_error_ms'])}")
    if s["mode"] == "paced":
        lines.append(f"  speed factor {s['speed_factor']:g} asked, {s['speed_factor_achieved'] or 0:.3f} achieved; "
                     f"ticks late {s['late_ticks']}, schedule restarts {s['rebases']}")
    if s["mode"] == "realtime":
        lines.append(f"  late replies applied {s['late_replies']}, held runs >= threshold {s['held_runs']} "
                     f"(longest {s['max_held_run']} ticks)")
    lines.append(f"  deadline misses {s['deadline_misses']}, held ticks {s['held_ticks']}, resends {s['resends']}, "
                 f"peer losses {s['peer_losses']}, restarts {s['restarts']}, crashes {s['crashes']}")
    bad = s["bad_input"]
    lines.append("  bad input: " + (", ".join(f"{k} {v}" for k, v in bad.items()) if bad else "none"))
    return lines


__all__ = ["SIM_SYSTEM_ID", "SIM_COMPONENT_ID", "HIL_SENSOR_FIELDS", "FIELDS_ACCEL", "FIELDS_GYRO", "FIELDS_MAG",
           "FIELDS_BARO", "FIELDS_DIFF_PRESSURE", "BAD_INPUT", "InputCounters", "decode_controls", "TickEncoder",
           "PlantLink", "PlantRunner", "Reply", "format_summary"]
