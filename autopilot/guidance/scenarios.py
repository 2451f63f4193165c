"""Scripted scenarios: reference sources the Offboard mode flies (RotorPy's template: ``sample(t) -> reference``).

A scenario is what ``autopilot --scenario NAME`` and ``sitl fly NAME`` fly: the commander arms the vehicle
(pre-arm checks as for any arm), flies the source in Offboard with the same failsafes, landed detection and logs
as every other mode, and holds when it ends. To add one, write a class with ``name``,
``observers_from_config``, ``duration_s`` and ``sample(t_s) -> Reference | None`` and list it in
:data:`SCENARIOS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from autopilot.control.types import Reference
from autopilot.guidance.trajectory import PaperTrajectory

#: Seconds the paper's flight lasts (Section 5, Figures 5-9).
PAPER_DURATION_S = 60.0


@dataclass(frozen=True)
class PaperScenario:
    """Eq 78 for ``duration_s`` seconds, time counted from the moment Offboard starts (the first sample).

    ``observers_from_config``: the observers start from the configured initial state
    (``fxteso.initial_position_ned_m`` / ``initial_euler_rad``, the paper's ξ̂(0)), not from the vehicle's
    estimate — the paper's initial conditions, which Table 1 depends on.
    """

    trajectory: PaperTrajectory = field(default_factory=PaperTrajectory)
    duration_s: float = PAPER_DURATION_S
    observers_from_config: bool = True
    name: str = "paper"

    def sample(self, t_s: float) -> Reference | None:
        if t_s >= self.duration_s:
            return None
        return self.trajectory.sample(t_s)


SCENARIOS = {"paper": PaperScenario}


def make_scenario(name: str, duration_s: float = 0.0, trajectory: PaperTrajectory | None = None):
    """The scenario ``name`` (None for ``"none"``); ``duration_s`` > 0 overrides its length."""
    if name == "none":
        return None
    try:
        cls = SCENARIOS[name]
    except KeyError:
        raise ValueError(f"run.scenario: unknown scenario {name!r}; choose none or {', '.join(SCENARIOS)}") from None
    kwargs = {}
    if duration_s > 0.0:
        kwargs["duration_s"] = float(duration_s)
    if trajectory is not None:
        kwargs["trajectory"] = trajectory
    return cls(**kwargs)


__all__ = ["PaperScenario", "SCENARIOS", "make_scenario", "PAPER_DURATION_S"]
