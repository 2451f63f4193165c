"""Rally points (mission_type 2): the validated plan and the Return destination among them (pure logic).

A rally point is MAV_CMD_NAV_RALLY_POINT (5100) at latitude/longitude/altitude; PX4's RTL reads frames GLOBAL
(0, altitude AMSL) and GLOBAL_RELATIVE_ALT (3, above home) and their _INT forms. With RTL_TYPE 0 (PX4 v1.14/1.15,
``RTL::findRtlDestination``) Return flies to the closest of home and the rally points, by horizontal distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from autopilot.guidance.geo import GeoOrigin, geodetic_to_ned
from autopilot.vehicle.mission import GLOBAL_FRAMES, MAX_ALTITUDE_M, MissionItem, MissionResult

NAV_RALLY_POINT = 5100


def validate_rally_item(item: MissionItem) -> MissionResult:
    """ACCEPTED, or the MAV_MISSION_RESULT naming what is wrong with one rally item."""
    if item.command != NAV_RALLY_POINT:
        return MissionResult.UNSUPPORTED
    if item.frame not in GLOBAL_FRAMES:
        return MissionResult.UNSUPPORTED_FRAME
    if not (math.isfinite(item.x_lat) and -90.0 <= item.x_lat <= 90.0):
        return MissionResult.INVALID_PARAM5_X
    if not (math.isfinite(item.y_lon) and -180.0 <= item.y_lon <= 180.0):
        return MissionResult.INVALID_PARAM6_Y
    if not (math.isfinite(item.z_alt) and abs(item.z_alt) <= MAX_ALTITUDE_M):
        return MissionResult.INVALID_PARAM7
    return MissionResult.ACCEPTED


@dataclass(frozen=True)
class RallyPlan:
    """Accepted rally points (possibly none), as uploaded."""

    items: tuple[MissionItem, ...] = ()

    def __len__(self) -> int:
        return len(self.items)


def rally_plan(items: Sequence[MissionItem]) -> tuple[MissionResult, int | None, RallyPlan | None]:
    """Validate a whole upload: ``(ACCEPTED, None, plan)`` or ``(result, index of the bad item, None)``."""
    for i, item in enumerate(items):
        if item.seq != i:
            return MissionResult.INVALID_SEQUENCE, i, None
        result = validate_rally_item(item)
        if result != MissionResult.ACCEPTED:
            return result, i, None
    return MissionResult.ACCEPTED, None, RallyPlan(tuple(items))


def rally_point_ned(item: MissionItem, origin: GeoOrigin, home_ned_m) -> np.ndarray:
    """A rally point in the local NED frame (m); relative altitudes are above home."""
    p = geodetic_to_ned(origin, item.x_lat, item.y_lon, origin.alt_amsl_m)
    p[2] = float(home_ned_m[2]) - item.z_alt if item.altitude_is_relative else origin.alt_amsl_m - item.z_alt
    return p


def return_destination(plan: RallyPlan, origin: GeoOrigin | None, home_ned_m, position_ned_m) -> tuple[np.ndarray, int]:
    """RTL_TYPE 0: the closest (horizontally) of home and the rally points, as (NED point m, rally index; −1
    for home). Without an origin the rally points cannot be placed: home."""
    best = np.array(home_ned_m, dtype=float)
    index = -1
    if origin is None or not plan.items:
        return best, index
    n, e = float(position_ned_m[0]), float(position_ned_m[1])
    best_d = math.hypot(n - best[0], e - best[1])
    for i, item in enumerate(plan.items):
        p = rally_point_ned(item, origin, home_ned_m)
        d = math.hypot(n - p[0], e - p[1])
        if d < best_d:
            best, best_d, index = p, d, i
    return best, index


__all__ = ["NAV_RALLY_POINT", "RallyPlan", "rally_plan", "validate_rally_item", "rally_point_ned",
           "return_destination"]
