"""The Zenoh telemetry bridge over real zenoh sessions on loopback (TCP ports 24100–24499).

Rates are checked on a virtual clock handed to ``publish(now=…)`` so counts are exact; publish cost and
reconnection times are measured and printed, never asserted.
"""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.config import VehicleModel, ZenohParams, ZenohRates, load_config
from autopilot.control.types import Command, ControllerDiagnostics, Measurement, Reference
from autopilot.telemetry import schema
from autopilot.telemetry.zenoh_bridge import (CONNECT_RETRY, QUERY_BACKLOG, QUERY_RATE_HZ, QUERY_REFRESH_S,
                                              TickTelemetry, ZenohBridge, build_zenoh_config, cli_overrides,
                                              add_cli_arguments, encode_json)
from sitl_common.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]
_next_port = [24100]


def free_port() -> int:
    """A TCP port in this file's range that nothing listens on now."""
    while _next_port[0] < 24500:
        port = _next_port[0]
        _next_port[0] += 1
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
                return port
            except OSError:
                continue
    raise RuntimeError("no free port in 24100-24499")


def ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def client(port: int) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([ep(port)]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def wait_for(cond, timeout_s: float = 10.0, step_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step_s)
    return cond()


class Collector:
    """Decoded samples per key from a real subscriber."""

    def __init__(self) -> None:
        self.samples: dict[str, list] = {}
        self.lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.samples.setdefault(str(sample.key_expr), []).append(json.loads(sample.payload.to_bytes()))

    def count(self, key: str) -> int:
        with self.lock:
            return len(self.samples.get(key, []))


def flight_inputs(k: int):
    """Measurement, command (with diagnostics) and reference of tick k of a synthetic flight."""
    t = 0.01 * k
    pos = np.array([math.cos(t), math.sin(t), -2.0])
    euler = np.array([0.05, -0.02, 0.1 * t])
    diag = ControllerDiagnostics(z1=np.r_[pos, euler], z2=np.r_[-math.sin(t), math.cos(t), 0, 0, 0, 0.1],
                                 z3=np.array([0.4, -0.2, 0.3, 0.01, 0.02, 0.0]), nominal_input=np.full(6, 0.5),
                                 sigma=np.full(6, 0.01), gain_k1=np.full(6, 0.2), desired_roll_rad=0.04,
                                 desired_pitch_rad=-0.01)
    meas = Measurement(t, pos, euler, gyro_rad_s=np.zeros(3))
    cmd = Command(np.full(4, 600.0), 19.62, np.array([0.01, 0.0, -0.002]), diag)
    ref = Reference(pos + 0.01, np.zeros(3), np.zeros(3), yaw_rad=0.1 * t)
    return t, meas, cmd, ref


def publish_tick(bridge: ZenohBridge, k: int, now: float | None = None, inputs=None, msg=None) -> None:
    """Every documented topic and one MAVLink message, each built only when due (as the app does)."""
    t, meas, cmd, ref = inputs or flight_inputs(k)
    builders = {
        "state": lambda: schema.state(t, cmd.diagnostics),
        "attitude": lambda: schema.attitude(t, meas, cmd.diagnostics, ref),
        "position": lambda: schema.position(t, meas, ref),
        "estimator": lambda: schema.estimator(t, cmd.diagnostics, "fxteso"),
        "controller": lambda: schema.controller(t, cmd, "fxteso-asmc"),
        "wind": lambda: schema.wind(t, (4.0, 0.5, 0.0), cmd.diagnostics.z3),
        "timing": lambda: schema.timing(t, {"ticks": k, "compute_ms": {"p50": 0.2, "p99": float("nan"),
                                                                       "max": 0.5}},
                                        rate_hz=100.0, telemetry=bridge.stats()),
        "status": lambda: schema.status(t, mode="MISSION", armed=True, mission_current=2, mission_count=5),
    }
    for topic, build in builders.items():
        if bridge.due(topic, now):
            bridge.publish(topic, build(), now)
    if msg is None:
        msg = mavlink2.MAVLink_attitude_message(int(t * 1e3), 0.05, -0.02, 0.1 * t, 0.0, 0.0, float("nan"))
    bridge.publish_mavlink(msg, t, now)


# ------------------------------------------------------------------------------------------- configuration

def test_default_session_listens_on_7447_without_multicast_and_connect_joins_a_router(tmp_path):
    conf = build_zenoh_config(ZenohParams(), environ={})
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("connect/endpoints")) == []

    routed = build_zenoh_config(load_config(environ={"AUTOPILOT_ZENOH__CONNECT": "tcp/zenoh:7447"}).zenoh, environ={})
    assert json.loads(routed.get_json("connect/endpoints")) == ["tcp/zenoh:7447"]
    assert json.loads(routed.get_json("listen/endpoints")) == []  # leaves 7447 to a router on this host
    assert json.loads(routed.get_json("connect/exit_on_failure")) is False
    assert json.loads(routed.get_json("connect/retry")) == CONNECT_RETRY

    # ZENOH_CONFIG: the user's json5 file is taken as it is; --zenoh-connect still overrides its connect list
    f = tmp_path / "zenoh.json5"
    f.write_text('{ mode: "client", connect: { endpoints: ["tcp/10.1.2.3:7447"] }, // comment\n }')
    from_env = build_zenoh_config(ZenohParams(), environ={"ZENOH_CONFIG": str(f)})
    assert json.loads(from_env.get_json("mode")) == "client"
    assert json.loads(from_env.get_json("connect/endpoints")) == ["tcp/10.1.2.3:7447"]
    both = build_zenoh_config(ZenohParams(connect=("tcp/zenoh:7447",)), environ={"ZENOH_CONFIG": str(f)})
    assert json.loads(both.get_json("connect/endpoints")) == ["tcp/zenoh:7447"]

    f.write_text("{ mode: ")
    with pytest.raises(ConfigError, match="^ZENOH_CONFIG: cannot load"):
        build_zenoh_config(ZenohParams(), environ={"ZENOH_CONFIG": str(f)})
    with pytest.raises(ConfigError, match=r"^zenoh\.connect\[0\]: must be a zenoh endpoint"):
        load_config(environ={"AUTOPILOT_ZENOH__CONNECT": "zenoh:7447"})
    with pytest.raises(ConfigError, match=r"^zenoh\.rates\.state_hz: must be >= 0"):
        load_config(overrides={"zenoh": {"rates": {"state_hz": -1}}})
    with pytest.raises(ConfigError, match="^vehicle: must be letters"):
        ZenohBridge(ZenohParams(listen=()), "a/b")


