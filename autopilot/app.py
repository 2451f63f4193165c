"""The autopilot process: sockets, logs and the event loop around the one vehicle core.

Pieces (each small, each replaceable):

- :class:`autopilot.core.VehicleCore` — the vehicle (commander, flight modes, controller) flown once per HIL
  tick; the same core flies in-process (gcs_tools.inprocess). A scripted scenario (``--scenario paper``) is a
  reference source it flies in Offboard; the loop ends after the scenario's last tick.
- :class:`autopilot.mavlink.hil.HilLink` — the plant link: samples in, one HIL_ACTUATOR_CONTROLS per sample out.
- :class:`autopilot.mavlink.gcs.GroundStationLink` — ground stations (parameters, missions, commands, telemetry).
- :class:`autopilot.mavlink.router.Router` — routes decoded messages by type to services (``handles``/``handle``/
  ``poll``), one per socket.
- :class:`AutopilotApp` — builds them from the config and runs the loop: it blocks in ``poll()`` until a datagram
  arrives or the next service deadline (HEARTBEAT, telemetry), never spins; the HIL socket is always served first.
"""

from __future__ import annotations

import os
import select
import time
from pathlib import Path
from typing import Any, Callable

from autopilot.config import AutopilotConfig
from autopilot.core import VehicleCore, stderr_log
from autopilot.flightlog import FlightLog
from autopilot.mavlink.hil import HIL_SENSOR, HilLink
from autopilot.mavlink.router import Router
from autopilot.mavlink.service import COMPONENT_ID, SYSTEM_ID  # the defaults; config.gcs.system_id flies
from autopilot.timing import TickTimer
from autopilot.vehicle.vehicle import Vehicle
from sitl_common.mavlink_wire import DatagramDecoder, FrameEncoder, MavlinkSocket, Peer, TlogWriter, resolve_ipv4
from sitl_common.logfile import write_json
from sitl_common.tickloop import IdleCollector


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
            from autopilot.mavlink.params import ParamStore, param_table

            self.store = ParamStore(config, config.gcs.param_file or None, table=param_table(config.gcs.profile),
                                    warn=lambda text: log(f"warning: parameters: {text}"))
            config = self.store.config
        self.config = config
        hil = config.hil
        self.plant: Peer = resolve_ipv4(hil.plant_host, hil.plant_port)
        log_dir = Path(config.log.dir) if config.log.dir else None
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        self.log_dir = log_dir
        self.tlog = TlogWriter(log_dir / "autopilot.tlog", emit=log) if log_dir is not None and config.log.tlog \
            else None
        self.decoder = DatagramDecoder(self._on_drop)
        self.hil_socket = MavlinkSocket((hil.bind_host, hil.bind_port),
                                        FrameEncoder(config.gcs.system_id, COMPONENT_ID), self.decoder, self.tlog)
        self.timer = TickTimer(1.0 / config.controller.rate_hz)
        self.gc = IdleCollector()
        first = [controller]  # an injected controller flies the first vehicle; later ones are built

        def make_vehicle(mission) -> Vehicle:  # at start and after a physics reset, from the current parameters
            return Vehicle(self.store.config if self.store is not None else config, first.pop() if first else None,
                           mission=mission)

        self.core = VehicleCore(config, make_vehicle, log=log)
        self.flight_log = FlightLog(log_dir / "autopilot.csv", config.log.flush_rows, emit=log) if log_dir else None
        if self.flight_log is not None:
            self.core.listeners.append(self.flight_log.log_tick)
        self.link = HilLink(hil, self.plant, config.vehicle.omega_max_rad_s, self.core, self._send_hil_frame,
                            log, timer=self.timer, encoder=self.hil_socket.encoder)
        self.hil_router = Router(log)
        self.hil_router.add(self.link)
        #: (socket, router) pairs served by the loop, the HIL socket first; the GCS link adds its own pair.
        self.endpoints: list[tuple[Any, Router]] = [(self.hil_socket, self.hil_router)]
        self.gcs = None
        self.gcs_tlog = TlogWriter(log_dir / "gcs.tlog", emit=log) if log_dir is not None and config.log.tlog \
            and config.gcs.enabled else None  # the ground-station side, apart from the HIL traffic
        if config.gcs.enabled:
            from autopilot.mavlink.gcs import GroundStationLink

            self.gcs_router = Router(log)
            self.gcs = GroundStationLink(config, self.gcs_router, lambda: self.core.vehicle, store=self.store,
                                         mission=self.core.mission, tlog=self.gcs_tlog, log=log,
                                         status=self._loop_status)
            self.endpoints.append((self.gcs.link, self.gcs_router))
        self.core.gcs = self.gcs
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
                if self.core.done:  # the scripted scenario flew its last tick (its reply is out)
                    self._running = False
        finally:
            collector.stop()

    def summary(self) -> dict:
        out = self._hil_summary()
        if self.gcs is not None:
            g = self.gcs
            out["gcs"] = {**g.link.stats(), "unrouted": dict(self.gcs_router.unrouted),
                          "service_errors": self.gcs_router.service_errors, "params": dict(g.params.counters),
                          "param_file": g.store.file.stats() if g.store.file is not None else None,
                          "missions": dict(g.missions.counters), "commands": dict(g.commands.counters),
                          "telemetry": dict(g.telemetry.counters)}
        v = self.core.vehicle
        out["vehicle"] = {"resets": self.core.resets, "blind_ticks": self.core.blind_ticks,
                          "vehicle_errors": self.core.vehicle_errors, "scenario_done": self.core.done,
                          "controller_rebuilds": v.rebuilds, "battery_remaining": v.battery.state.remaining,
                          "armed": bool(v.setpoint.armed) if v.setpoint is not None else False,
                          "mode": v.commander.mode.name}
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
            self.timer.write_csv(self.log_dir / "autopilot_timing.csv", emit=self._log)
            write_json(self.log_dir / "autopilot_summary.json", summary, emit=self._log)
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


__all__ = ["AutopilotApp", "SYSTEM_ID", "COMPONENT_ID"]
