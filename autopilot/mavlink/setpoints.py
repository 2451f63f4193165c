"""Setpoint streams from ground stations: offboard setpoints, MANUAL_CONTROL sticks, and DO_ORBIT (PX4's rules).

Messages (docs/px4-interface.md §7–8; docs/commander.md "Offboard, Position, Orbit"):

- SET_POSITION_TARGET_LOCAL_NED (frames LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED — velocity and acceleration
  rotated by the heading, positions ignored —, BODY_OFFSET_NED and BODY_FRD — offsets from the vehicle, rotated
  by the heading) and SET_POSITION_TARGET_GLOBAL_INT (GLOBAL_INT: AMSL; GLOBAL_RELATIVE_ALT_INT and
  GLOBAL_TERRAIN_ALT_INT: above home, the ground being flat), with POSITION_TARGET_TYPEMASK: each of the
  position, velocity and acceleration groups is used when all three of its bits are clear, ignored when all
  are set; a group given in part, a force setpoint, a non-finite value in a used group or an unknown frame
  refuses the message (counted, no stream credit). Yaw (rad) and yaw rate (rad/s) unless their bits are set.
- SET_ATTITUDE_TARGET: the quaternion (w, x, y, z; refused when not finite or of norm < 0.001) unless
  ATTITUDE_IGNORE, the body rates unless their bits are set, the thrust (normalised 0..1) unless THROTTLE_IGNORE.
- MANUAL_CONTROL: x, y, r in thousandths (±1000), z thrust 0..1000 (500 centred); an axis at INT16_MAX is
  invalid (read as centred).

Only messages for this vehicle (target system 1 or 0, target component 1 or 0) count. Each accepted setpoint goes
to the current vehicle's commander (``offboard_setpoint``, ``attitude_setpoint``, ``manual_input``); the
service decides on its clock (wall time, as the GCS link's liveness) whether each stream is alive — its
newest message younger than COM_OF_LOSS_T (``failsafe.offboard_loss_timeout_s``) or COM_RC_LOSS_T
(``failsafe.manual_loss_timeout_s``) — and tells the commander on every message and every poll.

DO_ORBIT (COMMAND_LONG or COMMAND_INT, p7 AMSL in any frame as PX4 reads it) is registered on the command
service by :meth:`SetpointService.register_commands`.
"""

from __future__ import annotations

import math
from typing import Any, Callable

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.commands import CommandRequest, CommandService
from autopilot.mavlink.service import SYSTEM_ID, Peer, addressed_to_us
from autopilot.mathutil import all_finite
from autopilot.vehicle.mission import GLOBAL_FRAMES
from autopilot.vehicle.navigator.offboard import (BODY, BODY_OFFSET, GLOBAL_AMSL, GLOBAL_RELATIVE, LOCAL,
                                                  LOCAL_OFFSET)

M = mavlink2
VehicleFn = Callable[[], Any]

#: POSITION_TARGET_TYPEMASK groups (a set bit: ignore).
POSITION_BITS, VELOCITY_BITS, ACCELERATION_BITS = 0b111, 0b111 << 3, 0b111 << 6
FORCE_BIT, YAW_IGNORE, YAW_RATE_IGNORE = 1 << 9, 1 << 10, 1 << 11
#: ATTITUDE_TARGET_TYPEMASK.
RATE_BITS, THROTTLE_IGNORE, ATTITUDE_IGNORE = 0b111, 1 << 6, 1 << 7
#: MAV_FRAME of SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT → how navigator.offboard places it.
LOCAL_FRAMES = {M.MAV_FRAME_LOCAL_NED: LOCAL, M.MAV_FRAME_LOCAL_OFFSET_NED: LOCAL_OFFSET, M.MAV_FRAME_BODY_NED: BODY,
                M.MAV_FRAME_BODY_OFFSET_NED: BODY_OFFSET, M.MAV_FRAME_BODY_FRD: BODY_OFFSET}
GLOBAL_TARGET_FRAMES = {M.MAV_FRAME_GLOBAL_INT: GLOBAL_AMSL, M.MAV_FRAME_GLOBAL: GLOBAL_AMSL,
                        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: GLOBAL_RELATIVE,
                        M.MAV_FRAME_GLOBAL_RELATIVE_ALT: GLOBAL_RELATIVE,
                        M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: GLOBAL_RELATIVE,
                        M.MAV_FRAME_GLOBAL_TERRAIN_ALT: GLOBAL_RELATIVE}
INT16_MAX = 32767


class Refused(ValueError):
    """A setpoint message that is not flown; ``str`` is the counter's name."""


def _group(mask: int, bits: int, values) -> tuple[float, float, float] | None:
    """The values of one type-mask group: None when all its bits are set, refused when set in part."""
    given = mask & bits
    if given == bits:
        return None
    if given:
        raise Refused("partial_group")
    values = tuple(float(v) for v in values)
    if not all_finite(values):
        raise Refused("non_finite")
    return values


def _optional(ignored: bool, value: float) -> float | None:
    value = float(value)
    return None if ignored or not math.isfinite(value) else value


