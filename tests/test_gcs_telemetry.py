"""GCS link and telemetry: stream scheduler, message contents, commands, several ground stations, bad input.

The vehicle is the real one (autopilot.core.VehicleCore: commander, FxtESO-ASMC, battery) flying the real plant
(gcs_tools.inprocess.InProcessFlight, as the in-process runner does) in one thread at 5x real time; the ground
stations are pymavlink sockets talking to its real GCS UDP socket (autopilot.mavlink.gcs) on loopback.
"""

from __future__ import annotations

import math
import socket
import struct
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.router import Router
from autopilot.config import GcsRates, load_config
from autopilot.control.types import Measurement
from autopilot.mavlink.gcs import GcsLink, GroundStationLink
from autopilot.mavlink.params import ParamStore
from autopilot.mavlink.service import PROTOCOL_CAPABILITIES
from mavharness import GroundLink, make_encoder
from autopilot.mavlink.telemetry import MIN_INTERVAL_S, STREAMS, StreamScheduler
from sitl_common.mavlink_wire import crc_x25
from autopilot.vehicle.modes import FlightMode, decode_custom_mode
from autopilot.vehicle.vehicle import GpsFix, Vehicle
from sitl_plant.config import load_config as plant_config
from gcs_tools.inprocess import InProcessFlight
from sitl_plant.plant import Plant

HOME = (47.397742, 8.545594, 488.0)  # the plant's default home (PX4's)
OUTPUT_PORT = 25140  # a listening "QGroundControl" for the outputs test (test port range 25000-25999)


class SimVehicle:
    """Plant + vehicle core + GroundStationLink in one thread, paced at ``speed`` x real time."""

    def __init__(self, tmp_path, *, wind=(0.0, 0.0, 0.0), outputs=(), speed=5.0, autopilot=None):
        pc = plant_config(overrides={"wind": {"intensity": "none", "mean_ned_mps": list(wind)}})
        tree = {"gcs": {"listen_host": "127.0.0.1", "listen_port": 0, "outputs": list(outputs)},
                "commander": {"disarm_preflight_s": 0.0}}
        for key, value in (autopilot or {}).items():
            tree.setdefault(key, {}).update(value)
        self.config = load_config(overrides=tree)
        self.flight = InProcessFlight(pc, self.config, keep_ticks=False)
        self.core = self.flight.core
        self.router = Router(log=lambda text: None)
        self.store = ParamStore(self.config, tmp_path / "params.json")
        self.gcs = GroundStationLink(self.config, self.router, lambda: self.core.vehicle, store=self.store,
                                     mission=self.core.mission, log=lambda text: None)
        self.core.gcs = self.gcs
        self.address = self.gcs.link.address
        self.speed = speed
        self.lock = threading.Lock()  # held while a tick runs (tests read vehicle state under it)
        self.stop = threading.Event()
        self.tick_wall_s: list[float] = []
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        dt = 0.01
        t0 = time.monotonic()
        k = 0
        while not self.stop.is_set():
            with self.lock:
                w0 = time.perf_counter()
                self.flight.tick()
                self.tick_wall_s.append(time.perf_counter() - w0)
                now = time.monotonic()
                for msg, peer in self.gcs.link.receive(64):
                    self.router.dispatch(msg, peer, now)
                self.router.poll(now)
            k += 1
            sleep = t0 + k * dt / self.speed - time.monotonic()
            if sleep > 0:
                time.sleep(sleep)

    @property
    def vehicle(self) -> Vehicle:
        return self.core.vehicle

    @property
    def plant(self) -> Plant:
        return self.flight.plant

    def wait(self, cond, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if cond(self.vehicle):
                    return True
            time.sleep(0.02)
        return False

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5.0)
        self.gcs.close()


@pytest.fixture
def sim(tmp_path):
    s = SimVehicle(tmp_path)
    yield s
    s.close()


@pytest.fixture
def gcs(sim):
    g = GroundLink(sim.address)
    g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))  # speak first
    yield g
    g.close()


