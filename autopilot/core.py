"""The vehicle core: the one place a tick is flown, whatever flies the vehicle and however its samples arrive.

:class:`VehicleCore` is the HIL client of :class:`autopilot.mavlink.hil.HilLink` (``hil_tick`` per sample,
``hil_replied`` after the reply went out, ``hil_reset`` on a physics restart); the in-process runner
(:mod:`gcs_tools.inprocess`) calls the very same methods without sockets. Per tick it hands the sample to
:class:`autopilot.vehicle.vehicle.Vehicle` (commander, flight mode, controller, battery) and, after the reply,
a :class:`TickRecord` to its listeners (the flight log, the Zenoh telemetry, the in-process record).

A scripted scenario (``run.scenario``, :mod:`autopilot.guidance.scenarios`) is handed to the commander, which
arms and flies it in Offboard; :attr:`VehicleCore.done` turns true after its last tick. While the plant is
silent for ``hil.plant_timeout_s`` the core keeps the commander running on the wall clock (:meth:`poll`:
failsafes, auto-disarm).
No sockets, no files: the app (:mod:`autopilot.app`) is the I/O edge.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

from autopilot.config import AutopilotConfig
from autopilot.control.types import Command, Measurement, Reference
from autopilot.guidance.scenarios import make_scenario
from autopilot.mavlink.hil import Actuation, HilSample
from autopilot.vehicle.mission import MissionExecutor
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.vehicle import Vehicle

_MOTORS_OFF = (0.0, 0.0, 0.0, 0.0)
_LANDED_NAMES = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}
_SEVERITY = {0: "emergency", 1: "alert", 2: "critical", 3: "error", 4: "warning", 5: "notice", 6: "info", 7: "debug"}


def stderr_log(text: str) -> None:
    print(f"autopilot: {text}", file=sys.stderr, flush=True)


@dataclass(slots=True)
class TickRecord:
    """Everything about one tick, handed to listeners after the reply went out."""

    t_us: int
    armed: bool
    valid: bool  # the sample was accepted (and the controller stepped, when flying)
    reference: Reference | None
    measurement: Measurement | None
    command: Command | None  # what went to the motors (with the controller's diagnostics when it stepped)
    mode: FlightMode | None = None
    wind_ned_mps: tuple[float, float, float] | None = None  # the vehicle's wind estimate (None: not flying)
    recv_ns: int = 0
    computed_ns: int = 0
    reply_ns: int = 0


class VehicleCore:
    """One :class:`Vehicle` tick per sample (HIL or in-process); a new vehicle on a physics restart.

    ``make_vehicle(mission)`` builds a vehicle from the current parameters flying that mission executor (at start
    and after a physics reset; the mission survives). :attr:`gcs` (set by the app, optional) gives the ground
    stations' liveness and takes the tick's events. As an event-loop service (``handles`` empty, ``poll``) it
    runs the commander on the wall clock once the plant has been silent for ``hil.plant_timeout_s`` (2 s): a
    silent plant is a paused simulation (lockstep, paced: its vehicle does not move while it waits) until it is
    lost; the sensor timeout ``failsafe.sensor_timeout_s`` applies on the simulated clock (Vehicle.tick).
    """

    handles = frozenset()

    def __init__(self, config: AutopilotConfig, make_vehicle: Callable[[MissionExecutor], Vehicle] | None = None,
                 *, trajectory=None, log: Callable[[str], None] = stderr_log,
                 clock: Callable[[], float] = time.monotonic, log_severity: int = 7) -> None:
        """``log_severity``: the vehicle's messages up to this MAV_SEVERITY go to ``log`` (7: all)."""
        self.config = config
        self._make_vehicle = make_vehicle or (lambda mission: Vehicle(config, mission=mission))
        self._log = log
        self._log_severity = log_severity
        self._clock = clock
        self.scenario = make_scenario(config.run.scenario, config.run.duration_s, trajectory)
        self.mission = MissionExecutor()
        self.gcs: Any = None
        self.listeners: list[Callable[[TickRecord], None]] = []
        self.motor_stops = 0
        self.resets = 0
        self.blind_ticks = 0
        self.vehicle_errors = 0
        self._earlier_crashes: list = []  # the crashes of the vehicles before a physics reset
        self.done = False  # the scenario has flown its last tick
        self._period_s = 1.0 / config.controller.rate_hz
        self._last_act = Actuation(_MOTORS_OFF, False)
        self._pending: TickRecord | None = None
        self._last_tick_s: float | None = None  # wall clock of the last HIL tick (or blind tick)
        self._was_armed = False
        self.vehicle = self._new_vehicle()

    def _new_vehicle(self) -> Vehicle:
        self.mission.rewind()
        vehicle = self._make_vehicle(self.mission)
        if self.scenario is not None:
            vehicle.commander.start_scenario(self.scenario)
        return vehicle

    @property
    def crashes(self) -> list:
        """Every crash the vehicle detected in its estimate (:class:`autopilot.vehicle.failure_detector.Crash`),
        across physics resets, in order."""
        return self._earlier_crashes + self.vehicle.failure_detector.crashes

    @property
    def controller_errors(self) -> int:
        return self.vehicle.controller_errors

    def _gcs_alive(self) -> bool:
        return self.gcs is not None and self.gcs.gcs_alive()

    # --- the HIL client --------------------------------------------------------------------------------
    def hil_tick(self, sample: HilSample) -> Actuation:
        v, gcs = self.vehicle, self.gcs
        if sample.gps is not None:
            v.on_gps(sample.gps)
        try:
            meas = sample.measurement  # its time is the sample's (t_us·1e-6 from the wire; the runner's in-process)
            step = v.tick(sample.time_usec * 1e-6 if meas is None else meas.t_s, meas,
                          gcs_link_alive=gcs is not None and gcs.gcs_alive())
        except Exception as exc:  # a bug in the vehicle logic must not cost the plant its reply: hold, count
            self.vehicle_errors += 1
            if self.vehicle_errors == 1:
                self._log(f"warning: vehicle tick failed ({exc!r}); holding the last command (counted as "
                          f"'vehicle_errors'; further ones silently)")
            self._pending = TickRecord(sample.time_usec, self._last_act.armed, False, None, sample.measurement, None)
            return self._last_act
        self._last_tick_s = self._clock()
        armed = step.armed
        self._note_disarm(armed)
        sp = step.setpoint
        c = v.commander
        self._pending = TickRecord(sample.time_usec, armed, step.valid,
                                   sp.reference if sp is not None else None, meas, step.command,
                                   sp.mode if sp is not None else None,
                                   v.wind.wind_ned_mps if c.nav.in_air else None)
        self._last_act = Actuation(step.motor_speeds_rad_s, armed)
        if self.scenario is not None and not self.done:
            flown = c.scenario_time_s  # seconds of the scenario flown, at this tick
            if c.scenario_finished or (flown is not None and flown + self._period_s >= self.scenario.duration_s - 1e-9):
                self.done = True
        return self._last_act

    def hil_replied(self, sample: HilSample, recv_ns: int = 0, computed_ns: int = 0, reply_ns: int = 0) -> None:
        self.vehicle.after_tick()
        self._forward_events()
        rec, self._pending = self._pending, None
        if rec is None:
            return
        rec.recv_ns, rec.computed_ns, rec.reply_ns = recv_ns, computed_ns, reply_ns
        for listener in self.listeners:
            listener(rec)

    def hil_held(self, run_ticks: int, total_ticks: int) -> None:
        """The real-time plant flew our command held for ``run_ticks`` ticks in a row (our replies came late): the
        loop cannot keep up, so the commander's overload failsafe lands the vehicle (docs/commander.md)."""
        self.vehicle.commander.loop_overload(run_ticks)

    def hil_reset(self) -> None:
        """The plant restarted its flight: a new vehicle (disarmed, fresh commander and estimate; the mission and
        a scripted scenario start over), as ArduPilot's physics reset."""
        self.resets += 1
        self._earlier_crashes += self.vehicle.failure_detector.crashes
        self.vehicle = self._new_vehicle()
        self._last_act = Actuation(_MOTORS_OFF, False)
        self._was_armed = False
        self.done = False

    def _forward_events(self) -> None:
        """The vehicle's messages of the tick: to the process log (as PX4's console) and the ground stations."""
        events, reached = self.vehicle.drain_events() if self.vehicle.has_events else ((), ())
        for ev in events:
            if ev.severity <= self._log_severity:
                self._log(f"[{_SEVERITY.get(ev.severity, ev.severity)}] {ev.text}")
        if self.gcs is not None:
            self.gcs.after_tick(events, reached)

    def _note_disarm(self, armed: bool) -> None:
        if self._was_armed and not armed:
            self.motor_stops += 1
        self._was_armed = armed

    # --- status for telemetry --------------------------------------------------------------------------
    def status(self) -> dict:
        """Mode, arming, landed state, mission progress, failsafe: the keyword arguments of
        ``autopilot.telemetry.schema.status`` (for telemetry consumers such as the Zenoh bridge)."""
        v = self.vehicle
        sp = v.setpoint
        if sp is None:
            return {"mode": "HOLD", "armed": False}
        fs = v.commander.failsafe
        failsafe = ("sensors_lost" if fs.sensors_lost else "control_lost" if fs.control_lost
                    else "gcs_lost" if fs.gcs_lost else "battery" if fs.battery_level else None)
        return {"mode": sp.mode.name, "armed": bool(sp.armed), "landed_state": _LANDED_NAMES.get(sp.landed_state),
                "mission_current": int(v.commander.mission.current), "mission_count": len(v.commander.mission),
                "failsafe": failsafe}

    # --- service interface: the plant is gone → the commander keeps running on the wall clock ------------
    def handle(self, msg: Any, peer: Any, now_s: float) -> None:
        pass

    def poll(self, now_s: float) -> None:
        last = self._last_tick_s
        if last is None or self.vehicle.t_s is None:
            return
        elapsed = now_s - last
        if elapsed >= self.config.hil.plant_timeout_s:  # (wall clock: a paused plant's vehicle does not move)
            step = self.vehicle.tick_without_sensors(elapsed, gcs_link_alive=self._gcs_alive())
            self._last_tick_s = now_s
            self.blind_ticks += 1
            self._note_disarm(step.armed)
            self.vehicle.after_tick()
            self._forward_events()


__all__ = ["VehicleCore", "TickRecord", "stderr_log"]
