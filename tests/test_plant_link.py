"""The plant's HIL link (docs/hil-contract.md), tested against the real ``python -m sitl_plant`` process.

The autopilot side is played here with pymavlink over real UDP sockets on 127.0.0.1 (the plant binds port 0
and names its port in its first line). Assertions are on protocol structure and physics, never on timing.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from sitl_common.mavlink_wire import DatagramDecoder, FrameEncoder
from sitl_plant.config import load_config
from sitl_plant.flightlog import PLANT_COLUMNS, TIMING_COLUMNS
from sitl_plant.hil_link import (FIELDS_ACCEL, FIELDS_BARO, FIELDS_DIFF_PRESSURE, FIELDS_GYRO, FIELDS_MAG,
                                 HIL_SENSOR_FIELDS, SIM_COMPONENT_ID, SIM_SYSTEM_ID, TickEncoder, decode_controls)
from sitl_plant.plant import Plant

REPO = Path(__file__).resolve().parents[1]
PERIOD_US = 10_000  # 100 Hz
HOVER_FRACTION = 0.601  # ~ sqrt(m g / (4 C_T)) / Omega_max = 601 rad/s / 1000


# --- the real plant process ---------------------------------------------------------------------------


class PlantProcess:
    """``python -m sitl_plant`` on 127.0.0.1, any free port; stdout collected by a reader thread."""

    def __init__(self, *args: str, env: dict[str, str] | None = None):
        cmd = [sys.executable, "-m", "sitl_plant", "--host", "127.0.0.1", "--port", "0", *args]
        self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     env={**os.environ, **(env or {})})
        self.lines: list[str] = []
        self._ready = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        assert self._ready.wait(30), f"plant did not start: {self.lines}"
        port = next(int(m.group(1)) for line in self.lines if (m := re.search(r"listening on [\d.]+:(\d+)", line)))
        self.address = ("127.0.0.1", port)

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if "listening on" in line:
                self._ready.set()
        self._ready.set()

    def output(self) -> str:
        return "\n".join(self.lines)

    def wait(self, timeout: float = 20.0) -> int:
        rc = self.proc.wait(timeout)
        self._reader.join(5)
        return rc

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.wait()

    def __enter__(self) -> "PlantProcess":
        return self

    def __exit__(self, *exc) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


# --- the autopilot side, played with pymavlink -----------------------------------------------------


class Autopilot:
    """A UDP socket speaking the autopilot's side of the contract (sysid 1, compid 1)."""

    def __init__(self, plant_address: tuple[str, int]):
        self.plant = plant_address
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, 1, 1)
        self.parser = mavlink.MAVLink(None)
        self.pending: list = []

    def heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 0))

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.plant)
        self.mav.seq = (self.mav.seq + 1) % 256

    def reply(self, t_us: int, fractions=(HOVER_FRACTION,) * 4, armed: bool = True) -> None:
        controls = list(fractions) + [0.0] * (16 - len(fractions))
        mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        self.send(self.mav.hil_actuator_controls_encode(t_us, controls, mode,
                                                        mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP))

    def recv(self, timeout: float):
        """Next message from the plant (each datagram parsed whole), or None after ``timeout`` s."""
        end = time.monotonic() + timeout
        while not self.pending:
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data, _ = self.sock.recvfrom(4096)
            except socket.timeout:
                return None
            self.pending.extend(self.parser.parse_buffer(data) or [])
        return self.pending.pop(0)

    def tick(self, timeout: float = 10.0) -> list:
        """Messages up to and including the next HIL_SENSOR."""
        msgs = []
        while True:
            m = self.recv(timeout)
            assert m is not None, f"no HIL_SENSOR within {timeout} s (got {[x.get_type() for x in msgs]})"
            msgs.append(m)
            if m.get_type() == "HIL_SENSOR":
                return msgs

    def fly(self, n_ticks: int, fractions=(HOVER_FRACTION,) * 4) -> list[list]:
        ticks = []
        for _ in range(n_ticks):
            msgs = self.tick()
            ticks.append(msgs)
            self.reply(msgs[-1].time_usec, fractions)
        return ticks

    def close(self) -> None:
        self.sock.close()