def test_cli_flags_become_config_overrides():
    import argparse

    parser = argparse.ArgumentParser()
    add_cli_arguments(parser)
    args = parser.parse_args(["--zenoh-connect", "tcp/zenoh:7447", "--zenoh-vehicle", "7", "--no-zenoh"])
    cfg = load_config(overrides=cli_overrides(args))
    assert cfg.zenoh.connect == ("tcp/zenoh:7447",) and cfg.zenoh.vehicle == "7" and not cfg.zenoh.enabled
    assert cli_overrides(parser.parse_args([])) == {}


# ------------------------------------------------------------------------------------------- schema

def test_builders_validate_and_validate_rejects_bad_payloads():
    t, meas, cmd, ref = flight_inputs(10)
    payloads = {"state": schema.state(t, cmd.diagnostics), "attitude": schema.attitude(t, meas),
                "position": schema.position(t, meas), "estimator": schema.estimator(t, cmd.diagnostics),
                "controller": schema.controller(t, cmd), "wind": schema.wind(t, (4.0, 0.5, 0.0), cmd.diagnostics.z3),
                "timing": schema.timing(t, {"ticks": 3, "period_error_ms": {"p50": 0.1, "p99": float("nan"),
                                                                             "max": 1.0}}),
                "status": schema.status(t, mode="HOLD", armed=False)}
    assert set(payloads) == set(schema.TOPICS)
    for topic, payload in payloads.items():
        decoded = json.loads(encode_json(payload))  # what a subscriber gets
        schema.validate(decoded, topic)
        assert decoded["schema"] == f"fxt-sitl/{topic}/1" and decoded["t"] == pytest.approx(t)
    q = payloads["attitude"]["quaternion_wxyz"]
    assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)

    good = json.loads(encode_json(payloads["position"]))
    for broken, pattern in (({**good, "position_ned_m": [1.0, 2.0]}, r"position_ned_m: expected 3 items"),
                            ({**good, "altitude_m": "high"}, r"altitude_m: expected number"),
                            ({k: v for k, v in good.items() if k != "t"}, r"t: missing"),
                            ({**good, "extra": 1}, r"extra: unknown field"),
                            ({**good, "schema": "fxt-sitl/position/2"}, r"schema: expected")):
        with pytest.raises(schema.SchemaError, match=pattern):
            schema.validate(broken, "position")
    with pytest.raises(schema.SchemaError, match="unknown schema id"):
        schema.validate({"schema": "nope", "t": 0})
    msg = mavlink2.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3)
    schema.validate(json.loads(encode_json(schema.mavlink(1.0, msg))), "mavlink/HEARTBEAT")
    with pytest.raises(schema.SchemaError, match="msg: expected 'ATTITUDE'"):
        schema.validate(json.loads(encode_json(schema.mavlink(1.0, msg))), "mavlink/ATTITUDE")


