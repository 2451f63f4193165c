"""Issue 2 acceptance: the paper's 60 s flight in-process reproduces Table 1 (seeds 0-9)."""

import json
import multiprocessing
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from autopilot.config import load_config as load_autopilot
from gcs_tools.inprocess import fly_inprocess
from gcs_tools.metrics import PAPER_TABLE1, flight_metrics
from sitl_plant.config import load_config as load_plant

SEEDS = range(10)


def _fly(controller: str, seed: int, duration_s: float = 60.0):
    return fly_inprocess(load_plant(overrides={"sim": {"seed": seed}}, environ={}),
                         load_autopilot(overrides={"controller": {"name": controller}}, environ={}),
                         duration_s=duration_s)


def _position_rmse(controller: str, seed: int) -> list[float]:
    return [flight_metrics(_fly(controller, seed).record)["position"][a]["rmse"] for a in "xyz"]


@pytest.fixture(scope="module")
def table():
    """Mean position RMSE (m) per axis over the seeds, per controller: 20 full flights on two processes."""
    controllers = ("fxteso-asmc", "asmc-nodc")
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {c: [pool.submit(_position_rmse, c, s) for s in SEEDS] for c in controllers}
        return {c: np.mean([f.result() for f in futures[c]], axis=0) for c in controllers}


def test_fxteso_asmc_matches_table1(table):
    x, y, z = table["fxteso-asmc"]
    px, py, pz = PAPER_TABLE1["fxteso-asmc"]["position_rmse"]
    assert x <= px and y <= py, (x, y)
    assert abs(z - pz) <= 0.05 * pz, z


def test_disturbance_compensation_helps_on_every_axis(table):
    assert np.all(table["fxteso-asmc"] < table["asmc-nodc"]), table


def test_same_seed_same_flight_and_different_seed_differs():
    a = _fly("fxteso-asmc", 3, duration_s=5.0).record
    b = _fly("fxteso-asmc", 3, duration_s=5.0).record
    c = _fly("fxteso-asmc", 4, duration_s=5.0).record
    np.testing.assert_array_equal(a.position_true, b.position_true)
    np.testing.assert_array_equal(a.thrust_n, b.thrust_n)
    assert not np.array_equal(a.position_true, c.position_true)


def test_takeoff_from_ground_and_physical_bounds():
    rec = _fly("fxteso-asmc", 0, duration_s=15.0).record
    assert rec.position_true[0, 2] == 0.0  # starts resting on the ground
    assert np.all(rec.position_true[:, 2] <= 1e-9)  # never sinks below it
    assert np.all((rec.thrust_n >= 0.0) & (rec.thrust_n <= 30.0))
    assert rec.position_true[-1, 2] < -1.5  # climbed towards z_d = -2 m


def test_sitl_fly_inprocess_writes_metrics_table_and_plots(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "gcs_tools.cli", "fly", "paper", "--inprocess", "--controller",
                           "fxteso-asmc", "--seed", "1", "--duration", "20", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["controller"] == "fxteso-asmc" and m["seed"] == 1 and m["sim_time_s"] == pytest.approx(20.0)
    for section in ("position", "disturbance_estimation", "position_estimation"):
        for axis in "xyz":
            assert set(m[section][axis]) == {"mse", "rmse", "iae", "ise", "itae"}
            assert m[section][axis]["rmse"] == pytest.approx(np.sqrt(m[section][axis]["mse"]))
    assert set(m["control_norms"]) == {"thrust", "torque"}
    assert "RMSE" in proc.stdout and "Norms of control" in proc.stdout
    from gcs_tools.plots import FIGURES

    for png in FIGURES:
        assert (tmp_path / "plots" / f"{png}.png").stat().st_size > 10_000
        assert f"{png}.png" in proc.stdout  # every file written is named
    assert f"wrote {tmp_path / 'metrics.json'}" in proc.stdout and f"wrote {tmp_path / 'plots'}/" in proc.stdout
    cols = np.genfromtxt(tmp_path / "flight.csv", delimiter=",", names=True)
    assert len(cols) == 2000 and "position_true_z" in cols.dtype.names
