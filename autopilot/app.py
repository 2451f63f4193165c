"""The autopilot process: one event loop, a message router per socket, and the 100 Hz flight core.

Pieces (each small, each replaceable):

- :class:`Scenario` — what the vehicle flies on its own: :class:`IdleScenario` (disarmed) or
  :class:`PaperScenario` (arms at the first sensor sample and flies eq 78 with reference time
  ``t = sensor time − first sensor time``).
- :class:`FlightCore` — the HIL client: measurement → controller → motor speeds, once per tick; rejected
  samples hold the last command for ``hil.measurement_hold_s`` of plant time, then stop the motors;
  post-reply it hands a :class:`TickRecord` to its listeners (the flight log is one; telemetry can be another).
- :class:`Router` — routes decoded messages by type to services (``handles``/``handle``/``poll``).
- :class:`VehicleCore` — the HIL client of a vehicle flown from ground stations (scenario ``none``):
  :class:`autopilot.vehicle.vehicle.Vehicle` (commander, controller, battery) per tick, the GCS link's
  events and progress after the reply, a new vehicle on a physics reset, the commander kept running on the
  wall clock while the plant is gone.
- :class:`AutopilotApp` — sockets, tlog, logs and the loop: it blocks in ``poll()`` until a datagram
  arrives or the next service deadline (HEARTBEAT, telemetry), never spins. The GCS link
  (:class:`autopilot.mavlink.gcs.GroundStationLink`, docs/gcs-telemetry.md) is one more endpoint; the HIL
  socket is always served first.
"""

from __future__ import annotations

import json
import math
import os
import select
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

from autopilot.config import AutopilotConfig
from autopilot.control.types import Command, Measurement, Reference
from autopilot.flightlog import FlightLog
from autopilot.mavlink.hil import HIL_SENSOR, Actuation, HilLink, HilSample
from sitl_common.mavlink_wire import (DatagramDecoder, FrameEncoder, Layout, MavlinkSocket, Peer, TlogWriter,
                                      resolve_ipv4)
from autopilot.timing import TickTimer
from sitl_common.tickloop import IdleCollector

SYSTEM_ID = 1
COMPONENT_ID = 1
_MOTORS_OFF = (0.0, 0.0, 0.0, 0.0)


def stderr_log(text: str) -> None:
    print(f"autopilot: {text}", file=sys.stderr, flush=True)


# --- scenarios ------------------------------------------------------------------------------------------------
class Scenario(Protocol):
    armed: bool

    def reference(self, t_us: int) -> Reference | None: ...

    def reset(self) -> None: ...


class IdleScenario:
    """No scenario: disarmed, no reference (arming comes from a ground station)."""

    armed = False

    def reference(self, t_us: int) -> Reference | None:
        return None

    def reset(self) -> None:
        pass


class PaperScenario:
    """Eq 78 from the first sensor sample on: armed, reference time = sensor time − first sensor time."""

    armed = True

    def __init__(self) -> None:
        from autopilot.guidance.trajectory import PaperTrajectory

        self.trajectory = PaperTrajectory()
        self.t0_us: int | None = None

    def reference(self, t_us: int) -> Reference:
        if self.t0_us is None:
            self.t0_us = t_us
        return self.trajectory.sample((t_us - self.t0_us) * 1e-6)

    def reset(self) -> None:
        self.t0_us = None


def make_scenario(name: str) -> Scenario:
    if name == "paper":
        return PaperScenario()
    return IdleScenario()


# --- the flight core --------------------------------------------------------------------------------------------
@dataclass
class TickRecord:
    """Everything about one tick, handed to listeners after the reply went out."""

    t_us: int
    armed: bool
    valid: bool
    reference: Reference | None
    measurement: Measurement | None
    command: Command | None
    recv_ns: int = 0
    computed_ns: int = 0
    reply_ns: int = 0


def _deliver(core: Any, recv_ns: int, computed_ns: int, reply_ns: int) -> None:
    """Hand a core's pending TickRecord, stamped with the tick's times, to its listeners (logs, telemetry)."""
    rec, core._pending = core._pending, None
    if rec is None:
        return
    rec.recv_ns, rec.computed_ns, rec.reply_ns = recv_ns, computed_ns, reply_ns
    for listener in core.listeners:
        listener(rec)


