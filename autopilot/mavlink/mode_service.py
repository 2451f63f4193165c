"""Mode changes from ground stations, and the standard-modes protocol (docs/px4-interface.md §3, §6).

- SET_MODE (#11), as QGroundControl's PX4 plugin changes mode (no ACK expected; it watches the HEARTBEAT, which
  the telemetry sends at once on a change). PX4 turns it into an internal DO_SET_MODE and its commander answers
  a COMMAND_ACK for command 176: so does this service (clients ignore it; MAVProxy prints it).
- MAV_CMD_DO_SET_MODE (176): param1 base mode (CUSTOM_MODE_ENABLED needed, other bits ignored), param2/3 PX4
  main/sub mode, as MAVSDK and pymavlink send it. Both go to ``Commander.set_mode`` (PX4's acceptance rules).
- The standard-modes protocol, in both profiles: REQUEST_MESSAGE(435, param2) → AVAILABLE_MODES (param2 0: every
  mode; N: mode N; else DENIED), CURRENT_MODE on every change and every :data:`CURRENT_MODE_PERIOD_S`, and
  MAV_CMD_DO_SET_STANDARD_MODE (262; an unknown or non-selectable standard mode → FAILED).

``arducopter_numbers`` (the generic profile): a SET_MODE custom_mode below 65536 (PX4's packed main/sub mode is
always larger) and a DO_SET_MODE with sub mode (param3) 0 carry ArduCopter's mode number, as pymavlink and MAVProxy
send them to a generic quadrotor (:data:`~autopilot.vehicle.modes.ARDUCOPTER_MODES`; any other number →
TEMPORARILY_REJECTED, nothing changed). A DO_SET_MODE with a PX4 sub mode (AUTO.*) is still PX4's.

``intended_custom_mode`` of CURRENT_MODE is the mode last accepted from a ground station (0 before any); it
differs from ``custom_mode`` after a failsafe or a mode the commander changed by itself.
"""

from __future__ import annotations

import math
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink import standard_modes as sm
from autopilot.mavlink.commands import CommandOutcome, CommandRequest, CommandService
from autopilot.mavlink.service import SYSTEM_ID, Peer, SendFn
from autopilot.vehicle.modes import ARDUCOPTER_MODES, decode_custom_mode

M = mavlink2
CURRENT_MODE_PERIOD_S = 2.0  #: CURRENT_MODE's steady rate (0.5 Hz, the spec's suggestion)


class ModeService:
    """SET_MODE, DO_SET_MODE, DO_SET_STANDARD_MODE, AVAILABLE_MODES, CURRENT_MODE over the vehicle's commander.

    ``vehicle()`` gives the current vehicle (None before one exists: every change → TEMPORARILY_REJECTED);
    ``register_commands`` adds the two commands; :meth:`request_available_modes` answers REQUEST_MESSAGE(435).
    """

    handles = frozenset({"SET_MODE"})

    def __init__(self, send: SendFn, mav, vehicle: Callable, *, modes=sm.PX4_MODES, system_id: int = SYSTEM_ID,
                 arducopter_numbers: bool = False):
        self._send = send
        self.arducopter_numbers = arducopter_numbers
        self.system_id = system_id
        self.mav = mav
        self.vehicle = vehicle
        self.modes = tuple(modes)
        self.intended_custom_mode = 0
        self._last_custom: int | None = None
        self._next_current_s = 0.0
        self.counters = {"set_mode": 0, "refused": 0}

    # -- changing mode ---------------------------------------------------------------------------------
    def _set_mode(self, base_mode: float, main: float, sub: float) -> int:
        v = self.vehicle()
        if v is None:
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        result = v.commander.set_mode(base_mode, main, sub)
        if result == M.MAV_RESULT_ACCEPTED:
            self.intended_custom_mode = v.commander.mode.custom_mode
        else:
            self.counters["refused"] += 1
        return result

    def _set_arducopter_mode(self, base_mode: float, number: float) -> int:
        """ArduCopter's mode ``number`` → the PX4 main/sub of the mode it maps to; unmapped → refused."""
        mode = ARDUCOPTER_MODES.get(int(number)) if float(number).is_integer() else None
        if mode is None:
            self.counters["refused"] += 1
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        return self._set_mode(base_mode, mode.main_mode, mode.sub_mode)

    def handle(self, msg, peer: Peer, now_s: float) -> None:
        if msg.get_type() != "SET_MODE" or msg.target_system not in (0, self.system_id):
            return
        self.counters["set_mode"] += 1
        if self.arducopter_numbers and msg.custom_mode < 65536:
            result = self._set_arducopter_mode(msg.base_mode, msg.custom_mode)
        else:
            main, sub = decode_custom_mode(msg.custom_mode)
            result = self._set_mode(msg.base_mode, main, sub)
        self._send(self.mav.command_ack_encode(M.MAV_CMD_DO_SET_MODE, result, 0, 0, msg.get_srcSystem(),
                                               msg.get_srcComponent()), peer)

    def _cmd_do_set_mode(self, req: CommandRequest) -> int:
        if self.arducopter_numbers and req.param(3) == 0 and math.isfinite(req.param(2)):
            return self._set_arducopter_mode(req.param(1), req.param(2))
        return self._set_mode(req.param(1), req.param(2), req.param(3))

    def _cmd_set_standard_mode(self, req: CommandRequest) -> int:
        mode = sm.mode_for_standard(req.param(1), self.modes)
        if mode is None:
            return M.MAV_RESULT_FAILED
        main, sub = decode_custom_mode(mode.custom_mode)
        return self._set_mode(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def register_commands(self, commands: CommandService) -> None:
        commands.register(M.MAV_CMD_DO_SET_MODE, self._cmd_do_set_mode)
        commands.register(sm.MAV_CMD_DO_SET_STANDARD_MODE, self._cmd_set_standard_mode)

    # -- reporting -------------------------------------------------------------------------------------
    def request_available_modes(self, req: CommandRequest, peer: Peer | None):
        """REQUEST_MESSAGE(435): param2 0 (or NaN) every mode, N mode N (1-based); anything else DENIED."""
        indices = sm.requested_indices(req.param(2), len(self.modes))
        if indices is None:
            return M.MAV_RESULT_DENIED
        msgs = [sm.available_modes_message(self.modes, i) for i in indices]

        def send_all() -> None:
            for msg in msgs:
                self._send(msg, peer)
        return CommandOutcome(M.MAV_RESULT_ACCEPTED, after_ack=send_all)

    def current_mode(self):
        """CURRENT_MODE now, or None before the vehicle exists."""
        v = self.vehicle()
        if v is None:
            return None
        return sm.current_mode_message(v.commander.mode.custom_mode, self.intended_custom_mode, self.modes)

    def poll(self, now_s: float) -> None:
        v = self.vehicle()
        if v is None:
            return
        custom = v.commander.mode.custom_mode
        if custom != self._last_custom or now_s >= self._next_current_s:
            self._last_custom = custom
            self._next_current_s = now_s + CURRENT_MODE_PERIOD_S
            self._send(sm.current_mode_message(custom, self.intended_custom_mode, self.modes), None)


__all__ = ["ModeService", "CURRENT_MODE_PERIOD_S"]
