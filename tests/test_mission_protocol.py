"""Mission microservice over real UDP loopback, pymavlink as the ground station (and mavwp for WPL files)."""

import dataclasses
import math
import os
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.commands import CommandService
from autopilot.mavlink.missions import INT32_MAX, MissionService, item_from_message, item_message
from mavharness import GroundLink, ServiceHost, make_encoder
from autopilot.vehicle.mission import (MavCmd, MavFrame, Mission, MissionExecutor, MissionItem, MissionResult,
                                       MissionState, validate_mission)
from wpl_round_trip import check_wpl_round_trip

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
HOME = (47.397742, 8.545594)
REL = MavFrame.GLOBAL_RELATIVE_ALT_INT
REQUESTS = ("MISSION_REQUEST_INT", "MISSION_REQUEST")


def _items():
    lat, lon = HOME
    return [
        MissionItem(MavCmd.NAV_TAKEOFF, REL, param4=math.nan, x_lat=lat, y_lon=lon, z_alt=10.0),
        MissionItem(MavCmd.NAV_WAYPOINT, REL, 2.0, 1.5, 0.0, math.nan, lat + 1e-4, lon, 10.0),
        MissionItem(MavCmd.DO_CHANGE_SPEED, MavFrame.MISSION, 1.0, 3.0, -1.0, 0.0, 0.0, 0.0, 0.0),
        MissionItem(MavCmd.NAV_LOITER_TIME, REL, 5.0, 0.0, 0.0, 0.0, lat + 1e-4, lon + 1e-4, 12.0),
        MissionItem(MavCmd.NAV_DELAY, MavFrame.MISSION, 1.0, -1.0, -1.0, -1.0, 0.0, 0.0, 0.0),
        MissionItem(MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL_INT, 0.0, 0.0, 0.0, 90.0, lat, lon + 1e-4, 500.0),
        MissionItem(MavCmd.NAV_RETURN_TO_LAUNCH, MavFrame.MISSION),
    ]


def _numbered(items):
    from dataclasses import replace
    return [replace(it, seq=i) for i, it in enumerate(items)]


def _same(a: MissionItem, b: MissionItem, tol=1e-9) -> bool:
    pa, pb = a.params, b.params
    return (a.command, a.frame, a.seq, a.autocontinue) == (b.command, b.frame, b.seq, b.autocontinue) and all(
        (math.isnan(x) and math.isnan(y)) or x == pytest.approx(y, abs=tol) for x, y in zip(pa, pb))


class RecordingExecutor(MissionExecutor):
    """The vehicle's mission executor, keeping every mission it was handed."""

    def __init__(self):
        super().__init__()
        self.changes: list[Mission] = []

    def replace(self, mission: Mission) -> None:
        super().replace(mission)
        self.changes.append(mission)


@pytest.fixture
def vehicle():
    executor = RecordingExecutor()
    changes = executor.changes
    control = {"refuse": False, "mission_mode": 0}
    host = ServiceHost()
    service = host.add(MissionService(host.send, host.mav, executor, max_items=20,
                                      set_current=lambda seq: not control["refuse"] and executor.set_current(seq),
                                      mission_mode=lambda: control["mission_mode"], item_timeout_s=0.15, retries=3))
    commands = host.add(CommandService(host.send, host.mav))  # hosted next to it, as in the app
    commands.register("DO_SET_MISSION_CURRENT", lambda req: service.do_set_mission_current(req.param(1)))
    host.start()
    gcs = GroundLink(host.address)
    yield {"service": service, "gcs": gcs, "host": host, "changes": changes, "control": control}
    gcs.close()
    host.close()


def upload(gcs, msgs, count=None, mission_type=0, answer=lambda req, msgs: [msgs[req.seq]], timeout_s=2.0):
    """The ground side of an upload: COUNT, then answer each request; returns (ACK or None, requests seen)."""
    gcs.send(gcs.mav.mission_count_encode(1, 1, len(msgs) if count is None else count, mission_type))
    requests = []
    while True:
        msg = gcs.expect((*REQUESTS, "MISSION_ACK"), timeout_s=timeout_s)
        if msg is None or msg.get_type() == "MISSION_ACK":
            return msg, requests
        requests.append(msg)
        for reply in answer(msg, msgs):
            gcs.send(reply)


