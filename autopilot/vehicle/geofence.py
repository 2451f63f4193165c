"""Geofence (mission_type 1): the validated fence plan and the breach check (pure logic, no I/O).

A fence plan is what a ground station uploads with the mission protocol: polygons given vertex by vertex
(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION 5001 / _EXCLUSION 5002, param1 = the polygon's vertex count, its
vertices consecutive items), circles (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION 5003 / _EXCLUSION 5004, param1 = radius
m) and an optional return point (5000). The check follows PX4's ``Geofence::isInsidePolygonOrCircle`` (v1.14):
inside ⇔ (no inclusion area **or** inside at least one) **and** outside every exclusion area; GF_MAX_HOR_DIST
(horizontal distance from home, 0 off) and GF_MAX_VER_DIST (height above home, 0 off) apply as well. A circle of
radius 0 is accepted and ignored (MAVSDK's geofence example always uploads one; docs/px4-interface.md §9).
Geometry is local: north/east metres from the NED origin, from the plan's latitudes and longitudes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Sequence

from autopilot.guidance.geo import GeoOrigin, geodetic_to_ned
from autopilot.vehicle.mission import GLOBAL_FRAMES, MissionItem, MissionResult, whole_number


class FenceCmd(IntEnum):
    """Fence items (MAV_CMD values)."""

    RETURN_POINT = 5000  # MAV_CMD_NAV_FENCE_RETURN_POINT
    POLYGON_INCLUSION = 5001  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p1 vertex count
    POLYGON_EXCLUSION = 5002  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, p1 vertex count
    CIRCLE_INCLUSION = 5003  # MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, p1 radius [m]
    CIRCLE_EXCLUSION = 5004  # MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, p1 radius [m]


_FENCE_CMDS = frozenset(FenceCmd)
_POLYGONS = (FenceCmd.POLYGON_INCLUSION, FenceCmd.POLYGON_EXCLUSION)
_CIRCLES = (FenceCmd.CIRCLE_INCLUSION, FenceCmd.CIRCLE_EXCLUSION)
MAX_VERTICES = 100
MAX_RADIUS_M = 1e6


@dataclass(frozen=True)
class FencePolygon:
    vertices_deg: tuple[tuple[float, float], ...]  # (lat °, lon °)
    inclusion: bool


@dataclass(frozen=True)
class FenceCircle:
    center_deg: tuple[float, float]  # (lat °, lon °)
    radius_m: float
    inclusion: bool


def _position_ok(item: MissionItem) -> MissionResult:
    if not (math.isfinite(item.x_lat) and -90.0 <= item.x_lat <= 90.0):
        return MissionResult.INVALID_PARAM5_X
    if not (math.isfinite(item.y_lon) and -180.0 <= item.y_lon <= 180.0):
        return MissionResult.INVALID_PARAM6_Y
    return MissionResult.ACCEPTED


def validate_fence_item(item: MissionItem) -> MissionResult:
    """ACCEPTED, or the MAV_MISSION_RESULT naming what is wrong with one fence item on its own."""
    if item.command not in _FENCE_CMDS:
        return MissionResult.UNSUPPORTED
    if item.frame not in GLOBAL_FRAMES:
        return MissionResult.UNSUPPORTED_FRAME
    if item.command in _POLYGONS:
        n = whole_number(item.param1)
        if n is None or not 3 <= n <= MAX_VERTICES:
            return MissionResult.INVALID_PARAM1
    elif item.command in _CIRCLES:
        if not (math.isfinite(item.param1) and 0.0 <= item.param1 <= MAX_RADIUS_M):
            return MissionResult.INVALID_PARAM1
    return _position_ok(item)


@dataclass(frozen=True)
class FencePlan:
    """An accepted fence (possibly empty): the items as uploaded (downloads return them) and their areas."""

    items: tuple[MissionItem, ...] = ()
    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()  # radius > 0 only

    def __len__(self) -> int:
        return len(self.items)

    @property
    def has_areas(self) -> bool:
        return bool(self.polygons or self.circles)


def fence_plan(items: Sequence[MissionItem]) -> tuple[MissionResult, int | None, FencePlan | None]:
    """Validate a whole upload: ``(ACCEPTED, None, plan)`` or ``(result, index of the bad item, None)``.
    A polygon is ``param1`` consecutive vertices of one kind, each saying the same count."""
    polygons: list[FencePolygon] = []
    circles: list[FenceCircle] = []
    i = 0
    while i < len(items):
        item = items[i]
        if item.seq != i:
            return MissionResult.INVALID_SEQUENCE, i, None
        result = validate_fence_item(item)
        if result != MissionResult.ACCEPTED:
            return result, i, None
        if item.command in _POLYGONS:
            n = int(item.param1)
            vertices = items[i:i + n]
            for j, v in enumerate(vertices):
                if v.seq != i + j:
                    return MissionResult.INVALID_SEQUENCE, i + j, None
                if v.command != item.command or v.param1 != item.param1:
                    return MissionResult.INVALID_PARAM1, i + j, None
                result = validate_fence_item(v)
                if result != MissionResult.ACCEPTED:
                    return result, i + j, None
            if len(vertices) < n:
                return MissionResult.INVALID_PARAM1, i, None  # the polygon says more vertices than there are
            polygons.append(FencePolygon(tuple((v.x_lat, v.y_lon) for v in vertices),
                                         item.command == FenceCmd.POLYGON_INCLUSION))
            i += n
            continue
        if item.command in _CIRCLES and item.param1 > 0.0:
            circles.append(FenceCircle((item.x_lat, item.y_lon), float(item.param1),
                                       item.command == FenceCmd.CIRCLE_INCLUSION))
        i += 1
    return MissionResult.ACCEPTED, None, FencePlan(tuple(items), tuple(polygons), tuple(circles))


# ------------------------------------------------------------------------------------------------ the check
@dataclass(frozen=True)
class LocalFence:
    """A fence plan placed in the local frame: polygons as (north, east) m vertex lists, circles (n, e, r)."""

    inclusion_polygons: tuple[tuple[tuple[float, float], ...], ...] = ()
    exclusion_polygons: tuple[tuple[tuple[float, float], ...], ...] = ()
    inclusion_circles: tuple[tuple[float, float, float], ...] = ()
    exclusion_circles: tuple[tuple[float, float, float], ...] = ()

    @classmethod
    def place(cls, plan: FencePlan, origin: GeoOrigin) -> "LocalFence":
        def ne(lat: float, lon: float) -> tuple[float, float]:
            p = geodetic_to_ned(origin, lat, lon, origin.alt_amsl_m)
            return float(p[0]), float(p[1])

        polys = {True: [], False: []}
        for poly in plan.polygons:
            polys[poly.inclusion].append(tuple(ne(*v) for v in poly.vertices_deg))
        circles = {True: [], False: []}
        for c in plan.circles:
            circles[c.inclusion].append((*ne(*c.center_deg), c.radius_m))
        return cls(tuple(polys[True]), tuple(polys[False]), tuple(circles[True]), tuple(circles[False]))

    def contains(self, north_m: float, east_m: float) -> bool:
        """PX4's rule: inside an inclusion area (or there is none) and outside every exclusion area."""
        for poly in self.exclusion_polygons:
            if inside_polygon(poly, north_m, east_m):
                return False
        for n, e, r in self.exclusion_circles:
            if math.hypot(north_m - n, east_m - e) < r:
                return False
        if not (self.inclusion_polygons or self.inclusion_circles):
            return True
        return any(inside_polygon(p, north_m, east_m) for p in self.inclusion_polygons) or \
            any(math.hypot(north_m - n, east_m - e) <= r for n, e, r in self.inclusion_circles)


