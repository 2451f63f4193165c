"""MAVSDK-Python's published examples, flown against the real processes: sitl-plant in paced lockstep and the
autopilot (gcs_tools.launch.TwoProcessFlight), one flight for the module.

The examples are written for the gRPC MAVSDK-Python, ``mavsdk<4`` (docs/px4-interface.md §12.1): they need
``from mavsdk import System``, which the native ``mavsdk`` 4.x the other MAVSDK tests use refuses. So each
runs as a subprocess with MAVSDK-Python **3.15.3** (bundling mavsdk_server v3.15.0; its examples at tag 3.15.3
are the repository's HEAD's) on its PYTHONPATH, installed by ``make`` into ``.venv/mavsdk3`` (:func:`mavsdk3_path`).
The examples themselves are not on PyPI and fetched code is never committed: ``tests/mavsdk_examples/`` holds
scripts of our own, one per example, making exactly the example's calls in its order with its timing, at its
address (``udpin://0.0.0.0:14540``, where the autopilot sends its stream by default). Each starts its own
mavsdk_server (gRPC port 50051, fixed): one at a time, in the test's network namespace; each runs in its own
process group with a timeout and is killed with it. Between examples a pymavlink listener (no HEARTBEATs of its
own, so no ground station to lose) watches the vehicle and waits for it on the ground and disarmed.

geofence and mission_import leave a fence and rally points on the vehicle: their tests clear them for the flights
that follow.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs_tools.launch import TwoProcessFlight

MAVSDK_EXAMPLES_VERSION = "3.15.3"
SCRIPTS = Path(__file__).resolve().parent / "mavsdk_examples"
REPO = Path(__file__).resolve().parent.parent
MAVSDK_PORT = 14540  # the examples' udpin://0.0.0.0:14540
MONITOR_PORT = 25190
HOME = (47.397742, 8.545594, 488.0)
M_PER_DEG = 6371000.0 * math.pi / 180.0
SPEED = 1.0  # the plant paced to the wall clock (the examples sleep in wall time; 2x stalled under load)


def mavsdk3_path() -> Path:
    """``.venv/mavsdk3``: MAVSDK-Python 3.15.3 installed there by ``make`` (``pip install --target``: the test's
    network namespace has no route to PyPI)."""
    target = Path(sys.prefix) / "mavsdk3"
    if not (target / f"mavsdk-{MAVSDK_EXAMPLES_VERSION}.dist-info").is_dir():
        pytest.fail(f"MAVSDK-Python {MAVSDK_EXAMPLES_VERSION} is not in {target}: run make (or "
                    f"{sys.executable} -m pip install --target {target} mavsdk=={MAVSDK_EXAMPLES_VERSION})")
    return target


class Monitor:
    """The vehicle's state from its GCS stream (HEARTBEAT, EXTENDED_SYS_STATE, GLOBAL_POSITION_INT); sends
    commands but never a HEARTBEAT."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254, source_component=190,
                                               dialect="common")
        self.last: dict[str, object] = {}
        self.texts: list[str] = []
        self.max_tilt_rad = 0.0
        self.lowest_m = math.inf  # relative altitude
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is None or msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
                continue
            kind = msg.get_type()
            self.last[kind] = msg
            if kind == "STATUSTEXT":
                self.texts.append(msg.text)
            elif kind == "ATTITUDE":
                self.max_tilt_rad = max(self.max_tilt_rad, abs(msg.roll), abs(msg.pitch))
            elif kind == "GLOBAL_POSITION_INT":
                self.lowest_m = min(self.lowest_m, msg.relative_alt * 1e-3)

    @property
    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & 128)

    @property
    def custom_mode(self) -> int:
        hb = self.last.get("HEARTBEAT")
        return hb.custom_mode if hb is not None else -1

    @property
    def in_air(self) -> bool:
        ess = self.last.get("EXTENDED_SYS_STATE")
        return ess is not None and ess.landed_state != 1

    def position(self) -> tuple[float, float, float]:
        """(lat °, lon °, relative altitude m)."""
        g = self.last["GLOBAL_POSITION_INT"]
        return g.lat * 1e-7, g.lon * 1e-7, g.relative_alt * 1e-3

    def distance_m(self, lat: float, lon: float) -> float:
        la, lo, _ = self.position()
        return math.hypot((la - lat) * M_PER_DEG, (lo - lon) * M_PER_DEG * math.cos(math.radians(lat)))

    def wait(self, cond, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                if cond():
                    return True
            except KeyError:
                pass
            time.sleep(0.05)
        return False

    def command(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command, 0, *p)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.conn.close()


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    path = mavsdk3_path()
    out = tmp_path_factory.mktemp("mavsdk_examples")
    flight = TwoProcessFlight(
        out, scenario="none", duration_s=3600.0, paced=True, speed_factor=SPEED, gcs=True,
        plant_overrides={"wind": {"intensity": "none"}},
        autopilot_overrides={"gcs": {"listen_port": 0,
                                     "outputs": [f"127.0.0.1:{MAVSDK_PORT}", f"127.0.0.1:{MONITOR_PORT}"]},
                             "commander": {"rtl_return_alt_m": 12.0}})
    monitor = Monitor(MONITOR_PORT)
    flight.start()
    try:
        assert monitor.wait(lambda: "GLOBAL_POSITION_INT" in monitor.last, 20.0)
        yield {"flight": flight, "monitor": monitor, "out": out, "pythonpath": path}
    finally:
        monitor.close()
        flight.stop_autopilot()
        flight.kill()


class Example:
    """One example script as a subprocess (its own process group, killed on exit)."""

    def __init__(self, vehicle, name: str, cwd: Path | None = None):
        env = dict(os.environ, PYTHONPATH=f"{vehicle['pythonpath']}{os.pathsep}{SCRIPTS}", PYTHONUNBUFFERED="1")
        self.log_path = vehicle["out"] / f"{name}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen([sys.executable, str(SCRIPTS / f"{name}.py")], cwd=cwd or vehicle["out"],
                                     env=env, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)

    def wait(self, timeout_s: float) -> int:
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the example did not end within {timeout_s:g} s:\n{self.output()}")

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10.0)
        self._log.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_example(vehicle, name: str, timeout_s: float, cwd: Path | None = None) -> str:
    """Run ``name`` to its end; its output (it must exit 0)."""
    with Example(vehicle, name, cwd) as ex:
        code = ex.wait(timeout_s)
        out = ex.output()
    assert code == 0, out
    return out


