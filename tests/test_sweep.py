"""`sitl sweep` (issue 13 §1): real LocalClusters, the real `sitl fly` as the reference, real interruptions."""

import json
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from gcs_tools.metrics import AXES, METRIC_NAMES
from gcs_tools.sweep_grid import FlightSpec, flight_configs, grid_from_dict
from sitl_common.config import ConfigError

DURATION = "3"


def sitl(*args, timeout=300, check=True):
    proc = subprocess.run([sys.executable, "-m", "gcs_tools.cli", *args], capture_output=True, text=True,
                          timeout=timeout)
    if check:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def journal_rows(out):
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def test_a_two_controller_four_seed_sweep_matches_sitl_fly_inprocess(tmp_path):
    out = tmp_path / "sweep"
    sitl("sweep", "--controllers", "fxteso-asmc,asmc-nodc", "--seeds", "4", "--duration", DURATION,
         "--workers", "2", "--out", str(out))
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 8 and all(r["ok"] and r["error"] == "" for r in rows)
    assert {(r["controller"], r["seed"]) for r in rows} == {(c, s) for c in ("fxteso-asmc", "asmc-nodc")
                                                           for s in range(4)}
    for png in ("rmse_boxplots.png",):
        assert (out / png).stat().st_size > 10_000
    assert "fxteso-asmc" in (out / "summary.md").read_text()
    by_flight = {(r["controller"], r["seed"]): r for r in rows}
    for controller in ("fxteso-asmc", "asmc-nodc"):
        ref = tmp_path / controller
        sitl("fly", "paper", "--inprocess", "--controller", controller, "--seeds", "4", "--duration", DURATION,
             "--out", str(ref), "--no-plots")
        for seed in range(4):
            m = json.loads((ref / controller / f"seed_{seed}" / "metrics.json").read_text())
            row = by_flight[(controller, seed)]
            for a in AXES:
                for name in METRIC_NAMES:
                    assert row[f"position_{name}_{a}"] == m["position"][a][name]
                assert row[f"disturbance_rmse_{a}"] == m["disturbance_estimation"][a]["rmse"]
                assert row[f"position_estimation_rmse_{a}"] == m["position_estimation"][a]["rmse"]
            assert row["thrust_norm"] == m["control_norms"]["thrust"]
            assert row["torque_norm"] == m["control_norms"]["torque"]
    # the paper's defaults, seen as the rows' physical parameters
    assert rows[0]["w20_kt"] == pytest.approx(45.0) and rows[0]["mass_error"] == pytest.approx(-0.125)


