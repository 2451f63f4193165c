"""PX4's MAVLink interface, emulated (``--gcs-profile px4``, the default), against the real processes and real clients.

One vehicle (plant + autopilot, paced lockstep at real time) is shared by the module and flown once: identity on
the ground (HEARTBEAT, AUTOPILOT_VERSION, the PX4 parameter table, standard modes), then a takeoff and mode changes
the way each client makes them — QGroundControl's SET_MODE (then it watches the HEARTBEAT), MAVSDK's and pymavlink's
DO_SET_MODE, pymavlink's ``set_mode()`` — MAVProxy 1.8.75 (driven through its stdin) reading and setting integer
parameters and changing mode, and a pymavlink ``set_mode('RTL')`` that brings the vehicle home. The generic
profile is checked on an autopilot process of its own, without a plant (identity only).

MAVProxy's ``mode LOITER`` / ``mode AUTO`` / ``rtl`` cannot reach a PX4 vehicle from MAVProxy 1.8.75: its mode
module passes pymavlink's ``px4_map`` tuple as a float and fails in the client (docs/px4-interface.md §3.1); the
test shows what MAVProxy users can do (``long DO_SET_MODE``, ``long NAV_RETURN_TO_LAUNCH``) and that the
client-side failure sends nothing.
"""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink import px4_params, standard_modes as sm
from autopilot.mavlink.params import decode_value
from autopilot.mavlink.profile import encode_version, package_version
from autopilot.mavlink.service import PROTOCOL_CAPABILITIES
from autopilot.vehicle.modes import SELECTABLE_MODES, FlightMode, decode_custom_mode
from gcs_tools.launch import TwoProcessFlight, kill_group
from mavproxy_client import MavProxy

REPO = Path(__file__).resolve().parent.parent
GCS_PORT = 25320  # the vehicle's stream to our pymavlink ground station
MAVPROXY_PORT = 25321  # … and to MAVProxy
GENERIC_PORT = 25322  # the generic-profile autopilot's stream
CUSTOM, ARMED = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, M.MAV_MODE_FLAG_SAFETY_ARMED
AUTO_FLAGS = M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
POSCTL_FLAGS = M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED \
    | M.MAV_MODE_FLAG_GUIDED_ENABLED
OFFBOARD_BITS = (M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                 | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)