def download(gcs, int_form=True):
    gcs.send(gcs.mav.mission_request_list_encode(1, 1, 0))
    count = gcs.expect("MISSION_COUNT")
    assert count is not None
    out = []
    for seq in range(count.count):
        request = gcs.mav.mission_request_int_encode if int_form else gcs.mav.mission_request_encode
        gcs.send(request(1, 1, seq, 0))
        msg = gcs.expect("MISSION_ITEM_INT" if int_form else "MISSION_ITEM")
        assert msg is not None and msg.seq == seq
        out.append(msg)
    gcs.send(gcs.mav.mission_ack_encode(1, 1, 0, 0))
    return out


def _msgs(gcs, items):
    return [item_message(gcs.mav, it, 1, 1) for it in _numbered(items)]


def _upload_good(v):
    ack, _ = upload(v["gcs"], _msgs(v["gcs"], _items()))
    assert ack.type == MissionResult.ACCEPTED


def test_upload_download_round_trip(vehicle):
    gcs, service = vehicle["gcs"], vehicle["service"]
    items = _numbered(_items())
    ack, requests = upload(gcs, _msgs(gcs, items))
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_ACCEPTED and ack.mission_type == 0
    seqs = [r.seq for r in requests]  # (a loaded machine may add timeout re-requests)
    assert sorted(set(seqs)) == list(range(len(items))) and seqs == sorted(seqs)
    assert all(r.get_type() == "MISSION_REQUEST_INT" for r in requests)
    assert len(vehicle["changes"]) == 1 and len(vehicle["changes"][0]) == len(items)
    got = download(gcs)
    assert got[1].x == 473978420 and got[1].y == 85455940 and got[0].current == 1  # lat/lon ×1e7 on the wire
    assert math.isnan(got[1].param4)  # "keep yaw" survives
    assert all(_same(item_from_message(m), it) for m, it in zip(got, items))
    assert service.mission.opaque_id != 0


def test_legacy_mission_item_and_request(vehicle):
    gcs = vehicle["gcs"]
    items = _numbered(_items()[:3])
    legacy = [item_message(gcs.mav, it, 1, 1, int_form=False) for it in items]
    ack, requests = upload(gcs, legacy)
    assert ack.type == MissionResult.ACCEPTED
    assert requests[0].get_type() == "MISSION_REQUEST_INT"  # asks for INT first,
    assert {r.get_type() for r in requests[1:]} == {"MISSION_REQUEST"}  # then speaks the client's form
    got = download(gcs, int_form=False)
    assert all(_same(item_from_message(m), it, tol=1e-5) for m, it in zip(got, items))  # float32 positions


def test_lost_request_is_re_requested_after_the_timeout(vehicle):
    gcs = vehicle["gcs"]
    dropped = []

    def lossy(req, msgs):
        if req.seq == 2 and not dropped:  # the first request for item 2 is "lost"
            dropped.append(req)
            return []
        return [msgs[req.seq]]

    ack, requests = upload(gcs, _msgs(gcs, _items()), answer=lossy)
    assert ack.type == MissionResult.ACCEPTED
    assert [r.seq for r in requests].count(2) >= 2
    assert vehicle["service"].counters["re_requests"] >= 1
    assert len(vehicle["service"].mission) == len(_items())


def test_out_of_sequence_items_are_dropped_and_re_requested(vehicle):
    gcs = vehicle["gcs"]

    def shuffled(req, msgs):
        if req.seq == 1:  # answer with item 2 first (out of sequence), then a stale repeat of item 0
            return [msgs[2], msgs[0], msgs[1]]
        return [msgs[req.seq]]

    items = _numbered(_items())
    ack, requests = upload(gcs, _msgs(gcs, items), answer=shuffled)
    assert ack.type == MissionResult.ACCEPTED
    seqs = [r.seq for r in requests]
    assert seqs.count(1) >= 2 and sorted(set(seqs)) == list(range(len(items)))
    got = download(gcs)
    assert all(_same(item_from_message(m), it) for m, it in zip(got, items))