def test_resume_after_an_interruption_flies_nothing_twice(tmp_path):
    out = tmp_path / "sweep"
    args = ["sweep", "--controllers", "fxteso-asmc", "--seeds", "12", "--duration", "20", "--workers", "1",
            "--out", str(out), "--no-plots"]
    proc = subprocess.Popen([sys.executable, "-m", "gcs_tools.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "results.jsonl").exists() and len((out / "results.jsonl").read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    before = journal_rows(out)
    assert 2 <= len(before) < 12, "the sweep should have been interrupted part-way"
    assert proc.returncode == 130 and "--resume" in err
    refused = sitl(*args, check=False)  # without --resume: refused, nothing lost
    assert refused.returncode == 2 and "--resume" in refused.stderr
    assert journal_rows(out) == before

    resumed = sitl(*args, "--resume")
    assert f"flew {12 - len(before)} flight" in resumed.stdout
    after = journal_rows(out)
    assert len(after) == 12 and len({r["flight_id"] for r in after}) == 12
    assert after[:len(before)] == before  # the first rows untouched (same finish times)
    assert sorted(r["seed"] for r in after) == list(range(12))
    again = sitl(*args, "--resume")
    assert "flew 0 flights" in again.stdout and journal_rows(out) == after
    assert len(pq.read_table(out / "results.parquet")) == 12


def test_a_flight_that_raises_is_an_error_row_and_the_sweep_goes_on(tmp_path):
    grid = tmp_path / "grid.toml"
    # a 50 Hz plant under the autopilot's 100 Hz controller: the in-process engine refuses that flight
    grid.write_text("[axes]\nplant.sim.control_rate_hz = [100, 50]\n\n[fixed]\nw20_kt = 30\n")
    out = tmp_path / "sweep"
    proc = sitl("sweep", "--controllers", "neso-asmc", "--seeds", "2", "--duration", DURATION, "--workers", "2",
                "--grid", str(grid), "--out", str(out), "--keep-logs")
    assert "grid point plant.sim.control_rate_hz=50" not in proc.stderr  # both configs build: fails in flight
    rows = pq.read_table(out / "results.parquet").to_pylist()
    good = [r for r in rows if r["plant.sim.control_rate_hz"] == 100]
    bad = [r for r in rows if r["plant.sim.control_rate_hz"] == 50]
    assert len(good) == len(bad) == 2
    assert all(r["ok"] and r["error"] == "" and r["w20_kt"] == 30.0 for r in good)
    for r in bad:
        assert not r["ok"] and r["error_kind"] == "flight"
        assert r["error"].startswith("ValueError: controller.rate_hz") and "\n" not in r["error"]
        assert r["position_rmse_x"] != r["position_rmse_x"]  # NaN
    logs = sorted(p.name for p in (out / "logs" / "neso-asmc").iterdir())
    assert logs == sorted(f"seed{r['seed']}_{r['flight_id']}.csv" for r in good)
    assert "## Errors" in (out / "summary.md").read_text()


def test_grid_errors_are_one_line_naming_the_key(tmp_path):
    cases = {
        "[axes]\nw20 = [15]\n": "axes.w20: unknown key",
        "[axes]\nw20_kt = 15\n": "axes.w20_kt: must be a non-empty list",
        "[axes]\nmass_error = [0.0, -1.5]\n": "axes.mass_error[1]: must be > -1",
        "[axes]\nautopilot.asmc.lam = [[1, 2]]\n": "axes.autopilot.asmc.lam[0]: expected 6 values",
        "[axes]\nplant.wind.w20 = [1]\n": "axes.plant.wind.w20: unknown field wind.w20 of the plant config",
        "[fixed]\nplant.sim.seed = 3\n": "fixed.plant.sim.seed: set by the sweep; use --seeds",
        "[axes]\nw20_kt = [15]\n[fixed]\nplant.wind.intensity = 'light'\n": "fixed.plant.wind.intensity: conflicts",
        "[axis]\nw20_kt = [15]\n": "axis: unknown section",
    }
    for i, (text, message) in enumerate(cases.items()):
        path = tmp_path / f"g{i}.toml"
        path.write_text(text)
        proc = sitl("sweep", "--grid", str(path), "--out", str(tmp_path / "o"), check=False, timeout=60)
        assert proc.returncode == 2, text
        assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("sitl: error: ")
        assert message in proc.stderr, (text, proc.stderr)
    assert not (tmp_path / "o").exists()


def test_grid_combinations_set_the_flights_configs():
    grid = grid_from_dict({"axes": {"w20_kt": [0, 30], "mass_error": [0.1], "inertia_error": [-0.2],
                                    "trajectory": {"omega_rad_s": [0.5]}},
                           "fixed": {"noise_scale": 2.0, "autopilot": {"asmc": {"k2": [2, 2, 3, 6, 6, 0.1]}}}})
    specs = grid.flights(["asmc-nodc"], [7], 5.0)
    assert [s.point for s in specs] == ["w20_kt=0, mass_error=0.1, inertia_error=-0.2, trajectory.omega_rad_s=0.5",
                                        "w20_kt=30, mass_error=0.1, inertia_error=-0.2, trajectory.omega_rad_s=0.5"]
    calm, windy = (flight_configs(s) for s in specs)
    plant, autopilot, trajectory = windy
    assert plant.sim.seed == 7 and autopilot.controller.name == "asmc-nodc"
    assert plant.wind.intensity == "custom" and plant.wind.w20_kt == 30.0 and calm[0].wind.intensity == "none"
    assert autopilot.vehicle.mass_kg == pytest.approx(1.1 * plant.airframe.mass_kg)
    assert autopilot.vehicle.inertia_kgm2 == pytest.approx(tuple(0.8 * j for j in plant.airframe.inertia_kgm2))
    assert plant.sensors.noise_scale == 2.0 and autopilot.asmc.k2 == (2, 2, 3, 6, 6, 0.1)
    assert trajectory.omega_rad_s == 0.5
    assert specs[0].flight_id != specs[1].flight_id
    assert FlightSpec("asmc-nodc", 7, 5.0, (("w20_kt", 30),)).flight_id == \
        FlightSpec("asmc-nodc", 7, 5, (("w20_kt", 30.0),)).flight_id
    with pytest.raises(ConfigError, match="axes.trajectory.omega_rad_s"):
        grid_from_dict({"axes": {"trajectory": {"omega_rad_s": [0.0]}}})


def test_sweep_runs_unchanged_on_an_existing_dask_cluster(tmp_path):
    """A scheduler and a worker started by hand (`dask scheduler`, `dask worker`): --scheduler, then the env."""
    bin_dir = Path(sys.executable).parent
    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--dashboard-address", ":0", "--scheduler-file", str(info)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        worker = subprocess.Popen([str(bin_dir / "dask"), "worker", "--scheduler-file", str(info), "--nworkers", "1",
                                   "--nthreads", "1", "--no-dashboard"], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        procs.append(worker)
        address = json.loads(info.read_text())["address"]
        out = tmp_path / "sweep"
        args = ["sweep", "--controllers", "asmc-nodc", "--duration", "2", "--out", str(out), "--no-plots"]
        sitl(*args, "--seeds", "2", "--scheduler", address)
        env_run = subprocess.run([sys.executable, "-m", "gcs_tools.cli", *args, "--seeds", "3", "--resume"],
                                 capture_output=True, text=True, timeout=300,
                                 env={**os.environ, "DASK_SCHEDULER_ADDRESS": address})
        assert env_run.returncode == 0, env_run.stderr[-3000:]
        assert "flew 1 flight in" in env_run.stdout
        rows = journal_rows(out)
        assert [r["seed"] for r in rows][2:] == [2] and all(r["ok"] for r in rows)
        workers = {r["worker"] for r in rows}
        assert len(workers) == 1 and not workers & {f"{os.uname().nodename}:{p.pid}" for p in procs[:1]}
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)


