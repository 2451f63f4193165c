"""Parameter microservice over real UDP loopback: list, read, set/echo, refusals, persistence, the table."""

import json
import math
import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.config import AutopilotConfig
from autopilot.mavlink.params import (INT32, PARAM_TABLE, REAL32, ParamService, ParamSpec, ParamStore, check_table,
                                      decode_value, encode_value, uncovered_fields)
from mavharness import GroundLink, ServiceHost, make_encoder


@pytest.fixture
def vehicle(tmp_path):
    changes = []
    veto = {"on": False}

    def on_change(config, spec):
        if veto["on"]:
            return False
        changes.append((spec.id, config))
        return None

    store = ParamStore(path=tmp_path / "params.json", on_change=on_change)
    host = ServiceHost()
    service = host.add(ParamService(host.send, host.mav, store))
    host.start()
    gcs = GroundLink(host.address)
    yield {"store": store, "service": service, "gcs": gcs, "host": host, "changes": changes, "veto": veto,
           "path": tmp_path / "params.json"}
    gcs.close()
    host.close()


def _set(gcs, pid, value, ptype=REAL32):
    gcs.send(gcs.mav.param_set_encode(1, 1, pid.encode(), encode_value(value, ptype), ptype))
    return gcs.expect("PARAM_VALUE", where=lambda m: m.param_id == pid)


def _flushed(store, timeout_s=3.0):
    """Wait until the service has written accepted values to the file (it does so from poll())."""
    deadline = time.monotonic() + timeout_s
    while store.dirty and time.monotonic() < deadline:
        time.sleep(0.02)
    return not store.dirty


def _wire(msg):
    return decode_value(msg.param_value, msg.param_type)


def test_request_list_sends_every_parameter_once_with_index_and_count(vehicle):
    gcs, store = vehicle["gcs"], vehicle["store"]
    gcs.send(gcs.mav.param_request_list_encode(1, 1))
    got = {}
    while len(got) < len(store):
        msg = gcs.expect("PARAM_VALUE", timeout_s=3.0)
        assert msg is not None, f"list stalled after {len(got)} of {len(store)}"
        assert msg.param_count == len(store)
        assert msg.param_index not in got
        got[msg.param_index] = msg
    for i, spec in enumerate(store.specs):
        assert got[i].param_id == spec.id and got[i].param_type == spec.type
        assert _wire(got[i]) == pytest.approx(store.value(i), rel=1e-6)
    assert gcs.expect("PARAM_VALUE", timeout_s=0.2) is None  # exactly once


def test_list_is_paced_not_one_burst():
    sent = []
    service = ParamService(lambda m, p: sent.append(m), make_encoder(), ParamStore(), list_rate_hz=400.0, burst=8)
    service.handle(service.mav.param_request_list_encode(1, 1), ("127.0.0.1", 1), 0.0)
    service.poll(0.0)
    assert len(sent) == 8  # one burst at most
    service.poll(0.010)  # 10 ms at 400/s: 4 more
    assert len(sent) == 12
    for k in range(1, 200):
        service.poll(0.010 + k * 0.010)
    assert [m.param_index for m in sent] == list(range(len(service.store)))


def test_read_by_id_and_by_index(vehicle):
    gcs, store = vehicle["gcs"], vehicle["store"]
    gcs.send(gcs.mav.param_request_read_encode(1, 1, b"NOM_MASS", -1))
    msg = gcs.expect("PARAM_VALUE")
    assert msg.param_id == "NOM_MASS" and msg.param_value == pytest.approx(1.75)
    index = store.index_of("ASMC_LAM_Z")
    gcs.send(gcs.mav.param_request_read_encode(1, 1, b"", index))
    msg = gcs.expect("PARAM_VALUE")
    assert msg.param_id == "ASMC_LAM_Z" and msg.param_index == index and msg.param_value == pytest.approx(2.0)


def test_set_applies_live_persists_and_echoes_to_every_gcs(vehicle):
    gcs, store = vehicle["gcs"], vehicle["store"]
    other = GroundLink(vehicle["host"].address)
    other.send(other.mav.heartbeat_encode(6, 8, 0, 0, 0))  # a second ground station makes itself known
    try:
        assert other.expect("HEARTBEAT") is not None
        msg = _set(gcs, "ASMC_LAM_Z", 3.5)
        assert msg.param_value == 3.5 and msg.param_type == REAL32
        assert store.config.asmc.lam[2] == 3.5 and store.config.asmc.lam[:2] == (1.0, 1.0)
        pid, config = vehicle["changes"][-1]
        assert pid == "ASMC_LAM_Z" and config.asmc.lam[2] == 3.5  # the controller sees it through the callback
        echo = other.expect("PARAM_VALUE", where=lambda m: m.param_id == "ASMC_LAM_Z")
        assert echo is not None and echo.param_value == 3.5  # broadcast
        assert _flushed(store) and json.loads(vehicle["path"].read_text())["params"]["ASMC_LAM_Z"] == 3.5
    finally:
        other.close()


