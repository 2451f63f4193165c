"""MANUAL_CONTROL flies Position mode (PX4's POSCTL): sticks are velocity setpoints within the limits, centred
sticks hold, the mode needs a live stick stream and its loss is the NAV_RCL_ACT failsafe. The real plant and
vehicle core with the product's GroundStationLink (tests/setpoint_bench.py), messages as MAVSDK's
set_manual_control_input sends them."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.config import GuidanceParams
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.position import Sticks, deadzone, stick_velocity
from setpoint_bench import Bench

ACCEPTED, TEMPORARILY_REJECTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


def test_stick_mapping_deadzone_and_full_deflection():
    g = GuidanceParams()
    assert deadzone(0.05, 0.1) == 0.0 and deadzone(1.0, 0.1) == 1.0 and deadzone(-3.0, 0.1) == -1.0
    v, r = stick_velocity(Sticks(0.05, -0.08, 0.53, 0.02), 0.0, g)
    assert v == (0.0, 0.0, 0.0) and r == 0.0  # inside the dead zone: centred
    v, r = stick_velocity(Sticks(1.0, 0.0, 1.0, -1.0), math.pi / 2, g)  # full forward facing east, full up
    assert v == pytest.approx((0.0, g.max_speed_mps, -g.climb_speed_mps)) and r == -g.yaw_rate_max_rad_s
    v, _ = stick_velocity(Sticks(1.0, 1.0, 0.0, 0.0), 0.0, g)  # diagonal: full speed, not √2 of it
    assert math.hypot(v[0], v[1]) == pytest.approx(g.max_speed_mps) and v[2] == pytest.approx(g.descent_speed_mps)


def test_position_mode_needs_sticks_and_flies_them(bench):
    bench.takeoff(5.0)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == TEMPORARILY_REJECTED  # no MANUAL_CONTROL yet
    sticks = [bench.manual(0.0, 0.0, 0.5, 0.0)]
    stream = lambda: sticks[0]  # noqa: E731  (MAVSDK's example sends at 10 Hz)
    bench.run(0.3, stream, 10.0)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == ACCEPTED
    assert bench.commander.mode is FlightMode.POSCTL
    p0 = bench.position.copy()
    bench.run(10.0, stream, 10.0)
    assert np.linalg.norm(bench.position - p0) < 0.2  # centred sticks hold the position
    yaw = bench.flight.plant.truth.euler_rad[2]
    sticks[0] = bench.manual(1.0, 0.0, 0.5, 0.0)  # full forward
    bench.run(8.0, stream, 10.0)
    v = np.array(bench.flight.plant.truth.velocity_ned_mps)
    g = bench.config.guidance
    assert math.hypot(v[0], v[1]) == pytest.approx(g.max_speed_mps, rel=0.05)
    assert abs(math.remainder(math.atan2(v[1], v[0]) - yaw, 2 * math.pi)) < math.radians(5.0)  # along the heading
    sticks[0] = bench.manual(0.0, 0.0, 0.5, 0.0)
    bench.run(10.0, stream, 10.0)  # brakes ...
    p0 = bench.position.copy()
    bench.run(5.0, stream, 10.0)
    assert np.linalg.norm(bench.position - p0) < 0.2  # ... and holds where it stopped
    sticks[0] = bench.manual(0.0, 0.0, 1.0, 0.0)  # full throttle: climb
    a0 = bench.altitude_m
    bench.run(4.0, stream, 10.0)
    assert bench.altitude_m - a0 > 6.0 and -bench.flight.plant.truth.velocity_ned_mps[2] <= g.climb_speed_mps * 1.1
    sticks[0] = bench.manual(0.0, 0.0, 0.5, 1.0)  # full yaw right
    yaw0 = bench.flight.plant.truth.euler_rad[2]
    bench.run(2.0, stream, 10.0)
    turned = math.remainder(bench.flight.plant.truth.euler_rad[2] - yaw0, 2 * math.pi)
    assert 0.6 < turned <= 2.0 * g.yaw_rate_max_rad_s


def test_stick_loss_triggers_nav_rcl_act(bench):
    bench.takeoff(5.0)
    sticks = bench.manual(0.0, 0.0, 0.5, 0.0)
    bench.run(0.3, lambda: sticks, 10.0)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == ACCEPTED
    bench.run(2.0, lambda: sticks, 10.0)
    t_last = bench.t - 0.1  # (the stream's last message went out at the start of its last 0.1 s)
    assert bench.run(2.0, until=lambda: bench.commander.mode is not FlightMode.POSCTL)
    assert bench.commander.mode is FlightMode.RETURN  # NAV_RCL_ACT 2
    assert bench.t - t_last == pytest.approx(bench.config.failsafe.manual_loss_timeout_s, abs=0.1)


def test_on_the_ground_zero_throttle_stays_landed_and_throttle_takes_off(bench):
    bench.arm_and_wait()
    sticks = [bench.manual(0.0, 0.0, 0.0, 0.0)]
    stream = lambda: sticks[0]  # noqa: E731
    bench.run(0.3, stream, 10.0)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == ACCEPTED
    bench.run(1.0, stream, 10.0)
    assert bench.commander.armed and not bench.commander.in_air and abs(bench.altitude_m) < 0.05
    sticks[0] = bench.manual(0.0, 0.0, 0.9, 0.0)
    bench.run(5.0, stream, 10.0)
    assert bench.commander.in_air and bench.altitude_m > 3.0


def test_mavsdk_manual_control_example_inputs_keep_the_invariants(bench):
    """MAVSDK's manual_control example: centred input, arm, takeoff, 5 s, Position, then random inputs from its
    list at 10 Hz (bounded here to 60 s; seeded): always within the limits, never below the ground."""
    inputs = [[0, 0, 0.5, 0], [-1, 0, 0.5, 0], [1, 0, 0.5, 0], [0, -1, 0.5, 0], [0, 1, 0.5, 0],
              [0, 0, 0.5, -1], [0, 0, 0.5, 1], [0, 0, 1, 0], [0, 0, 0, 0]]  # [roll, pitch, throttle, yaw]
    bench.send(bench.manual(0.0, 0.0, 0.5, 0.0))
    bench.takeoff(2.5)
    sticks = [bench.manual(0.0, 0.0, 0.5, 0.0)]
    bench.send(sticks[0])
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == ACCEPTED
    rng = random.Random(3)

    def stream():
        roll, pitch, throttle, yaw = rng.choice(inputs)
        return bench.manual(pitch, roll, throttle, yaw)
    t0 = bench.t
    bench.run(60.0, stream, 10.0)
    assert bench.commander.mode is FlightMode.POSCTL and bench.commander.armed
    t, P, V, E, refs, modes = bench.series(t0)
    g = bench.config.guidance
    assert P[:, 2].max() < 0.05  # never below the ground
    assert np.hypot(V[:, 0], V[:, 1]).max() <= g.max_speed_mps * 1.1
    assert (-V[:, 2]).max() <= g.climb_speed_mps * 1.15 and V[:, 2].max() <= g.descent_speed_mps * 1.15
    assert np.abs(E[:, :2]).max() < bench.config.vehicle.max_tilt_rad
