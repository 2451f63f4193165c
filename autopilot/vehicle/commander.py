"""Commander: arming, mode selection and failsafe arbitration (pure logic, no clock) — PX4's commander.

The vehicle calls :meth:`Commander.update` once per control tick with the time, the estimate and the
:class:`~autopilot.vehicle.types.CommanderInputs`; it returns a :class:`~autopilot.vehicle.types.Setpoint`.
What the vehicle flies within a mode is the job of that mode's object (:mod:`autopilot.vehicle.navigator`,
PX4's navigator): the commander activates it, runs it once per tick and follows the transition it asks for.
The MAVLink services call the command methods (``arm``, ``takeoff``, ``request_mode``, …) between ticks; each
returns a MAV_RESULT and acts at the time of the last tick. docs/commander.md describes the modes and failsafes.

One tick: learn the hover thrust → landed detection → failsafes and the geofence (may switch mode or disarm) →
touchdown (the mode decides) → a pending scripted scenario arms → the active mode runs → auto-disarm → the Setpoint.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.config import AutopilotConfig
from autopilot.guidance.geo import GeoOrigin, geodetic_to_ned, ned_to_geodetic
from autopilot.mathutil import wrap_pi
from autopilot.vehicle.failsafe import FailsafeAction, FailsafeEvent, FailsafeMonitor
from autopilot.vehicle.geofence import GeofenceMonitor, fence_violation
from autopilot.vehicle.hover_thrust import MAX_SPEED_MPS, HoverThrustEstimator
from autopilot.vehicle.landed import LandedDetector
from autopilot.vehicle.mission import MissionExecutor, MissionState, whole_number
from autopilot.vehicle.modes import FlightMode, Px4MainMode, Px4PosctlSubMode, mode_from_px4
from autopilot.vehicle.navigator import (DISARM, DescendMode, HoldMode, LandMode, MissionMode, Navigator,
                                         NavigatorMode, OffboardMode, OrbitMode, PositionMode, ReferenceSource,
                                         ReturnMode, SetpointStream, StreamedOffboardMode, TakeoffMode)
from autopilot.vehicle.navigator.base import CRITICAL, INFO, WARNING
from autopilot.vehicle.navigator.mission import MAX_ITEM_DISTANCE_M
from autopilot.vehicle.navigator.offboard import AttitudeSetpoint, OffboardTarget, local_target
from autopilot.vehicle.navigator.orbit import OrbitRequest, orbit_request
from autopilot.vehicle.navigator.position import Sticks
from autopilot.vehicle.types import CommanderInputs, MissionProgress, Output, Setpoint, VehicleEstimate

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED

#: COMPONENT_ARM_DISARM param2 that skips the pre-arm checks / forces a disarm in the air.
FORCE_MAGIC = 21196
# hot-path aliases (an Enum member looked up on its class costs more than a module global)
_OFF, _IDLE, _CLOSED_LOOP, _OPEN_LOOP = Output.OFF, Output.IDLE, Output.CLOSED_LOOP, Output.OPEN_LOOP
_DESCEND, _OFFBOARD, _POSCTL = FlightMode.DESCEND, FlightMode.OFFBOARD, FlightMode.POSCTL
_POSCTL_SLOW = Px4PosctlSubMode.SLOW
#: Stream-loss failsafe actions (FailsafeParams numbering, as NAV_DLL_ACT): the mode each leads to.
_STREAM_LOSS_MODES = {1: FlightMode.HOLD, 2: FlightMode.RETURN, 3: FlightMode.LAND}
_STREAM_LOSS_VERBS = {0: "", 1: ", holding", 2: ", returning", 3: ", landing"}
#: GF_ACTION (PX4's values) → the failsafe action; 4 Terminate is flown as Land (docs/geofence.md).
_GEOFENCE_ACTIONS = {1: FailsafeAction.NONE, 2: FailsafeAction.HOLD, 3: FailsafeAction.RETURN,
                     4: FailsafeAction.LAND, 5: FailsafeAction.LAND}
#: Highest takeoff / reposition / ROI altitude accepted (m above home).
MAX_TAKEOFF_ALT_M = 10_000.0
#: The ROI is faced in these modes (PX4: the auto modes), while flying closed loop.
_ROI_MODES = (FlightMode.HOLD, FlightMode.MISSION)
#: The heading re-plans towards the ROI when its bearing moved by more than this (rad).
_ROI_REPLAN_RAD = math.radians(1.0)


class Commander:
    """``update(t_s, estimate, inputs) -> Setpoint``; command methods return MAV_RESULT values."""

    def __init__(self, config: AutopilotConfig, origin: GeoOrigin | None = None,
                 mission: MissionExecutor | None = None):
        self.config = config
        self.hover = HoverThrustEstimator(config.vehicle.mass_kg * config.vehicle.gravity_mps2)
        self.nav = Navigator(config, mission if mission is not None else MissionExecutor(), self.hover, origin)
        self.landed = LandedDetector(config.commander)
        self.failsafe = FailsafeMonitor(config.failsafe)
        self.geofence = GeofenceMonitor()
        self.armed = False
        self.mode = FlightMode.HOLD
        self.task: NavigatorMode = HoldMode()
        self.offboard_source: ReferenceSource | None = None  # a scripted scenario
        self.offboard_stream = SetpointStream()  # a ground station's offboard setpoints (OffboardTarget)
        self.sticks = SetpointStream()  # MANUAL_CONTROL (Sticks)
        self._orbit: OrbitRequest | None = None
        self._mission_paused = False  # DO_PAUSE_CONTINUE(0) left the mission for Hold: (1) resumes it
        self._home_commanded = False  # DO_SET_HOME: arming keeps that home (PX4's manual_home)
        self._stream_warned = False  # a stream loss with action "none" was announced
        self._scenario_pending = False
        self._scenario_waiting: str | None = None  # the pre-arm failure last announced while it waits
        self.scenario_finished = False
        self._scenario_task: OffboardMode | None = None  # the Offboard mode object flying the scenario
        self._takeoff_alt_m = config.commander.takeoff_alt_m
        self._flown = False  # in the air since arming
        self._ground_since_s: float | None = None
        self._inputs = CommanderInputs()
        self._started = False
        self._last_reference = None  # the last tick's (hover-thrust learning)

    # ---------------------------------------------------------------------------------------- views
    @property
    def mission(self) -> MissionExecutor:
        return self.nav.mission

    @property
    def guidance(self):
        return self.nav.guidance

    @property
    def origin(self) -> GeoOrigin | None:
        return self.nav.origin

    @property
    def home_ned_m(self) -> np.ndarray | None:
        return self.nav.home_ned_m

    @property
    def hover_thrust_n(self) -> float:
        return self.hover.thrust_n

    @property
    def scenario_time_s(self) -> float | None:
        """Seconds of the scripted scenario flown (at the last tick), None when Offboard is not flying one."""
        task = self._scenario_task
        return task.t_rel_s if task is not None and task is self.task and self.armed else None

    @property
    def in_air(self) -> bool:
        return self.armed and not self.landed.landed

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE (EXTENDED_SYS_STATE; MAVSDK's in_air comes from it)."""
        if not self.armed or self.landed.landed:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        return self.task.landed_hint or mavlink.MAV_LANDED_STATE_IN_AIR

    @property
    def system_status(self) -> int:
        """MAV_STATE for HEARTBEAT.system_status."""
        if not self.armed:
            return mavlink.MAV_STATE_STANDBY
        fs = self.failsafe
        critical = (fs.sensors_lost or fs.control_lost or fs.battery_level >= 2
                    or (fs.gcs_lost and self.config.failsafe.gcs_loss_action != 0))
        return mavlink.MAV_STATE_CRITICAL if critical else mavlink.MAV_STATE_ACTIVE

    def home_geodetic(self) -> tuple[float, float, float] | None:
        """(lat °, lon °, alt m AMSL) of home, for HOME_POSITION; None without an origin or an estimate."""
        if self.nav.origin is None or self.nav.home_ned_m is None:
            return None
        return ned_to_geodetic(self.nav.origin, self.nav.home_ned_m)

    def reconfigure(self, config: AutopilotConfig) -> None:
        """Apply changed parameters live (PARAM_SET): limits, thresholds and speeds take effect from now on."""
        changed_speeds = config.guidance != self.config.guidance
        self.config = self.nav.config = config
        self.nav.guidance.params = config.guidance
        self.landed.params = config.commander
        self.failsafe.params = config.failsafe
        if changed_speeds:
            self.nav.guidance.restore_speeds()

    def set_origin(self, origin: GeoOrigin) -> None:
        """The geodetic origin of the local NED frame (the vehicle learns it from GPS)."""
        self.nav.origin = origin

    # ======================================================================================== the tick
    def update(self, t_s: float, estimate: VehicleEstimate, inputs: CommanderInputs) -> Setpoint:
        nav = self.nav
        dt = max(0.0, t_s - nav.t) if self._started else 0.0
        self._started = True
        nav.t, nav.estimate, self._inputs = t_s, estimate, inputs
        if nav.home_ned_m is None and math.isfinite(sum(estimate.position_ned_m)):
            nav.home_ned_m = np.array(estimate.position_ned_m, dtype=float)
        armed, task = self.armed, self.task
        # the hover thrust: learned in a steady closed-loop hover
        if nav.in_air and task.output is _CLOSED_LOOP and dt > 0.0:
            v = estimate.velocity_ned_mps
            speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            if speed < MAX_SPEED_MPS:  # a hover, if the reference does not accelerate either
                ax, ay, az = self._last_reference.acceleration_ned_mps2
                self.hover.update(dt, inputs.thrust_n, speed, math.sqrt(ax * ax + ay * ay + az * az))
        # landed state
        was_landed = self.landed.landed
        landed = self.landed.update(t_s, armed, estimate.position_ned_m, estimate.velocity_ned_mps, inputs.thrust_n,
                                    self.hover.thrust_n, nav.home_z_m)
        nav.in_air = in_air = armed and not landed
        if in_air:
            self._flown = True
        # failsafes (usually nothing to do)
        events = self.failsafe.update(inputs.gcs_link_alive, inputs.sensors_alive, inputs.battery_remaining, armed,
                                      in_air, inputs.control_alive)
        breach = self._check_geofence(in_air)
        if breach is not None:
            events = [*events, breach]
        if events or self.mode is _DESCEND:
            self._apply_failsafes(events)
        if self.mode is _OFFBOARD or self.mode is _POSCTL:
            self._stream_failsafes()
        # touchdown: the mode decides what it means
        if self.armed and landed and not was_landed and not self.task.on_ground \
                and self.task.output is not _OPEN_LOOP:
            nav.announce(INFO, "Touchdown")
            self._follow(self.task.on_touchdown(nav))
        if self._scenario_pending:
            self._start_scenario()
        # the active mode
        if self.armed:
            transition = self.task.on_active(nav)
            if transition is not None:
                self._follow(transition)
            if nav.roi_ned_m is not None and self.mode in _ROI_MODES and self.task.output is _CLOSED_LOOP:
                self._face_roi()
        if self.armed and self.task.output is _IDLE:
            self._auto_disarm()
        else:
            self._ground_since_s = None
        return self._setpoint()

    def _setpoint(self) -> Setpoint:
        nav, task = self.nav, self.task
        if self.armed:
            output = task.output
            if output is _IDLE:  # the reference waits where the vehicle is
                nav.rest_at_estimate()
        else:
            output = _OFF
            nav.rest_at_estimate()
        self._last_reference = ref = task.reference(nav)
        events, nav.events = nav.events, []
        return Setpoint(self.armed, output, ref, task.open_loop_thrust_n(nav) if output is _OPEN_LOOP else 0.0,
                        self.mode, self.landed_state, self.system_status, events, task.observers_from_config,
                        task.attitude_target if output is _CLOSED_LOOP else None)

    def mission_progress(self) -> MissionProgress:
        """Where the mission is (MISSION_CURRENT), with the MISSION_ITEM_REACHED seqs not yet drained."""
        ex = self.nav.mission
        return MissionProgress(ex.current, len(ex.mission), ex.state, list(ex.reached))

    def _follow(self, transition) -> None:
        """Carry out what a mode asked for: another mode, or disarm."""
        if transition is None:
            return
        if transition is DISARM:
            self._disarm("")
            return
        if isinstance(self.task, OffboardMode) and self.task.finished:
            self.scenario_finished = True
        self._enter(transition, at_estimate=False)  # the mode's own end: its reference is where it is meant to be

    def _apply_failsafes(self, events) -> None:
        """Announce the failsafe events of this tick and carry out the strongest action asked for."""
        inputs, nav = self._inputs, self.nav
        action = FailsafeAction.NONE
        for ev in events:
            # an action the current mode already covers (Return while returning or landing) is not announced as
            # taken: "Failsafe: GCS link lost" alone
            nav.announce(ev.severity, ev.text if self._takes(ev.action) else ev.text.partition(",")[0])
            action = max(action, ev.action)
        if action is FailsafeAction.DISARM:
            self._disarm("")
        elif action is FailsafeAction.DESCEND:
            self._enter(FlightMode.DESCEND)
        elif self.mode is FlightMode.DESCEND:
            if inputs.sensors_alive and inputs.control_alive:  # trusted again: land under closed-loop control
                est = nav.estimate
                nav.guidance.reset(nav.t, est.position_ned_m, est.yaw_rad, est.velocity_ned_mps)
                self._enter(FlightMode.LAND)
        elif action is FailsafeAction.LAND and self.mode is not FlightMode.LAND:
            self._enter(FlightMode.LAND)
        elif action is FailsafeAction.RETURN and self.mode not in (FlightMode.LAND, FlightMode.RETURN):
            self._enter(FlightMode.RETURN)
        elif action is FailsafeAction.HOLD and self.mode not in (FlightMode.LAND, FlightMode.RETURN):
            self._enter(FlightMode.HOLD)

    def _takes(self, action: FailsafeAction) -> bool:
        """Whether a failsafe asking for ``action`` changes what the vehicle does now (as _apply_failsafes acts)."""
        if action in (FailsafeAction.RETURN, FailsafeAction.HOLD):
            return self.mode not in (FlightMode.LAND, FlightMode.RETURN)
        if action is FailsafeAction.LAND:
            return self.mode is not FlightMode.LAND
        return True

    @property
    def geofence_enabled(self) -> bool:
        """A fence is enforced: GF_ACTION is not 0 and areas were uploaded or a GF_MAX_* limit is set."""
        fp = self.config.failsafe
        return fp.geofence_action != 0 and self.geofence.active(
            self.nav.mission.fence, fp.geofence_max_hor_dist_m, fp.geofence_max_ver_dist_m)

    @property
    def geofence_breached(self) -> bool:
        return self.geofence.breached

    def _check_geofence(self, in_air: bool) -> FailsafeEvent | None:
        """The geofence in the air: a new excursion → a failsafe event with GF_ACTION's action (once)."""
        nav = self.nav
        if not in_air or not self.geofence_enabled or not math.isfinite(sum(nav.estimate.position_ned_m)):
            self.geofence.reset()
            return None
        fp = self.config.failsafe
        breach = self.geofence.update(nav.t, nav.mission.fence, nav.origin, nav.estimate.position_ned_m, nav.home_ned_m,
                                      fp.geofence_action, fp.geofence_max_hor_dist_m, fp.geofence_max_ver_dist_m)
        if breach is None:
            return None
        action = _GEOFENCE_ACTIONS[breach.action]
        severity = WARNING if action is FailsafeAction.NONE else CRITICAL
        return FailsafeEvent("geofence_breach", action, severity, breach.text)

    def outside_geofence(self, target_ned_m) -> bool:
        """``target_ned_m`` breaks the enforced fence (a DO_REPOSITION target is then refused)."""
        if not self.geofence_enabled:
            return False
        fp, nav = self.config.failsafe, self.nav
        local = self.geofence.local(nav.mission.fence, nav.origin)
        return fence_violation(local, target_ned_m, nav.home_ned_m, fp.geofence_max_hor_dist_m,
                               fp.geofence_max_ver_dist_m) is not None

    def _auto_disarm(self) -> None:
        """Disarm after disarm_land_s waiting on the ground after a flight or a landing (disarm_preflight_s if
        it never flew)."""
        if not self.landed.landed:
            self._ground_since_s = None
            return
        t = self.nav.t
        if self._ground_since_s is None:
            self._ground_since_s = t
        p = self.config.commander
        delay = p.disarm_land_s if self._flown or self.task.touched_down else p.disarm_preflight_s
        if delay > 0.0 and t - self._ground_since_s >= delay:
            self._disarm("Landed, disarmed" if self._flown else "Disarmed: no takeoff")
        elif delay == 0.0 and self._flown:
            self._disarm("Landed, disarmed")

    # ====================================================================================== modes
    def _make(self, mode: FlightMode, at_estimate: bool = True) -> NavigatorMode:
        if mode is FlightMode.HOLD:
            return HoldMode(at_estimate)
        if mode is FlightMode.TAKEOFF:
            return TakeoffMode(self._takeoff_alt_m)
        if mode is FlightMode.OFFBOARD:
            if self.offboard_source is not None:
                return OffboardMode(self.offboard_source)
            return StreamedOffboardMode(self.offboard_stream)
        if mode is FlightMode.POSCTL:
            return PositionMode(self.sticks)
        if mode is FlightMode.ORBIT:
            return OrbitMode(self._orbit)
        return {FlightMode.MISSION: MissionMode, FlightMode.RETURN: ReturnMode,
                FlightMode.LAND: LandMode, FlightMode.DESCEND: DescendMode}[mode]()

    def _enter(self, mode: FlightMode, at_estimate: bool = True) -> None:
        """Leave the current mode and (armed) activate ``mode``; disarmed, it is only selected. Hold holds where
        the vehicle is (its estimate, braking), unless ``at_estimate`` is False (a mode's own hand-over)."""
        self.task.on_inactive(self.nav)
        self._mission_paused = False
        self.mode = mode
        self.task = self._make(mode, at_estimate)
        if self.armed:
            self.task.on_activation(self.nav)

    def _busy_failsafe(self) -> bool:
        """Mode changes are refused while the sensor failsafe flies open loop."""
        return self.mode is FlightMode.DESCEND and self.armed

    # ====================================================================================== arming
    def prearm_failure(self) -> str | None:
        """Why arming is refused now, or None (SYS_STATUS's pre-arm bit is ``None``)."""
        est = self.nav.estimate
        if est is None or not math.isfinite(sum(est.position_ned_m)):
            return "no position estimate"
        if not self._inputs.sensors_alive or self.failsafe.sensors_lost:
            return "sensor data lost"
        if not self._inputs.control_alive or self.failsafe.control_lost:
            return "controller fault"
        v, c = est.velocity_ned_mps, self.config.commander
        if not (math.isfinite(sum(v)) and abs(float(v[2])) < c.land_vz_max_mps
                and math.hypot(float(v[0]), float(v[1])) < c.land_vxy_max_mps) or not self.landed.landed:
            return "not landed"  # disarmed counts as landed, so "on the ground" means "at rest"
        if self._inputs.battery_remaining <= self.config.failsafe.battery_low:
            return "battery low"
        if self.mode is FlightMode.MISSION and not self.nav.mission.items:
            return "no mission"
        if self.mode is _OFFBOARD and self.offboard_source is None and not self.offboard_stream.alive:
            return "no offboard setpoints"
        if self.mode is _POSCTL and not self.sticks.alive:
            return "no manual control"
        return None

    def arm(self, force: bool = False) -> int:
        """COMPONENT_ARM_DISARM(1): pre-arm checks unless ``force`` (param2 = 21196)."""
        if self.armed:
            return ACCEPTED
        nav = self.nav
        reason = self.prearm_failure()
        finite = nav.estimate is not None and math.isfinite(sum(nav.estimate.position_ned_m))
        if reason is not None and not (force and finite):  # even a forced arm needs a position to hold
            nav.announce(CRITICAL, f"Arming denied: {reason}")
            return DENIED
        est = nav.estimate
        self.armed = True
        self._flown = False
        self._ground_since_s = None
        if not self._home_commanded:
            nav.home_ned_m = np.array(est.position_ned_m, dtype=float)
        self.landed.reset(float(est.position_ned_m[2]))
        nav.in_air = False
        nav.rest_at_estimate()
        nav.announce(INFO, "Armed")
        if self.mode in (FlightMode.LAND, FlightMode.RETURN, FlightMode.DESCEND, FlightMode.ORBIT):
            self.mode, self.task = FlightMode.HOLD, HoldMode()
        self.task.on_activation(nav)
        return ACCEPTED

    def disarm(self, force: bool = False) -> int:
        """COMPONENT_ARM_DISARM(0): only on the ground unless ``force`` (21196: motors stop in the air)."""
        if not self.armed:
            return ACCEPTED
        if not (force or self.landed.landed):
            self.nav.announce(CRITICAL, "Disarming denied: not landed")
            return DENIED
        self._disarm("Disarmed")
        return ACCEPTED

    def _disarm(self, text: str) -> None:
        nav = self.nav
        self.armed = False
        nav.in_air = False
        self.task.on_inactive(nav)
        nav.guidance.restore_speeds()
        if self.mode is not FlightMode.MISSION or nav.mission.state is MissionState.COMPLETE:
            self.mode = FlightMode.HOLD
        self.task = self._make(self.mode)
        if text:
            nav.announce(INFO, text)

    def loop_overload(self, held_ticks: int) -> None:
        """The plant reports it had to hold our command for ``held_ticks`` ticks in a row (the control loop falls
        behind real time): warned, and in the air the vehicle lands (the ticks that do arrive are flown)."""
        if not self.in_air or self.mode in (FlightMode.LAND, FlightMode.DESCEND):
            self.nav.announce(WARNING, f"Control loop late: {held_ticks} ticks held")
            return
        self.nav.announce(CRITICAL, f"Failsafe: loop late ({held_ticks} held), landing")
        self._enter(FlightMode.LAND)

    # ====================================================================================== scenarios
    def start_scenario(self, source: ReferenceSource) -> None:
        """Fly ``source`` in Offboard as soon as the pre-arm checks pass (``autopilot --scenario ...``): the
        commander arms the vehicle itself, as an offboard computer would."""
        self.offboard_source = source
        self._scenario_pending = True
        self.scenario_finished = False

    def _start_scenario(self) -> None:
        if self.armed:
            self._scenario_pending = False
            return
        reason = self.prearm_failure() if self.mode is FlightMode.OFFBOARD else None
        if self.mode is not FlightMode.OFFBOARD:
            self._enter(FlightMode.OFFBOARD)
            reason = self.prearm_failure()
        if reason is not None:  # wait, saying why once per reason
            if reason != self._scenario_waiting:
                self._scenario_waiting = reason
                self.nav.announce(WARNING, f"Scenario waiting: {reason}")
            return
        if self.arm() == ACCEPTED:
            self._scenario_pending = False
            self._scenario_task = self.task
            self.nav.announce(INFO, f"Scenario {self.offboard_source.name} started")

    # ====================================================================================== commands
    def request_mode(self, mode: FlightMode) -> int:
        """Switch to a selectable mode (DO_SET_MODE and the named commands)."""
        nav = self.nav
        if self._busy_failsafe():
            return TEMPORARILY_REJECTED
        if mode is FlightMode.DESCEND or mode is FlightMode.ORBIT:  # (Orbit: DO_ORBIT only)
            return DENIED
        if mode is _OFFBOARD and mode is not self.mode:
            if not self.offboard_stream.alive:  # PX4: only while setpoints stream (COM_OF_LOSS_T)
                nav.announce(WARNING, "Offboard denied: no setpoints")
                return TEMPORARILY_REJECTED
            self.offboard_source = None  # the ground station's stream, not a scenario
        if mode is _POSCTL and not self.sticks.alive:
            nav.announce(WARNING, "Position denied: no manual control")
            return TEMPORARILY_REJECTED
        if mode is FlightMode.MISSION and not nav.mission.items:
            nav.announce(WARNING, "Mission mode denied: no mission")
            return DENIED
        if mode is FlightMode.RETURN and nav.home_ned_m is None:
            return DENIED
        if mode is self.mode and not (mode is FlightMode.MISSION and nav.mission.state is MissionState.COMPLETE):
            return ACCEPTED
        if mode is FlightMode.MISSION and nav.mission.state is MissionState.COMPLETE:
            nav.mission.current = 0
        if mode is FlightMode.TAKEOFF:
            self._takeoff_alt_m = self.config.commander.takeoff_alt_m
        self._enter(mode)
        return ACCEPTED

    def set_mode(self, base_mode: int, custom_main_mode: int, custom_sub_mode: int = 0) -> int:
        """DO_SET_MODE (and SET_MODE) with PX4's acceptance rules (docs/px4-interface.md §3.2): param1 must have
        CUSTOM_MODE_ENABLED (its other bits, SAFETY_ARMED included, are ignored: never arms or disarms), param2/3
        the PX4 main/sub mode. Main 3 with any sub but 2 (POSCTL_SLOW) is Position (a 3/1 too: Orbit is DO_ORBIT's),
        main 4 sub 0 is Mission; a mode not offered here → TEMPORARILY_REJECTED, the mode unchanged."""
        base, main, sub = whole_number(base_mode), whole_number(custom_main_mode), whole_number(custom_sub_mode)
        if base is None or main is None or sub is None or not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED
        mode = mode_from_px4(main, sub)
        if mode is None and main == Px4MainMode.POSCTL and sub != _POSCTL_SLOW:
            mode = _POSCTL
        elif mode is None and main == Px4MainMode.AUTO and sub == 0:
            mode = FlightMode.MISSION
        if mode is None:
            self.nav.announce(WARNING, f"Mode {main}.{sub} not supported")
            return TEMPORARILY_REJECTED
        return self.request_mode(mode)

    def takeoff(self, alt_m: float | None = None, amsl: bool = False) -> int:
        """NAV_TAKEOFF: climb to ``alt_m`` above home (``amsl``: metres above sea level, as PX4 reads param7;
        None/NaN: takeoff_alt_m), then Hold. Disarmed on the ground it only selects Takeoff (QGroundControl sends
        the takeoff, then arms): the climb starts on arming. In the air it never descends (the target is at
        least the current height)."""
        nav = self.nav
        alt = self.config.commander.takeoff_alt_m if alt_m is None or math.isnan(alt_m) else float(alt_m)
        if amsl and not (alt_m is None or math.isnan(alt_m)):
            home = self.home_geodetic()
            if home is None:
                return TEMPORARILY_REJECTED
            alt -= home[2]
        if not (math.isfinite(alt) and 0.0 < alt <= MAX_TAKEOFF_ALT_M):
            nav.announce(WARNING, "Takeoff denied: altitude not in (0, 10 km] above home" if math.isfinite(alt)
                         else "Takeoff denied: altitude not finite")
            return DENIED
        if self._busy_failsafe():
            return TEMPORARILY_REJECTED
        if self.in_air:
            alt = max(alt, nav.home_z_m - float(nav.estimate.position_ned_m[2]))
        self._takeoff_alt_m = alt
        if self.mode is FlightMode.TAKEOFF and self.in_air:
            self.task.climb(self.nav, alt)
            return ACCEPTED
        self._enter(FlightMode.TAKEOFF)
        return ACCEPTED

    def land(self) -> int:
        """NAV_LAND (here)."""
        return self.request_mode(FlightMode.LAND)

    def return_to_launch(self) -> int:
        """NAV_RETURN_TO_LAUNCH."""
        return self.request_mode(FlightMode.RETURN)

    def mission_start(self, first: int = 0, last: int = -1) -> int:
        """MISSION_START(first, last): fly items first..last (last < first or out of range: to the end)."""
        nav = self.nav
        if self._busy_failsafe():
            return TEMPORARILY_REJECTED
        if not nav.mission.select(first, last):
            nav.announce(WARNING, "Mission start denied: no such item")
            return DENIED
        nav.mission.state = MissionState.ACTIVE if self.armed else MissionState.NOT_STARTED
        if self.mode is FlightMode.MISSION:
            if self.armed:
                self._enter(FlightMode.MISSION)
            return ACCEPTED
        nav.announce(INFO, "Mission started")
        self._enter(FlightMode.MISSION)
        return ACCEPTED

    def set_mission_current(self, seq: int) -> int:
        """DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT: continue the mission at ``seq``."""
        if not self.nav.mission.set_current(seq):
            return DENIED
        if self.mode is FlightMode.MISSION and self.armed and self.in_air:
            self.task.jump_to(self.nav, self.nav.mission.current)
        return ACCEPTED

    def _point(self, what: str, lat_deg: float, lon_deg: float, alt_amsl_m: float,
               relative_alt: bool = False) -> np.ndarray | None:
        """(lat, lon, alt AMSL — or above home if ``relative_alt``) in the local frame; NaN parts from the
        estimate. None (announced: "<what> denied: …") when it cannot be flown: a position without an origin or
        out of range, farther than 20 km from home, an altitude not finite, below home or more than 10 km above
        it."""
        nav = self.nav
        target = np.array(nav.estimate.position_ned_m, dtype=float)
        home = nav.home_ned_m
        why = None
        if not (math.isnan(lat_deg) and math.isnan(lon_deg)):
            if nav.origin is None:
                why = "no position yet"
            elif not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
                why = "bad latitude/longitude"
            else:
                target[:2] = geodetic_to_ned(nav.origin, lat_deg, lon_deg, nav.origin.alt_amsl_m)[:2]
                if math.hypot(*(target[:2] - home[:2])) > MAX_ITEM_DISTANCE_M:
                    why = "more than 20 km from home"
        if why is None and not math.isnan(alt_amsl_m):
            if not relative_alt and nav.origin is None:
                why = "no position yet"
            elif not math.isfinite(alt_amsl_m):
                why = "altitude not finite"
            else:
                target[2] = float(home[2]) - alt_amsl_m if relative_alt else nav.origin.alt_amsl_m - alt_amsl_m
                if not 0.0 <= float(home[2]) - target[2] <= MAX_TAKEOFF_ALT_M:
                    why = "altitude below home or over 10 km above"
        if why is not None:
            nav.announce(WARNING, f"{what} denied: {why}")
            return None
        return target

    def reposition(self, lat_deg: float, lon_deg: float, alt_m: float, yaw_rad: float = math.nan,
                   speed_mps: float = -1.0, relative_alt: bool = False) -> int:
        """DO_REPOSITION (PX4): Hold, and armed fly to (lat, lon, alt AMSL — above home if ``relative_alt``) and
        hold there; NaN keeps that part of where the vehicle is; all NaN is QGroundControl's Pause (hold where
        the vehicle is, braking). ``yaw_rad`` finite: the heading there. Accepted in any armed state (also right
        after a takeoff began); disarmed only the mode changes (the target is ignored, as PX4)."""
        nav = self.nav
        if self._busy_failsafe() or nav.estimate is None:
            return TEMPORARILY_REJECTED
        given = not (math.isnan(lat_deg) and math.isnan(lon_deg) and math.isnan(alt_m))
        target = self._point("Reposition", lat_deg, lon_deg, alt_m, relative_alt) if given else None
        if given and target is None:
            return DENIED
        if target is not None and self.outside_geofence(target):
            nav.announce(WARNING, "Reposition denied: outside the geofence")
            return DENIED
        self._enter(FlightMode.HOLD)
        if not self.armed:
            return ACCEPTED
        speed = None
        if math.isfinite(speed_mps) and speed_mps > 0.0:
            speed = min(speed_mps, self.config.guidance.max_speed_mps)
        yaw = yaw_rad if math.isfinite(yaw_rad) else None
        if target is not None:
            stop = nav.guidance.target  # the braking point: what a NaN part keeps
            if math.isnan(lat_deg) and math.isnan(lon_deg):
                target[:2] = stop[:2]
            if math.isnan(alt_m):
                target[2] = stop[2]
            self.task.go_to(nav, target, speed, yaw)
        elif yaw is not None and self.in_air:  # QGroundControl's Change heading
            self.task.go_to(nav, nav.guidance.target, speed, yaw)
        return ACCEPTED

    def loiter_unlimited(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> int:
        """NAV_LOITER_UNLIM as a command (pymavlink's ``set_mode_loiter()`` sends it with all zeros): Hold here
        when lat/lon are 0 or NaN (an altitude of 0 then means "here" too), else at lat/lon (p7 AMSL if
        finite)."""
        here = lambda x: math.isnan(x) or x == 0.0  # noqa: E731
        if here(lat_deg) and here(lon_deg):
            lat_deg = lon_deg = math.nan
            if alt_amsl_m == 0.0:
                alt_amsl_m = math.nan
        return self.reposition(lat_deg, lon_deg, alt_amsl_m)

    def pause_continue(self, resume: float) -> int:
        """DO_PAUSE_CONTINUE: 0 pauses (Hold where the vehicle is; a mission is remembered at its item), 1
        continues the paused mission from that item (DENIED if nothing is paused)."""
        if resume == 0.0:
            was_mission = self.mode is FlightMode.MISSION
            result = self.request_mode(FlightMode.HOLD) if self.mode is not FlightMode.HOLD else ACCEPTED
            if result == ACCEPTED and was_mission:
                self._mission_paused = True
                self.nav.announce(INFO, "Mission paused")
            return result
        if resume == 1.0:
            if not (self._mission_paused and self.mode is FlightMode.HOLD):
                self.nav.announce(WARNING, "Continue denied: no mission paused")
                return DENIED
            return self.request_mode(FlightMode.MISSION)
        return DENIED

    def set_home(self, use_current: float, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> int:
        """DO_SET_HOME: param1 1 → where the vehicle is; else (lat, lon, alt AMSL), all finite, or DENIED. A home
        so set is kept when arming (PX4's manual home)."""
        nav = self.nav
        if nav.estimate is None or not math.isfinite(sum(nav.estimate.position_ned_m)):
            return TEMPORARILY_REJECTED
        if use_current == 1.0:
            home = nav.position()
        else:
            if not all(math.isfinite(x) for x in (lat_deg, lon_deg, alt_amsl_m)) or nav.origin is None \
                    or not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
                nav.announce(WARNING, "Set home denied: need finite lat, lon, alt")
                return DENIED
            home = geodetic_to_ned(nav.origin, lat_deg, lon_deg, alt_amsl_m)
            if math.hypot(*(home[:2] - nav.home_ned_m[:2])) > MAX_ITEM_DISTANCE_M \
                    or abs(float(home[2] - nav.home_ned_m[2])) > MAX_TAKEOFF_ALT_M:
                nav.announce(WARNING, "Set home denied: too far away")
                return DENIED
        nav.home_ned_m = np.array(home, dtype=float)
        self._home_commanded = True
        nav.announce(INFO, "Home position set")
        return ACCEPTED

    def set_roi(self, lat_deg: float = math.nan, lon_deg: float = math.nan, alt_amsl_m: float = math.nan) -> int:
        """DO_SET_ROI_LOCATION (p5/p6 lat/lon, p7 AMSL; NaN altitude: the vehicle's): face that point in Hold,
        Mission and on an Orbit's circle until DO_SET_ROI_NONE (all NaN here: clear)."""
        nav = self.nav
        if math.isnan(lat_deg) and math.isnan(lon_deg):
            if nav.roi_ned_m is not None:
                nav.announce(INFO, "ROI cleared")
            nav.roi_ned_m = None
            return ACCEPTED
        if nav.estimate is None or not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            return DENIED
        roi = self._point("ROI", lat_deg, lon_deg, math.nan)
        if roi is None:
            return DENIED
        if math.isfinite(alt_amsl_m) and nav.origin is not None:
            roi[2] = nav.origin.alt_amsl_m - alt_amsl_m
        nav.roi_ned_m = roi
        return ACCEPTED

    def _face_roi(self) -> None:
        """Turn the heading towards the ROI (re-planned when its bearing moves by more than a degree)."""
        nav = self.nav
        p, roi = nav.estimate.position_ned_m, nav.roi_ned_m
        dn, de = float(roi[0] - p[0]), float(roi[1] - p[1])
        if math.hypot(dn, de) < 1.0:  # over the ROI: no bearing to face
            return
        bearing = math.atan2(de, dn)
        if abs(wrap_pi(bearing - nav.guidance.yaw_goal_rad)) > _ROI_REPLAN_RAD:
            nav.guidance.turn_to(nav.t, bearing)

    def change_speed(self, speed_mps: float, speed_type: int = 1) -> int:
        """DO_CHANGE_SPEED: type 0/1 horizontal, 2 climb, 3 descent; −1 keeps, −2 restores the default."""
        return ACCEPTED if self.nav.change_speed(speed_mps, speed_type) else DENIED

    def orbit(self, radius_m: float, speed_mps: float = math.nan, yaw_behaviour: float = math.nan,
              lat_deg: float = math.nan, lon_deg: float = math.nan, alt_amsl_m: float = math.nan) -> int:
        """DO_ORBIT (p1 radius m, > 0 clockwise; p2 speed m/s; p3 ORBIT_YAW_BEHAVIOUR; p5/p6 centre; p7 AMSL):
        switch to (or re-plan) Orbit. Only in the air; NaN keeps the orbit flown (navigator/orbit.py)."""
        if not self.in_air or self._busy_failsafe():
            return TEMPORARILY_REJECTED
        previous = self.task.request if isinstance(self.task, OrbitMode) else None
        request = orbit_request(self.nav, previous, radius_m, speed_mps, yaw_behaviour, lat_deg, lon_deg,
                                alt_amsl_m)
        if request is None:
            return DENIED
        self._orbit = request
        if isinstance(self.task, OrbitMode):
            self.task.start(self.nav, request)
        else:
            self._enter(FlightMode.ORBIT)
        return ACCEPTED

    # ====================================================================================== setpoint streams
    def offboard_setpoint(self, frame: str, position=None, velocity=None, acceleration=None,
                          yaw_rad: float | None = None, yaw_rate_rad_s: float | None = None) -> bool:
        """A SET_POSITION_TARGET_* setpoint (``frame``: navigator.offboard's LOCAL, BODY, GLOBAL_AMSL, …),
        placed in the local frame with the last tick's estimate; the newest one is flown in Offboard. False (and
        no stream credit) when it cannot be placed."""
        target = local_target(self.nav, frame, position, velocity, acceleration, yaw_rad, yaw_rate_rad_s)
        if target is None:
            return False
        self.offboard_stream.push(target)
        return True

    def attitude_setpoint(self, euler_rad=None, body_rates_rad_s=None, thrust: float | None = None) -> bool:
        """A SET_ATTITUDE_TARGET setpoint (attitude and/or body rates, normalised thrust 0..1)."""
        if euler_rad is None and body_rates_rad_s is None:
            return False
        self.offboard_stream.push(OffboardTarget(attitude=AttitudeSetpoint(euler_rad, body_rates_rad_s, thrust)))
        return True

    def manual_input(self, x: float, y: float, z: float, r: float) -> None:
        """One MANUAL_CONTROL sample (normalised: x, y, r in [−1, 1], throttle z in [0, 1])."""
        self.sticks.push(Sticks(x, y, z, r))

    def set_streams_alive(self, offboard: bool, sticks: bool) -> None:
        """The MAVLink service's verdict, on its clock: the newest offboard setpoint is younger than
        COM_OF_LOSS_T, the newest MANUAL_CONTROL younger than COM_RC_LOSS_T."""
        self.offboard_stream.alive = offboard
        self.sticks.alive = sticks

    def _stream_failsafes(self) -> None:
        """Offboard flying a ground station's stream, or Position its sticks: the stream stopped → in the air
        the configured action (COM_OBL_RC_ACT / NAV_RCL_ACT), on the ground back to Hold."""
        fp = self.config.failsafe
        if self.mode is _OFFBOARD:
            if self.offboard_source is not None or self.offboard_stream.alive:
                self._stream_warned = False
                return
            what, action = "offboard", fp.offboard_loss_action
        else:
            if self.sticks.alive:
                self._stream_warned = False
                return
            what, action = "manual control", fp.manual_loss_action
        nav = self.nav
        if not self.in_air:  # the mode cannot fly without its stream
            nav.announce(WARNING, f"{what.capitalize()} lost")
            self._enter(FlightMode.HOLD)
            return
        if action == 0:
            if not self._stream_warned:
                self._stream_warned = True
                nav.announce(CRITICAL, f"Failsafe: {what} lost")
            return
        nav.announce(CRITICAL, f"Failsafe: {what} lost{_STREAM_LOSS_VERBS[action]}")
        self._enter(_STREAM_LOSS_MODES[action])


__all__ = ["Commander", "FORCE_MAGIC", "ACCEPTED", "TEMPORARILY_REJECTED", "DENIED", "UNSUPPORTED",
           "MAX_TAKEOFF_ALT_M"]