def test_out_of_sequence_is_re_requested_at_once_and_stale_repeats_are_not():
    """The same rule driven with synthetic time (no timeout can fire): deterministic."""
    sent = []
    mav = make_encoder(255, 190)
    service = MissionService(lambda m, p: sent.append(m), make_encoder(), item_timeout_s=10.0)
    peer = ("127.0.0.1", 9)

    def feed(msg):
        msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
        service.handle(msg, peer, 0.0)

    msgs = [item_message(mav, it, 1, 1) for it in _numbered(_items()[:3])]
    feed(mav.mission_count_encode(1, 1, 3, 0))
    feed(msgs[0])
    feed(msgs[2])  # ahead: dropped, 1 re-requested now
    feed(msgs[0])  # stale: dropped, nothing sent
    feed(msgs[1])
    feed(msgs[2])
    assert [(m.get_type(), getattr(m, "seq", None)) for m in sent] == [
        ("MISSION_REQUEST_INT", 0), ("MISSION_REQUEST_INT", 1), ("MISSION_REQUEST_INT", 1),
        ("MISSION_REQUEST_INT", 2), ("MISSION_ACK", None)]
    assert sent[-1].type == MissionResult.ACCEPTED and len(service.mission) == 3


def test_silent_ground_station_times_out_and_keeps_the_old_mission(vehicle):
    _upload_good(vehicle)
    gcs = vehicle["gcs"]
    ack, requests = upload(gcs, _msgs(gcs, _items()[:2]), count=5,
                           answer=lambda req, msgs: [msgs[req.seq]] if req.seq < 2 else [])
    assert ack.type == MissionResult.OPERATION_CANCELLED
    assert [r.seq for r in requests if r.seq == 2] == [2] * 4  # first request + 3 retries, then cancelled
    assert len(vehicle["service"].mission) == len(_items()) and len(vehicle["changes"]) == 1


def _bad(field, value, base=1):
    from dataclasses import replace
    items = _items()
    items[base] = replace(items[base], **{field: value})
    return items


@pytest.mark.parametrize("items, legacy, result", [
    (_bad("x_lat", math.nan), True, MissionResult.INVALID_PARAM5_X),
    (_bad("y_lon", math.inf), True, MissionResult.INVALID_PARAM6_Y),
    (_bad("x_lat", 91.0), False, MissionResult.INVALID_PARAM5_X),
    (_bad("y_lon", -180.5), False, MissionResult.INVALID_PARAM6_Y),
    (_bad("z_alt", math.nan), False, MissionResult.INVALID_PARAM7),
    (_bad("param1", -1.0), False, MissionResult.INVALID_PARAM1),  # negative hold time
    (_bad("param2", math.nan, base=2), False, MissionResult.INVALID_PARAM2),  # NaN speed
    (_bad("command", 177), False, MissionResult.UNSUPPORTED),  # DO_JUMP
    (_bad("frame", mavlink2.MAV_FRAME_LOCAL_NED), False, MissionResult.UNSUPPORTED_FRAME),
    (_bad("frame", MavFrame.MISSION), False, MissionResult.UNSUPPORTED_FRAME),  # a waypoint needs a position
])
def test_refused_upload_keeps_the_old_mission(vehicle, items, legacy, result):
    _upload_good(vehicle)
    gcs, service = vehicle["gcs"], vehicle["service"]
    old = service.mission
    msgs = [item_message(gcs.mav, it, 1, 1, int_form=not legacy) for it in _numbered(items)]
    ack, requests = upload(gcs, msgs)
    assert ack is not None and ack.type == result
    bad = next(i for i, (a, b) in enumerate(zip(items, _items())) if not _same(a, b))
    assert sorted({r.seq for r in requests}) == list(range(bad + 1))  # refused at the bad item, nothing after
    assert service.mission is old and len(vehicle["changes"]) == 1
    assert len(download(gcs)) == len(old)


def test_too_many_items_and_wrong_seq_are_refused(vehicle):
    _upload_good(vehicle)
    gcs, service = vehicle["gcs"], vehicle["service"]
    ack, requests = upload(gcs, [], count=21)
    assert ack.type == MissionResult.NO_SPACE and requests == []
    msgs = _msgs(gcs, _items())
    msgs[1].seq = 40  # beyond the announced count
    ack, _ = upload(gcs, msgs)
    assert ack.type == MissionResult.INVALID_SEQUENCE
    assert len(service.mission) == len(_items()) and len(vehicle["changes"]) == 1


