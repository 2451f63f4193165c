"""Shutdown always completes, and `sitl up` tells a hung process from a running one.

SIGTERM ends each process within 2 s whatever blocks it (sitl_common/shutdown.py): logs that are pipes nobody
reads (every write blocks once the 64 kB pipe buffer is full — as a log on a hung disk), and a Zenoh peer that
stopped reading its TCP socket. `sitl up` watches the autopilot's HEARTBEAT and whether the plant's samples reach
it, so a stopped (SIGSTOP) autopilot or plant is named and both are stopped, exit status 1.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from gcs_tools.launch import TwoProcessFlight, kill_group

SITL = [sys.executable, "-m", "gcs_tools.cli"]
ZENOH_SUBSCRIBER = """
import sys, time, zenoh
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("connect/endpoints", '["' + sys.argv[1] + '"]')
conf.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(conf)
got = []
sub = session.declare_subscriber("sitl/**", lambda sample: got.append(1))
while len(got) < 50:
    time.sleep(0.05)
print("receiving", flush=True)
time.sleep(3600)
"""


def _sigterm_exit_s(proc: subprocess.Popen) -> float:
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        kill_group(proc)
    return time.monotonic() - t0


def test_sigterm_ends_both_processes_within_2_s_while_their_logs_block(tmp_path):
    readers = []
    for name in ("plant.csv", "autopilot.csv"):  # pipes with a reader that never reads
        os.mkfifo(tmp_path / name)
        readers.append(os.open(tmp_path / name, os.O_RDONLY | os.O_NONBLOCK))
    flight = TwoProcessFlight(tmp_path, duration_s=600.0).start()  # lockstep: the pipes fill within a second
    try:
        time.sleep(2.5)
        assert flight.plant.poll() is None and flight.autopilot.poll() is None
        autopilot_s = _sigterm_exit_s(flight.autopilot)
        plant_s = _sigterm_exit_s(flight.plant)
    finally:
        flight.kill()
        for fd in readers:
            os.close(fd)
    print(f"SIGTERM to exit with blocked logs: autopilot {autopilot_s:.2f} s, plant {plant_s:.2f} s")
    assert autopilot_s < 2.0 and plant_s < 2.0
    for proc, log, name in ((flight.autopilot, flight.artifacts.autopilot_log, "autopilot"),
                            (flight.plant, flight.artifacts.plant_log, "sitl-plant")):
        text = log.read_text()
        assert proc.returncode == 1, text[-2000:]
        assert f"{name}: error: shutdown did not complete within 1.5 s (stuck at " in text, text[-2000:]


def test_a_stalled_zenoh_peer_does_not_hold_up_the_autopilots_exit(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    flight = TwoProcessFlight(tmp_path, scenario="none", duration_s=600.0, paced=True, zenoh=True,
                              autopilot_overrides={"zenoh": {"listen": [endpoint]},
                                                   "gcs": {"listen_port": 0, "outputs": [], "param_file": ""}})
    flight.start()
    sub = subprocess.Popen([sys.executable, "-c", ZENOH_SUBSCRIBER, endpoint], stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout.readline().strip() == "receiving"
        os.kill(sub.pid, signal.SIGSTOP)  # its socket stops being read: the autopilot's TCP send buffer fills
        time.sleep(3.0)
        exit_s = _sigterm_exit_s(flight.autopilot)
    finally:
        sub.kill()
        sub.wait()
        flight.kill()
    print(f"SIGTERM to exit with a stalled Zenoh peer: {exit_s:.2f} s")
    assert exit_s < 2.0 and flight.autopilot.returncode == 0


def _children(pid: int) -> dict[str, int]:
    """sitl up's two processes: {"plant": pid, "autopilot": pid}."""
    out = {}
    for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
        cmd = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
        out["plant" if b"sitl_plant" in cmd else "autopilot"] = int(child)
    return out


def _hang_one(tmp_path: Path, which: str) -> tuple[int, str]:
    up = subprocess.Popen([*SITL, "up", "--plant-port", "0", "--gcs-port", "0", "--gcs-output", "127.0.0.1:9",
                           "--zenoh-listen", "tcp/127.0.0.1:0", "--params", "p.json", "--duration", "60"],
                          cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert up.stdout.readline().startswith("sitl up: plant on ")
        time.sleep(1.0)
        children = _children(up.pid)
        os.kill(children[which], signal.SIGSTOP)
        out, _ = up.communicate(timeout=45)
    finally:
        if up.poll() is None:
            up.kill()
    for pid in children.values():
        assert not Path(f"/proc/{pid}").exists() or Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    return up.returncode, out


def test_sitl_up_names_a_hung_autopilot_and_stops_both(tmp_path):
    status, out = _hang_one(tmp_path, "autopilot")
    assert status == 1, out
    assert "sitl up: error: the autopilot hung (running, but no HEARTBEAT for " in out, out


def test_sitl_up_names_a_hung_plant_and_stops_both(tmp_path):
    status, out = _hang_one(tmp_path, "plant")
    assert status == 1, out
    assert "sitl up: error: the sitl-plant hung (running, but no sensor samples reached the autopilot for " in out, out
