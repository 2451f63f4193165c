"""The batch engine (issue 13 §2) flies the scalar engine's flights: every record array bit for bit, so the same
metrics (required: 1e-6 relative); per-flight parameters; stopped flights frozen and flagged, the others
unaffected; its vectorised pieces against the scalar ones where the paper flight does not reach them."""

import math

import numpy as np
import pytest

from autopilot.config import AutopilotConfig, FxtESOGains, NESOGains, VehicleModel, load_config as load_autopilot
from autopilot.control.allocation import Allocator
from autopilot.control.batch import BatchFxtESO, BatchNESO, allocate
from autopilot.control.fxteso import fxteso_for_channel
from autopilot.control.neso import neso_for_channel
from autopilot.guidance.trajectory import PaperTrajectory
from gcs_tools.batch_engine import FULL_FIELDS, CrashRule, fly_batch
from gcs_tools.inprocess import fly_inprocess
from gcs_tools.metrics import flight_metrics
from sitl_common import libm
from sitl_plant.config import load_config as load_plant

SEEDS = range(8)
REL_TOL = 1e-6


def _plant(seed: int, **sections):
    return load_plant(overrides={"sim": {"seed": seed}, **sections}, environ={})


def _pilot(**sections) -> AutopilotConfig:
    return load_autopilot(overrides=sections, environ={})


def _leaves(tree, prefix=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, f"{prefix}{k}.")
    else:
        yield prefix[:-1], tree


def _max_rel_diff(a: dict, b: dict) -> float:
    """Largest |a - b| / |a| over the metrics' leaves (0 where both are 0)."""
    worst = 0.0
    for (name, x), (_, y) in zip(_leaves(a), _leaves(b), strict=True):
        worst = max(worst, abs(x - y) / abs(x) if x else abs(y))
    return worst


def _assert_same_flights(plants, pilots, duration_s, trajectories=None, batch=None):
    """Fly each flight with the scalar engine; the batch (flown here unless given) holds the same floats."""
    batch = batch or fly_batch(plants, pilots, duration_s, trajectories)
    worst = 0.0
    for i, (p, a) in enumerate(zip(plants, pilots)):
        traj = trajectories[i] if trajectories else None
        scalar = fly_inprocess(p, a, duration_s, traj).record
        for name in (*FULL_FIELDS, "t_s", "position_ref"):
            np.testing.assert_array_equal(getattr(batch[i], name), getattr(scalar, name), err_msg=f"flight {i} {name}")
        worst = max(worst, _max_rel_diff(flight_metrics(scalar), flight_metrics(batch[i])))
        assert batch[i].status.outcome == "ok", batch[i].status
    assert worst <= REL_TOL, worst
    return worst


def test_eight_paper_flights_match_the_scalar_engine_bit_for_bit():
    plants = [_plant(s) for s in SEEDS]
    assert _assert_same_flights(plants, [_pilot()] * len(plants), 12.0) == 0.0


def test_flights_with_their_own_parameters_match_the_scalar_engine():
    """W20, mean wind, altitude units, the nominal mass, gains, the noise scale, motor lag, the true mass and an
    airborne start differ per flight, in one batch."""
    plants = [_plant(0, wind={"intensity": "custom", "w20_kt": 15.0}),
              _plant(1, wind={"intensity": "custom", "w20_kt": 30.0, "mean_ned_mps": [3.0, -2.0, 1.0]}),
              _plant(2, wind={"intensity": "none"}),
              _plant(3, wind={"altitude_units": "handbook", "white_noise_intensity": 1.0}),
              _plant(4, sensors={"position_noise_std_m": 0.01, "attitude_noise_std_rad": 0.005,
                                 "position_noise_mean_m": 0.0}),
              _plant(5, airframe={"motor_time_constant_s": 0.02}),
              _plant(6, airframe={"mass_kg": 1.75, "drag_coeff": [0.6, 0.6, 1.0]}),
              _plant(7, sim={"seed": 7, "initial_position_ned_m": [1.0, -1.0, -3.0]})]
    pilots = [_pilot(vehicle={"mass_kg": 1.75 * 0.875}), _pilot(vehicle={"mass_kg": 1.75 * 1.125}),
              _pilot(fxteso={"kappa1": [12.0] * 6, "eps3": [30.0] * 6, "beta1": 1.3}),
              _pilot(asmc={"lam": [1.5, 1.5, 2.5, 8.0, 8.0, 2.0], "k2": [1.2, 1.2, 2.0, 6.0, 6.0, 0.2]}),
              _pilot(fxteso={"alpha_rule": "homogeneous", "max_substeps": 8}),
              _pilot(asmc={"command_filter_wn_rad_s": 15.0, "mu": [0.1] * 6}),
              _pilot(vehicle={"thrust_max_n": 26.0, "max_tilt_rad": 0.6}),
              _pilot(fxteso={"initial_position_ned_m": [1.0, -1.0, -3.0]})]
    trajectories = [PaperTrajectory()] * 6 + [PaperTrajectory(omega_rad_s=0.4), PaperTrajectory(hover_until_s=2.0)]
    _assert_same_flights(plants, pilots, 8.0, trajectories)


