"""`sitl up` as a session: it names its log folder, keeps it when asked (deletes a temporary one otherwise) and
stops with a summary of what happened — time in the air, deadline misses, the failsafes the vehicle took and
the crashes — read from the processes' own logs (gcs_tools.session)."""

import os
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

SITL = [sys.executable, "-m", "gcs_tools.cli"]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_session_with_a_failsafe_and_a_crash_is_summarised_on_stop(tmp_path):
    gcs_port = free_udp_port()
    # the GCS goes quiet: the failsafe after 1 s, and the vehicle holds where it is (NAV_DLL_ACT 1)
    env = {**os.environ, "AUTOPILOT_FAILSAFE__GCS_LOSS_TIMEOUT_S": "1", "AUTOPILOT_FAILSAFE__GCS_LOSS_ACTION": "1"}
    up = subprocess.Popen([*SITL, "up", "--plant-port", "0", "--gcs-port", "0", "--gcs-output", f"127.0.0.1:{gcs_port}",
                           "--zenoh-listen", "tcp/127.0.0.1:0", "--params", "params.json", "--speed-factor", "2",
                           "--log-dir", "logs", "--duration", "14"],
                          cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    connect = ["--connect", f"udpin:127.0.0.1:{gcs_port}"]
    gcs, quiet = None, threading.Event()
    try:
        banner = up.stdout.readline()
        assert banner.startswith("sitl up: plant on 127.0.0.1:") and "calm" in banner, banner
        # a ground station (GCS HEARTBEATs; `sitl takeoff` itself is no ground station to lose) until airborne
        listen = re.search(r"GCS link listening on ([\d.]+:\d+)", banner).group(1)
        gcs = mavutil.mavlink_connection(f"udpout:{listen}", source_system=255, dialect="common")
        ml = mavutil.mavlink

        def heartbeats() -> None:
            while not quiet.wait(0.3):
                gcs.mav.heartbeat_send(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, ml.MAV_STATE_ACTIVE)

        beat = threading.Thread(target=heartbeats, daemon=True)
        beat.start()
        takeoff = subprocess.run([*SITL, "takeoff", "3", "--wait", "--max-time", "20", *connect], cwd=tmp_path,
                                 capture_output=True, text=True, timeout=40)
        assert takeoff.returncode == 0, takeoff.stdout + takeoff.stderr
        quiet.set()
        time.sleep(2.0)  # the ground station is quiet for 2 s: the vehicle takes the GCS-loss failsafe (holds)
        disarm = subprocess.run([*SITL, "disarm", "--force", *connect], cwd=tmp_path, capture_output=True, text=True,
                                timeout=30)  # motors off at altitude: it falls
        assert disarm.returncode == 0, disarm.stdout + disarm.stderr
        up.wait(timeout=60)
        rest = up.stdout.read()  # (communicate() would bypass what readline() buffered)
    finally:
        quiet.set()
        if gcs is not None:
            gcs.close()
        if up.poll() is None:
            up.kill()
    assert up.returncode == 0, rest
    logs = (tmp_path / "logs").resolve()
    assert f"logs: {logs}" in banner + rest and f"sitl up: logs kept in {logs}" in rest
    airborne = float(re.search(r"in the air ([\d.]+) s", rest).group(1))
    assert 1.0 < airborne < 28.0, rest
    assert re.search(r"deadline misses \d+", rest)
    # the fall: an impact in the plant's truth and in the autopilot's measurement (above the 2.5 m/s limit)
    m = re.search(r"crashes: plant (\d+) \(first: impact ([\d.]+) m/s at [\d.]+ s\), autopilot (\d+) "
                  r"\(first: impact ([\d.]+) m/s", rest)
    assert m and m.group(1) == m.group(3) == "1" and float(m.group(2)) > 2.5 and float(m.group(4)) > 2.5, rest
    assert re.search(r"failsafes [1-9]: Failsafe: GCS link lost", rest), rest
    for name in ("plant.csv", "autopilot.csv", "gcs.tlog", "plant_summary.json", "autopilot_summary.json"):
        assert (logs / name).is_file(), name


def test_a_temporary_log_folder_goes_unless_kept(tmp_path):
    args = [*SITL, "up", "--plant-port", "0", "--gcs-port", "0", "--gcs-output", "127.0.0.1:9", "--zenoh-listen",
            "tcp/127.0.0.1:0", "--params", "p.json", "--duration", "1"]
    for keep in (False, True):
        out = subprocess.run(args + (["--keep"] if keep else []), cwd=tmp_path, capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 0, out.stdout + out.stderr
        folder = Path(re.search(r"logs: (\S+)", out.stdout).group(1))
        assert folder.is_dir() == keep, out.stdout
        assert ("deleted on stop" in out.stdout) != keep and "simulated" in out.stdout
        if keep:
            assert (folder / "plant.csv").is_file()
            for f in folder.iterdir():
                f.unlink()
            folder.rmdir()
