"""The standard-modes messages (autopilot.mavlink.standard_modes) against pymavlink's own definitions and parser.

pymavlink 2.4.50 has AVAILABLE_MODES / CURRENT_MODE / AVAILABLE_MODES_MONITOR in its *development* dialect only
(upstream MAVLink has since moved them to common, same fields): every frame built here must decode there with the
same values, and every frame pymavlink builds must parse here. The layouts are derived from the field lists, so
their CRC_EXTRA and struct formats are checked against pymavlink's generated classes.
"""

from __future__ import annotations

import dataclasses
import math
import socket

import pytest
from pymavlink.dialects.v20 import common, development

from autopilot.mavlink import standard_modes as sm
from autopilot.config import GcsParams
from autopilot.mavlink.gcs import GcsLink
from autopilot.mavlink.telemetry import RawMessage
from autopilot.telemetry import schema
from sitl_common.mavlink_wire import FrameEncoder

DEV = {435: development.MAVLink_available_modes_message, 436: development.MAVLink_current_mode_message,
       437: development.MAVLink_available_modes_monitor_message}


def _dev_parse(frame: bytes):
    """pymavlink's byte-wise parser, development dialect: the one message in ``frame``."""
    mav = development.MAVLink(None)
    msgs = mav.parse_buffer(frame)
    assert msgs is not None and len(msgs) == 1, "pymavlink did not decode the frame"
    return msgs[0]


@pytest.mark.parametrize("msgid", sorted(DEV))
def test_layout_matches_pymavlink_definition(msgid):
    spec, cls = sm.SPECS[msgid], DEV[msgid]
    assert spec.name == cls.msgname
    assert spec.crc_extra == cls.crc_extra
    assert spec.struct.format == cls.unpacker.format
    assert [name for _, name, _ in spec.wire_fields] == list(cls.ordered_fieldnames)


def test_common_dialect_has_the_command_and_enum_but_not_the_messages():
    """Why the raw path exists; if pymavlink grows the messages in common, the codec can use them directly."""
    assert common.MAV_CMD_DO_SET_STANDARD_MODE == sm.MAV_CMD_DO_SET_STANDARD_MODE
    assert (common.MAV_STANDARD_MODE_POSITION_HOLD, common.MAV_STANDARD_MODE_ORBIT, common.MAV_STANDARD_MODE_SAFE_RECOVERY,
            common.MAV_STANDARD_MODE_MISSION, common.MAV_STANDARD_MODE_LAND, common.MAV_STANDARD_MODE_TAKEOFF) == (
        sm.STANDARD_POSITION_HOLD, sm.STANDARD_ORBIT, sm.STANDARD_SAFE_RECOVERY, sm.STANDARD_MISSION,
        sm.STANDARD_LAND, sm.STANDARD_TAKEOFF)
    assert (development.MAV_MODE_PROPERTY_ADVANCED, development.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE) == (
        sm.PROPERTY_ADVANCED, sm.PROPERTY_NOT_USER_SELECTABLE)
    if sm.AVAILABLE_MODES_ID in common.mavlink_map:  # pragma: no cover - a newer pymavlink
        assert common.mavlink_map[sm.AVAILABLE_MODES_ID].crc_extra == sm.SPECS[sm.AVAILABLE_MODES_ID].crc_extra


def test_every_available_modes_frame_decodes_in_pymavlink():
    enc = FrameEncoder(1, 1)
    modes = sm.PX4_MODES
    for index in range(1, len(modes) + 1):
        msg = _dev_parse(sm.available_modes_frame(enc, modes, index))
        mode = modes[index - 1]
        assert msg.get_type() == "AVAILABLE_MODES"
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1)
        assert (msg.number_modes, msg.mode_index) == (len(modes), index)
        assert (msg.custom_mode, msg.standard_mode, msg.properties) == (
            mode.custom_mode, mode.standard_mode, mode.properties)
        # PX4 (AVAILABLE_MODES.hpp) names only the modes that are not standard modes
        assert msg.mode_name == ("" if mode.standard_mode else mode.name)


def test_names_for_standard_modes_on_request_and_selectable_override():
    enc = FrameEncoder(1, 1)
    position = sm.PX4_MODES.index(next(m for m in sm.PX4_MODES if m.name == "Position")) + 1
    msg = _dev_parse(sm.available_modes_frame(enc, sm.PX4_MODES, position, names_for_standard=True,
                                              selectable=()))
    assert msg.mode_name == "Position"
    assert msg.properties & sm.PROPERTY_NOT_USER_SELECTABLE  # not selectable now (e.g. no position estimate)
    assert not msg.properties & sm.PROPERTY_ADVANCED


