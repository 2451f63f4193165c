"""QGroundControl's own message sequences against the real processes (docs/px4-interface.md §2.1, §3.1, §5).

One vehicle for the module: sitl-plant in paced lockstep (the wall clock's pace: QGroundControl's timeouts are
wall time) and the autopilot (gcs_tools.launch.TwoProcessFlight), its GCS stream sent to a pymavlink socket that
plays QGroundControl: sysid 255 / compid 190, a GCS HEARTBEAT every second, commands with QGC's 1.2 s ACK timeout
and its retries (only the message requests are retried, ``confirmation`` = attempt − 1), each action sent with the
exact fields QGC's PX4 plugin uses (cited per step). The tests run in file order and continue one session:

connect (AUTOPILOT_VERSION, PROTOCOL_VERSION, component metadata refused, every parameter, mission / fence / rally
download) → mode change by SET_MODE → Takeoff (NAV_TAKEOFF disarmed, then arm) → Pause → Go to location →
Orbit → Land → Start Mission (upload, Mission mode by SET_MODE, then arm) → RTL by SET_MODE. Last, on the same vehicle,
MAVProxy (a real ``mavproxy.py`` driven through stdin, docs/px4-interface.md §12.2) loads a QGC WPL 110 file with
``wp load``: its line 0 (home) must not be flown.

Fence and rally (mission_type 1/2) are downloaded the way QGC does once the vehicle declares MISSION_FENCE /
MISSION_RALLY (with AUTOPILOT_VERSION): until the geofence work lands they are not declared and the check only asks
for an orderly empty answer; with the bits it asks for the full transfer (it tightens by itself).
"""

from __future__ import annotations

import math
import struct
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.px4_params import qgc_setup_incomplete
from gcs_tools.launch import TwoProcessFlight
from mavproxy_client import MavProxy

#: QGroundControl flies a vehicle with these sequences only through its PX4 plugin, i.e. with the PX4 profile
#: (gcs.profile px4, the default: MAV_AUTOPILOT_PX4, SET_MODE, the setup parameters, PX4's NAV_TAKEOFF altitude).
QGC_PORT = 25230  # where the autopilot sends its stream; QGC listens (udpin) there (test ports 25000-25999)
MAVPROXY_PORT = 25231  # a second output, where MAVProxy listens
HOME = (47.397742, 8.545594, 488.0)  # the plant's default home
M_PER_DEG = 6371000.0 * math.pi / 180.0
ACK_TIMEOUT_S = 1.2  # QGC's MavCommandQueue ACK timeout
NAN = math.nan
HOLD, TAKEOFF, LAND, RTL, MISSION = 0x03040000, 0x02040000, 0x06040000, 0x05040000, 0x04040000
ORBIT = 0x01030000
CUSTOM_MODE_ENABLED, SAFETY_ARMED = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, M.MAV_MODE_FLAG_SAFETY_ARMED
#: QGC retries only these (MavCommandQueue::_shouldRetry)
RETRIED = {M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_PREFLIGHT_STORAGE,
           M.MAV_CMD_RUN_PREARM_CHECKS}


def offset(lat: float, lon: float, north_m: float, east_m: float) -> tuple[float, float]:
    return lat + north_m / M_PER_DEG, lon + east_m / (M_PER_DEG * math.cos(math.radians(lat)))


def int32_bits(value: float) -> int:
    """An INT32 parameter carried bytewise in PARAM_VALUE's float (PX4's encoding)."""
    return struct.unpack("<i", struct.pack("<f", value))[0]