def test_wind_payload_carries_the_estimate_and_where_it_blows_from():
    """The wind topic is the vehicle's estimate as given; a wind blowing toward the south-east comes from 315°."""
    payload = schema.wind(0.0, (-6.0, 6.0, 0.0), (0.1, -0.2, 0.3, 9.0, 9.0, 9.0))
    np.testing.assert_allclose(payload["wind_ned_mps"], [-6.0, 6.0, 0.0])
    assert payload["direction_from_deg"] == pytest.approx(315.0) and payload["disturbance_ned_mps2"] == [0.1, -0.2, 0.3]
    schema.validate(json.loads(encode_json(payload)), "wind")


# ------------------------------------------------------------------------------------------- data flow

def test_client_without_router_sees_every_topic_at_its_configured_rate():
    port = free_port()
    rates = ZenohRates(state_hz=25.0, attitude_hz=50.0, position_hz=100.0, estimator_hz=20.0, controller_hz=10.0,
                       wind_hz=5.0, timing_hz=1.0, status_hz=2.0, mavlink_hz=4.0)
    bridge = ZenohBridge(ZenohParams(listen=(ep(port),), rates=rates), "rt")
    session = client(port)  # client mode, straight to the bridge's listener: no router anywhere
    got = Collector()
    try:
        session.declare_subscriber("sitl/rt/**", got)
        assert wait_for(lambda: (bridge.publish("probe", {"n": 1}), got.count("sitl/rt/probe") > 0)[1])
        n_ticks = 200  # 2 s of a 100 Hz loop on a virtual clock
        for k in range(n_ticks):
            publish_tick(bridge, k, now=1000.0 + 0.01 * k)
        expected = {f"sitl/rt/{topic}": int(round(getattr(rates, f"{topic}_hz") * n_ticks * 0.01))
                    for topic in schema.TOPICS}
        expected["sitl/rt/mavlink/ATTITUDE"] = int(round(rates.mavlink_hz * n_ticks * 0.01))
        assert wait_for(lambda: all(got.count(k) >= n for k, n in expected.items()), 10.0), \
            {k: got.count(k) for k in expected}
        time.sleep(0.2)
        for key, n in expected.items():
            samples = got.samples[key]
            assert len(samples) == n, key
            topic = key.split("/", 2)[2]
            for payload in samples:
                schema.validate(payload, topic)
            dt = np.diff([p["t"] for p in samples])  # one sample per 1/rate of the loop's clock
            rate = getattr(rates, f"{topic.split('/')[0]}_hz")
            np.testing.assert_allclose(dt, 1.0 / rate, atol=1e-9)
        assert got.samples["sitl/rt/mavlink/ATTITUDE"][0]["fields"]["yawspeed"] is None  # NaN → null
        st = bridge.stats()
        assert st["dropped"] == 0 and st["errors"] == 0
        assert st["published"] == st["sent"] + st["pending"]
    finally:
        session.close()
        bridge.close()