def on_the_ground(vehicle, timeout_s: float = 120.0) -> None:
    """Wait until the vehicle is disarmed on the ground (an example may have left it landing or returning)."""
    mon = vehicle["monitor"]
    assert mon.wait(lambda: not mon.armed and not mon.in_air, timeout_s), mon.texts[-5:]
    time.sleep(1.0)  # at rest for the pre-arm check


def land_here(vehicle) -> None:
    vehicle["monitor"].command(mavutil.mavlink.MAV_CMD_NAV_LAND)
    on_the_ground(vehicle)


POSCTL, ORBIT, OFFBOARD = 0x00030000, 0x01030000, 0x00060000


# ---------------------------------------------------------------------------------------------- on the ground
def test_firmware_version(vehicle):
    # MAVSDK's Info plugin asks again for AUTOPILOT_VERSION (the same bytes) and waits only 0.5 s: every copy of a
    # request gets its message. Failed 1 run in 4 before that: 5 runs make a pass by chance unlikely (0.24)
    for _ in range(5):
        out = run_example(vehicle, "firmware_version", 30.0)
        assert "flight_sw_major" in out, out


def geofence_bits(mon) -> tuple[bool, bool, bool]:
    """SYS_STATUS MAV_SYS_STATUS_GEOFENCE: (present, enabled, healthy)."""
    st, bit = mon.last["SYS_STATUS"], mavutil.mavlink.MAV_SYS_STATUS_GEOFENCE
    return (bool(st.onboard_control_sensors_present & bit), bool(st.onboard_control_sensors_enabled & bit),
            bool(st.onboard_control_sensors_health & bit))


