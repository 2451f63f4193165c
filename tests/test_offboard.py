"""Offboard from MAVLink (PX4's rules) and Orbit: the setpoint tracker, the type masks and frames, the mode's
stream rule and loss failsafe, and flights of the real plant + vehicle core driven by the messages MAVSDK and
QGroundControl send (tests/setpoint_bench.py: the product's GroundStationLink and router, stepped on the
vehicle's clock)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.config import GuidanceParams
from autopilot.guidance.tracking import SetpointTracker
from autopilot.mavlink.setpoints import Refused, attitude_target, position_target
from autopilot.telemetry.schema import quaternion_wxyz
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.offboard import BODY, GLOBAL_RELATIVE, LOCAL
from setpoint_bench import (HOME, M_PER_DEG, MASK_ACCELERATION, MASK_ALL, MASK_POSITION, MASK_POSITION_VELOCITY,
                            MASK_VELOCITY, MASK_VELOCITY_BODY_YAW_RATE, Bench, reference_steps)

ACCEPTED, TEMPORARILY_REJECTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED
DT = 0.01
ENC = M.MAVLink(None, srcSystem=255, srcComponent=190)


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


# ---------------------------------------------------------------------------------------------- the tracker
def _assert_smooth(refs, g: GuidanceParams, slack: float = 1.001) -> None:
    """Per-tick changes and magnitudes of the reference within the guidance limits (no step anywhere)."""
    p = np.array([r.position_ned_m for r in refs])
    v = np.array([r.velocity_ned_mps for r in refs])
    a = np.array([r.acceleration_ned_mps2 for r in refs])
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))
    assert np.hypot(v[:, 0], v[:, 1]).max() <= g.max_speed_mps * slack
    assert (-v[:, 2]).max() <= g.climb_speed_mps * slack and v[:, 2].max() <= g.descent_speed_mps * slack
    assert np.hypot(a[:, 0], a[:, 1]).max() <= g.acc_hor_mps2 * slack
    assert np.abs(a[:, 2]).max() <= g.acc_vert_mps2 * slack
    da = np.diff(a, axis=0)  # bounded jerk, horizontally and vertically
    assert np.hypot(da[:, 0], da[:, 1]).max() <= g.jerk_max_mps3 * DT * slack
    assert np.abs(da[:, 2]).max() <= g.jerk_max_mps3 * DT * slack
    step_v = np.linalg.norm(np.diff(v, axis=0), axis=1).max()
    assert step_v <= math.hypot(g.acc_hor_mps2, g.acc_vert_mps2) * DT * slack  # the velocity never steps
    speed = np.linalg.norm(v, axis=1)
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).max() <= speed.max() * DT * slack + 1e-12


def test_tracker_stays_smooth_and_within_limits_whatever_arrives():
    g = GuidanceParams()
    rng = random.Random(7)
    tracker = SetpointTracker(g)
    tracker.reset((0.0, 0.0, -5.0), 0.0)
    refs = []
    junk = [math.nan, math.inf, -math.inf, 1e30, -1e30]
    for k in range(6000):  # a new random setpoint every 0.3 s for 60 s
        if k % 30 == 0:
            kind = rng.choice(["position", "velocity", "acceleration", "mixed", "junk", "none"])
            vec = lambda s: tuple(rng.uniform(-s, s) for _ in range(3))  # noqa: E731
            if kind == "position":
                target = dict(position=vec(200.0), yaw=rng.uniform(-10, 10))
            elif kind == "velocity":
                target = dict(velocity=vec(50.0), yaw_rate=rng.uniform(-5, 5))
            elif kind == "acceleration":
                target = dict(acceleration=vec(30.0))
            elif kind == "mixed":
                target = dict(position=vec(50.0), velocity=vec(20.0), acceleration=vec(10.0), yaw=1e6)
            elif kind == "junk":
                target = dict(position=(rng.choice(junk), 0.0, 0.0), velocity=(1e30, -1e30, 1e30),
                              yaw=rng.choice(junk), yaw_rate=rng.choice(junk))
            else:
                target = {}
        refs.append(tracker.step(DT, floor_z_m=0.5, **target))
    _assert_smooth(refs, g)
    assert max(r.position_ned_m[2] for r in refs) <= 0.5 + 1e-9  # never below the floor
    rates = np.array([r.yaw_rate_rad_s for r in refs])
    assert np.abs(rates).max() <= g.yaw_rate_max_rad_s * 1.001
    assert np.abs(np.diff(rates)).max() <= g.yaw_acc_max_rad_s2 * DT * 1.001


def test_tracker_position_step_arrives_without_overshoot():
    g = GuidanceParams()
    tracker = SetpointTracker(g)
    tracker.reset((0.0, 0.0, -5.0), 0.0)
    refs = [tracker.step(DT, position=(5.0, 0.0, -10.0), yaw=math.pi / 2) for _ in range(2000)]
    north = np.array([r.position_ned_m[0] for r in refs])
    down = np.array([r.position_ned_m[2] for r in refs])
    assert north.max() <= 5.0 + 1e-6 and down.min() >= -10.0 - 1e-6  # no overshoot
    assert abs(north[-1] - 5.0) < 1e-3 and abs(down[-1] + 10.0) < 1e-3
    assert abs(refs[-1].yaw_rad - math.pi / 2) < 1e-3 and tracker.at_rest
    assert np.argmax(np.abs(north - 5.0) < 0.05) * DT < 10.0  # within the MAVSDK example's 10 s per leg
    _assert_smooth(refs, g)


# ---------------------------------------------------------------------------------------------- the messages
def _local(mask, frame=M.MAV_FRAME_LOCAL_NED, p=(1.0, 2.0, -3.0), v=(0.5, -0.5, -1.0), a=(0.1, 0.2, 0.3),
           yaw=0.5, yaw_rate=0.25):
    return ENC.set_position_target_local_ned_encode(0, 1, 1, frame, mask, *p, *v, *a, yaw, yaw_rate)


@pytest.mark.parametrize("mask, given", [
    (MASK_POSITION, {"position", "yaw_rad"}),
    (MASK_VELOCITY, {"velocity", "yaw_rad"}),
    (MASK_POSITION_VELOCITY, {"position", "velocity", "yaw_rad"}),
    (MASK_ALL, {"position", "velocity", "acceleration", "yaw_rad"}),
    (MASK_ACCELERATION, {"acceleration"}),
])
def test_mavsdk_type_masks_select_their_fields(mask, given):
    frame, target = position_target(_local(mask))
    assert frame == LOCAL
    assert {k for k, v in target.items() if v is not None} == given
    if "position" in given:
        assert target["position"] == pytest.approx((1.0, 2.0, -3.0))
    if "yaw_rad" in given:
        assert target["yaw_rad"] == pytest.approx(0.5)


def test_body_frame_velocity_and_global_position_frames():
    frame, target = position_target(_local(MASK_VELOCITY_BODY_YAW_RATE, M.MAV_FRAME_BODY_NED))
    assert frame == BODY and target["position"] is None and target["yaw_rad"] is None
    assert target["velocity"] == pytest.approx((0.5, -0.5, -1.0)) and target["yaw_rate_rad_s"] == pytest.approx(0.25)
    msg = ENC.set_position_target_global_int_encode(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MASK_POSITION,
                                                    473977420, 85455940, 12.0, 0, 0, 0, 0, 0, 0, 1.0, 0)
    frame, target = position_target(msg)
    assert frame == GLOBAL_RELATIVE and target["position"] == pytest.approx((47.397742, 8.545594, 12.0))


@pytest.mark.parametrize("msg, why", [
    (_local(0b1111_1111_1001), "partial_group"),  # x ignored, y and z given
    (_local(MASK_ACCELERATION | 1 << 9), "force"),
    (_local(MASK_POSITION, frame=M.MAV_FRAME_GLOBAL), "frame"),
    (_local(MASK_POSITION, p=(math.nan, 0.0, -2.0)), "non_finite"),
    (_local(0b1111_1111_1111), "empty"),
])
def test_unflyable_position_targets_are_refused(msg, why):
    with pytest.raises(Refused, match=why):
        position_target(msg)


def test_attitude_targets_and_degenerate_quaternions():
    q = quaternion_wxyz((0.1, -0.2, 0.3))
    out = attitude_target(ENC.set_attitude_target_encode(0, 1, 1, 7, list(q), 0, 0, 0, 0.6))
    assert out["euler_rad"] == pytest.approx((0.1, -0.2, 0.3)) and out["body_rates_rad_s"] is None
    assert out["thrust"] == pytest.approx(0.6)
    out = attitude_target(ENC.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.1, 0.2, 0.3, 2.0))
    assert out["euler_rad"] is None and out["body_rates_rad_s"] == pytest.approx((0.1, 0.2, 0.3))
    assert out["thrust"] == 1.0  # clipped to the normalised range
    for bad in ([0.0, 0.0, 0.0, 0.0], [math.nan, 0, 0, 0], [1e-4, 0, 0, 0]):
        with pytest.raises(Refused, match="degenerate"):
            attitude_target(ENC.set_attitude_target_encode(0, 1, 1, 7, bad, 0, 0, 0, 0.5))


def test_refused_setpoints_give_no_stream_credit(bench):
    bench.arm_and_wait()
    for msg in (_local(0b1111_1111_1001), ENC.set_attitude_target_encode(0, 1, 1, 7, [0, 0, 0, 0], 0, 0, 0, 0.5),
                _local(MASK_POSITION, p=(1e9, 0.0, -2.0))):  # beyond 20 km of home: not placed
        bench.send(msg)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == TEMPORARILY_REJECTED
    c = bench.gcs.setpoints.counters
    assert c["refused_partial_group"] == c["refused_degenerate_quaternion"] == c["refused_unplaceable"] == 1
    other = ENC.set_position_target_local_ned_encode(0, 2, 1, 1, MASK_POSITION, 0, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)
    bench.send(other)  # for system 2
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == TEMPORARILY_REJECTED


# ---------------------------------------------------------------------------------------------- flights
def test_offboard_needs_a_live_stream_and_one_setpoint_suffices(bench):
    bench.arm_and_wait()
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == TEMPORARILY_REJECTED
    bench.send(bench.position_target(MASK_POSITION))
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED  # MAVSDK's start(): ms after the first
    assert bench.commander.mode is FlightMode.OFFBOARD
    bench.run(0.5)
    assert bench.commander.mode is FlightMode.OFFBOARD  # a stream of 2 Hz is alive (COM_OF_LOSS_T 1 s)
    bench.run(0.6)
    assert bench.commander.mode is FlightMode.HOLD  # stopped: on the ground the mode is just given up
    assert bench.commander.armed and not bench.commander.in_air


def test_mavsdk_offboard_position_ned_sequence(bench):
    """MAVSDK's offboard_position_ned example (its setpoints, at 20 Hz, for its durations)."""
    bench.arm_and_wait()
    sp = [bench.position_target(MASK_POSITION, p=(0.0, 0.0, 0.0))]
    bench.send(sp[0])
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED
    legs = [((0.0, 0.0, -5.0), 0.0, 10.0), ((5.0, 0.0, -5.0), 90.0, 10.0), ((5.0, 10.0, -5.0), 90.0, 15.0)]
    origin = bench.position.copy()  # the local origin: where the vehicle stands (the plant's start)
    t0 = bench.t
    for p, yaw_deg, seconds in legs:
        sp[0] = bench.position_target(MASK_POSITION, p=p, yaw=math.radians(yaw_deg))
        bench.run(seconds, lambda: sp[0])
        assert np.linalg.norm(bench.position - np.array(p)) < 0.3, (p, bench.position)
        yaw_err = (bench.flight.plant.truth.euler_rad[2] - math.radians(yaw_deg) + math.pi) % (2 * math.pi) - math.pi
        assert abs(yaw_err) < math.radians(3.0)
    sp[0] = bench.position_target(MASK_POSITION, p=(0.0, 10.0, 0.0), yaw=math.pi)  # z 0: the ground
    bench.run(10.0, lambda: sp[0])
    assert not bench.commander.armed  # landed (touchdown, auto-disarm) gracefully
    assert abs(bench.position[0]) < 0.5 and abs(bench.position[1] - 10.0) < 0.5
    t, P, V, E, refs, modes = bench.series(t0)
    assert P[:, 2].max() <= origin[2] + 0.02  # no ground penetration
    t, P, V, E, refs, modes = bench.series(t0, flying=True)
    _assert_smooth(refs, bench.config.guidance)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3) == ACCEPTED  # stop(): Hold


