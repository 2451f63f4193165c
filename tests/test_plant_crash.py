"""Crash detection in the plant's truth (sitl_plant.crash): tilt past the limit in the air, ground impact above
the speed limit — against the pure detector, and in the real plant process flown into a flip and a fall."""

from __future__ import annotations

import json
import math

import pytest

from sitl_plant.airframe import euler_to_quaternion
from sitl_plant.config import CrashParams
from sitl_plant.crash import CrashDetector, tilt_rad
from test_plant_link import PlantProcess, ReplyingAutopilot


class T:
    """A truth with just what the detector reads."""

    def __init__(self, t_s=0.0, roll=0.0, pitch=0.0, v=(0.0, 0.0, 0.0), on_ground=False):
        self.t_s, self.velocity_ned_mps, self.on_ground = t_s, v, on_ground
        self.quaternion = euler_to_quaternion(roll, pitch, 0.3)


def test_tilt_is_the_angle_of_the_body_z_axis_from_the_vertical():
    for roll, pitch in ((0.0, 0.0), (0.4, 0.0), (0.0, -0.7), (0.3, 0.4)):
        expected = math.acos(math.cos(roll) * math.cos(pitch))
        assert tilt_rad(euler_to_quaternion(roll, pitch, 1.1)) == pytest.approx(expected, abs=1e-9)
    assert tilt_rad(euler_to_quaternion(math.pi, 0.0, 0.0)) == pytest.approx(math.pi)


def test_one_event_per_tilt_excursion_and_per_hard_impact():
    d = CrashDetector(CrashParams(tilt_limit_deg=60.0, impact_speed_mps=2.5))
    level, steep = T(roll=0.2), T(t_s=1.0, roll=math.radians(70))
    assert d.update(level, level) is None
    crash = d.update(level, steep)
    assert crash.kind == "tilt" and crash.value == pytest.approx(70, abs=1e-6) and crash.t_s == 1.0
    assert d.update(steep, T(roll=math.radians(120))) is None  # the same excursion
    assert d.update(steep, level) is None
    assert d.update(level, steep).kind == "tilt"  # upright in between: a new one
    # touchdowns: 1.5 m/s is a landing, 4 m/s an impact; resting on the ground is neither
    falling, ground = T(v=(0.0, 0.0, 1.5)), T(t_s=2.0, on_ground=True)
    assert d.update(falling, ground) is None
    hit = d.update(T(v=(3.0, 0.0, 2.6)), ground)
    assert hit.kind == "impact" and hit.value == pytest.approx(math.hypot(3.0, 2.6))
    assert d.update(ground, ground) is None


def test_the_plant_counts_a_flip_and_a_hard_impact(tmp_path):
    """Climb for 1 s, roll hard (a flip in the air: tilt), cut the motors (the fall: impact), idle on the ground."""
    log_dir = tmp_path / "logs"

    def fractions(k: int):
        if k < 100:
            return (0.72,) * 4  # climb
        if k < 115:
            return (0.9, 0.3, 0.3, 0.9)  # motors 1, 4 (left) fast: rolls right, past 60 deg
        return (0.0,) * 4  # motors off: falls

    with PlantProcess("--duration", "5", "--log-dir", str(log_dir), "--wind-intensity", "none") as plant:
        flyer = ReplyingAutopilot(plant.address, fractions=fractions)
        flyer.start()
        assert plant.wait(60) == 0
        flyer.finish()
    summary = json.loads((log_dir / "plant_summary.json").read_text())
    kinds = [e["kind"] for e in summary["crash_events"]]
    assert summary["crashes"] == len(kinds) >= 2 and kinds[0] == "tilt" and "impact" in kinds
    impact = next(e for e in summary["crash_events"] if e["kind"] == "impact")
    assert impact["value"] > 2.5 and summary["crash_limits"] == {"tilt_deg": 60.0, "impact_mps": 2.5}
    out = plant.output()
    assert out.count("crash at t = ") == summary["crashes"] and "ground impact at" in out
    assert f"crashes {summary['crashes']}" in out
