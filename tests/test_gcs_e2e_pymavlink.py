"""pymavlink clients against the real plant + autopilot processes: mavwp's WPL round trip, `sitl mission run`,
`sitl takeoff/land`, and bad input during a flight (malformed missions, command/request floods, invalid
parameter writes) that changes nothing the vehicle does.

The bad-input flight runs in real time, paced lockstep as `sitl up` flies (a loaded machine slows simulated
time down instead of flying held commands, whose failsafe would land the hover); its loop-timing figures (the
plant's sensor→actuator round trip and deadline misses before and during the flood) are printed:
``pytest -s -k flood tests/test_gcs_e2e_pymavlink.py``.
"""

from __future__ import annotations

import math
import os
import random
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.mavlink.missions import item_message
from autopilot.mavlink.params import decode_value
from mavharness import GroundLink
from autopilot.vehicle.mission import MissionItem, MissionResult
from wpl_round_trip import check_wpl_round_trip
from gcs_tools.flightlogs import load_flight
from gcs_tools.launch import TwoProcessFlight

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SITL_PORT = 25180  # where the autopilot's stream goes for `sitl ... --connect udpin:127.0.0.1:25180`
GCS_LINE = re.compile(r"autopilot: GCS link: listening on [\d.]+:(\d+)")
REAL32, INT32 = M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32


def start_vehicle(out: Path, *, paced: bool = False, duration_s: float = 3600.0) -> tuple[TwoProcessFlight, int]:
    flight = TwoProcessFlight(
        out, scenario="none", duration_s=duration_s, paced=paced,
        plant_overrides={"wind": {"intensity": "light", "mean_ned_mps": [2.0, 1.0, 0.0]}},
        autopilot_overrides={"gcs": {"listen_port": 0, "outputs": [f"127.0.0.1:{SITL_PORT}"], "param_file": ""},
                             "commander": {"disarm_preflight_s": 0.0, "rtl_return_alt_m": 12.0}})
    flight.start()
    port = int(GCS_LINE.search(flight.artifacts.autopilot_log.read_text()).group(1))
    return flight, port


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    out = tmp_path_factory.mktemp("pymavlink")
    flight, port = start_vehicle(out)
    try:
        yield {"flight": flight, "gcs_port": port, "out": out}
    finally:
        flight.stop_autopilot()
        flight.kill()


def sitl(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gcs_tools.cli", *args, "--connect", f"udpin:127.0.0.1:{SITL_PORT}"],
                          capture_output=True, text=True, timeout=timeout_s)


_barrier_ids = iter(range(1, 1 << 62))


def sync(g: GroundLink, timeout_s: float = 1.0, retries: int = 10) -> None:
    """Read up to the vehicle's answer to a TIMESYNC of our own: what it sent before (a late answer to an earlier
    exchange, e.g. a second MISSION_ACK for a COUNT we resent) is gone, and what follows answers what we send
    next — the vehicle answers one ground station's datagrams in order, on loopback they arrive in order."""
    for _ in range(retries):  # the request or its answer may be dropped by a full socket buffer: ask again
        ts1 = next(_barrier_ids)
        g.send(g.mav.timesync_encode(0, ts1))
        if g.expect("TIMESYNC", timeout_s, where=lambda m: m.ts1 == ts1 and m.tc1 != 0) is not None:
            return
    pytest.fail("the vehicle answers no TIMESYNC")


def _ours(msg) -> bool:
    """Addressed to this ground station (255/190), not to the flood's (250) or another's."""
    return getattr(msg, "target_system", 255) == 255


def upload(g: GroundLink, msgs: list, count: int | None = None, timeout_s: float = 1.5, retries: int = 5,
           attempts: int = 3):
    """The ground side of an upload with the spec's retries: COUNT (resent until answered), then answer each
    request in kind (the vehicle re-requests what it misses); returns the MISSION_ACK (or None). Each answer is
    matched to its request: a barrier first (:func:`sync`), and only messages addressed to us. An upload the
    vehicle cancelled (OPERATION_CANCELLED: our items were lost more often than it re-requests, as under a
    flood that fills its socket buffer) is started again, up to ``attempts`` times."""
    for _ in range(attempts):
        ack = _upload_once(g, msgs, count, timeout_s, retries)
        if ack is None or ack.type != MissionResult.OPERATION_CANCELLED:
            return ack
    return ack