def test_velocity_ned_and_body_velocity_with_yaw_rate(bench):
    bench.takeoff(6.0)
    sp = [bench.position_target(MASK_VELOCITY, v=(2.0, 0.0, 0.0), yaw=math.pi / 2)]
    bench.send(sp[0])
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED
    bench.run(6.0, lambda: sp[0])
    v = np.array(bench.flight.plant.truth.velocity_ned_mps)
    assert v == pytest.approx((2.0, 0.0, 0.0), abs=0.15)  # north at 2 m/s, facing east
    assert abs(bench.flight.plant.truth.euler_rad[2] - math.pi / 2) < math.radians(3.0)
    # body frame: forward 1.5 m/s while facing east → east; then a yaw rate turns the velocity with the heading
    sp[0] = bench.position_target(MASK_VELOCITY_BODY_YAW_RATE, M.MAV_FRAME_BODY_NED, v=(1.5, 0.0, 0.0))
    bench.run(5.0, lambda: sp[0])
    assert np.array(bench.flight.plant.truth.velocity_ned_mps) == pytest.approx((0.0, 1.5, 0.0), abs=0.15)
    sp[0] = bench.position_target(MASK_VELOCITY_BODY_YAW_RATE, M.MAV_FRAME_BODY_NED, v=(1.5, 0.0, 0.0),
                                  yaw_rate=0.3)
    yaw0 = bench.flight.plant.truth.euler_rad[2]
    bench.run(3.0, lambda: sp[0])
    turned = (bench.flight.plant.truth.euler_rad[2] - yaw0) % (2 * math.pi)
    assert 0.6 < turned < 1.0  # ~0.3 rad/s for 3 s, less the ramp
    v = np.array(bench.flight.plant.truth.velocity_ned_mps)
    course = math.atan2(v[1], v[0])
    assert abs(math.remainder(course - bench.flight.plant.truth.euler_rad[2], 2 * math.pi)) < math.radians(15)
    t, P, V, E, refs, modes = bench.series(flying=True)
    _assert_smooth(refs, bench.config.guidance)


