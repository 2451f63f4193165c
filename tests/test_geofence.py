"""Geofence and rally points: the pure fence check and plan validation, then the commander flying the fence's
breach actions and Return to rally points / near home (the point-mass vehicle of test_commander, 100 Hz)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.guidance.geo import GeoOrigin, ned_to_geodetic
from autopilot.vehicle.commander import ACCEPTED, DENIED
from autopilot.vehicle.geofence import (FenceCmd, FencePlan, GeofenceMonitor, LocalFence, fence_plan,
                                        fence_violation, inside_polygon)
from autopilot.vehicle.mission import MavFrame, MissionItem, MissionResult
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.rtl import return_altitude_z
from autopilot.vehicle.rally import NAV_RALLY_POINT, RallyPlan, rally_plan, return_destination
from test_commander import ORIGIN, Flight

SQUARE = ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0))


def geo(n_m: float, e_m: float) -> tuple[float, float]:
    lat, lon, _ = ned_to_geodetic(ORIGIN, [n_m, e_m, 0.0])
    return lat, lon


def polygon_items(vertices_ne, cmd=FenceCmd.POLYGON_INCLUSION, count=None):
    n = len(vertices_ne) if count is None else count
    return [MissionItem(cmd, MavFrame.GLOBAL_INT, float(n), x_lat=geo(*v)[0], y_lon=geo(*v)[1], z_alt=0.0)
            for v in vertices_ne]


def circle_item(n_m, e_m, radius_m, cmd=FenceCmd.CIRCLE_INCLUSION):
    lat, lon = geo(n_m, e_m)
    return MissionItem(cmd, MavFrame.GLOBAL_INT, radius_m, x_lat=lat, y_lon=lon, z_alt=0.0)


def numbered(items):
    return tuple(dataclasses.replace(it, seq=i) for i, it in enumerate(items))


def plan(items) -> FencePlan:
    result, index, p = fence_plan(numbered(items))
    assert result == MissionResult.ACCEPTED, (result, index)
    return p


def local(items) -> LocalFence:
    return LocalFence.place(plan(items), ORIGIN)


# ------------------------------------------------------------------------------------------ the pure check
def test_polygon_inside_and_outside_any_orientation():
    for vertices in (SQUARE, SQUARE[::-1]):
        assert inside_polygon(vertices, 0.0, 0.0) and inside_polygon(vertices, 9.9, -9.9)
        assert not inside_polygon(vertices, 10.1, 0.0) and not inside_polygon(vertices, 0.0, -30.0)
    concave = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (5.0, 2.0), (0.0, 10.0))  # a notch from the east
    assert inside_polygon(concave, 5.0, 1.0) and not inside_polygon(concave, 5.0, 6.0)


def test_inclusion_union_and_exclusions_as_px4():
    fence = local([*polygon_items(SQUARE), circle_item(0.0, 40.0, 5.0),
                   *polygon_items(((-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0)), FenceCmd.POLYGON_EXCLUSION),
                   circle_item(0.0, 8.0, 1.0, FenceCmd.CIRCLE_EXCLUSION)])
    assert fence.contains(5.0, 5.0)  # in the square
    assert fence.contains(0.0, 42.0)  # in the circle: inclusion areas are a union
    assert not fence.contains(0.0, 25.0)  # in neither
    assert not fence.contains(0.0, 0.0)  # in the square but in the exclusion polygon
    assert not fence.contains(0.0, 8.5)  # in the exclusion circle
    only_exclusion = local([circle_item(0.0, 0.0, 5.0, FenceCmd.CIRCLE_EXCLUSION)])
    assert only_exclusion.contains(100.0, 0.0) and not only_exclusion.contains(1.0, 1.0)


def test_radius_zero_circle_is_accepted_and_ignored():
    """MAVSDK's geofence example always sends Circle(Point(0, 0), 0, INCLUSION) next to its polygon."""
    zero = MissionItem(FenceCmd.CIRCLE_INCLUSION, MavFrame.GLOBAL_INT, 0.0, x_lat=0.0, y_lon=0.0, z_alt=0.0)
    p = plan([*polygon_items(SQUARE), zero])
    assert len(p) == 5 and p.circles == ()
    fence = LocalFence.place(p, ORIGIN)
    assert fence.contains(0.0, 0.0) and not fence.contains(20.0, 0.0)
    assert not plan([zero]).has_areas


