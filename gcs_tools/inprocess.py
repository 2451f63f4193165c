"""Plant and vehicle in one process, no sockets: fast research runs, and the ground truth the two-process
MAVLink path must match.

The vehicle is the autopilot's own :class:`autopilot.core.VehicleCore` — commander, Offboard mode flying the
scenario, controller, failsafes, landed detection — called exactly as the HIL link calls it, only with the
plant's measurement handed over directly instead of through MAVLink. One tick (10 ms at 100 Hz): sample the
sensors at t_k → ``core.hil_tick`` → the plant integrates [t_k, t_k+1] with the motor speeds held (4 RK4 steps
at 400 Hz) → ``core.hil_replied`` (battery, wind estimate, the tick record). The rows kept are those the two
processes log, built from the same log layouts (:data:`autopilot.flightlog.AUTOPILOT_LOG`,
:data:`sitl_plant.flightlog.PLANT_LOG`), so the record, metrics and plots come from one code path
(:mod:`gcs_tools.flightlogs`) whichever runner flew.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

from autopilot.config import AutopilotConfig
from autopilot.control.types import Measurement
from autopilot.core import TickRecord, VehicleCore
from autopilot.flightlog import AUTOPILOT_LOG
from autopilot.guidance.scenarios import PAPER_DURATION_S
from autopilot.mavlink.hil import HilSample
from autopilot.vehicle.navigator.base import WARNING
from autopilot.vehicle.vehicle import GpsFix
from gcs_tools.flightlogs import merge_tables, record_columns, record_from_logs
from gcs_tools.metrics import FlightRecord
from sitl_plant.config import PlantConfig
from sitl_plant.flightlog import PLANT_LOG, PlantTick
from sitl_plant.plant import Plant


@dataclass
class InProcessResult:
    record: FlightRecord
    wall_time_s: float
    sim_time_s: float
    core: VehicleCore  # the vehicle as it ended (commander state, counters)


def gps_fix(meas, t_s: float) -> GpsFix:
    """The plant's new GPS solution as the vehicle gets it (what HIL_GPS carries over MAVLink)."""
    vn, ve, vd = (float(v) for v in meas.gps_velocity_ned_mps)
    speed = math.hypot(vn, ve)
    return GpsFix(t_s=t_s, lat_deg=float(meas.gps_lat_deg), lon_deg=float(meas.gps_lon_deg),
                  alt_amsl_m=float(meas.gps_alt_m), fix_type=3, satellites=10, eph_m=1.0, epv_m=1.0,
                  velocity_ned_mps=(vn, ve, vd), ground_speed_mps=speed,
                  course_deg=math.degrees(math.atan2(ve, vn)) % 360.0)


class InProcessFlight:
    """A plant and a vehicle core stepped together, one control tick per :meth:`tick` (no sockets).

    ``config`` is the autopilot's (its ``run.scenario`` flies as over MAVLink); ``keep_ticks`` keeps each tick's
    records for :meth:`record` (the plant's items and the core's TickRecords).
    """

    def __init__(self, plant_config: PlantConfig, config: AutopilotConfig, *, trajectory=None,
                 keep_ticks: bool = True, core: VehicleCore | None = None):
        self.rate_hz = plant_config.sim.control_rate_hz
        if abs(self.rate_hz - config.controller.rate_hz) > 1e-9:
            raise ValueError(f"controller.rate_hz ({config.controller.rate_hz:g}) must equal the plant's "
                             f"sim.control_rate_hz ({self.rate_hz:g})")
        self.plant = Plant(plant_config)
        self.core = core if core is not None else VehicleCore(config, trajectory=trajectory,
                                                              log_severity=WARNING)  # failsafes, not chatter
        self.ticks: list[TickRecord] = []
        self.plant_ticks: list[PlantTick] = []  # the plant log's items
        if keep_ticks:
            self.core.listeners.append(self.ticks.append)
        self.keep_ticks = keep_ticks
        self.k = 0
        self._dt = 1.0 / self.rate_hz

    def tick(self, sensors_ok: bool = True) -> None:
        """Sample the sensors at t_k, fly the vehicle's tick, integrate the plant over [t_k, t_k+1].

        ``sensors_ok`` False: the tick's sample is lost (the vehicle gets none, as when the HIL link rejects one) —
        sensor dropouts for fault studies."""
        k, plant = self.k, self.plant
        t_us = int(round(k * 1e6 / self.rate_hz))
        t = k * self._dt
        truth = plant.truth
        meas = plant.measure()
        measurement = Measurement(t_s=t, position_ned_m=meas.position_ned_m, euler_rad=meas.euler_rad,
                                  gyro_rad_s=meas.gyro_rad_s, accel_mps2=meas.accel_mps2) if sensors_ok else None
        sample = HilSample(t_us, measurement, None, gps_fix(meas, t) if meas.gps_new_fix and sensors_ok else None)
        act = self.core.hil_tick(sample)
        cmd = act.motor_speeds_rad_s if act.armed else (0.0, 0.0, 0.0, 0.0)
        stepped = plant.step(cmd)
        self.core.hil_replied(sample)
        if self.keep_ticks:
            self.plant_ticks.append(PlantTick(t_us, truth, stepped, cmd, act.armed, False, meas))
        self.k = k + 1

    def restart_plant(self) -> None:
        """The plant starts its flight over (t = 0, on the ground), as a restarted plant process marks it: the vehicle
        core builds a new vehicle (HilLink.hil_reset's path)."""
        self.plant.reset()
        self.k = 0
        self.core.hil_reset()

    def record(self) -> FlightRecord:
        """The flight so far as the metrics and plots read it (the same columns the two processes log)."""
        return record_from_logs(merge_tables([
            ("plant", PLANT_LOG.table(self.plant_ticks, ("t_us", *record_columns("plant")))),
            ("autopilot", AUTOPILOT_LOG.table(self.ticks, ("t_us", *record_columns("autopilot")))),
        ]))


def fly_inprocess(plant_config: PlantConfig, autopilot_config: AutopilotConfig,
                  duration_s: float = PAPER_DURATION_S, trajectory=None, progress=None,
                  scenario: str = "paper") -> InProcessResult:
    """Fly ``scenario`` (default: the paper's, eq 78; ``trajectory`` replaces its PaperTrajectory) for
    ``duration_s`` and return the per-tick record.

    ``progress``, if given, is called as ``progress(k, n)`` every 100 ticks.
    """
    n = int(round(duration_s * plant_config.sim.control_rate_hz))
    config = dataclasses.replace(autopilot_config, run=dataclasses.replace(
        autopilot_config.run, scenario=scenario, duration_s=max(duration_s, autopilot_config.run.duration_s)))
    flight = InProcessFlight(plant_config, config, trajectory=trajectory)
    wall0 = time.perf_counter()
    for k in range(n):
        flight.tick()
        if progress is not None and k % 100 == 0:
            progress(k, n)
    record = flight.record()
    wall = time.perf_counter() - wall0
    return InProcessResult(record=record, wall_time_s=wall, sim_time_s=n / flight.rate_hz, core=flight.core)


__all__ = ["fly_inprocess", "InProcessFlight", "InProcessResult", "gps_fix", "PAPER_DURATION_S"]