class FlightCore:
    """The HIL client (:class:`autopilot.mavlink.hil.HilClient`): one control step per tick."""

    def __init__(self, config: AutopilotConfig, controller: Any, scenario: Scenario,
                 log: Callable[[str], None] = stderr_log) -> None:
        self.config = config
        self.controller = controller
        self.scenario = scenario
        self._log = log
        self.hold_us = int(round(config.hil.measurement_hold_s * 1e6))
        self.listeners: list[Callable[[TickRecord], None]] = []
        self.controller_errors = 0
        self.motor_stops = 0
        self._last_good: Actuation | None = None
        self._hold_start_us: int | None = None
        self._stopped = False
        self._pending: TickRecord | None = None

    def hil_tick(self, sample: HilSample) -> Actuation:
        t_us, meas = sample.time_usec, sample.measurement
        ref = self.scenario.reference(t_us)
        if meas is None:
            return self._hold(t_us, ref)
        if not self.scenario.armed:
            self._last_good = None
            self._pending = TickRecord(t_us, False, True, ref, meas, None)
            return Actuation(_MOTORS_OFF, False)
        try:
            cmd = self.controller.update(meas.t_s, meas, ref)
            speeds = list(cmd.motor_speeds_rad_s)
            if not all(map(math.isfinite, speeds)):
                raise ValueError(f"non-finite motor speeds {speeds}")
        except Exception as exc:  # a controller fault must never crash the loop or reach the motors
            self.controller_errors += 1
            if self.controller_errors == 1:
                self._log(f"warning: controller step failed ({exc}); holding the last command "
                          f"(counted as 'controller_error'; further ones silently)")
            return self._hold(t_us, ref)
        if self._hold_start_us is not None:
            self._log(f"valid samples again at t = {t_us / 1e6:.3f} s; control resumed")
        self._hold_start_us = None
        self._stopped = False
        act = Actuation(speeds, True)
        self._last_good = act
        self._pending = TickRecord(t_us, True, True, ref, meas, cmd)
        return act

    def _hold(self, t_us: int, ref: Reference | None) -> Actuation:
        """A rejected sample: hold the last good command for ``measurement_hold_s``, then stop the motors."""
        if self._hold_start_us is None:
            self._hold_start_us = t_us
        if self._last_good is not None and t_us - self._hold_start_us < self.hold_us:
            act = self._last_good
        else:
            if self._last_good is not None and not self._stopped:
                self._stopped = True
                self.motor_stops += 1
                self._log(f"no valid measurement for {self.config.hil.measurement_hold_s:g} s: motors stopped "
                          f"(t = {t_us / 1e6:.3f} s); control resumes with valid samples")
            act = Actuation(_MOTORS_OFF, False)
        self._pending = TickRecord(t_us, act.armed, False, ref, None, None)
        return act

    def hil_replied(self, sample: HilSample, recv_ns: int, computed_ns: int, reply_ns: int) -> None:
        _deliver(self, recv_ns, computed_ns, reply_ns)

    def hil_reset(self) -> None:
        reset = getattr(self.controller, "reset", None)
        if reset is not None:
            reset()
        self.scenario.reset()
        self._last_good = None
        self._hold_start_us = None
        self._stopped = False


