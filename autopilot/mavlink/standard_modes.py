"""MAVLink standard-modes protocol: AVAILABLE_MODES, CURRENT_MODE, AVAILABLE_MODES_MONITOR, DO_SET_STANDARD_MODE.

The protocol (mavlink.io ``services/standard_modes``) lets a ground station list the vehicle's modes and name them
without knowing the flight stack: ``MAV_CMD_REQUEST_MESSAGE(param1=435, param2=0)`` asks for one AVAILABLE_MODES per
mode (param2 = N: only the mode with ``mode_index`` N, counted from 1), CURRENT_MODE reports the mode in use (on change
and at ~0.5 Hz), AVAILABLE_MODES_MONITOR is only sent once the set of modes has changed at run time (never here: the
set is fixed), and ``MAV_CMD_DO_SET_STANDARD_MODE`` (262) selects a mode by its MAV_STANDARD_MODE in param1 (an
unsupported one is answered MAV_RESULT_FAILED). docs/px4-interface.md §6 has the sources.

pymavlink's *common* dialect (2.4.50) has the enums and command 262 but not the three messages (they are in its
*development* dialect; upstream MAVLink has moved them to common with the same fields, so the same CRC_EXTRA), and
``sitl_common.mavlink_wire`` only knows common ids. This module therefore builds the wire layouts itself, from the
field lists below, and checks them against pymavlink's development dialect when that is importable:

- :func:`available_modes_payload` / :func:`current_mode_payload` — wire tuples for ``FrameEncoder.frame``;
- :func:`available_modes_frame` / :func:`current_mode_frame` — whole frames (fast path of the codec);
- :func:`available_modes_message` / :func:`current_mode_message` — :class:`DecodedRawMessage` objects: a
  ``RawMessage`` (what the GCS link's ``pack()`` sends for ids outside the common dialect, as PROTOCOL_VERSION)
  with a ``to_dict()``, so the Zenoh bridge's MAVLink mirror does not choke on it as it does on PROTOCOL_VERSION;
- :func:`parse_frame` — a CRC-checked frame of one of these three ids → :class:`AvailableMode` / :class:`CurrentMode`
  / :class:`AvailableModesMonitor` (for ground-station tools and tests; ValueError names what is wrong).

Mode semantics are PX4's (``src/lib/modes/standard_modes.hpp``, ``src/lib/modes/ui.hpp``,
``src/modules/mavlink/streams/AVAILABLE_MODES.hpp``): a mode that is also a standard mode carries no name; PX4 marks
every mode except Position and Altitude as MAV_MODE_PROPERTY_ADVANCED; a mode the user cannot select is
MAV_MODE_PROPERTY_NOT_USER_SELECTABLE. :data:`PX4_MODES` is the table of the modes issue 10 offers, ordered by PX4's
nav_state number as PX4 enumerates them.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Iterable, Sequence

from autopilot.mavlink.telemetry import RawMessage
from sitl_common.mavlink_wire import HEADER_V2, IFLAG_SIGNED, MAGIC_V2, SIGNATURE_LEN, FrameEncoder, crc_x25

# --------------------------------------------------------------------------------------------- the messages
AVAILABLE_MODES_ID = 435
CURRENT_MODE_ID = 436
AVAILABLE_MODES_MONITOR_ID = 437
MAV_CMD_DO_SET_STANDARD_MODE = 262  #: pymavlink common has it: mavlink.MAV_CMD_DO_SET_STANDARD_MODE

# MAV_STANDARD_MODE (common.xml; pymavlink common has the enum).
STANDARD_NON_STANDARD = 0
STANDARD_POSITION_HOLD = 1
STANDARD_ORBIT = 2
STANDARD_CRUISE = 3
STANDARD_ALTITUDE_HOLD = 4
STANDARD_SAFE_RECOVERY = 5
STANDARD_MISSION = 6
STANDARD_LAND = 7
STANDARD_TAKEOFF = 8

# MAV_MODE_PROPERTY (bitmask; not in pymavlink 2.4.50's common).
PROPERTY_ADVANCED = 1
PROPERTY_NOT_USER_SELECTABLE = 2

MODE_NAME_LEN = 35  #: AVAILABLE_MODES.mode_name is char[35], NUL-terminated


@dataclass(frozen=True)
class _Spec:
    """A message as the XML declares it: fields in declaration order as (MAVLink type, name, array length)."""

    name: str
    msgid: int
    fields: tuple[tuple[str, str, int], ...]

    @property
    def wire_fields(self) -> tuple[tuple[str, str, int], ...]:
        """Fields in wire order: by element size, largest first, stable (MAVLink 2 serialisation; no extensions)."""
        return tuple(sorted(self.fields, key=lambda f: -_SIZE[f[0]]))

    @property
    def crc_extra(self) -> int:
        """CRC_EXTRA: low byte xor high byte of the X.25 CRC of ``NAME `` and ``type name `` (+ array length)."""
        data = bytearray(self.name.encode() + b" ")
        for ftype, fname, length in self.wire_fields:
            data += ftype.encode() + b" " + fname.encode() + b" "
            if length:
                data.append(length)
        crc = crc_x25(bytes(data[:-1]), data[-1])  # the X.25 CRC of all the bytes
        return (crc & 0xFF) ^ (crc >> 8)

    @property
    def struct(self) -> struct.Struct:
        return struct.Struct("<" + "".join(f"{length}s" if ftype == "char" else _FMT[ftype]
                                           for ftype, _, length in self.wire_fields))


_SIZE = {"uint8_t": 1, "char": 1, "uint16_t": 2, "uint32_t": 4}
_FMT = {"uint8_t": "B", "uint16_t": "H", "uint32_t": "I"}

AVAILABLE_MODES = _Spec("AVAILABLE_MODES", AVAILABLE_MODES_ID, (
    ("uint8_t", "number_modes", 0), ("uint8_t", "mode_index", 0), ("uint8_t", "standard_mode", 0),
    ("uint32_t", "custom_mode", 0), ("uint32_t", "properties", 0), ("char", "mode_name", MODE_NAME_LEN)))
CURRENT_MODE = _Spec("CURRENT_MODE", CURRENT_MODE_ID, (
    ("uint8_t", "standard_mode", 0), ("uint32_t", "custom_mode", 0), ("uint32_t", "intended_custom_mode", 0)))
AVAILABLE_MODES_MONITOR = _Spec("AVAILABLE_MODES_MONITOR", AVAILABLE_MODES_MONITOR_ID, (("uint8_t", "seq", 0),))
SPECS = {s.msgid: s for s in (AVAILABLE_MODES, CURRENT_MODE, AVAILABLE_MODES_MONITOR)}

_AVAILABLE = AVAILABLE_MODES.struct  # <IIBBB35s: custom_mode, properties, number_modes, mode_index, standard_mode, name
_CURRENT = CURRENT_MODE.struct  # <IIB: custom_mode, intended_custom_mode, standard_mode
_MONITOR = AVAILABLE_MODES_MONITOR.struct


class _RawLayout:
    """Duck-types ``sitl_common.mavlink_wire.Layout`` for ``FrameEncoder.frame`` (msgid, struct, CRC_EXTRA)."""

    __slots__ = ("name", "msgid", "struct", "size", "crc_extra", "crc_extra_byte")

    def __init__(self, spec: _Spec) -> None:
        self.name, self.msgid, self.struct = spec.name, spec.msgid, spec.struct
        self.size = self.struct.size
        self.crc_extra = spec.crc_extra
        self.crc_extra_byte = bytes((self.crc_extra,))


LAYOUTS = {msgid: _RawLayout(spec) for msgid, spec in SPECS.items()}


# ------------------------------------------------------------------------------------------------ the modes
def custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """PX4 ``custom_mode``: main mode in byte 2, sub mode in byte 3 (``px4_custom_mode.h``)."""
    return (int(main_mode) & 0xFF) << 16 | (int(sub_mode) & 0xFF) << 24


@dataclass(frozen=True)
class ModeInfo:
    """One entry of the mode table: what AVAILABLE_MODES says about a mode."""

    name: str  # PX4's nav_state name (ui.hpp nav_state_names); sent only for non-standard modes
    custom_mode: int
    standard_mode: int = STANDARD_NON_STANDARD
    properties: int = 0

    @property
    def user_selectable(self) -> bool:
        return not self.properties & PROPERTY_NOT_USER_SELECTABLE


#: The modes issue 10 offers, in PX4's enumeration order (nav_state 2, 3, 4, 5, 14, 17, 18, 21). Orbit is entered by
#: MAV_CMD_DO_ORBIT, not by mode selection (QGC lists it as not settable), hence NOT_USER_SELECTABLE here.
PX4_MODES: tuple[ModeInfo, ...] = (
    ModeInfo("Position", custom_mode(3), STANDARD_POSITION_HOLD),
    ModeInfo("Mission", custom_mode(4, 4), STANDARD_MISSION, PROPERTY_ADVANCED),
    ModeInfo("Hold", custom_mode(4, 3), STANDARD_NON_STANDARD, PROPERTY_ADVANCED),
    ModeInfo("Return", custom_mode(4, 5), STANDARD_SAFE_RECOVERY, PROPERTY_ADVANCED),
    ModeInfo("Offboard", custom_mode(6), STANDARD_NON_STANDARD, PROPERTY_ADVANCED),
    ModeInfo("Takeoff", custom_mode(4, 2), STANDARD_TAKEOFF, PROPERTY_ADVANCED),
    ModeInfo("Land", custom_mode(4, 6), STANDARD_LAND, PROPERTY_ADVANCED),
    ModeInfo("Orbit", custom_mode(3, 1), STANDARD_ORBIT, PROPERTY_ADVANCED | PROPERTY_NOT_USER_SELECTABLE),
)


def check_table(modes: Sequence[ModeInfo]) -> None:
    """ValueError unless the table can be sent: 1..255 modes, unique custom modes and standard modes, ASCII names
    that fit ``mode_name``."""
    if not 0 < len(modes) <= 255:
        raise ValueError(f"modes: expected 1..255 modes (got {len(modes)})")
    customs = [m.custom_mode for m in modes]
    if len(set(customs)) != len(customs):
        raise ValueError("modes: custom_mode values must be unique")
    standards = [m.standard_mode for m in modes if m.standard_mode != STANDARD_NON_STANDARD]
    if len(set(standards)) != len(standards):
        raise ValueError("modes: a standard mode may be reported by one mode only")
    for m in modes:
        if not (m.name.isascii() and 0 < len(m.name) < MODE_NAME_LEN):
            raise ValueError(f"modes: name {m.name!r} must be 1..{MODE_NAME_LEN - 1} ASCII characters")
        if not 0 <= m.standard_mode <= 255 or not 0 <= m.custom_mode <= 0xFFFFFFFF:
            raise ValueError(f"modes: {m.name}: standard_mode/custom_mode out of range")


check_table(PX4_MODES)


def mode_for_standard(standard_mode: float, modes: Sequence[ModeInfo] = PX4_MODES) -> ModeInfo | None:
    """The mode DO_SET_STANDARD_MODE's param1 asks for, or None (→ MAV_RESULT_FAILED): unknown, NON_STANDARD,
    not an integer, or a mode the user cannot select."""
    if not (isinstance(standard_mode, (int, float)) and math.isfinite(standard_mode)
            and standard_mode == int(standard_mode)) or int(standard_mode) == STANDARD_NON_STANDARD:
        return None
    for m in modes:
        if m.standard_mode == int(standard_mode):
            return m if m.user_selectable else None
    return None


def mode_for_custom(custom: int, modes: Sequence[ModeInfo] = PX4_MODES) -> ModeInfo | None:
    for m in modes:
        if m.custom_mode == int(custom):
            return m
    return None


def requested_indices(param2: float, count: int) -> list[int] | None:
    """The ``mode_index`` values (1-based) MAV_CMD_REQUEST_MESSAGE(435, param2) asks for: 0 (or NaN) → all; 1..count →
    that one; anything else → None (→ MAV_RESULT_DENIED)."""
    if isinstance(param2, float) and math.isnan(param2):
        return list(range(1, count + 1))
    if not (math.isfinite(param2) and param2 == int(param2)):
        return None
    index = int(param2)
    if index == 0:
        return list(range(1, count + 1))
    return [index] if 1 <= index <= count else None


# --------------------------------------------------------------------------------------------- wire values
def _name_bytes(mode: ModeInfo, names_for_standard: bool) -> bytes:
    if mode.standard_mode != STANDARD_NON_STANDARD and not names_for_standard:
        return b""
    return mode.name.encode("ascii")


def available_modes_payload(modes: Sequence[ModeInfo], index: int, *, selectable: Iterable[int] | None = None,
                            names_for_standard: bool = False) -> tuple:
    """AVAILABLE_MODES wire tuple for ``modes[index - 1]`` (``index`` 1-based, as ``mode_index``).

    ``selectable``: custom modes the user can select now (None: the table's own properties); a mode outside it is
    sent NOT_USER_SELECTABLE, as PX4 does from ``can_set_nav_states_mask``. Standard modes carry no name unless
    ``names_for_standard`` (the spec: "should be omitted for standard modes")."""
    if not 1 <= index <= len(modes):
        raise ValueError(f"mode_index: expected 1..{len(modes)} (got {index})")
    mode = modes[index - 1]
    props = mode.properties
    if selectable is not None and mode.custom_mode not in set(selectable):
        props |= PROPERTY_NOT_USER_SELECTABLE
    return (mode.custom_mode, props, len(modes), index, mode.standard_mode, _name_bytes(mode, names_for_standard))


def current_mode_payload(custom: int, intended_custom: int = 0, modes: Sequence[ModeInfo] = PX4_MODES) -> tuple:
    """CURRENT_MODE wire tuple: ``custom`` the mode flown now, ``intended_custom`` the one last commanded by the user
    (differs after a refused change or a failsafe; 0 = unknown). The standard mode is the table's for ``custom``."""
    mode = mode_for_custom(custom, modes)
    return (int(custom) & 0xFFFFFFFF, int(intended_custom) & 0xFFFFFFFF,
            mode.standard_mode if mode is not None else STANDARD_NON_STANDARD)


def available_modes_frame(enc: FrameEncoder, modes: Sequence[ModeInfo], index: int, **kwargs) -> bytes:
    return enc.frame(LAYOUTS[AVAILABLE_MODES_ID], *available_modes_payload(modes, index, **kwargs))


def current_mode_frame(enc: FrameEncoder, custom: int, intended_custom: int = 0,
                       modes: Sequence[ModeInfo] = PX4_MODES) -> bytes:
    return enc.frame(LAYOUTS[CURRENT_MODE_ID], *current_mode_payload(custom, intended_custom, modes))


def monitor_frame(enc: FrameEncoder, seq: int) -> bytes:
    return enc.frame(LAYOUTS[AVAILABLE_MODES_MONITOR_ID], int(seq) & 0xFF)


class DecodedRawMessage(RawMessage):
    """A ``RawMessage`` (what the GCS link's ``pack()`` sends for ids outside the common dialect) that also has
    ``to_dict()``, so the Zenoh bridge's MAVLink mirror (``schema.mavlink``) publishes it like any other message."""

    def __init__(self, spec: _Spec, values: tuple):
        super().__init__(spec.name, spec.msgid, LAYOUTS[spec.msgid].crc_extra, spec.struct.pack(*values))
        self._fields = {name: (v.rstrip(b"\x00").decode("ascii", "replace") if isinstance(v, bytes) else v)
                        for (_, name, _), v in zip(spec.wire_fields, values)}

    def to_dict(self) -> dict:
        return {"mavpackettype": self.name, **self._fields}


def available_modes_message(modes: Sequence[ModeInfo], index: int, **kwargs):
    """AVAILABLE_MODES as a :class:`DecodedRawMessage` for the GCS link."""
    return DecodedRawMessage(AVAILABLE_MODES, available_modes_payload(modes, index, **kwargs))


def current_mode_message(custom: int, intended_custom: int = 0, modes: Sequence[ModeInfo] = PX4_MODES):
    return DecodedRawMessage(CURRENT_MODE, current_mode_payload(custom, intended_custom, modes))


# ---------------------------------------------------------------------------------------------------- parsing
@dataclass(frozen=True)
class AvailableMode:
    number_modes: int
    mode_index: int
    standard_mode: int
    custom_mode: int
    properties: int
    mode_name: str


@dataclass(frozen=True)
class CurrentMode:
    standard_mode: int
    custom_mode: int
    intended_custom_mode: int


@dataclass(frozen=True)
class AvailableModesMonitor:
    seq: int


def parse_frame(frame: bytes) -> AvailableMode | CurrentMode | AvailableModesMonitor:
    """One MAVLink 2 frame (signed or not) of AVAILABLE_MODES, CURRENT_MODE or AVAILABLE_MODES_MONITOR → its fields.

    Trailing zero bytes trimmed by the sender are restored; extension bytes beyond the known fields are ignored.
    ValueError (one line, naming the problem) for anything else: not MAVLink 2, truncated, another id, bad CRC."""
    if len(frame) < HEADER_V2 + 2 or frame[0] != MAGIC_V2:
        raise ValueError(f"not a MAVLink 2 frame ({len(frame)} bytes)")
    plen, incompat = frame[1], frame[2]
    total = HEADER_V2 + plen + 2 + (SIGNATURE_LEN if incompat & IFLAG_SIGNED else 0)
    if len(frame) < total:
        raise ValueError(f"truncated frame: header says {total} bytes, got {len(frame)}")
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    lay = LAYOUTS.get(msgid)
    if lay is None:
        raise ValueError(f"message id {msgid} is not a standard-modes message")
    crc_at = HEADER_V2 + plen
    if frame[crc_at] | frame[crc_at + 1] << 8 != crc_x25(frame[1:crc_at], lay.crc_extra_byte):
        raise ValueError(f"bad CRC in {lay.name}")
    payload = frame[HEADER_V2:crc_at][:lay.size].ljust(lay.size, b"\x00")
    values = lay.struct.unpack(payload)
    if msgid == AVAILABLE_MODES_ID:
        custom, props, number, index, standard, name = values
        return AvailableMode(number, index, standard, custom, props,
                             name.split(b"\x00", 1)[0].decode("ascii", errors="replace"))
    if msgid == CURRENT_MODE_ID:
        custom, intended, standard = values
        return CurrentMode(standard, custom, intended)
    return AvailableModesMonitor(values[0])


__all__ = ["AVAILABLE_MODES_ID", "CURRENT_MODE_ID", "AVAILABLE_MODES_MONITOR_ID", "MAV_CMD_DO_SET_STANDARD_MODE",
           "PROPERTY_ADVANCED", "PROPERTY_NOT_USER_SELECTABLE", "MODE_NAME_LEN", "SPECS", "LAYOUTS", "ModeInfo",
           "PX4_MODES", "custom_mode", "check_table", "mode_for_standard", "mode_for_custom", "requested_indices",
           "available_modes_payload", "current_mode_payload", "available_modes_frame", "current_mode_frame",
           "monitor_frame", "DecodedRawMessage", "available_modes_message", "current_mode_message", "AvailableMode", "CurrentMode",
           "AvailableModesMonitor", "parse_frame"]
