"""Geofence and rally points flown on the real processes (sitl-plant paced to the wall clock + autopilot), one
vehicle for the module: pymavlink uploads a fence, rally points and a mission with the mission protocol
(mission_type 1, 2, 0) and sets GF_ACTION / RTL_RETURN_ALT with PARAM_SET; a listener on the vehicle's output
stream (no HEARTBEATs of its own: no ground station to lose) watches modes, STATUSTEXTs, SYS_STATUS and altitude.

1. The mission flies north out of a 15 m inclusion circle: the breach is announced once, SYS_STATUS shows the
   geofence unhealthy, and GF_ACTION 3 returns the vehicle to the rally point, closer than home, where it lands.
2. There (the new home at arming), takeoff to 2.5 m and Return: over home it does not climb to RTL_RETURN_ALT.
"""

from __future__ import annotations

import math
import re
import time

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.missions import item_message
from autopilot.mavlink.params import encode_value
from autopilot.vehicle.mission import MavCmd, MavFrame, MissionItem, MissionResult
from gcs_tools.launch import TwoProcessFlight
from mavharness import GroundLink
from test_mavsdk_examples import HOME, M_PER_DEG, Monitor

MONITOR_PORT = 25192
SPEED = 2.0  # the plant paced at twice the wall clock (nothing here waits in wall time but the timeouts)
GCS_LINE = re.compile(r"autopilot: GCS link: listening on [\d.]+:(\d+)")
RTL_MODE = 0x05040000  # PX4 AUTO.RTL custom_mode
FENCE, RALLY = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY


def north(m: float) -> float:
    return HOME[0] + m / M_PER_DEG


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    out = tmp_path_factory.mktemp("geofence")
    flight = TwoProcessFlight(
        out, scenario="none", duration_s=3600.0, paced=True, speed_factor=SPEED, gcs=True,
        plant_overrides={"wind": {"intensity": "none"}},
        autopilot_overrides={"gcs": {"listen_port": 0, "outputs": [f"127.0.0.1:{MONITOR_PORT}"], "param_file": "",
                                     "rates": {"sys_status_hz": 10.0}},  # (the breach lasts ~2 s of wall time)
                             "commander": {"disarm_preflight_s": 0.0}})
    monitor = Monitor(MONITOR_PORT)
    flight.start()
    port = int(GCS_LINE.search(flight.artifacts.autopilot_log.read_text()).group(1))
    g = GroundLink(("127.0.0.1", port))
    try:
        assert monitor.wait(lambda: "GLOBAL_POSITION_INT" in monitor.last and "SYS_STATUS" in monitor.last, 20.0)
        yield {"monitor": monitor, "gcs": g}
    finally:
        g.close()
        monitor.close()
        flight.stop_autopilot()
        flight.kill()


def upload(g: GroundLink, items: list[MissionItem], mission_type: int) -> int:
    """COUNT, answer each request (resent on silence); the MISSION_ACK's result."""
    msgs = [item_message(g.mav, it, 1, 1, mission_type=mission_type) for it in items]
    g.drain()
    kinds = ("MISSION_REQUEST_INT", "MISSION_ACK")
    for _ in range(5):
        g.send(g.mav.mission_count_encode(1, 1, len(msgs), mission_type))
        msg = g.expect(kinds, 1.5, where=lambda m: m.mission_type == mission_type)
        if msg is not None:
            break
    while msg is not None and msg.get_type() != "MISSION_ACK":
        g.send(msgs[msg.seq])
        msg = g.expect(kinds, 1.5, where=lambda m: m.mission_type == mission_type)
    assert msg is not None, "no MISSION_ACK"
    return msg.type


def param_set(g: GroundLink, name: str, value: float, ptype: int) -> None:
    for _ in range(5):
        g.send(g.mav.param_set_encode(1, 1, name.encode(), encode_value(value, ptype), ptype))
        if g.expect("PARAM_VALUE", 1.0, where=lambda m: m.param_id == name) is not None:
            return
    pytest.fail(f"no PARAM_VALUE echo for {name}")


def command(g: GroundLink, cmd: int, *params: float) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    for _ in range(3):
        g.send(g.mav.command_long_encode(1, 1, cmd, 0, *p))
        ack = g.expect("COMMAND_ACK", 1.0, where=lambda m: m.command == cmd)
        if ack is not None:
            return ack.result
    pytest.fail(f"no COMMAND_ACK for {cmd}")


