"""The autopilot's HIL link (autopilot.mavlink.hil.HilLink) on its own: connect HEARTBEAT rate and the frame path.

The link is driven with the wall-clock times it is handed (``poll(now_s)``, ``handle_frame(..., now_s)``), so the
heartbeat schedule is checked on exact times, not by sleeping: every CONNECT_HEARTBEAT_S until the plant's
first frame, then 1/heartbeat_hz; fast again while the plant is lost, normal once it is back. The frames are
the plant's own (sitl_plant.hil_link.TickEncoder) and the vehicle core is the app's, flying the paper scenario with the real controller.
"""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.config import load_config
from autopilot.core import VehicleCore
from autopilot.mavlink.hil import CONNECT_HEARTBEAT_S, HilLink
from sitl_common.mavlink_wire import DatagramDecoder, FrameEncoder
from sitl_plant.hil_link import TickEncoder
from sitl_plant.plant import Plant
from sitl_plant.config import load_config as load_plant_config

PLANT = ("127.0.0.1", 4560)


class Wire:
    """What the link sends, decoded back with pymavlink's parser."""

    def __init__(self) -> None:
        self.parser = mavlink.MAVLink(None)
        self.sent: list = []

    def send_frame(self, frame: bytes, peer) -> None:
        assert peer == PLANT
        self.sent.extend(self.parser.parse_buffer(frame) or [])

    def of(self, kind: str) -> list:
        return [m for m in self.sent if m.get_type() == kind]


@pytest.fixture
def link():
    config = load_config(None, overrides={"run": {"scenario": "paper"}})
    wire = Wire()
    core = VehicleCore(config, log=lambda _: None)
    hil = HilLink(config.hil, PLANT, config.vehicle.omega_max_rad_s, core, wire.send_frame, lambda _: None,
                  encoder=FrameEncoder(1, 1))
    return hil, wire, config


def plant_frames():
    """The real plant's frames of ticks 0, 1, 2, … as (layout, frame) pairs."""
    plant = Plant(load_plant_config(None))
    encoder = TickEncoder(FrameEncoder(1, 200))
    decoder = DatagramDecoder()
    k = 0
    while True:
        frames = encoder.encode(k * 10_000, plant.measure())
        yield [pair for f in frames for pair in decoder.split(f)]
        plant.step(np.full(4, 600.0))
        k += 1


def beats_between(hil: HilLink, wire: Wire, t0: float, t1: float, step: float = 0.001) -> int:
    before = len(wire.of("HEARTBEAT"))
    for now in np.arange(t0, t1, step):
        hil.poll(float(now))
    return len(wire.of("HEARTBEAT")) - before


