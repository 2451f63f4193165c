"""`sitl up --vehicles 2`: two plants and two autopilots numbered as PX4's multi-vehicle SITL, on PX4's own
ports. A ground station on UDP 14550 hears both (sysid 1 from 18570, sysid 2 from 18571, 3 m apart); a
PARAM_SET to vehicle 2 lands in vehicle 2's parameter file only; `sitl monitor --once` shows both (Zenoh keys
sitl/1/…, sitl/2/…); `sitl takeoff --vehicle N` / `sitl land --vehicle N` fly each while the other stays on
the ground.

The fixed ports need a network namespace of the module's own (``unshare --net``, entered with ``nsenter``;
root, as on this project's machines and CI); the clients (the real `sitl` commands and a pymavlink ground
station) run in it too. One fleet for the whole module."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: A ground station where QGroundControl listens (UDP 14550): for 3 s, which port each sysid's HEARTBEAT comes
#: from and where its GLOBAL_POSITION_INT puts it; then, at vehicle 2's GCS port (18571), a PARAM_SET for sysid 1
#: and one for sysid 2, and the first PARAM_VALUE echo.
GROUND_STATION = r"""
import json, socket, time
from pymavlink.dialects.v20 import common as m
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("0.0.0.0", 14550))
s.settimeout(0.2)
mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
ports, lat = {}, {}
def messages(until):
    while time.monotonic() < until:
        try:
            data, addr = s.recvfrom(4096)
        except socket.timeout:
            continue
        for msg in mav.parse_buffer(data) or []:
            yield msg, addr
for msg, addr in messages(time.monotonic() + 3.0):
    if msg.get_type() == "HEARTBEAT":
        ports.setdefault(msg.get_srcSystem(), set()).add(addr[1])
    elif msg.get_type() == "GLOBAL_POSITION_INT":
        lat[msg.get_srcSystem()] = msg.lat * 1e-7
for target, value in ((1, 4.5), (2, 3.5)):  # vehicle 2 must leave the one for sysid 1 alone
    s.sendto(mav.param_set_encode(target, 1, b"MPC_XY_CRUISE", value, m.MAV_PARAM_TYPE_REAL32).pack(mav),
             ("127.0.0.1", 18571))
echo = None
for msg, addr in messages(time.monotonic() + 5.0):
    if msg.get_type() == "PARAM_VALUE" and msg.param_id == "MPC_XY_CRUISE":
        echo = [msg.get_srcSystem(), addr[1], msg.param_value]
        break
print(json.dumps({"ports": {k: sorted(v) for k, v in ports.items()}, "lat": lat, "echo": echo}))
"""

#: The Zenoh keys on the fleet's session for 2 s (through vehicle 1's listener at tcp/127.0.0.1:7447).
ZENOH_KEYS = r"""
import json, time, zenoh
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", '["tcp/127.0.0.1:7447"]')
keys = set()
with zenoh.open(conf) as session:
    sub = session.declare_subscriber("sitl/**", lambda s: keys.add(str(s.key_expr)))
    time.sleep(2.0)
    sub.undeclare()
