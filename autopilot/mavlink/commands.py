"""MAVLink command microservice: COMMAND_LONG / COMMAND_INT → registered handler → COMMAND_ACK.

The app registers one handler per MAV_CMD (by number or name); a handler gets a :class:`CommandRequest`
and returns a MAV_RESULT (or a :class:`CommandOutcome` when it has a result_param2 or something to send
after the ACK, e.g. MAV_CMD_REQUEST_MESSAGE). Unregistered commands → MAV_RESULT_UNSUPPORTED.

A retransmission — the same command with the same frame and params from the same peer and source ids,
either with ``confirmation > 0`` within ``retry_window_s`` or within ``duplicate_window_s`` — is not applied
again: it is re-acknowledged with the first result. Commands registered ``repeatable`` (the message requests:
REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES, …) are answered in full on every copy: MAVSDK sends the same
request twice (its core and its Info plugin) and each copy must get its message. Cost per message is O(1) (a
bounded memory of recent commands); handler calls are rate limited (beyond ``max_rate_hz`` →
MAV_RESULT_TEMPORARILY_REJECTED).
"""

from __future__ import annotations

import logging
import math
import struct
from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable, Union

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.service import Peer, SendFn, addressed_to_us
from autopilot.vehicle.mission import GLOBAL_FRAMES

log = logging.getLogger(__name__)

INT32_MAX = 2**31 - 1


@dataclass(frozen=True)
class CommandRequest:
    """One command as the handler sees it. ``params`` are param1..param7; for COMMAND_INT in a global
    frame x/y are converted to degrees (INT32_MAX → NaN). ``frame`` is None for COMMAND_LONG."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None
    source: tuple[int, int]  # (sysid, compid) of the sender
    peer: Peer
    confirmation: int = 0

    def param(self, n: int) -> float:
        """param1..param7 (1-based, as the MAVLink docs number them)."""
        return self.params[n - 1]


@dataclass(frozen=True)
class CommandOutcome:
    result: int
    result_param2: int = 0
    after_ack: Callable[[], None] | None = None  # e.g. send the message MAV_CMD_REQUEST_MESSAGE asked for


Handler = Callable[[CommandRequest], Union[int, CommandOutcome]]


def command_id(command: int | str) -> int:
    """A MAV_CMD number from a number or a name ("MAV_CMD_NAV_TAKEOFF" or "NAV_TAKEOFF")."""
    if isinstance(command, int):
        return command
    name = command if command.startswith("MAV_CMD_") else "MAV_CMD_" + command
    value = getattr(mavlink2, name, None)
    if not isinstance(value, int):
        raise ValueError(f"unknown MAV_CMD {command!r}")
    return value


def request_from_message(msg, peer: Peer) -> CommandRequest:
    source = (msg.get_srcSystem(), msg.get_srcComponent())
    head = (msg.param1, msg.param2, msg.param3, msg.param4)
    if msg.get_type() == "COMMAND_INT":
        scale = 1e-7 if msg.frame in GLOBAL_FRAMES else 1.0
        x = math.nan if msg.x == INT32_MAX else msg.x * scale
        y = math.nan if msg.y == INT32_MAX else msg.y * scale
        return CommandRequest(msg.command, (*head, x, y, msg.z), msg.frame, source, peer)
    return CommandRequest(msg.command, (*head, msg.param5, msg.param6, msg.param7), None, source, peer,
                          msg.confirmation)


def _key(req: CommandRequest) -> tuple:
    # params as bytes so that NaN == NaN (NaN is a common "unchanged" value in commands)
    return (req.peer, req.source, req.command, req.frame, struct.pack("<7d", *req.params))


class CommandService:
    handles = frozenset({"COMMAND_LONG", "COMMAND_INT"})

    def __init__(self, send: SendFn, mav, *, duplicate_window_s: float = 0.5, retry_window_s: float = 5.0,
                 remember: int = 64, max_rate_hz: float = 200.0):
        self._send = send
        self.mav = mav
        self.handlers: dict[int, Handler] = {}
        self.repeatable: set[int] = set()
        self.duplicate_window_s = duplicate_window_s
        self.retry_window_s = retry_window_s
        self.remember = remember
        self.max_rate_hz = max_rate_hz
        self._recent: OrderedDict[tuple, tuple[float, CommandOutcome]] = OrderedDict()
        self._tokens = max_rate_hz
        self._last_s: float | None = None
        self.counters = {"applied": 0, "duplicates": 0, "unsupported": 0, "rejected_rate": 0, "handler_errors": 0}

    def register(self, command: int | str, handler: Handler, *, repeatable: bool = False) -> None:
        """``repeatable``: every copy runs the handler (it only sends something, e.g. a requested message)."""
        cid = command_id(command)
        self.handlers[cid] = handler
        if repeatable:
            self.repeatable.add(cid)
        else:
            self.repeatable.discard(cid)

    def _ack(self, req: CommandRequest, outcome: CommandOutcome) -> None:
        self._send(self.mav.command_ack_encode(req.command, int(outcome.result), 0, int(outcome.result_param2),
                                               req.source[0], req.source[1]), req.peer)

    def handle(self, msg, peer: Peer, now_s: float) -> None:
        if not addressed_to_us(msg, self.mav.srcSystem):
            return
        req = request_from_message(msg, peer)
        key = _key(req)
        seen = None if req.command in self.repeatable else self._recent.get(key)
        if seen is not None:
            age = now_s - seen[0]
            if age <= self.duplicate_window_s or (req.confirmation > 0 and age <= self.retry_window_s):
                self.counters["duplicates"] += 1
                self._ack(req, CommandOutcome(seen[1].result, seen[1].result_param2))
                return
        outcome = self._apply(req, now_s)
        self._ack(req, outcome)
        if outcome.after_ack is not None:
            try:
                outcome.after_ack()
            except Exception:
                log.exception("after-ack action of command %d failed", req.command)
        if outcome.result != mavlink2.MAV_RESULT_TEMPORARILY_REJECTED:
            self._recent.pop(key, None)
            self._recent[key] = (now_s, CommandOutcome(outcome.result, outcome.result_param2))
            while len(self._recent) > self.remember:
                self._recent.popitem(last=False)

    def _apply(self, req: CommandRequest, now_s: float) -> CommandOutcome:
        handler = self.handlers.get(req.command)
        if handler is None:
            self.counters["unsupported"] += 1
            return CommandOutcome(mavlink2.MAV_RESULT_UNSUPPORTED)
        if self._last_s is not None:
            self._tokens = min(self.max_rate_hz, self._tokens + (now_s - self._last_s) * self.max_rate_hz)
        self._last_s = now_s
        if self._tokens < 1.0:
            self.counters["rejected_rate"] += 1
            return CommandOutcome(mavlink2.MAV_RESULT_TEMPORARILY_REJECTED)
        self._tokens -= 1.0
        try:
            out = handler(req)
            outcome = out if isinstance(out, CommandOutcome) else CommandOutcome(int(out))
        except Exception:  # a handler bug answers FAILED, never takes the process down
            self.counters["handler_errors"] += 1
            log.exception("handler of command %d failed", req.command)
            return CommandOutcome(mavlink2.MAV_RESULT_FAILED)
        self.counters["applied"] += 1
        return outcome

    def poll(self, now_s: float) -> None:
        pass  # nothing times out on the vehicle side of the command protocol


__all__ = ["CommandService", "CommandRequest", "CommandOutcome", "Handler", "command_id", "request_from_message"]
