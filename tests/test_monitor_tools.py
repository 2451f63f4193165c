"""`sitl monitor`, `sitl record`, `sitl plot` and the docs' monitoring script against live bridges in other
processes (TCP ports 24500–24799)."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
from pymavlink import mavutil
import pytest

from autopilot.telemetry import schema

ROOT = Path(__file__).resolve().parents[1]
SITL = [str(Path(sys.executable).with_name("sitl"))]  # the installed console script
_next_port = [24500]


def free_port() -> int:
    while _next_port[0] < 24800:
        port = _next_port[0]
        _next_port[0] += 1
        with socket.socket() as tcp, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
            try:
                tcp.bind(("127.0.0.1", port))
                udp.bind(("127.0.0.1", port))
                return port
            except OSError:
                continue
    raise RuntimeError("no free port in 24500-24799")


VEHICLE = textwrap.dedent("""
    # A vehicle process: the real bridge publishing a steady hover at (1.25, -2.5, -3.75) m NED, 100 Hz loop.
    import sys, time
    import numpy as np
    from autopilot.config import VehicleModel, ZenohParams
    from autopilot.control.types import Command, ControllerDiagnostics, Measurement
    from autopilot.telemetry import schema
    from autopilot.telemetry.zenoh_bridge import ZenohBridge

    endpoint, vehicle = sys.argv[1], sys.argv[2]
    role = {"listen": (endpoint,)} if sys.argv[3] == "listen" else {"listen": (), "connect": (endpoint,)}
    bridge = ZenohBridge(ZenohParams(**role), vehicle, snapshot=lambda: {"status_note": "hovering"})
    pos, euler = np.array([1.25, -2.5, -3.75]), np.radians([2.0, -3.0, 90.0])
    diag = ControllerDiagnostics(z1=np.r_[pos, euler], z2=np.zeros(6), z3=np.array([0.5, -0.25, 0.125, 0, 0, 0]))
    cmd = Command(np.full(4, 600.0), 19.6, np.zeros(3), diag)
    print("ready", flush=True)
    t0, k = time.monotonic(), 0
    while True:
        t = 0.01 * k
        meas = Measurement(t, pos, euler)
        for topic, build in (("position", lambda: schema.position(t, meas)), ("state", lambda: schema.state(t, diag)),
                             ("attitude", lambda: schema.attitude(t, meas, diag)),
                             ("estimator", lambda: schema.estimator(t, diag, "fxteso")),
                             ("wind", lambda: schema.wind(t, (4.0, 0.5, 0.0), diag.z3)),
                             ("status", lambda: schema.status(t, mode="MISSION", armed=True)),
                             ("timing", lambda: schema.timing(t, {"ticks": k, "compute_ms": {"p50": 0.3, "p99": 0.75,
                                                                  "max": 1.0}}, telemetry=bridge.stats()))):
            if bridge.due(topic):
                bridge.publish(topic, build())
        k += 1
        time.sleep(max(0.0, t0 + 0.01 * k - time.monotonic()))