@pytest.mark.parametrize("pid, value, ptype", [
    ("ASMC_LAM_Z", math.nan, REAL32),  # NaN
    ("ASMC_LAM_Z", math.inf, REAL32),
    ("ESO_ALPHA1", 0.5, REAL32),  # out of range
    ("ASMC_LAM_Z", 3.0, INT32),  # wrong type
    ("ESO_SUBSTEPS", 5000, INT32),  # out of range integer
    ("ESO_SUBSTEPS", 8.0, REAL32),  # wrong type
    ("THR_MIN", 40.0, REAL32),  # in range, but above THR_MAX (config validation)
    ("CTRL_TYPE", 7, INT32),  # no such controller
])
def test_refused_writes_echo_the_current_value(vehicle, pid, value, ptype):
    store = vehicle["store"]
    before = store.get(pid)
    msg = _set(vehicle["gcs"], pid, value, ptype)
    assert msg is not None and msg.param_type == store.specs[store.index_of(pid)].type
    assert _wire(msg) == pytest.approx(before)
    assert store.get(pid) == before and vehicle["changes"] == []
    assert not vehicle["path"].exists()


def test_vetoed_write_echoes_the_current_value(vehicle):
    vehicle["veto"]["on"] = True
    msg = _set(vehicle["gcs"], "NOM_MASS", 2.0)
    assert msg.param_value == pytest.approx(1.75) and vehicle["store"].config.vehicle.mass_kg == 1.75


def test_unknown_id_is_ignored_and_the_service_stays_up(vehicle):
    gcs = vehicle["gcs"]
    gcs.send(gcs.mav.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, REAL32))
    gcs.send(gcs.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))
    gcs.send(gcs.mav.param_request_read_encode(1, 1, b"", 30000))  # index past the end
    assert gcs.expect("PARAM_VALUE", timeout_s=0.3) is None
    gcs.send(gcs.mav.param_set_encode(2, 1, b"NOM_MASS", 2.0, REAL32))  # another system's parameter: not ours
    assert gcs.expect("PARAM_VALUE", timeout_s=0.3) is None
    assert vehicle["service"].counters["unknown_id"] == 2 and vehicle["store"].get("NOM_MASS") == 1.75
    assert _set(gcs, "NOM_MASS", 2.0).param_value == 2.0


def test_int32_parameters_travel_bytewise(vehicle):
    gcs, store = vehicle["gcs"], vehicle["store"]
    msg = _set(gcs, "ESO_SUBSTEPS", 32, INT32)
    assert msg.param_type == INT32 and struct.pack("<f", msg.param_value) == struct.pack("<i", 32)
    assert store.config.fxteso.max_substeps == 32
    assert _wire(_set(gcs, "CTRL_TYPE", 2, INT32)) == 2 and store.config.controller.name == "neso-asmc"
    assert _wire(_set(gcs, "NAV_YAW_TRACK", 0, INT32)) == 0 and store.config.guidance.face_along_track is False


def test_degree_parameters_scale_radian_fields(vehicle):
    msg = _set(vehicle["gcs"], "MPC_TILTMAX_AIR", 30.0)
    assert msg.param_value == pytest.approx(30.0)
    assert vehicle["store"].config.vehicle.max_tilt_rad == pytest.approx(math.radians(30.0))


def test_persistence_across_restart(vehicle, tmp_path):
    gcs, path = vehicle["gcs"], vehicle["path"]
    _set(gcs, "ESO_K1_X", 12.5)
    _set(gcs, "ESO_SUBSTEPS", 16, INT32)
    _set(gcs, "THR_MAX", 45.0)
    assert _flushed(vehicle["store"])
    assert [p.name for p in path.parent.iterdir() if p.name.startswith(".")] == []  # temp files replaced
    reborn = ParamStore(path=path)
    assert reborn.config.fxteso.kappa1[0] == 12.5 and reborn.config.fxteso.max_substeps == 16
    assert reborn.config.vehicle.thrust_max_n == 45.0 and reborn.warnings == []
    # limits that need each other load together; bad or unknown entries are skipped by name
    path.write_text(json.dumps({"params": {"THR_MIN": 40.0, "THR_MAX": 60.0, "NOM_MASS": 5.0, "ESO_ALPHA1": -1,
                                           "GONE": 1}}))
    reborn = ParamStore(path=path)
    assert (reborn.config.vehicle.thrust_min_n, reborn.config.vehicle.thrust_max_n) == (40.0, 60.0)
    assert reborn.config.vehicle.mass_kg == 5.0 and reborn.config.fxteso.alpha1 == AutopilotConfig().fxteso.alpha1
    assert any("ESO_ALPHA1" in w for w in reborn.warnings) and any("GONE" in w for w in reborn.warnings)
    path.write_text("{not json")
    reborn = ParamStore(path=path)
    assert reborn.config == AutopilotConfig() and len(reborn.warnings) == 1


