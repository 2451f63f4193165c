"""The vehicle: the glue between the commander, the controller, the motors and the battery (pure, no clock).

Once per control tick :meth:`Vehicle.tick` takes the time and the measurement (None when the sample was
rejected or the stream is gone) and returns the four motor speeds:

1. the estimate handed to the commander is the observers' z1/z2 of the last controller step (the measurement
   itself before the first step);
2. :meth:`Commander.update` gives the :class:`Setpoint`;
3. the Setpoint's output is applied (docs/commander.md, "What the app does with a Setpoint"):
   OFF → motors stopped, IDLE → motors at ``vehicle.idle_speed_fraction`` of Ω_max, CLOSED_LOOP → the controller
   flies ``reference``, OPEN_LOOP → level (zero torque) at ``open_loop_thrust_n``. While OFF or IDLE the
   controller still runs on the measurement with its output discarded ("observe"), so the estimate stays live on
   the ground; on every entry into CLOSED_LOOP it is reset and its observers start from the estimate
   (z1, z2 of the last step, z3 = 0), never from the configured initial state;
4. the battery is drained by the motor speeds actually sent (in :meth:`after_tick`).

:meth:`after_tick` is the work that may wait until the reply has gone out: the battery, live parameter changes
(the controller is rebuilt with the new gains and its dynamic state carried over) and the felt-wind estimate.
:meth:`snapshot` is what telemetry reads.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from autopilot.config import AutopilotConfig
from autopilot.control.allocation import Allocator
from autopilot.control.types import Command, ControllerDiagnostics, Measurement
from autopilot.guidance.geo import EARTH_RADIUS_M, GeoOrigin
from autopilot.telemetry.schema import estimate_wind_ned
from autopilot.vehicle.battery import Battery, BatteryState
from autopilot.vehicle.commander import (Commander, CommanderInputs, MissionProgress, Output, Setpoint, StatusEvent,
                                         VehicleEstimate)
from autopilot.vehicle.mission import MissionItem
from autopilot.vehicle.modes import FlightMode

#: Config sections whose change rebuilds the controller (everything else is the commander's or the battery's).
CONTROLLER_SECTIONS = ("fxteso", "asmc", "neso", "vehicle")
#: A tick gap longer than this many control periods (no measurement) re-starts the estimate from the measurement.
REACQUIRE_PERIODS = 2
#: Time constant (s) of the low-pass on the drag acceleration before the eq 22 inversion (WIND_COV: "1 Hz").
WIND_TAU_S = 1.0
#: Events (STATUSTEXT, MISSION_ITEM_REACHED) kept for the ground side between two drains, at most.
MAX_QUEUED_EVENTS = 64
#: Time constant (s) of the slow mean the wind variability (1-STD) is measured against.
WIND_VAR_TAU_S = 10.0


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


# ---------------------------------------------------------------------------------------------- felt wind
def drag_acceleration_ned(diagnostics: ControllerDiagnostics, nominal_mass_kg: float, hover_mass_kg: float,
                          gravity_mps2: float) -> np.ndarray:
    """The part of the observers' translational disturbance z3 that is aerodynamic drag, D/m (m/s², NED).

    With the thrust vector F (NED) the true dynamics are ä = g e3 + F/m + D/m, the observers' nominal model
    ä = b̂u + z3 with b̂u = g e3 + F/m_u (eqs 19–21 with m_u), so z3 = (1/m − 1/m_u) F + D/m. F/m_u = b̂u − g e3
    (``diagnostics.nominal_input``), hence D/m = z3 + (1 − m_u/m)(b̂u − g e3). The true mass m is taken from the
    hover thrust the commander learns (m ≈ T_hover/g): this removes the nominal-mass error (m = 2 kg flown with
    m_u = 1.75 kg reads as a 6 m/s downdraft otherwise); a steady vertical wind cannot be told from a mass
    error in hover and is trimmed out with it.
    """
    z3 = np.asarray(diagnostics.z3, dtype=float)[:3]
    bu = np.asarray(diagnostics.nominal_input, dtype=float)[:3] - (0.0, 0.0, gravity_mps2)
    return z3 + (1.0 - nominal_mass_kg / hover_mass_kg) * bu


def invert_drag(drag_acc_mps2, velocity_ned_mps, mass_kg: float, drag_coeff, drag_area_m2,
                air_density_kgm3: float) -> np.ndarray:
    """Wind (m/s NED) from D = m·drag_acc by eq 22 per axis, D = −½ρBA(ḋ − v_w)|ḋ − v_w|:
    v_w = ḋ + sign(D)·√(2|D|/(ρBA))."""
    return estimate_wind_ned(drag_acc_mps2, velocity_ned_mps, mass_kg=mass_kg, drag_coeff=drag_coeff,
                             drag_area_m2=drag_area_m2, air_density_kgm3=air_density_kgm3)


class WindFilter:
    """Felt wind for WIND_COV: drag acceleration low-passed (τ = 1 s), then eq 22 inverted; variability is the
    1-STD of that estimate about its 10 s mean (horizontal: of the horizontal components, vertical: of z)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._acc: np.ndarray | None = None
        self._vel = np.zeros(3)
        self.wind_ned_mps: np.ndarray | None = None
        self._mean: np.ndarray | None = None
        self._var = np.zeros(3)

    def update(self, dt_s: float, drag_acc_mps2: np.ndarray, velocity_ned_mps: np.ndarray, vehicle) -> None:
        if not (np.all(np.isfinite(drag_acc_mps2)) and np.all(np.isfinite(velocity_ned_mps)) and dt_s > 0.0):
            return
        if self._acc is None:
            self._acc, self._vel = drag_acc_mps2.copy(), velocity_ned_mps.copy()
        else:
            k = min(1.0, dt_s / WIND_TAU_S)
            self._acc += k * (drag_acc_mps2 - self._acc)
            self._vel += k * (velocity_ned_mps - self._vel)
        w = invert_drag(self._acc, self._vel, vehicle.mass_kg_hover, vehicle.drag_coeff, vehicle.drag_area_m2,
                        vehicle.air_density_kgm3)
        self.wind_ned_mps = w
        if self._mean is None:
            self._mean = w.copy()
        else:
            k = min(1.0, dt_s / WIND_VAR_TAU_S)
            self._mean += k * (w - self._mean)
            self._var += k * ((w - self._mean) ** 2 - self._var)

    @property
    def std_horizontal_mps(self) -> float:
        return float(math.sqrt(self._var[0] + self._var[1]))

    @property
    def std_vertical_mps(self) -> float:
        return float(math.sqrt(self._var[2]))


