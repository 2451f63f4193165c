"""The validated mission model: items, the commands and frames we fly, and their validation.

Pure and pymavlink-independent (the ground tools' plan files share it). The numbers are MAVLink's
(MAV_CMD, MAV_FRAME, MAV_MISSION_RESULT); positions are degrees / metres, NaN where a position is not
given ("here"). A :class:`Mission` is immutable: a new upload replaces it whole, only once valid.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import Iterable, Sequence

NAN = float("nan")


class MavCmd(IntEnum):
    """The mission items this autopilot flies (MAV_CMD values)."""

    NAV_WAYPOINT = 16  # p1 hold [s], p2 acceptance radius [m], p3 pass radius, p4 yaw [deg] (NaN: keep)
    NAV_LOITER_TIME = 19  # p1 time [s]
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21  # p4 yaw [deg]; position optional (NaN: land here)
    NAV_TAKEOFF = 22  # p4 yaw [deg]; z = takeoff altitude
    NAV_DELAY = 93  # p1 delay [s]
    DO_CHANGE_SPEED = 178  # p1 speed type (0 air, 1 ground, 2 climb, 3 descent), p2 speed [m/s] (-1 keep, -2 default)


class MavFrame(IntEnum):
    GLOBAL = 0  # AMSL altitude (float positions; alias of GLOBAL_INT here)
    MISSION = 2  # no position: params 5-7 are not coordinates
    GLOBAL_RELATIVE_ALT = 3  # altitude above home (alias of GLOBAL_RELATIVE_ALT_INT here)
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6


GLOBAL_FRAMES = frozenset({MavFrame.GLOBAL, MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_INT,
                           MavFrame.GLOBAL_RELATIVE_ALT_INT})
RELATIVE_FRAMES = frozenset({MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT})


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class MissionState(IntEnum):
    """MISSION_STATE (MISSION_CURRENT.mission_state)."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


@dataclass(frozen=True)
class MissionItem:
    """One mission item. ``x_lat``/``y_lon`` in degrees and ``z_alt`` in metres for global frames
    (NaN: not given); for MAV_FRAME_MISSION they are the raw params 5-7."""

    command: int
    frame: int = MavFrame.GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x_lat: float = NAN
    y_lon: float = NAN
    z_alt: float = NAN
    seq: int = 0
    autocontinue: bool = True
    #: the upload's ``current`` flag (a QGC WPL 110 file's line 0, its home, has it set); not part of equality
    current: bool = field(default=False, compare=False)

    @property
    def params(self) -> tuple[float, float, float, float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4, self.x_lat, self.y_lon, self.z_alt)

    @property
    def has_position(self) -> bool:
        """True for a global frame with a latitude and longitude given."""
        return self.frame in GLOBAL_FRAMES and math.isfinite(self.x_lat) and math.isfinite(self.y_lon)

    @property
    def altitude_is_relative(self) -> bool:
        """z_alt is above home (GLOBAL_RELATIVE_ALT*), else AMSL."""
        return self.frame in RELATIVE_FRAMES


@dataclass(frozen=True)
class _Rule:
    position: str  # "required" | "optional" | "none"
    altitude: str  # "required" | "optional" | "any"


def _nonneg(v: float) -> bool:
    return math.isfinite(v) and v >= 0.0


def _yaw(v: float) -> bool:
    return math.isnan(v) or math.isfinite(v)


def _any(v: float) -> bool:
    return not math.isinf(v)


def _speed_type(v: float) -> bool:
    return v in (0.0, 1.0, 2.0, 3.0)


def _speed(v: float) -> bool:
    return v in (-1.0, -2.0) or (math.isfinite(v) and 0.0 < v <= 100.0)