print(json.dumps(sorted(keys)))
"""


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """``sitl up --vehicles 2`` in a network namespace of its own → (nsenter prefix, log dir, params file, up)."""
    if os.geteuid() != 0 or not (shutil.which("unshare") and shutil.which("nsenter") and shutil.which("ip")):
        pytest.skip("a private network namespace needs root, unshare, nsenter and ip")
    tmp = tmp_path_factory.mktemp("fleet")
    holder = subprocess.Popen(["unshare", "--net", "sh", "-c", "ip link set lo up && echo up && exec sleep 900"],
                              stdout=subprocess.PIPE, text=True)  # holds the namespace until killed
    assert holder.stdout.readline().strip() == "up"
    netns = ["nsenter", f"--net=/proc/{holder.pid}/ns/net"]
    logs, params = tmp / "logs", tmp / "params.json"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    up = subprocess.Popen([*netns, sys.executable, "-m", "gcs_tools.cli", "up", "--vehicles", "2", "--params",
                           str(params), "--log-dir", str(logs), "--duration", "600"], cwd=ROOT, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    banner = []
    try:
        while not (banner and banner[-1].startswith("  logs:")):
            line = up.stdout.readline()
            assert line, "sitl up ended before it was ready:\n" + "".join(banner)
            banner.append(line)
        yield netns, logs, params, up, "".join(banner)
    finally:
        if up.poll() is None:
            up.terminate()
        try:
            up.wait(30)
        except subprocess.TimeoutExpired:
            up.kill()
        holder.kill()
        holder.wait()


def run_in(netns, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([*netns, sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout_s)


def sitl(netns, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    out = run_in(netns, "-m", "gcs_tools.cli", *args, timeout_s=timeout_s)
    assert out.returncode == 0, f"sitl {' '.join(args)}: {out.stdout}{out.stderr}"
    return out


def monitor_rows(netns) -> dict[str, str]:
    """``sitl monitor --once``: {vehicle id: its row}."""
    text = sitl(netns, "monitor", "--once", "--timeout", "5").stdout
    return {m.group(1): line for line in text.splitlines() if (m := re.match(r"\s*(\d+)\s", line))}


def altitude(row: str) -> float:
    """The ``alt m`` cell of a monitor row (after vehicle, mode and armed|disarmed)."""
    cells = row.split()
    return float(cells[3])


def test_the_banner_gives_each_vehicle_px4s_instance_ports(fleet):
    _, _, _, _, banner = fleet
    assert "2 vehicles" in banner
    assert re.search(r"vehicle 1: sysid 1, plant 127\.0\.0\.1:4560, GCS link listening on 127\.0\.0\.1:18570, "
                     r"sending to 127\.0\.0\.1:14550, 127\.0\.0\.1:14540", banner), banner
    assert re.search(r"vehicle 2: sysid 2, plant 127\.0\.0\.1:4561, GCS link listening on 127\.0\.0\.1:18571, "
                     r"sending to 127\.0\.0\.1:14550, 127\.0\.0\.1:14541", banner), banner


def test_a_ground_station_on_14550_hears_both_vehicles_each_from_its_own_port(fleet):
    netns, _, params, _, _ = fleet
    out = run_in(netns, "-c", GROUND_STATION)
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout)
    assert seen["ports"] == {"1": [18570], "2": [18571]}, seen  # as QGroundControl sees two vehicles
    north_m = math.radians(seen["lat"]["2"] - seen["lat"]["1"]) * 6371000.0
    assert 2.0 < north_m < 4.0, seen  # vehicle 2 stands 3 m north of vehicle 1
    assert seen["echo"] is not None and seen["echo"][:2] == [2, 18571], seen  # vehicle 2 answered
    assert abs(seen["echo"][2] - 3.5) < 1e-6, seen  # its own PARAM_SET, not the one for sysid 1


def test_the_monitor_shows_both_vehicles_on_their_own_zenoh_keys(fleet):
    netns = fleet[0]
    keys = json.loads(run_in(netns, "-c", ZENOH_KEYS).stdout)
    for vehicle in ("1", "2"):
        assert {f"sitl/{vehicle}/position", f"sitl/{vehicle}/status"} <= set(keys), keys
    rows = monitor_rows(netns)
    assert set(rows) == {"1", "2"}, rows
    assert all("disarmed" in row for row in rows.values()), rows


@pytest.mark.parametrize("flying, parked", [("2", "1"), ("1", "2")])
def test_each_vehicle_takes_off_and_lands_by_sysid_while_the_other_stays_on_the_ground(fleet, flying, parked):
    netns = fleet[0]
    sitl(netns, "takeoff", "2", "--vehicle", flying, "--wait", "--max-time", "40", timeout_s=60)
    rows = monitor_rows(netns)
    assert "armed" in rows[flying] and "disarmed" not in rows[flying], rows
    assert altitude(rows[flying]) > 1.5, rows
    assert "disarmed" in rows[parked] and abs(altitude(rows[parked])) < 0.2, rows
    sitl(netns, "land", "--vehicle", flying, "--wait", "--max-time", "40", timeout_s=60)
    rows = monitor_rows(netns)
    assert all("disarmed" in row for row in rows.values()), rows


def test_on_stop_each_vehicle_has_its_own_logs_summary_and_parameter_file(fleet):
    _, logs, params, up, _ = fleet
    up.terminate()
    rest = up.communicate(timeout=60)[0]
    assert up.returncode == 0, rest
    assert "  vehicle 1:" in rest and "  vehicle 2:" in rest, rest
    assert re.findall(r"in the air (\d+\.\d) s", rest) and all(
        float(s) > 3.0 for s in re.findall(r"in the air (\d+\.\d) s", rest)), rest  # each flew once
    for i in (1, 2):
        assert (logs / f"vehicle-{i}" / "plant.csv").stat().st_size > 0
        assert (logs / f"vehicle-{i}" / "gcs.tlog").stat().st_size > 0
    saved = json.loads((params.with_name("params-2.json")).read_text())
    assert "MPC_XY_CRUISE" in json.dumps(saved)
    assert not params.exists() or "MPC_XY_CRUISE" not in params.read_text()  # vehicle 1's file: untouched