def test_batch_chunks_give_the_scalar_engines_rows():
    """The batch task (chunk → configs → the vectorised engine → one row per flight by the same flight_row) gives the
    scalar engine's rows, flight for flight; a flight whose configs are refused is an error row in both."""
    from gcs_tools.sweep_engine import fly_batch_chunk, fly_scalar

    specs = [FlightSpec("fxteso-asmc", 0, 2.0), FlightSpec("asmc-nodc", 1, 2.0),
             FlightSpec("neso-asmc", 2, 2.0, (("plant.sim.plant_rate_hz", 150.0),)),  # not a multiple of 100 Hz
             FlightSpec("neso-asmc", 3, 2.0, (("w20_kt", 15),))]
    batch, scalar = fly_batch_chunk(specs), fly_scalar(specs)
    assert [r["flight_id"] for r in batch] == [s.flight_id for s in specs]
    for b, s in zip(batch, scalar):
        assert b["engine"] == "batch" and s["engine"] == "scalar"
        assert b["error"] == s["error"]
        for name in ("position_rmse_x", "position_itae_z", "disturbance_rmse_y", "thrust_norm", "max_tilt_deg"):
            assert b[name] == s[name] or (b[name] != b[name] and s[name] != s[name])  # equal, or both NaN
    assert batch[2]["error"].startswith("ConfigError: plant.sim.plant_rate_hz") and batch[2]["error_kind"] == "flight"
    assert batch[0]["ok"] and batch[1]["ok"] and batch[3]["ok"]