class Gcs:
    """A pymavlink ground station (sysid 254) on the vehicle's stream: a reader thread keeps the last message of
    each type (and pymavlink's own state, so ``mode_mapping()`` / ``set_mode()`` work); it sends a GCS HEARTBEAT
    at 1 Hz and, when ``sticks`` is set, centred MANUAL_CONTROL at 10 Hz (Position mode needs a stick source)."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254, source_component=190,
                                               dialect="development")  # AVAILABLE_MODES / CURRENT_MODE decoded
        self.last: dict[str, object] = {}
        self.acks: queue.Queue = queue.Queue()
        self.heartbeats: list = []  # (wall s, HEARTBEAT)
        self.inbox: queue.Queue = queue.Queue()  # AVAILABLE_MODES, PARAM_VALUE
        self.sticks = False
        self.lock = threading.Lock()  # pymavlink's encoder is not thread-safe
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_hb = next_sticks = 0.0
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            now = time.monotonic()
            if msg is not None and msg.get_srcSystem() == 1:
                kind = msg.get_type()
                self.last[kind] = msg
                if kind == "HEARTBEAT":
                    self.heartbeats.append((now, msg))
                elif kind == "COMMAND_ACK" and msg.target_system == 254:
                    self.acks.put(msg)
                elif kind in ("AVAILABLE_MODES", "PARAM_VALUE", "CURRENT_MODE"):
                    self.inbox.put(msg)
            if now >= next_hb:
                next_hb = now + 1.0
                with self.lock:
                    self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
            if self.sticks and now >= next_sticks:
                next_sticks = now + 0.1
                with self.lock:
                    self.conn.mav.manual_control_send(1, 0, 0, 500, 0, 0)

    def send(self, name: str, *args) -> None:
        with self.lock:
            getattr(self.conn.mav, f"{name}_send")(*args)

    def command(self, command: int, *params: float, timeout_s: float = 3.0):
        """COMMAND_LONG (params padded with 0) → its COMMAND_ACK, or None."""
        self.drain(self.acks)
        p = list(params) + [0.0] * (7 - len(params))
        self.send("command_long", 1, 1, command, 0, *p)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                ack = self.acks.get(timeout=left)
            except queue.Empty:
                break
            if ack.command == command:
                return ack
        return None

    @staticmethod
    def drain(q: queue.Queue) -> None:
        while not q.empty():
            q.get_nowait()

    def heartbeat_after(self, t0: float, cond, timeout_s: float = 10.0):
        """The first HEARTBEAT received after wall time ``t0`` that satisfies ``cond``, waiting up to ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for t, hb in list(self.heartbeats):
                if t >= t0 and cond(hb):
                    return t, hb
            time.sleep(0.02)
        return None

    def wait(self, cond, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if cond():
                return True
            time.sleep(0.05)
        return False

    def mode(self) -> int | None:
        hb = self.last.get("HEARTBEAT")
        return None if hb is None else hb.custom_mode

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.conn.close()


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    out = tmp_path_factory.mktemp("px4_interface")
    flight = TwoProcessFlight(
        out, scenario="none", duration_s=3600.0, paced=True, speed_factor=1.0, gcs=True,
        plant_overrides={"wind": {"intensity": "none"}},
        autopilot_overrides={"gcs": {"listen_port": 0, "param_file": "",
                                     "outputs": [f"127.0.0.1:{GCS_PORT}", f"127.0.0.1:{MAVPROXY_PORT}"]},
                             "commander": {"disarm_preflight_s": 0.0, "rtl_return_alt_m": 4.0,
                                           "takeoff_alt_m": 3.0}})
    gcs = Gcs(GCS_PORT)
    flight.start()
    try:
        assert gcs.wait(lambda: "GLOBAL_POSITION_INT" in gcs.last and "HOME_POSITION" in gcs.last, 30.0), \
            "no position/home from the vehicle"
        yield {"flight": flight, "gcs": gcs, "out": out}
    finally:
        gcs.close()
        flight.stop_autopilot()
        flight.kill()


def _flags(hb) -> int:
    return hb.base_mode & ~(CUSTOM | ARMED)


# ================================================================================================ on the ground
def test_heartbeat_and_autopilot_version_say_px4(vehicle):
    gcs = vehicle["gcs"]
    hb = gcs.last["HEARTBEAT"]
    assert (hb.type, hb.autopilot, hb.mavlink_version) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 3)
    assert hb.custom_mode == FlightMode.HOLD.custom_mode and hb.base_mode == CUSTOM | AUTO_FLAGS  # disarmed Hold
    assert not hb.base_mode & M.MAV_MODE_FLAG_HIL_ENABLED
    # pymavlink decodes it with PX4's table: the mode string, and mode_mapping() has every mode we offer
    assert gcs.conn.flightmode == "LOITER"
    mapping = gcs.conn.mode_mapping()
    for mode in SELECTABLE_MODES:
        flags, main, sub = mapping[{"HOLD": "LOITER", "RETURN": "RTL"}.get(mode.name, mode.name)]
        assert (main, sub) == (mode.main_mode, mode.sub_mode) and flags & CUSTOM
    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: "AUTOPILOT_VERSION" in gcs.last, 3.0)
    ver = gcs.last["AUTOPILOT_VERSION"]
    assert ver.flight_sw_version == 0x010F00FF  # PX4 1.15.0 OFFICIAL: the interface emulated (QGC needs >= 1.4.1)
    assert ver.middleware_sw_version == encode_version(*package_version())  # the project's own version
    assert list(ver.flight_custom_version[:3]) == list(reversed(package_version()))  # QGC's "custom" version
    assert ver.capabilities == PROTOCOL_CAPABILITIES and ver.capabilities & OFFBOARD_BITS == OFFBOARD_BITS
    assert not ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP


def test_the_px4_parameters_qgc_checks_are_served_with_px4_types(vehicle):
    gcs = vehicle["gcs"]
    gcs.drain(gcs.inbox)
    gcs.send("param_request_list", 1, 1)
    values: dict[str, int | float] = {}
    types: dict[str, int] = {}
    total = None
    deadline = time.monotonic() + 15.0
    while time.monotonic() < deadline and (total is None or len(values) < total):
        try:
            msg = gcs.inbox.get(timeout=1.0)
        except queue.Empty:
            continue
        if msg.get_type() == "PARAM_VALUE":
            total = msg.param_count
            values[msg.param_id] = decode_value(msg.param_value, msg.param_type)
            types[msg.param_id] = msg.param_type
    assert total is not None and len(values) == total
    assert px4_params.missing(values) == []
    assert px4_params.type_mismatches(types) == {}  # COM_DL_LOSS_T INT32, as PX4
    assert px4_params.qgc_setup_incomplete(values) == []  # no "components require setup", no missing parameter
    for p in px4_params.PX4_PARAMS:
        if p.required:
            assert values[p.id] == p.default, p.id
    assert values["COM_LOW_BAT_ACT"] == 3  # ours is 2 (return): PX4's number for return is 3
    assert values["COM_RC_IN_MODE"] == 1 and values["SYS_AUTOSTART"] == 4001


def test_mavlink_ftp_is_refused_with_a_nak(vehicle):
    """MAVProxy asks for its parameters over FTP first: a NAK (as PX4's for a missing file) sends it to
    PARAM_REQUEST_LIST at once instead of after 3 s of retries."""
    gcs = vehicle["gcs"]
    gcs.last.pop("FILE_TRANSFER_PROTOCOL", None)
    name = b"@PARAM/param.pck"
    request = bytes((7, 0, 0, 4, len(name), 0, 0, 0, 0, 0, 0, 0)) + name  # seq 7, OpenFileRO
    gcs.send("file_transfer_protocol", 0, 1, 1, list(request.ljust(251, b"\0")))
    assert gcs.wait(lambda: "FILE_TRANSFER_PROTOCOL" in gcs.last, 3.0)
    reply = bytes(gcs.last["FILE_TRANSFER_PROTOCOL"].payload)
    assert (reply[0] | reply[1] << 8, reply[3], reply[4], reply[5], reply[12]) == (8, 129, 1, 4, 10)  # NAK FileNotFound


def test_standard_modes_are_listed_and_reported(vehicle):
    gcs = vehicle["gcs"]
    gcs.drain(gcs.inbox)
    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, sm.AVAILABLE_MODES_ID, 0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    got = {}
    deadline = time.monotonic() + 3.0
    while len(got) < len(sm.PX4_MODES) and time.monotonic() < deadline:
        try:
            msg = gcs.inbox.get(timeout=0.5)
        except queue.Empty:
            continue
        if msg.get_type() == "AVAILABLE_MODES":
            got[msg.mode_index] = msg
    assert sorted(got) == list(range(1, len(sm.PX4_MODES) + 1))
    for i, mode in enumerate(sm.PX4_MODES, 1):
        msg = got[i]
        assert (msg.number_modes, msg.custom_mode, msg.standard_mode) == (len(sm.PX4_MODES), mode.custom_mode,
                                                                           mode.standard_mode)
        name = msg.mode_name.decode() if isinstance(msg.mode_name, bytes) else msg.mode_name
        assert name == ("" if mode.standard_mode else mode.name)  # a standard mode is named by its number
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, sm.AVAILABLE_MODES_ID, 99).result == M.MAV_RESULT_DENIED
    current = gcs.last.get("CURRENT_MODE")
    assert current is not None and current.custom_mode == FlightMode.HOLD.custom_mode
    # DO_SET_STANDARD_MODE: Cruise is not offered, Orbit not selectable → FAILED; Position without sticks refused
    for standard, result in ((sm.STANDARD_CRUISE, M.MAV_RESULT_FAILED), (sm.STANDARD_ORBIT, M.MAV_RESULT_FAILED),
                             (sm.STANDARD_POSITION_HOLD, M.MAV_RESULT_TEMPORARILY_REJECTED)):
        ack = gcs.command(sm.MAV_CMD_DO_SET_STANDARD_MODE, standard)
        assert ack is not None and ack.result == result, standard
    assert gcs.mode() == FlightMode.HOLD.custom_mode