# --- the GCS-flown vehicle -------------------------------------------------------------------------------------
class VehicleCore:
    """The HIL client when ground stations fly the vehicle: one :class:`Vehicle` tick per HIL_SENSOR.

    ``make_vehicle()`` builds a vehicle from the current parameters (at start and after a physics reset);
    :attr:`gcs` (set by the app) gives GCS liveness, the mission and takes the events; :attr:`hil` (set by the
    app) the latest HIL_GPS. As a service (``handles`` empty, ``poll``) it keeps the commander running on the
    wall clock once the plant has been silent for ``failsafe.sensor_timeout_s`` (failsafe, auto-disarm).
    """

    handles = frozenset()

    def __init__(self, config: AutopilotConfig, make_vehicle: Callable[[], Any],
                 log: Callable[[str], None] = stderr_log) -> None:
        from autopilot.vehicle.commander import Output  # here: scripted flights never load the commander

        self._closed_loop = Output.CLOSED_LOOP
        self.config = config
        self._make_vehicle = make_vehicle
        self._log = log
        self.vehicle = make_vehicle()
        self.gcs: Any = None
        self.hil: Any = None
        self.listeners: list[Callable[[TickRecord], None]] = []
        self.motor_stops = 0
        self.resets = 0
        self.blind_ticks = 0
        self.vehicle_errors = 0
        self._last_act = Actuation(_MOTORS_OFF, False)
        self._gps_msg: Any = None
        self._pending: TickRecord | None = None
        self._last_tick_s: float | None = None  # wall clock of the last HIL tick (or blind tick)
        self._clock = time.monotonic
        self._was_armed = False

    @property
    def controller_errors(self) -> int:
        return self.vehicle.controller_errors

    def _gcs_alive(self) -> bool:
        return self.gcs is not None and self.gcs.gcs_alive()

    def _mission(self):
        return self.gcs.missions.mission if self.gcs is not None else ()

    def hil_tick(self, sample: HilSample) -> Actuation:
        v = self.vehicle
        t_s = sample.time_usec * 1e-6
        gps = getattr(self.hil, "gps", None)
        if gps is not None and gps is not self._gps_msg:
            self._gps_msg = gps
            from autopilot.mavlink.telemetry import gps_fix_from_hil_gps

            v.on_gps(gps_fix_from_hil_gps(gps, v.t_s if v.t_s is not None else t_s))
        try:
            step = v.tick(t_s, sample.measurement, gcs_link_alive=self._gcs_alive(), mission=self._mission())
        except Exception as exc:  # a bug in the vehicle logic must not cost the plant its reply: hold, count
            self.vehicle_errors += 1
            if self.vehicle_errors == 1:
                self._log(f"warning: vehicle tick failed ({exc!r}); holding the last command (counted as "
                          f"'vehicle_errors'; further ones silently)")
            self._pending = TickRecord(sample.time_usec, self._last_act.armed, False, None, sample.measurement, None)
            return self._last_act
        self._last_tick_s = self._clock()
        self._note_disarm(step.armed)
        sp = step.setpoint
        cmd = step.command
        if cmd is not None and (sp is None or sp.output is not self._closed_loop):  # log what was sent
            cmd = Command(np.asarray(step.motor_speeds_rad_s, float), v.thrust_n, np.zeros(3), cmd.diagnostics)
        self._pending = TickRecord(sample.time_usec, step.armed, sample.measurement is not None,
                                   sp.reference if sp is not None else None, sample.measurement, cmd)
        self._last_act = Actuation(step.motor_speeds_rad_s, step.armed)
        return self._last_act

    def _note_disarm(self, armed: bool) -> None:
        if self._was_armed and not armed:
            self.motor_stops += 1
        self._was_armed = armed

    def hil_replied(self, sample: HilSample, recv_ns: int, computed_ns: int, reply_ns: int) -> None:
        self.vehicle.after_tick()
        if self.gcs is not None:
            self.gcs.after_tick()
        _deliver(self, recv_ns, computed_ns, reply_ns)

    def hil_reset(self) -> None:
        self.resets += 1
        self.vehicle = self._make_vehicle()  # disarmed, new commander and estimate (ArduPilot's physics reset)
        self._last_act = Actuation(_MOTORS_OFF, False)
        self._gps_msg = None
        self._was_armed = False

    def status(self) -> dict:
        """Mode, arming, landed state, mission progress, failsafe: the keyword arguments of
        ``autopilot.telemetry.schema.status`` (for telemetry consumers such as the Zenoh bridge)."""
        v = self.vehicle
        sp = v.setpoint
        if sp is None:
            return {"mode": "HOLD", "armed": False}
        fs = v.commander.failsafe
        failsafe = ("sensors_lost" if fs.sensors_lost else "gcs_lost" if fs.gcs_lost
                    else "battery" if fs.battery_level else None)
        landed = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}.get(sp.landed_state)
        return {"mode": sp.mode.name, "armed": bool(sp.armed), "landed_state": landed,
                "mission_current": int(sp.mission.current_seq), "mission_count": int(sp.mission.total),
                "failsafe": failsafe}

    # service interface: the plant is gone → the commander keeps running on the wall clock
    def handle(self, msg: Any, peer: Peer, now_s: float) -> None:
        pass

    def poll(self, now_s: float) -> None:
        last = self._last_tick_s
        if last is None or self.vehicle.t_s is None:
            return
        elapsed = now_s - last
        if elapsed >= self.config.failsafe.sensor_timeout_s:
            step = self.vehicle.tick_without_sensors(elapsed, gcs_link_alive=self._gcs_alive(),
                                                     mission=self._mission())
            self._last_tick_s = now_s
            self.blind_ticks += 1
            self._note_disarm(step.armed)
            self.vehicle.after_tick()
            if self.gcs is not None:
                self.gcs.after_tick()