def test_publish_never_blocks_on_an_unreachable_or_slow_session_and_bounds_its_queue():
    # unreachable: a peer whose only endpoint is a router that is not there
    dead = ZenohBridge(ZenohParams(listen=(), connect=(ep(free_port()),), queue_size=64), "dead")
    # slow: a subscriber that takes 20 ms per sample on large payloads
    port = free_port()
    slow = ZenohBridge(ZenohParams(listen=(ep(port),), queue_size=64), "slow")
    session = client(port)
    seen = [0]
    session.declare_subscriber("sitl/slow/**", lambda s: (time.sleep(0.02), seen.__setitem__(0, seen[0] + 1)))
    time.sleep(0.3)
    big = {"schema": "x", "blob": list(range(20000))}
    try:
        for bridge in (dead, slow):
            costs = np.empty(20000)
            clock = time.perf_counter_ns
            for i in range(costs.size):
                a = clock()
                bridge.publish("burst", big)
                costs[i] = clock() - a
            st = bridge.stats()
            p50, p99 = np.percentile(costs, [50, 99]) / 1e3
            print(f"\n[{bridge.vehicle}] publish() cost over {costs.size} calls: p50 {p50:.1f} µs, p99 {p99:.1f} µs, "
                  f"max {costs.max() / 1e3:.1f} µs; {st}")
            assert st["queue_max"] <= 64
            assert st["dropped"] > 0  # the producer outran the worker: the oldest entries went
            bridge.close(timeout_s=10.0)
            st = bridge.stats()
            assert st["pending"] == 0
            assert st["published"] == costs.size == st["sent"] + st["errors"] + st["dropped"]
            assert not bridge.publish("burst", big)  # closed
    finally:
        session.close()
        dead.close()
        slow.close()


def paced_loop(bridge: ZenohBridge | None, n: int = 150, rate_hz: float = 100.0):
    """A real-time loop on absolute deadlines; returns per-tick telemetry cost (ns) and period errors (ms)."""
    costs, stamps = np.zeros(n), np.zeros(n)
    inputs = [flight_inputs(k) for k in range(n)]
    msgs = [mavlink2.MAVLink_attitude_message(k, 0.05, -0.02, 0.0, 0.0, 0.0, 0.0) for k in range(n)]
    t0 = time.monotonic()
    for k in range(n):
        stamps[k] = time.monotonic()
        if bridge is not None:
            a = time.perf_counter_ns()
            publish_tick(bridge, k, inputs=inputs[k], msg=msgs[k])
            costs[k] = time.perf_counter_ns() - a
        time.sleep(max(0.0, t0 + (k + 1) / rate_hz - time.monotonic()))
    return costs, np.abs(np.diff(stamps) - 1.0 / rate_hz) * 1e3


def test_100hz_loop_keeps_up_with_every_topic_and_no_drops():
    """A real-time 100 Hz loop with the full telemetry set: everything published is sent (figures printed)."""
    port = free_port()
    bridge = ZenohBridge(ZenohParams(listen=(ep(port),)), "loop")
    session = client(port)
    got = Collector()
    session.declare_subscriber("sitl/loop/**", got)
    time.sleep(0.3)
    try:
        _, err_off = paced_loop(None)
        costs, err_on = paced_loop(bridge)
        bridge.close(timeout_s=5.0)
        st = bridge.stats()
        print(f"\n100 Hz loop: telemetry per tick (due + build + publish) p50 {np.percentile(costs, 50) / 1e3:.1f} µs,"
              f" p99 {np.percentile(costs, 99) / 1e3:.1f} µs, max {costs.max() / 1e3:.1f} µs; period error p50/p99 "
              f"{np.percentile(err_off, 50):.3f}/{np.percentile(err_off, 99):.3f} ms without the bridge, "
              f"{np.percentile(err_on, 50):.3f}/{np.percentile(err_on, 99):.3f} ms with it; {st}")
        assert st["dropped"] == 0 and st["errors"] == 0 and st["pending"] == 0
        assert st["published"] == st["sent"] > 150
        assert wait_for(lambda: sum(got.count(k) for k in list(got.samples)) == st["sent"], 5.0)
    finally:
        session.close()