def clear_plan(vehicle, mission_type: int) -> None:
    """The flights after this one fly without the example's fence / rally points."""
    vehicle["monitor"].conn.mav.mission_clear_all_send(1, 1, mission_type)


def test_geofence(vehicle):
    mon = vehicle["monitor"]
    assert mon.wait(lambda: geofence_bits(mon) == (True, False, True), 10.0)  # no fence: healthy, not enabled
    try:
        out = run_example(vehicle, "geofence", 30.0)
        assert "Geofence uploaded!" in out
        assert mon.wait(lambda: geofence_bits(mon) == (True, True, True), 10.0)  # enforced, not breached
    finally:
        clear_plan(vehicle, mavutil.mavlink.MAV_MISSION_TYPE_FENCE)
    assert mon.wait(lambda: geofence_bits(mon) == (True, False, True), 10.0)


def test_mission_import(vehicle, tmp_path):
    plan = json.loads((REPO / "examples" / "square.plan").read_text())
    plan["rallyPoints"]["points"] = [[HOME[0] + 20.0 / M_PER_DEG, HOME[1], 15.0],
                                     [HOME[0], HOME[1] + 20.0 / (M_PER_DEG * math.cos(math.radians(HOME[0]))), 15.0]]
    (tmp_path / "example-mission.plan").write_text(json.dumps(plan))
    try:
        out = run_example(vehicle, "mission_import", 30.0, cwd=tmp_path)
        assert "Mission uploaded" in out
    finally:
        clear_plan(vehicle, mavutil.mavlink.MAV_MISSION_TYPE_RALLY)


# ---------------------------------------------------------------------------------------------- flights
def test_takeoff_and_land(vehicle):
    on_the_ground(vehicle)
    mon = vehicle["monitor"]
    out = run_example(vehicle, "takeoff_and_land", 60.0)
    assert "Status:" in out  # status texts arrived
    assert mon.wait(lambda: not mon.armed, 60.0)  # it lands and disarms after the example's land()
    assert abs(mon.position()[2]) < 0.3


def test_mission(vehicle):
    on_the_ground(vehicle)
    mon = vehicle["monitor"]
    out = run_example(vehicle, "mission", 240.0)  # ends when landed after the mission's RTL
    assert "Mission progress: 3/3" in out, out
    assert mon.distance_m(*HOME[:2]) < 2.0
    assert mon.wait(lambda: not mon.armed, 30.0)


def start_offboard_example(vehicle, name: str) -> Example:
    """The example running in Offboard. Run once more if MAVSDK refused its own start with NO_SETPOINT_SET:
    its offboard plugin dropped the setpoint the example had just set, before any offboard command reached the
    vehicle (a client-side race, seen in 1 run of ~6 here); a second refusal fails the test."""
    mon = vehicle["monitor"]
    for attempt in range(2):
        ex = Example(vehicle, name)
        if mon.wait(lambda: mon.custom_mode == OFFBOARD or ex.proc.poll() is not None, 60.0) \
                and mon.custom_mode == OFFBOARD:
            return ex
        out = ex.output()
        ex.close()
        assert attempt == 0 and "NO_SETPOINT_SET" in out, out
        on_the_ground(vehicle)
    raise AssertionError("unreachable")