@dataclass(frozen=True)
class _DragModel:
    mass_kg_hover: float
    drag_coeff: tuple
    drag_area_m2: tuple
    air_density_kgm3: float


# ---------------------------------------------------------------------------------------------- live gains
def transfer_controller_state(old: Any, new: Any) -> bool:
    """Carry the dynamic state of ``old`` (observer states, adaptive gains, super-twisting integrals, command
    filters, desired attitude, clock) into ``new``, the same controller built with other gains, so that a live
    parameter change neither restarts the estimate nor steps the command. False (nothing copied that matters)
    if the two are not built alike; the caller then starts ``new`` at the next reset."""
    try:
        if type(old) is not type(new) or len(old.observers) != len(new.observers):
            return False
        old_ch = old.position.channels + old.attitude.channels
        new_ch = new.position.channels + new.attitude.channels
        if any(type(a) is not type(b) or type(a.law) is not type(b.law) for a, b in zip(old_ch, new_ch)):
            return False
        for a, b in zip(old.observers, new.observers):
            b.z1, b.z2, b.z3, b._y_prev = a.z1, a.z2, a.z3, a._y_prev
        for a, b in zip(old_ch, new_ch):
            b.sigma = a.sigma
            for name in ("k1", "zeta1"):  # the adaptive gain of eq 47 / eq 84
                if hasattr(a.law, name):
                    getattr(b.law, name).value = max(getattr(a.law, name).value, getattr(b.law, name).k_min)
            if hasattr(a.law, "integral"):
                b.law.integral = a.law.integral
        for a, b in zip(old.attitude.filters, new.attitude.filters):
            b.r, b.r_dot, b._u_prev = a.r, a.r_dot, a._u_prev
        new.position.roll_d, new.position.pitch_d = old.position.roll_d, old.position.pitch_d
        new.attitude.reference = old.attitude.reference
        new._t_prev, new._yaw_unwrapped, new._bu = old._t_prev, old._yaw_unwrapped, old._bu
        return True
    except AttributeError:
        return False


def _start_observers(controller: Any, z1, z2) -> None:
    """Reset ``controller`` with its observers starting at (z1, z2, 0) per channel (not the configured x0)."""
    controller.reset()
    for obs, a, b in zip(controller.observers, z1, z2):
        obs.reset((float(a), float(b), 0.0))