def command(g, cmd, *params, timeout_s=2.0):
    p = list(params) + [0.0] * (7 - len(params))
    g.send(g.mav.command_long_encode(1, 1, cmd, 0, *p))
    return g.expect("COMMAND_ACK", timeout_s, where=lambda m: m.command == cmd)


def takeoff_above_home(g, alt_m: float, timeout_s: float = 2.0):
    """NAV_TAKEOFF as COMMAND_INT in GLOBAL_RELATIVE_ALT_INT: above home in either profile (a COMMAND_LONG's param7
    is AMSL for PX4)."""
    g.send(g.mav.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0,
                                    math.nan, 2**31 - 1, 2**31 - 1, alt_m))
    return g.expect("COMMAND_ACK", timeout_s, where=lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF)


def expect_all(g, wanted: dict, timeout_s: float = 3.0) -> dict:
    """The first message of each type in ``wanted`` (type -> predicate) arriving within ``timeout_s``, in any order."""
    found: dict = {}
    deadline = time.monotonic() + timeout_s
    while len(found) < len(wanted) and (left := deadline - time.monotonic()) > 0:
        for msg in g.receive(left):
            kind = msg.get_type()
            if kind in wanted and kind not in found and wanted[kind](msg):
                found[kind] = msg
    return found


def collect(g, seconds: float) -> dict[str, list]:
    out: dict[str, list] = {}
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        for msg in g.receive(left):
            out.setdefault(msg.get_type(), []).append(msg)
    return out


# ------------------------------------------------------------------------------------------------ scheduler
def test_scheduler_intervals_and_bounded_sends():
    s = StreamScheduler(GcsRates())
    att = M.MAVLINK_MSG_ID_ATTITUDE
    assert s.interval_us(att) == 50_000 and s.interval_us(M.MAVLINK_MSG_ID_HEARTBEAT) == 1_000_000
    assert s.set_interval(att, 2_000, 0.0) == M.MAV_RESULT_ACCEPTED and s.interval_us(att) == MIN_INTERVAL_S * 1e6
    assert s.set_interval(att, -1, 0.0) == M.MAV_RESULT_ACCEPTED and s.interval_us(att) == -1
    assert s.set_interval(att, 0, 0.0) == M.MAV_RESULT_ACCEPTED and s.interval_us(att) == 50_000
    assert s.set_interval(att, -5, 0.0) == M.MAV_RESULT_DENIED
    assert s.set_interval(att, math.nan, 0.0) == M.MAV_RESULT_DENIED
    assert s.set_interval(M.MAVLINK_MSG_ID_PARAM_VALUE, 100_000, 0.0) == M.MAV_RESULT_DENIED  # not a stream
    assert s.interval_us(M.MAVLINK_MSG_ID_PARAM_VALUE) == 0
    # one call sends each stream at most once, however long the loop stalled; no burst afterwards
    on = sorted(st.name for st in STREAMS if st.name != "HIGHRES_IMU")  # (off unless asked for)
    assert sorted(s.due(0.0)) == on
    assert s.due(0.001) == []
    assert sorted(s.due(1000.0)) == on
    assert s.due(1000.001) == []
    # counts over 10 s of 1 ms polls follow the rates
    sent: dict[str, int] = {}
    for i in range(1, 10_001):
        for name in s.due(1000.0 + i * 1e-3):
            sent[name] = sent.get(name, 0) + 1
    assert sent["ATTITUDE"] == 200 and sent["HEARTBEAT"] == 10 and sent["HOME_POSITION"] == 5
    # a parameter change of a default drops that stream's override only
    s.set_interval(att, 10_000, 0.0)
    s.set_interval(M.MAVLINK_MSG_ID_VFR_HUD, 10_000, 0.0)
    s.set_rates(GcsRates(attitude_hz=5.0))
    assert s.interval_us(att) == 200_000 and s.interval_us(M.MAVLINK_MSG_ID_VFR_HUD) == 10_000
    s.set_rates(GcsRates(wind_cov_hz=0.0))
    assert s.interval_us(M.MAVLINK_MSG_ID_WIND_COV) == -1