class ReplyingAutopilot(threading.Thread):
    """An autopilot thread answering the k-th HIL_SENSOR with ``fractions(k)`` (none where ``skip(k)``)."""

    def __init__(self, plant_address, fractions=lambda k: (HOVER_FRACTION,) * 4, skip=lambda k: False):
        super().__init__(daemon=True)
        self.ap = Autopilot(plant_address)
        self.fractions, self.skip = fractions, skip
        self.sensor_times: list[int] = []
        self.halt = threading.Event()

    def run(self) -> None:
        self.ap.heartbeat()
        last_hb = time.monotonic()
        while not self.halt.is_set():
            m = self.ap.recv(0.2)
            if time.monotonic() - last_hb > 1.0:
                self.ap.heartbeat()
                last_hb = time.monotonic()
            if m is None or m.get_type() != "HIL_SENSOR":
                continue
            self.sensor_times.append(m.time_usec)
            k = len(self.sensor_times) - 1
            if not self.skip(k):
                self.ap.reply(m.time_usec, self.fractions(k))

    def finish(self) -> None:
        self.halt.set()
        self.join(5)
        self.ap.close()


def cycling_fraction(k: int) -> float:
    """A different command for each of 7 ticks in a row: which tick's reply was flown can be told."""
    return 0.6 + 0.001 * (k % 7)


def recent_reply(cmd1_rad_s: float, k: int, fraction=cycling_fraction, back: int = 6) -> int | None:
    """Which of the ticks k−1 … k−back had its reply (``fraction(j)`` on motor 1) flown at tick k, or None."""
    for j in range(k - 1, max(-1, k - 1 - back), -1):
        if math.isclose(cmd1_rad_s, 1000.0 * fraction(j), rel_tol=1e-6):
            return j
    return None