def test_bad_payloads_and_keys_are_counted_not_fatal(caplog):
    port = free_port()
    bridge = ZenohBridge(ZenohParams(listen=(ep(port),)), "bad")
    try:
        loop = {}
        loop["self"] = loop  # not JSON
        assert bridge.publish("state", loop)
        assert bridge.publish("bad*key", {"a": 1})
        assert bridge.publish("odd", {"arr": np.arange(3), "raw": b"\x01\x02", "inf": float("inf")})
        assert wait_for(lambda: bridge.stats()["pending"] == 0)
        st = bridge.stats()
        assert st["errors"] == 2 and st["sent"] == 1
        assert bridge.snapshot()["topics"]["odd"]["raw"] == b"\x01\x02"
        assert json.loads(encode_json(bridge.snapshot()["topics"]["odd"])) == {"arr": [0, 1, 2], "raw": [1, 2],
                                                                                 "inf": None}
    finally:
        bridge.close()


# ------------------------------------------------------------------------------------------- liveliness, queries

def test_liveliness_token_appears_and_disappears_on_close():
    port = free_port()
    hub = ZenohBridge(ZenohParams(listen=(ep(port),)), "hub")  # someone to connect to
    session = client(port)
    events = []
    session.liveliness().declare_subscriber("sitl/*", lambda s: events.append((str(s.key_expr), s.kind)),
                                            history=True)
    try:
        bridge = ZenohBridge(ZenohParams(listen=(), connect=(ep(port),)), "v9")
        assert wait_for(lambda: ("sitl/v9", zenoh.SampleKind.PUT) in events)
        assert ("sitl/hub", zenoh.SampleKind.PUT) in events
        # a liveliness query right after a peer joined may come back empty: ask until the network settles
        assert wait_for(lambda: sorted(str(r.ok.key_expr) for r in session.liveliness().get("sitl/*", timeout=2.0)
                                       if r.ok) == ["sitl/hub", "sitl/v9"], 5.0, 0.1)
        bridge.close()
        assert wait_for(lambda: ("sitl/v9", zenoh.SampleKind.DELETE) in events)
    finally:
        session.close()
        hub.close()


CHILD = textwrap.dedent("""
    import sys, time
    from autopilot.config import ZenohParams
    from autopilot.telemetry.zenoh_bridge import ZenohBridge
    bridge = ZenohBridge(ZenohParams(listen=(), connect=(sys.argv[1],)), sys.argv[2])
    print("ready", flush=True)
    k = 0
    while True:
        bridge.publish("status", {"schema": "fxt-sitl/status/1", "t": k * 0.01, "mode": "HOLD", "armed": False})
        k += 1
        time.sleep(0.01)
""")


def test_liveliness_token_disappears_when_the_process_is_killed():
    port = free_port()
    hub = ZenohBridge(ZenohParams(listen=(ep(port),)), "hub2")
    events = []
    hub.session.liveliness().declare_subscriber("sitl/*", lambda s: events.append((str(s.key_expr), s.kind)))
    child = subprocess.Popen([sys.executable, "-c", CHILD, ep(port), "doomed"], stdout=subprocess.PIPE, text=True,
                             cwd=ROOT)
    try:
        assert child.stdout.readline().strip() == "ready"
        assert wait_for(lambda: ("sitl/doomed", zenoh.SampleKind.PUT) in events)
        child.send_signal(signal.SIGKILL)
        child.wait(10)
        t0 = time.monotonic()
        assert wait_for(lambda: ("sitl/doomed", zenoh.SampleKind.DELETE) in events, 15.0)
        print(f"\ntoken gone {time.monotonic() - t0:.2f} s after SIGKILL")
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        hub.close()


