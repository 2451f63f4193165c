"""Print speed figures for the in-process flight, the controller step and the plant tick.

    python -m benchmarks.run [--only NAME ...] [--repeat N]

Ratios measured in one run are the figures to compare (the machine is shared and noisy).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from autopilot.config import load_config as load_autopilot_config
from autopilot.control.controllers import make_controller
from autopilot.control.types import Measurement
from autopilot.guidance.trajectory import PaperTrajectory
from benchmarks.lockstep import bench_lockstep, bench_realtime, use_bytecode_cache
from benchmarks.mainjob import bench_mainjob
from gcs_tools.inprocess import fly_inprocess
from sitl_plant.config import load_config as load_plant_config
from sitl_plant.plant import Plant


def bench_inprocess(repeat: int) -> None:
    walls = []
    for seed in range(repeat):
        res = fly_inprocess(load_plant_config(overrides={"sim": {"seed": seed}}), load_autopilot_config())
        walls.append(res.wall_time_s)
    best, med = min(walls), statistics.median(walls)
    print(f"inprocess paper flight (60 s sim): best {best:.3f} s, median {med:.3f} s wall "
          f"-> {60.0 / best:.0f}x / {60.0 / med:.0f}x real time (target >= 50x, <= 1.2 s)")


def bench_controller(repeat: int) -> None:
    traj = PaperTrajectory()
    for name in ("fxteso-asmc", "asmc-nodc", "neso-asmc"):
        ctrl = make_controller(name, load_autopilot_config(overrides={"controller": {"name": name}}))
        rng = np.random.default_rng(0)
        samples = []
        for k in range(3000 * repeat):
            t = k * 0.01
            ref = traj.sample(t)
            meas = Measurement(t_s=t, position_ned_m=ref.position_ned_m + rng.normal(0, 0.01, 3),
                               euler_rad=np.array([0.0, 0.0, ref.yaw_rad]) + rng.normal(0, 0.001, 3))
            t0 = time.perf_counter_ns()
            ctrl.update(t, meas, ref)
            samples.append(time.perf_counter_ns() - t0)
        arr = np.array(samples[100:]) / 1e3
        print(f"controller {name:12s} update: median {np.median(arr):6.1f} us, p90 {np.percentile(arr, 90):6.1f} us "
              f"(target median <= 100 us)")


def bench_plant(repeat: int) -> None:
    # start airborne and command slightly above hover (601 rad/s): the in-flight path, not the resting one
    plant = Plant(load_plant_config(overrides={"sim": {"initial_position_ned_m": [0.0, 0.0, -2.0]}}))
    omega = (640.0,) * 4
    n = 2000 * repeat
    t0 = time.perf_counter()
    for _ in range(n):
        plant.measure()
        plant.step(omega)
    per = (time.perf_counter() - t0) / n * 1e6
    print(f"plant control tick (measure + wind + 4 RK4 steps): {per:.1f} us")


def bench_setpoints(repeat: int) -> None:
    """The offboard paths: the setpoint tracker's step and the controller's attitude-setpoint step."""
    from autopilot.control.types import AttitudeTarget
    from autopilot.guidance.tracking import SetpointTracker

    config = load_autopilot_config()
    tracker = SetpointTracker(config.guidance)
    n = 3000 * repeat
    t0 = time.perf_counter()
    for k in range(n):
        tracker.step(0.01, position=(5.0 * (k // 500 % 2), 0.0, -5.0), yaw=1.0, floor_z_m=0.5)
    print(f"setpoint tracker step: {(time.perf_counter() - t0) / n * 1e6:.1f} us")
    ctrl = make_controller("fxteso-asmc", config)
    target = AttitudeTarget(0.0, -0.05, 0.0, 0.0, 19.6)
    samples = []
    for k in range(n):
        meas = Measurement(t_s=k * 0.01, position_ned_m=(0.0, 0.0, -5.0), euler_rad=(0.0, -0.05, 0.0))
        t1 = time.perf_counter_ns()
        ctrl.update_attitude(k * 0.01, meas, target)
        samples.append(time.perf_counter_ns() - t1)
    print(f"controller fxteso-asmc update_attitude: median {np.median(np.array(samples[100:]) / 1e3):6.1f} us")


BENCHES = {"inprocess": bench_inprocess, "controller": bench_controller, "plant": bench_plant,
           "setpoints": bench_setpoints,
           "lockstep": bench_lockstep, "realtime": bench_realtime, "mainjob": bench_mainjob}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=sorted(BENCHES), default=None)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    names = args.only or list(BENCHES)
    with tempfile.TemporaryDirectory(prefix="bench-pycache-") as cache:
        if {"lockstep", "realtime"} & set(names):  # process start-up as an installed package has it
            use_bytecode_cache(Path(cache))
        for name in names:
            BENCHES[name](args.repeat)


if __name__ == "__main__":
    main()