def test_offboard_position_ned(vehicle):
    on_the_ground(vehicle)
    mon = vehicle["monitor"]
    with start_offboard_example(vehicle, "offboard_position_ned") as ex:
        assert mon.wait(lambda: mon.position()[2] > 4.7, 15.0)  # (0, 0, −5): 5 m up
        assert ex.wait(90.0) == 0, ex.output()
        out = ex.output()
    assert "Offboard stopped" in out
    # the last setpoint was (0, 10, 0): it landed there, and the local origin is where the plant started
    assert mon.wait(lambda: not mon.armed, 20.0)
    lat, lon, alt = mon.position()
    assert abs(alt) < 0.3 and mon.distance_m(HOME[0], HOME[1] + 10.0 / (M_PER_DEG * math.cos(math.radians(HOME[0])))) < 1.0
    assert mon.lowest_m > -0.3


def test_offboard_velocity_ned(vehicle):
    on_the_ground(vehicle)
    mon = vehicle["monitor"]
    with start_offboard_example(vehicle, "offboard_velocity_ned") as ex:
        assert mon.wait(lambda: mon.position()[2] > 5.0, 10.0)  # up at 2 m/s for 4 s
        assert ex.wait(90.0) == 0, ex.output()
        out = ex.output()
    assert "Offboard stopped" in out
    assert mon.custom_mode == 0x03040000  # stop(): Hold
    assert mon.max_tilt_rad < math.radians(45.0)
    land_here(vehicle)


def test_do_orbit(vehicle):
    on_the_ground(vehicle)
    mon = vehicle["monitor"]
    launch = mon.position()  # home is where it arms: the previous example may have landed it away from HOME
    centre = (47.398036222362471, 8.5450146439425509)
    radii = []
    with Example(vehicle, "do_orbit") as ex:
        assert mon.wait(lambda: mon.custom_mode == ORBIT, 60.0), ex.output()
        assert mon.wait(lambda: abs(mon.distance_m(*centre) - 10.0) < 0.5, 60.0)
        while ex.proc.poll() is None and mon.custom_mode == ORBIT:
            radii.append(mon.distance_m(*centre))
            time.sleep(0.2)
        assert ex.wait(90.0) == 0, ex.output()
    late = radii[len(radii) // 3:]  # on the circle
    assert late and max(abs(r - 10.0) for r in late) < 0.6, (min(late), max(late))
    assert abs(mon.position()[2] - 10.0) < 1.0 or mon.custom_mode == 0x05040000  # returning
    on_the_ground(vehicle)
    assert mon.distance_m(*launch[:2]) < 2.0, " | ".join(mon.texts[-10:])  # (a failsafe on the way shows in its messages)


def test_manual_control(vehicle):
    on_the_ground(vehicle)
    mon = vehicle["monitor"]
    with Example(vehicle, "manual_control") as ex:
        assert mon.wait(lambda: mon.custom_mode == POSCTL, 60.0), ex.output()
        t_end = time.monotonic() + 20.0  # the example's random inputs at 10 Hz, for 20 s
        while time.monotonic() < t_end:
            assert ex.proc.poll() is None, ex.output()
            assert mon.custom_mode == POSCTL and mon.armed
            time.sleep(0.2)
    assert mon.max_tilt_rad < math.radians(45.0) and mon.lowest_m > -0.3
    # the stream stopped with the example: the manual-control loss failsafe returns (NAV_RCL_ACT 2)
    assert mon.wait(lambda: mon.custom_mode == 0x05040000 or not mon.armed, 5.0)
    on_the_ground(vehicle, 180.0)


def test_goto(vehicle):
    # goto_location comes 1 s after takeoff(): DO_REPOSITION is accepted in any armed state (still climbing off
    # the ground, landed state not yet IN_AIR)
    on_the_ground(vehicle)
    mon = vehicle["monitor"]
    target = (47.397606, 8.543060)
    with Example(vehicle, "goto") as ex:
        assert mon.wait(lambda: "Going to location" in ex.output() or ex.proc.poll() is not None, 60.0)
        assert ex.proc.poll() is None, ex.output()  # goto_location was accepted
        assert mon.wait(lambda: mon.distance_m(*target) < 2.0 and abs(mon.position()[2] - 20.0) < 1.0, 120.0)