# --- routing ------------------------------------------------------------------------------------------------------
class Router:
    """Message type → service. Service exceptions are counted and logged once per service, never raised."""

    def __init__(self, log: Callable[[str], None] = stderr_log) -> None:
        self._routes: dict[str, Any] = {}
        self.services: list[Any] = []
        self.unrouted: dict[str, int] = {}
        self.service_errors = 0
        self._log = log
        self._failed: set[int] = set()

    def add(self, service: Any) -> Any:
        for name in service.handles:
            self._routes[name] = service
        self.services.append(service)
        return service

    def dispatch(self, msg: Any, peer: Peer, now_s: float) -> None:
        name = msg.get_type()
        service = self._routes.get(name)
        if service is None:
            self.unrouted[name] = self.unrouted.get(name, 0) + 1
            return
        self._guard(service, service.handle, msg, peer, now_s)

    def dispatch_frame(self, lay: Layout, frame: bytes, peer: Peer, now_s: float) -> None:
        """A CRC-checked frame: to its service's ``handle_frame`` if it has one (no message object is
        built), else as a message object to ``handle``."""
        service = self._routes.get(lay.name)
        handle_frame = getattr(service, "handle_frame", None)
        if handle_frame is None:
            self.dispatch(lay.message(frame), peer, now_s)
        else:
            self._guard(service, handle_frame, lay, frame, peer, now_s)

    def poll(self, now_s: float) -> None:
        for service in self.services:
            self._guard(service, service.poll, now_s)

    def _guard(self, service: Any, fn: Callable, *args) -> None:
        try:
            fn(*args)
        except Exception as exc:
            self.service_errors += 1
            if id(service) not in self._failed:
                self._failed.add(id(service))
                self._log(f"warning: {type(service).__name__} failed on input ({exc!r}); dropped and counted")


