"""The three controllers by name, in closed loop with the paper's nominal model (eqs 13-21) under a constant
disturbance and a mass error; the nominal-input convention; bad input."""

import math

import numpy as np
import pytest

from autopilot.config import CONTROLLER_NAMES, load_config
from autopilot.control.controllers import make_controller
from autopilot.control.types import Command, Measurement, Reference
from sitl_common.config import ConfigError

CFG = load_config(environ={})
DT = 1.0 / CFG.controller.rate_hz
MASS_KG = 2.0  # the plant; the controller believes m_u = 1.75
G = 9.81
FORCE_N = (0.8, -0.6, 1.5)  # constant external force (a steady wind's drag), NED
TORQUE_NM = (0.01, -0.01, 0.005)  # constant disturbance torque
SET_POINT = (1.0, -1.0, -2.0)
YAW_SET = 0.5


def _derivative(s, thrust, tau):
    """Eqs 16-21 (eq 20 with the standard rotation's sign), with the constant disturbances."""
    x, y, z, vx, vy, vz, ph, th, ps, dph, dth, dps = s
    cph, sph, cth, sth, cps, sps = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th), math.cos(ps), math.sin(ps)
    k = thrust / MASS_KG
    jx, jy, jz = CFG.vehicle.inertia_kgm2
    return (vx, vy, vz,
            -k * (cph * sth * cps + sph * sps) + FORCE_N[0] / MASS_KG,
            -k * (cph * sth * sps - sph * cps) + FORCE_N[1] / MASS_KG,
            G - k * cph * cth + FORCE_N[2] / MASS_KG,
            dph, dth, dps, (tau[0] + TORQUE_NM[0]) / jx, (tau[1] + TORQUE_NM[1]) / jy, (tau[2] + TORQUE_NM[2]) / jz)


def _wrench(omega):
    """Eqs 13-15 written out independently of the allocator."""
    v = CFG.vehicle
    w1, w2, w3, w4 = (o * o for o in omega)
    arm = v.arm_length_m * math.sin(math.pi / 4) * v.thrust_coeff
    return (v.thrust_coeff * (w1 + w2 + w3 + w4),
            (arm * (w1 - w2 - w3 + w4), arm * (w1 + w2 - w3 - w4), v.moment_coeff * (-w1 + w2 - w3 + w4)))


def _rk4(s, thrust, tau, h):
    def add(a, b, c):
        return tuple(ai + c * bi for ai, bi in zip(a, b))
    k1 = _derivative(s, thrust, tau)
    k2 = _derivative(add(s, k1, h / 2), thrust, tau)
    k3 = _derivative(add(s, k2, h / 2), thrust, tau)
    k4 = _derivative(add(s, k3, h), thrust, tau)
    return tuple(si + h / 6 * (a + 2 * b + 2 * c + d) for si, a, b, c, d in zip(s, k1, k2, k3, k4))


def _set_point_reference():
    return Reference(position_ned_m=np.array(SET_POINT), velocity_ned_mps=np.zeros(3),
                     acceleration_ned_mps2=np.zeros(3), yaw_rad=YAW_SET)


def fly(name, duration_s=20.0, seed=0, noise=True):
    """Closed loop: controller at 100 Hz, plant RK4 at 400 Hz with the motor speeds held."""
    ctrl = make_controller(name, CFG)
    rng = np.random.default_rng(seed)
    s = (0.0,) * 12
    ref = _set_point_reference()
    log = []
    for k in range(int(round(duration_s / DT))):
        t = k * DT
        pos_noise = rng.normal(0.005, 0.001, 3) if noise else np.zeros(3)
        att_noise = rng.normal(0.001, 0.001, 3) if noise else np.zeros(3)
        meas = Measurement(t_s=t, position_ned_m=np.array(s[0:3]) + pos_noise, euler_rad=np.array(s[6:9]) + att_noise)
        cmd = ctrl.update(t, meas, ref)
        thrust, tau = _wrench(cmd.motor_speeds_rad_s)
        v0 = s[3:6]
        for _ in range(4):
            s = _rk4(s, thrust, tau, DT / 4)
        mean_acc = (np.array(s[3:6]) - np.array(v0)) / DT
        log.append((cmd, np.array(s), mean_acc - np.array(cmd.diagnostics.nominal_input[:3])))
    return log


@pytest.fixture(scope="module")
def flights():
    return {name: fly(name) for name in CONTROLLER_NAMES}


