"""The vehicle's one wind estimate (autopilot.vehicle.wind): eq 22 inverted on the drag part of z3.

Flown in-process through the vehicle core (the path every flight takes) hovering in a known steady wind: the
estimate is absent on the ground, close to the true wind in the air, and WIND_COV and the Zenoh ``wind`` topic
carry that same estimate (before this, WIND_COV and Zenoh disagreed by several m/s and Zenoh showed 15 m/s
"updrafts" on the ground).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.config import VehicleModel, load_config
from autopilot.control.types import ControllerDiagnostics
from autopilot.mavlink.telemetry import wind_cov
from autopilot.telemetry import schema
from autopilot.vehicle.wind import drag_acceleration_ned, invert_drag
from gcs_tools.inprocess import InProcessFlight
from mavharness import make_encoder
from sitl_plant.config import load_config as plant_config

WIND = (4.0, -3.0, 0.0)  # m/s NED, steady (no turbulence)


def test_inverting_eq22_gives_the_wind_back_per_axis_and_sign():
    vm = VehicleModel()
    rng = np.random.default_rng(5)
    k = 0.5 * vm.air_density_kgm3 * np.asarray(vm.drag_coeff) * np.asarray(vm.drag_area_m2)
    for _ in range(50):
        wind_true, velocity = rng.normal(0, 8, 3), rng.normal(0, 3, 3)
        rel = velocity - wind_true
        drag_acc = -k * rel * np.abs(rel) / 2.0  # eq 22 on a 2 kg vehicle
        est = invert_drag(drag_acc, velocity, 2.0, vm.drag_coeff, vm.drag_area_m2, vm.air_density_kgm3)
        np.testing.assert_allclose(est, wind_true, rtol=1e-9, atol=1e-9)


def test_the_nominal_mass_error_is_not_read_as_wind():
    """Hovering with m = 2 kg flown as m_u = 1.75 kg in still air: z3 holds (1/m − 1/m_u)F only, D/m = 0."""
    g, m, m_u = 9.81, 2.0, 1.75
    thrust = m * g  # F = (0, 0, −T) level
    bu_z = g - thrust / m_u
    z3_z = (1.0 / m - 1.0 / m_u) * -thrust
    diag = ControllerDiagnostics(z3=(0.0, 0.0, z3_z, 0.0, 0.0, 0.0), nominal_input=(0.0, 0.0, bu_z, 0.0, 0.0, 0.0))
    np.testing.assert_allclose(drag_acceleration_ned(diag, m_u, m, g), (0.0, 0.0, 0.0), atol=1e-12)


@pytest.fixture(scope="module")
def hover():
    """Take off to 8 m in the steady wind and hover; per tick: (in air, estimate, snapshot wind, record wind)."""
    pc = plant_config(overrides={"wind": {"intensity": "none", "mean_ned_mps": list(WIND)}})
    flight = InProcessFlight(pc, load_config(overrides={"commander": {"disarm_preflight_s": 0.0}}), keep_ticks=False)
    seen = []
    flight.core.listeners.append(lambda rec: seen.append(rec.wind_ned_mps))
    for _ in range(100):
        flight.tick()
    ground = list(seen)
    c = flight.core.vehicle.commander
    assert c.arm() == 0 and c.takeoff(8.0) == 0
    samples = []
    for k in range(3500):  # 35 s
        flight.tick()
        v = flight.core.vehicle
        if k > 2500:  # the last 10 s of hover (hover thrust and filters settled)
            snap = v.snapshot()
            samples.append((v.wind.wind_ned_mps, snap, seen[-1]))
    return ground, samples, flight


def test_no_estimate_on_the_ground(hover):
    ground, _, _ = hover
    assert ground and all(w is None for w in ground)


def test_hover_in_a_steady_wind_estimates_that_wind(hover):
    _, samples, _ = hover
    est = np.array([s[0] for s in samples])
    mean = est.mean(axis=0)
    assert math.hypot(mean[0] - WIND[0], mean[1] - WIND[1]) < 0.6, mean  # horizontal: what drag reveals
    assert abs(mean[2] - WIND[2]) < 1.0, mean  # vertical: trimmed with the mass error in hover, so only near 0
    assert est[:, :2].std(axis=0).max() < 0.6


def test_wind_cov_and_the_zenoh_topic_carry_the_same_estimate(hover):
    _, samples, _ = hover
    mav = make_encoder()
    for est, snap, recorded in samples[::50]:
        msg = wind_cov(mav, snap)
        np.testing.assert_allclose((msg.wind_x, msg.wind_y, msg.wind_z), est, rtol=1e-6, atol=1e-6)  # float32
        payload = schema.wind(0.0, recorded)
        np.testing.assert_allclose(payload["wind_ned_mps"], est, atol=1e-12)
