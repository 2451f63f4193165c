"""PX4 custom-mode encoding: round trips, pymavlink's decoding, and MAVSDK (a real client over UDP loopback)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from autopilot.config import load_config
from autopilot.vehicle.commander import (ACCEPTED, DENIED, TEMPORARILY_REJECTED, Commander, CommanderInputs,
                                        VehicleEstimate)
from autopilot.vehicle.modes import (SELECTABLE_MODES, FlightMode, Px4AutoSubMode, Px4MainMode, base_mode,
                                     decode_custom_mode, encode_custom_mode, mode_from_name, mode_from_px4)

PYMAVLINK_NAMES = {FlightMode.HOLD: "LOITER", FlightMode.TAKEOFF: "TAKEOFF", FlightMode.MISSION: "MISSION",
                   FlightMode.RETURN: "RTL", FlightMode.LAND: "LAND", FlightMode.DESCEND: "LAND",
                   FlightMode.OFFBOARD: "OFFBOARD", FlightMode.POSCTL: "POSCTL", FlightMode.ORBIT: "POSCTL"}


def test_custom_mode_layout_is_px4s():
    # main mode in byte 2, sub mode in byte 3 of the little-endian uint32 (px4_custom_mode union)
    assert FlightMode.HOLD.custom_mode == 0x03040000
    assert FlightMode.MISSION.custom_mode == 0x04040000
    assert encode_custom_mode(Px4MainMode.POSCTL) == 0x00030000
    assert int.from_bytes(FlightMode.RETURN.custom_mode.to_bytes(4, "little")[2:3], "little") == Px4MainMode.AUTO
    assert FlightMode.RETURN.custom_mode.to_bytes(4, "little")[3] == Px4AutoSubMode.RTL


@pytest.mark.parametrize("mode", list(FlightMode))
def test_round_trip_and_pymavlink_decoding(mode):
    main, sub = decode_custom_mode(mode.custom_mode)
    assert (main, sub) == (mode.main_mode, mode.sub_mode)
    assert encode_custom_mode(main, sub) == mode.custom_mode
    # DESCEND reports as AUTO.LAND; ORBIT (POSCTL sub-mode 1) is entered by DO_ORBIT only, not by a mode code
    expected = {FlightMode.DESCEND: FlightMode.LAND, FlightMode.ORBIT: None}.get(mode, mode)
    assert mode_from_px4(main, sub) is expected
    # pymavlink/MAVProxy: same numbers in its px4_map, same name back from a HEARTBEAT (ORBIT reads as POSCTL)
    name = PYMAVLINK_NAMES[mode]
    flags, px4_main, px4_sub = mavutil.px4_map[name]
    assert (px4_main, px4_sub) == (main, 0 if mode is FlightMode.ORBIT else sub)
    assert mavutil.interpret_px4_mode(base_mode(True), mode.custom_mode) == name
    assert flags & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_names_and_unsupported_codes():
    for mode in SELECTABLE_MODES:
        for name in (mode.px4_name, mode.mavsdk_name, mode.name, mode.px4_name.lower()):
            assert mode_from_name(name) is mode
    assert mode_from_name("RTL") is FlightMode.RETURN and mode_from_name("loiter") is FlightMode.HOLD
    assert mode_from_name("POSCTL") is FlightMode.POSCTL and mode_from_name("descend") is None
    assert mode_from_px4(Px4MainMode.OFFBOARD, 0) is FlightMode.OFFBOARD
    assert mode_from_px4(Px4MainMode.AUTO, Px4AutoSubMode.READY) is None
    with pytest.raises(ValueError, match="main_mode"):
        encode_custom_mode(300, 0)
    assert base_mode(False) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED == 0
    assert base_mode(True) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def _commander_on_ground() -> Commander:
    cmd = Commander(load_config())
    est = VehicleEstimate(np.zeros(3), np.zeros(3), 0.0)
    cmd.update(0.0, est, CommanderInputs(gcs_link_alive=True))
    return cmd


def test_set_mode_as_mavsdk_sends_it():
    cmd = _commander_on_ground()
    # MAVSDK: param1 = CUSTOM_MODE_ENABLED (| SAFETY_ARMED when armed), param2 main, param3 sub
    assert cmd.set_mode(1.0, 4.0, 5.0) == ACCEPTED and cmd.mode is FlightMode.RETURN
    assert cmd.set_mode(129.0, 4.0, 3.0) == ACCEPTED and cmd.mode is FlightMode.HOLD
    assert cmd.set_mode(1.0, 4.0, 4.0) == DENIED and cmd.mode is FlightMode.HOLD  # no mission uploaded
    assert cmd.set_mode(1.0, 6.0, 0.0) == TEMPORARILY_REJECTED  # OFFBOARD: no setpoints streaming
    assert cmd.set_mode(1.0, 3.0, 0.0) == TEMPORARILY_REJECTED  # POSCTL: no MANUAL_CONTROL
    assert cmd.set_mode(0.0, 4.0, 5.0) == DENIED  # no custom-mode flag
    assert cmd.set_mode(float("nan"), 4.0, 5.0) == DENIED


def test_base_mode_flags_per_mode_as_px4_sets_them():
    custom, armed = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    auto = mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED \
        | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    manual = mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED \
        | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    for mode in FlightMode:
        flags = manual if mode in (FlightMode.POSCTL, FlightMode.ORBIT) else auto  # Offboard and AUTO: auto
        assert base_mode(False, mode) == custom | flags, mode
        assert base_mode(True, mode) == custom | flags | armed, mode
        assert not base_mode(True, mode) & mavlink.MAV_MODE_FLAG_HIL_ENABLED
    assert base_mode(True) == custom | auto | armed  # no mode: the generic profile's flags


def test_do_set_mode_follows_px4s_acceptance_rules():
    cmd = _commander_on_ground()
    assert cmd.set_mode(1.0, 1.0, 0.0) == TEMPORARILY_REJECTED and cmd.mode is FlightMode.HOLD  # MANUAL
    assert cmd.set_mode(1.0, 4.0, 9.0) == TEMPORARILY_REJECTED and cmd.mode is FlightMode.HOLD  # PRECLAND
    assert cmd.set_mode(1.0, 3.0, 2.0) == TEMPORARILY_REJECTED  # POSCTL_SLOW: not offered
    assert cmd.set_mode(1.0, 3.0, 1.0) == TEMPORARILY_REJECTED  # 3/1 is Position (needs sticks), never Orbit
    assert cmd.set_mode(1.0, 4.0, 0.0) == DENIED  # 4/0 is Mission: none uploaded
    assert cmd.set_mode(1.0, 4.0, 1.0) == TEMPORARILY_REJECTED  # READY
    cmd.set_streams_alive(offboard=False, sticks=True)  # MANUAL_CONTROL streaming
    assert cmd.set_mode(1.0, 3.0, 1.0) == ACCEPTED and cmd.mode is FlightMode.POSCTL  # MAVSDK's Posctl as 3/1


class _FakeVehicle:
    """A HEARTBEAT source on a loopback UDP socket (port 0) that acks commands and records them."""

    def __init__(self, autopilot: int):
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1,
                                               dialect="common")
        self.port = self.conn.port.getsockname()[1]
        self.autopilot = autopilot
        self.custom_mode = FlightMode.HOLD.custom_mode
        self.commands: list = []
        self.ack_result = ACCEPTED
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = 0.0
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            if msg is not None and msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
                self.commands.append(msg)
                self.conn.mav.command_ack_send(msg.command, self.ack_result, 0, 0, msg.get_srcSystem(),
                                               msg.get_srcComponent())
            now = time.monotonic()
            if now - last > 0.05 and self.conn.clients:  # a udpin link answers every peer it heard
                last = now
                self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, self.autopilot, base_mode(False),
                                             self.custom_mode, mavlink.MAV_STATE_STANDBY)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.conn.close()


def _wait_for(predicate, timeout_s: float = 3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    return predicate()


def test_mavsdk_decodes_and_sets_modes_over_udp():
    import mavsdk  # a test dependency (pyproject): missing it fails, never skips
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import FlightMode as MavsdkMode, Telemetry

    vehicle = _FakeVehicle(mavlink.MAV_AUTOPILOT_GENERIC)  # what the HEARTBEAT declares
    config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    sdk = mavsdk.Mavsdk(config)  # keep ``config`` referenced: its finaliser frees the C handle
    try:
        assert sdk.add_any_connection(f"udpout://127.0.0.1:{vehicle.port}") == mavsdk.ConnectionResult.SUCCESS
        system = sdk.first_autopilot(5.0)
        assert system is not None
        telemetry, action = Telemetry(system), Action(system)
        for mode in FlightMode:
            vehicle.custom_mode = mode.custom_mode
            want = MavsdkMode[{"Hold": "HOLD", "Takeoff": "TAKEOFF", "Mission": "MISSION",
                               "ReturnToLaunch": "RETURN_TO_LAUNCH", "Land": "LAND",
                               "Offboard": "OFFBOARD", "Posctl": "POSCTL"}[mode.mavsdk_name]]
            assert _wait_for(lambda: telemetry.flight_mode() == want), (mode, telemetry.flight_mode())
        # MAVSDK's mode changes, decoded by the commander
        cmd = _commander_on_ground()
        for call, want in ((action.return_to_launch, FlightMode.RETURN), (action.hold, FlightMode.HOLD)):
            vehicle.commands.clear()
            call()
            set_mode = [m for m in vehicle.commands if m.command == mavlink.MAV_CMD_DO_SET_MODE]
            assert set_mode, [m.command for m in vehicle.commands]
            m = set_mode[-1]
            assert cmd.set_mode(m.param1, m.param2, m.param3) == ACCEPTED
            assert cmd.mode is want
    finally:
        del sdk, config
        vehicle.close()
