"""`sitl health autopilot | plant | router` (the compose health checks) against live processes: healthy while
the plant and the autopilot fly their HIL loop, unhealthy (exit 1, one line saying why) once the plant is
frozen (SIGSTOP), healthy again when it resumes; the router check against a live `sitl router` and against
nothing. Plus the verdicts on made-up snapshots and /proc/net/snmp readings.

The plant check counts the UDP datagrams of the whole network namespace, so the live pair runs in a private one
(``unshare --net``, entered with ``nsenter``; root, as on this project's machines and CI): there plant and
autopilot share it, in compose each has its own. Ports 25300-25399.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs_tools.health import loop_verdict, traffic_verdict, udp_counters

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def free_port(kind: int) -> int:
    for port in range(25300, 25400):
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free port in 25300-25399")


def health(*args: str, netns: list[str] = (), timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([*netns, sys.executable, "-m", "gcs_tools.health", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout_s)


def wait_exit_code(args: tuple[str, ...], code: int, within_s: float, netns: list[str] = ()
                   ) -> subprocess.CompletedProcess:
    deadline = time.monotonic() + within_s
    while True:
        out = health(*args, netns=netns)
        if out.returncode == code or time.monotonic() > deadline:
            return out
        time.sleep(0.3)


def test_loop_verdict_reads_the_snapshots_loop():
    fresh = {"loop": {"ticks": 500, "since_tick_s": 0.01, "rate_hz": 100.0}, "status": {"mode": "HOLD"}}
    assert loop_verdict(fresh, 1.0) == (True, "500 HIL ticks answered, the last 10 ms ago, HOLD")
    stale = {"loop": {"ticks": 500, "since_tick_s": 3.2}, "status": {"mode": "LAND", "failsafe": "sensors_lost"}}
    healthy, why = loop_verdict(stale, 1.0)
    assert not healthy and why == "last HIL tick 3.2 s ago (limit 1 s) after 500 ticks, failsafe sensors_lost"
    assert loop_verdict({"loop": {"ticks": 0, "since_tick_s": None}}, 1.0)[0] is False
    assert "no loop state" in loop_verdict({"topics": {}}, 1.0)[1]


def test_traffic_verdict_needs_both_directions_at_the_rate(tmp_path):
    snmp = tmp_path / "snmp"
    snmp.write_text("Ip: Forwarding DefaultTTL\nIp: 1 64\n"
                    "Udp: InDatagrams NoPorts InErrors OutDatagrams RcvbufErrors SndbufErrors\n"
                    "Udp: 1000 0 0 4000 0 0\n")
    before = udp_counters(str(snmp))
    assert before == {"InDatagrams": 1000, "NoPorts": 0, "InErrors": 0, "OutDatagrams": 4000,
                      "RcvbufErrors": 0, "SndbufErrors": 0}
    flying = {**before, "InDatagrams": 1100, "OutDatagrams": 4400}
    assert traffic_verdict(before, flying, 1.0, 50.0)[0]
    paused = {**before, "InDatagrams": 1001, "OutDatagrams": 4400}  # ticks sent, no replies
    healthy, why = traffic_verdict(before, paused, 1.0, 50.0)
    assert not healthy and "1 datagrams/s in, 400 out" in why
    assert udp_counters()["InDatagrams"] >= 0  # this machine's own namespace reads


@pytest.fixture
def flying_pair(tmp_path):
    """A real-time plant and a GCS-flown autopilot (as compose runs them) in a network namespace of their own,
    the autopilot listening on Zenoh there; → (plant process, endpoint, the nsenter prefix of the namespace)."""
    if os.geteuid() != 0 or not (shutil.which("unshare") and shutil.which("nsenter") and shutil.which("ip")):
        pytest.skip("a private network namespace needs root, unshare, nsenter and ip")
    holder = subprocess.Popen(["unshare", "--net", "sh", "-c", "ip link set lo up && echo up && exec sleep 600"],
                              stdout=subprocess.PIPE, text=True)  # holds the namespace until killed
    assert holder.stdout.readline().strip() == "up"
    netns = ["nsenter", f"--net=/proc/{holder.pid}/ns/net"]
    plant_port, endpoint = 4560, "tcp/127.0.0.1:7447"  # the namespace is empty: the defaults are free
    env = {**os.environ, "AUTOPILOT_GCS__LISTEN_PORT": "0", "AUTOPILOT_GCS__OUTPUTS": "", "PYTHONUNBUFFERED": "1"}
    plant = subprocess.Popen([*netns, str(BIN / "sitl-plant"), "--realtime", "--host", "127.0.0.1",
                              "--port", str(plant_port)],
                             stdout=(tmp_path / "plant.log").open("w"), stderr=subprocess.STDOUT)
    autopilot = subprocess.Popen([*netns, str(BIN / "autopilot"), "--plant", f"127.0.0.1:{plant_port}",
                                  "--zenoh-listen", endpoint], env=env,
                                 stdout=(tmp_path / "autopilot.log").open("w"), stderr=subprocess.STDOUT)
    try:
        yield plant, endpoint, netns
    finally:
        holder.kill()
        holder.wait()
        for proc in (autopilot, plant):
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGCONT)
                proc.terminate()
        for proc in (autopilot, plant):
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_health_checks_tell_a_flying_loop_from_a_frozen_plant(flying_pair):
    plant, endpoint, netns = flying_pair
    autopilot_check = ("autopilot", "--connect", endpoint, "--max-age", "1")
    up = wait_exit_code(autopilot_check, 0, within_s=30, netns=netns)
    assert up.returncode == 0 and "HIL ticks answered" in up.stdout, up.stdout + up.stderr
    traffic = health("plant", "--window", "1", netns=netns)
    assert traffic.returncode == 0 and "HIL ticks exchanged" in traffic.stdout, traffic.stdout + traffic.stderr

    os.kill(plant.pid, signal.SIGSTOP)  # a plant that hangs: no ticks, no replies
    try:
        stale = wait_exit_code(autopilot_check, 1, within_s=10, netns=netns)
        assert stale.returncode == 1 and "last HIL tick" in stale.stderr, stale.stdout + stale.stderr
        assert stale.stderr.count("\n") == 1  # one line
        quiet = health("plant", "--window", "1", netns=netns)
        assert quiet.returncode == 1 and "no autopilot is answering" in quiet.stderr, quiet.stdout + quiet.stderr
    finally:
        os.kill(plant.pid, signal.SIGCONT)
    back = wait_exit_code(autopilot_check, 0, within_s=15, netns=netns)
    assert back.returncode == 0, back.stdout + back.stderr


def test_router_check_routes_a_query_through_a_live_router():
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    nobody = health("router", "--connect", endpoint, "--timeout", "1")
    assert nobody.returncode == 1 and "no zenoh node answers" in nobody.stderr
    router = subprocess.Popen([sys.executable, "-m", "gcs_tools.cli", "router", "--listen", endpoint], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert "listening on" in router.stdout.readline()
        routed = health("router", "--connect", endpoint)
        assert routed.returncode == 0 and "routes queries" in routed.stdout, routed.stdout + routed.stderr
    finally:
        router.terminate()
        router.wait(10)


def test_a_plain_peer_is_not_a_router(flying_pair):
    _, endpoint, netns = flying_pair  # the autopilot's own listening peer session
    wait_exit_code(("autopilot", "--connect", endpoint), 0, within_s=30, netns=netns)
    peer = health("router", "--connect", endpoint, "--timeout", "1", netns=netns)
    assert peer.returncode == 1 and "is not a router" in peer.stderr, peer.stdout + peer.stderr