def test_current_mode_and_monitor_decode_in_pymavlink():
    enc = FrameEncoder(1, 1)
    hold, rtl = sm.custom_mode(4, 3), sm.custom_mode(4, 5)
    msg = _dev_parse(sm.current_mode_frame(enc, rtl, intended_custom=hold))
    assert msg.get_type() == "CURRENT_MODE"
    assert (msg.custom_mode, msg.intended_custom_mode, msg.standard_mode) == (rtl, hold, sm.STANDARD_SAFE_RECOVERY)
    msg = _dev_parse(sm.current_mode_frame(enc, hold))
    assert (msg.standard_mode, msg.intended_custom_mode) == (sm.STANDARD_NON_STANDARD, 0)
    msg = _dev_parse(sm.monitor_frame(enc, 258))
    assert msg.get_type() == "AVAILABLE_MODES_MONITOR" and msg.seq == 2


def test_pymavlink_frames_parse_here_including_trimmed_and_signed():
    mav = development.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = mav.available_modes_encode(8, 3, 0, sm.custom_mode(4, 3), sm.PROPERTY_ADVANCED, b"Hold").pack(mav)
    assert sm.parse_frame(frame) == sm.AvailableMode(8, 3, 0, sm.custom_mode(4, 3), sm.PROPERTY_ADVANCED, "Hold")
    # trailing zeros trimmed by the sender: CURRENT_MODE of MANUAL with standard_mode 0 ends in zero bytes
    frame = mav.current_mode_encode(0, sm.custom_mode(1), 0).pack(mav)
    assert frame[1] < sm.SPECS[sm.CURRENT_MODE_ID].struct.size
    assert sm.parse_frame(frame) == sm.CurrentMode(0, sm.custom_mode(1), 0)
    signer = development.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signer.signing.timestamp = 1
    frame = signer.available_modes_monitor_encode(7).pack(signer)
    assert frame[2] & 1  # signed
    assert sm.parse_frame(frame) == sm.AvailableModesMonitor(7)


def test_raw_message_is_byte_identical_to_the_fast_frame():
    """The GCS link packs RawMessage itself; its payload must be the same bytes as the codec's fast path."""
    msg = sm.available_modes_message(sm.PX4_MODES, 2)
    assert isinstance(msg, RawMessage) and msg.msgid == sm.AVAILABLE_MODES_ID
    assert msg.crc_extra == development.MAVLink_available_modes_message.crc_extra
    frame = sm.available_modes_frame(FrameEncoder(1, 1), sm.PX4_MODES, 2)
    assert msg.payload.rstrip(b"\x00") == frame[10:10 + frame[1]]
    cur = sm.current_mode_message(sm.custom_mode(6))
    assert cur.get_type() == "CURRENT_MODE"
    # the Zenoh bridge's MAVLink mirror publishes every sent message: a raw one must convert like the others
    payload = schema.mavlink(1.5, msg)
    schema.validate(payload, "mavlink/AVAILABLE_MODES")
    assert payload["fields"]["mode_index"] == 2 and payload["fields"]["mode_name"] == ""
    assert schema.mavlink(1.5, cur)["fields"] == {"custom_mode": sm.custom_mode(6), "intended_custom_mode": 0,
                                                    "standard_mode": 0}
    assert sm.parse_frame(sm.current_mode_frame(FrameEncoder(1, 1), sm.custom_mode(6))).standard_mode == 0