def inside_polygon(vertices: Sequence[tuple[float, float]], x: float, y: float) -> bool:
    """Point in polygon by the even-odd crossing rule (as PX4's ``insidePolygon``); any orientation."""
    inside = False
    j = len(vertices) - 1
    for i in range(len(vertices)):
        xi, yi = vertices[i]
        xj, yj = vertices[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


def fence_violation(fence: LocalFence | None, position_ned_m, home_ned_m, max_hor_dist_m: float,
                    max_ver_dist_m: float) -> str | None:
    """Why ``position_ned_m`` is outside the fence (a few words for STATUSTEXT), or None when inside.
    ``max_*_dist_m`` 0: that limit is off (GF_MAX_HOR_DIST / GF_MAX_VER_DIST, from home)."""
    n, e, d = float(position_ned_m[0]), float(position_ned_m[1]), float(position_ned_m[2])
    if home_ned_m is not None and (max_hor_dist_m > 0.0 or max_ver_dist_m > 0.0):
        hn, he, hd = float(home_ned_m[0]), float(home_ned_m[1]), float(home_ned_m[2])
        if max_hor_dist_m > 0.0 and math.hypot(n - hn, e - he) > max_hor_dist_m:
            return "max distance"
        if max_ver_dist_m > 0.0 and hd - d > max_ver_dist_m:
            return "max altitude"
    if fence is not None and not fence.contains(n, e):
        return "outside the fence"
    return None


#: GF_ACTION (PX4's values, config.GEOFENCE_ACTIONS) → the verb of the STATUSTEXT; 4 Terminate is flown as Land
#: (no flight termination: the vehicle would fall out of the sky of a simulator for nothing).
_VERBS = {0: "", 1: "", 2: ", holding", 3: ", returning", 4: ", landing", 5: ", landing"}


@dataclass(frozen=True)
class Breach:
    """A new excursion outside the fence: the STATUSTEXT and the GF_ACTION value to apply."""

    action: int
    text: str


class GeofenceMonitor:
    """The breach state of one vehicle: ``update`` each tick in the air returns a :class:`Breach` once per
    excursion (the first tick outside), None otherwise. An excursion ends once the vehicle has been back inside
    for ``rearm_s`` (so an estimate jittering across the boundary is one excursion, not several). The local
    geometry is rebuilt only when the plan or the origin changes."""

    def __init__(self, rearm_s: float = 1.0) -> None:
        self.rearm_s = rearm_s
        self.breached = False  # outside now
        self._excursion = False  # a breach was raised and the vehicle has not been back inside for rearm_s
        self._inside_since: float | None = None
        self._placed: tuple[FencePlan, GeoOrigin] | None = None  # what _local was built from (held, by identity)
        self._local: LocalFence | None = None

    def active(self, plan: FencePlan, max_hor_dist_m: float, max_ver_dist_m: float) -> bool:
        """A fence is in force (areas uploaded, or a GF_MAX_* limit set)."""
        return plan.has_areas or max_hor_dist_m > 0.0 or max_ver_dist_m > 0.0

    def local(self, plan: FencePlan, origin: GeoOrigin | None) -> LocalFence | None:
        if not plan.has_areas or origin is None:
            return None
        placed = self._placed
        if placed is None or placed[0] is not plan or placed[1] is not origin:
            self._placed, self._local = (plan, origin), LocalFence.place(plan, origin)
        return self._local

    def update(self, t_s: float, plan: FencePlan, origin: GeoOrigin | None, position_ned_m, home_ned_m,
               action: int, max_hor_dist_m: float, max_ver_dist_m: float) -> Breach | None:
        why = fence_violation(self.local(plan, origin), position_ned_m, home_ned_m, max_hor_dist_m, max_ver_dist_m)
        if why is None:
            self.breached = False
            if self._inside_since is None:
                self._inside_since = t_s
            if self._excursion and t_s - self._inside_since >= self.rearm_s:
                self._excursion = False
            return None
        self.breached = True
        self._inside_since = None
        if self._excursion:
            return None
        self._excursion = True
        return Breach(action, f"Geofence breached: {why}{_VERBS.get(action, '')}"[:50])

    def reset(self) -> None:
        """On the ground (landed or disarmed): the next excursion in the air is a new one."""
        self.breached = self._excursion = False
        self._inside_since = None


__all__ = ["FenceCmd", "FencePolygon", "FenceCircle", "FencePlan", "LocalFence", "GeofenceMonitor", "Breach",
           "fence_plan", "validate_fence_item", "inside_polygon", "fence_violation"]
