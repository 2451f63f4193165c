"""The vehicle: the one tick every flight runs — scripted, ground-station or in-process (pure, no clock).

Once per control tick :meth:`Vehicle.tick` takes the time and the measurement (None when the sample was
rejected or the stream is gone) and returns the four motor speeds:

1. a measurement that is not finite counts as rejected; the estimate handed to the commander is the
   observers' z1/z2 of the last controller step (the measurement itself before the first step, or after a gap);
2. :meth:`Commander.update` gives the :class:`Setpoint` (the active flight mode's reference and output);
3. the Setpoint's output is applied (docs/commander.md, "What the vehicle does with a Setpoint"):
   OFF → motors stopped, IDLE → motors at ``vehicle.idle_speed_fraction`` of Ω_max, CLOSED_LOOP → the controller
   flies ``reference``, OPEN_LOOP → level (zero torque) at ``open_loop_thrust_n``. While OFF, IDLE or OPEN_LOOP the
   controller still runs on the measurement with its output discarded ("observe"), so the estimate stays live on
   the ground (and a faulted controller can show it works again) (its observers start from the first measurement, so no start-up transient reads as motion); on
   every entry into CLOSED_LOOP its observers start from the estimate (z1, z2 of the last step, z3 = 0) — or,
   when the mode asks for it (a scripted scenario), the controller restarts from its configured initial state,
   as in the paper;
4. a controller that fails (an exception or a non-finite command) never reaches the motors: the last command
   is held, and a fault lasting ``failsafe.sensor_timeout_s`` is a control loss (the failsafe descends open loop).

:meth:`after_tick` is the work that may wait until the reply has gone out: the battery (drained by the motor
speeds actually sent), live parameter changes (the controller rebuilt with the new gains, its dynamic state
carried over through its own export/import API) and the wind estimate. :meth:`snapshot` is what telemetry reads.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.config import AutopilotConfig
from autopilot.control.allocation import Allocator
from autopilot.control.state import StateMismatch
from autopilot.control.types import Command, ControllerDiagnostics, Measurement
from autopilot.guidance.geo import EARTH_RADIUS_M, GeoOrigin
from autopilot.mathutil import all_finite
from autopilot.vehicle.battery import Battery, BatteryState
from autopilot.vehicle.commander import Commander
from autopilot.vehicle.failure_detector import FailureDetector
from autopilot.vehicle.mission import MissionExecutor
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.types import CommanderInputs, MissionProgress, Output, Setpoint, StatusEvent, VehicleEstimate
from autopilot.vehicle.wind import WindEstimator

#: Config sections whose change rebuilds the controller (everything else is the commander's or the battery's).
CONTROLLER_SECTIONS = ("fxteso", "asmc", "neso", "vehicle")
#: A tick gap longer than this many control periods (no measurement) re-starts the estimate from the measurement.
REACQUIRE_PERIODS = 2
#: Events (STATUSTEXT, MISSION_ITEM_REACHED) kept for the ground side between two drains, at most.
MAX_QUEUED_EVENTS = 64
#: The battery steps at this period (s) with the motor speeds of that tick (its dynamics take minutes).
BATTERY_PERIOD_S = 0.1
_ZEROS3 = (0.0, 0.0, 0.0)
_MOTORS_OFF = (0.0, 0.0, 0.0, 0.0)
_NAN6 = (math.nan,) * 6
_CLOSED_LOOP = Output.CLOSED_LOOP  # (a module global is cheaper than an Enum lookup, every tick)
#: the diagnostics of a tick without a controller step (logged as NaN)
NO_DIAGNOSTICS = ControllerDiagnostics(_NAN6, _NAN6, _NAN6, _NAN6, _NAN6, _NAN6, math.nan, math.nan)


# ---------------------------------------------------------------------------------------------- GPS, origin
@dataclass(frozen=True)
class GpsFix:
    """One GPS solution (from the plant's HIL_GPS): degrees, metres AMSL, m/s NED; NaN where unknown."""

    t_s: float  # vehicle time it arrived
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    fix_type: int  # GPS_FIX_TYPE
    satellites: int
    eph_m: float = math.nan
    epv_m: float = math.nan
    velocity_ned_mps: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    ground_speed_mps: float = math.nan
    course_deg: float = math.nan


class OriginEstimator:
    """The geodetic point of the local NED origin, averaged over the first ``fixes`` 3-D GPS fixes.

    Each fix at NED position ``p`` gives one origin candidate by the inverse of the flat-earth formulas of
    :mod:`autopilot.guidance.geo` (the plant's): lat0 = lat − deg(p_N/R), lon0 = lon − deg(p_E/(R cos lat0)),
    alt0 = alt + p_D. Averaging 10 fixes of 0.3 m noise puts the origin within ≈ 0.1 m.
    """

    def __init__(self, fixes: int = 10):
        self.fixes = int(fixes)
        self._sum = np.zeros(3)
        self._n = 0
        self.origin: GeoOrigin | None = None

    def add(self, fix: GpsFix, position_ned_m) -> GeoOrigin | None:
        """Feed one fix taken at the (estimated) NED position; returns the origin once it is known."""
        if self.origin is not None:
            return self.origin
        p = np.asarray(position_ned_m, dtype=float)
        if fix.fix_type < 3 or not (np.all(np.isfinite(p)) and math.isfinite(fix.lat_deg)
                                    and math.isfinite(fix.lon_deg) and math.isfinite(fix.alt_amsl_m)):
            return None
        lat0 = fix.lat_deg - math.degrees(p[0] / EARTH_RADIUS_M)
        lon0 = fix.lon_deg - math.degrees(p[1] / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
        self._sum += (lat0, lon0, fix.alt_amsl_m + p[2])
        self._n += 1
        if self._n >= self.fixes:
            lat, lon, alt = self._sum / self._n
            try:
                self.origin = GeoOrigin(float(lat), float(lon), float(alt))
            except ValueError:  # an impossible position (e.g. at a pole): keep trying
                self._sum[:] = 0.0
                self._n = 0
        return self.origin


def _start_observers(controller: Any, z1, z2) -> None:
    """Reset ``controller`` with its six observers at (z1, z2, z3 = 0) (x, y, z, roll, pitch, yaw)."""
    controller.reset()
    for obs, a, b in zip(controller.observers, z1, z2):
        obs.reset((float(a), float(b), 0.0))


# ---------------------------------------------------------------------------------------------- the vehicle
class VehicleStep(NamedTuple):
    """What one tick sends to the motors (a per-tick message)."""

    motor_speeds_rad_s: tuple[float, float, float, float]  # eq 13 numbering
    armed: bool
    setpoint: Setpoint | None
    command: Command | None = None  # what was sent this tick (the controller's step, or the open-loop/idle wrench)
    valid: bool = False  # the tick's measurement was accepted


@dataclass
class VehicleSnapshot:
    """Everything telemetry needs about the vehicle at one instant (NED, FRD, SI; NaN where unknown)."""

    t_s: float  # vehicle time (the plant's simulated time, continued on the wall clock while it is gone)
    ticks: int
    armed: bool
    mode: FlightMode
    output: Output
    landed_state: int  # MAV_LANDED_STATE
    system_status: int  # MAV_STATE
    prearm_ok: bool
    prearm_failure: str | None
    sensors_alive: bool
    estimate_valid: bool
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    euler_rad: np.ndarray
    body_rates_rad_s: np.ndarray
    accel_frd_mps2: np.ndarray | None  # the last IMU sample's specific force (None without one)
    thrust_n: float
    thrust_max_n: float
    battery: BatteryState
    battery_low: float
    battery_critical: float
    origin: GeoOrigin | None
    home_ned_m: np.ndarray | None
    home_geodetic: tuple[float, float, float] | None
    gps: GpsFix | None
    wind_ned_mps: np.ndarray | None  # the wind estimate; None when there is none (not flying)
    wind_std_horizontal_mps: float
    wind_std_vertical_mps: float
    mission: MissionProgress
    controller_errors: int
    geofence_enabled: bool = False  # a fence is enforced (SYS_STATUS MAV_SYS_STATUS_GEOFENCE enabled)
    geofence_breached: bool = False  # the vehicle is outside it (the bit's health cleared)


class Vehicle:
    """``tick(t_s, measurement, gcs_link_alive=…) -> VehicleStep``; commands go to :attr:`commander`.

    ``mission`` is the mission executor the vehicle flies (it outlives a vehicle rebuilt after a physics reset).
    """

    def __init__(self, config: AutopilotConfig, controller: Any = None,
                 controller_factory: Callable[[str, AutopilotConfig], Any] | None = None,
                 mission: MissionExecutor | None = None):
        if controller_factory is None:
            from autopilot.control.controllers import make_controller

            controller_factory = make_controller
        self.config = config
        self._factory = controller_factory
        self.controller = controller if controller is not None else controller_factory(config.controller.name, config)
        self.commander = Commander(config, mission=mission)
        self.battery = Battery(config.battery, config.vehicle.moment_coeff)
        self.allocator = Allocator(config.vehicle)
        self.origin_estimator = OriginEstimator()
        self.wind = WindEstimator(config.vehicle)
        self.failure_detector = FailureDetector(config.failsafe.crash_tilt_deg, config.failsafe.crash_impact_speed_mps)
        self.period_s = 1.0 / config.controller.rate_hz
        self.ticks = 0
        self.controller_errors = 0
        self.rebuilds = 0
        self.t_s: float | None = None  # vehicle time of the last tick
        self._offset_s = 0.0  # vehicle time − sensor time (grows when the plant pauses and the clock went on)
        self._last_valid_t: float | None = None
        self._fault_since: float | None = None  # the controller has failed since (None: it works)
        self._meas: Measurement | None = None
        self._diag: ControllerDiagnostics | None = None
        self._est: VehicleEstimate | None = None
        self._last_output = Output.OFF
        self._closed_cmd: Command | None = None  # last closed-loop command (held over a rejected sample)
        self._motors = _MOTORS_OFF
        self._thrust_n = 0.0
        self._setpoint: Setpoint | None = None
        self._command: Command | None = None
        self._pending: AutopilotConfig | None = None
        self._inputs = CommanderInputs()
        self._wind_dt = 0.0
        self._battery_dt = 0.0
        self.gps: GpsFix | None = None
        self._events: list[StatusEvent] = []
        self._reached: list[int] = []

    # ------------------------------------------------------------------------------------------ inputs
    def on_gps(self, fix: GpsFix) -> None:
        """A GPS solution: kept for telemetry (stamped with the vehicle's time of arrival); the first fixes place
        the geodetic origin of the NED frame."""
        if self.t_s is not None:
            fix = dataclasses.replace(fix, t_s=self.t_s)
        self.gps = fix
        if self.commander.origin is None and self._est is not None:
            origin = self.origin_estimator.add(fix, self._est.position_ned_m)
            if origin is not None:
                self.commander.set_origin(origin)

    def reconfigure(self, config: AutopilotConfig) -> None:
        """Accepted parameters (applied in :meth:`after_tick`). The controller's choice and rate and Ω_max (also
        the HIL normalisation, which must match the plant's) are kept: they apply at the next start."""
        keep_omega = dataclasses.replace(config.vehicle, omega_max_rad_s=self.config.vehicle.omega_max_rad_s)
        self._pending = dataclasses.replace(config, controller=self.config.controller, vehicle=keep_omega)

    # ------------------------------------------------------------------------------------------ the tick
    def tick(self, t_s: float, measurement: Measurement | None, *, gcs_link_alive: bool = False,
             sensor_stream_alive: bool = True) -> VehicleStep:
        """One control tick at sensor time ``t_s``. ``measurement`` None: rejected or missing this tick.
        ``sensor_stream_alive``: the caller's wall-clock view of the stream (False once it stopped)."""
        t = t_s + self._offset_s
        if self.t_s is not None and t <= self.t_s:  # the plant paused while our clock went on: stay monotonic
            self._offset_s += self.t_s - t + self.period_s
            t = self.t_s + self.period_s
        if measurement is not None and not all_finite((*measurement.position_ned_m, *measurement.euler_rad)):
            measurement = None  # a non-finite sample is never flown
        return self._tick(t, measurement, gcs_link_alive, sensor_stream_alive)

    def tick_without_sensors(self, elapsed_s: float, *, gcs_link_alive: bool = False) -> VehicleStep:
        """Advance ``elapsed_s`` with no sensor stream at all (the plant is gone): the commander keeps running
        (failsafe, auto-disarm) on the caller's clock."""
        t = (self.t_s if self.t_s is not None else 0.0) + max(elapsed_s, 0.0)
        return self._tick(t, None, gcs_link_alive, False)

    def _tick(self, t: float, meas: Measurement | None, gcs_link_alive: bool, stream_alive: bool) -> VehicleStep:
        dt = 0.0 if self.t_s is None else min(max(t - self.t_s, 0.0), 10.0 * self.period_s)
        if meas is not None:
            gap = self._last_valid_t is None or t - self._last_valid_t > REACQUIRE_PERIODS * self.period_s * 1.0001
            if self._est is None:
                self._est = VehicleEstimate(tuple(meas.position_ned_m), _ZEROS3, float(meas.euler_rad[2]))
            elif gap:  # back after a gap: the last z1/z2 are stale, take the measurement
                self._est = VehicleEstimate(tuple(meas.position_ned_m), self._est.velocity_ned_mps,
                                            float(meas.euler_rad[2]))
                self._diag = None
            self._last_valid_t = t
            self._meas = meas
        self.t_s = t
        self.ticks += 1
        if self._est is None:  # nothing measured yet: nothing to fly
            return VehicleStep(_MOTORS_OFF, False, None)
        timeout = self.config.failsafe.sensor_timeout_s
        inputs = self._inputs
        inputs.gcs_link_alive = gcs_link_alive
        inputs.sensors_alive = stream_alive and t - self._last_valid_t < timeout
        inputs.control_alive = self._fault_since is None or t - self._fault_since < timeout
        inputs.thrust_n = self._thrust_n
        inputs.battery_remaining = self.battery.state.remaining
        sp = self.commander.update(t, self._est, inputs)
        self._command = None
        motors = self._apply(sp, meas)
        self._battery_dt += dt  # drained in after_tick, off the sensor→actuator path (by what was sent)
        self._motors = motors
        self._setpoint = sp
        self._wind_dt += dt
        if meas is not None:
            roll, pitch, _ = meas.euler_rad
            crash = self.failure_detector.update(t, meas.position_ned_m, roll, pitch)
            if crash is not None:
                self._events.append(StatusEvent(mavlink.MAV_SEVERITY_CRITICAL, self.failure_detector.text(crash)))
        if sp.events:
            self._events = (self._events + sp.events)[-MAX_QUEUED_EVENTS:]
        mission = self.commander.nav.mission
        if mission.reached:
            self._reached = (self._reached + mission.drain_reached())[-MAX_QUEUED_EVENTS:]
        return VehicleStep(motors, sp.armed, sp, self._command, meas is not None)

    @property
    def has_events(self) -> bool:
        return bool(self._events or self._reached)

    def drain_events(self) -> tuple[list[StatusEvent], list[int]]:
        """STATUSTEXT events and MISSION_ITEM_REACHED seqs of the ticks since the last drain (bounded)."""
        events, reached = self._events, self._reached
        self._events, self._reached = [], []
        return events, reached

    def _apply(self, sp: Setpoint, meas: Measurement | None) -> tuple:
        out, v = sp.output, self.config.vehicle
        closed = out is _CLOSED_LOOP
        entering = closed and self._last_output is not _CLOSED_LOOP
        self._last_output = out
        t = self.t_s
        if closed:
            if meas is None:  # a rejected sample: hold the last command (the sensor failsafe follows)
                return self._motors if self._closed_cmd is not None else self._idle_motors()
            if entering:
                if sp.observers_from_config:  # the paper's initial conditions (a scenario's option)
                    self.controller.reset()
                else:
                    self._observers_from_estimate(meas)
            cmd = self._step_controller(t, meas, sp)
            if cmd is None:  # a controller fault: hold the last command (the control failsafe follows)
                return self._motors if self._closed_cmd is not None else self._idle_motors()
            self._closed_cmd = cmd
            self._thrust_n = cmd.thrust_n
            return cmd.motor_speeds_rad_s
        self._closed_cmd = None
        if meas is not None:  # OFF / IDLE / OPEN_LOOP: observe (the estimate stays live), output discarded
            if self._diag is None:  # nothing observed yet (start, or after a gap): from the measurement
                self._observers_from_estimate(meas)
            self._step_controller(t, meas, sp)  # (also how a faulted controller shows it works again)
        if out is Output.OPEN_LOOP:
            self._thrust_n = sp.open_loop_thrust_n
            motors = self.allocator.allocate(sp.open_loop_thrust_n, 0.0, 0.0, 0.0)[0]
        elif out is Output.IDLE:
            motors = self._idle_motors()
            self._thrust_n = float(v.thrust_coeff * sum(w * w for w in motors))
        else:
            motors, self._thrust_n = _MOTORS_OFF, 0.0
        diag = self._command.diagnostics if self._command is not None else NO_DIAGNOSTICS
        self._command = Command(tuple(motors), self._thrust_n, _ZEROS3, diag)  # what was sent, logged as such
        return motors

    def _observers_from_estimate(self, meas: Measurement) -> None:
        """Restart the controller with its observers at the estimate (z1, z2; the measured roll and pitch)."""
        est = self._est
        _start_observers(self.controller, (*est.position_ned_m, *meas.euler_rad[:2], est.yaw_rad),
                         (*est.velocity_ned_mps, 0.0, 0.0, 0.0))

    def _idle_motors(self) -> tuple:
        v = self.config.vehicle
        return (v.idle_speed_fraction * v.omega_max_rad_s,) * 4

    def _step_controller(self, t: float, meas: Measurement, sp: Setpoint) -> Command | None:
        try:
            if sp.attitude is None:
                cmd = self.controller.update(t, meas, sp.reference)
            else:  # an offboard attitude setpoint: the position law is skipped
                cmd = self.controller.update_attitude(t, meas, sp.attitude)
            if not math.isfinite(sum(cmd.motor_speeds_rad_s)):
                raise ArithmeticError("non-finite motor speeds")
        except Exception as exc:  # any controller fault: never to the motors, counted, announced once
            self.controller_errors += 1
            if self._fault_since is None:
                self._fault_since = t
                self._events.append(StatusEvent(mavlink.MAV_SEVERITY_CRITICAL,
                                                f"Controller fault: {type(exc).__name__}"[:50]))
            return None
        self._fault_since = None
        self._command = cmd
        d = cmd.diagnostics
        self._diag = d
        z1, z2 = d.z1, d.z2
        self._est = VehicleEstimate((z1[0], z1[1], z1[2]), (z2[0], z2[1], z2[2]), z1[5])
        return cmd

    # ------------------------------------------------------------------------------------------ after the reply
    def after_tick(self) -> None:
        """Off the sensor→actuator path: drain the battery, apply pending parameters, update the wind estimate."""
        if self._battery_dt >= BATTERY_PERIOD_S - 1e-9:  # the motors of this tick for the whole period
            self.battery.update(self._battery_dt, self._motors)
            self._battery_dt = 0.0
        if self._pending is not None:
            self._apply_config(self._pending)
            self._pending = None
        dt, self._wind_dt = self._wind_dt, 0.0
        in_air = self.commander.nav.in_air
        if in_air and self._last_output is _CLOSED_LOOP and self._diag is not None:
            self.wind.update(dt, self._diag, self._est.velocity_ned_mps, self.commander.hover.thrust_n)
        elif self.wind.wind_ned_mps is not None or self.wind.pending:  # not flying closed loop: no estimate
            self.wind.reset()

    def _apply_config(self, config: AutopilotConfig) -> None:
        old = self.config
        self.config = config
        self.commander.reconfigure(config)
        self.battery.params = config.battery
        if any(getattr(old, s) != getattr(config, s) for s in CONTROLLER_SECTIONS):
            new = self._factory(config.controller.name, config)
            try:  # the controller's own API carries its dynamic state over: no restart, no step
                new.import_state(self.controller.export_state())
            except (StateMismatch, AttributeError, KeyError):
                self._last_output = Output.OFF  # not transferable: start fresh at the next closed-loop tick
            self.controller = new
            self.allocator = Allocator(config.vehicle)
            self.battery.moment_coeff = float(config.vehicle.moment_coeff)
            self.wind.model = config.vehicle
            self.rebuilds += 1

    # ------------------------------------------------------------------------------------------ telemetry
    @property
    def setpoint(self) -> Setpoint | None:
        return self._setpoint

    @property
    def thrust_n(self) -> float:
        """Collective thrust sent this tick (N)."""
        return self._thrust_n

    @property
    def estimate(self) -> VehicleEstimate | None:
        return self._est

    @property
    def measurement(self) -> Measurement | None:
        return self._meas

    @property
    def diagnostics(self) -> ControllerDiagnostics | None:
        return self._diag

    def snapshot(self) -> VehicleSnapshot | None:
        """The vehicle now (None before the first measurement)."""
        sp, est = self._setpoint, self._est
        if sp is None or est is None:
            return None
        c = self.commander
        prearm = c.prearm_failure()
        meas = self._meas
        euler = np.array(self._diag.z1[3:]) if self._diag is not None else np.array(meas.euler_rad, float)
        rates = np.array(meas.gyro_rad_s, float) if meas is not None and meas.gyro_rad_s is not None \
            else (np.array(self._diag.z2[3:]) if self._diag is not None else np.zeros(3))
        w = self.wind.wind_ned_mps if c.in_air else None
        sensors_fresh = self._last_valid_t is not None and self.t_s - self._last_valid_t < \
            self.config.failsafe.sensor_timeout_s
        return VehicleSnapshot(
            t_s=self.t_s, ticks=self.ticks, armed=sp.armed, mode=sp.mode, output=sp.output,
            landed_state=sp.landed_state, system_status=sp.system_status, prearm_ok=prearm is None,
            prearm_failure=prearm, sensors_alive=not c.failsafe.sensors_lost and sensors_fresh,
            estimate_valid=sensors_fresh and math.isfinite(sum(est.position_ned_m)),
            position_ned_m=np.array(est.position_ned_m, float), velocity_ned_mps=np.array(est.velocity_ned_mps, float),
            euler_rad=euler, body_rates_rad_s=rates,
            accel_frd_mps2=np.array(meas.accel_mps2, float) if meas is not None and meas.accel_mps2 is not None
            else None, thrust_n=self._thrust_n,
            thrust_max_n=self.config.vehicle.thrust_max_n, battery=self.battery.state,
            battery_low=self.config.failsafe.battery_low, battery_critical=self.config.failsafe.battery_critical,
            origin=c.origin, home_ned_m=None if c.home_ned_m is None else np.array(c.home_ned_m, float),
            home_geodetic=c.home_geodetic(), gps=self.gps,
            wind_ned_mps=None if w is None else np.array(w, float),
            wind_std_horizontal_mps=self.wind.std_horizontal_mps, wind_std_vertical_mps=self.wind.std_vertical_mps,
            mission=c.mission_progress(), controller_errors=self.controller_errors,
            geofence_enabled=c.geofence_enabled, geofence_breached=c.geofence_breached)


__all__ = ["Vehicle", "VehicleStep", "VehicleSnapshot", "GpsFix", "OriginEstimator", "CONTROLLER_SECTIONS"]
