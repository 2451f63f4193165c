"""The load test (issue 11): `sitl up` hovers and flies a mission while a CPU hog runs on every core and five
ground-station processes poll the parameters — no flip (tilt below 30° in the plant's truth, no crash), the
hover holds, the mission completes (`sitl mission run` exits 0, landed and disarmed).

Before paced lockstep, ordinary load like this made the real-time plant fly held commands and a third of such
flights flipped. Now a busy machine slows simulated time instead (the speed factor achieved is printed). The hogs
run only while the vehicle flies (about 25 s; `sitl up --speed-factor 2`: twice the work per wall second).
"""

from __future__ import annotations

import json
import math
import os
import re
import socket
import subprocess
import sys
import time

import numpy as np

from gcs_tools.flightlogs import read_csv

SITL = [sys.executable, "-m", "gcs_tools.cli"]
HOME = (47.397742, 8.545594)
HOG = "while True: pass"
#: A ground station: HEARTBEAT at 1 Hz, the whole parameter list every 2 s (as QGroundControl on connect).
GROUND_STATION = """
import signal, socket, sys, time
from pymavlink.dialects.v20 import common as M
signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
mav = M.MAVLink(None, srcSystem=int(sys.argv[2]), srcComponent=190)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.settimeout(0.1)
dest, got, next_hb, next_list = ("127.0.0.1", int(sys.argv[1])), 0, 0.0, 0.0
try:
    while True:
        now = time.monotonic()
        if now >= next_hb:
            s.sendto(mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4).pack(mav), dest)
            next_hb = now + 1.0
        if now >= next_list:
            s.sendto(mav.param_request_list_encode(1, 1).pack(mav), dest)
            next_list = now + 2.0
        try:
            data = s.recv(65535)
        except socket.timeout:
            continue
        got += data[:1] == b"\\xfd" and int.from_bytes(data[7:10], "little") == 22  # PARAM_VALUE
finally:
    print(got, flush=True)
"""


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _plan(path) -> None:
    """Take off to 3 m (in the air already: the climb is done), 8 m north, 8 m east, land there (QGC WPL 110)."""
    lat, lon = HOME
    dlat, dlon = math.degrees(8.0 / 6_371_000.0), math.degrees(8.0 / (6_371_000.0 * math.cos(math.radians(lat))))
    rows = [(0, 1, 0, 16, 0, 0, 0, 0, lat, lon, 488.0), (1, 0, 3, 22, 0, 0, 0, math.nan, lat, lon, 3.0),
            (2, 0, 3, 16, 0, 0.5, 0, math.nan, lat + dlat, lon, 3.0),
            (3, 0, 3, 16, 0, 0.5, 0, math.nan, lat + dlat, lon + dlon, 3.0),
            (4, 0, 3, 21, 0, 0, 0, math.nan, lat + dlat, lon + dlon, 0.0)]
    path.write_text("QGC WPL 110\n" + "".join("\t".join(f"{v:.8f}" if isinstance(v, float) else str(v)
                                                        for v in row) + "\t1\n" for row in rows))


def test_sitl_up_under_a_cpu_hog_and_five_ground_stations_hovers_and_flies_its_mission(tmp_path):
    out_port = _free_udp_port()
    connect = ["--connect", f"udpin:127.0.0.1:{out_port}"]
    plan = tmp_path / "l.waypoints"
    _plan(plan)
    up = subprocess.Popen([*SITL, "up", "--plant-port", "0", "--gcs-port", "0", "--gcs-output", f"127.0.0.1:{out_port}",
                           "--zenoh-listen", "tcp/127.0.0.1:0", "--params", "p.json", "--log-dir", "logs",
                           "--speed-factor", "2", "--duration", "120"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True)
    hogs, stations = [], []
    try:
        banner = up.stdout.readline()
        gcs_port = int(re.search(r"GCS link listening on [\d.]+:(\d+)", banner).group(1))
        hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(os.cpu_count() or 1)]
        stations = [subprocess.Popen([sys.executable, "-c", GROUND_STATION, str(gcs_port), str(240 + i)],
                                     stdout=subprocess.PIPE, text=True) for i in range(5)]
        t0 = time.monotonic()
        takeoff = subprocess.run([*SITL, "takeoff", "3", "--wait", "--max-time", "40", *connect], cwd=tmp_path,
                                 capture_output=True, text=True, timeout=60)
        assert takeoff.returncode == 0, takeoff.stdout + takeoff.stderr
        time.sleep(3.0)  # hover under load (6 s simulated)
        mission = subprocess.run([*SITL, "mission", "run", str(plan), "--max-time", "60", *connect], cwd=tmp_path,
                                 capture_output=True, text=True, timeout=90)
        loaded_s = time.monotonic() - t0
    finally:
        for p in hogs:
            p.kill()
        for p in stations:
            p.terminate()
        polled = [int((p.communicate(timeout=10)[0] or "0").strip() or 0) for p in stations]
        for p in hogs:
            p.wait()
        if up.poll() is None:
            up.send_signal(2)  # Ctrl-C: stops both, prints the session summary
        rest, _ = up.communicate(timeout=60)
    assert mission.returncode == 0, mission.stdout + mission.stderr + rest
    assert "4/4 items reached" in mission.stdout and "landed and disarmed" in mission.stdout, mission.stdout
    assert all(n > 100 for n in polled), polled  # every ground station was served its parameters, again and again
    logs = tmp_path / "logs"
    plant = json.loads((logs / "plant_summary.json").read_text())
    cols = read_csv(logs / "plant.csv")
    tilt = np.degrees(np.arccos(np.clip(np.cos(cols["truth_roll_rad"]) * np.cos(cols["truth_pitch_rad"]), -1, 1)))
    print(f"\nunder load ({os.cpu_count()} hogs, 5 ground stations, {loaded_s:.0f} s): max tilt {tilt.max():.1f} deg, "
          f"speed factor achieved {plant['speed_factor_achieved']:.3f}, late ticks {plant['late_ticks']} of "
          f"{plant['ticks']}, held {plant['held_ticks']}, RTT p99 {plant['rtt_ms']['p99']:.2f} ms; parameters "
          f"served {polled}")
    assert tilt.max() < 30.0 and plant["crashes"] == 0 and plant["held_ticks"] == 0
    assert "crashes: plant 0, autopilot 0" in rest, rest
