"""Plant and controller in one process, no sockets: fast research runs, and the ground truth
the two-process MAVLink path must match.

One tick (10 ms at 100 Hz): sample the sensors at t_k → controller → plant integrates
[t_k, t_k+1] with the motor speeds held (4 RK4 steps at 400 Hz by default).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from itertools import chain
from operator import attrgetter

import numpy as np

from autopilot.config import AutopilotConfig
from autopilot.control.controllers import make_controller
from autopilot.control.types import Measurement
from autopilot.guidance.trajectory import PaperTrajectory
from gcs_tools.metrics import FlightRecord
from sitl_plant.config import PlantConfig
from sitl_plant.plant import Plant

PAPER_DURATION_S = 60.0


@dataclass
class InProcessResult:
    record: FlightRecord
    wall_time_s: float
    sim_time_s: float


def fly_inprocess(plant_config: PlantConfig, autopilot_config: AutopilotConfig,
                  duration_s: float = PAPER_DURATION_S, trajectory=None, progress=None) -> InProcessResult:
    """Fly ``trajectory`` (default: eq 78) for ``duration_s`` and return the per-tick record.

    ``progress``, if given, is called as ``progress(k, n)`` every 100 ticks.
    """
    rate_hz = plant_config.sim.control_rate_hz
    if abs(rate_hz - autopilot_config.controller.rate_hz) > 1e-9:
        raise ValueError(f"controller.rate_hz ({autopilot_config.controller.rate_hz:g}) must equal the plant's "
                         f"sim.control_rate_hz ({rate_hz:g})")
    dt = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz))
    plant = Plant(plant_config)
    controller = make_controller(autopilot_config.controller.name, autopilot_config)
    trajectory = trajectory or PaperTrajectory()

    t_s = np.arange(n) * dt
    before, measured, refs, cmds, after = [], [], [], [], []  # per-tick objects; arrays are built after the loop
    wall0 = time.perf_counter()
    for k in range(n):
        t = k * dt
        meas = plant.measure()
        ref = trajectory.sample(t)
        cmd = controller.update(t, Measurement(t_s=t, position_ned_m=meas.position_ned_m, euler_rad=meas.euler_rad,
                                               gyro_rad_s=meas.gyro_rad_s, accel_mps2=meas.accel_mps2), ref)
        before.append(plant.truth)
        after.append(plant.step(cmd.motor_speeds_rad_s))
        measured.append(meas)
        refs.append(ref)
        cmds.append(cmd)
        if progress is not None and k % 100 == 0:
            progress(k, n)
    record = _record(t_s, before, measured, refs, cmds, after)
    wall = time.perf_counter() - wall0
    return InProcessResult(record=record, wall_time_s=wall, sim_time_s=n * dt)


def _record(t_s, before, measured, refs, cmds, after) -> FlightRecord:
    """Row k: truth and measurement at t_k, the command computed from them, the mean acceleration over the tick."""
    def rows(items, attr):
        """(N, width) array (or (N,) for a scalar) of one field of N per-tick objects of plain floats."""
        get = attrgetter(attr)
        first = get(items[0])
        if isinstance(first, (int, float)):
            return np.fromiter(map(get, items), float, len(items))
        width = len(first)
        return np.fromiter(chain.from_iterable(map(get, items)), float, len(items) * width).reshape(-1, width)

    diags = [c.diagnostics for c in cmds]
    nominal = rows(diags, "nominal_input")
    z1, z3 = rows(diags, "z1"), rows(diags, "z3")
    ref_yaw = rows(refs, "yaw_rad")
    return FlightRecord(
        t_s=t_s, position_true=rows(before, "position_ned_m"), position_ref=rows(refs, "position_ned_m"),
        position_est=z1[:, :3], position_meas=rows(measured, "position_ned_m"),
        disturbance_true=rows(after, "mean_acceleration_ned_mps2") - nominal[:, :3], disturbance_est=z3[:, :3],
        thrust_n=rows(cmds, "thrust_n"), torque_nm=rows(cmds, "torque_nm"), euler_true=rows(before, "euler_rad"),
        euler_est=z1[:, 3:],
        euler_ref=np.column_stack([rows(diags, "desired_roll_rad"), rows(diags, "desired_pitch_rad"), ref_yaw]),
        gain_k1=rows(diags, "gain_k1"), sigma=rows(diags, "sigma"), motor_speeds_rad_s=rows(cmds, "motor_speeds_rad_s"),
        wind_ned_mps=rows(before, "wind_ned_mps"))