# --- the process -------------------------------------------------------------------------------------------------
class AutopilotApp:
    """Builds the HIL socket, link, core and logs from the config; :meth:`run` until :meth:`stop`."""

    def __init__(self, config: AutopilotConfig, controller: Any = None, log: Callable[[str], None] = stderr_log):
        self._log = log
        self._running = False
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self.store = None
        if config.gcs.enabled:  # saved parameters apply on top of defaults < TOML < environment < flags
            from autopilot.mavlink.params import ParamStore

            self.store = ParamStore(config, config.gcs.param_file or None)
            for warning in self.store.warnings:
                log(f"warning: parameters: {warning}")
            config = self.store.config
        self.config = config
        hil = config.hil
        gcs_flown = config.run.scenario == "none" and config.gcs.enabled
        if controller is None and not gcs_flown:
            from autopilot.control.controllers import make_controller

            controller = make_controller(config.controller.name, config)
        self.controller = controller
        self.plant: Peer = resolve_ipv4(hil.plant_host, hil.plant_port)
        log_dir = Path(config.log.dir) if config.log.dir else None
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        self.log_dir = log_dir
        self.tlog = TlogWriter(log_dir / "autopilot.tlog") if log_dir is not None and config.log.tlog else None
        self.decoder = DatagramDecoder(self._on_drop)
        self.hil_socket = MavlinkSocket((hil.bind_host, hil.bind_port), FrameEncoder(SYSTEM_ID, COMPONENT_ID),
                                        self.decoder, self.tlog)
        self.timer = TickTimer(1.0 / config.controller.rate_hz)
        self.gc = IdleCollector()
        if gcs_flown:
            from autopilot.vehicle.vehicle import Vehicle

            first = [controller]  # an injected controller flies the first vehicle; later ones are built

            def make_vehicle() -> Any:
                return Vehicle(self.store.config, first.pop() if first else None)

            self.core: Any = VehicleCore(config, make_vehicle, log)
        else:
            self.core = FlightCore(config, controller, make_scenario(config.run.scenario), log)
        self.flight_log = FlightLog(log_dir / "autopilot.csv", config.log.flush_rows) if log_dir else None
        if self.flight_log is not None:
            self.core.listeners.append(lambda r: self.flight_log.log_tick(r.t_us, r.armed, r.valid, r.reference,
                                                                          r.measurement, r.command))
        self.link = HilLink(hil, self.plant, config.vehicle.omega_max_rad_s, self.core, self._send_hil_frame,
                            log, timer=self.timer, encoder=self.hil_socket.encoder)
        self.hil_router = Router(log)
        self.hil_router.add(self.link)
        #: (socket, router) pairs served by the loop, the HIL socket first; the GCS link adds its own pair.
        self.endpoints: list[tuple[Any, Router]] = [(self.hil_socket, self.hil_router)]
        self.gcs = None
        self.gcs_tlog = TlogWriter(log_dir / "gcs.tlog") if log_dir is not None and config.log.tlog \
            and config.gcs.enabled else None  # the ground-station side, apart from the HIL traffic
        if config.gcs.enabled:
            from autopilot.mavlink.gcs import GroundStationLink

            self.gcs_router = Router(log)
            self.gcs = GroundStationLink(config, self.gcs_router,
                                         (lambda: self.core.vehicle) if gcs_flown else (lambda: None),
                                         store=self.store, tlog=self.gcs_tlog, log=log, status=self._loop_status)
            self.endpoints.append((self.gcs.link, self.gcs_router))
        if gcs_flown:
            self.core.gcs, self.core.hil = self.gcs, self.link
            self.hil_router.add(self.core)
        # Zenoh telemetry (docs/zenoh.md): a tick listener and the GCS link's outgoing messages feed a bounded
        # queue that a worker thread drains, so publishing never runs on the control path
        from autopilot.telemetry.zenoh_bridge import attach_telemetry

        self.telemetry = attach_telemetry(self)
        if self.telemetry is not None and self.gcs is not None:
            bridge = self.telemetry
            self.gcs.link.on_send = lambda msg: bridge.publish_mavlink(msg, getattr(msg, "time_boot_ms", 0) * 1e-3)

    @property
    def gcs_address(self) -> Peer | None:
        return self.gcs.link.address if self.gcs is not None else None

    def _loop_status(self) -> dict:
        """SYS_STATUS.load: mean compute time over the last second of ticks / the control period."""
        if not self.timer.ticks:
            return {"load": 0.0}
        mean_ms = self.timer.summary(self.timer.recent(int(self.config.controller.rate_hz)))["compute_ms"]["mean"]
        return {"load": mean_ms * 1e-3 / self.timer.period_s if mean_ms == mean_ms else 0.0}

    @property
    def hil_address(self) -> Peer:
        return self.hil_socket.address

    def _drain_wakeups(self) -> None:
        try:
            os.read(self._wake_r, 512)
        except OSError:
            pass

    def _send_hil_frame(self, frame: bytes, peer: Peer) -> None:
        self.hil_socket.send_frames((frame,), peer)

    def _on_drop(self, kind: str, detail: str) -> None:
        self._log(f"warning: dropped {kind} input on the HIL socket: {detail} (counted; further ones silently)")

    def stop(self, *_: Any) -> None:
        """End :meth:`run` (a signal handler, or any thread): the loop wakes at once through its wake-up pipe."""
        self._running = False
        try:
            os.write(self._wake_w, b"\0")
        except OSError:  # pipe full (a wake-up is pending anyway) or closed
            pass

    def wakeup_fd(self) -> int:
        """The write end of the loop's wake-up pipe, for ``signal.set_wakeup_fd``: a signal ends the
        blocking ``poll`` at once instead of at its next timeout."""
        return self._wake_w

    def run(self, max_wait_s: float = 0.25) -> None:
        """Serve every endpoint until :meth:`stop`: block until input or the next deadline, never spin."""
        poller = select.poll()
        by_fd = {}
        for sock, router in self.endpoints:
            poller.register(sock.fileno(), select.POLLIN)
            by_fd[sock.fileno()] = (sock, router)
        poller.register(self._wake_r, select.POLLIN)
        budget = self.config.hil.rx_budget
        hil_fd = self.hil_socket.fileno()
        monotonic = time.monotonic
        collector = self.gc
        collector.start()  # start-up objects frozen, automatic collection off: collected below, in idle time
        self._running = True
        try:
            while self._running:
                now = monotonic()
                for _, router in self.endpoints:
                    router.poll(now)
                deadline = self.link.next_deadline_s()
                if self.gcs is not None:
                    deadline = min(deadline, self.gcs.next_deadline_s())
                wait_s = min(max_wait_s, max(0.0, deadline - monotonic()))
                try:
                    events = poller.poll(wait_s * 1e3)
                except InterruptedError:
                    continue
                if events:
                    now = monotonic()
                    if len(events) > 1:  # the HIL socket first: ground traffic never delays a reply to the plant
                        events.sort(key=lambda e: e[0] != hil_fd)
                    for fd, _ in events:
                        if fd == self._wake_r:  # a signal or stop(): drained, the loop condition decides
                            self._drain_wakeups()
                            continue
                        sock, router = by_fd[fd]
                        if fd == hil_fd:  # frames, not message objects; a burst ends with the tick's HIL_SENSOR
                            for lay, frame, peer, _ in sock.receive_frames(budget, stop_on=HIL_SENSOR,
                                                                           defer_tlog=True):
                                router.dispatch_frame(lay, frame, peer, now)
                        else:
                            for msg, peer in sock.receive(budget):
                                router.dispatch(msg, peer, now)
                collector.idle()  # the reply (if any) is out: the plant steps while we collect
        finally:
            collector.stop()

    def summary(self) -> dict:
        out = self._hil_summary()
        if self.gcs is not None:
            g = self.gcs
            out["gcs"] = {**g.link.stats(), "unrouted": dict(self.gcs_router.unrouted),
                          "service_errors": self.gcs_router.service_errors, "params": dict(g.params.counters),
                          "missions": dict(g.missions.counters), "commands": dict(g.commands.counters),
                          "telemetry": dict(g.telemetry.counters)}
        if isinstance(self.core, VehicleCore):
            v = self.core.vehicle
            out["vehicle"] = {"resets": self.core.resets, "blind_ticks": self.core.blind_ticks,
                              "vehicle_errors": self.core.vehicle_errors,
                              "controller_rebuilds": v.rebuilds, "battery_remaining": v.battery.state.remaining,
                              "armed": bool(v.setpoint.armed) if v.setpoint is not None else False}
        return out

    def _hil_summary(self) -> dict:
        return {
            "hil_address": list(self.hil_address),
            "plant": list(self.plant),
            "controller": self.config.controller.name,
            "scenario": self.config.run.scenario,
            "seed": self.config.run.seed,
            "link": self.link.counters(),
            "drops": dict(self.decoder.drops),
            "frames": self.decoder.frames,
            "datagrams": self.hil_socket.datagrams,
            "send_errors": self.hil_socket.send_errors,
            "unrouted": dict(self.hil_router.unrouted),
            "service_errors": self.hil_router.service_errors,
            "controller_errors": self.core.controller_errors,
            "motor_stops": self.core.motor_stops,
            "timing": self.timer.summary(),
            "gc_collections": list(self.gc.collections),  # by generation, run in idle time
        }

    def close(self) -> dict:
        """Flush and close every log; return (and, with a log dir, write) the summary."""
        summary = self.summary()
        if self.flight_log is not None:
            self.flight_log.close()
        self.hil_socket.write_tlog()  # the received frames still waiting for the tlog
        for tlog in (self.tlog, self.gcs_tlog):
            if tlog is not None:
                tlog.close()
        if self.log_dir is not None:
            self.timer.write_csv(self.log_dir / "autopilot_timing.csv")
            (self.log_dir / "autopilot_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        self.hil_socket.close()
        if self.gcs is not None:
            self.gcs.close()  # flushes accepted parameters to the file
        if self.telemetry is not None:
            self.telemetry.close()  # the liveliness token goes with it
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        return summary


__all__ = ["AutopilotApp", "FlightCore", "VehicleCore", "Router", "TickRecord", "Scenario", "IdleScenario", "PaperScenario",
           "make_scenario", "stderr_log"]
