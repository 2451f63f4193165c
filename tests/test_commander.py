"""Commander state machine flown against a simple vehicle: a point mass that tracks the reference with lag.

The vehicle is an ideal tracker with a PD law (it lags the reference), a thrust it reports back (m (g − a_z),
clipped at 0: on the ground a reference below the ground drives it to zero) and flat ground at z = 0.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.config import load_config
from autopilot.guidance.geo import GeoOrigin, ned_to_geodetic
from autopilot.vehicle.commander import ACCEPTED, DENIED, TEMPORARILY_REJECTED, Commander
from autopilot.vehicle.landed import LandedDetector
from autopilot.vehicle.mission import MavCmd, MavFrame, Mission, MissionItem, MissionState
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.types import CommanderInputs, Output, VehicleEstimate

G = 9.81
DT = 0.01
ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
ON_GROUND, IN_AIR = mavlink.MAV_LANDED_STATE_ON_GROUND, mavlink.MAV_LANDED_STATE_IN_AIR
TAKEOFF, LANDING = mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_LANDING


class SimpleVehicle:
    """Point mass (2 kg, as the plant) following the reference through a PD law; flat ground at z = 0."""

    def __init__(self, mass_kg: float = 2.0, kp: float = 4.0, kd: float = 4.0):
        self.m, self.kp, self.kd = mass_kg, kp, kd
        self.p, self.v, self.yaw, self.thrust = np.zeros(3), np.zeros(3), 0.0, 0.0

    def estimate(self) -> VehicleEstimate:
        return VehicleEstimate(self.p.copy(), self.v.copy(), self.yaw)

    def step(self, sp) -> None:
        if sp.output is Output.CLOSED_LOOP:
            r = sp.reference
            a = (r.acceleration_ned_mps2 + self.kp * (r.position_ned_m - self.p)
                 + self.kd * (r.velocity_ned_mps - self.v))
            self.thrust = float(np.clip(self.m * (G - a[2]), 0.0, 40.0))
            self.yaw += (r.yaw_rad - self.yaw) * 0.05
        elif sp.output is Output.OPEN_LOOP:  # level, collective thrust only: no horizontal control
            self.thrust, a = sp.open_loop_thrust_n, np.zeros(3)
        else:
            self.thrust, a = 0.0, np.zeros(3)
        a = np.array([a[0], a[1], G - self.thrust / self.m])
        self.v = self.v + a * DT
        self.p = self.p + self.v * DT
        if self.p[2] >= 0.0:  # ground contact: no sinking, no sliding
            self.p[2] = 0.0
            self.v[:] = 0.0


class Flight:
    """Commander + vehicle, ticked at 100 Hz; keeps every Setpoint and the events."""

    def __init__(self, overrides: dict | None = None, mission=(), gcs: bool = True):
        self.config = load_config(overrides=overrides or {})
        self.cmd = Commander(self.config, ORIGIN)
        self.vehicle = SimpleVehicle()
        self.inputs = CommanderInputs(gcs_link_alive=gcs)
        self.cmd.mission.replace(Mission(tuple(mission)))
        self.t = 0.0
        self.log: list = []
        self.texts: list[str] = []
        self.reached: list[tuple[float, int]] = []
        self.frozen_estimate: VehicleEstimate | None = None  # the app's last estimate while sensors are lost
        self.run(0.5)

    def run(self, duration_s: float, until=None) -> None:
        for _ in range(int(round(duration_s / DT))):
            self.inputs.thrust_n = self.vehicle.thrust
            est = self.frozen_estimate or self.vehicle.estimate()
            sp = self.cmd.update(self.t, est, self.inputs)
            self.texts += [e.text for e in sp.events]
            self.reached += [(self.t, s) for s in self.cmd.mission.drain_reached()]
            self.log.append((self.t, sp, self.vehicle.p.copy()))
            self.vehicle.step(sp)
            self.t += DT
            if until is not None and until(sp):
                return

    def takeoff(self, alt_m: float = 5.0) -> None:
        assert self.cmd.arm() == ACCEPTED
        assert self.cmd.takeoff(alt_m) == ACCEPTED
        self.run(30.0, until=lambda sp: sp.mode is FlightMode.HOLD)
        self.run(2.0)

    def states(self) -> list[int]:
        """Landed states in order, consecutive repeats removed."""
        out: list[int] = []
        for _, sp, _ in self.log:
            if not out or out[-1] != sp.landed_state:
                out.append(sp.landed_state)
        return out

    def max_closed_loop_steps(self) -> tuple[float, float]:
        """Largest per-tick change of the position and velocity references while flying closed loop (but into
        a Hold: it takes over from the vehicle's estimate, a step of the tracking error, see hold_entries)."""
        dp = dv = 0.0
        for (_, a, _), (_, b, _) in zip(self.log, self.log[1:]):
            if a.output is Output.CLOSED_LOOP and b.output is Output.CLOSED_LOOP and not (
                    b.mode is FlightMode.HOLD and a.mode is not FlightMode.HOLD):
                dp = max(dp, float(np.abs(b.reference.position_ned_m - a.reference.position_ned_m).max()))
                dv = max(dv, float(np.abs(b.reference.velocity_ned_mps - a.reference.velocity_ned_mps).max()))
        return dp, dv


def hold_entries(flight: Flight) -> list[tuple[np.ndarray, np.ndarray]]:
    """(reference position, vehicle position) at each tick that entered Hold in the air."""
    return [(b.reference.position_ned_m, p) for (_, a, _), (_, b, p) in zip(flight.log, flight.log[1:])
            if b.mode is FlightMode.HOLD and a.mode is not FlightMode.HOLD and b.output is Output.CLOSED_LOOP]


def waypoint(n_m: float, e_m: float, alt_m: float, hold_s: float = 0.0, radius_m: float = 1.0,
             yaw_deg: float = math.nan) -> MissionItem:
    lat, lon, _ = ned_to_geodetic(ORIGIN, [n_m, e_m, 0.0])
    return MissionItem(MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL_RELATIVE_ALT_INT, hold_s, radius_m, 0.0, yaw_deg,
                       lat, lon, alt_m)


def numbered(*items: MissionItem) -> tuple[MissionItem, ...]:
    return tuple(dataclasses.replace(it, seq=i) for i, it in enumerate(items))


def assert_smooth(flight: Flight) -> None:
    gp = flight.config.guidance
    dp, dv = flight.max_closed_loop_steps()
    assert dp <= max(gp.cruise_speed_mps, gp.climb_speed_mps, gp.descent_speed_mps) * DT * 1.01
    assert dv <= max(gp.acc_hor_mps2, gp.acc_vert_mps2) * DT * 1.01


# ------------------------------------------------------------------------------------------------- arming
def test_arming_checks_and_force():
    cmd = Commander(load_config(), ORIGIN)
    assert cmd.arm() == DENIED and cmd.arm(force=True) == DENIED  # no estimate at all yet
    est = VehicleEstimate(np.zeros(3), np.zeros(3), 0.0)
    cmd.update(0.0, est, CommanderInputs(sensors_alive=False))
    assert cmd.arm() == DENIED and not cmd.armed
    assert cmd.prearm_failure() == "sensor data lost"
    assert cmd.arm(force=True) == ACCEPTED and cmd.armed  # 21196 skips the checks
    assert cmd.disarm() == ACCEPTED

    cmd = Commander(load_config(), ORIGIN)
    falling = VehicleEstimate(np.array([0.0, 0.0, -20.0]), np.array([0.0, 0.0, 4.0]), 0.0)
    sp = cmd.update(0.0, falling, CommanderInputs())
    assert cmd.prearm_failure() == "not landed" and cmd.arm() == DENIED
    assert "Arming denied: not landed" in [e.text for e in cmd.update(0.01, falling, CommanderInputs()).events]

    cmd = Commander(load_config(), ORIGIN)
    cmd.update(0.0, est, CommanderInputs(battery_remaining=0.10))
    assert cmd.prearm_failure() == "battery low" and cmd.arm() == DENIED and cmd.arm(force=True) == ACCEPTED


def test_takeoff_disarmed_waits_for_arming_then_climbs_and_disarm_needs_ground():
    f = Flight()
    # QGroundControl's takeoff: NAV_TAKEOFF while disarmed selects Takeoff, nothing moves until the arm
    assert f.cmd.takeoff(5.0) == ACCEPTED and not f.cmd.armed and f.cmd.mode is FlightMode.TAKEOFF
    f.run(1.0)
    assert f.vehicle.p[2] == 0.0 and not f.cmd.armed
    assert f.cmd.arm() == ACCEPTED
    f.run(15.0, until=lambda sp: sp.mode is FlightMode.HOLD)
    assert f.cmd.mode is FlightMode.HOLD and f.vehicle.p[2] == pytest.approx(-5.0, abs=0.3)
    assert f.cmd.takeoff(0.0) == DENIED and f.cmd.takeoff(1e6) == DENIED and f.cmd.takeoff(math.inf) == DENIED
    assert f.cmd.disarm() == DENIED and f.cmd.armed
    f.run(DT)  # command events go out with the next tick's Setpoint
    assert "Disarming denied: not landed" in f.texts
    assert f.cmd.disarm(force=True) == ACCEPTED and not f.cmd.armed  # MAVSDK's kill
    f.run(3.0)
    assert f.vehicle.p[2] == 0.0  # fell


def test_armed_but_never_taking_off_disarms_after_the_preflight_delay():
    f = Flight()
    assert f.cmd.arm() == ACCEPTED
    f.run(5.0)
    assert f.cmd.armed and f.log[-1][1].output is Output.IDLE
    f.run(6.0)
    assert not f.cmd.armed and "Disarmed: no takeoff" in f.texts


# ------------------------------------------------------------------------------------------------ takeoff
def test_takeoff_climbs_to_the_altitude_then_holds():
    f = Flight()
    f.takeoff(5.0)
    assert f.cmd.mode is FlightMode.HOLD and "Takeoff complete" in f.texts
    assert f.vehicle.p == pytest.approx([0.0, 0.0, -5.0], abs=0.05)
    assert f.states() == [ON_GROUND, TAKEOFF, IN_AIR]
    climb = [-sp.reference.velocity_ned_mps[2] for _, sp, _ in f.log]
    assert max(climb) == pytest.approx(f.config.commander.takeoff_speed_mps)
    assert_smooth(f)
    f.run(30.0)  # a long hover is never mistaken for a landing
    assert f.cmd.in_air and f.vehicle.p[2] == pytest.approx(-5.0, abs=0.01)
    assert f.cmd.hover_thrust_n == pytest.approx(2.0 * G, rel=0.01)  # learned (nominal mass says 1.75 kg)


def test_takeoff_default_altitude_and_amsl():
    f = Flight()
    f.cmd.arm()
    assert f.cmd.takeoff(math.nan) == ACCEPTED
    f.run(20.0, until=lambda sp: sp.mode is FlightMode.HOLD)
    assert -f.vehicle.p[2] == pytest.approx(f.config.commander.takeoff_alt_m, abs=0.1)
    assert f.cmd.takeoff(ORIGIN.alt_amsl_m + 8.0, amsl=True) == ACCEPTED  # PX4 reads param7 as AMSL
    f.run(20.0, until=lambda sp: sp.mode is FlightMode.HOLD)
    assert -f.vehicle.p[2] == pytest.approx(8.0, abs=0.1)
    assert f.cmd.takeoff(-3.0) == DENIED


# ------------------------------------------------------------------------------------------------ mission
def test_mission_of_waypoints_runs_in_order_with_hold_times_and_ends_in_hold():
    mission = numbered(waypoint(20.0, 0.0, 10.0, hold_s=2.0),
                       MissionItem(MavCmd.DO_CHANGE_SPEED, MavFrame.MISSION, 1.0, 2.0, -1.0, 0.0),
                       waypoint(20.0, 15.0, 10.0, hold_s=0.5, yaw_deg=-90.0),
                       MissionItem(MavCmd.NAV_LOITER_TIME, MavFrame.GLOBAL_RELATIVE_ALT_INT, 3.0, 0.0, 0.0, 0.0,
                                   math.nan, math.nan, 6.0),
                       MissionItem(MavCmd.NAV_DELAY, MavFrame.MISSION, 1.5, -1.0, -1.0, -1.0),
                       waypoint(0.0, 0.0, 6.0))
    f = Flight(mission=mission)
    sp = f.log[-1][1]
    assert f.cmd.mission.state is MissionState.NOT_STARTED and len(f.cmd.mission) == 6
    assert f.cmd.arm() == ACCEPTED
    assert f.cmd.mission_start(0) == ACCEPTED  # as MAVSDK/QGC: no takeoff item, the commander climbs first
    f.run(150.0, until=lambda sp: f.cmd.mission.state is MissionState.COMPLETE)
    f.run(1.0)
    assert [s for _, s in f.reached] == [0, 1, 2, 3, 4, 5]
    times = dict((s, t) for t, s in f.reached)  # reached once complete (after its hold), as PX4
    wp0 = np.array([20.0, 0.0, -10.0])
    arrival = next(t for t, sp, pos in f.log if np.allclose(sp.reference.position_ned_m, wp0, atol=1e-9)
                   and not sp.reference.velocity_ned_mps.any() and np.linalg.norm(pos - wp0) <= 1.0)
    assert times[0] - arrival == pytest.approx(2.0, abs=0.02)  # hold time at waypoint 0
    assert times[1] == times[0]  # DO_CHANGE_SPEED: done at once
    assert times[4] - times[3] == pytest.approx(1.5, abs=0.02)  # the delay
    assert times[3] - times[2] > 3.0  # fly to the loiter point, loiter 3 s
    assert f.cmd.mode is FlightMode.HOLD and f.cmd.in_air and "Mission finished" in f.texts
    assert f.vehicle.p == pytest.approx([0.0, 0.0, -6.0], abs=0.05)
    # each waypoint was reached where it is (acceptance radius 1 m) and the legs after DO_CHANGE_SPEED are slower
    for t, s in f.reached:
        if mission[s].command == MavCmd.NAV_WAYPOINT:
            p = next(pos for tt, _, pos in f.log if tt >= t)
            target = [{0: 20.0, 2: 20.0, 5: 0.0}[s], {0: 0.0, 2: 15.0, 5: 0.0}[s], -mission[s].z_alt]
            assert np.linalg.norm(p - target) <= 1.0
    after = [math.hypot(*sp.reference.velocity_ned_mps[:2]) for t, sp, _ in f.log if t > times[1]]
    before = [math.hypot(*sp.reference.velocity_ned_mps[:2]) for t, sp, _ in f.log if t < times[0]]
    assert max(before) == pytest.approx(5.0) and max(after) == pytest.approx(2.0)
    yaw_at_2 = next(sp.reference.yaw_rad for t, sp, _ in f.log if t >= times[2])
    assert math.remainder(yaw_at_2 + math.pi / 2, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)
    assert_smooth(f)


def test_mission_with_takeoff_and_land_items_lands_and_disarms():
    mission = numbered(MissionItem(MavCmd.NAV_TAKEOFF, MavFrame.GLOBAL_RELATIVE_ALT_INT, 0.0, 0.0, 0.0, math.nan,
                                   0.0, 0.0, 8.0),
                       waypoint(10.0, 10.0, 8.0),
                       MissionItem(MavCmd.NAV_LAND, MavFrame.GLOBAL_RELATIVE_ALT_INT, 0.0, 0.0, 0.0, math.nan,
                                   *ned_to_geodetic(ORIGIN, [15.0, 10.0, 0.0])[:2], 0.0))
    f = Flight(mission=mission)
    f.cmd.arm()
    assert f.cmd.set_mode(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4) == ACCEPTED  # MAVSDK start_mission
    f.run(120.0, until=lambda sp: not sp.armed)
    assert [s for _, s in f.reached] == [0, 1, 2]
    assert not f.cmd.armed and f.cmd.mission.state is MissionState.COMPLETE
    assert f.vehicle.p == pytest.approx([15.0, 10.0, 0.0], abs=0.1)
    assert f.states() == [ON_GROUND, TAKEOFF, IN_AIR, LANDING, ON_GROUND]
    touchdown = next(t for t, sp, _ in f.log if sp.output is Output.IDLE and t > 5.0)
    disarmed = next(t for t, sp, _ in f.log if not sp.armed and t > 5.0)
    assert disarmed - touchdown == pytest.approx(f.config.commander.disarm_land_s, abs=0.02)
    assert_smooth(f)


def test_mission_control_pause_resume_set_current_and_errors():
    mission = numbered(waypoint(30.0, 0.0, 10.0), waypoint(30.0, 30.0, 10.0), waypoint(0.0, 30.0, 10.0))
    f = Flight(mission=mission)
    assert f.cmd.mission_start(5) == DENIED and f.cmd.mission_start(math.nan) == DENIED
    f.cmd.arm()
    f.cmd.mission_start(0)
    f.run(8.0)
    assert f.cmd.set_mode(1, 4, 3) == ACCEPTED  # Hold: pauses, brakes from where the vehicle is
    assert f.cmd.mission.state is MissionState.PAUSED
    f.run(5.0)
    (ref, vehicle), = hold_entries(f)
    assert ref == pytest.approx(vehicle, abs=1e-3)  # the estimate (one tick of braking on), not the reference
    held = f.vehicle.p.copy()
    f.run(3.0)
    assert f.vehicle.p == pytest.approx(held, abs=0.05)
    assert f.cmd.set_mission_current(2) == ACCEPTED and f.cmd.set_mission_current(3) == DENIED
    assert f.cmd.set_mode(1, 4, 4) == ACCEPTED  # resume: at item 2 now
    f.run(60.0, until=lambda sp: f.cmd.mission.state is MissionState.COMPLETE)
    assert [s for _, s in f.reached] == [2]
    assert_smooth(f)
    # an uploaded replacement restarts at item 0; a cleared mission stops Mission mode
    f.cmd.mission.replace(Mission(numbered(waypoint(5.0, 5.0, 5.0))))
    f.run(0.1)
    assert f.cmd.mission.state is MissionState.NOT_STARTED and f.cmd.mission.current == 0
    f.cmd.mission.replace(Mission())
    f.run(0.1)
    assert f.cmd.request_mode(FlightMode.MISSION) == DENIED


def test_mission_rtl_item_returns_and_lands_without_a_reached_event():
    mission = numbered(waypoint(15.0, 0.0, 5.0),
                       MissionItem(MavCmd.NAV_RETURN_TO_LAUNCH, MavFrame.MISSION))
    f = Flight(mission=mission, overrides={"commander": {"rtl_return_alt_m": 12.0}})
    f.cmd.arm()
    f.cmd.mission_start()
    f.run(200.0, until=lambda sp: not sp.armed)
    assert [s for _, s in f.reached] == [0]  # MAVSDK counts a mission as finished without the RTL's reached
    assert not f.cmd.armed and f.vehicle.p == pytest.approx([0.0, 0.0, 0.0], abs=0.1)
    assert min(pos[2] for _, _, pos in f.log) == pytest.approx(-12.0, abs=0.1)


# -------------------------------------------------------------------------------------------- RTL, land
def test_return_to_launch_climbs_flies_home_and_lands():
    f = Flight(overrides={"commander": {"rtl_return_alt_m": 15.0}})
    f.takeoff(5.0)
    lat, lon, alt = ned_to_geodetic(ORIGIN, [40.0, -30.0, -8.0])
    assert f.cmd.reposition(lat, lon, alt) == ACCEPTED
    f.run(40.0)
    assert f.vehicle.p == pytest.approx([40.0, -30.0, -8.0], abs=0.05)
    assert f.cmd.return_to_launch() == ACCEPTED and f.cmd.mode is FlightMode.RETURN
    start = len(f.log)
    f.run(150.0, until=lambda sp: not sp.armed)
    path = np.array([pos for _, _, pos in f.log[start:]])
    assert path[:, 2].min() == pytest.approx(-15.0, abs=0.1)  # climbed to the return altitude first
    climb_end = np.argmax(path[:, 2] < -14.9)
    assert np.hypot(*(path[climb_end, :2] - [40.0, -30.0])) < 0.5  # ... before leaving
    assert not f.cmd.armed and np.hypot(*f.vehicle.p[:2]) < 0.1 and f.vehicle.p[2] == 0.0
    assert "Returning to launch" in f.texts and "Landed, disarmed" in f.texts
    assert_smooth(f)


def test_land_detection_and_auto_disarm():
    f = Flight()
    f.takeoff(10.0)
    assert f.cmd.land() == ACCEPTED and f.cmd.mode is FlightMode.LAND
    f.run(60.0, until=lambda sp: not sp.armed)
    assert f.states() == [ON_GROUND, TAKEOFF, IN_AIR, LANDING, ON_GROUND]
    descent = [sp.reference.velocity_ned_mps[2] for _, sp, _ in f.log if sp.landed_state == LANDING]
    assert max(descent) == pytest.approx(f.config.guidance.descent_speed_mps)  # fast above land_slow_alt_m
    assert descent[-1] == pytest.approx(f.config.commander.land_speed_mps)  # then the land speed
    assert "Touchdown" in f.texts and f.texts.index("Touchdown") < f.texts.index("Landed, disarmed")
    # disarmed, a re-arm starts from Hold on the ground
    assert f.cmd.mode is FlightMode.HOLD and f.cmd.arm() == ACCEPTED and f.log[-1][1].landed_state == ON_GROUND


def test_landed_detector_needs_low_thrust_rest_and_low_altitude():
    p = load_config().commander
    det = LandedDetector(p)
    det.reset(0.0)
    z = lambda alt: np.array([0.0, 0.0, -alt])  # noqa: E731
    still = np.zeros(3)
    assert not det.update(0.0, armed=True, position_ned_m=z(1.0), velocity_ned_mps=still, thrust_n=19.0,
                          hover_thrust_n=19.6, home_z_m=0.0)  # climbed 1 m: in air
    for k in range(300):  # hovering at full thrust: not landed
        assert not det.update(k * DT, armed=True, position_ned_m=z(1.0), velocity_ned_mps=still, thrust_n=19.0,
                              hover_thrust_n=19.6, home_z_m=0.0)
    for k in range(300):  # low thrust but 10 m up (an updraft): not landed
        assert not det.update(3 + k * DT, armed=True, position_ned_m=z(10.0), velocity_ned_mps=still,
                              thrust_n=2.0, hover_thrust_n=19.6, home_z_m=0.0)
    landed_at = None
    for k in range(300):  # on the ground pushing down
        if det.update(6 + k * DT, armed=True, position_ned_m=z(0.0), velocity_ned_mps=still, thrust_n=2.0,
                      hover_thrust_n=19.6, home_z_m=0.0) and landed_at is None:
            landed_at = k * DT
    assert landed_at == pytest.approx(p.land_detect_s, abs=1.5 * DT)


# ------------------------------------------------------------------------------------------------ failsafes
@pytest.mark.parametrize("action,mode", [(2, FlightMode.RETURN), (3, FlightMode.LAND), (1, FlightMode.HOLD),
                                         (0, FlightMode.MISSION)])
def test_gcs_loss_triggers_the_configured_action_once(action, mode):
    mission = numbered(waypoint(40.0, 0.0, 8.0), waypoint(0.0, 0.0, 8.0))
    f = Flight(mission=mission, overrides={"failsafe": {"gcs_loss_action": action}})
    f.cmd.arm()
    f.cmd.mission_start()
    f.run(6.0)
    f.inputs.gcs_link_alive = False
    f.run(5.0)
    assert f.cmd.mode is mode
    lost = [t for t in f.texts if t.startswith("Failsafe: GCS link lost")]
    assert len(lost) == 1
    assert lost[0] == "Failsafe: GCS link lost" + {0: "", 1: ", holding", 2: ", returning", 3: ", landing"}[action]
    status = f.log[-1][1].system_status
    assert status == (mavlink.MAV_STATE_CRITICAL if action else mavlink.MAV_STATE_ACTIVE)
    f.inputs.gcs_link_alive = True
    f.run(0.1)
    assert "GCS link regained" in f.texts and f.log[-1][1].system_status == mavlink.MAV_STATE_ACTIVE


def test_a_gcs_loss_while_already_returning_is_announced_without_an_action():
    f = Flight(overrides={"failsafe": {"gcs_loss_action": 2}})
    f.takeoff(5.0)
    f.run(3.0)
    f.cmd.return_to_launch()
    f.run(0.5)
    f.inputs.gcs_link_alive = False  # e.g. the script that asked for the return exits
    f.run(2.0)
    assert f.cmd.mode is FlightMode.RETURN
    assert [t for t in f.texts if t.startswith("Failsafe: GCS")] == ["Failsafe: GCS link lost"]


def test_no_gcs_failsafe_without_a_gcs_or_on_the_ground():
    f = Flight(gcs=False)  # a script that never sends HEARTBEAT: nothing to lose
    f.takeoff(5.0)
    f.run(3.0)
    assert f.cmd.mode is FlightMode.HOLD and not any("GCS" in t for t in f.texts)
    g = Flight()
    g.cmd.arm()
    g.inputs.gcs_link_alive = False  # lost on the ground: announced, no action ...
    g.run(1.0)
    assert g.texts.count("GCS link lost") == 1 and g.cmd.mode is FlightMode.HOLD
    g.cmd.takeoff(5.0)  # ... until it flies without the link
    g.run(3.0)
    assert g.cmd.mode is FlightMode.RETURN and "Failsafe: GCS link lost, returning" in g.texts


def test_sensor_loss_in_flight_descends_open_loop_then_disarms():
    f = Flight()
    f.takeoff(10.0)
    f.run(10.0)  # hover long enough to learn the hover thrust (the open-loop descent relies on it)
    f.frozen_estimate = f.vehicle.estimate()  # the app keeps handing over the last, stale estimate
    f.inputs.sensors_alive = False
    start = len(f.log)
    f.run(60.0, until=lambda sp: not sp.armed)
    tail = f.log[start:]
    assert tail[0][1].mode is FlightMode.DESCEND and tail[0][1].output is Output.OPEN_LOOP
    assert FlightMode.DESCEND.px4_name == "AUTO.LAND"
    assert [t for t in f.texts if "sensor" in t] == ["Failsafe: sensor data lost, descending"]
    hover = f.cmd.hover_thrust_n
    thrusts = [sp.open_loop_thrust_n for _, sp, _ in tail if sp.output is Output.OPEN_LOOP]
    assert thrusts[0] == pytest.approx(0.9 * hover) and thrusts[-1] == pytest.approx(hover)
    assert all(0.85 * hover < x < 1.01 * hover for x in thrusts)  # gentle: never a cut
    # the vehicle came down at about the descent speed aimed at, reached the ground, then disarmed
    speeds = np.diff([pos[2] for _, _, pos in tail]) / DT
    assert np.max(speeds) == pytest.approx(f.config.failsafe.sensor_loss_descent_mps, rel=0.05)
    assert f.vehicle.p[2] == 0.0 and not f.cmd.armed
    assert f.cmd.arm() == DENIED  # still no sensors


def test_sensor_loss_on_the_ground_disarms_and_recovery_in_flight_lands_closed_loop():
    f = Flight()
    f.cmd.arm()
    f.inputs.sensors_alive = False
    f.run(0.1)
    assert not f.cmd.armed and "Failsafe: sensor data lost, disarming" in f.texts
    g = Flight()
    g.takeoff(10.0)
    g.inputs.sensors_alive = False
    g.run(2.0)
    assert g.cmd.mode is FlightMode.DESCEND and g.cmd.set_mode(1, 4, 3) == TEMPORARILY_REJECTED
    g.inputs.sensors_alive = True
    g.run(0.1)
    assert g.cmd.mode is FlightMode.LAND and g.log[-1][1].output is Output.CLOSED_LOOP
    assert "Sensor data regained" in g.texts
    # the reference takes over from the measured motion (no velocity step at the hand-over)
    ref_v = g.log[-10][1].reference.velocity_ned_mps
    assert ref_v[2] > 0.5
    g.run(60.0, until=lambda sp: not sp.armed)
    assert not g.cmd.armed and g.vehicle.p[2] == 0.0


def test_battery_warnings_and_critical_return():
    f = Flight(overrides={"commander": {"rtl_return_alt_m": 6.0}})
    f.takeoff(5.0)
    f.cmd.reposition(*ned_to_geodetic(ORIGIN, [20.0, 0.0, -5.0]))
    f.run(15.0)
    for remaining in (0.5, 0.2, 0.14, 0.12, 0.06, 0.05):
        f.inputs.battery_remaining = remaining
        f.run(0.5)
    assert [t for t in f.texts if "battery" in t.lower()] == ["Low battery: 14% remaining",
                                                             "Failsafe: battery critical 6%, returning"]
    assert f.cmd.mode is FlightMode.RETURN


# ---------------------------------------------------------------------------------------- other commands
def test_reposition_and_change_speed():
    f = Flight()
    # disarmed: only the mode changes (PX4), the target is ignored
    assert f.cmd.request_mode(FlightMode.TAKEOFF) == ACCEPTED
    assert f.cmd.reposition(ORIGIN.lat_deg, ORIGIN.lon_deg, 500.0) == ACCEPTED and f.cmd.mode is FlightMode.HOLD
    f.run(1.0)
    assert f.vehicle.p[2] == 0.0
    f.takeoff(5.0)
    assert f.cmd.change_speed(3.0, 1) == ACCEPTED
    lat, lon, _ = ned_to_geodetic(ORIGIN, [0.0, 50.0, 0.0])
    assert f.cmd.reposition(lat, lon, math.nan, math.radians(45.0)) == ACCEPTED
    f.run(40.0)
    speeds = [math.hypot(*sp.reference.velocity_ned_mps[:2]) for _, sp, _ in f.log]
    assert max(speeds) == pytest.approx(3.0)
    assert f.vehicle.p == pytest.approx([0.0, 50.0, -5.0], abs=0.05)
    assert math.remainder(f.log[-1][1].reference.yaw_rad - math.radians(45.0), 2 * math.pi) == pytest.approx(0.0)
    assert f.cmd.reposition(math.nan, math.nan, 12.0, relative_alt=True, speed_mps=50.0) == ACCEPTED
    f.run(10.0)
    assert f.vehicle.p[2] == pytest.approx(-12.0, abs=0.05)
    assert f.cmd.reposition(95.0, 0.0, 500.0) == DENIED
    assert f.cmd.change_speed(-2.0, 1) == ACCEPTED and f.cmd.guidance.cruise_speed_mps == 5.0
    assert f.cmd.change_speed(0.0, 1) == DENIED and f.cmd.change_speed(2.0, 7) == DENIED
    assert f.cmd.change_speed(math.nan, 1) == DENIED and f.cmd.change_speed(-1.0, 1) == ACCEPTED
    assert f.cmd.change_speed(99.0, 1) == ACCEPTED and f.cmd.guidance.cruise_speed_mps == 12.0  # capped
    assert_smooth(f)


def test_parameters_apply_live():
    f = Flight()
    f.takeoff(5.0)
    f.cmd.reconfigure(load_config(overrides={"guidance": {"cruise_speed_mps": 2.5},
                                             "failsafe": {"gcs_loss_action": 3}}))
    f.cmd.reposition(*ned_to_geodetic(ORIGIN, [30.0, 0.0, -5.0]))
    f.run(20.0)
    assert max(math.hypot(*sp.reference.velocity_ned_mps[:2]) for _, sp, _ in f.log) == pytest.approx(2.5)
    f.inputs.gcs_link_alive = False
    f.run(0.1)
    assert f.cmd.mode is FlightMode.LAND


# ---------------------------------------------------------------------------------------- PX4 commands
def _yaw_error_to(f: Flight, point_ned) -> float:
    p = f.vehicle.p
    bearing = math.atan2(point_ned[1] - p[1], point_ned[0] - p[0])
    return abs(math.remainder(f.log[-1][1].reference.yaw_rad - bearing, 2 * math.pi))


def test_takeoff_amsl_never_descends_in_the_air():
    f = Flight()
    assert f.cmd.takeoff(ORIGIN.alt_amsl_m + 4.0, amsl=True) == ACCEPTED  # QGC: p7 AMSL, disarmed
    assert f.cmd.arm() == ACCEPTED
    f.run(20.0, until=lambda sp: sp.mode is FlightMode.HOLD)
    assert f.vehicle.p[2] == pytest.approx(-4.0, abs=0.3)
    assert f.cmd.takeoff(ORIGIN.alt_amsl_m + 2.0, amsl=True) == ACCEPTED  # lower than here: stays up
    f.run(5.0)
    assert f.vehicle.p[2] == pytest.approx(-4.0, abs=0.3)
    assert f.cmd.takeoff(ORIGIN.alt_amsl_m - 1.0, amsl=True) == DENIED  # below home (a relative p7 misread)
    assert f.cmd.takeoff(1e38, amsl=True) == DENIED


def test_reposition_bounds_pause_and_a_goto_right_after_takeoff():
    f = Flight()
    assert f.cmd.arm() == ACCEPTED and f.cmd.takeoff(10.0) == ACCEPTED
    f.run(0.3)  # still climbing off the ground (MAVSDK's goto comes 1 s after takeoff())
    lat, lon, _ = ned_to_geodetic(ORIGIN, [20.0, 0.0, 0.0])
    assert f.cmd.reposition(lat, lon, 1e38) == DENIED and f.cmd.reposition(lat, lon, 1e6, relative_alt=True) == DENIED
    far = ned_to_geodetic(ORIGIN, [30_000.0, 0.0, 0.0])
    assert f.cmd.reposition(far[0], far[1], math.nan) == DENIED and f.cmd.mode is FlightMode.TAKEOFF
    assert f.cmd.reposition(lat, lon, ORIGIN.alt_amsl_m + 8.0, math.radians(90.0)) == ACCEPTED
    f.run(30.0)
    assert f.cmd.mode is FlightMode.HOLD and f.vehicle.p == pytest.approx([20.0, 0.0, -8.0], abs=0.1)
    assert math.remainder(f.log[-1][1].reference.yaw_rad - math.pi / 2, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)
    # Pause (all NaN) while flying back: brakes from where the vehicle is and holds near there
    home = ned_to_geodetic(ORIGIN, [0.0, 0.0, 0.0])
    assert f.cmd.reposition(home[0], home[1], math.nan, speed_mps=2.0) == ACCEPTED
    f.run(4.0)
    n0 = float(f.vehicle.p[0])
    assert f.cmd.reposition(math.nan, math.nan, math.nan) == ACCEPTED
    f.run(8.0)
    # braking from 2 m/s at 2 m/s² takes π v² / (4 a) = 1.6 m
    assert float(f.vehicle.p[0]) == pytest.approx(n0 - math.pi * 4.0 / 8.0, abs=0.3)
    assert_smooth(f)


def test_loiter_unlimited_pause_continue_roi_and_set_home():
    mission = numbered(waypoint(40.0, 0.0, 8.0), waypoint(40.0, 40.0, 8.0))
    f = Flight(mission=mission)
    assert f.cmd.pause_continue(1) == DENIED  # nothing paused
    f.cmd.arm()
    f.cmd.mission_start(0)
    f.run(10.0)
    assert f.cmd.pause_continue(0) == ACCEPTED and f.cmd.mode is FlightMode.HOLD
    f.run(6.0)
    held = f.vehicle.p.copy()
    f.run(2.0)
    assert f.vehicle.p == pytest.approx(held, abs=0.05)
    assert f.cmd.pause_continue(1) == ACCEPTED and f.cmd.mode is FlightMode.MISSION
    f.run(60.0, until=lambda sp: f.cmd.mission.state is MissionState.COMPLETE)
    assert [s for _, s in f.reached] == [0, 1]
    # ROI: faced in Hold, cleared by ROI_NONE
    roi = ned_to_geodetic(ORIGIN, [0.0, 80.0, 0.0])
    assert f.cmd.set_roi(roi[0], roi[1], ORIGIN.alt_amsl_m) == ACCEPTED
    f.run(6.0)
    assert _yaw_error_to(f, (0.0, 80.0)) < math.radians(1.5)
    assert f.cmd.set_roi() == ACCEPTED and f.cmd.nav.roi_ned_m is None
    # NAV_LOITER_UNLIM all zeros (pymavlink's set_mode_loiter): Hold here; with a position: there
    assert f.cmd.loiter_unlimited(0.0, 0.0, 0.0) == ACCEPTED and f.cmd.mode is FlightMode.HOLD
    spot = ned_to_geodetic(ORIGIN, [40.0, 30.0, 0.0])
    assert f.cmd.loiter_unlimited(spot[0], spot[1], math.nan) == ACCEPTED
    f.run(15.0)
    assert f.vehicle.p == pytest.approx([40.0, 30.0, -8.0], abs=0.1)
    # DO_SET_HOME: here (p1 1) or a point; NaN → DENIED; RTL goes to the new home
    assert f.cmd.set_home(0, math.nan, 8.5, 488.0) == DENIED
    assert f.cmd.set_home(1, math.nan, math.nan, math.nan) == ACCEPTED
    assert f.cmd.home_ned_m == pytest.approx(f.vehicle.p, abs=1e-6)
    new_home = ned_to_geodetic(ORIGIN, [10.0, 10.0, 0.0])
    assert f.cmd.set_home(0, *new_home) == ACCEPTED
    assert f.cmd.return_to_launch() == ACCEPTED
    f.run(90.0, until=lambda sp: not sp.armed)
    assert f.vehicle.p == pytest.approx([10.0, 10.0, 0.0], abs=0.2)
    assert_smooth(f)


def test_a_wpl_files_home_line_uploaded_as_item_0_is_not_flown():
    """MAVProxy's ``wp load`` uploads a QGC WPL 110 file's line 0 (home: frame GLOBAL, current 1, ground AMSL)
    as item 0: it is recognised as the planned home, the mission starts at item 1 (no descent to the ground)."""
    home_item = MissionItem(MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL, 0.0, 0.0, 0.0, 0.0, ORIGIN.lat_deg, ORIGIN.lon_deg,
                            ORIGIN.alt_amsl_m, current=True)
    takeoff = MissionItem(MavCmd.NAV_TAKEOFF, MavFrame.GLOBAL_RELATIVE_ALT, param4=math.nan, x_lat=ORIGIN.lat_deg,
                          y_lon=ORIGIN.lon_deg, z_alt=6.0)
    f = Flight(mission=numbered(home_item, takeoff, waypoint(20.0, 0.0, 6.0)))
    f.cmd.arm()
    assert f.cmd.mission_start(0) == ACCEPTED
    f.run(60.0, until=lambda sp: f.cmd.mission.state is MissionState.COMPLETE)
    assert [s for _, s in f.reached] == [1, 2]
    first_up = next(i for i, (_, _, p) in enumerate(f.log) if p[2] < -5.9)
    assert min(-p[2] for _, _, p in f.log[first_up:]) > 5.0  # never back down to the ground
    # the same line 0 away from home (or not marked current) is an ordinary item
    moved = dataclasses.replace(home_item, x_lat=ned_to_geodetic(ORIGIN, [30.0, 0.0, 0.0])[0])
    g = Flight(mission=numbered(moved, waypoint(20.0, 0.0, 6.0)))
    g.cmd.arm()
    g.cmd.mission_start(0)
    g.run(3.0)
    assert g.cmd.mission.current == 0


def test_an_roi_is_faced_on_the_orbit_and_the_yaw_never_steps():
    f = Flight()
    f.takeoff(5.0)
    centre = ned_to_geodetic(ORIGIN, [0.0, 10.0, 0.0])
    assert f.cmd.orbit(5.0, 1.0, 0.0, centre[0], centre[1], ORIGIN.alt_amsl_m + 5.0) == ACCEPTED
    f.run(25.0)
    assert f.cmd.mode is FlightMode.ORBIT
    roi = ned_to_geodetic(ORIGIN, [40.0, 10.0, 0.0])
    assert f.cmd.set_roi(roi[0], roi[1], ORIGIN.alt_amsl_m) == ACCEPTED
    start = len(f.log)
    f.run(10.0)
    assert _yaw_error_to(f, (40.0, 10.0)) < math.radians(2.0)
    assert f.cmd.set_roi() == ACCEPTED
    f.run(3.0)
    yaws = [sp.reference.yaw_rad for _, sp, _ in f.log[start - 1:]]
    rate_max = f.config.guidance.yaw_rate_max_rad_s
    assert max(abs(b - a) for a, b in zip(yaws, yaws[1:])) <= rate_max * DT * 1.01  # set and cleared: no step
    assert abs(yaws[-1] - yaws[-50]) < 1e-6  # cleared: the heading is held
