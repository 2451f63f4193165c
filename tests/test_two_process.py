"""Plant and autopilot as two real processes over UDP (gcs_tools.launch): flights end to end.

A lockstep flight misses no tick, both logs parse and agree with each other, the vehicle tracks eq 78;
the same seed gives byte-identical logs; junk fired at the autopilot during a flight changes nothing
the vehicle does; the autopilot survives the plant restarting (physics reset, scenario from the start).
"""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.flightlogs import load_flight, read_csv
from gcs_tools.launch import PLANT_READY, TwoProcessFlight, fly_two_process, kill_group, spawn_logged, wait_ready

DURATION_S = 10.0
TICKS = int(DURATION_S * 100)


@pytest.fixture(scope="module")
def clean_flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    return fly_two_process(out, "fxteso-asmc", seed=1, duration_s=DURATION_S)


def _count_types(tlog) -> dict[str, int]:
    mlog = mavutil.mavlink_connection(str(tlog))
    counts: dict[str, int] = {}
    while (m := mlog.recv_match()) is not None:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    return counts


def test_lockstep_flight_misses_no_tick_and_tracks(clean_flight):
    art = clean_flight
    plant, autopilot = art.summaries()
    assert plant["ticks"] == TICKS and plant["resends"] == 0 and plant["deadline_misses"] == 0
    assert not plant["bad_input"] and plant["crashes"] == 0  # the paper's severe wind flips nothing
    assert autopilot["link"]["ticks"] == TICKS and sum(autopilot["drops"].values()) == 0
    assert sum(autopilot["link"]["rejected"].values()) == 0 and autopilot["link"]["resets"] == 0

    f = load_flight(art.out_dir)
    assert np.array_equal(f["t_us"], np.arange(TICKS) * 10_000)  # every tick, once, in order
    # what the plant flew is what the autopilot commanded (float32 on the wire), what the autopilot used is
    # what the plant measured
    for i in range(1, 5):
        np.testing.assert_allclose(f[f"plant.cmd{i}_rad_s"], f[f"autopilot.motor{i}_rad_s"], rtol=1e-6, atol=1e-3)
    for col in ("meas_x_m", "meas_y_m", "meas_z_m", "meas_roll_rad", "meas_pitch_rad", "meas_yaw_rad"):
        np.testing.assert_allclose(f[f"autopilot.{col}"], f[f"plant.{col}"], rtol=1e-6, atol=1e-6)
    assert np.all(f["autopilot.armed"] == 1) and np.all(f["plant.armed"] == 1)

    # tracking of eq 78 after the climb to z = -2 m (t >= 5 s): sane errors
    late = f["t_s"] >= 5.0
    for axis, bound in (("x", 0.3), ("y", 0.3), ("z", 0.3)):
        err = f[f"plant.truth_{axis}_m"][late] - f[f"autopilot.ref_{axis}_m"][late]
        assert np.sqrt(np.mean(err ** 2)) < bound, axis
    assert f["plant.truth_z_m"][-1] < -1.5

    # both tlogs read with pymavlink, one frame per message sent
    ap = _count_types(art.autopilot_tlog)
    assert ap["HIL_SENSOR"] == ap["HIL_ACTUATOR_CONTROLS"] == ap["ATTITUDE"] == ap["ODOMETRY"] == TICKS
    assert ap["HIL_GPS"] == TICKS // 10 and ap["HEARTBEAT"] >= 1
    assert _count_types(art.plant_tlog)["HIL_ACTUATOR_CONTROLS"] >= TICKS


def _lines(path, n=None) -> list[bytes]:
    lines = path.read_bytes().splitlines()
    return lines if n is None else lines[:n]