_RULES: dict[int, tuple[_Rule, tuple]] = {
    # command: (rule, (check of param1, param2, param3, param4))
    MavCmd.NAV_WAYPOINT: (_Rule("required", "required"), (_nonneg, _nonneg, _any, _yaw)),
    MavCmd.NAV_LOITER_TIME: (_Rule("optional", "optional"), (_nonneg, _any, _any, _any)),
    MavCmd.NAV_RETURN_TO_LAUNCH: (_Rule("none", "any"), (_any, _any, _any, _any)),
    MavCmd.NAV_LAND: (_Rule("optional", "any"), (_any, _any, _any, _yaw)),
    MavCmd.NAV_TAKEOFF: (_Rule("optional", "required"), (_any, _any, _any, _yaw)),
    MavCmd.NAV_DELAY: (_Rule("none", "any"), (_nonneg, _any, _any, _any)),  # -1 (time of day): unsupported
    MavCmd.DO_CHANGE_SPEED: (_Rule("none", "any"), (_speed_type, _speed, _any, _any)),
}

SUPPORTED_COMMANDS = frozenset(_RULES)
SUPPORTED_FRAMES = GLOBAL_FRAMES | {MavFrame.MISSION}
MAX_ALTITUDE_M = 100_000.0


def _unset(lat: float, lon: float) -> bool:
    """No position given: NaN, or both exactly 0 (how MAVLink clients leave "here" in int fields)."""
    return math.isnan(lat) or math.isnan(lon) or (lat == 0.0 and lon == 0.0)


def validate_item(item: MissionItem) -> MissionResult:
    """ACCEPTED, or the MAV_MISSION_RESULT naming what is wrong with one item."""
    entry = _RULES.get(item.command)
    if entry is None:
        return MissionResult.UNSUPPORTED
    rule, checks = entry
    if item.frame not in SUPPORTED_FRAMES or (rule.position == "required" and item.frame == MavFrame.MISSION):
        return MissionResult.UNSUPPORTED_FRAME
    for i, (check, value) in enumerate(zip(checks, item.params[:4])):
        if not check(value):
            return MissionResult(MissionResult.INVALID_PARAM1 + i)
    if item.frame in GLOBAL_FRAMES and rule.position != "none":
        lat, lon, alt = item.x_lat, item.y_lon, item.z_alt
        if not (rule.position == "optional" and _unset(lat, lon)):
            if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
                return MissionResult.INVALID_PARAM5_X
            if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
                return MissionResult.INVALID_PARAM6_Y
        alt_ok = math.isfinite(alt) and abs(alt) <= MAX_ALTITUDE_M
        if (rule.altitude == "required" and not alt_ok) or (rule.altitude != "required" and not
                                                              (alt_ok or math.isnan(alt))):
            return MissionResult.INVALID_PARAM7
    return MissionResult.ACCEPTED


def validate_mission(items: Sequence[MissionItem], max_items: int) -> tuple[MissionResult, int | None]:
    """(ACCEPTED, None) or (result, index of the first bad item; None for the count)."""
    if len(items) > max_items:
        return MissionResult.NO_SPACE, None
    for i, item in enumerate(items):
        if item.seq != i:
            return MissionResult.INVALID_SEQUENCE, i
        result = validate_item(item)
        if result != MissionResult.ACCEPTED:
            return result, i
    return MissionResult.ACCEPTED, None


@dataclass(frozen=True)
class Mission:
    """An accepted mission (possibly empty). ``opaque_id`` identifies its content (0: empty)."""

    items: tuple[MissionItem, ...] = ()

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self):
        return iter(self.items)

    @property
    def opaque_id(self) -> int:
        if not self.items:
            return 0
        crc = 0
        for it in self.items:
            crc = zlib.crc32(struct.pack("<HHB7dB", it.seq, it.command, it.frame, *it.params, it.autocontinue), crc)
        return crc or 1

    @classmethod
    def from_items(cls, items: Iterable[MissionItem], max_items: int = 1000) -> "Mission":
        """Renumber ``items`` 0.. and validate; raises ValueError naming the item and the result."""
        numbered = tuple(_renumbered(items))
        result, index = validate_mission(numbered, max_items)
        if result != MissionResult.ACCEPTED:
            where = f"item {index}" if index is not None else f"{len(numbered)} items"
            raise ValueError(f"mission {where}: {result.name}")
        return cls(numbered)


