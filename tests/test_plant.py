"""Plant loop: tick structure, truth bookkeeping, seeding and determinism, bad input, ground start."""

import math
from dataclasses import fields, replace

import numpy as np
import pytest

from sitl_plant.airframe import Airframe
from sitl_plant.config import AirframeParams, ConfigError, PlantConfig, SensorParams, SimParams, WindParams
from sitl_plant.plant import Plant, Truth
from sitl_plant.wind import WindModel

CALM = WindParams(mean_ned_mps=(0.0, 0.0, 0.0), intensity="none")


def hover_speed(p: AirframeParams, ratio: float = 1.0) -> float:
    return math.sqrt(ratio * p.mass_kg * p.gravity_mps2 / (4.0 * p.thrust_coeff))


def config(**sim) -> PlantConfig:
    return PlantConfig(sim=replace(SimParams(), **sim))


def command_sequence(n, seed=0, ratio=1.05):
    """Reproducible, varied motor commands around ratio x hover (the plant must follow them exactly)."""
    rng = np.random.default_rng(seed)
    w = hover_speed(AirframeParams(), ratio)
    return [tuple(w * (1.0 + 0.02 * rng.standard_normal(4))) for _ in range(n)]


def truth_vector(t: Truth) -> np.ndarray:
    return np.concatenate([np.atleast_1d(np.asarray(getattr(t, f.name), float)) for f in fields(Truth)])


def test_starts_resting_on_the_ground_and_reads_minus_g():
    plant = Plant(PlantConfig())
    truth = plant.truth
    assert truth.on_ground and truth.t_s == 0.0
    assert list(truth.position_ned_m) == [0.0, 0.0, 0.0]
    w = hover_speed(plant.config.airframe, 0.5)
    for _ in range(100):
        truth = plant.step((w,) * 4)
    assert truth.on_ground and list(truth.position_ned_m) == [0.0, 0.0, 0.0]
    assert list(truth.mean_acceleration_ned_mps2) == [0.0, 0.0, 0.0]
    accel = np.mean([plant.measure().accel_mps2 for _ in range(400)], axis=0)
    assert accel == pytest.approx((0.0, 0.0, -9.81), abs=0.01)


def test_one_step_is_one_control_tick_of_rk4_substeps_with_wind_per_tick():
    """Plant.step == the documented loop written out by hand: same airframe, same wind stream."""
    cfg = config(initial_position_ned_m=(0.0, 0.0, -5.0), plant_rate_hz=800.0, seed=3)
    plant = Plant(cfg)
    assert plant.substeps == 8 and plant.control_period_s == pytest.approx(0.01)
    airframe = Airframe(cfg.airframe)
    wind_rng = np.random.default_rng(np.random.SeedSequence(3).spawn(2)[0])
    wind = WindModel(cfg.wind, wind_rng, 0.01)  # sampled once per control tick
    state = airframe.initial_state((0.0, 0.0, -5.0))
    steps = 0
    for cmd in command_sequence(50):
        truth = plant.step(cmd)
        v0 = state.velocity_ned_mps
        w = wind.update(steps / 800.0, state.position_ned_m, v0)
        for _ in range(8):
            state = airframe.step(state, cmd, w, 1.0 / 800.0)
            steps += 1
        assert truth.t_s == steps / 800.0
        assert list(truth.position_ned_m) == list(state.position_ned_m)
        assert list(truth.quaternion) == list(state.quaternion)
        assert list(truth.wind_ned_mps) == list(w)
        assert list(truth.drag_force_ned_n) == list(airframe.drag_force_ned(state.velocity_ned_mps, w))
        expected = (np.array(state.velocity_ned_mps) - np.array(v0)) / 0.01
        assert truth.mean_acceleration_ned_mps2 == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert not truth.on_ground


def test_mean_acceleration_is_g_in_free_fall_and_zero_in_hover():
    drag_free = replace(AirframeParams(), drag_coeff=(0.0, 0.0, 0.0))
    plant = Plant(PlantConfig(airframe=drag_free, wind=CALM,
                              sim=replace(SimParams(), initial_position_ned_m=(0.0, 0.0, -100.0))))
    for _ in range(20):
        truth = plant.step((0.0,) * 4)
    assert truth.mean_acceleration_ned_mps2 == pytest.approx((0.0, 0.0, 9.81), abs=1e-9)
    assert truth.acceleration_ned_mps2 == pytest.approx((0.0, 0.0, 9.81), abs=1e-9)
    assert plant.measure().accel_mps2 == pytest.approx((0.0, 0.0, 0.0), abs=0.3)  # free fall: weightless
    plant.reset()
    w = hover_speed(drag_free)
    for _ in range(20):
        truth = plant.step((w,) * 4)
    assert truth.mean_acceleration_ned_mps2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert truth.position_ned_m == pytest.approx((0.0, 0.0, -100.0), abs=1e-9)


