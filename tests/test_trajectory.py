"""Eq 78: values, continuity at the phase changes, analytic derivatives vs finite differences, vectorised form."""

import math

import numpy as np
import pytest

from autopilot.guidance.trajectory import PaperTrajectory

TRAJ = PaperTrajectory()
KINKS = (5.0, 10.0)


def test_hover_then_circle_values():
    r = TRAJ.sample(2.0)
    np.testing.assert_array_equal(r.position_ned_m, [0.0, 0.0, -2.0])
    np.testing.assert_array_equal(r.velocity_ned_mps, 0.0)
    assert r.yaw_rad == 0.0 and r.yaw_rate_rad_s == 0.0
    # half a circle after 5 s: x_d = (cos π − 1)/0.3, y_d = 0
    t = 5.0 + math.pi / 0.3
    r = TRAJ.sample(t)
    assert r.position_ned_m[0] == pytest.approx(-2.0 / 0.3)
    assert r.position_ned_m[1] == pytest.approx(0.0, abs=1e-12)
    assert r.position_ned_m[2] == pytest.approx(-2.0 - 0.1 * (t - 10.0))
    assert r.yaw_rad == pytest.approx(math.pi)
    r = TRAJ.sample(60.0)
    assert r.position_ned_m[2] == pytest.approx(-7.0) and r.yaw_rad == pytest.approx(16.5)
    # the speed along the circle is 1 m/s
    assert np.linalg.norm(TRAJ.sample(33.3).velocity_ned_mps[:2]) == pytest.approx(1.0)


def test_position_is_continuous_at_the_phase_changes():
    for t in KINKS:
        before, after = TRAJ.sample(t - 1e-9), TRAJ.sample(t + 1e-9)
        np.testing.assert_allclose(before.position_ned_m, after.position_ned_m, atol=1e-8)
        assert before.yaw_rad == pytest.approx(after.yaw_rad, abs=1e-8)


def test_derivatives_match_finite_differences():
    h = 1e-5
    ts = np.linspace(0.0, 62.0, 311)
    ts = ts[np.min(np.abs(ts[:, None] - np.array(KINKS)), axis=1) > 2 * h]
    for t in ts:
        r, rp, rm = TRAJ.sample(t), TRAJ.sample(t + h), TRAJ.sample(t - h)
        np.testing.assert_allclose((np.subtract(rp.position_ned_m, rm.position_ned_m)) / (2 * h), r.velocity_ned_mps, atol=1e-6)
        np.testing.assert_allclose((np.subtract(rp.velocity_ned_mps, rm.velocity_ned_mps)) / (2 * h), r.acceleration_ned_mps2,
                                   atol=1e-6)
        assert (rp.yaw_rad - rm.yaw_rad) / (2 * h) == pytest.approx(r.yaw_rate_rad_s, abs=1e-6)
        assert (rp.yaw_rate_rad_s - rm.yaw_rate_rad_s) / (2 * h) == pytest.approx(r.yaw_acc_rad_s2, abs=1e-6)


def test_vectorised_equals_scalar():
    ts = np.linspace(-1.0, 61.0, 97)
    arr = TRAJ.sample_array(ts)
    for i, t in enumerate(ts):
        r = TRAJ.sample(t)
        np.testing.assert_allclose(arr["position_ned_m"][i], r.position_ned_m, atol=1e-12)
        np.testing.assert_allclose(arr["velocity_ned_mps"][i], r.velocity_ned_mps, atol=1e-12)
        np.testing.assert_allclose(arr["acceleration_ned_mps2"][i], r.acceleration_ned_mps2, atol=1e-12)
        assert arr["yaw_rad"][i] == pytest.approx(r.yaw_rad, abs=1e-12)
        assert arr["yaw_rate_rad_s"][i] == r.yaw_rate_rad_s and arr["yaw_acc_rad_s2"][i] == r.yaw_acc_rad_s2
    assert arr["position_ned_m"].shape == (97, 3) and arr["yaw_rad"].shape == (97,)
