"""A crash as both processes report it: the record, its one-line description and its summary keys.

The plant detects crashes in its truth (sitl_plant/crash.py), the autopilot in its measurements
(autopilot/vehicle/failure_detector.py); both describe and summarise them alike, so `sitl up`'s session summary
and the tests read one format (``crashes``, ``crash_events``, ``crash_limits`` in each ``*_summary.json``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

#: Events listed in a summary (the count covers them all).
SUMMARY_EVENTS = 20


@dataclass(frozen=True)
class Crash:
    """One crash: when (s, the process's time), which kind (``"tilt"``, ``"impact"``), how bad (deg, m/s)."""

    t_s: float
    kind: str
    value: float

    def describe(self, tilt_limit_deg: float, impact_speed_mps: float) -> str:
        """``tilt 95 deg > 60 deg in the air`` / ``ground impact at 7.7 m/s > 2.5 m/s`` (≤ 43 characters)."""
        if self.kind == "tilt":
            return f"tilt {self.value:.0f} deg > {tilt_limit_deg:g} deg in the air"
        return f"ground impact at {self.value:.1f} m/s > {impact_speed_mps:g} m/s"


def crash_summary(crashes: Iterable[Crash], tilt_limit_deg: float, impact_speed_mps: float) -> dict:
    """The summary's keys: the count, the first :data:`SUMMARY_EVENTS` events, the limits."""
    crashes = list(crashes)
    return {"crashes": len(crashes),
            "crash_events": [{"t_s": round(c.t_s, 4), "kind": c.kind, "value": round(c.value, 3)}
                             for c in crashes[:SUMMARY_EVENTS]],
            "crash_limits": {"tilt_deg": tilt_limit_deg, "impact_mps": impact_speed_mps}}


__all__ = ["Crash", "crash_summary", "SUMMARY_EVENTS"]