def test_every_controller_kind_matches_and_the_records_keep_the_input_order():
    plants = [_plant(s) for s in (0, 1, 2, 3)]
    pilots = [_pilot(controller={"name": n}) for n in ("neso-asmc", "asmc-nodc", "neso-asmc", "fxteso-asmc")]
    _assert_same_flights(plants, pilots, 5.0)


def test_the_metrics_record_gives_the_same_metrics_with_a_third_of_the_arrays():
    plants, pilots = [_plant(s) for s in (0, 1)], [_pilot()] * 2
    full, lean = fly_batch(plants, pilots, 3.0), fly_batch(plants, pilots, 3.0, record="metrics")
    for f, m in zip(full, lean):
        assert flight_metrics(f) == flight_metrics(m)
        assert m.euler_est.shape == (0, 3) and m.sigma.shape == (0, 6)


def test_a_diverging_flight_is_frozen_and_flagged_and_the_others_fly_on_unaffected():
    # a mean wind of 1e200 m/s: its airspeed overflows at once (the scalar engine raises there)
    plants = [_plant(s) for s in (0, 1, 2, 3)]
    plants[1] = _plant(1, wind={"mean_ned_mps": [1e200, 0.0, 0.0]})
    pilots = [_pilot()] * 4
    batch = fly_batch(plants, pilots, 4.0)
    bad = batch[1]
    assert bad.status.outcome == "diverged" and bad.status.t_end_s < 0.1, bad.status
    rows = int(round(bad.status.t_end_s * 100))
    assert np.isnan(bad.position_true[rows:]).all() and np.isfinite(bad.position_true[:rows]).all()
    assert math.isnan(flight_metrics(bad)["position"]["x"]["rmse"])
    keep = [0, 2, 3]
    _assert_same_flights([plants[i] for i in keep], [pilots[i] for i in keep], 4.0, batch=[batch[i] for i in keep])


def test_crash_rules_stop_a_flight_that_tilts_too_far_or_hits_the_ground_hard():
    plants = [_plant(s) for s in range(4)]
    pilots = [_pilot()] * 4
    pilots[1] = _pilot(vehicle={"inertia_kgm2": [2.0, 2.0, 2.0]})  # believes 40x the inertia: flips
    plants[3] = _plant(3, sim={"seed": 3, "initial_position_ned_m": [0.0, 0.0, -20.0]},
                       airframe={"mass_kg": 3.5})  # too heavy for T_max = 30 N: falls from 20 m
    batch = fly_batch(plants, pilots, 6.0, crash=CrashRule(max_tilt_rad=0.8, max_touchdown_speed_mps=3.0))
    assert batch[1].status.outcome == "crashed" and batch[1].status.reason.startswith("tilt"), batch[1].status
    assert batch[1].status.max_tilt_rad > 0.8
    assert batch[3].status.outcome == "crashed" and batch[3].status.reason.startswith("touchdown"), batch[3].status
    for stopped in (batch[1], batch[3]):
        rows = int(round(stopped.status.t_end_s * 100))
        assert 0 < rows < 600 and np.isnan(stopped.thrust_n[rows:]).all()
    _assert_same_flights([plants[0], plants[2]], [pilots[0], pilots[2]], 6.0, batch=[batch[0], batch[2]])


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="autopilot_configs"):
        fly_batch([_plant(0)], [], 1.0)
    with pytest.raises(ValueError, match="controller.rate_hz"):
        fly_batch([_plant(0)], [_pilot(controller={"rate_hz": 50.0})], 1.0)
    with pytest.raises(ValueError, match="record"):
        fly_batch([_plant(0)], [_pilot()], 1.0, record="some")
    with pytest.raises(ValueError, match="duration_s"):
        fly_batch([_plant(0)], [_pilot()], -1.0)