def test_lost_final_ack_is_replayed_not_reapplied(vehicle):
    gcs = vehicle["gcs"]
    msgs = _msgs(gcs, _items())
    ack, _ = upload(gcs, msgs)
    assert ack.type == MissionResult.ACCEPTED
    gcs.send(msgs[-1])  # the GCS missed our ACK and repeats its last item
    again = gcs.expect("MISSION_ACK")
    assert again is not None and again.type == MissionResult.ACCEPTED and len(vehicle["changes"]) == 1


def test_second_ground_station_is_denied_during_an_upload(vehicle):
    gcs = vehicle["gcs"]
    other = GroundLink(vehicle["host"].address)
    try:
        gcs.send(gcs.mav.mission_count_encode(1, 1, 2, 0))
        assert gcs.expect("MISSION_REQUEST_INT").seq == 0
        other.send(other.mav.mission_count_encode(1, 1, 3, 0))
        assert other.expect("MISSION_ACK").type == MissionResult.DENIED
    finally:
        other.close()


def test_clear_and_empty_upload(vehicle):
    gcs, service = vehicle["gcs"], vehicle["service"]
    _upload_good(vehicle)
    gcs.send(gcs.mav.mission_clear_all_encode(1, 1, 0))
    ack = gcs.expect("MISSION_ACK")
    assert ack.type == MissionResult.ACCEPTED and len(service.mission) == 0
    assert download(gcs) == [] and len(vehicle["changes"][-1]) == 0
    _upload_good(vehicle)
    ack, _ = upload(gcs, [])  # an empty upload clears too
    assert ack.type == MissionResult.ACCEPTED and len(service.mission) == 0


FENCE, RALLY = mavlink2.MAV_MISSION_TYPE_FENCE, mavlink2.MAV_MISSION_TYPE_RALLY


def _fence_items(half_deg=1e-4, vertex_count=4):
    lat, lon = HOME
    square = [(lat - half_deg, lon - half_deg), (lat + half_deg, lon - half_deg), (lat + half_deg, lon + half_deg),
              (lat - half_deg, lon + half_deg)]
    return _numbered([*(MissionItem(5001, MavFrame.GLOBAL_INT, float(vertex_count), x_lat=a, y_lon=b, z_alt=0.0)
                        for a, b in square),
                      MissionItem(5004, MavFrame.GLOBAL_INT, 3.0, x_lat=lat, y_lon=lon + 5e-5, z_alt=0.0),
                      MissionItem(5003, MavFrame.GLOBAL_INT, 0.0, x_lat=0.0, y_lon=0.0, z_alt=0.0)])  # MAVSDK's dummy


def _rally_items():
    lat, lon = HOME
    return _numbered([MissionItem(5100, MavFrame.GLOBAL_RELATIVE_ALT, x_lat=lat + 2e-4, y_lon=lon, z_alt=15.0),
                      MissionItem(5100, MavFrame.GLOBAL, x_lat=lat, y_lon=lon + 3e-4, z_alt=500.0)])


def _typed_msgs(gcs, items, kind):
    return [item_message(gcs.mav, it, 1, 1, mission_type=kind) for it in items]


def _download_typed(gcs, kind):
    gcs.send(gcs.mav.mission_request_list_encode(1, 1, kind))
    count = gcs.expect("MISSION_COUNT")
    assert count is not None and count.mission_type == kind
    out = []
    for seq in range(count.count):
        gcs.send(gcs.mav.mission_request_int_encode(1, 1, seq, kind))
        msg = gcs.expect("MISSION_ITEM_INT")
        assert msg is not None and msg.seq == seq and msg.mission_type == kind
        out.append(item_from_message(msg))
    return out