def test_same_seed_gives_identical_logs(tmp_path, clean_flight):
    """A 2 s run with the clean flight's seed writes exactly the first 2 s of its logs; another seed does not."""
    same = fly_two_process(tmp_path / "same", "fxteso-asmc", seed=1, duration_s=2.0)
    other = fly_two_process(tmp_path / "other", "fxteso-asmc", seed=2, duration_s=2.0)
    for log in ("plant.csv", "autopilot.csv"):
        rows = _lines(same.out_dir / log)
        assert len(rows) == 201, log  # header + 200 ticks
        assert rows == _lines(clean_flight.out_dir / log, len(rows)), log
    assert _lines(other.out_dir / "plant.csv") != _lines(clean_flight.out_dir / "plant.csv", 201)
    assert _lines(other.out_dir / "autopilot.csv") != _lines(clean_flight.out_dir / "autopilot.csv", 201)


def test_junk_at_the_autopilot_during_a_flight_changes_nothing(tmp_path, clean_flight):
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk.bind(("127.0.0.1", 0))
    stranger = mavlink.MAVLink(None, srcSystem=77, srcComponent=1)
    frame = stranger.heartbeat_encode(6, 8, 0, 0, 0, 3).pack(stranger)
    corrupt = bytes(frame[:-1]) + bytes([frame[-1] ^ 0xFF])
    kinds = [b"\x00garbage", frame[:5], corrupt, bytes([0xFE, 9, 0, 77, 1, 0]) + bytes(11),
             frame[:7] + b"\xfe\xff\x00" + frame[10:],
             stranger.hil_sensor_encode(1, *[float("nan")] * 13, 0x1BFF, 0).pack(stranger)]
    rng = np.random.default_rng(3)
    sent = 0
    with TwoProcessFlight(tmp_path, "fxteso-asmc", seed=1, duration_s=DURATION_S) as flight:
        target = ("127.0.0.1", flight.artifacts.autopilot_port)
        t_next = time.monotonic()
        while flight.plant.poll() is None:  # ~10 000 datagrams/s until the flight ends
            for data in kinds:
                junk.sendto(data, target)
            for _ in range(14):
                junk.sendto(rng.bytes(int(rng.integers(1, 200))), target)
            sent += len(kinds) + 14
            t_next += 0.002
            time.sleep(max(0.0, t_next - time.monotonic()))
        art = flight.wait()
    junk.close()
    plant, autopilot = art.summaries()
    assert sent > 1000
    assert plant["ticks"] == TICKS and plant["resends"] == 0
    for kind in ("not_mavlink", "truncated", "bad_crc", "mavlink1", "unknown_id"):
        assert autopilot["drops"][kind] > 0, kind
        assert art.autopilot_log.read_text().count(f"dropped {kind} ") == 1
    assert autopilot["link"]["ignored"]["foreign_source"] > 0
    # lockstep is deterministic: the flight is exactly the undisturbed one
    assert (art.out_dir / "plant.csv").read_bytes() == (clean_flight.out_dir / "plant.csv").read_bytes()
    assert (art.out_dir / "autopilot.csv").read_bytes() == (clean_flight.out_dir / "autopilot.csv").read_bytes()


def test_autopilot_survives_a_plant_restart(tmp_path):
    second_dir = tmp_path / "second"
    second_dir.mkdir()
    with TwoProcessFlight(tmp_path / "first", "fxteso-asmc", seed=2, duration_s=1.0) as flight:
        port = flight.artifacts.plant_port
        assert flight.plant.wait(timeout=60) == 0
        # a new plant process on the same port, same seed: the autopilot's HEARTBEAT starts it
        log = second_dir / "plant.log"
        plant2 = spawn_logged(["-m", "sitl_plant", "--host", "127.0.0.1", "--port", str(port), "--seed", "2",
                               "--duration", "1.0", "--log-dir", str(second_dir)], log)
        try:
            wait_ready(plant2, log, PLANT_READY, "second sitl-plant")
            assert plant2.wait(timeout=60) == 0
        finally:
            kill_group(plant2)
        assert flight.stop_autopilot() == 0
    out = flight.artifacts.autopilot_log.read_text()
    assert out.count("physics reset") == 1, out
    log = read_csv(flight.artifacts.autopilot_csv)
    assert log["t_us"].size == 200
    first, second = (np.column_stack(list(log.values()))[s] for s in (slice(0, 100), slice(100, 200)))
    np.testing.assert_array_equal(first, second)  # controller, observers and scenario restarted from scratch