def test_gcs_link_sends_them_over_udp_and_pymavlink_reads_them():
    """The real send path: GcsLink.pack() of the RawMessages, one UDP datagram each, pymavlink's parser at the end."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    params = dataclasses.replace(GcsParams(), listen_host="127.0.0.1", listen_port=0,
                                 outputs=(f"127.0.0.1:{rx.getsockname()[1]}",))
    link = GcsLink(params, log=lambda _text: None)
    try:
        for index in range(1, len(sm.PX4_MODES) + 1):
            link.send(sm.available_modes_message(sm.PX4_MODES, index))
        link.send(sm.current_mode_message(sm.custom_mode(4, 4), sm.custom_mode(4, 4)))
        got = [_dev_parse(rx.recvfrom(4096)[0]) for _ in range(len(sm.PX4_MODES) + 1)]
    finally:
        link.close()
        rx.close()
    assert [m.mode_index for m in got[:-1]] == list(range(1, len(sm.PX4_MODES) + 1))
    assert [m.custom_mode for m in got[:-1]] == [m.custom_mode for m in sm.PX4_MODES]
    assert len({m.get_seq() for m in got}) == len(got)  # the link's own sequence numbers
    assert got[-1].get_type() == "CURRENT_MODE" and got[-1].standard_mode == sm.STANDARD_MISSION


@pytest.mark.parametrize("bad, why", [
    (b"", "not a MAVLink 2 frame"),
    (b"\xfe" + bytes(20), "not a MAVLink 2 frame"),
])
def test_parse_frame_refuses_garbage(bad, why):
    with pytest.raises(ValueError, match=why):
        sm.parse_frame(bad)


def test_parse_frame_refuses_truncated_other_id_and_bad_crc():
    enc = FrameEncoder(1, 1)
    frame = sm.available_modes_frame(enc, sm.PX4_MODES, 1)
    with pytest.raises(ValueError, match="truncated"):
        sm.parse_frame(frame[:-3])
    corrupt = bytearray(frame)
    corrupt[12] ^= 0xFF
    with pytest.raises(ValueError, match="bad CRC"):
        sm.parse_frame(bytes(corrupt))
    hb = common.MAVLink(None).heartbeat_encode(2, 12, 1, 0, 3).pack(common.MAVLink(None))
    with pytest.raises(ValueError, match="message id 0"):
        sm.parse_frame(hb)


def test_table_follows_px4_semantics():
    by_name = {m.name: m for m in sm.PX4_MODES}
    assert by_name["Hold"].custom_mode == 0x03040000 and by_name["Return"].custom_mode == 0x05040000
    assert by_name["Orbit"].custom_mode == 0x01030000  # POSCTL main mode, POSCTL_ORBIT sub mode
    assert by_name["Offboard"].custom_mode == 0x00060000
    # PX4 ui.hpp isAdvanced(): everything but Position (and Altitude) is advanced
    assert [m.name for m in sm.PX4_MODES if not m.properties & sm.PROPERTY_ADVANCED] == ["Position"]
    assert not by_name["Orbit"].user_selectable


@pytest.mark.parametrize("param1, expected", [
    (sm.STANDARD_SAFE_RECOVERY, "Return"), (sm.STANDARD_MISSION, "Mission"), (sm.STANDARD_LAND, "Land"),
    (sm.STANDARD_TAKEOFF, "Takeoff"), (sm.STANDARD_POSITION_HOLD, "Position"),
    (sm.STANDARD_ORBIT, None),  # entered by DO_ORBIT only
    (sm.STANDARD_CRUISE, None), (sm.STANDARD_ALTITUDE_HOLD, None), (sm.STANDARD_NON_STANDARD, None),
    (7.5, None), (math.nan, None), (math.inf, None), (-1, None), (200, None),
])
def test_do_set_standard_mode_param1(param1, expected):
    mode = sm.mode_for_standard(param1)
    assert (mode.name if mode else None) == expected


@pytest.mark.parametrize("param2, expected", [
    (0, [1, 2, 3]), (0.0, [1, 2, 3]), (math.nan, [1, 2, 3]), (1, [1]), (3.0, [3]),
    (4, None), (-1, None), (1.5, None), (math.inf, None),
])
def test_request_message_param2(param2, expected):
    assert sm.requested_indices(param2, 3) == expected


def test_check_table_names_the_problem():
    ok = sm.ModeInfo("Hold", sm.custom_mode(4, 3))
    with pytest.raises(ValueError, match="unique"):
        sm.check_table([ok, ok])
    with pytest.raises(ValueError, match="one mode only"):
        sm.check_table([sm.ModeInfo("A", 1, sm.STANDARD_LAND), sm.ModeInfo("B", 2, sm.STANDARD_LAND)])
    with pytest.raises(ValueError, match="ASCII"):
        sm.check_table([sm.ModeInfo("x" * sm.MODE_NAME_LEN, 1)])
    with pytest.raises(ValueError, match="1..255"):
        sm.check_table([])
    with pytest.raises(ValueError, match="mode_index"):
        sm.available_modes_payload([ok], 2)