def test_max_distance_and_height_from_home():
    home = np.array([5.0, 0.0, 0.0])
    assert fence_violation(None, [5.0, 0.0, -40.0], home, 0.0, 0.0) is None  # both off
    assert fence_violation(None, [5.0, 29.0, -5.0], home, 30.0, 0.0) is None
    assert fence_violation(None, [5.0, 31.0, -5.0], home, 30.0, 0.0) == "max distance"
    assert fence_violation(None, [5.0, 0.0, -21.0], home, 0.0, 20.0) == "max altitude"
    assert fence_violation(local(polygon_items(SQUARE)), [50.0, 0.0, -1.0], home, 0.0, 0.0) == "outside the fence"


def test_breach_is_raised_once_per_excursion():
    p = plan(polygon_items(SQUARE))
    mon = GeofenceMonitor()
    home = np.zeros(3)

    def at(t, n):
        return mon.update(t, p, ORIGIN, [n, 0.0, -5.0], home, 3, 0.0, 0.0)

    assert at(0.0, 0.0) is None and at(1.0, 15.0).text == "Geofence breached: outside the fence, returning"
    assert at(2.0, 16.0) is None and at(3.0, 20.0) is None and mon.breached  # still the same excursion
    assert at(4.0, 9.9) is None and not mon.breached
    assert at(4.5, 10.1) is None and mon.breached  # back across within 1 s: jitter, the same excursion
    assert at(5.0, 5.0) is None and at(6.0, 5.0) is None  # inside for 1 s: the excursion is over
    assert at(6.1, 12.0) is not None  # a new one


@pytest.mark.parametrize("items, result, index", [
    (polygon_items(SQUARE[:3], count=4), MissionResult.INVALID_PARAM1, 0),  # says 4, has 3
    (polygon_items(SQUARE[:2], count=2), MissionResult.INVALID_PARAM1, 0),  # fewer than 3 vertices
    ([*polygon_items(SQUARE[:2], count=4), *polygon_items(SQUARE[2:], FenceCmd.POLYGON_EXCLUSION, count=4)],
     MissionResult.INVALID_PARAM1, 2),  # the kind changes inside one polygon
    ([circle_item(0.0, 0.0, -1.0)], MissionResult.INVALID_PARAM1, 0),
    ([circle_item(0.0, 0.0, math.nan)], MissionResult.INVALID_PARAM1, 0),
    ([dataclasses.replace(circle_item(0.0, 0.0, 5.0), x_lat=91.0)], MissionResult.INVALID_PARAM5_X, 0),
    ([dataclasses.replace(circle_item(0.0, 0.0, 5.0), y_lon=-181.0)], MissionResult.INVALID_PARAM6_Y, 0),
    ([dataclasses.replace(circle_item(0.0, 0.0, 5.0), frame=MavFrame.MISSION)], MissionResult.UNSUPPORTED_FRAME, 0),
    ([MissionItem(16, MavFrame.GLOBAL_INT, x_lat=47.0, y_lon=8.0, z_alt=5.0)], MissionResult.UNSUPPORTED, 0),
])
def test_fence_plans_are_validated(items, result, index):
    got, at, p = fence_plan(numbered(items))
    assert (got, at, p) == (result, index, None)