def test_snapshot_and_params_queryables_answer():
    port = free_port()
    calls = {"fail": False}

    def extras():
        if calls["fail"]:
            raise RuntimeError("commander busy")
        return {"status": {"mode": "HOLD"}, "topics": "must not override"}

    bridge = ZenohBridge(ZenohParams(listen=(ep(port),)), "q1", snapshot=extras,
                         parameters=lambda: {"ESO_K1_X": 10.0, "NOM_MASS": 1.75})
    session = client(port)
    try:
        for k in range(3):
            publish_tick(bridge, k, now=float(k))
        assert wait_for(lambda: bridge.stats()["pending"] == 0)
        replies = list(session.get("sitl/q1/snapshot", timeout=3.0))
        assert len(replies) == 1 and replies[0].ok is not None
        snap = json.loads(replies[0].ok.payload.to_bytes())
        schema.validate(snap, "snapshot")
        assert snap["vehicle"] == "q1" and snap["status"] == {"mode": "HOLD"}
        assert set(schema.TOPICS) <= set(snap["topics"]) and "mavlink/ATTITUDE" in snap["topics"]
        for topic in schema.TOPICS:
            schema.validate(snap["topics"][topic], topic)
        assert snap["t"] == pytest.approx(0.02) and snap["bridge"]["sent"] == bridge.stats()["sent"]
        # a wildcard query finds it too
        assert [r.ok.key_expr for r in session.get("sitl/*/snapshot", timeout=3.0) if r.ok] == ["sitl/q1/snapshot"]
        params = json.loads(next(iter(session.get("sitl/q1/params", timeout=3.0))).ok.payload.to_bytes())
        schema.validate(params, "params")
        assert params["params"] == {"ESO_K1_X": 10.0, "NOM_MASS": 1.75}
        calls["fail"] = True
        time.sleep(1.5 * QUERY_REFRESH_S)  # past the last reply's lifetime: the next query builds anew
        reply = next(iter(session.get("sitl/q1/snapshot", timeout=3.0)))
        assert reply.ok is None and "commander busy" in reply.err.payload.to_string()
        assert bridge.publish("probe", {"still": "alive"})
    finally:
        session.close()
        bridge.close()


def test_a_query_flood_is_answered_at_a_bounded_rate_from_a_reply_rebuilt_at_most_every_refresh_interval():
    """150 queries/s for 1 s: at most QUERY_RATE_HZ a second answered (zenoh drops the rest before Python sees
    them), every answer whole, the snapshot built about 1 s / QUERY_REFRESH_S times, not 150."""
    port = free_port()
    builds = []
    bridge = ZenohBridge(ZenohParams(listen=(ep(port),)), "q2", snapshot=lambda: builds.append(1) or {})
    session = client(port)
    try:
        replies = []
        t0 = time.monotonic()
        for k in range(150):
            session.get("sitl/q2/snapshot", replies.append, timeout=3.0)
            time.sleep(max(0.0, t0 + (k + 1) / 150.0 - time.monotonic()))
        time.sleep(0.5)  # the last answers (and nothing more comes)
        elapsed = time.monotonic() - t0
        assert all(r.ok is not None for r in replies)
        assert json.loads(replies[-1].ok.payload.to_bytes())["vehicle"] == "q2"
        st = bridge.stats()
        assert st["queries"] == len(replies) and st["query_builds"] == len(builds)
        assert 10 <= len(replies) <= elapsed * QUERY_RATE_HZ + QUERY_BACKLOG + 2
        assert 1 <= len(builds) <= elapsed / QUERY_REFRESH_S + 2
    finally:
        session.close()
        bridge.close()


# ------------------------------------------------------------------------------------------- routers

