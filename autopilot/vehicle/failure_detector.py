"""Crash detection in the autopilot's own estimate (PX4's commander failure detector, FD_FAIL_R / FD_FAIL_P).

The plant judges crashes on its truth (sitl_plant/crash.py); this is what the vehicle itself can tell from what
it measures and estimates, so a ground station hears of a crash from the vehicle (STATUSTEXT) and the ``sitl``
commands waiting on it fail instead of reporting a landing. Pure: times and values in, :class:`Crash` out.

- **tilt**: the measured attitude's body z-axis more than ``crash_tilt_deg`` from the vertical
  (cos tilt = cos φ cos θ) while the vehicle has been off the ground; one event per excursion (the next one
  counts after it was upright again or came to rest).
- **impact**: the measured speed (the measured position differenced over ``SPEED_SPAN_TICKS`` ticks: the
  observers' velocity lags a free fall, their model expects the thrust commanded) was above
  ``crash_impact_speed_mps`` within the last ``IMPACT_WINDOW_S`` and the vehicle has come to a stop (below
  ``STOPPED_MPS``) within ``GROUND_MARGIN_M`` of the lowest point it has stood on: it hit the ground. Disarmed or
  not (a vehicle whose motors were stopped in the air falls just as hard).
"""

from __future__ import annotations

import math
from collections import deque

from sitl_common.crash import Crash

#: The measured speed is the position's change over this many ticks (0.05 s at 100 Hz: noise ~0.03 m/s).
SPEED_SPAN_TICKS = 5
#: A longer pause between two measurements (s) starts the speed afresh.
GAP_S = 0.1
#: An impact is a stop at the ground less than this long (s) after the vehicle was faster than the limit.
IMPACT_WINDOW_S = 1.0
#: Stopped: the estimated speed below this (m/s).
STOPPED_MPS = 0.5
#: At the ground: within this (m) of the lowest point the vehicle has stood on.
GROUND_MARGIN_M = 0.5
#: Off the ground: this far (m) above that point (arms the tilt check and the next impact).
AIRBORNE_M = 0.3


#: A crash's STATUSTEXT starts so (``Crash: ground impact at 7.7 m/s > 2.5 m/s``); ground tools look for it.
CRASH_PREFIX = "Crash:"


class FailureDetector:
    """``update(t_s, position_ned_m, roll_rad, pitch_rad) -> Crash | None`` per measurement (NED m, rad)."""

    def __init__(self, tilt_limit_deg: float, impact_speed_mps: float) -> None:
        self.tilt_limit_deg = float(tilt_limit_deg)
        self.impact_speed_mps = float(impact_speed_mps)
        self._cos_limit = math.cos(math.radians(tilt_limit_deg))
        self.crashes: list[Crash] = []
        self._ground_z: float | None = None  # the lowest point stood on (NED z, m; largest z)
        self._airborne = False  # off the ground since the last rest
        self._tilted = False  # inside a tilt excursion already counted
        self._track: deque[tuple[float, float, float, float]] = deque(maxlen=SPEED_SPAN_TICKS + 1)  # (t, x, y, z)
        self._fast: deque[tuple[float, float]] = deque()  # (t s, speed m/s) above the impact limit, in the window

    def update(self, t_s: float, position_ned_m, roll_rad: float, pitch_rad: float) -> Crash | None:
        x, y, z = position_ned_m
        track = self._track
        if track and t_s - track[-1][0] > GAP_S:  # samples were missing: no speed across the gap
            track.clear()
        track.append((t_s, x, y, z))
        t0, x0, y0, z0 = track[0]
        speed = math.sqrt((x - x0) ** 2 + (y - y0) ** 2 + (z - z0) ** 2) / (t_s - t0) if t_s > t0 else 0.0
        if not (math.isfinite(z) and math.isfinite(speed)):
            return None
        if self._ground_z is None or z > self._ground_z:
            self._ground_z = z
        height = self._ground_z - z
        fast = self._fast
        while fast and t_s - fast[0][0] > IMPACT_WINDOW_S:
            fast.popleft()
        if speed > self.impact_speed_mps:
            fast.append((t_s, speed))
        if height > AIRBORNE_M:
            self._airborne = True
        crash = None
        if height < GROUND_MARGIN_M and speed < STOPPED_MPS:  # at rest on the ground
            if self._airborne and fast:
                crash = Crash(t_s, "impact", max(v for _, v in fast))
            self._airborne = self._tilted = False
            fast.clear()
        cos_tilt = math.cos(roll_rad) * math.cos(pitch_rad)
        if crash is None and self._airborne and math.isfinite(cos_tilt):
            if cos_tilt >= self._cos_limit:
                self._tilted = False
            elif not self._tilted:
                self._tilted = True
                crash = Crash(t_s, "tilt", math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt)))))
        if crash is not None:
            self.crashes.append(crash)
        return crash

    def text(self, crash: Crash) -> str:
        """The crash's STATUSTEXT (≤ 50 characters)."""
        return f"{CRASH_PREFIX} {crash.describe(self.tilt_limit_deg, self.impact_speed_mps)}"


__all__ = ["FailureDetector", "Crash", "CRASH_PREFIX"]