# ------------------------------------------------------------------------------------------------ streams
def test_every_stream_arrives_with_sane_content(sim, gcs):
    assert sim.wait(lambda v: v.commander.origin is not None)  # origin from the first 10 GPS fixes (1 s)
    got = collect(gcs, 2.5)
    for stream in STREAMS:
        if stream.name not in ("MISSION_CURRENT", "HIGHRES_IMU"):  # (HIGHRES_IMU: off unless asked for)
            assert stream.name in got, stream.name
    assert "MISSION_CURRENT" in got
    assert len(got["ATTITUDE"]) > 3 * len(got["GPS_RAW_INT"])  # rates differ as configured
    hb = got["HEARTBEAT"][-1]
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)  # the px4 profile (default)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert decode_custom_mode(hb.custom_mode) == (4, 3)  # PX4 AUTO.LOITER: Hold
    assert hb.system_status == M.MAV_STATE_STANDBY
    st = got["SYS_STATUS"][-1]
    must = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_GPS
            | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_SENSOR_BATTERY)
    for field in ("present", "enabled", "health"):
        assert getattr(st, f"onboard_control_sensors_{field}") & must == must, field
    assert 16_000 < st.voltage_battery < 17_000 and st.battery_remaining == 100  # 4S LiPo, full
    bat = got["BATTERY_STATUS"][-1]
    assert len(set(bat.voltages[:4])) == 1 and abs(bat.voltages[0] * 4 - st.voltage_battery) < 8
    assert bat.voltages[4] == 0xFFFF and bat.battery_remaining == 100
    gps = got["GPS_RAW_INT"][-1]
    assert gps.fix_type == 3 and gps.satellites_visible == 10  # what the plant's HIL_GPS says
    home = got["HOME_POSITION"][-1]
    gpos = got["GLOBAL_POSITION_INT"][-1]
    for lat, lon, alt_mm in ((home.latitude, home.longitude, home.altitude), (gpos.lat, gpos.lon, gpos.alt)):
        assert abs(lat * 1e-7 - HOME[0]) < 2e-6 and abs(lon * 1e-7 - HOME[1]) < 3e-6  # ~0.2 m
        assert abs(alt_mm * 1e-3 - HOME[2]) < 0.5
    assert abs(gpos.relative_alt) < 100  # on the ground at home: < 10 cm
    assert got["EXTENDED_SYS_STATE"][-1].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    att = got["ATTITUDE"][-1]
    assert abs(att.roll) < 0.02 and abs(att.pitch) < 0.02
    q = got["ATTITUDE_QUATERNION"][-1]
    assert abs(q.q1 ** 2 + q.q2 ** 2 + q.q3 ** 2 + q.q4 ** 2 - 1.0) < 1e-5
    lpos = got["LOCAL_POSITION_NED"][-1]
    assert abs(lpos.z) < 0.05 and abs(lpos.vz) < 0.1
    assert got["SYSTEM_TIME"][-1].time_unix_usec > 1.6e15
    wind = got["WIND_COV"][-1]
    assert math.isnan(wind.wind_x)  # no wind estimate on the ground
    mc = got["MISSION_CURRENT"][-1]
    assert mc.total == 0


