"""Offboard (PX4's OFFBOARD): fly references that come from outside the navigator.

A :class:`ReferenceSource` gives the reference for each tick, ``sample(t_s)`` with ``t_s`` the seconds since
the mode started, or None once it has nothing more to fly. The scripted scenarios are such sources
(:mod:`autopilot.guidance.scenarios`: the paper's eq 78 flight), flown with the same commander, failsafes,
landed detection and logs as every other mode — the way PX4 flies an offboard computer's setpoints. The
reference is flown exactly as given (no smoothing): a scenario's steps are part of the experiment. When the
source ends the vehicle holds where the reference stopped ("Scenario complete"); on leaving, the guidance
takes over from the last reference (position, velocity and heading), so the hand-over never steps.
"""

from __future__ import annotations

from typing import Protocol

from autopilot.control.types import Reference
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.navigator.base import INFO, Navigator, NavigatorMode
from autopilot.vehicle.types import Output


class ReferenceSource(Protocol):
    """What Offboard flies (RotorPy's template: one small object per trajectory)."""

    name: str
    #: start the observers from the controller's configured initial state (the paper's initial conditions)
    #: instead of from the vehicle's estimate when the mode begins
    observers_from_config: bool

    def sample(self, t_s: float) -> Reference | None:
        """The reference ``t_s`` seconds after the mode started, or None when the source is done."""


class OffboardMode(NavigatorMode):
    mode = FlightMode.OFFBOARD

    def __init__(self, source: ReferenceSource) -> None:
        super().__init__()
        self.source = source
        self.observers_from_config = bool(source.observers_from_config)
        self.finished = False
        self.t_rel_s = 0.0  # the source's time at the last tick
        self._t0 = 0.0
        self._last: Reference | None = None

    def on_activation(self, nav: Navigator) -> None:
        self.output = Output.CLOSED_LOOP  # offboard flies from the ground too
        self._t0 = nav.t
        self._last = None

    def on_active(self, nav: Navigator):
        self.t_rel_s = nav.t - self._t0
        ref = self.source.sample(self.t_rel_s)
        if ref is None:
            self.finished = True
            nav.announce(INFO, f"Scenario {self.source.name} complete")
            return FlightMode.HOLD
        self._last = ref
        return None

    def on_inactive(self, nav: Navigator) -> None:
        ref = self._last
        if ref is not None:  # the guidance takes over from where the reference is, moving as it moves
            nav.guidance.reset(nav.t, ref.position_ned_m, float(ref.yaw_rad), ref.velocity_ned_mps)

    def on_touchdown(self, nav: Navigator):
        return None  # the source decides; the auto-disarm still applies once landed after a flight

    def reference(self, nav: Navigator) -> Reference:
        return self._last if self._last is not None else nav.guidance.sample(nav.t)


__all__ = ["OffboardMode", "ReferenceSource"]