""")


class Vehicle:
    """A bridge in a child process; killed on exit."""

    def __init__(self, endpoint: str, name: str, role: str = "listen") -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", VEHICLE, endpoint, name, role], cwd=ROOT,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = self.proc.stdout.readline()
        assert line.strip() == "ready", line

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait(10)


@pytest.fixture
def vehicles():
    started: list[Vehicle] = []
    yield lambda *a: started.append(Vehicle(*a)) or started[-1]
    for v in started:
        v.close()


class Result:
    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def sitl(capsys):
    """`sitl ARGS` run in this process through the CLI's own main() (the console script's target)."""
    from gcs_tools.cli import main

    def run(*args: str) -> Result:
        capsys.readouterr()
        code = main(list(args))
        out = capsys.readouterr()
        return Result(code, out.out, out.err)

    return run


def test_monitor_once_prints_the_live_vehicles(vehicles, sitl):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    vehicles(endpoint, "alpha")
    vehicles(endpoint, "bravo", "connect")  # joins alpha's session as a peer
    compact = sitl("monitor", "--once", "--connect", endpoint)
    assert compact.returncode == 0, compact.stderr
    assert max(len(line) for line in compact.stdout.splitlines()) <= 80, compact.stdout
    rows = {line.split()[0]: line for line in compact.stdout.splitlines() if re.match(r"\s*(alpha|bravo)\s", line)}
    assert set(rows) == {"alpha", "bravo"}, compact.stdout
    for row in rows.values():  # mode, altitude (not D), speed, heading
        assert re.search(r"MISSION armed\s+3\.75\s+0\.0\s+90\s", row), row
    out = sitl("monitor", "--once", "--connect", endpoint, "--wide")
    assert out.returncode == 0, out.stderr
    rows = {line.split()[0]: line for line in out.stdout.splitlines() if re.match(r"\s*(alpha|bravo)\s", line)}
    assert set(rows) == {"alpha", "bravo"}, out.stdout
    for row in rows.values():
        assert "MISSION armed" in row
        assert "1.25 -2.50 -3.75" in row  # N E D, m
        assert "2.0 -3.0 90.0" in row  # roll pitch yaw, deg
        assert "0.50 -0.25 0.12" in row or "0.50 -0.25 0.13" in row  # disturbance estimate x y z
        assert "—/0.75" in row  # period p99 unknown, compute p99 0.75 ms
    one = sitl("monitor", "--once", "--connect", endpoint, "--vehicle", "bravo")
    assert one.returncode == 0 and "bravo" in one.stdout and "alpha" not in one.stdout


def test_monitor_says_so_when_nothing_answers_or_no_vehicle_matches(vehicles, sitl):
    dead = sitl("monitor", "--once", "--connect", f"tcp/127.0.0.1:{free_port()}")
    assert dead.returncode == 1
    assert dead.stderr.startswith("sitl monitor: error: no zenoh node answers at tcp/127.0.0.1:")
    assert len(dead.stderr.strip().splitlines()) == 1
    port = free_port()
    vehicles(f"tcp/127.0.0.1:{port}", "alpha")
    none = sitl("monitor", "--once", "--connect", f"tcp/127.0.0.1:{port}", "--vehicle", "zulu", "--timeout", "1")
    assert none.returncode == 1 and "no vehicle sitl/zulu found" in none.stderr


def test_live_monitor_shows_a_vehicle_and_marks_it_gone(vehicles):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    vehicles(endpoint, "alpha")
    doomed = vehicles(endpoint, "bravo", "connect")
    proc = subprocess.Popen([*SITL, "monitor", "--connect", endpoint, "--duration", "6"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)  # the console script starts (imports every subcommand), discovers both, draws
    doomed.close()
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    final = out[out.rfind("fxt-sitl vehicles"):]  # the last frame rich drew
    assert re.search(r"alpha\s+MISSION armed", final), final
    assert "bravo (gone)" in final, final


def test_record_then_plot(vehicles, sitl, tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    vehicles(endpoint, "alpha")
    path = tmp_path / "rec.jsonl"
    out = sitl("record", str(path), "--connect", endpoint, "--duration", "1.5")
    assert out.returncode == 0, out.stderr
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert {"key": "sitl/alpha", "liveliness": "PUT"}.items() <= lines[0].items()
    samples = [entry for entry in lines if "payload" in entry]
    assert f"{len(samples)} samples" in out.stdout
    topics = {entry["key"].split("/", 2)[2] for entry in samples}
    assert {"position", "attitude", "estimator", "wind", "status"} <= topics
    for entry in samples:
        schema.validate(entry["payload"], entry["key"].split("/", 2)[2])
    positions = [e for e in samples if e["key"] == "sitl/alpha/position"]
    assert 40 <= len(positions) <= 100  # 50 Hz for ~1.5 s
    png = tmp_path / "rec.png"
    with path.open("a") as fh:
        fh.write("not json\n")
    plot = sitl("plot", str(path), "--out", str(png))
    assert plot.returncode == 0, plot.stderr
    # altitude + setpoint, north/east + setpoints, roll/pitch + desired, yaw + desired, wind horizontal/up
    assert "14 series from 1 vehicle(s)" in plot.stdout and "1 unreadable lines skipped" in plot.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    empty = tmp_path / "empty.jsonl"
    empty.write_text("garbage\n")
    bad = sitl("plot", str(empty), "--out", str(tmp_path / "x.png"))
    assert bad.returncode == 1 and "no position, attitude or wind samples" in bad.stderr


def test_the_documented_monitoring_script_runs(vehicles, tmp_path):
    doc = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", doc, re.S)
    script = next(b for b in blocks if "zenoh.open" in b and "declare_subscriber" in b)
    assert len(script.strip().splitlines()) <= 30
    (tmp_path / "watch.py").write_text(script)
    port = free_port()
    vehicles(f"tcp/127.0.0.1:{port}", "alpha")
    out = subprocess.run([sys.executable, str(tmp_path / "watch.py"), f"tcp/127.0.0.1:{port}", "1.0"],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert "online: sitl/alpha" in out.stdout
    assert re.search(r"vehicle alpha t=\s*[\d.]+ s  N=\s*1\.25 E=\s*-2\.50 alt=\s*3\.75 m", out.stdout), out.stdout


def test_native_topology_plant_autopilot_zenoh_monitor(sitl, tmp_path):
    """sitl-plant (real time) → the autopilot app flying the paper's scenario → Zenoh → subscriber and monitor."""
    from gcs_tools.monitor import open_client

    udp = free_port()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    plant = subprocess.Popen([str(Path(sys.executable).with_name("sitl-plant")), "--port", str(udp), "--host",
                              "127.0.0.1", "--realtime", "--duration", "4", "--log-dir", str(tmp_path)],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # stands where QGroundControl's UDP 14550 would
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(5.0)
    autopilot = subprocess.Popen([str(Path(sys.executable).with_name("autopilot")), "--plant", f"127.0.0.1:{udp}",
                                  "--bind", "127.0.0.1:0", "--scenario", "paper", "--gcs-port", "0",
                                  "--gcs-output", f"127.0.0.1:{gcs.getsockname()[1]}", "--zenoh-listen", endpoint],
                                 cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert "listening on" in plant.stdout.readline()
        lines = [autopilot.stdout.readline() for _ in range(3)]
        assert lines[1].startswith("autopilot: Zenoh telemetry: sitl/1/**") and endpoint in lines[1], lines
        assert "autopilot: ready" in lines[2], lines
        mav = mavutil.mavlink.MAVLink(None)  # MAVLink reaches the ground station's port
        kinds = [mav.parse_char(gcs.recv(2048)) for _ in range(3)]
        heartbeat = next(m for m in kinds if m is not None and m.get_type() == "HEARTBEAT")
        assert heartbeat.get_srcSystem() == 1 and heartbeat.get_srcComponent() == 1
        session = open_client([endpoint], "test")
        got: dict[str, list] = {}
        session.declare_subscriber("sitl/1/**", lambda s: got.setdefault(str(s.key_expr), []).append(
            json.loads(s.payload.to_bytes())))
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and len(got.get("sitl/1/position", [])) < 100:
            time.sleep(0.05)
        once = sitl("monitor", "--once", "--connect", endpoint)
        session.close()
        plant.wait(30)  # 4 s of simulated time, then the plant stops and flushes plant.csv
    finally:
        gcs.close()
        for proc in (autopilot, plant):
            if proc.poll() is None:
                proc.terminate()
                proc.wait(10)
    assert once.returncode == 0 and re.search(r"^\s*1\s+OFFBOARD armed", once.stdout, re.M), once.stdout
    # the GCS link's messages are bridged too, and agree with what the ground station received over UDP
    bridged = got.get("sitl/1/mavlink/HEARTBEAT")
    assert bridged, sorted(got)
    last = bridged[-1]["fields"]
    assert (last["type"], last["autopilot"]) == (heartbeat.type, heartbeat.autopilot)  # the scripted flight is the vehicle's, seen as any flight: armed, in OFFBOARD
    assert last["base_mode"] & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED and (last["custom_mode"] >> 16) & 0xFF == 6
    for key in ("state", "attitude", "position", "estimator", "controller", "wind", "status"):
        samples = got.get(f"sitl/1/{key}", [])
        assert samples, (key, sorted(got))
        for payload in samples:
            schema.validate(payload, key)
    # the telemetry is the flight: the position published is the measurement the plant sent at that tick
    log = np.genfromtxt(tmp_path / "plant.csv", delimiter=",", names=True)
    by_t = {int(t): i for i, t in enumerate(log["t_us"])}
    for payload in got["sitl/1/position"]:
        i = by_t[int(round(payload["t"] * 1e6))]
        sent = [log[f"meas_{a}_m"][i] for a in "xyz"]
        np.testing.assert_allclose(payload["position_ned_m"], sent, atol=1e-5)  # float32 on the wire
        assert np.linalg.norm(np.subtract(sent, [log[f"truth_{a}_m"][i] for a in "xyz"])) < 0.05
    est = got["sitl/1/state"][-1]["position_ned_m"]
    meas = got["sitl/1/position"][-1]["position_ned_m"]
    assert np.linalg.norm(np.subtract(est, meas)) < 0.5