def test_flight_states_in_heartbeat_extended_state_and_statustext(sim, gcs):
    assert sim.wait(lambda v: v.commander.prearm_failure() is None)
    ack = command(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    got = expect_all(gcs, {"HEARTBEAT": lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED,
                           "STATUSTEXT": lambda m: m.text == "Armed"}, 2.0)
    assert len(got) == 2 and got["HEARTBEAT"].system_status == M.MAV_STATE_ACTIVE
    assert takeoff_above_home(gcs, 6.0).result == 0
    hb = gcs.expect("HEARTBEAT", 2.0, where=lambda m: decode_custom_mode(m.custom_mode) == (4, 2))  # TAKEOFF
    assert hb is not None
    ess = gcs.expect("EXTENDED_SYS_STATE", 5.0, where=lambda m: m.landed_state == M.MAV_LANDED_STATE_IN_AIR)
    assert ess is not None
    gpos = gcs.expect("GLOBAL_POSITION_INT", 10.0, where=lambda m: m.relative_alt > 5_800)
    assert gpos is not None and gpos.relative_alt < 6_300  # 6 m above home, not more
    vfr = gcs.expect("VFR_HUD", 2.0)
    assert 30 <= vfr.throttle <= 90 and abs(vfr.alt - (HOME[2] + 6.0)) < 0.5
    assert command(gcs, M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == 0
    assert gcs.expect("EXTENDED_SYS_STATE", 5.0, where=lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING)
    assert gcs.expect("HEARTBEAT", 25.0, where=lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert sim.vehicle.battery.state.remaining < 1.0  # the flight drained the battery


def test_wind_cov_reports_the_wind_the_vehicle_feels(tmp_path):
    wind = (4.0, -3.0, 0.0)
    sim = SimVehicle(tmp_path, wind=wind, speed=8.0)
    g = GroundLink(sim.address)
    try:
        assert sim.wait(lambda v: v.commander.prearm_failure() is None)
        with sim.lock:
            assert sim.vehicle.commander.arm() == 0 and sim.vehicle.commander.takeoff(8.0) == 0
        assert sim.wait(lambda v: v.commander.mode is FlightMode.HOLD and v.commander.in_air, 30.0)
        time.sleep(1.5)  # 12 s of hover at 8x: filters and the hover-thrust estimate settle
        g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
        got = collect(g, 1.0)["WIND_COV"]
        w = np.array([[m.wind_x, m.wind_y, m.wind_z] for m in got])
        np.testing.assert_allclose(w.mean(axis=0), wind, atol=0.8)
        assert all(0.0 <= m.var_horiz < 1.0 for m in got) and abs(got[-1].wind_alt - (HOME[2] + 8.0)) < 0.5
    finally:
        g.close()
        sim.close()


def test_set_message_interval_and_request_message(sim, gcs):
    att = M.MAVLINK_MSG_ID_ATTITUDE
    assert command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, att, -1).result == M.MAV_RESULT_ACCEPTED
    collect(gcs, 0.2)
    assert "ATTITUDE" not in collect(gcs, 0.6)
    assert command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT, 20_000).result == 0
    assert command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, att, 0).result == 0  # back to the default
    got = collect(gcs, 1.0)
    assert len(got["GPS_RAW_INT"]) > len(got["ATTITUDE"]) * 1.5  # 50 Hz now against 20 Hz
    gcs.send(gcs.mav.command_long_encode(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, att, 0, 0, 0, 0, 0, 0))
    iv = gcs.expect("MESSAGE_INTERVAL", 2.0)
    assert iv.message_id == att and iv.interval_us == 50_000
    assert command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_PARAM_VALUE, 1000).result == \
        M.MAV_RESULT_DENIED
    # REQUEST_MESSAGE: the ACK, then the message to the requester
    ack = command(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ver = gcs.expect("AUTOPILOT_VERSION", 2.0)
    need = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
    assert ver.capabilities == PROTOCOL_CAPABILITIES and ver.capabilities & need == need
    assert ver.flight_sw_version >> 8 == 0x010F00  # the PX4 interface emulated: 1.15.0
    assert ver.middleware_sw_version >> 8 == 0x000100  # the project's own: 0.1.0
    assert command(gcs, M.MAV_CMD_REQUEST_MESSAGE, 12345).result == M.MAV_RESULT_DENIED
    assert command(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE).result == 0
    assert gcs.expect("EXTENDED_SYS_STATE", 1.0) is not None
    assert command(gcs, 31999).result == M.MAV_RESULT_UNSUPPORTED  # anything else


def _raw_frames(sock: socket.socket, seconds: float) -> list[bytes]:
    frames, deadline = [], time.monotonic() + seconds
    sock.settimeout(0.05)
    while time.monotonic() < deadline:
        try:
            frames.append(sock.recv(65535))
        except socket.timeout:
            pass
    return frames


def test_protocol_version_frame_is_valid_mavlink2(sim):
    """PROTOCOL_VERSION (id 300) is not in pymavlink 2.4.50's dialect: check the frame byte by byte."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    mav = make_encoder(255, 190)
    try:
        msg = mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_PROTOCOL_VERSION, 0, 1, 0, 0, 0, 0, 0, 0)
        sock.sendto(msg.pack(mav), sim.address)
        frames = [f for f in _raw_frames(sock, 1.0) if f[0] == 0xFD and f[7] | f[8] << 8 | f[9] << 16 == 300]
        assert frames, "no PROTOCOL_VERSION"
        f = frames[0]
        plen = f[1]
        assert len(f) == 10 + plen + 2
        assert struct.unpack_from("<H", f, 10 + plen)[0] == crc_x25(f[1:10 + plen], 217)
        payload = f[10:10 + plen] + bytes(22 - plen)
        assert struct.unpack_from("<HHH", payload) == (200, 100, 200)
    finally:
        sock.close()


def test_timesync_is_answered(sim, gcs):
    gcs.send(gcs.mav.timesync_encode(0, 123456789))
    ts = gcs.expect("TIMESYNC", 2.0)
    assert ts is not None and ts.ts1 == 123456789 and ts.tc1 > 0
    with sim.lock:
        assert abs(ts.tc1 * 1e-9 - sim.vehicle.t_s) < 1.0  # vehicle (simulated) time, as PX4 in SITL


def test_several_ground_stations_and_outputs(tmp_path):
    qgc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # a configured output, listening like QGC
    qgc.bind(("127.0.0.1", OUTPUT_PORT))
    sim = SimVehicle(tmp_path, outputs=(f"127.0.0.1:{OUTPUT_PORT}",))
    a, b = GroundLink(sim.address), GroundLink(sim.address, system_id=254)
    try:
        for g in (a, b):  # both speak first, both get answers and the stream
            g.send(g.mav.param_request_read_encode(1, 1, b"NOM_MASS", -1))
            pv = g.expect("PARAM_VALUE", 2.0)
            assert pv is not None and pv.param_id == "NOM_MASS"
        got_a = collect(a, 1.2)
        collect(b, 0.1)  # drain b
        assert "ATTITUDE" in got_a and "HEARTBEAT" in got_a and "ATTITUDE" in collect(b, 0.5)
        dec = M.MAVLink(None)
        types = {m.get_type() for f in _raw_frames(qgc, 1.2) for m in (dec.parse_buffer(f) or [])}
        assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"} <= types  # the output never spoke
        # one PARAM_SET: the echo reaches every ground station (broadcast), the value is live
        a.send(a.mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", 4.0, M.MAV_PARAM_TYPE_REAL32))
        assert b.expect("PARAM_VALUE", 2.0, where=lambda m: m.param_id == "MPC_XY_CRUISE").param_value == 4.0
        assert sim.wait(lambda v: v.config.guidance.cruise_speed_mps == 4.0)
        stats = sim.gcs.link.stats()
        assert len(stats["peers"]) == 2 and stats["outputs"] == [f"127.0.0.1:{OUTPUT_PORT}"]
        # SET_MESSAGE_INTERVAL is per ground station: a turns ATTITUDE off and HIGHRES_IMU on (MAVSDK's
        # set_rate_imu), b keeps the defaults
        assert command(a, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1).result == 0
        assert command(a, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, 1e6 / 200).result == 0
        collect(a, 0.2), collect(b, 0.2)
        got_a, got_b = collect(a, 1.0), collect(b, 0.5)
        assert "ATTITUDE" not in got_a and "ATTITUDE" in got_b and "HIGHRES_IMU" not in got_b
        imu = got_a["HIGHRES_IMU"]
        assert len(imu) > 20  # 200 Hz asked, the 100 Hz loop's rate at most (5x real time here)
        assert abs(imu[-1].zacc + 9.81) < 0.5 and abs(imu[-1].pressure_alt - HOME[2]) < 1.0  # at rest at home
        a.send(a.mav.command_long_encode(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE,
                                         0, 0, 0, 0, 0, 0))
        assert a.expect("MESSAGE_INTERVAL", 2.0).interval_us == -1
    finally:
        for g in (a, b):
            g.close()
        sim.close()
        qgc.close()


def test_gcs_heartbeat_liveness_and_peer_expiry():
    now = [100.0]
    config = load_config(overrides={"gcs": {"listen_host": "127.0.0.1", "listen_port": 0, "outputs": [],
                                            "peer_timeout_s": 5.0}})
    link = GcsLink(config.gcs, clock=lambda: now[0], log=lambda t: None)
    g = GroundLink(link.address)
    api = GroundLink(link.address, system_id=245, component_id=190)
    try:
        api.send(api.mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        time.sleep(0.05)
        assert list(link.receive()) == []  # heartbeats are consumed by the link ...
        assert not link.gcs_alive(now[0], 10.0)  # ... and only a GCS's counts
        g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
        time.sleep(0.05)
        list(link.receive())
        assert link.gcs_alive(now[0], 10.0) and len(link.peers) == 2
        now[0] += 9.9
        assert link.gcs_alive(now[0], 10.0)
        link.expire(now[0])
        assert link.peers == {}  # silent for 9.9 s > peer_timeout_s: no longer sent to
        now[0] += 0.2
        assert not link.gcs_alive(now[0], 10.0)
    finally:
        g.close()
        api.close()
        link.close()


def test_mavlink1_input_is_answered_and_garbage_is_counted(sim):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    try:
        from pymavlink.dialects.v10 import common as M1

        enc1 = M1.MAVLink(None, srcSystem=255, srcComponent=190)
        frame = enc1.param_request_read_encode(1, 1, b"NOM_MASS", -1).pack(enc1)
        assert frame[0] == 0xFE
        for junk in (b"\x00" * 40, bytes(range(256)), b"\xfd\x09" + b"\x00" * 5, frame[:-2] + b"\x00\x00"):
            sock.sendto(junk, sim.address)
        sock.sendto(frame, sim.address)
        dec = M.MAVLink(None)
        values = [m for f in _raw_frames(sock, 1.0) for m in (dec.parse_buffer(f) or [])
                  if m.get_type() == "PARAM_VALUE"]
        assert values and values[0].param_id == "NOM_MASS"
        link = sim.gcs.link
        assert link.counters["v1_frames"] == 1
        assert sum(link.decoder.drops.values()) + link.counters["v1_bad"] >= 3
    finally:
        sock.close()


# ------------------------------------------------------------------------------------------------ live gains
def test_live_gain_change_keeps_the_estimate_and_the_hover(tmp_path):
    """A PARAM_SET of ASMC and FxtESO gains mid-hover rebuilds the controller with its state carried over."""
    plant = Plant(plant_config(overrides={"wind": {"intensity": "none", "mean_ned_mps": [0.0, 0.0, 0.0]}}))
    config = load_config(overrides={"commander": {"disarm_preflight_s": 0.0}})
    vehicle = Vehicle(config)
    store = ParamStore(config, on_change=lambda new, spec: vehicle.reconfigure(new))
    z = []

    def fly(n):
        for _ in range(n):
            meas = plant.measure()
            step = vehicle.tick(meas.t_s, Measurement(meas.t_s, meas.position_ned_m, meas.euler_rad,
                                                      meas.gyro_rad_s, meas.accel_mps2), gcs_link_alive=False)
            plant.step(step.motor_speeds_rad_s)
            vehicle.after_tick()
            z.append(plant.truth.position_ned_m[2])

    fly(50)
    assert vehicle.commander.arm() == 0 and vehicle.commander.takeoff(5.0) == 0
    fly(900)
    before = vehicle.controller
    z1_before = [o.z1 for o in before.observers]
    assert store.set("ASMC_LAM_Z", 3.0).accepted and store.set("ESO_K1_Z", 40.0).accepted
    assert vehicle.controller is before  # applied after the tick, not in the middle of the handler
    fly(1)
    assert vehicle.controller is not before and vehicle.rebuilds == 1  # two writes, one rebuild
    assert vehicle.controller.position.channels[2].lam == 3.0
    assert [o.z1 for o in vehicle.controller.observers] != [0.0] * 6
    np.testing.assert_allclose([o.z1 for o in vehicle.controller.observers], z1_before, atol=0.05)
    k = len(z)
    fly(300)
    assert max(abs(v + 5.0) for v in z[k:]) < 0.05  # no transient: the hover holds within 5 cm


def test_omega_max_is_saved_for_the_next_start_not_applied_in_flight(tmp_path):
    """MOT_OMEGA_MAX is also the HIL normalisation controls = Ω/Ω_max, which must match the plant's: a PARAM_SET
    is echoed and saved, but the running allocator keeps the Ω_max the flight started with."""
    sim = SimVehicle(tmp_path)
    g = GroundLink(sim.address)
    try:
        g.send(g.mav.param_set_encode(1, 1, b"MOT_OMEGA_MAX", 900.0, M.MAV_PARAM_TYPE_REAL32))
        echo = g.expect("PARAM_VALUE", 3.0, where=lambda m: m.param_id == "MOT_OMEGA_MAX")
        assert echo is not None and echo.param_value == pytest.approx(900.0)
        assert sim.store.config.vehicle.omega_max_rad_s == pytest.approx(900.0)
        g.send(g.mav.param_set_encode(1, 1, b"ASMC_LAM_Z", 3.0, M.MAV_PARAM_TYPE_REAL32))  # a live one, after it
        assert g.expect("PARAM_VALUE", 3.0, where=lambda m: m.param_id == "ASMC_LAM_Z") is not None
        assert sim.wait(lambda v: v.controller.position.channels[2].lam == 3.0)
        with sim.lock:
            assert sim.vehicle.controller.allocator.w_max == pytest.approx(1000.0 ** 2)
    finally:
        g.close()
        sim.close()


# ------------------------------------------------------------------------------------------------ failsafes, app
def test_gcs_heartbeat_loss_returns_the_vehicle(tmp_path):
    """COM_DL_LOSS_T after the last GCS HEARTBEAT (wall clock) the vehicle returns (NAV_DLL_ACT = 2), announced."""
    sim = SimVehicle(tmp_path, autopilot={"failsafe": {"gcs_loss_timeout_s": 1.0}})
    g = GroundLink(sim.address)
    try:
        g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
        assert sim.wait(lambda v: v.commander.prearm_failure() is None)
        g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
        assert command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert takeoff_above_home(g, 3.0).result == 0
        # no more heartbeats from here on
        text = g.expect("STATUSTEXT", 15.0, where=lambda m: m.text.startswith("Failsafe: GCS link lost"))
        assert text is not None and text.text == "Failsafe: GCS link lost, returning"
        assert text.severity == M.MAV_SEVERITY_CRITICAL
        hb = g.expect("HEARTBEAT", 3.0, where=lambda m: decode_custom_mode(m.custom_mode) in ((4, 5), (4, 6)))
        assert hb is not None and hb.system_status == M.MAV_STATE_CRITICAL
    finally:
        g.close()
        sim.close()


def _hil_sample(plant):
    from autopilot.mavlink.hil import HilSample

    meas = plant.measure()
    return HilSample(int(round(meas.t_s * 1e6)), Measurement(meas.t_s, meas.position_ned_m, meas.euler_rad,
                                                             meas.gyro_rad_s, meas.accel_mps2))


def test_vehicle_core_sensor_loss_and_physics_reset():
    """The app's HIL client: the plant going silent in flight → the commander, run on the wall clock, descends
    (sensor failsafe); the plant's time going backwards → a new, disarmed vehicle."""
    from autopilot.core import VehicleCore

    config = load_config(overrides={"commander": {"disarm_preflight_s": 0.0}})
    lines: list[str] = []
    core = VehicleCore(config, log=lines.append)
    clock = [0.0]
    core._clock = lambda: clock[0]
    plant = Plant(plant_config(overrides={"wind": {"intensity": "none", "mean_ned_mps": [0.0, 0.0, 0.0]}}))

    def fly(n):
        for _ in range(n):
            sample = _hil_sample(plant)
            act = core.hil_tick(sample)
            core.hil_replied(sample, 0, 0, 0)
            plant.step(np.asarray(act.motor_speeds_rad_s))
            clock[0] += 0.01

    fly(20)
    v = core.vehicle
    assert v.commander.arm() == 0 and v.commander.takeoff(4.0) == 0
    fly(500)
    assert v.commander.in_air
    from autopilot.telemetry import schema

    status = schema.status(v.t_s, **core.status())  # what a telemetry consumer (Zenoh) publishes
    assert status["armed"] and status["mode"] == "HOLD" and status["landed_state"] == "in_air"
    core.poll(clock[0] + 0.1)  # a short gap: nothing happens
    assert core.blind_ticks == 0
    for k in range(1, 6):  # the plant is silent: 0.6 s, 0.7 s, ...
        core.poll(clock[0] + 0.5 + 0.1 * k)
    assert core.blind_ticks > 0 and v.commander.mode is FlightMode.DESCEND
    assert "[critical] Failsafe: sensor data lost, descending" in lines  # the process log, as PX4's console
    plant = Plant(plant_config())  # a restarted plant: its time starts again at 0
    sample = _hil_sample(plant)
    core.hil_reset()
    core.hil_tick(sample)
    assert core.vehicle is not v and not core.vehicle.commander.armed and core.resets == 1


def test_saved_parameters_are_reloaded_at_start(tmp_path):
    """A PARAM_SET is saved (atomically) and the next autopilot starts with it, controller and commander."""
    from autopilot.app import AutopilotApp

    path = tmp_path / "params.json"
    config = load_config(overrides={"gcs": {"listen_host": "127.0.0.1", "listen_port": 0, "outputs": [],
                                            "param_file": str(path)},
                                    "hil": {"bind_host": "127.0.0.1", "plant_port": 25198}})
    app = AutopilotApp(config, log=lambda t: None)
    g = GroundLink(app.gcs_address)
    try:
        for name, value in (("ASMC_LAM_Z", 2.5), ("MIS_TAKEOFF_ALT", 7.0)):
            g.send(g.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
            time.sleep(0.05)
            for msg, peer in app.gcs.link.receive():
                app.gcs_router.dispatch(msg, peer, time.monotonic())
            app.gcs_router.poll(time.monotonic())  # hands the value to the writer thread ...
            app.store.flush()
            app.gcs_router.poll(time.monotonic())  # ... and acknowledges it once it is on disk
            assert g.expect("PARAM_VALUE", 1.0, where=lambda m, n=name: m.param_id == n).param_value == value
    finally:
        g.close()
        app.close()  # flushes the file
    again = AutopilotApp(config, log=lambda t: None)
    try:
        assert again.config.asmc.lam[2] == 2.5 and again.config.commander.takeoff_alt_m == 7.0
        vehicle = again.core.vehicle
        assert vehicle.controller.position.channels[2].lam == 2.5 and vehicle.commander.config.commander.takeoff_alt_m == 7.0
    finally:
        again.close()