def test_global_int_position_relative_to_home(bench):
    bench.takeoff(5.0)
    lat = HOME[0] + 15.0 / M_PER_DEG
    msg = bench.mav.set_position_target_global_int_encode(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                          MASK_POSITION, int(round(lat * 1e7)),
                                                          int(round(HOME[1] * 1e7)), 8.0, 0, 0, 0, 0, 0, 0, 0.0, 0)
    bench.send(msg)
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED
    bench.run(20.0, lambda: msg)
    assert bench.position[0] == pytest.approx(15.0, abs=0.4) and bench.altitude_m == pytest.approx(8.0, abs=0.3)


def test_attitude_and_body_rate_setpoints(bench):
    bench.takeoff(10.0)

    def attitude(roll, pitch, yaw, thrust):
        return bench.mav.set_attitude_target_encode(0, 1, 1, 7, list(quaternion_wxyz((roll, pitch, yaw))),
                                                    0, 0, 0, thrust)
    sp = [attitude(0.0, math.radians(-5.0), 0.0, 0.66)]
    bench.send(sp[0])
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED
    bench.run(3.0, lambda: sp[0])
    truth = bench.flight.plant.truth
    assert math.degrees(truth.euler_rad[1]) == pytest.approx(-5.0, abs=0.5)  # nose down
    assert truth.velocity_ned_mps[0] > 1.5  # and accelerating north
    sp[0] = bench.mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.0, 0.0, 0.3, 0.66)  # rates
    yaw0 = truth.euler_rad[2]
    bench.run(3.0, lambda: sp[0])
    truth = bench.flight.plant.truth
    assert math.degrees(truth.euler_rad[2] - yaw0) == pytest.approx(math.degrees(0.9), abs=5.0)
    assert abs(truth.euler_rad[0]) < 0.02 and abs(truth.euler_rad[1]) < 0.02  # level (rates integrated)
    sp[0] = bench.position_target(MASK_POSITION, p=tuple(bench.position), yaw=0.0)  # back to a position
    bench.run(10.0, lambda: sp[0])
    assert np.linalg.norm(bench.flight.plant.truth.velocity_ned_mps) < 0.1


