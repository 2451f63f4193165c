"""Command microservice over real UDP loopback: dispatch, ACKs, retransmissions, unknown commands, floods."""

import math
import os
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.commands import CommandOutcome, CommandService, command_id
from autopilot.mavlink.service import PROTOCOL_CAPABILITIES
from mavharness import GroundLink, ServiceHost, make_encoder

ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF
REPOSITION = mavlink2.MAV_CMD_DO_REPOSITION
REQUEST_MESSAGE = mavlink2.MAV_CMD_REQUEST_MESSAGE


@pytest.fixture
def vehicle():
    calls = []
    host = ServiceHost(heartbeat=False)
    service = host.add(CommandService(host.send, host.mav, duplicate_window_s=0.2, retry_window_s=5.0))

    def arm(req):
        calls.append(("arm", req.params))
        return mavlink2.MAV_RESULT_ACCEPTED if req.param(1) in (0.0, 1.0) else mavlink2.MAV_RESULT_DENIED

    def takeoff(req):
        calls.append(("takeoff", req.params))
        return mavlink2.MAV_RESULT_DENIED if math.isnan(req.param(7)) else mavlink2.MAV_RESULT_ACCEPTED

    def reposition(req):
        calls.append(("reposition", req.params, req.frame))
        return CommandOutcome(mavlink2.MAV_RESULT_ACCEPTED, result_param2=7)

    def request_message(req):
        calls.append(("request", req.params))
        version = host.mav.autopilot_version_encode(PROTOCOL_CAPABILITIES, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                    0, 0, 0)
        return CommandOutcome(mavlink2.MAV_RESULT_ACCEPTED, after_ack=lambda: host.send(version, req.peer))

    service.register("COMPONENT_ARM_DISARM", arm)
    service.register("MAV_CMD_NAV_TAKEOFF", takeoff)
    service.register(REPOSITION, reposition)
    service.register(REQUEST_MESSAGE, request_message, repeatable=True)
    service.register(mavlink2.MAV_CMD_NAV_LAND, lambda req: 1 / 0)  # a buggy handler
    host.start()
    gcs = GroundLink(host.address)
    yield {"service": service, "gcs": gcs, "host": host, "calls": calls}
    gcs.close()
    host.close()


def _long(gcs, command, *params, confirmation=0, target=(1, 1), timeout_s=1.0):
    p = list(params) + [0.0] * (7 - len(params))
    gcs.send(gcs.mav.command_long_encode(*target, command, confirmation, *p))
    return gcs.expect("COMMAND_ACK", timeout_s=timeout_s)