@pytest.mark.parametrize("kind, items", [(FENCE, _fence_items()), (RALLY, _rally_items())])
def test_fence_and_rally_upload_download_and_clear(vehicle, kind, items):
    gcs, service = vehicle["gcs"], vehicle["service"]
    _upload_good(vehicle)
    ack, requests = upload(gcs, _typed_msgs(gcs, items, kind), mission_type=kind)
    assert ack.type == MissionResult.ACCEPTED and ack.mission_type == kind
    assert {r.mission_type for r in requests} == {kind}
    got = _download_typed(gcs, kind)
    assert len(got) == len(items) and all(_same(a, b, tol=1e-7) for a, b in zip(got, items))
    stored = service.executor.fence if kind == FENCE else service.executor.rally
    assert len(stored) == len(items)
    if kind == FENCE:
        assert len(stored.polygons) == 1 and len(stored.circles) == 1  # the radius-0 circle is ignored
    assert len(service.mission) == len(_items())  # the flight plan untouched
    gcs.send(gcs.mav.mission_clear_all_encode(1, 1, kind))
    ack = gcs.expect("MISSION_ACK")
    assert ack.type == MissionResult.ACCEPTED and ack.mission_type == kind
    assert _download_typed(gcs, kind) == [] and len(service.mission) == len(_items())


@pytest.mark.parametrize("kind, good, bad, result", [
    (FENCE, _fence_items(), _fence_items(vertex_count=5), MissionResult.INVALID_PARAM1),  # says 5, sends 4
    (FENCE, _fence_items(), [dataclasses.replace(it, x_lat=95.0) for it in _fence_items()],
     MissionResult.INVALID_PARAM5_X),
    (RALLY, _rally_items(), [dataclasses.replace(it, command=16) for it in _rally_items()],
     MissionResult.UNSUPPORTED),
])
def test_a_refused_fence_or_rally_upload_keeps_the_old_one(vehicle, kind, good, bad, result):
    gcs = vehicle["gcs"]
    assert upload(gcs, _typed_msgs(gcs, good, kind), mission_type=kind)[0].type == MissionResult.ACCEPTED
    ack, _ = upload(gcs, _typed_msgs(gcs, bad, kind), mission_type=kind)
    assert ack.type == result and ack.mission_type == kind
    assert all(_same(a, b, tol=1e-7) for a, b in zip(_download_typed(gcs, kind), good))
    ack, _ = upload(gcs, _typed_msgs(gcs, bad, kind), mission_type=kind, answer=lambda req, msgs: [])
    assert ack.type == MissionResult.OPERATION_CANCELLED and ack.mission_type == kind  # an interrupted one too
    assert len(_download_typed(gcs, kind)) == len(good)


def test_an_item_of_another_type_mid_transfer_is_refused_and_the_transfer_goes_on(vehicle):
    gcs, service = vehicle["gcs"], vehicle["service"]
    items = _rally_items()
    rally_msgs = _typed_msgs(gcs, items, RALLY)
    stray = _typed_msgs(gcs, _fence_items(), FENCE)[0]
    sent_stray = []

    def with_stray(req, msgs):
        if req.seq == 1 and not sent_stray:  # a fence item (seq 0) arrives in the middle of the rally upload
            sent_stray.append(stray)
            return [stray, msgs[1]]
        return [msgs[req.seq]]

    gcs.send(gcs.mav.mission_count_encode(1, 1, len(rally_msgs), RALLY))
    acks = []
    while True:
        msg = gcs.expect(("MISSION_REQUEST_INT", "MISSION_ACK"), timeout_s=2.0)
        assert msg is not None
        if msg.get_type() == "MISSION_ACK":
            acks.append(msg)
            if msg.mission_type == RALLY:
                break
            continue
        for reply in with_stray(msg, rally_msgs):
            gcs.send(reply)
    assert [(a.mission_type, a.type) for a in acks] == [(FENCE, MissionResult.INVALID), (RALLY, MissionResult.ACCEPTED)]
    assert len(service.executor.rally) == len(items) and len(service.executor.fence) == 0


def test_clear_all_types_and_unknown_types(vehicle):
    gcs, service = vehicle["gcs"], vehicle["service"]
    _upload_good(vehicle)
    for kind, items in ((FENCE, _fence_items()), (RALLY, _rally_items())):
        assert upload(gcs, _typed_msgs(gcs, items, kind), mission_type=kind)[0].type == MissionResult.ACCEPTED
    gcs.send(gcs.mav.mission_count_encode(1, 1, 2, 7))  # no such mission_type
    ack = gcs.expect("MISSION_ACK")
    assert ack.type == MissionResult.UNSUPPORTED and ack.mission_type == 7
    gcs.send(gcs.mav.mission_clear_all_encode(1, 1, mavlink2.MAV_MISSION_TYPE_ALL))
    assert gcs.expect("MISSION_ACK").type == MissionResult.ACCEPTED
    ex = service.executor
    assert (len(ex.mission), len(ex.fence), len(ex.rally)) == (0, 0, 0)