def _upload_once(g: GroundLink, msgs: list, count: int | None, timeout_s: float, retries: int):
    kinds = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
    sync(g)
    for _ in range(retries):
        g.send(g.mav.mission_count_encode(1, 1, len(msgs) if count is None else count, 0))
        msg = g.expect(kinds, timeout_s, where=_ours)
        if msg is not None:
            break
    while msg is not None and msg.get_type() != "MISSION_ACK":
        g.send(msgs[min(msg.seq, len(msgs) - 1)])
        msg = g.expect(kinds, timeout_s, where=_ours)
    return msg


def download(g: GroundLink, int_form: bool = True) -> list:
    sync(g)
    for _ in range(5):  # the spec's retries
        g.send(g.mav.mission_request_list_encode(1, 1, 0))
        count = g.expect("MISSION_COUNT", 2.0, where=_ours)
        if count is not None:
            break
    assert count is not None, "no MISSION_COUNT"
    out = []
    for seq in range(count.count):
        request = g.mav.mission_request_int_encode if int_form else g.mav.mission_request_encode
        for _ in range(5):  # the spec's retries (the vehicle may be busy with a flood)
            g.send(request(1, 1, seq, 0))
            msg = g.expect("MISSION_ITEM_INT" if int_form else "MISSION_ITEM", 0.5,
                           where=lambda m: m.seq == seq and _ours(m))
            if msg is not None:
                break
        assert msg is not None, f"no item {seq}"
        out.append(msg)
    g.send(g.mav.mission_ack_encode(1, 1, 0, 0))
    return out


def test_mavwp_wpl_file_round_trip(vehicle, tmp_path):
    """mavwp loads the example .waypoints and uploads it as legacy MISSION_ITEMs; download and save give back
    the same file (within the float32 of MISSION_ITEM)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    mavutil.set_dialect("common")
    g = GroundLink(("127.0.0.1", vehicle["gcs_port"]))
    try:
        check_wpl_round_trip(EXAMPLES / "square.waypoints", lambda items: upload(g, items),
                             lambda: download(g, int_form=False), tmp_path)
    finally:
        g.close()


def test_sitl_mission_run_flies_the_plan(vehicle):
    r = sitl("mission", "run", str(EXAMPLES / "square.plan"), "--max-time", "120", timeout_s=150.0)
    assert r.returncode == 0, r.stdout + r.stderr
    # the RTL item hands over to Return (no MISSION_ITEM_REACHED): not an item missed
    assert "6/6 items reached" in r.stdout and "landed and disarmed" in r.stdout
    top = re.search(r"max altitude ([\d.]+) m", r.stdout)  # 10 m items, 12 m corner; the RTL altitude is 12 m here
    assert top is not None and abs(float(top.group(1)) - 12.0) <= 0.2, r.stdout  # (11.9 m on a run: the tracking)


def test_sitl_takeoff_mode_and_land(vehicle):
    r = sitl("takeoff", "4", "--wait")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "takeoff complete at 4.0 m" in r.stdout
    r = sitl("mode", "Hold")
    assert r.returncode == 0 and "mode Hold (AUTO.LOITER): accepted" in r.stdout, r.stdout + r.stderr
    r = sitl("mode", "Acro")
    assert r.returncode == 2 and "unknown mode" in r.stderr
    r = sitl("land", "--wait")
    assert r.returncode == 0 and "landed and disarmed" in r.stdout, r.stdout + r.stderr
    r = subprocess.run([sys.executable, "-m", "gcs_tools.cli", "arm", "--connect", "udpin:127.0.0.1:25199",
                        "--timeout", "1"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 1 and "no vehicle heard" in r.stderr and len(r.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------------------------------------ bad input
def _wp(seq: int, lat: float, lon: float, alt: float = 5.0, command: int = 16, frame: int = 6) -> MissionItem:
    return MissionItem(command=command, frame=frame, param1=0.0, param2=1.0, param3=0.0, param4=math.nan,
                       x_lat=lat, y_lon=lon, z_alt=alt, seq=seq)


def _flood(address, stop: threading.Event, sent: list) -> None:
    """Commands, requests and garbage as fast as one Python thread sends them."""
    g = GroundLink(address, system_id=250)
    mav, rng = g.mav, random.Random(7)
    msgs = [mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                    0, 0, 0, 0, 0, 0),
            mav.command_long_encode(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0),
            mav.command_int_encode(1, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan, 0, 0, math.nan),
            mav.param_request_list_encode(1, 1), mav.mission_request_list_encode(1, 1, 0),
            mav.param_set_encode(1, 1, b"NOM_MASS", math.nan, REAL32),
            mav.mission_request_int_encode(1, 1, 9999, 0)]
    try:
        while not stop.is_set():
            for _ in range(20):
                i = rng.randrange(len(msgs) + 1)
                if i == len(msgs):
                    g.sock.sendto(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60))), address)
                else:
                    g.send(msgs[i])
                sent[0] += 1
            time.sleep(0.001)
    finally:
        g.close()


def _heartbeats(address, stop: threading.Event) -> None:
    """A ground station's 1 Hz HEARTBEAT (the GCS-link failsafe would otherwise return the vehicle)."""
    g = GroundLink(address)
    try:
        while not stop.wait(0.5):
            g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
    finally:
        g.close()