def test_table_covers_every_tunable_with_valid_ids_and_defaults():
    config = AutopilotConfig()
    assert uncovered_fields(config) == []
    ids = [s.id for s in PARAM_TABLE]
    assert len(ids) == len(set(ids)) and all(0 < len(i) <= 16 for i in ids)
    store = ParamStore(config)
    for i, spec in enumerate(store.specs):
        assert spec.min <= store.value(i) <= spec.max, spec.id  # the defaults are settable values
    assert {"ESO_K1_X", "ASMC_LAM_Z", "NOM_MASS", "MOT_OMEGA_MAX", "NAV_DLL_ACT", "COM_DL_LOSS_T"} <= set(ids)
    assert store.specs[store.index_of("ESO_K1_X")].path == "fxteso.kappa1"
    with pytest.raises(ValueError, match="no config field"):
        check_table([ParamSpec("X", "vehicle.nope", REAL32, 0, 1, "")], config)
    with pytest.raises(ValueError, match="1-16 characters"):
        check_table([ParamSpec("A" * 17, "vehicle.mass_kg", REAL32, 0, 1, "")], config)
    with pytest.raises(ValueError, match="type does not match"):
        check_table([ParamSpec("M", "vehicle.mass_kg", INT32, 0, 1, "")], config)


def test_bytewise_encoding_round_trips_integers():
    for v in (0, 1, -1, 64, 4096, 2**31 - 1, -2**31):
        assert decode_value(encode_value(v, INT32), INT32) == v
    assert mavlink2.MAV_PARAM_TYPE_INT32 == INT32


def test_mavsdk_reads_and_writes_parameters(vehicle):
    """An independent client: MAVSDK's C++ core decodes our INT32 (bytewise) and REAL32 parameters."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.param import Param
    store = vehicle["store"]
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{vehicle['host'].address[1]}")
        system = sdk.first_autopilot(5.0)
        assert system is not None
        param = Param(system)
        assert param.get_param_int("ESO_SUBSTEPS") == 64 and param.get_param_int("CTRL_TYPE") == 0
        assert param.get_param_float("NOM_MASS") == pytest.approx(1.75)
        param.set_param_int("ESO_SUBSTEPS", 32)
        param.set_param_float("ASMC_LAM_Z", 3.25)
        assert store.config.fxteso.max_substeps == 32 and store.config.asmc.lam[2] == 3.25
        every = param.get_all_params()
        assert len(every.int_params) + len(every.float_params) == len(store)
        assert {p.name for p in every.int_params} == {s.id for s in store.specs if s.type == INT32}
    finally:
        sdk.destroy()


def test_set_flood_is_bounded_and_persistence_batched(tmp_path):
    sent = []
    store = ParamStore(path=tmp_path / "p.json")
    service = ParamService(lambda m, p: sent.append(m), make_encoder(), store, max_set_rate_hz=100.0)
    mav = make_encoder(255, 190)
    for i in range(1000):  # all in the same instant
        msg = mav.param_set_encode(1, 1, b"NOM_MASS", 1.0 + i * 1e-3, REAL32)
        msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
        service.handle(msg, ("127.0.0.1", 9), 0.0)
    assert service.counters["rate_limited"] == 900 and store.get("NOM_MASS") == pytest.approx(1.099)
    assert sent == [] and not (tmp_path / "p.json").exists()  # no acknowledgement before the value is on disk
    service.poll(0.0)  # one write for all of them, on the writer thread
    assert store.file.flush()
    service.poll(0.001)
    assert len(sent) == 100 and store.file.counters["writes"] == 1
    assert json.loads((tmp_path / "p.json").read_text())["params"]["NOM_MASS"] == pytest.approx(1.099)
    service.poll(1.0)  # the budget refills with time
    service.handle(msg, ("127.0.0.1", 9), 1.0)
    service.poll(1.0)
    assert store.file.flush()
    service.poll(1.001)
    assert len(sent) == 101 and store.get("NOM_MASS") == pytest.approx(1.999)
    store.close()