def test_rally_plans_are_validated_and_the_closest_destination_is_chosen():
    home = np.zeros(3)
    rally = [MissionItem(NAV_RALLY_POINT, MavFrame.GLOBAL_RELATIVE_ALT, x_lat=geo(30.0, 0.0)[0],
                         y_lon=geo(30.0, 0.0)[1], z_alt=15.0),
             MissionItem(NAV_RALLY_POINT, MavFrame.GLOBAL, x_lat=geo(0.0, 40.0)[0], y_lon=geo(0.0, 40.0)[1],
                         z_alt=ORIGIN.alt_amsl_m + 5.0)]
    result, _, p = rally_plan(numbered(rally))
    assert result == MissionResult.ACCEPTED and len(p) == 2
    dest, index = return_destination(p, ORIGIN, home, [28.0, 5.0, -5.0])
    assert index == 0 and dest == pytest.approx([30.0, 0.0, -15.0], abs=1e-6)  # relative: above home
    dest, index = return_destination(p, ORIGIN, home, [0.0, 30.0, -5.0])
    assert index == 1 and dest == pytest.approx([0.0, 40.0, -5.0], abs=1e-6)  # AMSL
    assert return_destination(p, ORIGIN, home, [5.0, 5.0, -5.0])[1] == -1  # home is closer
    assert return_destination(p, None, home, [28.0, 5.0, -5.0])[1] == -1  # no origin: rally points unplaceable
    assert rally_plan(numbered([dataclasses.replace(rally[0], z_alt=math.nan)]))[0] == MissionResult.INVALID_PARAM7
    assert rally_plan(numbered([dataclasses.replace(rally[0], command=5000)]))[0] == MissionResult.UNSUPPORTED
    assert rally_plan(numbered([dataclasses.replace(rally[0], frame=2)]))[0] == MissionResult.UNSUPPORTED_FRAME


def test_return_altitude_follows_px4s_cone():
    args = dict(return_alt_m=30.0, min_dist_m=10.0, cone_angle_deg=45.0, acceptance_radius_m=1.0)
    assert return_altitude_z(0.0, 100.0, -5.0, **args) == -30.0  # far: RTL_RETURN_ALT
    assert return_altitude_z(0.0, 100.0, -50.0, **args) == -50.0  # never below the current altitude
    assert return_altitude_z(0.0, 6.0, -2.0, **args) == pytest.approx(-6.0)  # on the 45° cone
    assert return_altitude_z(0.0, 1.5, -1.0, **args) == pytest.approx(-2.0)  # at least 2 NAV_ACC_RAD
    assert return_altitude_z(0.0, 0.5, -3.0, **args) == -3.0  # over home: no climb
    assert return_altitude_z(-15.0, 6.0, -2.0, **args) == pytest.approx(-21.0)  # above the destination
    assert return_altitude_z(0.0, 6.0, -2.0, **{**args, "cone_angle_deg": 0.0}) == -30.0  # cone off


# ------------------------------------------------------------------------------------------ the commander
def fenced_flight(action: int, **failsafe) -> Flight:
    f = Flight(overrides={"failsafe": {"geofence_action": action, **failsafe},
                          "commander": {"rtl_return_alt_m": 8.0}})
    f.cmd.mission.fence = plan(polygon_items(((-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0))))
    return f


@pytest.mark.parametrize("action, mode", [(1, FlightMode.HOLD), (2, FlightMode.HOLD), (3, FlightMode.RETURN),
                                          (4, FlightMode.LAND), (5, FlightMode.LAND)])
