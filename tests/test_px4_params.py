"""The PX4 parameter table (autopilot.mavlink.px4_params) against our config, our parameter table and QGC's checks."""

from __future__ import annotations

import dataclasses

import pytest

from autopilot.config import AutopilotConfig
from autopilot.mavlink import params, px4_params as px4


def _field(path: str):
    node = AutopilotConfig()
    for key in path.split("."):
        node = getattr(node, key)
    return node


@pytest.mark.parametrize("p", [p for p in px4.PX4_PARAMS if p.config_path], ids=lambda p: p.id)
def test_mirrored_parameters_match_the_config(p):
    value = _field(p.config_path)  # the field exists
    if p.id == "COM_LOW_BAT_ACT":  # an enum with other numbers than ours
        value = px4.BATTERY_ACTION_TO_PX4[value]
    assert p.default == pytest.approx(value * p.scale), f"{p.id}: default is not the config's {p.config_path}"
    float_field = isinstance(value, float)
    if p.id == "COM_DL_LOSS_T":  # PX4 sends whole seconds (INT32); the config keeps float seconds
        assert float_field and p.type == px4.INT32 and value == int(value)
    else:
        assert (p.type == px4.REAL32) == float_field, f"{p.id}: PX4 type vs {type(value).__name__} field"


def test_params_table_agrees_with_px4_types_except_the_known_one():
    ours = {s.id: s.type for s in params.PARAM_TABLE}
    mismatches = px4.type_mismatches(ours)
    assert set(mismatches) <= {"COM_DL_LOSS_T"}, mismatches  # the change docs/px4-interface.md §4 asks for
    for pid, spec in ((s.id, s) for s in params.PARAM_TABLE if s.id in px4.BY_ID):
        assert spec.path == px4.BY_ID[pid].config_path, f"{pid}: mapped to another config field"


def test_the_px4_profile_table_is_px4s_and_passes_qgc_checks():
    from autopilot.mavlink.params import PX4_PARAM_TABLE, ParamStore

    store = ParamStore(AutopilotConfig(), table=PX4_PARAM_TABLE)
    values = {s.id: store.value(i) for i, s in enumerate(store.specs)}
    assert px4.missing(values) == [] and px4.qgc_setup_incomplete(values) == []
    assert px4.type_mismatches({s.id: s.type for s in PX4_PARAM_TABLE}) == {}
    # COM_LOW_BAT_ACT in PX4's numbers (both profiles), the PX4 map of px4_params
    spec = store.specs[store.index_of("COM_LOW_BAT_ACT")]
    assert dict(spec.wire_values) == px4.BATTERY_ACTION_TO_PX4
    for wire, ours in px4.BATTERY_ACTION_FROM_PX4.items():
        assert store.set("COM_LOW_BAT_ACT", wire).accepted and store.config.failsafe.battery_action == ours
    assert not store.set("COM_LOW_BAT_ACT", 1).accepted  # no PX4 value
    # COM_DL_LOSS_T: whole seconds on the float field; constants refuse other values
    assert store.set("COM_DL_LOSS_T", 20).accepted and store.config.failsafe.gcs_loss_timeout_s == 20.0
    assert not store.set("COM_DL_LOSS_T", 2.5).accepted
    assert not store.set("SYS_AUTOSTART", 1).accepted and store.get("SYS_AUTOSTART") == 4001


def test_defaults_pass_qgc_setup_checks():
    assert px4.qgc_setup_incomplete(px4.defaults()) == []


@pytest.mark.parametrize("change, expected", [
    ({"CAL_GYRO0_ID": 0}, ["Sensors: CAL_GYRO0_ID is 0"]),
    ({"SYS_AUTOSTART": 0}, ["Airframe: SYS_AUTOSTART is 0"]),
    ({"CAL_MAG0_ID": 0}, ["Sensors: CAL_MAG0_ID is 0"]),
    ({"CAL_MAG0_ID": 0, "SYS_HAS_MAG": 0}, []),
    ({"BAT1_V_EMPTY": 0.0}, ["Power: BAT1_V_EMPTY is 0"]),
    ({"BAT1_V_EMPTY": 0.0, "BAT1_SOURCE": -1}, []),
])
def test_qgc_setup_checks_catch_each_gap(change, expected):
    assert px4.qgc_setup_incomplete({**px4.defaults(), **change}) == expected


def test_missing_parameters_and_rc_mode_are_reported():
    values = px4.defaults()
    del values["CAL_ACC0_ID"]
    assert px4.qgc_setup_incomplete(values) == ["missing parameter CAL_ACC0_ID"]
    values = {**px4.defaults(), "COM_RC_IN_MODE": 0}  # RC required: the RC_MAP_* parameters are read unguarded
    assert "missing parameter RC_MAP_ROLL" in px4.qgc_setup_incomplete(values)
    values = {k: v for k, v in px4.defaults().items() if not k.startswith("BAT1_")}
    assert px4.qgc_setup_incomplete(values) == []  # modern QGC skips the Power page without BAT1_*


def test_every_parameter_is_well_formed():
    for p in px4.PX4_PARAMS:
        assert 0 < len(p.id) <= 16 and p.id.isascii() and p.id == p.id.upper(), p.id
        assert p.type in (px4.INT32, px4.REAL32)
        assert p.clients and set(p.clients) <= {"QGC", "MAVSDK", "MAVProxy", "pymavlink"}
        if p.type == px4.INT32:
            assert p.default == int(p.default) and -2**31 <= p.default < 2**31
            # bytewise on the wire: the INT32 bits in the float field survive the round trip (PX4/QGC/MAVProxy)
            assert params.decode_value(params.encode_value(p.default, px4.INT32), px4.INT32) == p.default


def test_enum_mappings():
    assert px4.BATTERY_ACTION_TO_PX4 == {0: 0, 2: 3, 3: 2}  # return ↔ 3, land ↔ 2 in PX4
    assert all(px4.BATTERY_ACTION_FROM_PX4[px4.BATTERY_ACTION_TO_PX4[k]] == k for k in px4.BATTERY_ACTION_TO_PX4)
    assert 1 not in px4.BATTERY_ACTION_FROM_PX4  # PX4 has no "hold" battery action


def test_what_params_py_still_lacks_is_listed():
    missing = px4.missing(s.id for s in params.PARAM_TABLE)
    assert "SYS_AUTOSTART" in missing and "MIS_TAKEOFF_ALT" not in missing
    for pid in missing:  # each one either mirrors a real config field or has none yet
        p = px4.BY_ID[pid]
        if p.config_path:
            _field(p.config_path)
    assert dataclasses.is_dataclass(px4.PX4_PARAMS[0])