def test_set_current_and_progress(vehicle):
    gcs, service = vehicle["gcs"], vehicle["service"]
    _upload_good(vehicle)
    gcs.expect("MISSION_CURRENT", where=lambda m: m.seq == 0)  # the new mission's, after the final ACK
    gcs.send(gcs.mav.mission_set_current_encode(1, 1, 3))
    current = gcs.expect("MISSION_CURRENT")
    assert current.seq == 3 and current.total == len(_items())
    assert current.mission_state == mavlink2.MISSION_STATE_NOT_STARTED
    gcs.send(gcs.mav.mission_set_current_encode(1, 1, 99))
    assert b"99" in gcs.expect("STATUSTEXT").text.encode()
    vehicle["control"]["refuse"] = True  # the commander refuses
    gcs.send(gcs.mav.mission_set_current_encode(1, 1, 1))
    assert gcs.expect("STATUSTEXT") is not None and service.executor.current == 3
    assert service.do_set_mission_current(2) == mavlink2.MAV_RESULT_DENIED
    vehicle["control"]["refuse"] = False
    gcs.send(gcs.mav.command_long_encode(1, 1, mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 2, 0, 0, 0, 0, 0, 0))
    seen = {}
    while len(seen) < 2 and (msg := gcs.expect(("COMMAND_ACK", "MISSION_CURRENT"))) is not None:
        seen[msg.get_type()] = msg
    assert seen["COMMAND_ACK"].result == mavlink2.MAV_RESULT_ACCEPTED
    assert seen["MISSION_CURRENT"].seq == 2 and service.executor.current == 2
    service.executor.current, service.executor.state = 4, MissionState.ACTIVE  # the Mission mode flies on:
    vehicle["control"]["mission_mode"] = 1  # MISSION_CURRENT is broadcast on change
    current = gcs.expect("MISSION_CURRENT", where=lambda m: m.seq == 4)
    assert current.mission_state == mavlink2.MISSION_STATE_ACTIVE and current.mission_mode == 1


def test_download_out_of_range_and_other_systems_ignored(vehicle):
    gcs = vehicle["gcs"]
    gcs.send(gcs.mav.mission_request_int_encode(1, 1, 0, 0))
    assert gcs.expect("MISSION_ACK").type == MissionResult.INVALID_SEQUENCE
    gcs.send(gcs.mav.mission_count_encode(7, 1, 2, 0))  # another vehicle's upload
    assert gcs.expect((*REQUESTS, "MISSION_ACK"), timeout_s=0.3) is None


