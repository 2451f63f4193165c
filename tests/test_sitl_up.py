"""`sitl up`: plant (real time) + autopilot for ground stations, natively — MAVLink to the GCS port, a
ground station's PARAM_SET echoed and saved for the next start, telemetry on Zenoh. (Flying it from ground
stations is tested in test_gcs_e2e_mavsdk.py and test_gcs_e2e_pymavlink.py.)"""

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import zenoh
from pymavlink.dialects.v20 import common as mavlink2

ROOT = Path(__file__).resolve().parents[1]


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sitl_up_serves_ground_stations_and_zenoh(tmp_path):
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # where QGroundControl's UDP 14550 would be
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.5)
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    params = tmp_path / "params.json"
    up = subprocess.Popen([sys.executable, "-m", "gcs_tools.cli", "up", "--plant-port", "0", "--gcs-port", "0",
                           "--gcs-output", f"127.0.0.1:{gcs.getsockname()[1]}", "--zenoh-listen", endpoint,
                           "--params", str(params), "--log-dir", str(tmp_path / "logs"), "--duration", "12"],
                          cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")  # it connects where it is told
    seen: dict[str, dict] = {}
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    try:
        banner = up.stdout.readline()
        assert banner.startswith("sitl up: plant on"), banner
        # MAVLink reaches the ground station's port; it answers, as QGroundControl does
        types, vehicle = set(), None
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not {"HEARTBEAT", "GLOBAL_POSITION_INT", "SYS_STATUS"} <= types:
            try:
                data, vehicle = gcs.recvfrom(4096)
            except socket.timeout:
                continue
            for m in mav.parse_buffer(data) or []:
                types.add(m.get_type())
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "SYS_STATUS"} <= types, types
        # a PARAM_SET from the ground station is echoed and saved for the next start
        gcs.sendto(mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", 3.5, mavlink2.MAV_PARAM_TYPE_REAL32).pack(mav),
                   vehicle)
        echo = None
        deadline = time.monotonic() + 5
        while echo is None and time.monotonic() < deadline:
            try:
                data = gcs.recv(4096)
            except socket.timeout:
                continue
            echo = next((m for m in mav.parse_buffer(data) or [] if m.get_type() == "PARAM_VALUE"
                         and m.param_id == "MPC_XY_CRUISE"), None)
        assert echo is not None and abs(echo.param_value - 3.5) < 1e-6
        # and the same vehicle is on Zenoh
        with zenoh.open(conf) as session:
            sub = session.declare_subscriber("sitl/1/**",
                                             lambda s: seen.setdefault(str(s.key_expr), json.loads(s.payload.to_bytes())))
            deadline = time.monotonic() + 8
            while time.monotonic() < deadline and not {"sitl/1/status", "sitl/1/position"} <= set(seen):
                time.sleep(0.05)
            sub.undeclare()
        assert {"sitl/1/status", "sitl/1/position"} <= set(seen), sorted(seen)
        assert seen["sitl/1/status"]["armed"] is False  # waits, disarmed, for a ground station
        assert up.wait(30) == 0
    finally:
        gcs.close()
        if up.poll() is None:
            up.terminate()
            up.wait(10)
    assert json.loads(params.read_text())["params"]["MPC_XY_CRUISE"] == 3.5