def test_do_set_mode_refusals_leave_the_mode_unchanged(vehicle):
    gcs = vehicle["gcs"]
    nan = float("nan")
    for params, result in (((1, 1, 0, nan, nan, nan, nan), M.MAV_RESULT_TEMPORARILY_REJECTED),  # MANUAL: not offered
                           ((1, 4, 9, nan, nan, nan, nan), M.MAV_RESULT_TEMPORARILY_REJECTED),  # PRECLAND
                           ((81, 3, 0), M.MAV_RESULT_TEMPORARILY_REJECTED),  # pymavlink POSCTL: no MANUAL_CONTROL
                           ((0, 4, 5), M.MAV_RESULT_DENIED)):  # no CUSTOM_MODE_ENABLED
        ack = gcs.command(M.MAV_CMD_DO_SET_MODE, *params)
        assert ack is not None and ack.result == result, params
    assert gcs.mode() == FlightMode.HOLD.custom_mode


def test_set_mode_with_safety_armed_neither_arms_nor_changes_a_refused_mode(vehicle):
    """QGC copies the current base_mode into SET_MODE: SAFETY_ARMED there must not arm the vehicle."""
    gcs = vehicle["gcs"]
    gcs.drain(gcs.acks)
    t0 = time.monotonic()
    gcs.send("set_mode", 1, CUSTOM | ARMED | AUTO_FLAGS, FlightMode.HOLD.custom_mode)
    ack = gcs.acks.get(timeout=3.0)
    assert (ack.command, ack.result) == (M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)  # as PX4's commander
    got = gcs.heartbeat_after(t0 + 0.5, lambda hb: True, 5.0)
    assert got is not None and not got[1].base_mode & ARMED


# ================================================================================================ in the air
def _qgc_set_mode(gcs: Gcs, mode: FlightMode) -> tuple[float, object] | None:
    """QGC's PX4 plugin: SET_MODE with the current base_mode (CUSTOM_MODE_ENABLED set), then the HEARTBEAT."""
    base = (gcs.last["HEARTBEAT"].base_mode & ~CUSTOM) | CUSTOM
    t0 = time.monotonic()
    gcs.send("set_mode", 1, base, mode.custom_mode)
    got = gcs.heartbeat_after(t0, lambda hb: hb.custom_mode == mode.custom_mode, 5.0)
    return None if got is None else (got[0] - t0, got[1])


def test_takeoff_then_qgc_set_mode_and_do_set_mode_change_the_heartbeat(vehicle):
    gcs = vehicle["gcs"]
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    nan = float("nan")
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, nan).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: gcs.last["GLOBAL_POSITION_INT"].relative_alt > 2500, 30.0), "did not climb"
    assert gcs.wait(lambda: gcs.mode() == FlightMode.HOLD.custom_mode, 15.0)  # takeoff done: Hold
    hb = gcs.last["HEARTBEAT"]
    assert hb.base_mode == CUSTOM | ARMED | AUTO_FLAGS and hb.system_status == M.MAV_STATE_ACTIVE
    gcs.sticks = True  # a stick source: Position may be entered
    time.sleep(0.5)
    # QGC: SET_MODE Position; the HEARTBEAT shows it at once (QGC gives up after 1.3 s), with PX4's flags
    got = _qgc_set_mode(gcs, FlightMode.POSCTL)
    assert got is not None, "SET_MODE Position: the HEARTBEAT never showed it"
    delay_s, hb = got
    print(f"SET_MODE Position -> HEARTBEAT showing it: {delay_s * 1000:.0f} ms")  # QGC waits 1.3 s (no timed
    assert _flags(hb) == POSCTL_FLAGS and hb.base_mode & ARMED  # assertion: sent at once, see the figure)
    assert gcs.conn.flightmode == "POSCTL"
    # QGC: SET_MODE Hold (from Position: MANUAL_INPUT rides along in base_mode; only CUSTOM_MODE_ENABLED counts)
    got = _qgc_set_mode(gcs, FlightMode.HOLD)
    assert got is not None and _flags(got[1]) == AUTO_FLAGS
    # MAVSDK: DO_SET_MODE 3/1 (its Posctl with PX4's sub-mode) → Position (Orbit is DO_ORBIT's)
    ack = gcs.command(M.MAV_CMD_DO_SET_MODE, CUSTOM | ARMED, 3, 1, nan, nan, nan, nan)
    assert ack.result == M.MAV_RESULT_ACCEPTED and gcs.wait(lambda: gcs.mode() == FlightMode.POSCTL.custom_mode, 3.0)
    # standard modes: CURRENT_MODE follows, intended_custom_mode says what was asked
    assert gcs.wait(lambda: gcs.last["CURRENT_MODE"].custom_mode == FlightMode.POSCTL.custom_mode, 3.0)
    current = gcs.last["CURRENT_MODE"]
    assert (current.standard_mode, current.intended_custom_mode) == (sm.STANDARD_POSITION_HOLD,
                                                                     FlightMode.POSCTL.custom_mode)