def _renumbered(items: Iterable[MissionItem]):
    for i, it in enumerate(items):
        yield it if it.seq == i else replace(it, seq=i)


class MissionExecutor:
    """The one owner of the vehicle's plans: the accepted mission and how far it has been flown, and the
    accepted geofence (:attr:`fence`, mission_type 1) and rally points (:attr:`rally`, mission_type 2).

    The MAVLink mission service hands it validated plans (:meth:`replace`, or a new :attr:`fence` /
    :attr:`rally`) and reads them back for downloads and MISSION_CURRENT; the Mission mode
    (:mod:`autopilot.vehicle.navigator.mission`) flies the mission, advancing :attr:`current` and queueing
    MISSION_ITEM_REACHED seqs in :attr:`reached`; the commander checks the fence and Return reads the rally
    points. :attr:`version` counts mission replacements, so a flying Mission mode sees a new upload at its next
    tick. All three survive a vehicle rebuilt after a physics reset.
    """

    def __init__(self, mission: Mission | None = None):
        from autopilot.vehicle.geofence import FencePlan  # (they build on this module's items)
        from autopilot.vehicle.rally import RallyPlan

        self.fence = FencePlan()
        self.rally = RallyPlan()
        self.mission = mission or Mission()
        self.version = 0
        self.current = 0  # index (= seq) of the item being flown or to fly next
        self.last = -1  # last index to fly (MISSION_START's last_item); -1: to the end
        self.state = MissionState.NOT_STARTED if self.mission else MissionState.NO_MISSION
        self.reached: list[int] = []

    def __len__(self) -> int:
        return len(self.mission)

    @property
    def items(self) -> tuple[MissionItem, ...]:
        return self.mission.items

    def replace(self, mission: Mission) -> None:
        """An accepted upload (or a clear): fly it from item 0; the old one is gone."""
        self.mission = mission
        self.version += 1
        self.rewind()

    def rewind(self) -> None:
        """Back to item 0, not started (a new mission, or a new vehicle after a physics reset)."""
        self.current, self.last = 0, -1
        self.state = MissionState.NOT_STARTED if self.mission else MissionState.NO_MISSION
        self.reached.clear()

    def last_index(self) -> int:
        n = len(self.mission)
        return self.last if 0 <= self.last < n else n - 1

    def set_current(self, seq) -> bool:
        """Continue at ``seq`` (DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT); False if there is no such item."""
        index = whole_number(seq)
        if index is None or not 0 <= index < len(self.mission):
            return False
        self.current = index
        if self.state is MissionState.COMPLETE:
            self.state = MissionState.NOT_STARTED
        return True

    def select(self, first, last) -> bool:
        """MISSION_START(first, last): fly items first..last (last < first or out of range: to the end)."""
        n = len(self.mission)
        first_i, last_i = whole_number(first), whole_number(last)
        if n == 0 or first_i is None or not 0 <= first_i < n:
            return False
        self.current = first_i
        self.last = last_i if last_i is not None and first_i <= last_i < n else -1
        return True

    def pause(self) -> None:
        if self.state is MissionState.ACTIVE:
            self.state = MissionState.PAUSED

    def item_reached(self, index: int) -> None:
        self.reached.append(self.mission.items[index].seq)
        del self.reached[:-64]  # bounded between two drains

    def drain_reached(self) -> list[int]:
        out, self.reached = self.reached, []
        return out


def whole_number(value) -> int | None:
    """A whole number given as a float (MAVLink command parameters), or None."""
    try:
        f = float(value)
    except (TypeError, ValueError):
        return None
    return int(f) if math.isfinite(f) and f == int(f) else None


__all__ = ["MavCmd", "MavFrame", "MissionResult", "MissionState", "MissionItem", "Mission", "MissionExecutor", "whole_number",
           "validate_item",
           "validate_mission", "SUPPORTED_COMMANDS", "SUPPORTED_FRAMES", "GLOBAL_FRAMES", "RELATIVE_FRAMES"]
