"""The autopilot's HIL link, against a real `autopilot` process over real UDP; the test plays the plant.

Contract (docs/hil-contract.md): exactly one HIL_ACTUATOR_CONTROLS per HIL_SENSOR, time_usec echoed, in
order; disarmed → zeros; non-finite or missing measurements never flown; a repeated HIL_SENSOR gets the
same reply without a second control step; time going back is a physics reset; bad input is dropped and
counted while the loop keeps replying; a lost plant is reported and the loop idles (no busy spin).
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.hil import controls_from_speeds
from sitl_common.mavlink_wire import DROP_KINDS, DatagramDecoder, FrameEncoder, crc_x25
from gcs_tools.flightlogs import read_csv
from gcs_tools.launch import AUTOPILOT_READY, kill_group, spawn_logged, wait_ready

NAN = float("nan")
PERIOD_US = 10_000
HOVER = (0.0, 0.0, 0.0)


class FakePlant:
    """The plant's half of the contract, played with pymavlink (sysid 1, compid 200) on a loopback socket."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.heartbeats: list = []

    def send(self, msg, dest=None) -> None:
        self.sock.sendto(msg.pack(self.mav), dest or self.peer)
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_tick(self, t_us: int, pos=(0.0, 0.0, 0.0), euler=HOVER, gyro=HOVER, acc=(0.0, 0.0, -9.81),
                  attitude_time_us: int | None = None, odometry_time_us: int | None = None, sensor=True,
                  reset_counter: int = 0, marker: bool = False, order=("attitude", "odometry", "sensor")) -> None:
        """One tick's frames (``order``: the order they go out in; ``marker``: the plant's restart marker)."""
        att_t = t_us if attitude_time_us is None else attitude_time_us
        odo_t = t_us if odometry_time_us is None else odometry_time_us
        for part in order:
            if part == "attitude":
                self.send(self.mav.attitude_encode(att_t // 1000, *euler, *gyro))
            elif part == "odometry":
                self.send(self.mav.odometry_encode(odo_t, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                                   *pos, [1.0, 0.0, 0.0, 0.0], NAN, NAN, NAN, NAN, NAN, NAN,
                                                   [NAN] + [0.0] * 20, [NAN] + [0.0] * 20, reset_counter, 6, 0))
            elif sensor:
                self.send_sensor(t_us, gyro, acc, marker)

    def send_sensor(self, t_us: int, gyro=HOVER, acc=(0.0, 0.0, -9.81), marker: bool = False) -> None:
        fields = 0x1BFF | (mavlink.HIL_SENSOR_UPDATED_RESET if marker else 0)
        self.send(self.mav.hil_sensor_encode(t_us, *acc, *gyro, 0.21, 0.0, 0.43, 955.0, 0.0, 488.0, 15.0,
                                             fields, 0))

    def recv(self, timeout_s: float = 5.0, want: str = "HIL_ACTUATOR_CONTROLS"):
        """Next message of type ``want`` (HEARTBEATs are collected on the way); None on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data, addr = self.sock.recvfrom(65535)
            except socket.timeout:
                return None
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT":
                    self.heartbeats.append((time.monotonic(), msg))
                    self.peer = addr
                if msg.get_type() == want:
                    return msg

    def wait_peer(self) -> None:
        assert self.recv(10.0, want="HEARTBEAT") is not None, "no HEARTBEAT from the autopilot"

    def tick(self, t_us: int, **kw):
        self.send_tick(t_us, **kw)
        reply = self.recv()
        assert reply is not None, f"no reply for t_us={t_us}"
        return reply

    def close(self) -> None:
        self.sock.close()


class Autopilot:
    """A real `python -m autopilot` process pointed at a FakePlant."""

    def __init__(self, tmp: Path, plant: FakePlant, scenario: str = "paper", env: dict | None = None) -> None:
        self.log_dir = tmp
        self.log_path = tmp / "autopilot.out"
        environ = {k: v for k, v in os.environ.items() if not k.startswith("AUTOPILOT_")}
        environ.update(env or {})
        self.proc = spawn_logged(["-m", "autopilot", "--plant", f"127.0.0.1:{plant.port}", "--bind", "127.0.0.1:0",
                                  "--scenario", scenario, "--log-dir", str(tmp)], self.log_path, env=environ)
        self.port = int(wait_ready(self.proc, self.log_path, AUTOPILOT_READY, "autopilot").group(2))
        self.address = ("127.0.0.1", self.port)

    def output(self) -> str:
        return self.log_path.read_text()

    def stop(self) -> dict:
        self.proc.send_signal(signal.SIGTERM)
        assert self.proc.wait(timeout=10) == 0, self.output()
        return json.loads((self.log_dir / "autopilot_summary.json").read_text())

    def kill(self) -> None:
        kill_group(self.proc)


@pytest.fixture
def plant():
    p = FakePlant()
    yield p
    p.close()


@pytest.fixture
def start(tmp_path, plant):
    procs = []

    def _start(scenario="paper", env=None, sub="run"):
        d = tmp_path / sub
        d.mkdir()
        ap = Autopilot(d, plant, scenario, env)
        procs.append(ap)
        plant.wait_peer()
        return ap

    yield _start
    for ap in procs:
        ap.kill()


def _hover_like_flight(plant: FakePlant, n: int, t0_us: int = 0):
    """n lockstep ticks of a vehicle sitting still on the ground; the replies."""
    return [plant.tick(t0_us + k * PERIOD_US) for k in range(n)]


# --- wire-level units ---------------------------------------------------------------------------------------------
def test_every_common_message_decodes_and_encodes_exactly_as_pymavlink():
    rng = np.random.default_rng(11)
    dec, enc = DatagramDecoder(), FrameEncoder(3, 4)
    for msgid, cls in sorted(mavlink.mavlink_map.items()):
        payload = rng.bytes(cls.unpacker.size).rstrip(b"\x00") or b"\x01"
        enc.seq = int(rng.integers(256))
        head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, enc.seq, 3, 4, msgid & 0xFFFF, msgid >> 16)
        frame = head + payload + struct.pack("<H", crc_x25(head[1:] + payload, cls.crc_extra))
        ref = mavlink.MAVLink(None).decode(bytearray(frame))
        [(got, _)] = dec.decode(frame)
        assert repr(got.to_dict()) == repr(ref.to_dict()), cls.msgname
        assert got.get_seq() == ref.get_seq() and got.get_srcComponent() == 4
        mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=4)
        mav.seq = enc.seq
        assert enc.pack(got) == ref.pack(mav), cls.msgname  # (NaN payloads come back quieted, as in pymavlink)
    assert dec.dropped == 0


def test_decoder_classifies_every_kind_of_bad_frame_and_recovers():
    mav = mavlink.MAVLink(None, srcSystem=9, srcComponent=9)
    good = mav.attitude_encode(1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6).pack(mav)
    corrupt = bytearray(good)
    corrupt[14] ^= 0x55
    unknown = bytearray(good)
    unknown[7:10] = (0xFF, 0xFF, 0x00)  # msgid 65535 (not in common)
    mav1 = bytes([0xFE, 28, 0, 9, 9, 30]) + bytes(28) + b"\x00\x00"  # a MAVLink 1 ATTITUDE frame
    bad_flags = bytearray(good)
    bad_flags[2] = 0x80
    dec = DatagramDecoder()
    cases = {"not_mavlink": bytes(range(40)), "truncated": good[:-4], "bad_crc": bytes(corrupt),
             "unknown_id": bytes(unknown), "mavlink1": mav1, "bad_header": bytes(bad_flags)}
    for kind, data in cases.items():
        before = dict(dec.drops)
        assert dec.decode(data) == []
        assert dec.drops[kind] == before[kind] + 1, kind
        assert len(dec.decode(good)) == 1  # the next datagram is unaffected
    assert set(DROP_KINDS) == set(cases)
    # several frames in one datagram, a corrupted one in the middle
    out = dec.decode(good + bytes(corrupt) + good)
    assert len(out) == 2 and dec.drops["bad_crc"] == 2


def test_crc_matches_the_mavlink_x25_reference():
    data = bytes(range(1, 60))
    ref = mavlink.x25crc(data)
    ref.accumulate(bytes((39,)))
    assert crc_x25(data, 39) == ref.crc


def test_controls_are_normalised_clamped_and_never_nan():
    controls, bad = controls_from_speeds((500.0, 1500.0, -3.0, NAN), 1000.0)
    assert controls[:4] == [0.5, 1.0, 0.0, 0.0] and controls[4:] == [0.0] * 12 and bad == 1
    controls, bad = controls_from_speeds((math.inf, 250.0, 0.0, 1000.0), 1000.0)
    assert controls[:4] == [0.0, 0.25, 0.0, 1.0] and bad == 1


# --- the running process ------------------------------------------------------------------------------------------
def test_one_reply_per_sensor_echoed_in_order(start, plant):
    ap = start()
    hb = plant.heartbeats[0][1]
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    replies = _hover_like_flight(plant, 50)
    for k, r in enumerate(replies):
        assert r.time_usec == k * PERIOD_US
        assert r.flags & mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
        assert r.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # the paper scenario arms at the first sample
        assert all(0.0 <= c <= 1.0 for c in r.controls[:4]) and r.controls[4:] == [0.0] * 12
        assert (r.get_srcSystem(), r.get_srcComponent()) == (1, 1)
    assert max(replies[-1].controls[:4]) > 0.3  # it is trying to climb to z = -2 m
    # pipelined: 40 ticks sent back to back are answered once each, in order
    t0 = 50 * PERIOD_US
    for k in range(40):
        plant.send_tick(t0 + k * PERIOD_US)
    got = [plant.recv() for _ in range(40)]
    assert [r.time_usec for r in got] == [t0 + k * PERIOD_US for k in range(40)]
    assert plant.recv(0.3) is None  # and nothing more
    summary = ap.stop()
    assert summary["link"]["ticks"] == 90
    log = read_csv(ap.log_dir / "autopilot.csv")
    assert np.array_equal(log["t_us"], np.arange(90) * PERIOD_US)
    assert np.all(log["valid"] == 1) and np.all(log["armed"] == 1)
    assert np.allclose(log["ref_z_m"][:5], -2.0)  # eq 78: z_d = -2 m from t = 0


def test_disarmed_replies_zeros(start, plant):
    ap = start(scenario="none")
    for k in range(10):
        r = plant.tick(k * PERIOD_US)
        assert r.time_usec == k * PERIOD_US
        assert r.controls == [0.0] * 16
        assert not r.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert ap.stop()["link"]["ticks"] == 10


def test_non_finite_or_missing_measurements_are_never_flown(start, plant):
    """Rejected samples hold the last command up to failsafe.sensor_timeout_s; then the sensor failsafe acts, as
    on every path (docs/commander.md): on the ground it disarms (in the air it would descend open loop)."""
    # 30 ticks: long enough that a loaded machine's pause between two ticks (the wall-clock side of the same
    # timeout, VehicleCore.poll) does not trip it first
    ap = start(env={"AUTOPILOT_FAILSAFE__SENSOR_TIMEOUT_S": "0.3"})
    replies = _hover_like_flight(plant, 20)
    last = replies[-1].controls
    t = 20 * PERIOD_US
    bad_ticks = [lambda t: dict(euler=(NAN, 0.0, 0.0)), lambda t: dict(pos=(0.0, math.inf, 0.0)),
                 lambda t: dict(acc=(0.0, NAN, -9.81)),
                 lambda t: dict(odometry_time_us=t - PERIOD_US),  # this tick's ODOMETRY missing
                 lambda t: dict(attitude_time_us=t - 3 * PERIOD_US)]  # this tick's ATTITUDE missing
    held = []
    for bad in bad_ticks:
        r = plant.tick(t, **bad(t))
        assert r.time_usec == t
        assert all(math.isfinite(c) for c in r.controls)
        held.append(r)
        t += PERIOD_US
    # within the 0.3 s timeout: the last good command, armed
    assert all(r.controls == last and r.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for r in held)
    # beyond it: the sensor failsafe, on the ground: disarmed, motors stopped
    for _ in range(30):
        r = plant.tick(t, euler=(0.0, NAN, 0.0))
        t += PERIOD_US
    assert r.controls == [0.0] * 16 and not r.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    # valid samples again: the estimate is back, the vehicle stays disarmed (nothing re-arms it)
    r = plant.tick(t)
    assert not r.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and r.controls == [0.0] * 16
    summary = ap.stop()
    rejected = summary["link"]["rejected"]
    assert rejected["non_finite"] == 3 + 30 and rejected["missing_odometry"] == 1 and rejected["missing_attitude"] == 1
    assert summary["motor_stops"] == 1
    out = ap.output()
    assert "non-finite measurement rejected" in out and "Failsafe: sensor data lost, disarming" in out
    log = read_csv(ap.log_dir / "autopilot.csv")
    assert np.sum(log["valid"] == 0) == 35 and np.all(np.isnan(log["meas_x_m"][log["valid"] == 0]))


def test_repeated_sensor_gets_the_same_reply_without_a_second_step(start, plant):
    ap = start()
    _hover_like_flight(plant, 10)
    t = 10 * PERIOD_US
    plant.send_tick(t)
    first = plant.recv()
    plant.send_sensor(t)  # the plant resending after a lost reply
    again = plant.recv()
    assert again.time_usec == first.time_usec == t and again.controls == first.controls
    summary = ap.stop()
    assert summary["link"]["ticks"] == 11 and summary["link"]["ignored"]["duplicate_sensor"] == 1
    assert read_csv(ap.log_dir / "autopilot.csv")["t_us"].size == 11


def test_time_going_back_is_late_input_not_a_reset(start, plant):
    """Without the plant's restart marker, samples older than the last tick are dropped and counted: no
    reply, no control step, no reset — a late duplicate or a reordered tick changes nothing."""
    ap = start()
    _hover_like_flight(plant, 30)
    for t in (29 * PERIOD_US, 0, 10 * PERIOD_US, 28 * PERIOD_US):  # late ones, the last tick's among them
        plant.send_tick(t)
    plant.send_tick(5 * PERIOD_US, marker=True)  # a restart-marked sample only 0.25 s back: also late
    replies = []
    while (r := plant.recv(0.3)) is not None:
        replies.append(r.time_usec)
    assert replies == [29 * PERIOD_US]  # the repeat of the last tick gets its cached reply, nothing else does
    r = plant.tick(30 * PERIOD_US)
    assert r.time_usec == 30 * PERIOD_US
    summary = ap.stop()
    link = summary["link"]
    assert link["resets"] == 0 and "physics reset" not in ap.output()
    assert link["ticks"] == 31 and sum(link["rejected"].values()) == 0
    assert link["ignored"]["late_sample"] >= 4 + 2 * 3 and link["ignored"]["duplicate_sensor"] == 1
    log = read_csv(ap.log_dir / "autopilot.csv")
    assert np.array_equal(log["t_us"], np.arange(31) * PERIOD_US)


def test_the_plants_restart_markers_restart_the_flight(start, plant):
    """ODOMETRY's reset_counter moving on, or the restart marker on a time more than the margin back, is a
    physics reset: controller, observers and scenario start again (the same samples give the same replies)."""
    ap = start()
    rng = np.random.default_rng(7)
    samples = [dict(pos=tuple(rng.normal(0, 0.01, 3)), euler=tuple(rng.normal(0, 0.01, 3))) for _ in range(60)]
    first = [plant.tick(k * PERIOD_US, **s).controls for k, s in enumerate(samples)]
    # an in-process restart: the plant's reset_counter moves on (from tick 0: also the marker)
    second = [plant.tick(k * PERIOD_US, reset_counter=1, marker=k == 0, **s).controls
              for k, s in enumerate(samples)]
    # a new plant process: reset_counter 0 again, the marker on t = 0, 0.59 s back (> the 0.5 s margin)
    third = [plant.tick(k * PERIOD_US, marker=k == 0, **s).controls for k, s in enumerate(samples)]
    assert second == first and third == first
    summary = ap.stop()
    assert summary["link"]["resets"] == 2 and sum(summary["link"]["rejected"].values()) == 0
    out = ap.output()
    assert out.count("physics reset") == 2 and "reset_counter 0 -> 1" in out and "restart marker" in out
    log = read_csv(ap.log_dir / "autopilot.csv")
    assert log["t_us"].size == 180 and np.array_equal(log["ref_x_m"][:60], log["ref_x_m"][120:])


def test_parts_reordered_behind_their_sensor_are_waited_for(start, plant):
    """HIL_SENSOR before its ATTITUDE and ODOMETRY (jitter): the tick is stepped once they are in, valid."""
    ap = start()
    _hover_like_flight(plant, 5)
    for k in range(5, 25):
        order = ("sensor", "odometry", "attitude") if k % 2 else ("odometry", "sensor", "attitude")
        plant.send_tick(k * PERIOD_US, order=order)
        r = plant.recv()
        assert r is not None and r.time_usec == k * PERIOD_US
    plant.send_tick(25 * PERIOD_US, order=("sensor", "attitude"))  # its ODOMETRY lost: answered, rejected
    r = plant.recv()
    assert r is not None and r.time_usec == 25 * PERIOD_US
    summary = ap.stop()
    link = summary["link"]
    assert link["ticks"] == 26 and link["rejected"]["missing_odometry"] == 1
    assert sum(link["rejected"].values()) == 1 and link["resets"] == 0


def test_bad_input_is_dropped_and_counted_while_every_tick_is_answered(start, plant):
    ap = start()
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk.bind(("127.0.0.1", 0))
    stranger = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
    good = stranger.heartbeat_encode(6, 8, 0, 0, 0, 3).pack(stranger)
    corrupt = bytearray(good)
    corrupt[12] ^= 0xFF
    unknown = bytearray(good)
    unknown[7:10] = (0xFE, 0xFF, 0x00)
    kinds = [os.urandom(64), good[:7], bytes(corrupt), bytes(unknown),
             bytes([0xFE, 9, 0, 42, 1, 0]) + bytes(9) + b"\x00\x00",
             stranger.hil_sensor_encode(5, *[NAN] * 13, 0x1BFF, 0).pack(stranger)]  # NaN from a stranger
    rng = np.random.default_rng(0)
    sent_junk = 0
    t = 0
    for k in range(200):
        for data in kinds:
            junk.sendto(data, ap.address)
        for _ in range(50):  # a flood: 50 junk datagrams per tick (≈ 10 000/s at the loop's pace here)
            junk.sendto(rng.bytes(int(rng.integers(1, 300))), ap.address)
        sent_junk += len(kinds) + 50
        r = plant.tick(t)
        assert r.time_usec == t
        t += PERIOD_US
    junk.close()
    assert ap.proc.poll() is None
    summary = ap.stop()
    drops = summary["drops"]
    for kind in ("not_mavlink", "truncated", "bad_crc", "unknown_id", "mavlink1"):
        assert drops[kind] >= 200, (kind, drops)
    assert summary["link"]["ignored"]["foreign_source"] == 200  # HIL data from a stranger is not the plant's
    assert summary["link"]["ticks"] == 200 and sum(summary["link"]["rejected"].values()) == 0
    out = ap.output()
    for kind in ("not_mavlink", "truncated", "bad_crc", "unknown_id", "mavlink1"):
        assert out.count(f"dropped {kind} ") == 1, kind  # one warning line per kind


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_lost_plant_is_reported_heartbeats_continue_and_it_resumes(start, plant):
    ap = start(env={"AUTOPILOT_HIL__PLANT_TIMEOUT_S": "0.3", "AUTOPILOT_HIL__HEARTBEAT_HZ": "5"})
    _hover_like_flight(plant, 5)
    plant.heartbeats.clear()
    cpu0 = _cpu_seconds(ap.proc.pid)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:  # the plant is silent; only heartbeats arrive
        plant.recv(t_end - time.monotonic(), want="NONE")
    cpu = _cpu_seconds(ap.proc.pid) - cpu0
    assert len(plant.heartbeats) >= 3  # 5 Hz configured here (1 Hz by default)
    assert cpu < 0.3, f"the idle loop used {cpu:.2f} s of CPU in 1 s: busy spinning?"
    assert "plant lost" in ap.output()
    r = plant.tick(5 * PERIOD_US)
    assert r.time_usec == 5 * PERIOD_US
    time.sleep(0.05)
    assert "plant back" in ap.output()
    ap.stop()


def test_tlog_is_readable_by_pymavlink(start, plant):
    from pymavlink import mavutil

    ap = start()
    _hover_like_flight(plant, 20)
    ap.stop()
    mlog = mavutil.mavlink_connection(str(ap.log_dir / "autopilot.tlog"))
    counts: dict[str, int] = {}
    while (m := mlog.recv_match()) is not None:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts["HIL_SENSOR"] == counts["HIL_ACTUATOR_CONTROLS"] == 20
    assert counts["ATTITUDE"] == counts["ODOMETRY"] == 20 and counts["HEARTBEAT"] >= 1