def position_target(msg) -> tuple[str, dict]:
    """(frame, keyword arguments of ``Commander.offboard_setpoint``) of a SET_POSITION_TARGET_* message."""
    mask = int(msg.type_mask)
    if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
        frame = GLOBAL_TARGET_FRAMES.get(msg.coordinate_frame)
        xyz = (msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt)
    else:
        frame = LOCAL_FRAMES.get(msg.coordinate_frame)
        xyz = (msg.x, msg.y, msg.z)
    if frame is None:
        raise Refused("frame")
    acceleration = _group(mask, ACCELERATION_BITS, (msg.afx, msg.afy, msg.afz))
    if acceleration is not None and mask & FORCE_BIT:
        raise Refused("force")
    target = dict(position=_group(mask, POSITION_BITS, xyz),
                  velocity=_group(mask, VELOCITY_BITS, (msg.vx, msg.vy, msg.vz)), acceleration=acceleration,
                  yaw_rad=_optional(bool(mask & YAW_IGNORE), msg.yaw),
                  yaw_rate_rad_s=_optional(bool(mask & YAW_RATE_IGNORE), msg.yaw_rate))
    if frame == BODY:
        target["position"] = None  # PX4 ignores positions in BODY_NED
    if all(v is None for v in target.values()):
        raise Refused("empty")
    return frame, target


def quaternion_to_euler(q) -> tuple[float, float, float] | None:
    """(roll, pitch, yaw) rad (ZYX) of a quaternion (w, x, y, z); None when not finite or of norm < 0.001."""
    w, x, y, z = (float(c) for c in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n < 1e-3:
        return None
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def attitude_target(msg) -> dict:
    """Keyword arguments of ``Commander.attitude_setpoint`` for a SET_ATTITUDE_TARGET message."""
    mask = int(msg.type_mask)
    euler = None
    if not mask & ATTITUDE_IGNORE:
        euler = quaternion_to_euler(msg.q)
        if euler is None:
            raise Refused("degenerate_quaternion")
    rates = None
    if mask & RATE_BITS != RATE_BITS:
        raw = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
        rates = tuple(0.0 if mask & (1 << i) else float(raw[i]) for i in range(3))
        if not all_finite(rates):
            raise Refused("non_finite")
    if euler is None and rates is None:
        raise Refused("empty")
    thrust = None
    if not mask & THROTTLE_IGNORE:
        thrust = float(msg.thrust)
        if not math.isfinite(thrust):
            raise Refused("non_finite")
        thrust = min(max(thrust, 0.0), 1.0)
    return dict(euler_rad=euler, body_rates_rad_s=rates, thrust=thrust)


def sticks(msg) -> tuple[float, float, float, float]:
    """(x, y, z, r) of a MANUAL_CONTROL message, normalised (x, y, r in [−1, 1], z in [0, 1])."""
    def axis(value: int, centre: float, lo: float) -> float:
        return centre if value == INT16_MAX else min(max(value / 1000.0, lo), 1.0)

    return axis(msg.x, 0.0, -1.0), axis(msg.y, 0.0, -1.0), axis(msg.z, 0.5, 0.0), axis(msg.r, 0.0, -1.0)


class SetpointService:
    """The setpoint streams' MAVLink service (module docstring): ``handle``/``poll`` as every service."""

    handles = frozenset({"SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET",
                         "MANUAL_CONTROL"})

    def __init__(self, vehicle: VehicleFn, system_id: int = SYSTEM_ID) -> None:
        self.vehicle = vehicle
        self.system_id = system_id  # ours: MANUAL_CONTROL.target and the setpoints' target_system
        self._commander = None  # whose streams the times below are (a rebuilt vehicle starts afresh)
        self._offboard_s: float | None = None
        self._manual_s: float | None = None
        self.counters: dict[str, int] = {"offboard": 0, "attitude": 0, "manual": 0, "no_vehicle": 0}

    def _count(self, name: str) -> None:
        self.counters[name] = self.counters.get(name, 0) + 1

    def _current(self):
        v = self.vehicle()
        if v is None:
            return None
        c = v.commander
        if c is not self._commander:
            self._commander, self._offboard_s, self._manual_s = c, None, None
        return c

    def handle(self, msg, peer: Peer, now_s: float) -> None:
        kind = msg.get_type()
        if kind == "MANUAL_CONTROL":
            if msg.target not in (0, self.system_id):
                return
        elif not addressed_to_us(msg, self.system_id):
            return
        c = self._current()
        if c is None:
            self._count("no_vehicle")
            return
        try:
            if kind == "MANUAL_CONTROL":
                c.manual_input(*sticks(msg))
                self._manual_s = now_s
                self._count("manual")
            elif kind == "SET_ATTITUDE_TARGET":
                if not c.attitude_setpoint(**attitude_target(msg)):
                    raise Refused("empty")
                self._offboard_s = now_s
                self._count("attitude")
            else:
                frame, target = position_target(msg)
                if not c.offboard_setpoint(frame, **target):
                    raise Refused("unplaceable")
                self._offboard_s = now_s
                self._count("offboard")
        except Refused as why:
            self._count(f"refused_{why}")
        self._publish(c, now_s)

    def poll(self, now_s: float) -> None:
        c = self._current()
        if c is not None:
            self._publish(c, now_s)

    def _publish(self, commander, now_s: float) -> None:
        fp = commander.config.failsafe
        commander.set_streams_alive(
            offboard=self._offboard_s is not None and now_s - self._offboard_s < fp.offboard_loss_timeout_s,
            sticks=self._manual_s is not None and now_s - self._manual_s < fp.manual_loss_timeout_s)

    # -- DO_ORBIT ----------------------------------------------------------------------------------------------
    def register_commands(self, commands: CommandService) -> None:
        commands.register(M.MAV_CMD_DO_ORBIT, self._do_orbit)

    def _do_orbit(self, req: CommandRequest) -> int:
        v = self.vehicle()
        if v is None:
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if req.frame is not None and req.frame not in GLOBAL_FRAMES:
            return M.MAV_RESULT_DENIED
        return v.commander.orbit(req.param(1), req.param(2), req.param(3), req.param(5), req.param(6),
                                 req.param(7))


__all__ = ["SetpointService", "Refused", "position_target", "attitude_target", "sticks", "quaternion_to_euler"]
