"""MAVProxy 1.8.75 flies a ``--gcs-profile generic`` vehicle with its own commands (docs/px4-interface.md §3.1).

With MAV_AUTOPILOT_GENERIC, MAVProxy and pymavlink use ArduCopter's mode table (``mode LOITER`` → DO_SET_MODE
param2 5) and read integer parameters C-cast. One vehicle (plant + autopilot, paced lockstep at real time) is shared
by the module: on the ground an integer ``param set`` / ``param show``, then a takeoff, a mission uploaded, and
``mode AUTO``, ``mode LOITER``, SET_MODE with ArduCopter's POSHOLD and PX4's packed Hold, a refused ``mode ACRO``
and ``rtl``, each seen in the HEARTBEAT.
"""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.params import decode_value
from autopilot.vehicle.mission import MissionItem
from autopilot.vehicle.modes import FlightMode
from gcs_tools.launch import TwoProcessFlight
from gcs_tools.mission_cmd import Link, MissionClient
from mavproxy_client import MavProxy
from test_px4_interface import Gcs

GCS_PORT, MAVPROXY_PORT, LINK_PORT = 25330, 25331, 25332


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    out = tmp_path_factory.mktemp("mavproxy_generic")
    flight = TwoProcessFlight(
        out, scenario="none", duration_s=3600.0, paced=True, speed_factor=1.0, gcs=True, gcs_profile="generic",
        plant_overrides={"wind": {"intensity": "none"}},
        autopilot_overrides={"gcs": {"listen_port": 0, "param_file": "",
                                     "outputs": [f"127.0.0.1:{p}" for p in (GCS_PORT, MAVPROXY_PORT, LINK_PORT)]},
                             "commander": {"disarm_preflight_s": 0.0, "rtl_return_alt_m": 4.0,
                                           "takeoff_alt_m": 3.0}})
    gcs = Gcs(GCS_PORT)
    flight.start()
    mp = MavProxy(MAVPROXY_PORT, out, "--source-system=253", state_dir=out)
    try:
        assert gcs.wait(lambda: "GLOBAL_POSITION_INT" in gcs.last and "HOME_POSITION" in gcs.last, 30.0), \
            "no position/home from the vehicle"
        assert mp.expect(r"Received \d+ parameters", 30.0), mp.close()
        yield {"gcs": gcs, "mp": mp}
    finally:
        mp.close()
        gcs.close()
        flight.stop_autopilot()
        flight.kill()


def _read_int(gcs: Gcs, pid: str) -> tuple[int, float] | None:
    """PARAM_REQUEST_READ → (type, raw float on the wire), or None without an answer within 1 s."""
    gcs.drain(gcs.inbox)
    gcs.send("param_request_read", 1, 1, pid.encode(), -1)
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        try:
            msg = gcs.inbox.get(timeout=0.2)
        except Exception:
            continue
        if msg.get_type() == "PARAM_VALUE" and msg.param_id == pid:
            return msg.param_type, msg.param_value
    return None


def test_integer_parameters_are_c_cast_and_mavproxy_sets_them(vehicle):
    gcs, mp = vehicle["gcs"], vehicle["mp"]
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: "AUTOPILOT_VERSION" in gcs.last, 3.0)
    caps = gcs.last["AUTOPILOT_VERSION"].capabilities
    assert caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert not caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    ptype, wire = _read_int(gcs, "BAT1_N_CELLS")
    assert ptype == M.MAV_PARAM_TYPE_INT32 and wire == decode_value(wire, ptype, c_cast=True) > 0  # e.g. 4.0
    n = len(mp.lines)
    mp.send("param show BAT1_N_CELLS")
    assert mp.expect(rf"BAT1_N_CELLS\s+{int(wire)}(\.0)?\s*$", 5.0, n), mp.close()  # not 5.6e-45
    # MAVProxy sends a generic vehicle's integer as a REAL32 PARAM_SET of its value (as ArduPilot reads it)
    ptype, before = _read_int(gcs, "NAV_YAW_TRACK")
    after = 1 - int(before)
    mp.send(f"param set NAV_YAW_TRACK {after}")
    assert gcs.wait(lambda: _read_int(gcs, "NAV_YAW_TRACK") == (M.MAV_PARAM_TYPE_INT32, float(after)), 8.0)
    n = len(mp.lines)
    mp.send("param show NAV_YAW_TRACK")
    assert mp.expect(rf"NAV_YAW_TRACK\s+{after}(\.0)?\s*$", 5.0, n), mp.close()
    n = len(mp.lines)
    mp.send("param set NAV_YAW_TRACK 0.5")  # a fraction of an integer: refused with its reason, the value kept
    assert mp.expect(r"NAV_YAW_TRACK: must be an integer", 5.0, n), mp.close()
    assert _read_int(gcs, "NAV_YAW_TRACK") == (M.MAV_PARAM_TYPE_INT32, float(after))


def _mavproxy_mode(vehicle, command: str, mode: FlightMode) -> None:
    gcs, mp = vehicle["gcs"], vehicle["mp"]
    mp.send(command)
    assert gcs.wait(lambda: gcs.mode() == mode.custom_mode, 5.0), f"{command}: mode {gcs.mode()}\n{mp.close()}"


def test_mavproxy_mode_auto_loiter_and_rtl_take_effect(vehicle):
    gcs, mp = vehicle["gcs"], vehicle["mp"]
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    nan = float("nan")
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, nan).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: gcs.last["GLOBAL_POSITION_INT"].relative_alt > 2500, 30.0), "did not climb"
    assert gcs.wait(lambda: gcs.mode() == FlightMode.HOLD.custom_mode, 15.0)  # takeoff done: Hold
    home = gcs.last["GLOBAL_POSITION_INT"]
    lat, lon = home.lat * 1e-7, home.lon * 1e-7
    link = Link(f"udpin:127.0.0.1:{LINK_PORT}", 10.0)
    try:
        MissionClient(link).upload([MissionItem(M.MAV_CMD_NAV_WAYPOINT, x_lat=lat + 1e-4, y_lon=lon, z_alt=3.0, seq=0),
                                    MissionItem(M.MAV_CMD_NAV_WAYPOINT, x_lat=lat + 1e-4, y_lon=lon + 1e-4, z_alt=3.0,
                                                seq=1)])
    finally:
        link.close()
    _mavproxy_mode(vehicle, "mode AUTO", FlightMode.MISSION)  # ArduCopter 3
    _mavproxy_mode(vehicle, "mode LOITER", FlightMode.HOLD)  # 5
    # SET_MODE (#11) with ArduCopter's POSHOLD (16) → Position (sticks needed), with PX4's packed Hold → Hold
    gcs.sticks = True
    time.sleep(0.5)
    gcs.send("set_mode", 1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 16)
    assert gcs.wait(lambda: gcs.mode() == FlightMode.POSCTL.custom_mode, 5.0)
    gcs.send("set_mode", 1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, FlightMode.HOLD.custom_mode)
    assert gcs.wait(lambda: gcs.mode() == FlightMode.HOLD.custom_mode, 5.0)
    gcs.sticks = False
    gcs.drain(gcs.acks)
    n = len(mp.lines)
    mp.send("mode ACRO")  # 1: no such mode here → refused, nothing changed
    assert mp.expect(r"DO_SET_MODE.*TEMPORARILY_REJECTED|Got COMMAND_ACK: DO_SET_MODE: TEMPORARILY", 5.0, n), \
        mp.close()
    assert gcs.mode() == FlightMode.HOLD.custom_mode
    _mavproxy_mode(vehicle, "rtl", FlightMode.RETURN)  # 6
