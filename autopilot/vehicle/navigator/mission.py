"""Mission (AUTO.MISSION): fly the items of the :class:`~autopilot.vehicle.mission.MissionExecutor` in order.

Armed on the ground it takes off first: the mission's own NAV_TAKEOFF item, or (as PX4 with MIS_TAKEOFF_ALT)
a climb to the takeoff altitude before the first position item. Each position item is a straight leg
(GOTO), then its hold time (HOLDING); MISSION_ITEM_REACHED goes out once an item is complete, as PX4 (after its
hold). DO_CHANGE_SPEED completes at once; NAV_RETURN_TO_LAUNCH ends the mission in Return (without a
MISSION_ITEM_REACHED, as MAVSDK expects); NAV_LAND lands (reached at touchdown). After the last item: Hold.
A new upload while flying restarts at item 0; a cleared mission holds.

Item 0 as a planned home (MAVProxy's ``wp load`` of a QGC WPL 110 file uploads the file's line 0, ArduPilot's home
slot): a NAV_WAYPOINT in MAV_FRAME_GLOBAL with ``current`` set, within the acceptance radius (NAV_ACC_RAD) of
home and 1 m of home's altitude AMSL, is not flown — the mission starts at item 1 (docs/px4-interface.md §9).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from autopilot.guidance.geo import geodetic_to_ned
from autopilot.vehicle.mission import GLOBAL_FRAMES, MavCmd, MavFrame, MissionItem, MissionState
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import INFO, LANDING, TAKING_OFF, WARNING, Navigator, NavigatorMode
from autopilot.vehicle.navigator.landing import Landing
from autopilot.vehicle.types import Output

#: Mission positions farther than this from home are skipped (a typo, not a destination).
MAX_ITEM_DISTANCE_M = 20_000.0
#: A planned-home item 0 is within this of home's altitude AMSL (m).
HOME_ITEM_ALT_TOLERANCE_M = 1.0
#: Items with a target of their own (DO_CHANGE_SPEED and NAV_RETURN_TO_LAUNCH are handled apart).
_FLOWN_ITEMS = (MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME, MavCmd.NAV_DELAY, MavCmd.NAV_TAKEOFF, MavCmd.NAV_LAND)


class MissionPhase(enum.Enum):
    CLIMB = "climb"  # the takeoff (an item's, or the implicit one before the first position item)
    GOTO = "goto"  # flying to the item's position
    HOLDING = "holding"  # at the item: its hold / loiter / delay time
    LAND = "land"  # a NAV_LAND item


@dataclass
class _Item:
    """The item being flown: its target and completion rule."""

    index: int
    target: np.ndarray | None = None
    radius_m: float = 1.0
    hold_s: float = 0.0
    hold_t0: float | None = None


class MissionMode(NavigatorMode):
    mode = FlightMode.MISSION

    def __init__(self) -> None:
        super().__init__()
        self.phase: MissionPhase | None = None
        self.item: _Item | None = None
        self.landing = Landing()
        self._version = -1
        self._next: FlightMode | None = None  # where the mission hands over once it is done

    # -- lifecycle ------------------------------------------------------------------------------------
    def on_activation(self, nav: Navigator) -> None:
        ex = nav.mission
        self._version = ex.version
        ex.state = MissionState.ACTIVE
        if nav.in_air:
            self._start_item(nav, ex.current)
            return
        nav.rest_at_estimate()
        ex.current = self._past_home(nav, ex.current)
        first = ex.items[ex.current] if ex.current < len(ex) else None
        if first is not None and first.command == MavCmd.NAV_TAKEOFF:
            self._start_item(nav, ex.current)
        else:  # PX4 climbs to MIS_TAKEOFF_ALT before the first position item
            self.item = None
            self._climb(nav, nav.config.commander.takeoff_alt_m)

    def on_inactive(self, nav: Navigator) -> None:
        nav.mission.pause()

    def on_active(self, nav: Navigator):
        ex = nav.mission
        if ex.version != self._version and not self.on_ground:  # a new upload (or a clear) while flying
            self._version = ex.version
            if not ex.items:
                nav.announce(WARNING, "Mission cleared, holding")
                return FlightMode.HOLD
            ex.state = MissionState.ACTIVE
            self._start_item(nav, 0)
        if self.on_ground:
            return None
        g, t, ph = nav.guidance, nav.t, self.phase
        if ph is MissionPhase.CLIMB:
            if g.arrived(t) and nav.near(g.target, nav.config.guidance.acceptance_radius_m):
                if self.item is None:  # the implicit takeoff: now fly the current item
                    self._start_item(nav, ex.current)
                else:
                    self._arrived(nav)
        elif ph is MissionPhase.GOTO:
            if g.arrived(t) and nav.near(self.item.target, self.item.radius_m):
                self._arrived(nav)
        elif ph is MissionPhase.HOLDING:
            item = self.item
            if item.hold_t0 is not None and t - item.hold_t0 >= item.hold_s:
                self._done(nav)
        elif ph is MissionPhase.LAND:
            self.landing.step(nav)
        self.landed_hint = TAKING_OFF if self.phase is MissionPhase.CLIMB else (
            LANDING if self.landing.descending else None)
        next_mode, self._next = self._next, None
        return next_mode

    def on_touchdown(self, nav: Navigator):
        """A NAV_LAND item is reached at touchdown, which ends the mission."""
        if self.item is not None and nav.mission.items[self.item.index].command == MavCmd.NAV_LAND:
            nav.mission.item_reached(self.item.index)
            self._finish(nav, then=None)
        self.landing.touchdown()
        self.wait_on_ground(nav, touchdown=True)
        return None

    def jump_to(self, nav: Navigator, index: int) -> None:
        """DO_SET_MISSION_CURRENT in flight: fly item ``index`` now."""
        self._start_item(nav, index)

    # -- items ----------------------------------------------------------------------------------------
    def _climb(self, nav: Navigator, alt_m: float) -> None:
        self.output = Output.CLOSED_LOOP
        nav.climb_to(alt_m)
        self.phase = MissionPhase.CLIMB

    def _start_item(self, nav: Navigator, index: int) -> None:
        """Fly item ``index`` (DO_CHANGE_SPEED items complete at once, so loop)."""
        ex = nav.mission
        index = self._past_home(nav, index)
        while True:
            if index > ex.last_index():
                self._finish(nav, then=FlightMode.HOLD)
                return
            ex.current = index
            ex.state = MissionState.ACTIVE
            item = ex.items[index]
            if item.command == MavCmd.DO_CHANGE_SPEED:
                nav.change_speed(item.param2, item.param1)
                ex.item_reached(index)
                index += 1
                continue
            if item.command == MavCmd.NAV_RETURN_TO_LAUNCH:
                self._finish(nav, then=FlightMode.RETURN)
                return
            target = self._position(nav, item) if item.command in _FLOWN_ITEMS else None
            if target is None:
                nav.announce(WARNING, f"Mission item {item.seq} skipped")
                index += 1
                continue
            self._fly(nav, index, item, target)
            return

    def _fly(self, nav: Navigator, index: int, item: MissionItem, target: np.ndarray) -> None:
        g, t = nav.guidance, nav.t
        self.output = Output.CLOSED_LOOP
        radius = item.param2 if item.command == MavCmd.NAV_WAYPOINT and item.param2 > 0.0 \
            else nav.config.guidance.acceptance_radius_m
        self.item = _Item(index, target, radius)
        yaw = math.radians(item.param4) if item.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_TAKEOFF,
                                                            MavCmd.NAV_LAND) and math.isfinite(item.param4) else None
        if item.command == MavCmd.NAV_WAYPOINT:
            self.item.hold_s = max(0.0, item.param1)
            g.go_to(t, target, yaw_rad=yaw)
            self.phase = MissionPhase.GOTO
        elif item.command == MavCmd.NAV_LOITER_TIME:
            self.item.hold_s = max(0.0, item.param1)
            g.go_to(t, target)
            self.phase = MissionPhase.GOTO
        elif item.command == MavCmd.NAV_DELAY:
            self.item.hold_s = max(0.0, item.param1)
            g.hold(t)
            self.item.target = g.target.copy()
            self.phase = MissionPhase.GOTO
        elif item.command == MavCmd.NAV_TAKEOFF:
            self._climb(nav, nav.home_z_m - float(target[2]))
            if yaw is not None:
                g.go_to(t, g.target, climb_mps=nav.config.commander.takeoff_speed_mps, yaw_rad=yaw)
            self.item.target = g.target.copy()
        elif item.command == MavCmd.NAV_LAND:
            self.phase = MissionPhase.LAND
            self.landing.begin(nav, target)

    def _arrived(self, nav: Navigator) -> None:
        """At the item's position: hold (hold time, loiter time, delay), then it is done."""
        self.item.hold_t0 = nav.t
        self.phase = MissionPhase.HOLDING
        if self.item.hold_s <= 0.0:
            self._done(nav)

    def _done(self, nav: Navigator) -> None:
        """MISSION_ITEM_REACHED once an item is complete, then the next item."""
        index = self.item.index
        nav.mission.item_reached(index)
        self._start_item(nav, index + 1)

    def _finish(self, nav: Navigator, then: FlightMode | None) -> None:
        nav.mission.state = MissionState.COMPLETE
        self.item = None
        nav.announce(INFO, "Mission finished")
        self._next = then

    @staticmethod
    def _past_home(nav: Navigator, index: int) -> int:
        """``index``, or 1 if it is 0 and item 0 is a planned home (see the module docstring)."""
        ex = nav.mission
        if index != 0 or len(ex) < 2 or nav.origin is None or nav.home_ned_m is None:
            return index
        item = ex.items[0]
        if not (item.command == MavCmd.NAV_WAYPOINT and item.frame == MavFrame.GLOBAL and item.current
                and item.has_position and math.isfinite(item.z_alt)):
            return index
        ned = geodetic_to_ned(nav.origin, item.x_lat, item.y_lon, item.z_alt)
        home = nav.home_ned_m
        near = math.hypot(ned[0] - home[0], ned[1] - home[1]) <= nav.config.guidance.acceptance_radius_m
        return 1 if near and abs(float(ned[2] - home[2])) <= HOME_ITEM_ALT_TOLERANCE_M else index

    def _position(self, nav: Navigator, item: MissionItem) -> np.ndarray | None:
        """NED target of an item; the current reference fills what it leaves out; None if it cannot be flown."""
        target = nav.reference_point().copy()
        if item.frame not in GLOBAL_FRAMES:
            return target
        given = item.has_position and not (item.command != MavCmd.NAV_WAYPOINT
                                           and item.x_lat == 0.0 and item.y_lon == 0.0)
        if given:
            if nav.origin is None:
                return None
            ned = geodetic_to_ned(nav.origin, item.x_lat, item.y_lon, nav.origin.alt_amsl_m)
            target[:2] = ned[:2]
            if math.hypot(*(target[:2] - nav.home_ned_m[:2])) > MAX_ITEM_DISTANCE_M:
                return None
        if math.isfinite(item.z_alt):
            if item.altitude_is_relative:
                target[2] = nav.home_z_m - item.z_alt
            elif nav.origin is None:
                return None
            else:
                target[2] = nav.origin.alt_amsl_m - item.z_alt
        return target


__all__ = ["MissionMode", "MissionPhase", "MAX_ITEM_DISTANCE_M"]
