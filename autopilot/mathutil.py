"""Small numeric helpers shared by the autopilot's pure modules (control laws, guidance, vehicle, HIL link)."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (−π, π]."""
    a = math.fmod(angle_rad + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def all_finite(values) -> bool:
    """Every value finite? (A finite sum proves it at C speed; only a non-finite sum is checked one by one,
    since finite values can overflow.)"""
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


__all__ = ["wrap_pi", "all_finite", "TWO_PI"]