def _param(g: GroundLink, name: str, value: float, ptype: int):
    """PARAM_SET and its echo (the value the vehicle holds now); resent as the parameter protocol says when
    no echo comes (under a flood the vehicle's receive buffer is full and UDP drops datagrams)."""
    for _ in range(5):
        g.send(g.mav.param_set_encode(1, 1, name.encode(), value, ptype))
        echo = g.expect("PARAM_VALUE", 1.0, where=lambda m: m.param_id == name)
        if echo is not None:
            return decode_value(echo.param_value, echo.param_type)
    pytest.fail(f"no PARAM_VALUE echo for {name}")


def test_bad_input_during_a_flight_changes_nothing(tmp_path):
    """Real time (paced lockstep): hover at 3 m; then malformed missions, invalid parameter writes and a command/request/garbage
    flood. Every malformed upload is refused with its MAV_MISSION_RESULT and the old mission stays; every invalid
    write is echoed with the value kept; the hover holds; the loop's figures are printed."""
    flight, port = start_vehicle(tmp_path, paced=True, duration_s=16.0)
    address = ("127.0.0.1", port)
    g = GroundLink(address)
    stop, sent = threading.Event(), [0]
    flooder = threading.Thread(target=_flood, args=(address, stop, sent), daemon=True)
    alive_stop = threading.Event()
    threading.Thread(target=_heartbeats, args=(address, alive_stop), daemon=True).start()
    try:
        g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
        home = g.expect("HOME_POSITION", 10.0)
        assert home is not None
        lat, lon = home.latitude * 1e-7, home.longitude * 1e-7
        good = [item_message(g.mav, _wp(i, lat + 1e-4 * i, lon), 1, 1) for i in range(3)]
        assert upload(g, good).type == MissionResult.ACCEPTED
        g.send(g.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        assert g.expect("COMMAND_ACK", 2.0, where=lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM).result == 0
        # above home in either profile (a COMMAND_LONG's param7 is AMSL for PX4)
        g.send(g.mav.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_TAKEOFF, 0, 0,
                                        0, 0, 0, math.nan, 2**31 - 1, 2**31 - 1, 3.0))
        assert g.expect("COMMAND_ACK", 2.0, where=lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF).result == 0
        assert g.expect("GLOBAL_POSITION_INT", 15.0, where=lambda m: m.relative_alt > 2_900) is not None
        time.sleep(2.0)  # baseline hover
        t_flood = time.monotonic()
        flooder.start()
        # malformed missions, each with its result; the old mission is kept
        bad = {
            MissionResult.NO_SPACE: (good, 60_000),  # count above the limit (500)
            MissionResult.INVALID_PARAM5_X: ([good[0], item_message(g.mav, _wp(1, math.nan, lon), 1, 1, int_form=False)],
                                             None),
            MissionResult.INVALID_PARAM6_Y: ([item_message(g.mav, _wp(0, lat, 200.0), 1, 1)], None),
            MissionResult.UNSUPPORTED: ([item_message(g.mav, _wp(0, lat, lon, command=183), 1, 1)], None),
            MissionResult.UNSUPPORTED_FRAME: ([item_message(g.mav, _wp(0, lat, lon, frame=1), 1, 1)], None),
        }
        for result, (msgs, count) in bad.items():
            ack = upload(g, msgs, count)
            assert ack is not None and ack.type == result, (result, ack)
        wrong_seq = [item_message(g.mav, _wp(5, lat, lon), 1, 1)]  # item 5 of 2
        assert upload(g, wrong_seq, 2).type == MissionResult.INVALID_SEQUENCE
        kept = download(g)
        assert [(m.seq, m.x) for m in kept] == [(m.seq, m.x) for m in good]
        # invalid parameter writes: refused, the echo carries the value kept
        assert _param(g, "NOM_MASS", math.nan, REAL32) == pytest.approx(1.75)
        assert _param(g, "NOM_MASS", 1e9, REAL32) == pytest.approx(1.75)
        assert _param(g, "NAV_DLL_ACT", 2.5, REAL32) == 2  # wrong type
        assert _param(g, "THR_MAX", 0.0, REAL32) == pytest.approx(30.0)  # below THR_MIN... and range
        time.sleep(max(0.0, 4.0 - (time.monotonic() - t_flood)))
        stop.set()
        flooder.join(5.0)
        t_end = time.monotonic()
        for _ in range(3):  # still answering (a datagram sent into a full receive buffer is lost: retry)
            g.send(g.mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1))
            if g.expect("PARAM_VALUE", 1.0, where=lambda m: m.param_id == "MPC_XY_CRUISE") is not None:
                break
        else:
            pytest.fail("PARAM_REQUEST_READ not answered after the flood")
        art = flight.wait(timeout_s=40.0)  # the plant finishes its 16 s; both exit 0
    finally:
        stop.set()
        alive_stop.set()
        g.close()
        flight.kill()
    _, ap = art.summaries()
    gcs = ap["gcs"]
    assert gcs["service_errors"] == 0 and ap["controller_errors"] == 0
    assert gcs["commands"]["rejected_rate"] > 0 or gcs["commands"]["duplicates"] > 0  # the flood was bounded
    f = load_flight(art.out_dir)
    wall = f["timing.recv_ns"] * 1e-9  # the autopilot's monotonic clock, the same as time.monotonic() here
    flood = (wall >= t_flood) & (wall <= t_end)
    before = (wall < t_flood) & (wall >= t_flood - 2.0)  # the baseline hover
    hover = wall >= t_flood - 2.0
    # the hover holds through everything: 3 m above the ground within 0.3 m, to the end of the flight
    assert np.all(np.abs(-f["plant.truth_z_m"][hover] - 3.0) < 0.3)
    rtt, compute = f["plant_timing.rtt_us"] * 1e-3, f["timing.compute_us"] * 1e-3
    print(f"\nflood: {sent[0]} datagrams in {t_end - t_flood:.1f} s ({sent[0] / (t_end - t_flood):.0f}/s) at the "
          f"GCS port, {gcs['datagrams']} handled (the rest dropped by the full socket buffer); "
          f"commands {gcs['commands']}; params {gcs['params']}")
    for name, sel in (("before", before), ("during", flood)):
        print(f"{name:>6} the flood: {int(np.sum(sel))} ticks, round trip p50 {np.percentile(rtt[sel], 50):.3f} / "
              f"p99 {np.percentile(rtt[sel], 99):.3f} / max {rtt[sel].max():.2f} ms, compute p99 "
              f"{np.percentile(compute[sel], 99):.3f} ms, deadline misses {int(np.sum(f['plant_timing.deadline_miss'][sel]))}")
    assert np.sum(flood) > 200 and np.sum(before) > 100