def test_pymavlink_set_mode_loiter_and_posctl(vehicle):
    gcs = vehicle["gcs"]
    with gcs.lock:
        gcs.conn.set_mode("LOITER")  # pymavlink: DO_SET_MODE(29, 4, 3, 0, 0, 0, 0)
    assert gcs.wait(lambda: gcs.mode() == FlightMode.HOLD.custom_mode, 3.0)
    with gcs.lock:
        gcs.conn.set_mode("POSCTL")  # DO_SET_MODE(81, 3, 0, …)
    assert gcs.wait(lambda: gcs.mode() == FlightMode.POSCTL.custom_mode, 3.0)
    assert gcs.conn.flightmode == "POSCTL"


def _read_param(gcs: Gcs, pid: str) -> tuple[int, int | float] | None:
    """PARAM_REQUEST_READ by id → (type, decoded value), or None without an answer within 1 s."""
    gcs.drain(gcs.inbox)
    gcs.send("param_request_read", 1, 1, pid.encode(), -1)
    deadline = time.monotonic() + 1.0
    while (left := deadline - time.monotonic()) > 0:
        try:
            msg = gcs.inbox.get(timeout=left)
        except queue.Empty:
            break
        if msg.get_type() == "PARAM_VALUE" and msg.param_id == pid:
            return msg.param_type, decode_value(msg.param_value, msg.param_type)
    return None


def test_mavproxy_integer_parameters_and_mode_changes(vehicle, tmp_path):
    gcs = vehicle["gcs"]
    mp = MavProxy(MAVPROXY_PORT, tmp_path, "--source-system=253", state_dir=tmp_path)
    try:
        # FTP is NAKed, so MAVProxy falls back to PARAM_REQUEST_LIST at once and gets every parameter
        t0 = time.monotonic()
        assert mp.expect(r"Detected vehicle", 20.0), mp.close()
        t1 = time.monotonic()
        assert mp.expect(r"Received \d+ parameters", 20.0), mp.close()
        print(f"MAVProxy: vehicle detected {t1 - t0:.1f} s after start, all parameters {time.monotonic() - t1:.1f} s "
              "later")
        n = len(mp.lines)
        mp.send("param show SYS_AUTOSTART")
        assert mp.expect(r"SYS_AUTOSTART\s+4001\b", 5.0, n), mp.close()  # an integer, not 5.6e-42
        n = len(mp.lines)
        # an INT32 that may change in flight (failsafe ones are refused while armed): MAVProxy sends it as INT32,
        # bytewise, because the HEARTBEAT says PX4
        ptype, before = _read_param(gcs, "NAV_YAW_TRACK")
        assert ptype == M.MAV_PARAM_TYPE_INT32
        mp.send(f"param set NAV_YAW_TRACK {1 - before}")
        assert gcs.wait(lambda: _read_param(gcs, "NAV_YAW_TRACK") == (M.MAV_PARAM_TYPE_INT32, 1 - before), 8.0)
        n = len(mp.lines)
        mp.send("param show NAV_YAW_TRACK")
        assert mp.expect(rf"NAV_YAW_TRACK\s+{1 - before}\b", 5.0, n), mp.close()
        # `mode LOITER` fails inside MAVProxy 1.8.75 for any PX4 vehicle (px4_map tuple passed as a float) and
        # sends nothing: the mode stays Position. `long DO_SET_MODE` is what works.
        assert gcs.mode() == FlightMode.POSCTL.custom_mode
        n = len(mp.lines)
        mp.send("mode LOITER")
        assert mp.expect(r"not a float|ERROR", 5.0, n), mp.close()
        time.sleep(1.0)
        assert gcs.mode() == FlightMode.POSCTL.custom_mode
        n = len(mp.lines)
        mp.send("long DO_SET_MODE 1 4 3")
        assert mp.expect(r"DO_SET_MODE: ACCEPTED", 5.0, n), mp.close()
        assert gcs.wait(lambda: gcs.mode() == FlightMode.HOLD.custom_mode, 3.0)
        assert mp.expect(r"Mode LOITER", 5.0, n), mp.close()  # MAVProxy names the HEARTBEAT's mode with PX4's table
    finally:
        mp.close()