# ---------------------------------------------------------------------------------------------- the vehicle
@dataclass
class VehicleStep:
    """What one tick sends to the motors."""

    motor_speeds_rad_s: np.ndarray  # (4,) eq 13 numbering
    armed: bool
    setpoint: Setpoint | None
    command: Command | None = None  # the controller's step this tick (flying, or observing on the ground)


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
    thrust_n: float
    thrust_max_n: float
    battery: BatteryState
    battery_low: float
    battery_critical: float
    origin: GeoOrigin | None
    home_ned_m: np.ndarray | None
    home_geodetic: tuple[float, float, float] | None
    gps: GpsFix | None
    wind_ned_mps: np.ndarray | None
    wind_std_horizontal_mps: float
    wind_std_vertical_mps: float
    mission: MissionProgress
    controller_errors: int


class Vehicle:
    """``tick(t_s, measurement, gcs_link_alive=…) -> VehicleStep``; commands go to :attr:`commander`."""

    def __init__(self, config: AutopilotConfig, controller: Any = None,
                 controller_factory: Callable[[str, AutopilotConfig], Any] | None = None):
        if controller_factory is None:
            from autopilot.control.controllers import make_controller

            controller_factory = make_controller
        self.config = config
        self._factory = controller_factory
        self.controller = controller if controller is not None else controller_factory(config.controller.name, config)
        self.commander = Commander(config)
        self.battery = Battery(config.battery, config.vehicle.moment_coeff)
        self.allocator = Allocator(config.vehicle)
        self.origin_estimator = OriginEstimator()
        self.wind = WindFilter()
        self.period_s = 1.0 / config.controller.rate_hz
        self.ticks = 0
        self.controller_errors = 0
        self.rebuilds = 0
        self.t_s: float | None = None  # vehicle time of the last tick
        self._offset_s = 0.0  # vehicle time − sensor time (grows when the plant pauses and the clock went on)
        self._last_valid_t: float | None = None
        self._meas: Measurement | None = None
        self._diag: ControllerDiagnostics | None = None
        self._est: VehicleEstimate | None = None
        self._last_output = Output.OFF
        self._closed_cmd: Command | None = None  # last closed-loop command (held over a rejected sample)
        self._motors = np.zeros(4)
        self._thrust_n = 0.0
        self._setpoint: Setpoint | None = None
        self._command: Command | None = None
        self._pending: AutopilotConfig | None = None
        self._wind_dt = 0.0
        self._battery_dt = 0.0
        self.gps: GpsFix | None = None
        self._events: list[StatusEvent] = []
        self._reached: list[int] = []

    # ------------------------------------------------------------------------------------------ inputs
    def on_gps(self, fix: GpsFix) -> None:
        """A GPS solution: kept for telemetry; the first fixes place the geodetic origin of the NED frame."""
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
    def tick(self, t_s: float, measurement: Measurement | None, *, gcs_link_alive: bool,
             sensor_stream_alive: bool = True, mission: Iterable[MissionItem] = ()) -> VehicleStep:
        """One control tick at sensor time ``t_s``. ``measurement`` None: rejected or missing this tick.
        ``sensor_stream_alive``: the caller's wall-clock view of the stream (False once it stopped)."""
        t = t_s + self._offset_s
        if self.t_s is not None and t <= self.t_s:  # the plant paused while our clock went on: stay monotonic
            self._offset_s += self.t_s - t + self.period_s
            t = self.t_s + self.period_s
        return self._tick(t, measurement, gcs_link_alive, sensor_stream_alive, mission)

    def tick_without_sensors(self, elapsed_s: float, *, gcs_link_alive: bool,
                             mission: Iterable[MissionItem] = ()) -> VehicleStep:
        """Advance ``elapsed_s`` with no sensor stream at all (the plant is gone): the commander keeps running
        (failsafe, auto-disarm) on the caller's clock."""
        t = (self.t_s if self.t_s is not None else 0.0) + max(elapsed_s, 0.0)
        return self._tick(t, None, gcs_link_alive, False, mission)

    def _tick(self, t: float, meas: Measurement | None, gcs_link_alive: bool, stream_alive: bool,
              mission) -> VehicleStep:
        dt = 0.0 if self.t_s is None else min(max(t - self.t_s, 0.0), 10.0 * self.period_s)
        gap = self._last_valid_t is None or t - self._last_valid_t > REACQUIRE_PERIODS * self.period_s * 1.0001
        if meas is not None:
            if gap and self._est is not None:  # back after a gap: the last z1/z2 are stale, take the measurement
                self._est = VehicleEstimate(np.array(meas.position_ned_m, float),
                                            np.array(self._est.velocity_ned_mps, float), float(meas.euler_rad[2]))
                self._diag = None
            elif self._est is None:
                self._est = VehicleEstimate(np.array(meas.position_ned_m, float), np.zeros(3),
                                            float(meas.euler_rad[2]))
            self._last_valid_t = t
            self._meas = meas
        self.t_s = t
        self.ticks += 1
        if self._est is None:  # nothing measured yet: nothing to fly
            return VehicleStep(np.zeros(4), False, None)
        timeout = self.config.failsafe.sensor_timeout_s
        sensors_alive = stream_alive and self._last_valid_t is not None and t - self._last_valid_t < timeout
        sp = self.commander.update(t, self._est, CommanderInputs(
            gcs_link_alive=gcs_link_alive, sensors_alive=sensors_alive, thrust_n=self._thrust_n,
            battery=self.battery.state, mission=mission))
        self._command = None
        motors = self._apply(t, sp, meas)
        self._battery_dt += dt  # drained in after_tick, off the sensor→actuator path (by what was sent)
        self._motors = motors
        self._setpoint = sp
        self._wind_dt += dt
        if sp.events or sp.mission.reached:
            self._events = (self._events + sp.events)[-MAX_QUEUED_EVENTS:]
            self._reached = (self._reached + sp.mission.reached)[-MAX_QUEUED_EVENTS:]
        return VehicleStep(motors, sp.armed, sp, self._command)

    def drain_events(self) -> tuple[list[StatusEvent], list[int]]:
        """STATUSTEXT events and MISSION_ITEM_REACHED seqs of the ticks since the last drain (bounded)."""
        events, reached = self._events, self._reached
        self._events, self._reached = [], []
        return events, reached

    def _apply(self, t: float, sp: Setpoint, meas: Measurement | None) -> np.ndarray:
        out, v = sp.output, self.config.vehicle
        entering = out is Output.CLOSED_LOOP and self._last_output is not Output.CLOSED_LOOP
        self._last_output = out
        if out is Output.OPEN_LOOP:
            self._closed_cmd = None
            self._thrust_n = sp.open_loop_thrust_n
            return np.array(self.allocator.allocate(sp.open_loop_thrust_n, 0.0, 0.0, 0.0)[0])
        if out is Output.CLOSED_LOOP:
            if meas is None:  # a rejected sample: hold the last command (the sensor failsafe follows)
                return self._motors if self._closed_cmd is not None else self._idle_motors()
            if entering:
                est = self._est
                z1 = (*est.position_ned_m, *meas.euler_rad[:2], est.yaw_rad)
                z2 = (*est.velocity_ned_mps, 0.0, 0.0, 0.0)
                _start_observers(self.controller, z1, z2)
            cmd = self._step_controller(t, meas, sp)
            if cmd is None:
                return self._motors
            self._closed_cmd = cmd
            self._thrust_n = float(cmd.thrust_n)
            return np.asarray(cmd.motor_speeds_rad_s, dtype=float)
        # OFF / IDLE: observe (the estimate stays live), output discarded
        self._closed_cmd = None
        if meas is not None:
            self._step_controller(t, meas, sp)
        if out is Output.IDLE:
            motors = self._idle_motors()
            self._thrust_n = float(v.thrust_coeff * np.sum(motors ** 2))
            return motors
        self._thrust_n = 0.0
        return np.zeros(4)

    def _idle_motors(self) -> np.ndarray:
        v = self.config.vehicle
        return np.full(4, v.idle_speed_fraction * v.omega_max_rad_s)

    def _step_controller(self, t: float, meas: Measurement, sp: Setpoint) -> Command | None:
        try:
            cmd = self.controller.update(t, meas, sp.reference)
            if not np.all(np.isfinite(cmd.motor_speeds_rad_s)):
                raise ValueError("non-finite motor speeds")
        except (ValueError, ArithmeticError):  # a controller fault never reaches the motors
            self.controller_errors += 1
            return None
        self._command = cmd
        d = cmd.diagnostics
        self._diag = d
        self._est = VehicleEstimate(np.array(d.z1[:3]), np.array(d.z2[:3]), float(d.z1[5]))
        return cmd

    # ------------------------------------------------------------------------------------------ after the reply
    def after_tick(self) -> None:
        """Off the sensor→actuator path: apply pending parameters, update the felt-wind estimate."""
        if self._battery_dt > 0.0:
            self.battery.update(self._battery_dt, self._motors)
            self._battery_dt = 0.0
        if self._pending is not None:
            self._apply_config(self._pending)
            self._pending = None
        dt, self._wind_dt = self._wind_dt, 0.0
        if self._last_output is Output.CLOSED_LOOP and self._diag is not None and self.commander.in_air:
            v = self.config.vehicle
            hover_mass = self.commander.hover_thrust_n / v.gravity_mps2
            acc = drag_acceleration_ned(self._diag, v.mass_kg, hover_mass, v.gravity_mps2)
            self.wind.update(dt, acc, self._est.velocity_ned_mps,
                             _DragModel(hover_mass, v.drag_coeff, v.drag_area_m2, v.air_density_kgm3))
        elif not self.commander.in_air:
            self.wind.reset()

    def _apply_config(self, config: AutopilotConfig) -> None:
        old = self.config
        self.config = config
        self.commander.reconfigure(config)
        self.battery.params = config.battery
        if any(getattr(old, s) != getattr(config, s) for s in CONTROLLER_SECTIONS):
            new = self._factory(config.controller.name, config)
            if not transfer_controller_state(self.controller, new):
                self._last_output = Output.OFF  # not transferable: start fresh at the next tick
            self.controller = new
            self.allocator = Allocator(config.vehicle)
            self.battery.moment_coeff = float(config.vehicle.moment_coeff)
            self.rebuilds += 1

    # ------------------------------------------------------------------------------------------ telemetry
    @property
    def setpoint(self) -> Setpoint | None:
        return self._setpoint

    @property
    def thrust_n(self) -> float:
        """Collective thrust sent this tick (N)."""
        return self._thrust_n

    def snapshot(self) -> VehicleSnapshot | None:
        """The vehicle now (None before the first measurement)."""
        sp, est = self._setpoint, self._est
        if sp is None or est is None:
            return None
        c = self.commander
        meas = self._meas
        euler = np.array(self._diag.z1[3:]) if self._diag is not None else np.array(meas.euler_rad, float)
        rates = np.array(meas.gyro_rad_s, float) if meas is not None and meas.gyro_rad_s is not None \
            else (np.array(self._diag.z2[3:]) if self._diag is not None else np.zeros(3))
        w = self.wind.wind_ned_mps
        return VehicleSnapshot(
            t_s=self.t_s, ticks=self.ticks, armed=sp.armed, mode=sp.mode, output=sp.output,
            landed_state=sp.landed_state, system_status=sp.system_status, prearm_ok=sp.prearm_ok,
            prearm_failure=c.prearm_failure(), sensors_alive=not c.failsafe.sensors_lost and self._sensors_fresh(),
            estimate_valid=bool(np.all(np.isfinite(est.position_ned_m))),
            position_ned_m=np.array(est.position_ned_m, float), velocity_ned_mps=np.array(est.velocity_ned_mps, float),
            euler_rad=euler, body_rates_rad_s=rates, thrust_n=self._thrust_n,
            thrust_max_n=self.config.vehicle.thrust_max_n, battery=self.battery.state,
            battery_low=self.config.failsafe.battery_low, battery_critical=self.config.failsafe.battery_critical,
            origin=c.origin, home_ned_m=None if c.home_ned_m is None else np.array(c.home_ned_m, float),
            home_geodetic=c.home_geodetic(), gps=self.gps,
            wind_ned_mps=None if w is None else np.array(w, float),
            wind_std_horizontal_mps=self.wind.std_horizontal_mps, wind_std_vertical_mps=self.wind.std_vertical_mps,
            mission=sp.mission, controller_errors=self.controller_errors)

    def _sensors_fresh(self) -> bool:
        return self._last_valid_t is not None and self.t_s - self._last_valid_t < self.config.failsafe.sensor_timeout_s


__all__ = ["Vehicle", "VehicleStep", "VehicleSnapshot", "GpsFix", "OriginEstimator", "WindFilter",
           "drag_acceleration_ned", "invert_drag", "transfer_controller_state", "CONTROLLER_SECTIONS"]