def geofence_health(mon) -> bool:
    st = mon.last["SYS_STATUS"]
    return bool(st.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE)


def watch(mon, cond, timeout_s: float, seen: dict) -> bool:
    """``mon.wait`` that also records the highest relative altitude, the modes and the geofence health seen."""
    def step():
        _, _, alt = mon.position()
        seen["top_m"] = max(seen.get("top_m", -math.inf), alt)
        seen.setdefault("modes", set()).add(mon.custom_mode)
        seen.setdefault("health", set()).add(geofence_health(mon))
        return cond()
    return mon.wait(step, timeout_s)


def test_a_fence_breach_returns_to_the_closer_rally_point(vehicle):
    g, mon = vehicle["gcs"], vehicle["monitor"]
    lat, lon = HOME[:2]
    param_set(g, "GF_ACTION", 3, M.MAV_PARAM_TYPE_INT32)  # Return
    param_set(g, "RTL_RETURN_ALT", 4.0, M.MAV_PARAM_TYPE_REAL32)
    fence = [MissionItem(5003, MavFrame.GLOBAL_INT, 15.0, x_lat=lat, y_lon=lon, z_alt=0.0)]
    assert upload(g, fence, FENCE) == MissionResult.ACCEPTED
    rally = [MissionItem(5100, MavFrame.GLOBAL_RELATIVE_ALT, x_lat=north(10.0), y_lon=lon, z_alt=0.0, seq=0),
             MissionItem(5100, MavFrame.GLOBAL_RELATIVE_ALT, x_lat=north(-12.0), y_lon=lon, z_alt=0.0, seq=1)]
    assert upload(g, rally, RALLY) == MissionResult.ACCEPTED
    mission = [MissionItem(MavCmd.NAV_TAKEOFF, MavFrame.GLOBAL_RELATIVE_ALT_INT, param4=math.nan, x_lat=lat,
                           y_lon=lon, z_alt=3.0, seq=0),
               MissionItem(MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL_RELATIVE_ALT_INT, param4=math.nan, x_lat=north(30.0),
                           y_lon=lon, z_alt=3.0, seq=1)]
    assert upload(g, mission, 0) == MissionResult.ACCEPTED
    assert mon.wait(lambda: mon.last["SYS_STATUS"].onboard_control_sensors_enabled & M.MAV_SYS_STATUS_GEOFENCE, 5.0)
    assert command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(g, M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    seen: dict = {}
    assert watch(mon, lambda: mon.armed and mon.in_air, 20.0, seen)
    assert watch(mon, lambda: not mon.armed, 90.0, seen), mon.texts[-8:]
    breaches = [t for t in mon.texts if t.startswith("Geofence breached")]
    assert breaches == ["Geofence breached: outside the fence, returning"], mon.texts
    assert "Returning to rally point 0" in mon.texts
    assert RTL_MODE in seen["modes"] and seen["health"] == {True, False}  # unhealthy while outside
    assert mon.distance_m(north(10.0), lon) < 1.5  # landed at the rally point, not at home (10 m south)
    assert seen["top_m"] < 4.6  # the return altitude is RTL_RETURN_ALT above the rally point (at 0 m)
    assert mon.wait(lambda: geofence_health(mon), 5.0)  # on the ground the breach is over


def test_return_over_home_lands_without_climbing(vehicle):
    g, mon = vehicle["gcs"], vehicle["monitor"]
    time.sleep(1.0)  # at rest for the pre-arm check
    g.send(g.mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_ALL))
    param_set(g, "RTL_RETURN_ALT", 12.0, M.MAV_PARAM_TYPE_REAL32)
    assert command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED  # home: here
    assert command(g, M.MAV_CMD_NAV_TAKEOFF, *(math.nan,) * 7) == M.MAV_RESULT_ACCEPTED  # to MIS_TAKEOFF_ALT 2.5 m
    seen: dict = {}
    assert watch(mon, lambda: mon.position()[2] > 2.3, 20.0, seen)
    time.sleep(2.0)
    assert command(g, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    seen = {}
    assert watch(mon, lambda: not mon.armed, 60.0, seen), mon.texts[-8:]
    assert RTL_MODE in seen["modes"]
    assert seen["top_m"] < 3.1  # no climb to the 12 m return altitude