def test_pymavlink_set_mode_rtl_returns_and_lands(vehicle):
    gcs = vehicle["gcs"]
    gcs.sticks = False
    with gcs.lock:
        gcs.conn.set_mode("RTL")  # DO_SET_MODE(29, 4, 5, 0, 0, 0, 0)
    assert gcs.wait(lambda: gcs.mode() == FlightMode.RETURN.custom_mode, 3.0)
    assert gcs.wait(lambda: not gcs.last["HEARTBEAT"].base_mode & ARMED, 90.0), "did not land and disarm"
    assert gcs.last["GLOBAL_POSITION_INT"].relative_alt < 500


# ================================================================================================ generic
def test_generic_profile_keeps_the_generic_identity(tmp_path):
    """``--gcs-profile generic`` (an autopilot on its own: identity needs no plant): MAV_AUTOPILOT_GENERIC with the
    AUTO flags, the package version, the generic table (no PX4 constants) and the standard modes still named."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "autopilot", "--gcs-profile", "generic", "--gcs-port", "0",
                             "--gcs-output", f"127.0.0.1:{GENERIC_PORT}", "--plant", "127.0.0.1:9", "--no-zenoh"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=tmp_path,
                            start_new_session=True)
    gcs = Gcs(GENERIC_PORT)
    try:
        assert gcs.wait(lambda: "HEARTBEAT" in gcs.last, 20.0)
        hb = gcs.last["HEARTBEAT"]
        assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC)
        assert hb.base_mode == CUSTOM | AUTO_FLAGS and decode_custom_mode(hb.custom_mode) == (4, 3)
        assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
        assert gcs.wait(lambda: "AUTOPILOT_VERSION" in gcs.last, 3.0)
        assert gcs.last["AUTOPILOT_VERSION"].flight_sw_version == encode_version(*package_version())
        assert _read_param(gcs, "COM_DL_LOSS_T") == (M.MAV_PARAM_TYPE_REAL32, 10.0)  # today's table
        assert _read_param(gcs, "SYS_AUTOSTART") is None  # no PX4 constants
        gcs.drain(gcs.inbox)
        assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, sm.AVAILABLE_MODES_ID, 3).result == M.MAV_RESULT_ACCEPTED
        msg = gcs.inbox.get(timeout=3.0)
        while msg.get_type() != "AVAILABLE_MODES":
            msg = gcs.inbox.get(timeout=3.0)
        name = msg.mode_name.decode() if isinstance(msg.mode_name, bytes) else msg.mode_name
        assert (msg.mode_index, msg.custom_mode, name) == (3, FlightMode.HOLD.custom_mode, "Hold")
    finally:
        gcs.close()
        proc.terminate()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            kill_group(proc)