def test_a_breach_applies_gf_action_once(action, mode):
    f = fenced_flight(action)
    f.takeoff(5.0)
    assert f.cmd.geofence_enabled and not f.cmd.geofence_breached
    f.cmd.reposition(*geo(0.0, 15.0), math.nan)  # inside: flown
    f.run(8.0)
    lat, lon = geo(0.0, 40.0)
    assert f.cmd.reposition(lat, lon, math.nan) == DENIED  # a target outside the fence is not flown
    f.cmd.mission.fence = plan(polygon_items(((-20.0, -20.0), (20.0, -20.0), (20.0, 60.0), (-20.0, 60.0))))
    assert f.cmd.reposition(lat, lon, math.nan) == ACCEPTED  # now inside
    f.cmd.mission.fence = plan(polygon_items(((-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0))))
    start = len(f.log)
    f.run(25.0)
    breaches = [t for t in f.texts if t.startswith("Geofence breached")]
    assert len(breaches) == 1, f.texts
    modes = [sp.mode for _, sp, _ in f.log[start:]]
    assert modes[-1] is mode or (mode is FlightMode.LAND and not f.cmd.armed)  # (landed and disarmed since)
    assert set(modes) == {FlightMode.HOLD, mode}
    if action == 1:  # warning only: the reposition goes on
        assert f.vehicle.p[1] == pytest.approx(40.0, abs=0.5)
    if action == 2:  # Hold: braked just outside, still breached
        assert 20.0 < f.vehicle.p[1] < 30.0 and f.cmd.geofence_breached
    if mode is FlightMode.LAND:
        assert 20.0 < f.vehicle.p[1] < 30.0 and f.vehicle.p[2] == 0.0
    if action == 3:
        f.run(60.0, until=lambda sp: not sp.armed)
        assert not f.cmd.armed and np.hypot(*f.vehicle.p[:2]) < 0.2


def test_max_height_breach_and_no_check_with_gf_action_0():
    f = fenced_flight(5, geofence_max_ver_dist_m=6.0)
    f.takeoff(5.0)
    assert f.cmd.reposition(math.nan, math.nan, 8.0, relative_alt=True) == DENIED
    f = fenced_flight(0, geofence_max_ver_dist_m=6.0)
    assert not f.cmd.geofence_enabled
    f.takeoff(8.0)
    assert f.cmd.mode is FlightMode.HOLD and not any("Geofence" in t for t in f.texts)


def test_return_goes_to_the_closest_rally_point():
    f = Flight(overrides={"commander": {"rtl_return_alt_m": 6.0}})
    rally = [MissionItem(NAV_RALLY_POINT, MavFrame.GLOBAL_RELATIVE_ALT, x_lat=geo(*ne)[0], y_lon=geo(*ne)[1],
                         z_alt=0.0) for ne in ((30.0, 0.0), (-40.0, 0.0))]
    f.cmd.mission.rally = rally_plan(numbered(rally))[2]
    f.takeoff(5.0)
    f.cmd.reposition(*geo(25.0, 10.0), math.nan)
    f.run(15.0)
    assert f.cmd.return_to_launch() == ACCEPTED
    f.run(80.0, until=lambda sp: not sp.armed)
    assert "Returning to rally point 0" in f.texts
    assert not f.cmd.armed and f.vehicle.p[:2] == pytest.approx([30.0, 0.0], abs=0.2)


@pytest.mark.parametrize("offset_m, top_m", [(0.5, 3.0), (6.0, 6.0)])
def test_return_near_home_does_not_climb_to_the_return_altitude(offset_m, top_m):
    """Within NAV_ACC_RAD it lands where it is; within RTL_MIN_DIST it stays on the 45° cone (6 m at 6 m)."""
    f = Flight(overrides={"commander": {"rtl_return_alt_m": 30.0}})
    f.takeoff(3.0)
    f.cmd.reposition(*geo(offset_m, 0.0), math.nan)
    f.run(8.0)
    start = len(f.log)
    assert f.cmd.return_to_launch() == ACCEPTED
    f.run(60.0, until=lambda sp: not sp.armed)
    highest = -min(pos[2] for _, _, pos in f.log[start:])
    assert highest == pytest.approx(top_m, abs=0.15)
    assert not f.cmd.armed and np.hypot(*f.vehicle.p[:2]) < max(offset_m, 0.0) + 0.2


@pytest.mark.parametrize("section, field, value", [("failsafe", "geofence_action", 6),
                                                   ("failsafe", "geofence_max_hor_dist_m", -1.0),
                                                   ("commander", "rtl_cone_angle_deg", 91),
                                                   ("commander", "rtl_min_dist_m", -0.5)])
def test_bad_geofence_and_return_settings_name_their_field(section, field, value):
    from autopilot.config import load_config

    with pytest.raises(Exception) as err:
        load_config(overrides={section: {field: value}})
    assert field in str(err.value)