def test_command_long_dispatches_and_acks_the_sender(vehicle):
    ack = _long(vehicle["gcs"], ARM, 1.0)
    assert ack.command == ARM and ack.result == mavlink2.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert vehicle["calls"] == [("arm", (1.0, 0, 0, 0, 0, 0, 0))]
    assert _long(vehicle["gcs"], TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == \
        mavlink2.MAV_RESULT_DENIED


def test_command_int_converts_global_positions_to_degrees(vehicle):
    gcs = vehicle["gcs"]
    gcs.send(gcs.mav.command_int_encode(1, 1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, REPOSITION, 0, 0,
                                        -1.0, 1.0, 0.0, math.nan, 473977420, 2**31 - 1, 15.0))
    ack = gcs.expect("COMMAND_ACK")
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and ack.result_param2 == 7
    _, params, frame = vehicle["calls"][-1]
    assert frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert params[4] == pytest.approx(47.397742) and math.isnan(params[5]) and params[6] == 15.0


def test_unknown_command_is_unsupported(vehicle):
    ack = _long(vehicle["gcs"], mavlink2.MAV_CMD_DO_SET_SERVO, 1, 1500)
    assert ack.command == mavlink2.MAV_CMD_DO_SET_SERVO and ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
    assert vehicle["calls"] == []


def test_handler_error_answers_failed_and_the_service_lives_on(vehicle):
    assert _long(vehicle["gcs"], mavlink2.MAV_CMD_NAV_LAND).result == mavlink2.MAV_RESULT_FAILED
    assert vehicle["service"].counters["handler_errors"] == 1
    assert _long(vehicle["gcs"], ARM, 0.0).result == mavlink2.MAV_RESULT_ACCEPTED


def test_retransmitted_command_is_acked_not_applied_twice(vehicle):
    gcs, calls = vehicle["gcs"], vehicle["calls"]
    first = _long(gcs, ARM, 5.0)  # denied: the retransmission must be re-acked DENIED, not re-evaluated
    assert first.result == mavlink2.MAV_RESULT_DENIED
    again = _long(gcs, ARM, 5.0, confirmation=1)
    assert again.result == mavlink2.MAV_RESULT_DENIED and len(calls) == 1
    time.sleep(0.3)  # past the duplicate window: confirmation > 0 still marks a retransmission
    assert _long(gcs, ARM, 5.0, confirmation=2).result == mavlink2.MAV_RESULT_DENIED and len(calls) == 1
    assert _long(gcs, ARM, 5.0).result == mavlink2.MAV_RESULT_DENIED and len(calls) == 2  # a new command
    assert _long(gcs, ARM, 1.0).result == mavlink2.MAV_RESULT_ACCEPTED and len(calls) == 3  # other params
    assert _long(gcs, ARM, 1.0).result == mavlink2.MAV_RESULT_ACCEPTED and len(calls) == 3  # within the window
    other = GroundLink(vehicle["host"].address)
    try:
        assert _long(other, ARM, 1.0).result == mavlink2.MAV_RESULT_ACCEPTED and len(calls) == 4  # other peer
    finally:
        other.close()
    assert vehicle["service"].counters["duplicates"] == 3


def test_request_message_acks_before_it_sends(vehicle):
    gcs = vehicle["gcs"]
    gcs.send(gcs.mav.command_long_encode(1, 1, REQUEST_MESSAGE, 0, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                         0, 0, 0, 0, 0, 0))
    order = []
    while len(order) < 2:
        msgs = gcs.receive(1.0)
        assert msgs, f"got only {order}"
        order += msgs
    assert [m.get_type() for m in order] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    caps = order[1].capabilities
    assert caps & mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not caps & mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert caps & mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT and caps & mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT


def test_a_repeated_request_gets_its_message_every_time(vehicle):
    """MAVSDK's core and its Info plugin send the identical REQUEST_MESSAGE(AUTOPILOT_VERSION) within the
    duplicate window (confirmation 0 both times): each copy is answered with the message."""
    gcs = vehicle["gcs"]
    request = gcs.mav.command_long_encode(1, 1, REQUEST_MESSAGE, 0, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                          0, 0, 0, 0, 0, 0)
    for _ in range(3):
        gcs.send(request)
    got: list[str] = []
    deadline = time.monotonic() + 2.0
    while got.count("AUTOPILOT_VERSION") < 3 and time.monotonic() < deadline:
        got += [m.get_type() for m in gcs.receive(0.2)]
    assert got.count("AUTOPILOT_VERSION") == 3 and got.count("COMMAND_ACK") == 3, got
    assert vehicle["service"].counters["duplicates"] == 0


def test_commands_for_other_systems_are_ignored(vehicle):
    gcs = vehicle["gcs"]
    assert _long(gcs, ARM, 1.0, target=(2, 1), timeout_s=0.3) is None
    assert _long(gcs, ARM, 1.0, target=(1, 100), timeout_s=0.3) is None
    assert _long(gcs, ARM, 1.0, target=(0, 0)).result == mavlink2.MAV_RESULT_ACCEPTED  # broadcast


def test_flood_is_bounded():
    calls = []
    sent = []
    service = CommandService(lambda m, p: sent.append(m), make_encoder(), max_rate_hz=200.0, remember=64)
    service.register(ARM, lambda req: calls.append(req) or mavlink2.MAV_RESULT_ACCEPTED)
    mav = make_encoder(255, 190)
    for i in range(5000):  # all in the same instant, every one different
        msg = mav.command_long_encode(1, 1, ARM, 0, float(i), 0, 0, 0, 0, 0, 0)
        msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
        service.handle(msg, ("127.0.0.1", 9), 1.0)
    assert len(sent) == 5000  # every command answered
    assert len(calls) == 200  # the handler ran at most max_rate_hz per second of burst
    assert sum(m.result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED for m in sent) == 4800
    assert len(service._recent) <= 64


def test_flood_over_udp_keeps_answering(vehicle):
    gcs = vehicle["gcs"]
    junk = os.urandom(4096)
    for i in range(2000):
        gcs.sock.sendto(junk[i % 4000:i % 4000 + 60], vehicle["host"].address)
        gcs.send(gcs.mav.command_long_encode(1, 1, 31999, 0, float(i), 0, 0, 0, 0, 0, 0))
    assert _long(gcs, ARM, 1.0, confirmation=3) is not None  # still alive behind the flood
    assert vehicle["host"].errors == 0


def test_command_names():
    assert command_id("NAV_TAKEOFF") == command_id("MAV_CMD_NAV_TAKEOFF") == TAKEOFF == 22
    with pytest.raises(ValueError, match="unknown MAV_CMD"):
        command_id("NAV_FLY_TO_THE_MOON")
