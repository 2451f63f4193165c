"""Table 1 metric definitions on signals with known closed forms."""

import numpy as np
import pytest

from gcs_tools.metrics import FlightRecord, error_metrics, flight_outcome, summarize


def test_constant_error_metrics():
    t = np.arange(6000) * 0.01
    m = error_metrics(t, np.full_like(t, 0.5))
    assert m["mse"] == pytest.approx(0.25)
    assert m["rmse"] == pytest.approx(0.5)
    assert m["iae"] == pytest.approx(0.5 * 60.0)
    assert m["ise"] == pytest.approx(0.25 * 60.0)
    # ITAE = ∫ t |e| dt = 0.5 * T²/2 (rectangle rule: within one step)
    assert m["itae"] == pytest.approx(0.5 * 60.0**2 / 2, rel=1e-3)


def test_sine_error_rms():
    t = np.arange(100_000) * 1e-3
    m = error_metrics(t, 2.0 * np.sin(2 * np.pi * t))
    assert m["rmse"] == pytest.approx(2.0 / np.sqrt(2), rel=1e-4)
    assert m["iae"] == pytest.approx(2.0 * (2 / np.pi) * 100.0, rel=1e-3)


def test_record_columns_round_trip():
    n = 5
    rng = np.random.default_rng(0)
    kw = {name: rng.normal(size=(n, w)) for name, w in [
        ("position_true", 3), ("position_ref", 3), ("position_est", 3), ("position_meas", 3),
        ("disturbance_true", 3), ("disturbance_est", 3), ("torque_nm", 3), ("euler_true", 3), ("euler_est", 3),
        ("euler_ref", 3), ("gain_k1", 6), ("sigma", 6), ("motor_speeds_rad_s", 4), ("wind_ned_mps", 3)]}
    rec = FlightRecord(t_s=np.arange(n) * 0.01, thrust_n=rng.normal(size=n), **kw)
    back = FlightRecord.from_columns(rec.as_columns())
    for name, arr in kw.items():
        np.testing.assert_array_equal(getattr(back, name), arr)
    assert "gain_k1_yaw" in rec.as_columns()


def test_summarize_mean_sd():
    runs = [{"position": {"x": {"rmse": v}}, "disturbance_estimation": {}, "position_estimation": {},
             "control_norms": {"thrust": 2 * v}} for v in (1.0, 2.0, 3.0)]
    s = summarize(runs)
    assert s["position"]["x"]["rmse"]["mean"] == pytest.approx(2.0)
    assert s["position"]["x"]["rmse"]["sd"] == pytest.approx(1.0)
    assert s["control_norms"]["thrust"]["mean"] == pytest.approx(4.0)


def _hover_record(z, euler=None):
    """A record that follows z(t) exactly (reference = truth), level unless ``euler`` is given."""
    n = len(z)
    pos = np.column_stack([np.zeros(n), np.zeros(n), z])
    zeros3, zeros6 = np.zeros((n, 3)), np.zeros((n, 6))
    return FlightRecord(t_s=np.arange(n) * 0.01, position_true=pos, position_ref=pos.copy(), position_est=pos,
                        position_meas=pos, disturbance_true=zeros3, disturbance_est=zeros3, thrust_n=np.zeros(n),
                        torque_nm=zeros3, euler_true=zeros3 if euler is None else euler, euler_est=zeros3,
                        euler_ref=zeros3, gain_k1=zeros6, sigma=zeros6, motor_speeds_rad_s=np.zeros((n, 4)),
                        wind_ned_mps=zeros3)


def test_flight_outcome_tilt_crash_and_divergence():
    climb = np.concatenate([np.linspace(0.0, -2.0, 100), np.full(100, -2.0)])
    euler = np.zeros((200, 3))
    euler[50] = (0.3, 0.4, 1.0)  # tilt = arccos(cos 0.3 cos 0.4), whatever the yaw
    ok = flight_outcome(_hover_record(climb, euler))
    assert ok["max_tilt_rad"] == pytest.approx(np.arccos(np.cos(0.3) * np.cos(0.4)))
    assert not ok["crashed"] and not ok["diverged"]
    assert not flight_outcome(_hover_record(np.zeros(50)))["crashed"]  # never took off: not a crash
    fell = flight_outcome(_hover_record(np.concatenate([climb, np.linspace(-2.0, 0.0, 50)])))
    assert fell["crashed"] and not fell["diverged"]
    blown = _hover_record(climb)
    blown.position_true = blown.position_true + np.array([0.0, 11.0, 0.0]) * (np.arange(200) >= 150)[:, None]
    assert flight_outcome(blown)["diverged"]
    nan = _hover_record(climb)
    nan.thrust_n[7] = np.nan
    assert flight_outcome(nan)["diverged"]