class Qgc:
    """QGroundControl as the vehicle sees it: listens where the stream goes, answers from there, HEARTBEAT 1 Hz."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                               dialect="common")
        self.last: dict[str, object] = {}
        self.texts: list[str] = []
        self.inbox: list = []  # replies: COMMAND_ACK, PARAM_VALUE, MISSION_*, AUTOPILOT_VERSION
        self.cond = threading.Condition()
        self.lowest_m = math.inf
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._rx, daemon=True),
                         threading.Thread(target=self._heartbeats, daemon=True)]
        for t in self._threads:
            t.start()

    _REPLIES = {"COMMAND_ACK", "PARAM_VALUE", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_REQUEST_INT",
                "MISSION_REQUEST", "MISSION_ACK", "AUTOPILOT_VERSION", "MISSION_ITEM_REACHED"}

    def _rx(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is None or msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
                continue
            kind = msg.get_type()
            with self.cond:
                self.last[kind] = msg
                if kind == "STATUSTEXT":
                    self.texts.append(msg.text)
                elif kind == "GLOBAL_POSITION_INT":
                    self.lowest_m = min(self.lowest_m, msg.relative_alt * 1e-3)
                if kind in self._REPLIES:
                    self.inbox.append(msg)
                self.cond.notify_all()

    def _heartbeats(self) -> None:
        while not self._stop.is_set():
            self.send("heartbeat_send", M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
            self._stop.wait(1.0)

    def send(self, name: str, *args) -> None:
        with self._send_lock:
            getattr(self.conn.mav, name)(*args)

    def mark(self) -> int:
        with self.cond:
            return len(self.inbox)

    def expect(self, kind: str, timeout_s: float, where=lambda m: True, since: int | None = None):
        """The first ``kind`` reply (matching ``where``) after inbox position ``since`` (default: now)."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            i = len(self.inbox) if since is None else since
            while True:
                for msg in self.inbox[i:]:
                    if msg.get_type() == kind and where(msg):
                        return msg
                i = len(self.inbox)
                left = deadline - time.monotonic()
                if left <= 0 or not self.cond.wait(left):
                    if time.monotonic() >= deadline:
                        return None

    def expect_stream(self, kind: str, timeout_s: float):
        """The next streamed ``kind`` (not one received before this call)."""
        with self.cond:
            before = self.last.get(kind)
        assert self.wait(lambda: self.last.get(kind) is not before and kind in self.last, timeout_s), kind
        return self.last[kind]

    def wait(self, cond, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.cond:
                try:
                    if cond():
                        return True
                except KeyError:
                    pass
            time.sleep(0.05)
        return False

    # -- QGC's command queue -----------------------------------------------------------------------------
    def command_long(self, command: int, *params: float):
        """COMMAND_LONG as MavCommandQueue sends it: the ACK within 1.2 s, retried only for RETRIED commands."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(3 if command in RETRIED else 1):
            since = self.mark()
            self.send("command_long_send", 1, 1, command, attempt, *p)
            ack = self.expect("COMMAND_ACK", ACK_TIMEOUT_S, lambda m: m.command == command, since)
            if ack is not None:
                return ack
        return None

    def command_int(self, command: int, frame: int, p1: float, p2: float, p3: float, p4: float, lat: float,
                    lon: float, z: float):
        since = self.mark()
        x = 0x7FFFFFFF if math.isnan(lat) else int(round(lat * 1e7))
        y = 0x7FFFFFFF if math.isnan(lon) else int(round(lon * 1e7))
        self.send("command_int_send", 1, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
        return self.expect("COMMAND_ACK", ACK_TIMEOUT_S, lambda m: m.command == command, since)

    def set_mode(self, custom_mode: int) -> bool:
        """Vehicle::setFlightMode for PX4: the SET_MODE message (no ACK), base_mode = the current one's flags with
        CUSTOM_MODE_ENABLED; success = the HEARTBEAT shows it (FirmwarePlugin::_setFlightModeAndValidate: up to 3
        tries, 13 × 100 ms each)."""
        for _ in range(3):
            base = (self.heartbeat.base_mode & ~CUSTOM_MODE_ENABLED) | CUSTOM_MODE_ENABLED
            self.send("set_mode_send", 1, base, custom_mode)
            if self.wait(lambda: self.custom_mode == custom_mode, 1.3):
                return True
        return False

    def arm(self) -> bool:
        """Vehicle::setArmed → _armVehicleAndValidate: one COMPONENT_ARM_DISARM, then the HEARTBEAT within 1 s."""
        ack = self.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        return ack is not None and ack.result == M.MAV_RESULT_ACCEPTED and self.wait(lambda: self.armed, 1.0)

    # -- the vehicle as QGC shows it ---------------------------------------------------------------------------
    @property
    def heartbeat(self):
        return self.last["HEARTBEAT"]

    @property
    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & SAFETY_ARMED)

    @property
    def custom_mode(self) -> int:
        hb = self.last.get("HEARTBEAT")
        return hb.custom_mode if hb is not None else -1

    @property
    def in_air(self) -> bool:
        ess = self.last.get("EXTENDED_SYS_STATE")
        return ess is not None and ess.landed_state not in (M.MAV_LANDED_STATE_ON_GROUND, M.MAV_LANDED_STATE_UNDEFINED)

    def position(self) -> tuple[float, float, float, float]:
        """(lat °, lon °, altitude AMSL m, above home m)."""
        g = self.last["GLOBAL_POSITION_INT"]
        return g.lat * 1e-7, g.lon * 1e-7, g.alt * 1e-3, g.relative_alt * 1e-3

    def distance_m(self, lat: float, lon: float) -> float:
        la, lo, _, _ = self.position()
        return math.hypot((la - lat) * M_PER_DEG, (lo - lon) * M_PER_DEG * math.cos(math.radians(lat)))

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self.conn.close()


@pytest.fixture(scope="module")
def qgc(tmp_path_factory):
    out = tmp_path_factory.mktemp("qgc_sequence")
    flight = TwoProcessFlight(
        out, scenario="none", duration_s=3600.0, paced=True, speed_factor=1.0, gcs=True,
        plant_overrides={"wind": {"intensity": "none"}},
        autopilot_overrides={"gcs": {"listen_port": 0,
                                     "outputs": [f"127.0.0.1:{QGC_PORT}", f"127.0.0.1:{MAVPROXY_PORT}"]},
                             "commander": {"rtl_return_alt_m": 6.0, "disarm_land_s": 1.0}})
    client = Qgc(QGC_PORT)
    client.out = out
    flight.start()
    try:
        assert client.wait(lambda: "GLOBAL_POSITION_INT" in client.last and "HOME_POSITION" in client.last, 30.0)
        yield client
    finally:
        client.close()
        flight.stop_autopilot()
        flight.kill()


def on_the_ground(qgc: Qgc, timeout_s: float = 60.0) -> None:
    assert qgc.wait(lambda: not qgc.armed and not qgc.in_air, timeout_s), qgc.texts[-6:]


# ------------------------------------------------------------------------------------------------ connect
def test_connect_sequence_version_protocol_metadata(qgc):
    """InitialConnectStateMachine: REQUEST_MESSAGE(AUTOPILOT_VERSION), (PROTOCOL_VERSION), component metadata."""
    since = qgc.mark()
    ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    version = qgc.expect("AUTOPILOT_VERSION", 2.0, since=since)
    assert version is not None
    caps = version.capabilities
    assert caps & M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT and caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert caps & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    # PROTOCOL_VERSION (id 300, not in pymavlink's dialect: its frame is checked in test_gcs_telemetry)
    ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, 300)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    # COMPONENT_INFORMATION / COMPONENT_METADATA: refused at once, QGC falls back to its PX4 metadata
    for msgid in (395, 397):  # (ids newer than pymavlink 2.4.50's common)
        ack = qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, msgid, 0)
        assert ack is not None and ack.result in (M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED)


def test_connect_sequence_every_parameter_and_no_setup_popup(qgc):
    """PARAM_REQUEST_LIST, then PARAM_REQUEST_READ by index for the gaps (ParameterManager); then QGC's PX4 setup
    pages must all be complete (no "components require setup" popup, no missing parameter)."""
    cursor = qgc.mark()
    qgc.send("param_request_list_send", 1, 1)
    values: dict[int, object] = {}
    count, quiet_since = None, time.monotonic()
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and (count is None or len(values) < count):
        time.sleep(0.05)
        with qgc.cond:
            new, cursor = qgc.inbox[cursor:], len(qgc.inbox)
        for msg in new:
            if msg.get_type() == "PARAM_VALUE":
                count, quiet_since = msg.param_count, time.monotonic()
                values[msg.param_index] = msg
        if count is not None and time.monotonic() - quiet_since > 1.0:  # gaps: read them by index, as QGC
            for i in [i for i in range(count) if i not in values][:10]:
                qgc.send("param_request_read_send", 1, 1, b"", i)
            quiet_since = time.monotonic()
    assert count and len(values) == count and sorted(values) == list(range(count))
    decoded = {m.param_id: int32_bits(m.param_value) if m.param_type == M.MAV_PARAM_TYPE_INT32 else m.param_value
               for m in values.values()}
    assert qgc_setup_incomplete(decoded) == []


def _download(qgc: Qgc, mission_type: int):
    """PlanManager's read: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT each → MISSION_ACK."""
    since = qgc.mark()
    qgc.send("mission_request_list_send", 1, 1, mission_type)
    answer = None
    deadline = time.monotonic() + 2.0
    while answer is None and time.monotonic() < deadline:
        for kind in ("MISSION_COUNT", "MISSION_ACK"):
            answer = qgc.expect(kind, 0.1, lambda m: m.mission_type == mission_type, since)
            if answer is not None:
                break
    assert answer is not None, f"no answer to the download of mission_type {mission_type}"
    if answer.get_type() == "MISSION_ACK":
        return answer
    items = []
    for seq in range(answer.count):
        mark = qgc.mark()
        qgc.send("mission_request_int_send", 1, 1, seq, mission_type)
        item = qgc.expect("MISSION_ITEM_INT", 1.5, lambda m: m.seq == seq and m.mission_type == mission_type, mark)
        assert item is not None, (mission_type, seq)
        items.append(item)
    qgc.send("mission_ack_send", 1, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    return items


def test_connect_sequence_mission_fence_and_rally_download(qgc):
    assert _download(qgc, M.MAV_MISSION_TYPE_MISSION) == []  # no mission yet (and no home item: PX4 sends none)
    since = qgc.mark()
    assert qgc.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    caps = qgc.expect("AUTOPILOT_VERSION", 2.0, since=since).capabilities
    for mission_type, bit in ((M.MAV_MISSION_TYPE_FENCE, M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE),
                              (M.MAV_MISSION_TYPE_RALLY, M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)):
        got = _download(qgc, mission_type)
        if caps & bit:  # declared: QGC downloads it, a full transfer (empty plan: count 0)
            assert got == [], got
        else:  # not declared (before the geofence work): QGC would not ask; an orderly refusal or an empty plan
            assert got == [] or got.type in (M.MAV_MISSION_UNSUPPORTED, M.MAV_MISSION_INVALID), got


# ------------------------------------------------------------------------------------------------ flying
def test_mode_change_by_set_mode(qgc):
    """QGC's flight-mode menu (PX4 plugin): the SET_MODE message, success when the HEARTBEAT shows the mode."""
    assert qgc.custom_mode == HOLD
    assert qgc.set_mode(RTL), qgc.texts[-4:]  # selectable on the ground (PX4: with a home position)
    assert not qgc.armed
    assert qgc.set_mode(HOLD)


def test_takeoff_is_sent_disarmed_then_arms(qgc):
    """QGC's Takeoff (Vehicle::guidedModeTakeoff, PX4 plugin): NAV_TAKEOFF p1 −1, p4–p6 NaN, p7 = the takeoff
    altitude AMSL, sent disarmed; on ACCEPTED QGC arms once. The vehicle climbs to p7."""
    _, _, amsl, _ = qgc.position()
    ack = qgc.command_long(M.MAV_CMD_NAV_TAKEOFF, -1.0, 0.0, 0.0, NAN, NAN, NAN, amsl + 6.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, qgc.texts[-4:]
    assert qgc.wait(lambda: qgc.custom_mode == TAKEOFF, 1.0) and not qgc.armed
    assert qgc.arm(), qgc.texts[-4:]
    assert qgc.wait(lambda: qgc.position()[3] > 2.5, 20.0), qgc.texts[-4:]


def test_pause_holds_where_the_vehicle_is(qgc):
    """QGC's Pause (guidedModePause → PX4 plugin pauseVehicle): DO_REPOSITION COMMAND_LONG p1 −1, p2 1 (change
    mode), p3 0, p4–p7 NaN. Hold where the vehicle is (braking), not at the takeoff altitude."""
    ack = qgc.command_long(M.MAV_CMD_DO_REPOSITION, -1.0, 1.0, 0.0, NAN, NAN, NAN, NAN)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    paused_at = qgc.position()[3]
    assert qgc.wait(lambda: qgc.custom_mode == HOLD, 1.0)
    assert qgc.wait(lambda: abs(qgc.last["GLOBAL_POSITION_INT"].vz) < 5, 20.0)  # (cm/s) braked to rest
    time.sleep(0.5)
    held = qgc.position()[3]
    assert paused_at - 0.5 < held < min(paused_at + 2.0, 5.5), (paused_at, held)  # stopped short of 6 m
    time.sleep(1.0)
    assert abs(qgc.position()[3] - held) < 0.3


def test_go_to_location(qgc):
    """QGC's Go to location (guidedModeGotoLocation, PX4): DO_REPOSITION COMMAND_INT, frame MAV_FRAME_GLOBAL,
    p1 −1, p2 1, p3 0, p4 NaN, x/y the clicked point, z = the vehicle's current altitude AMSL."""
    lat, lon, amsl, _ = qgc.position()
    target = offset(HOME[0], HOME[1], 12.0, 0.0)
    # without MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (p2 bit 0) PX4 does not take it
    ack = qgc.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL, -1.0, 0.0, 0.0, NAN, *target, amsl)
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
    ack = qgc.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL, -1.0, 1.0, 0.0, NAN, *target, amsl)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert qgc.wait(lambda: qgc.distance_m(*target) < 1.0, 30.0), qgc.distance_m(*target)
    assert abs(qgc.position()[2] - amsl) < 0.5 and qgc.custom_mode == HOLD


def test_orbit(qgc):
    """QGC's Orbit (guidedModeOrbit, PX4): DO_ORBIT COMMAND_INT, frame GLOBAL, p1 radius (m), p2 NaN (default
    speed), p3 5 (ORBIT_YAW_BEHAVIOUR_UNCHANGED), p4 NaN, x/y the centre, z = altitude AMSL."""
    _, _, amsl, _ = qgc.position()
    centre = offset(HOME[0], HOME[1], 12.0, 5.0)
    ack = qgc.command_int(M.MAV_CMD_DO_ORBIT, M.MAV_FRAME_GLOBAL, 5.0, NAN, 5.0, NAN, *centre, amsl)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, qgc.texts[-4:]
    assert qgc.wait(lambda: qgc.custom_mode == ORBIT, 1.0)
    assert qgc.wait(lambda: abs(qgc.distance_m(*centre) - 5.0) < 0.5, 20.0)
    # a positive radius orbits clockwise (the bearing from the centre increases): a quarter turn, on the circle
    radii, turned, last = [], 0.0, None
    deadline = time.monotonic() + 60.0
    while turned < math.pi / 2 and time.monotonic() < deadline and qgc.custom_mode == ORBIT:
        lat, lon, _, _ = qgc.position()
        radii.append(qgc.distance_m(*centre))
        bearing = math.atan2((lon - centre[1]) * math.cos(math.radians(lat)), lat - centre[0])
        turned += math.remainder(bearing - last, 2 * math.pi) if last is not None else 0.0
        last = bearing
        time.sleep(0.2)
    assert turned >= math.pi / 2, turned
    assert max(abs(r - 5.0) for r in radii) < 0.6, (min(radii), max(radii))
    assert qgc.custom_mode == ORBIT


def test_land(qgc):
    """QGC's Land (guidedModeLand, PX4 plugin): SET_MODE AUTO.LAND; lands where it is and disarms."""
    lat, lon, _, _ = qgc.position()
    assert qgc.set_mode(LAND)
    on_the_ground(qgc, 40.0)
    assert qgc.distance_m(lat, lon) < 2.0 and abs(qgc.position()[3]) < 0.3


def test_start_mission_then_rtl(qgc):
    """QGC's Start Mission (PX4 plugin startMission): upload, SET_MODE Mission, then arm; the mission is flown
    from item 0. Then QGC's RTL (guidedModeRTL): SET_MODE AUTO.RTL, home and land."""
    here = qgc.position()[:2]  # (where the Land left it)
    last = offset(*here, 4.0, 5.0)
    items = [(M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, NAN, *here, 4.0),
             (M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, NAN, *offset(*here, 0.0, 5.0), 4.0),
             (M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, NAN, *last, 4.0)]
    since = qgc.mark()
    qgc.send("mission_count_send", 1, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
    for seq, (cmd, p1, p2, p4, lat, lon, alt) in enumerate(items):
        req = qgc.expect("MISSION_REQUEST_INT", 1.5, lambda m, s=seq: m.seq == s, since)
        assert req is not None, seq
        qgc.send("mission_item_int_send", 1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, p1, p2, 0.0,
                 p4, int(round(lat * 1e7)), int(round(lon * 1e7)), alt, M.MAV_MISSION_TYPE_MISSION)
    ack = qgc.expect("MISSION_ACK", 1.5, since=since)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    since = qgc.mark()
    assert qgc.set_mode(MISSION), qgc.texts[-4:]
    assert qgc.arm(), qgc.texts[-4:]
    # home is where it armed (PX4): the last test landed it away from the plant's start
    home = qgc.expect_stream("HOME_POSITION", 5.0)
    home_lat, home_lon = home.latitude * 1e-7, home.longitude * 1e-7
    for seq in range(len(items)):
        assert qgc.expect("MISSION_ITEM_REACHED", 40.0, lambda m, s=seq: m.seq == s, since) is not None, \
            (seq, qgc.texts[-6:])
    assert qgc.distance_m(*last) < 1.5 and abs(qgc.position()[3] - 4.0) < 0.5
    assert qgc.set_mode(RTL), qgc.texts[-4:]
    on_the_ground(qgc, 60.0)
    assert qgc.distance_m(home_lat, home_lon) < 1.5 and qgc.lowest_m > -0.3
    assert not any("Failsafe" in t for t in qgc.texts), qgc.texts


def test_mavproxy_wp_load_does_not_fly_the_files_home_line(qgc):
    """MAVProxy's ``wp load`` uploads a QGC WPL 110 file as it is, line 0 (home: frame GLOBAL, current 1, the
    ground's AMSL) included. That item is the planned home: the mission starts at item 1 — no descent to the
    ground at home after the climb (issue 10 §4)."""
    on_the_ground(qgc)
    home = qgc.expect_stream("HOME_POSITION", 5.0)
    lat0, lon0, alt0 = home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3
    north = offset(lat0, lon0, 6.0, 0.0)
    rows = [(0, 1, 0, 16, 0, 0, 0, 0, lat0, lon0, alt0),
            (1, 0, 3, 22, 0, 0, 0, 0, lat0, lon0, 4.0),
            (2, 0, 3, 16, 0, 0, 0, 0, *north, 4.0),
            (3, 0, 3, 21, 0, 0, 0, 0, *north, 0.0)]
    wpl = qgc.out / "mission.waypoints"
    wpl.write_text("QGC WPL 110\n" + "".join(
        "\t".join([str(seq), str(cur), str(frame), str(cmd), *(f"{p:.6f}" for p in ps[:4]), f"{ps[4]:.8f}",
                   f"{ps[5]:.8f}", f"{ps[6]:.6f}", "1"]) + "\n" for seq, cur, frame, cmd, *ps in rows))
    state = qgc.out / "mavproxy"
    state.mkdir(exist_ok=True)
    mavproxy = MavProxy(MAVPROXY_PORT, state, "--source-system=254", state_dir=state)
    try:
        assert mavproxy.wait_for("Detected vehicle", 20.0) or mavproxy.wait_for("online system", 1.0), \
            mavproxy.lines[-10:]
        since = qgc.mark()
        mavproxy.send(f"wp load {wpl}")
        assert mavproxy.wait_for("Sent all 4 waypoints", 20.0) or mavproxy.wait_for("Loaded 4", 1.0), \
            mavproxy.lines[-10:]
        assert qgc.wait(lambda: qgc.last["MISSION_CURRENT"].total == 4, 5.0)
    finally:
        mavproxy.close()
    ack = qgc.command_long(M.MAV_CMD_MISSION_START, 0, 0)  # (pymavlink's set_mode_auto: PX4 arms and starts)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, qgc.texts[-4:]
    assert qgc.wait(lambda: qgc.armed, 2.0) or qgc.arm()
    assert qgc.wait(lambda: qgc.position()[3] > 2.0, 20.0), qgc.texts[-4:]
    qgc.lowest_m = math.inf  # from here on it must stay up until the landing at the last item
    assert qgc.wait(lambda: qgc.distance_m(*north) < 1.5, 30.0)
    assert qgc.lowest_m > 1.5  # never back down to the ground at home (the file's line 0)
    on_the_ground(qgc, 40.0)
    reached = sorted({m.seq for m in qgc.inbox[since:] if m.get_type() == "MISSION_ITEM_REACHED"})
    assert reached == [1, 2, 3], reached
    assert qgc.distance_m(*north) < 1.5
