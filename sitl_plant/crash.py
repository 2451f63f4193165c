"""Crash detection in the plant's truth (pure: truths in, events out; the tick loop reports them).

Two ways a flight ends badly, both judged on the true state, never on what the autopilot believes:

- **tilt**: in the air, the body z-axis more than ``tilt_limit_deg`` from the vertical
  (cos tilt = 1 − 2(q_x² + q_y²) for the body→NED quaternion), i.e. flipping or falling over. One event
  per excursion: the next one counts only after the vehicle was upright again (tilt below the limit) or
  came to rest on the ground.
- **impact**: touching the ground faster than ``impact_speed_mps`` — the speed (norm of the NED velocity)
  at the start of the tick in which the vehicle touched down, at most one control tick before the
  contact (the airframe's ground contact then stops the vehicle, docs/physics.md).
"""

from __future__ import annotations

import math
from typing import Any

from sitl_common.crash import Crash
from sitl_plant.config import CrashParams


def tilt_rad(quaternion: tuple[float, float, float, float]) -> float:
    """Angle between the body z-axis and the vertical of a body→NED quaternion (w, x, y, z)."""
    _, x, y, _ = quaternion
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))


class CrashDetector:
    """``update(before, after)`` per control tick with the truths at its start and end → a :class:`Crash` or None."""

    def __init__(self, params: CrashParams) -> None:
        self.params = params
        self._tilt_limit_rad = math.radians(params.tilt_limit_deg)
        self._tilted = False  # inside a tilt excursion already counted

    def reset(self) -> None:
        self._tilted = False

    def update(self, before: Any, after: Any) -> Crash | None:
        if after.on_ground:
            self._tilted = False
            if not before.on_ground:
                speed = math.sqrt(sum(v * v for v in before.velocity_ned_mps))
                if speed > self.params.impact_speed_mps:
                    return Crash(after.t_s, "impact", speed)
            return None
        tilt = tilt_rad(after.quaternion)
        if tilt <= self._tilt_limit_rad:
            self._tilted = False
            return None
        if self._tilted:
            return None
        self._tilted = True
        return Crash(after.t_s, "tilt", math.degrees(tilt))


__all__ = ["Crash", "CrashDetector", "tilt_rad"]