def test_mavwp_wpl_file_round_trip(vehicle, tmp_path):
    """pymavlink's mavwp loads the example .waypoints, uploads it as legacy MISSION_ITEMs; download and save
    give back the same file (within float32 precision of MISSION_ITEM)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    mavutil.set_dialect("common")
    gcs = vehicle["gcs"]
    n = check_wpl_round_trip(EXAMPLES / "square.waypoints", lambda items: upload(gcs, items)[0],
                             lambda: download(gcs, int_form=False), tmp_path)
    assert len(vehicle["service"].mission) == n


def test_validation_results_are_mavlinks():
    for r in MissionResult:
        assert getattr(mavlink2, "MAV_MISSION_" + r.name) == r.value
    items = _numbered(_items())
    assert validate_mission(items, 20) == (MissionResult.ACCEPTED, None)
    assert validate_mission(items, 3) == (MissionResult.NO_SPACE, None)
    with pytest.raises(ValueError, match="item 1: INVALID_PARAM5_X"):
        Mission.from_items(_bad("x_lat", 100.0))
    assert INT32_MAX == 2**31 - 1


# -- `sitl mission` (gcs_tools/mission_cmd.py) as a separate process against the hosted service ------------

def _sitl_mission(*args, timeout_s=30):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "gcs_tools.mission_cmd", "mission", *args], capture_output=True,
                          text=True, timeout=timeout_s)


def _free_port(lo=23000, hi=23999):
    import socket
    for port in range(lo + os.getpid() % 500, hi):  # the brief's range; start where no sibling run starts
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free UDP port in 23000-23999")


def test_cli_upload_download_clear(vehicle, tmp_path):
    from gcs_tools.planfiles import items_equal, read_plan_file
    service = vehicle["service"]
    url = f"udpout:127.0.0.1:{vehicle['host'].address[1]}"
    done = _sitl_mission("upload", str(EXAMPLES / "square.plan"), "--connect", url, "--timeout", "5")
    assert done.returncode == 0, done.stderr
    plan = read_plan_file(EXAMPLES / "square.plan")
    assert items_equal(service.mission.items, plan.items)
    out = tmp_path / "down.waypoints"
    done = _sitl_mission("download", str(out), "--connect", url, "--timeout", "5")
    assert done.returncode == 0, done.stderr
    assert items_equal(read_plan_file(out).items, plan.items)
    done = _sitl_mission("clear", "--connect", url, "--timeout", "5")
    assert done.returncode == 0 and len(service.mission) == 0


def test_cli_listens_like_qgroundcontrol_by_default(tmp_path):
    """The vehicle sends to the ground station's port; `--connect udpin:...` (the default form) answers it."""
    port = _free_port()
    host = ServiceHost(targets=[("127.0.0.1", port)])
    service = host.add(MissionService(host.send, host.mav))
    host.start()
    try:
        done = _sitl_mission("upload", str(EXAMPLES / "square.waypoints"), "--connect", f"udpin:127.0.0.1:{port}",
                             "--timeout", "5")
        assert done.returncode == 0, done.stderr
        assert len(service.mission) == 7  # line 0 of the .waypoints file is home, not an item
    finally:
        host.close()


def test_cli_errors_are_one_line_and_nonzero(tmp_path):
    port = _free_port()
    done = _sitl_mission("download", "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "0.5")
    assert done.returncode == 1 and "no vehicle heard" in done.stderr and done.stderr.count("\n") == 1
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 177, '
                   '"frame": 2, "params": [1, 2, 0, 0, 0, 0, 0]}]}}')
    done = _sitl_mission("upload", str(bad), "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "0.5")
    assert done.returncode == 1  # the file reads; no vehicle
    done = _sitl_mission("upload", str(tmp_path / "missing.plan"), "--timeout", "0.5")
    assert done.returncode == 2 and "cannot read" in done.stderr


def test_cli_refuses_locally_what_the_vehicle_would_refuse(vehicle, tmp_path):
    bad = tmp_path / "jump.plan"
    bad.write_text('{"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 177, '
                   '"frame": 2, "params": [1, 2, 0, 0, 0, 0, 0]}]}}')
    url = f"udpout:127.0.0.1:{vehicle['host'].address[1]}"
    done = _sitl_mission("upload", str(bad), "--connect", url, "--timeout", "5")
    assert done.returncode == 2 and "MAV_MISSION_UNSUPPORTED" in done.stderr
    done = _sitl_mission("upload", str(bad), "--no-check", "--connect", url, "--timeout", "5")
    assert done.returncode == 1 and "upload refused: MAV_MISSION_UNSUPPORTED" in done.stderr


def test_mavsdk_uploads_and_downloads_a_qgc_plan(vehicle):
    """An independent client: MAVSDK imports the example .plan, uploads it, downloads it back."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw
    from gcs_tools.planfiles import items_equal, read_plan_file
    service = vehicle["service"]
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{vehicle['host'].address[1]}")
        system = sdk.first_autopilot(5.0)
        assert system is not None
        raw = MissionRaw(system)
        imported = raw.import_qgroundcontrol_mission(str(EXAMPLES / "square.plan"))
        raw.upload_mission(imported.mission_items)
        assert items_equal(service.mission.items, read_plan_file(EXAMPLES / "square.plan").items)
        down = raw.download_mission()
        assert [(d.seq, d.command, d.frame, d.x) for d in down] == \
            [(m.seq, m.command, m.frame, m.x) for m in imported.mission_items]
        raw.clear_mission()
        assert len(service.mission) == 0
    finally:
        sdk.destroy()
