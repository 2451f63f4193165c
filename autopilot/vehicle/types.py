"""Typed messages between the vehicle's pure modules (commander, navigator modes, vehicle glue).

Like uORB topics in PX4: each is a small record one module publishes per tick and others read. Per-tick
messages hold float tuples (a tuple of three floats costs a tenth of a small numpy array); code that needs
vector arithmetic wraps them with ``np.asarray``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.control.types import AttitudeTarget, Reference, Vec3
from autopilot.vehicle.mission import MissionState
from autopilot.vehicle.modes import FlightMode


class Output(enum.Enum):
    """What the vehicle does with the motors this tick."""

    OFF = "off"  # disarmed: motors stopped
    IDLE = "idle"  # armed on the ground: idle spin, the controller observes (output discarded)
    CLOSED_LOOP = "closed_loop"  # fly Setpoint.reference with the controller
    OPEN_LOOP = "open_loop"  # the estimate is not trusted: level (zero torque), thrust Setpoint.open_loop_thrust_n


class VehicleEstimate(NamedTuple):
    """What the commander needs of the state estimate (the observers' z1, z2; NED m, m/s, rad)."""

    position_ned_m: Vec3
    velocity_ned_mps: Vec3
    yaw_rad: float


@dataclass(frozen=True)
class StatusEvent:
    severity: int  # MAV_SEVERITY
    text: str  # ≤ 50 characters (one STATUSTEXT)


class MissionProgress(NamedTuple):
    current_seq: int  # MISSION_CURRENT.seq
    total: int
    state: MissionState  # MISSION_CURRENT.mission_state
    reached: list[int]  # MISSION_ITEM_REACHED to send, in order


@dataclass
class CommanderInputs:
    """Per-tick facts from the vehicle glue. Timeouts are applied by the caller on its own clock."""

    gcs_link_alive: bool = False  # a ground station that matters sent a HEARTBEAT within COM_DL_LOSS_T
    sensors_alive: bool = True  # fresh, finite measurements within failsafe.sensor_timeout_s
    control_alive: bool = True  # the controller produced finite commands within failsafe.sensor_timeout_s
    thrust_n: float = 0.0  # collective thrust commanded last tick (landed detection, hover thrust)
    battery_remaining: float = 1.0  # fraction


@dataclass(slots=True)
class Setpoint:
    """The commander's output for one tick."""

    armed: bool
    output: Output
    reference: Reference
    open_loop_thrust_n: float  # used when output is OPEN_LOOP
    mode: FlightMode
    landed_state: int  # MAV_LANDED_STATE
    system_status: int  # MAV_STATE
    events: list[StatusEvent]
    #: the observers start from the configured initial state (the paper's) rather than from the estimate
    #: when this closed-loop stretch begins (a scripted scenario's option)
    observers_from_config: bool = False
    #: fly this attitude setpoint instead of ``reference`` (Offboard SET_ATTITUDE_TARGET; None: the reference)
    attitude: AttitudeTarget | None = None


__all__ = ["Output", "VehicleEstimate", "StatusEvent", "MissionProgress", "CommanderInputs", "Setpoint"]