def test_fast_heartbeat_until_the_plant_answers_then_the_normal_rate(link):
    hil, wire, config = link
    assert CONNECT_HEARTBEAT_S < 1.0 / config.hil.heartbeat_hz
    n_fast = beats_between(hil, wire, 0.0, 1.0)  # no plant yet: one every CONNECT_HEARTBEAT_S
    assert n_fast == pytest.approx(1.0 / CONNECT_HEARTBEAT_S, abs=1)
    hb = wire.of("HEARTBEAT")[-1]
    assert (hb.type, hb.get_srcSystem(), hb.get_srcComponent()) == (mavlink.MAV_TYPE_QUADROTOR, 1, 1)

    ticks = plant_frames()
    for lay, frame in next(ticks):  # the plant's first tick arrives at t = 1 s: connected
        hil.handle_frame(lay, frame, PLANT, 1.0)
    assert hil.plant_alive and len(wire.of("HIL_ACTUATOR_CONTROLS")) == 1
    assert wire.of("HEARTBEAT")[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # armed: announced at once
    # from now on 1 Hz: the first normal beat one period after contact, none in between
    assert beats_between(hil, wire, 1.0, 1.999) == 0
    assert beats_between(hil, wire, 1.999, 2.001) == 1
    assert hil.counters()["heartbeats"] == len(wire.of("HEARTBEAT")) == n_fast + 2


def test_fast_again_while_the_plant_is_lost_normal_once_back(link):
    hil, wire, config = link
    ticks = plant_frames()
    hil.poll(0.0)
    for lay, frame in next(ticks):
        hil.handle_frame(lay, frame, PLANT, 0.0)
    timeout = config.hil.plant_timeout_s
    beats_between(hil, wire, 0.0, timeout)  # quiet plant, not yet lost: normal rate
    assert hil.plant_alive
    n_lost = beats_between(hil, wire, timeout, timeout + 1.0)
    assert not hil.plant_alive
    assert n_lost == pytest.approx(1.0 / CONNECT_HEARTBEAT_S, abs=1)
    back = timeout + 1.0
    for lay, frame in next(ticks):
        hil.handle_frame(lay, frame, PLANT, back)
    assert hil.plant_alive and len(wire.of("HIL_ACTUATOR_CONTROLS")) == 2
    assert beats_between(hil, wire, back, back + 0.999) == 0


def test_frame_path_replies_like_the_contract(link):
    """handle_frame: one HIL_ACTUATOR_CONTROLS per HIL_SENSOR, time_usec echoed, a resent HIL_SENSOR gets the
    same reply again (new sequence number) without a second control step, a foreign source is ignored."""
    hil, wire, _ = link
    ticks = plant_frames()
    for k in range(3):
        for lay, frame in next(ticks):
            hil.handle_frame(lay, frame, PLANT, 0.01 * k)
    replies = wire.of("HIL_ACTUATOR_CONTROLS")
    assert [r.time_usec for r in replies] == [0, 10_000, 20_000]
    for r in replies:
        assert r.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and r.flags & mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
        assert all(0.0 < c <= 1.0 for c in r.controls[:4]) and r.controls[4:] == [0.0] * 12
    sensor = [(lay, f) for lay, f in DatagramDecoder().split(TickEncoder(FrameEncoder(1, 200)).encode(
        20_000, Plant(load_plant_config(None)).measure())[-1])]
    hil.handle_frame(*sensor[0], PLANT, 0.03)  # the plant resent tick 2's HIL_SENSOR
    again = wire.of("HIL_ACTUATOR_CONTROLS")[-1]
    assert again.time_usec == 20_000 and again.controls == replies[-1].controls
    assert again.get_seq() != replies[-1].get_seq()
    assert hil.ticks == 3 and hil.ignored["duplicate_sensor"] == 1
    hil.handle_frame(*sensor[0], ("127.0.0.1", 9), 0.04)
    assert hil.ignored["foreign_source"] == 1 and len(wire.of("HIL_ACTUATOR_CONTROLS")) == 4


def test_message_objects_take_the_same_path(link):
    """handle(msg) (the service interface) with pymavlink objects, decoded or built by hand: same replies."""
    hil, wire, _ = link
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    nan = float("nan")
    for k in range(2):
        t_us = k * 10_000
        att = mav.attitude_encode(t_us // 1000, 0.01, 0.02, 0.0, 0.0, 0.0, 0.0)
        odo = mav.odometry_encode(t_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, 0.0, 0.0, -0.1,
                                  [1.0, 0.0, 0.0, 0.0], nan, nan, nan, nan, nan, nan, [nan] + [0.0] * 20,
                                  [nan] + [0.0] * 20, 0, 6, 0)
        sensor = mav.hil_sensor_encode(t_us, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 955.0, 0.0, 488.0,
                                       15.0, 0x1BFF, 0)
        odo_wire = mav.parse_char(odo.pack(mav)) if k else odo  # tick 1: as decoded off the wire
        for msg in (att, odo_wire, sensor):
            hil.handle(msg, PLANT, 0.01 * k)
    assert [r.time_usec for r in wire.of("HIL_ACTUATOR_CONTROLS")] == [0, 10_000]
    assert sum(hil.rejected.values()) == 0 and hil.ticks == 2
    hil.handle(mavlink.MAVLink_param_request_list_message(1, 1), PLANT, 0.03)
    assert hil.ignored["unhandled_type"] == 1
