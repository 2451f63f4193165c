"""Angle helpers shared by the control laws and the guidance (pure)."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (−π, π]."""
    a = math.fmod(angle_rad + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


__all__ = ["wrap_pi", "TWO_PI"]