def start_router(port: int) -> subprocess.Popen:
    """A real zenoh router: `sitl router` (the eclipse-zenoh runtime in router mode; no zenohd wheel exists)."""
    proc = subprocess.Popen([sys.executable, "-m", "gcs_tools.cli", "router", "--listen", ep(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    line = proc.stdout.readline()
    assert "listening on" in line, line
    return proc


def test_router_down_at_start_then_killed_then_back_the_loop_never_stalls():
    port = free_port()
    bridge = ZenohBridge(ZenohParams(connect=(ep(port),)), "r1")  # router not there yet
    stop = threading.Event()
    ticks, worst = [0], [0.0]

    def loop():  # the 100 Hz loop keeps publishing whatever the router does
        k = 0
        while not stop.is_set():
            a = time.perf_counter()
            publish_tick(bridge, k)
            worst[0] = max(worst[0], time.perf_counter() - a)
            k += 1
            ticks[0] = k
            time.sleep(0.01)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    router = start_router(port)
    sessions = []
    try:
        def sees_data(label: str) -> float:
            t0 = time.monotonic()
            s = client(port)
            sessions.append(s)
            got = Collector()
            s.declare_subscriber("sitl/r1/position", got)
            assert wait_for(lambda: got.count("sitl/r1/position") >= 5, 15.0), label
            for payload in got.samples["sitl/r1/position"]:
                schema.validate(payload, "position")
            return time.monotonic() - t0

        first = sees_data("router started after the bridge")
        router.kill()
        router.wait(10)
        n0 = ticks[0]
        time.sleep(1.0)
        assert ticks[0] - n0 > 50  # the loop ran on through the router's death
        router = start_router(port)
        again = sees_data("router restarted")
        print(f"\ndata via router {first:.2f} s after it came up; {again:.2f} s after its restart; worst "
              f"per-tick publish {worst[0] * 1e3:.2f} ms over {ticks[0]} ticks; {bridge.stats()}")
    finally:
        stop.set()
        thread.join(5)
        for s in sessions:
            s.close()
        bridge.close()
        router.kill()
        router.wait(10)


def test_second_vehicle_on_the_default_port_joins_the_first():
    port = free_port()
    first = ZenohBridge(ZenohParams(listen=(ep(port),)), "one")
    second = ZenohBridge(ZenohParams(listen=(ep(port),)), "two")  # port taken: joins "one" as a peer
    session = client(port)
    got = Collector()
    try:
        session.declare_subscriber("sitl/*/hello", got)

        def both_seen() -> bool:
            for bridge in (first, second):
                bridge.publish("hello", {"from": bridge.vehicle})  # not a rate-limited topic
            return got.count("sitl/one/hello") > 0 and got.count("sitl/two/hello") > 0

        assert wait_for(both_seen)
        assert wait_for(lambda: sorted(str(r.ok.key_expr) for r in session.liveliness().get("sitl/*", timeout=2.0)
                                       if r.ok) == ["sitl/one", "sitl/two"], 5.0, 0.1)
    finally:
        session.close()
        second.close()
        first.close()


def test_tick_telemetry_publishes_from_flight_core_records():
    """The core's listener builds and publishes the due topics from the core's TickRecord."""
    from autopilot.core import TickRecord
    from autopilot.timing import TickTimer

    port = free_port()
    config = load_config(overrides={"zenoh": {"listen": [ep(port)], "vehicle": "core"}, "run": {"scenario": "paper"}})
    bridge = ZenohBridge(config.zenoh)
    timer = TickTimer(0.01)
    listener = TickTelemetry(bridge, config, timer)
    session = client(port)
    got = Collector()
    try:
        session.declare_subscriber("sitl/core/**", got)
        time.sleep(0.3)
        for k in range(120):
            t, meas, cmd, ref = flight_inputs(k)
            timer.record(int(t * 1e6), k * 10_000_000, k * 10_000_000 + 200_000, k * 10_000_000 + 250_000)
            listener(TickRecord(int(t * 1e6), True, True, ref, meas, cmd, wind_ned_mps=(4.0, 0.5, 0.0)))
            time.sleep(0.01)
        assert wait_for(lambda: all(got.count(f"sitl/core/{t}") for t in schema.TOPICS), 5.0), list(got.samples)
        for topic in schema.TOPICS:
            for payload in got.samples[f"sitl/core/{topic}"]:
                schema.validate(payload, topic)
        status = got.samples["sitl/core/status"][-1]
        assert status["mode"] == "PAPER" and status["armed"] is True and status["controller"] == "fxteso-asmc"
        timing = got.samples["sitl/core/timing"][-1]
        assert timing["compute_ms"]["p50"] == pytest.approx(0.2) and 0 < timing["ticks"] <= 100  # last second
        pos = got.samples["sitl/core/position"][-1]
        k = int(round(pos["t"] / 0.01))
        np.testing.assert_allclose(pos["position_ned_m"], flight_inputs(k)[1].position_ned_m)
    finally:
        session.close()
        bridge.close()