# --- the vectorised pieces where the paper flight does not go ----------------------------------------------------


def test_allocation_matches_the_allocator_also_when_saturated():
    vehicle = VehicleModel()
    scalar = Allocator(vehicle)
    rng = np.random.default_rng(1)
    n = 2000
    thrust = rng.uniform(-5.0, 45.0, n)
    tau = rng.normal(0.0, 1.0, (3, n)) * np.array([[1.5], [1.5], [0.3]])
    omega, wrench = allocate(thrust, *tau, scalar.c_t, scalar.c_tau, scalar.arm, scalar.w_max)
    saturated = 0
    for i in range(n):
        o, w = scalar.allocate(thrust[i], tau[0, i], tau[1, i], tau[2, i])
        assert tuple(x[i] for x in omega) == o and tuple(x[i] for x in wrench) == w, i
        saturated += max(o) >= 999.999 or min(o) == 0.0
    assert saturated > n // 4  # the saturation branches were exercised


@pytest.mark.parametrize("kind", ["fxteso", "neso"])
def test_observers_sub_step_like_the_scalar_ones_at_large_errors(kind):
    """Errors up to 1e3 and three sub-step budgets: every lane takes its own number of sub-steps."""
    dt, n = 0.01, 6
    rng = np.random.default_rng(2)
    if kind == "fxteso":
        gains = [FxtESOGains(max_substeps=m, beta1=b) for m, b in ((64, 1.2), (4, 1.3), (1, 1.2))] * 2
        scalar = [[fxteso_for_channel(g, c, dt, rng.normal(0, 3)) for c in range(6)] for g in gains]
        batch = BatchFxtESO(scalar)
    else:
        gains = [NESOGains(fal_delta=(d,) * 6) for d in (0.05, 0.5, 0.01)] * 2
        scalar = [[neso_for_channel(g, c, dt, rng.normal(0, 3), m) for c in range(6)]
                  for g, m in zip(gains, (64, 4, 1, 64, 4, 1))]
        batch = BatchNESO(scalar)
    y = rng.normal(0.0, 1.0, (6, n)) * np.logspace(-3, 3, n)
    batch.begin(y)
    for lane, row in enumerate(scalar):
        for c, o in enumerate(row):
            o.begin(y[c, lane])
    substeps = 0
    for _ in range(30):
        y = y + rng.normal(0.0, 0.5, (6, n)) * np.logspace(-2, 2, n)
        bu = rng.normal(0.0, 5.0, (6, n))
        z = batch.update(y, bu, dt)
        substeps = max(substeps, batch.substeps)
        for lane, row in enumerate(scalar):
            for c, o in enumerate(row):
                assert o.update(y[c, lane], bu[c, lane], dt) == (z[0][c, lane], z[1][c, lane], z[2][c, lane])
    assert substeps > 6 * n  # some lanes sub-stepped


def test_libm_functions_are_bit_identical_to_math():
    rng = np.random.default_rng(3)
    x = rng.uniform(-1.0, 1.0, 5000)
    p = np.exp(rng.uniform(-30.0, 30.0, 5000))
    for name, args, scalar in (("pow", (p, rng.uniform(0.0, 2.0, 5000)), math.pow), ("log", (p,), math.log),
                               ("asin", (x,), math.asin), ("atan2", (x, x[::-1]), math.atan2),
                               ("sin", (10 * x,), math.sin), ("cos", (10 * x,), math.cos),
                               ("exp", (10 * x,), math.exp)):
        got = getattr(libm, name)(*args)
        assert got.tolist() == [scalar(*v) for v in zip(*(a.tolist() for a in args))], name
    keys = libm.round_log(p, 256.0)
    assert keys.tolist() == [round(math.log(v) * 256.0) for v in p.tolist()]