@pytest.mark.parametrize("action, mode", [(1, FlightMode.HOLD), (2, FlightMode.RETURN), (3, FlightMode.LAND)])
def test_offboard_loss_failsafe_after_com_of_loss_t(action, mode):
    bench = Bench(autopilot={"failsafe": {"offboard_loss_action": action}})
    try:
        bench.takeoff(5.0)
        sp = bench.position_target(MASK_POSITION, p=(3.0, 0.0, -6.0))
        bench.send(sp)
        assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED
        bench.run(4.0, lambda: sp)
        t_last = bench.t
        assert bench.run(3.0, until=lambda: bench.commander.mode is not FlightMode.OFFBOARD)
        assert bench.commander.mode is mode
        assert bench.t - t_last == pytest.approx(1.0, abs=0.06)  # COM_OF_LOSS_T
        assert bench.commander.in_air
    finally:
        bench.close()


def test_orbit_as_mavsdk_and_qgc_send_it(bench):
    bench.takeoff(10.0)
    lat = HOME[0] + 20.0 / M_PER_DEG
    # MAVSDK do_orbit: COMMAND_INT, radius 10, 2 m/s, yaw 0 (front to centre), z AMSL
    assert bench.command(M.MAV_CMD_DO_ORBIT, 10.0, 2.0, 0.0, math.nan, lat, HOME[1], HOME[2] + 10.0,
                         frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT) == ACCEPTED
    assert bench.commander.mode is FlightMode.ORBIT and FlightMode.ORBIT.custom_mode == 0x01030000
    t0 = bench.t
    bench.run(60.0)
    t, P, V, E, refs, modes = bench.series(t0 + 25.0)
    radius = np.hypot(P[:, 0] - 20.0, P[:, 1])
    assert radius.min() > 9.5 and radius.max() < 10.5
    assert np.hypot(V[:, 0], V[:, 1]) == pytest.approx(np.full(len(V), 2.0), abs=0.2)
    assert np.abs(P[:, 2] + 10.0).max() < 0.3
    angle = np.unwrap(np.arctan2(P[:, 1], P[:, 0] - 20.0))
    assert angle[-1] - angle[0] > 6.0  # clockwise seen from above (north → east), > 1 rad per 5 m... a lap
    facing = [math.remainder(math.atan2(-p[1], 20.0 - p[0]) - e[2], 2 * math.pi) for p, e in zip(P, E)]
    assert np.abs(facing).max() < math.radians(5.0)  # front to the centre
    t, P, V, E, refs, modes = bench.series(t0, flying=True)
    _assert_smooth(refs, bench.config.guidance, slack=1.05)
    # QGC's Orbit: radius only (negative: counter-clockwise), NaN speed, yaw 5 (unchanged): same centre
    assert bench.command(M.MAV_CMD_DO_ORBIT, -6.0, math.nan, 5.0, math.nan, math.nan, math.nan, math.nan,
                         frame=M.MAV_FRAME_GLOBAL) == ACCEPTED
    t0 = bench.t
    bench.run(40.0)
    t, P, V, E, refs, modes = bench.series(t0 + 20.0)
    assert np.hypot(P[:, 0] - 20.0, P[:, 1]) == pytest.approx(np.full(len(P), 6.0), abs=0.5)
    angle = np.unwrap(np.arctan2(P[:, 1], P[:, 0] - 20.0))
    assert angle[-1] < angle[0]  # counter-clockwise
    assert bench.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ACCEPTED


def test_orbit_is_refused_on_the_ground_and_speed_is_limited(bench):
    bench.arm_and_wait()
    assert bench.command(M.MAV_CMD_DO_ORBIT, 10.0, 2.0, 0.0, math.nan, HOME[0], HOME[1], HOME[2] + 5.0,
                         frame=M.MAV_FRAME_GLOBAL) == TEMPORARILY_REJECTED
    bench.takeoff(5.0)
    assert bench.command(M.MAV_CMD_DO_ORBIT, 2.0, 50.0, 3.0, math.nan, math.nan, math.nan, math.nan,
                         frame=M.MAV_FRAME_GLOBAL) == ACCEPTED  # around here; tangent heading
    req = bench.commander.task.request
    g = bench.config.guidance
    assert req.speed_mps ** 2 / req.radius_m <= g.acc_hor_mps2  # v²/r within the acceleration limit
    assert bench.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 1) != ACCEPTED  # Orbit cannot be selected as a mode