# Without a linear K2 σ term (NESO-ASMC's eq 83) or without ξ̂3 (asmc-nodc), the gain only adapts while
# |σ| > μ, so the error settles inside the band |e| ≲ μ/λ = 0.05 m; with both it goes to the noise level.
@pytest.mark.parametrize("name, tol_m", [("fxteso-asmc", 0.02), ("asmc-nodc", 0.07), ("neso-asmc", 0.07)])
def test_converges_to_the_set_point(flights, name, tol_m):
    log = flights[name]
    final = np.array([s for _, s, _ in log[-200:]])  # the last 2 s
    np.testing.assert_allclose(final[:, 0:3].mean(axis=0), SET_POINT, atol=tol_m)
    assert np.max(np.abs(final[:, 0:3] - SET_POINT)) < tol_m + 0.05
    assert np.max(np.abs(final[:, 8] - YAW_SET)) < 0.05
    assert np.max(np.abs(final[:, 3:6])) < 0.1  # at rest
    for cmd, _, _ in log:
        assert 0.0 <= cmd.thrust_n <= 30.0
        assert all(0.0 <= w <= CFG.vehicle.omega_max_rad_s for w in cmd.motor_speeds_rad_s)


@pytest.mark.parametrize("name", ["fxteso-asmc", "neso-asmc"])
def test_observer_estimates_the_total_disturbance(flights, name):
    """ẑ3 ≈ a_true − nominal_input: the mass error and the external force, in m/s²."""
    log = flights[name]
    z3 = np.array([c.diagnostics.z3[:3] for c, _, _ in log[-300:]])
    truth = np.array([d for _, _, d in log[-300:]])
    np.testing.assert_allclose(z3.mean(axis=0), truth.mean(axis=0), atol=0.05)
    # at hover (z̈ = 0: T cφ cθ = m g + δz) ξ3z = T cφ cθ (1/m_u − 1/m) + δz/m, the mass error plus the force
    expected_z = (MASS_KG * G + FORCE_N[2]) * (1 / CFG.vehicle.mass_kg - 1 / MASS_KG) + FORCE_N[2] / MASS_KG
    assert z3[:, 2].mean() == pytest.approx(expected_z, abs=0.05)


def test_without_compensation_the_gains_work_harder(flights):
    def late_gain(name):
        return np.mean([c.diagnostics.gain_k1[:3] for c, _, _ in flights[name][-500:]], axis=0)
    assert np.all(late_gain("asmc-nodc") > late_gain("fxteso-asmc"))


def test_same_inputs_same_commands_and_reset():
    a = fly("fxteso-asmc", duration_s=1.0, seed=3)
    b = fly("fxteso-asmc", duration_s=1.0, seed=3)
    for (ca, _, _), (cb, _, _) in zip(a, b):
        np.testing.assert_array_equal(ca.motor_speeds_rad_s, cb.motor_speeds_rad_s)
    ctrl = make_controller("fxteso-asmc", CFG)
    meas = Measurement(t_s=0.0, position_ned_m=np.zeros(3), euler_rad=np.zeros(3))
    first = ctrl.update(0.0, meas, _set_point_reference())
    ctrl.update(0.01, meas, _set_point_reference())
    ctrl.reset()
    again = ctrl.update(0.0, meas, _set_point_reference())
    np.testing.assert_array_equal(first.motor_speeds_rad_s, again.motor_speeds_rad_s)
    assert isinstance(again, Command) and len(again.diagnostics.z1) == 6 and len(again.torque_nm) == 3


def test_controllers_by_name():
    for name in CONTROLLER_NAMES:
        assert make_controller(name, CFG).name == name
    with pytest.raises(ConfigError, match=r"^controller\.name: unknown controller"):
        make_controller("pid", CFG)


@pytest.mark.parametrize("field, meas_kw", [
    ("measurement.position_ned_m", {"position_ned_m": np.array([0.0, np.nan, 0.0])}),
    ("measurement.euler_rad", {"euler_rad": np.array([0.0, 0.0, np.inf])}),
    ("measurement.position_ned_m", {"position_ned_m": np.array([0.0, 1.0])}),
])
def test_non_finite_measurement_raises_a_clear_error(field, meas_kw):
    ctrl = make_controller("fxteso-asmc", CFG)
    kw = {"t_s": 0.0, "position_ned_m": np.zeros(3), "euler_rad": np.zeros(3), **meas_kw}
    with pytest.raises(ValueError, match=f"^{field}: "):
        ctrl.update(0.0, Measurement(**kw), _set_point_reference())


def test_time_must_increase_and_be_finite():
    ctrl = make_controller("asmc-nodc", CFG)
    meas = Measurement(t_s=0.0, position_ned_m=np.zeros(3), euler_rad=np.zeros(3))
    ctrl.update(1.0, meas, _set_point_reference())
    with pytest.raises(ValueError, match="^t: must increase"):
        ctrl.update(1.0, meas, _set_point_reference())
    with pytest.raises(ValueError, match="^t: non-finite"):
        ctrl.update(math.nan, meas, _set_point_reference())
    bad_ref = _set_point_reference()
    bad_ref.yaw_rad = math.nan
    with pytest.raises(ValueError, match="^reference.yaw_rad: "):
        ctrl.update(1.01, meas, bad_ref)
