"""Crash detection in the autopilot's own estimate (autopilot/vehicle/failure_detector.py), and telemetry that
stops claiming a position once the plant is gone — the detector alone, then the real processes: a wrong airframe
that flips in the air, a vehicle disarmed at 4 m that falls (the `sitl land --wait` that follows it fails), and
a plant killed in flight (no frozen position, no frozen fix)."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.vehicle.failure_detector import FailureDetector
from gcs_tools.launch import TwoProcessFlight, fly_two_process
from mavharness import GroundLink

GCS_LINE = re.compile(r"autopilot: GCS link: listening on [\d.]+:(\d+)")
CALM = {"wind": {"intensity": "none", "mean_ned_mps": [0.0, 0.0, 0.0]}}
LEVEL = (0.0, 0.0)


def _fly(d: FailureDetector, samples):
    """Feed (t, z, vz, roll) samples (vz: unused, for the reader); the crashes, in order."""
    out = []
    for t, z, _, roll in samples:
        c = d.update(t, (0.0, 0.0, z), roll, 0.0)
        if c is not None:
            out.append(c)
    return out


def test_a_fall_that_stops_at_the_ground_is_one_impact_a_gentle_landing_none():
    d = FailureDetector(60.0, 2.5)
    climb = [(i * 0.01, -0.02 * i, -2.0, 0.0) for i in range(200)]  # up to 4 m at 2 m/s: fast, but in the air
    fall = [(2.0 + i * 0.01, -4.0 + 0.5 * 9.81 * (i * 0.01) ** 2, 9.81 * i * 0.01, 0.0) for i in range(91)]
    rest = [(3.0 + i * 0.01, 0.0, 0.0, 0.0) for i in range(50)]
    crashes = _fly(d, climb + fall + rest)
    assert [c.kind for c in crashes] == ["impact"]
    assert crashes[0].value == pytest.approx(8.6, abs=0.1)  # the speed over its last 50 ms
    assert d.text(crashes[0]) == "Crash: ground impact at 8.6 m/s > 2.5 m/s"
    gentle = [(4.0 + i * 0.01, -4.0 + 0.007 * i, 0.7, 0.0) for i in range(572)] + \
        [(9.8 + i * 0.01, 0.0, 0.0, 0.0) for i in range(50)]
    assert _fly(d, climb + gentle) == []  # a 0.7 m/s landing (after a 2 m/s climb more than 1 s before)


def test_a_tilt_past_the_limit_in_the_air_is_one_crash_per_excursion():
    d = FailureDetector(60.0, 2.5)
    ground = [(0.0, 0.0, 0.0, 0.0)]  # stood on z = 0, then 2 m up
    air = [(i * 0.01, -2.0, 0.0, 0.0) for i in range(10)]
    steep = [(0.1 + i * 0.01, -2.0, 0.0, math.radians(70 + i)) for i in range(10)]
    crashes = _fly(d, ground + air + steep + air + steep)
    assert [c.kind for c in crashes] == ["tilt", "tilt"] and crashes[0].value == pytest.approx(70, abs=0.01)
    assert d.text(crashes[0]) == "Crash: tilt 70 deg > 60 deg in the air"
    on_ground = FailureDetector(60.0, 2.5)
    assert _fly(on_ground, [(0.0, 0.0, 0.0, math.radians(80))]) == []  # tipped over standing: not in the air


def test_a_wrong_airframe_flips_and_the_autopilot_reports_it(tmp_path):
    """The plant's inertia a tenth of what the controller was tuned for: it oscillates into a flip and hits the
    ground; the plant (truth) and the autopilot (its measured attitude and estimate) both call it a crash."""
    art = fly_two_process(tmp_path, seed=1, duration_s=2.0,
                          plant_overrides={**CALM, "airframe": {"inertia_kgm2": [0.004, 0.005, 0.006]}})
    plant, autopilot = art.summaries()
    assert plant["crashes"] > 0 and autopilot["crashes"] > 0
    kinds = [e["kind"] for e in autopilot["crash_events"]]
    assert kinds[0] == "tilt" and autopilot["crash_events"][0]["value"] > 60.0
    assert autopilot["crash_limits"] == {"tilt_deg": 60.0, "impact_mps": 2.5}
    log = art.autopilot_log.read_text()
    assert log.count("[critical] Crash: ") == autopilot["crashes"] and "crashes " in log


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    """A ground-station vehicle, paced to the wall clock (the `sitl` commands follow it in real time)."""
    out = tmp_path_factory.mktemp("crash")
    listen = _free_port()
    flight = TwoProcessFlight(out, scenario="none", duration_s=3600.0, paced=True, plant_overrides=CALM,
                              autopilot_overrides={"gcs": {"listen_port": 0, "outputs": [f"127.0.0.1:{listen}"],
                                                           "param_file": ""},
                                                   "commander": {"disarm_preflight_s": 0.0}})
    flight.start()
    port = int(GCS_LINE.search(flight.artifacts.autopilot_log.read_text()).group(1))
    try:
        yield {"flight": flight, "gcs_port": port, "listen": listen}
    finally:
        flight.stop_autopilot()
        flight.kill()


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _sitl(*args: str, connect: str) -> list[str]:
    return [sys.executable, "-m", "gcs_tools.cli", *args, "--connect", connect]


def test_a_vehicle_disarmed_in_the_air_crashes_and_the_waiting_land_fails(vehicle):
    listen = f"udpin:127.0.0.1:{vehicle['listen']}"
    speak = f"udpout:127.0.0.1:{vehicle['gcs_port']}"  # a second ground station, speaking first
    r = subprocess.run(_sitl("takeoff", "4", "--wait", "--max-time", "40", connect=listen), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    land = subprocess.Popen(_sitl("land", "--wait", "--max-time", "40", connect=listen), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.5)  # landing, still well above 2 m
        r = subprocess.run(_sitl("disarm", "--force", connect=speak), capture_output=True, text=True, timeout=30)
        assert r.returncode == 0, r.stdout + r.stderr
        out, err = land.communicate(timeout=60)
    finally:
        if land.poll() is None:
            land.kill()
    assert land.returncode == 1, out + err
    assert re.search(r"sitl land: error: the vehicle crashed \(Crash: ground impact at \d+\.\d m/s > 2\.5 m/s\)", err), err
    assert "landed and disarmed" not in out
    assert "[critical] Crash: ground impact at" in vehicle["flight"].artifacts.autopilot_log.read_text()


def test_after_the_plant_dies_telemetry_says_the_estimate_is_invalid(vehicle):
    """Hovering at 3 m, the plant is killed: no GLOBAL_POSITION_INT or LOCAL_POSITION_NED any more (no frozen
    position), GPS_RAW_INT says NO_FIX, SYS_STATUS's AHRS is unhealthy — while HEARTBEAT and ATTITUDE go on."""
    listen = f"udpin:127.0.0.1:{vehicle['listen']}"
    r = subprocess.run(_sitl("takeoff", "3", "--wait", "--max-time", "40", connect=listen), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    g = GroundLink(("127.0.0.1", vehicle["gcs_port"]))
    try:
        def collect(seconds: float) -> dict[str, list]:
            seen: dict[str, list] = {}
            deadline = time.monotonic() + seconds
            next_hb = 0.0
            while (left := deadline - time.monotonic()) > 0:
                if time.monotonic() >= next_hb:
                    g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
                    next_hb = time.monotonic() + 0.5
                for msg in g.receive(min(left, 0.5)):
                    seen.setdefault(msg.get_type(), []).append(msg)
            return seen

        alive = collect(1.5)
        assert alive.get("GLOBAL_POSITION_INT") and alive.get("LOCAL_POSITION_NED")
        assert alive["GPS_RAW_INT"][-1].fix_type >= 3 and alive["SYS_STATUS"][-1].onboard_control_sensors_health \
            & M.MAV_SYS_STATUS_AHRS
        os.kill(vehicle["flight"].plant.pid, signal.SIGKILL)
        time.sleep(2.5)  # the plant lost after hil.plant_timeout_s (2 s); the last GPS fix 1 s old
        g.drain()
        dead = collect(2.0)
    finally:
        g.close()
    assert "GLOBAL_POSITION_INT" not in dead and "LOCAL_POSITION_NED" not in dead, sorted(dead)
    assert dead.get("HEARTBEAT") and dead.get("ATTITUDE")
    assert {m.fix_type for m in dead["GPS_RAW_INT"]} == {M.GPS_FIX_TYPE_NO_FIX}
    assert all(m.satellites_visible == 0 for m in dead["GPS_RAW_INT"])
    assert not any(m.onboard_control_sensors_health & M.MAV_SYS_STATUS_AHRS for m in dead["SYS_STATUS"])
    summary = vehicle["flight"].stop_autopilot()
    assert summary == 0
    crashes = json.loads(vehicle["flight"].artifacts.autopilot_summary.read_text())["crashes"]
    assert crashes >= 1  # the fall of the test before