def load_csv(path: Path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", names=True)


# --- pure pieces of the link ---------------------------------------------------------------------------


def _frame(msg, *, mavlink1: bool = False) -> bytes:
    return msg.pack(mavlink.MAVLink(None, 1, 1), force_mavlink1=mavlink1)


def _unknown_id_frame(msg_id: int = 0xABCDE) -> bytes:
    header = struct.pack("<BBBBBBBHB", 0xFD, 2, 0, 0, 0, 1, 1, msg_id & 0xFFFF, msg_id >> 16)
    return header + b"\x01\x02" + b"\x00\x00"


def bad_datagrams() -> dict[str, bytes]:
    """One datagram of each kind of bad input, by the counter name the plant must report."""
    good = _frame(mavlink.MAVLink_hil_actuator_controls_message(10_000, [0.5] * 16, 128, 1))
    corrupt = bytearray(good)
    corrupt[12] ^= 0xFF
    bad_flags = bytearray(_frame(mavlink.MAVLink_heartbeat_message(2, 0, 0, 0, 0, 3)))
    bad_flags[2] = 0x80  # an incompat flag nobody defines
    rng = np.random.default_rng(1)
    noise = bytes([0x42]) + rng.integers(0, 256, 80, dtype=np.uint8).tobytes()
    return {
        "not_mavlink": noise,
        "truncated": good[: len(good) // 2],
        "bad_crc": bytes(corrupt),
        "mavlink1": _frame(mavlink.MAVLink_heartbeat_message(2, 0, 0, 0, 0, 3), mavlink1=True),
        "unknown_id": _unknown_id_frame(),
        "bad_header": bytes(bad_flags),
        "unexpected_msg": _frame(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)),
        "not_from_peer": good,
    }


def test_decoder_classifies_each_kind_and_recovers_after_a_bad_datagram():
    """The plant's input goes through the shared codec: each bad datagram counts exactly its own kind."""
    decoder = DatagramDecoder()
    good = _frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    for kind, data in bad_datagrams().items():
        before = dict(decoder.drops)
        frames = decoder.split(data)
        changed = {k: v - before[k] for k, v in decoder.drops.items() if v != before[k]}
        if kind in ("unexpected_msg", "not_from_peer"):  # well-formed: judged by the runner, not the codec
            assert changed == {} and len(frames) == 1
        else:
            assert frames == [] and changed == {kind: 1}, (kind, changed)
        frames = decoder.split(good)  # the next datagram is unaffected
        assert [lay.name for lay, _ in frames] == ["HEARTBEAT"], kind
    two = good + _frame(mavlink.MAVLink_hil_actuator_controls_message(1, [0.1] * 16, 0, 1))
    frames = decoder.split(two)
    assert [lay.name for lay, _ in frames] == ["HEARTBEAT", "HIL_ACTUATOR_CONTROLS"]
    assert frames[1][0].unpack(frames[1][1])[0] == 1  # time_usec, straight from the wire tuple


def test_decode_controls_maps_fractions_clamps_and_zeroes_nonfinite():
    cmd, armed, nonfinite, clamped = decode_controls([0.5, 1.5, -0.2, math.nan] + [9.0] * 12, 128, 1000.0)
    assert armed and cmd == (500.0, 1000.0, 0.0, 0.0) and (nonfinite, clamped) == (1, 2)
    cmd, armed, nonfinite, clamped = decode_controls([0.5, math.inf, 0.2, 0.3], 0, 1000.0)
    assert not armed and cmd == (0.0,) * 4 and (nonfinite, clamped) == (0, 0)


def test_tick_frames_are_byte_identical_to_pymavlink():
    plant = Plant(load_config())
    encoder = FrameEncoder(SIM_SYSTEM_ID, SIM_COMPONENT_ID)
    encoder.seq = 250  # wraps inside the tick
    frames = TickEncoder(encoder).encode(0, plant.measure(), restart=True, held_ticks=3)
    assert len(frames) == 5  # t = 0 carries a GPS fix; a held-tick report as asked
    mav = mavlink.MAVLink(None, SIM_SYSTEM_ID, SIM_COMPONENT_ID)
    parser = mavlink.MAVLink(None)
    for frame in frames:
        (msg,) = parser.parse_buffer(frame)
        mav.seq = msg.get_seq()
        assert msg.pack(mav) == frame, msg.get_type()


# --- the process: contract, lockstep, logs ---------------------------------------------------------------


def test_lockstep_contract_order_fields_and_logs(tmp_path):
    n_ticks = 60
    log_dir = tmp_path / "logs"
    quiet = {"SITL_PLANT_LINK__RESEND_INTERVAL_S": "5"}  # no resend during the pauses below
    with PlantProcess("--duration", f"{n_ticks / 100}", "--wind-intensity", "none", "--seed", "3",
                      "--log-dir", str(log_dir), "--peer-timeout", "10", env=quiet) as plant:
        ap = Autopilot(plant.address)
        assert ap.recv(0.3) is None  # nothing is sent before a HEARTBEAT
        ap.heartbeat()
        ticks = []
        for k in range(n_ticks):
            msgs = ap.tick()
            ticks.append(msgs)
            t_us = msgs[-1].time_usec
            if k == 20:  # lockstep: no reply, no new tick; a stale reply does not count either
                assert ap.recv(0.3) is None
                ap.reply(t_us - PERIOD_US)
                ap.reply(t_us + PERIOD_US)
                assert ap.recv(0.2) is None
            armed = k >= 10  # disarmed first: the plant must fly zeros whatever the controls say
            ap.reply(t_us, (0.7,) * 4, armed=armed)
        assert plant.wait() == 0
        ap.close()

    for k, msgs in enumerate(ticks):
        types = [m.get_type() for m in msgs]
        expected = ["ATTITUDE", "ODOMETRY"] + (["HIL_GPS"] if k % 10 == 0 else []) + ["HIL_SENSOR"]
        assert types == expected, (k, types)  # HIL_GPS at 10 Hz, HIL_SENSOR last
        att, odo, sensor = msgs[0], msgs[1], msgs[-1]
        t_us = k * PERIOD_US  # simulation time, exactly one period apart
        assert sensor.time_usec == odo.time_usec == t_us and att.time_boot_ms == t_us // 1000
        for m in msgs:
            h = m.get_header()
            assert (h.srcSystem, h.srcComponent) == (SIM_SYSTEM_ID, SIM_COMPONENT_ID)
            assert m.get_msgbuf()[0] == mavlink.PROTOCOL_MARKER_V2
        assert (odo.frame_id, odo.child_frame_id) == (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD)
        assert all(math.isnan(v) for v in (odo.vx, odo.vy, odo.vz, odo.rollspeed, odo.pitchspeed, odo.yawspeed))
        assert math.isnan(odo.pose_covariance[0]) and math.isnan(odo.velocity_covariance[0])
        assert abs(math.hypot(*odo.q) - 1.0) < 1e-6
        # tick 0 of the flight carries the plant's restart marker (HIL_SENSOR_UPDATED_RESET), no other tick
        marker = mavlink.HIL_SENSOR_UPDATED_RESET if k == 0 else 0
        assert sensor.id == 0 and sensor.fields_updated == HIL_SENSOR_FIELDS | marker and odo.reset_counter == 0
        for group in (FIELDS_ACCEL, FIELDS_GYRO, FIELDS_MAG, FIELDS_BARO):
            assert sensor.fields_updated & group == group
        assert not sensor.fields_updated & FIELDS_DIFF_PRESSURE
        if k % 10 == 0:
            gps = msgs[2]
            assert gps.time_usec == t_us and gps.fix_type == 3
            assert abs(gps.lat / 1e7 - 47.397742) < 1e-4 and abs(gps.lon / 1e7 - 8.545594) < 1e-4
    # physics through the link: resting on the ground while disarmed, climbing once armed at 0.7 Omega_max
    first, last = ticks[0][-1], ticks[-1][-1]
    assert abs(first.zacc + 9.81) < 0.3  # specific force at rest
    assert abs(ticks[9][1].z) < 0.02 and ticks[-1][1].z < -0.1  # NED: z < 0 is up

    out = plant.output()
    assert "stale_reply 2" in out and "summary (lockstep): 60 ticks" in out
    data = load_csv(log_dir / "plant.csv")
    assert data.dtype.names == PLANT_COLUMNS and data.shape == (n_ticks,)
    assert np.array_equal(data["t_us"], np.arange(n_ticks) * PERIOD_US)
    assert np.all(data["cmd1_rad_s"][:10] == 0) and np.allclose(data["cmd1_rad_s"][10:], 700.0, rtol=1e-6)
    assert np.array_equal(data["armed"], (np.arange(n_ticks) >= 10).astype(float))
    assert np.array_equal(data["gps_new"], (np.arange(n_ticks) % 10 == 0).astype(float))
    # acc_mean over the tick starting at t_us is the velocity difference of consecutive rows
    dv = np.diff(data["truth_vd_mps"]) / (PERIOD_US * 1e-6)
    assert np.allclose(data["acc_mean_d_mps2"][:-1], dv, atol=1e-9)
    timing = load_csv(log_dir / "plant_timing.csv")
    assert timing.dtype.names == TIMING_COLUMNS and timing.shape == (n_ticks,)
    assert np.all(timing["rtt_us"] > 0) and np.all(timing["deadline_miss"] == 0)
    # the .tlog holds what was sent and received, readable by pymavlink
    tlog = mavutil.mavlink_connection(str(log_dir / "plant.tlog"))
    counts: dict[str, int] = {}
    while (m := tlog.recv_match()) is not None:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts["HIL_SENSOR"] == counts["ATTITUDE"] == n_ticks and counts["HIL_GPS"] == n_ticks // 10
    assert counts["HIL_ACTUATOR_CONTROLS"] == n_ticks + 2 and counts["HEARTBEAT"] == 1


def test_same_seed_gives_identical_flight_log(tmp_path):
    logs = []
    for run in range(2):
        log_dir = tmp_path / f"run{run}"
        with PlantProcess("--duration", "0.5", "--seed", "7", "--log-dir", str(log_dir)) as plant:
            ap = Autopilot(plant.address)
            ap.heartbeat()
            ap.fly(50, (0.65, 0.66, 0.64, 0.65))
            assert plant.wait() == 0
            ap.close()
        logs.append((log_dir / "plant.csv").read_bytes())
    assert logs[0] == logs[1]


def test_bad_input_and_flood_while_flying(tmp_path):
    """Every kind of bad input, then 10 000 datagrams/s for 1 s, at a plant flying lockstep."""
    log_dir = tmp_path / "logs"
    with PlantProcess("--log-dir", str(log_dir), "--wind-intensity", "none", "--takeover-silence", "0.3") as plant:
        ap = Autopilot(plant.address)
        ap.heartbeat()
        ap.fly(5)
        # the peer itself sends non-finite and out-of-range controls, and a truncated frame before a good reply
        t_us = ap.tick()[-1].time_usec
        ap.reply(t_us, (math.nan, math.inf, 1.7, -0.3))
        t_us = ap.tick()[-1].time_usec
        ap.sock.sendto(bad_datagrams()["truncated"], plant.address)
        ap.reply(t_us)
        ap.tick()  # the reply after the truncated datagram was accepted: the next tick came
        ap.pending.clear()
        ap.close()
        time.sleep(0.4)  # the peer is silent for longer than the takeover silence:
        flyer = ReplyingAutopilot(plant.address)  # a fresh socket takes over as the peer
        flyer.start()
        intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        intruder.bind(("127.0.0.1", 0))
        kinds = bad_datagrams()
        for data in kinds.values():
            intruder.sendto(data, plant.address)
        # flood: 10 000 datagrams/s for 1 s, cycling through the bad kinds
        payloads = list(kinds.values())
        ticks_before = len(flyer.sensor_times)
        start = time.monotonic()
        for i in range(10_000):
            intruder.sendto(payloads[i % len(payloads)], plant.address)
            if i % 100 == 99:  # pace in bursts of 100 every 10 ms
                ahead = start + (i + 1) / 10_000 - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
        flood_s = time.monotonic() - start
        ticks_during = len(flyer.sensor_times) - ticks_before
        end = time.monotonic() + 5.0  # (a reply the kernel dropped in the flood costs one 0.5 s resend)
        while len(flyer.sensor_times) - ticks_before - ticks_during < 20 and time.monotonic() < end:
            time.sleep(0.05)
        ticks_after = len(flyer.sensor_times) - ticks_before - ticks_during
        assert plant.proc.poll() is None  # alive
        assert plant.stop() == 0
        flyer.finish()
        intruder.close()

    out = plant.output()
    print(f"flood: 10000 datagrams in {flood_s:.2f} s; ticks during it {ticks_during}")
    assert ticks_during > 0 and ticks_after >= 20  # the loop kept ticking through and after the flood
    summary = json.loads((log_dir / "plant_summary.json").read_text())
    bad = summary["bad_input"]
    for kind in (*kinds, "nonfinite_control", "clamped_control"):
        assert bad.get(kind, 0) >= 1, (kind, bad)
        assert out.count(f"[{kind}]") == 1, kind  # one warning line per kind
    assert bad["nonfinite_control"] == 2 and bad["clamped_control"] == 2
    assert "takes over" in out
    data = load_csv(log_dir / "plant.csv")
    row = data[data["t_us"] == 5 * PERIOD_US][0]  # the tick flown with the bad controls
    assert (row["cmd1_rad_s"], row["cmd2_rad_s"], row["cmd3_rad_s"], row["cmd4_rad_s"]) == (0.0, 0.0, 1000.0, 0.0)
    assert np.array_equal(data["t_us"], np.arange(data.shape[0]) * PERIOD_US)  # no tick lost or repeated


def test_realtime_paces_and_holds_the_command_on_a_missed_reply(tmp_path):
    log_dir = tmp_path / "logs"
    skipped = set(range(50, 200, 25))
    with PlantProcess("--realtime", "--duration", "2", "--log-dir", str(log_dir), "--wind-intensity", "none") as plant:
        flyer = ReplyingAutopilot(plant.address, fractions=lambda k: (cycling_fraction(k),) * 4,
                                  skip=lambda k: k in skipped)
        flyer.start()
        assert plant.wait(30) == 0
        flyer.finish()
    out = plant.output()
    print("\n".join(line for line in plant.lines if "summary" in line or "round trip" in line
                    or "period error" in line or "misses" in line))
    assert "summary (realtime): 200 ticks" in out and "tick-period error: p50" in out
    data = load_csv(log_dir / "plant.csv")
    timing = load_csv(log_dir / "plant_timing.csv")
    assert data.shape == (200,) and np.array_equal(data["t_us"], np.arange(200) * PERIOD_US)
    assert np.all(np.isfinite(timing["deadline_ns"])) and np.all(np.diff(timing["deadline_ns"]) > 0)
    held = np.flatnonzero(data["held"] == 1)
    assert skipped <= set(held.tolist())  # no reply: the tick went on with the held command
    assert np.all(timing["deadline_miss"][held] == 1) and np.all(np.isnan(timing["reply_ns"][held]))
    for k in held:  # a held tick flies the command before it, or a late reply that arrived during it
        assert (data["cmd1_rad_s"][k] == data["cmd1_rad_s"][k - 1]
                or recent_reply(data["cmd1_rad_s"][k], k, cycling_fraction) is not None), k
    replied = np.setdiff1d(np.arange(1, 200), held)
    assert np.all(data["cmd1_rad_s"][replied] != data["cmd1_rad_s"][replied - 1])
    summary = json.loads((log_dir / "plant_summary.json").read_text())
    assert summary["deadline_misses"] >= len(skipped) and summary["period_error_ms"]["p50"] >= 0


def test_peer_loss_recovery_and_takeover(tmp_path):
    env = {"SITL_PLANT_LINK__RESEND_INTERVAL_S": "0.2"}
    with PlantProcess("--peer-timeout", "0.5", "--takeover-silence", "0.6", env=env) as plant:
        ap = Autopilot(plant.address)
        ap.heartbeat()
        ap.fly(3)
        t_us = ap.tick()[-1].time_usec
        resent = []  # silent autopilot: the plant resends the same tick and reports the loss
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            m = ap.recv(end - time.monotonic())
            if m is not None and m.get_type() == "HIL_SENSOR":
                resent.append(m.time_usec)
        assert len(resent) >= 3 and set(resent) == {t_us}
        ap.pending.clear()
        ap.reply(t_us)
        assert ap.tick()[-1].time_usec == t_us + PERIOD_US  # back: the next tick
        t_us += PERIOD_US
        # one HEARTBEAT from another address while the peer talks: ignored (counted), nothing is sent there
        other = Autopilot(plant.address)
        other.heartbeat()
        assert other.recv(0.3) is None
        ap.reply(t_us)  # the peer is still served (resends of t_us, queued meanwhile, skipped)
        while (t_next := ap.tick()[-1].time_usec) == t_us:
            pass
        assert t_next == t_us + PERIOD_US
        t_us += PERIOD_US
        # the peer falls silent; after the takeover silence the other address takes over at the current tick
        time.sleep(0.7)
        other.heartbeat()
        assert other.tick()[-1].time_usec == t_us
        other.reply(t_us)
        assert other.tick()[-1].time_usec == t_us + PERIOD_US
        ap.reply(t_us + PERIOD_US)  # the old peer no longer counts: no new tick (a resend at most)
        end = time.monotonic() + 0.3
        while (m := other.recv(end - time.monotonic())) is not None:
            assert getattr(m, "time_usec", t_us + PERIOD_US) == t_us + PERIOD_US
        assert plant.stop() == 0
        ap.close()
        other.close()
    out = plant.output()
    assert "lost: no HIL_ACTUATOR_CONTROLS" in out and "is back" in out
    assert out.count("takes over from") == 1 and re.search(r"takes over from .* \(silent for 0\.[6-9]", out)
    assert "not_from_peer 1" in out and "not_peer_heartbeat 1" in out and re.search(r"peer losses [1-9]", out)


def test_restart_on_peer_change_starts_again_from_zero():
    with PlantProcess("--restart-on-peer-change", "--takeover-silence", "0.2") as plant:
        ap = Autopilot(plant.address)
        ap.heartbeat()
        ap.fly(12)
        time.sleep(0.3)
        other = Autopilot(plant.address)
        other.heartbeat()
        msgs = other.tick()
        assert msgs[-1].time_usec == 0 and msgs[1].reset_counter == 1
        assert msgs[-1].fields_updated & mavlink.HIL_SENSOR_UPDATED_RESET  # tick 0 again: the restart marker
        assert plant.stop() == 0
        ap.close()
        other.close()
    assert "flight restarted from t = 0" in plant.output()


def test_bad_configuration_exits_2_naming_the_field():
    proc = subprocess.run([sys.executable, "-m", "sitl_plant", "--speed-factor", "-1"], cwd=REPO,
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "link.speed_factor" in lines[0] and "Traceback" not in proc.stderr
