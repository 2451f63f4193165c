"""Failsafe monitor: GCS link loss, sensor-stream loss, low battery → one announced action each (pure logic).

PX4's data-link-loss behaviour (COM_DL_LOSS_T, NAV_DLL_ACT): the link counts as *lost* only after a GCS was
seen at least once (a vehicle flown by a script that never sends HEARTBEATs has no link to lose), and the action
is taken only while armed and in the air ("no datalink failsafe on ground"). The app applies the timeouts on
its own clock (wall time: in lockstep the simulated clock runs many times faster than a GCS's 1 Hz heartbeat)
and passes booleans. Each loss is announced once per episode and its action taken once, when the vehicle is
(or becomes) armed and flying; a regained link or sensor stream is announced too.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from autopilot.config import FailsafeParams


class FailsafeAction(enum.IntEnum):
    """What the commander does; ordered by precedence (a higher value wins)."""

    NONE = 0
    HOLD = 1
    RETURN = 2
    LAND = 3
    DESCEND = 4  # open-loop descent: the estimate is not trusted any more
    DISARM = 5


#: FailsafeParams action codes (PX4's NAV_DLL_ACT numbering) → actions.
_CONFIGURED = {0: FailsafeAction.NONE, 1: FailsafeAction.HOLD, 2: FailsafeAction.RETURN, 3: FailsafeAction.LAND}
_VERB = {FailsafeAction.NONE: "", FailsafeAction.HOLD: ", holding", FailsafeAction.RETURN: ", returning",
         FailsafeAction.LAND: ", landing", FailsafeAction.DESCEND: ", descending", FailsafeAction.DISARM: ", disarming"}


@dataclass(frozen=True)
class FailsafeEvent:
    kind: str  # gcs_lost, gcs_regained, sensors_lost, sensors_regained, battery_low, battery_critical
    action: FailsafeAction
    severity: int  # MAV_SEVERITY
    text: str  # STATUSTEXT, ≤ 50 characters


_NO_EVENTS: list = []  # (never appended to)


class FailsafeMonitor:
    def __init__(self, params: FailsafeParams):
        self.params = params
        self.gcs_seen = False
        self.gcs_lost = False
        self.sensors_lost = False
        self.control_lost = False  # the controller gave no finite command for failsafe.sensor_timeout_s
        self.battery_level = 0  # 0 ok, 1 low, 2 critical
        self._pending = {"gcs": False, "sensors": False, "control": False}  # actions waiting for armed/flying

    def update(self, gcs_link_alive: bool, sensors_alive: bool, battery_remaining: float, armed: bool,
               in_air: bool, control_alive: bool = True) -> list[FailsafeEvent]:
        """Events of this tick (usually none)."""
        if (sensors_alive and control_alive and not (self.sensors_lost or self.control_lost)
                and gcs_link_alive is self.gcs_seen and not self.gcs_lost
                and battery_remaining > self.params.battery_low and self.battery_level == 0):
            self._pending["sensors"] = self._pending["control"] = False
            return _NO_EVENTS  # the usual tick: nothing lost, nothing to announce
        events: list[FailsafeEvent] = []
        flying = armed and in_air
        # GCS link
        if gcs_link_alive:
            if self.gcs_lost:
                events.append(FailsafeEvent("gcs_regained", FailsafeAction.NONE, mavlink.MAV_SEVERITY_INFO,
                                            "GCS link regained"))
            self.gcs_seen, self.gcs_lost, self._pending["gcs"] = True, False, False
        elif self.gcs_seen and not self.gcs_lost:
            self.gcs_lost, self._pending["gcs"] = True, True
            if not flying:
                events.append(FailsafeEvent("gcs_lost", FailsafeAction.NONE, mavlink.MAV_SEVERITY_WARNING,
                                            "GCS link lost"))
        if self._pending["gcs"] and flying:
            self._pending["gcs"] = False
            action = _CONFIGURED[self.params.gcs_loss_action]
            events.append(FailsafeEvent("gcs_lost", action, mavlink.MAV_SEVERITY_CRITICAL,
                                        f"Failsafe: GCS link lost{_VERB[action]}"))
        # sensor stream and controller: without either the closed loop cannot fly
        events += self._stream("sensors", "sensor data", sensors_alive, armed, in_air)
        events += self._stream("control", "control output", control_alive, armed, in_air)
        # battery (the remaining charge only falls, so each level is announced once)
        p = self.params
        pct = round(100.0 * battery_remaining)
        if self.battery_level < 1 and battery_remaining <= p.battery_low:
            self.battery_level = 1
            events.append(FailsafeEvent("battery_low", FailsafeAction.NONE, mavlink.MAV_SEVERITY_WARNING,
                                        f"Low battery: {pct}% remaining"))
        if self.battery_level < 2 and battery_remaining <= p.battery_critical:
            self.battery_level = 2
            action = _CONFIGURED[p.battery_action] if flying else FailsafeAction.NONE
            events.append(FailsafeEvent("battery_critical", action, mavlink.MAV_SEVERITY_CRITICAL,
                                        f"Failsafe: battery critical {pct}%{_VERB[action]}"))
        return events

    def _stream(self, kind: str, what: str, alive: bool, armed: bool, in_air: bool) -> list[FailsafeEvent]:
        """Loss/regain of a stream the closed loop needs (sensor data, controller output): lost in the air →
        DESCEND (open loop), on the ground → DISARM; each loss announced once, its action taken once armed."""
        lost = getattr(self, kind + "_lost")
        if alive and not lost:  # the usual tick
            self._pending[kind] = False
            return []
        events: list[FailsafeEvent] = []
        if alive:
            if lost:
                events.append(FailsafeEvent(f"{kind}_regained", FailsafeAction.NONE, mavlink.MAV_SEVERITY_INFO,
                                            f"{what.capitalize()} regained"))
            setattr(self, f"{kind}_lost", False)
            self._pending[kind] = False
        elif not lost:
            setattr(self, f"{kind}_lost", True)
            self._pending[kind] = True
            if not armed:
                events.append(FailsafeEvent(f"{kind}_lost", FailsafeAction.NONE, mavlink.MAV_SEVERITY_WARNING,
                                            f"{what.capitalize()} lost"))
        if self._pending[kind] and armed:
            self._pending[kind] = False
            action = FailsafeAction.DESCEND if in_air else FailsafeAction.DISARM
            events.append(FailsafeEvent(f"{kind}_lost", action, mavlink.MAV_SEVERITY_CRITICAL,
                                        f"Failsafe: {what} lost{_VERB[action]}"))
        return events


__all__ = ["FailsafeAction", "FailsafeEvent", "FailsafeMonitor"]