def test_same_seed_is_bitwise_identical_after_2_s_and_reset_replays():
    cmds = command_sequence(200)
    runs = []
    for seed in (7, 7, 8):
        plant = Plant(config(seed=seed))
        for cmd in cmds:
            truth = plant.step(cmd)
        runs.append((truth_vector(truth), plant.measure()))
    (a, ma), (b, mb), (c, _) = runs
    assert np.all(np.isfinite(a)) and np.array_equal(a, b)
    assert np.array_equal(ma.position_ned_m, mb.position_ned_m) and np.array_equal(ma.accel_mps2, mb.accel_mps2)
    assert not np.array_equal(a, c)  # another seed, another turbulence
    plant = Plant(config(seed=7))
    for cmd in cmds[:50]:
        plant.step(cmd)
    plant.reset()
    assert plant.truth.t_s == 0.0 and plant.truth.on_ground
    for cmd in cmds:
        truth = plant.step(cmd)
    assert np.array_equal(truth_vector(truth), a)


def test_sensor_noise_does_not_perturb_the_truth_streams():
    """Wind and sensors draw from separate children of SeedSequence(seed)."""
    cmds = command_sequence(100)
    quiet = PlantConfig(sensors=replace(SensorParams(), position_noise_std_m=0.0, gyro_noise_std_rad_s=0.0))
    truths = []
    for cfg in (PlantConfig(), quiet):
        plant = Plant(cfg)
        for cmd in cmds:
            plant.step(cmd)
            plant.measure()
        truths.append(truth_vector(plant.truth))
    assert np.array_equal(*truths)


def test_flies_in_severe_wind_and_sees_the_drag():
    plant = Plant(PlantConfig())
    cmds = command_sequence(200, ratio=1.25)  # T > m g + the 2.16 N drag of the 6 m/s downdraft
    drags = []
    for cmd in cmds:
        truth = plant.step(cmd)
        drags.append(truth.drag_force_ned_n)
    assert not truth.on_ground and truth.position_ned_m[2] < -1.0
    # mean wind (-8, 10, 6) m/s: drag pushes south-east and down on a slow vehicle
    mean_drag = np.mean(drags[-50:], axis=0)
    assert mean_drag[0] < 0.0 < mean_drag[1] and mean_drag[2] > 0.0
    assert np.all(np.isfinite(truth_vector(truth)))


def test_non_finite_and_out_of_range_commands_do_not_break_the_plant():
    plant = Plant(config(initial_position_ned_m=(0.0, 0.0, -50.0)))
    truth = plant.step((math.nan, math.inf, -math.inf, 1e12))
    assert list(truth.motor_speeds_rad_s) == [0.0, 0.0, 0.0, plant.config.airframe.omega_max_rad_s]
    assert np.all(np.isfinite(truth_vector(truth)))
    truth = plant.step(np.array([math.nan] * 4))
    assert list(truth.motor_speeds_rad_s) == [0.0] * 4


@pytest.mark.parametrize("section, field, value", [
    ("sim", "plant_rate_hz", 450.0),
    ("airframe", "mass_kg", -1.0),
    ("airframe", "inertia_kgm2", (0.04, math.nan, 0.06)),
])
def test_invalid_configuration_names_the_field(section, field, value):
    cfg = PlantConfig()
    cfg = replace(cfg, **{section: replace(getattr(cfg, section), **{field: value})})
    with pytest.raises(ConfigError, match=rf"^{section}\.{field}: "):
        Plant(cfg)


def test_seed_argument_overrides_the_config_seed():
    cmds = command_sequence(30)
    a, b = Plant(config(seed=5)), Plant(config(seed=0), seed=5)
    for cmd in cmds:
        ta, tb = a.step(cmd), b.step(cmd)
    assert b.config.sim.seed == 5 and np.array_equal(truth_vector(ta), truth_vector(tb))
    with pytest.raises(ConfigError, match=r"^sim\.seed: "):
        Plant(PlantConfig(), seed=-1)
