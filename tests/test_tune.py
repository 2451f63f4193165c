"""`sitl tune` (issue 13 §3): a tiny budget on a real LocalCluster writes gains the autopilot loads."""

import csv
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from autopilot.config import AutopilotConfig, load_config
from gcs_tools.tune import CONTROLLER_GROUPS, HOLDOUT_FIRST_SEED, SearchSpace


@pytest.mark.parametrize("method", ["de", "cma"])
def test_tune_with_a_tiny_budget_writes_a_toml_the_autopilot_loads(tmp_path, method):
    out = tmp_path / "tune"
    proc = subprocess.run([sys.executable, "-m", "gcs_tools.cli", "tune", "--controller", "fxteso-asmc",
                           "--seeds", "2", "--holdout-seeds", "1", "--budget", "10", "--duration", "3",
                           "--method", method, "--workers", "2", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    history = list(csv.DictReader((out / "history.csv").open()))
    assert 1 < len(history) <= 10
    names = [g.name for g in CONTROLLER_GROUPS["fxteso-asmc"]]
    assert all(float(history[0][n]) == pytest.approx(1.0) for n in names)  # the paper's gains come first
    objectives = [float(h["objective_m"]) for h in history]
    best = history[int(np.argmin(objectives))]
    assert min(objectives) <= objectives[0]

    tuned = load_config(out / "tuned.toml", environ={})
    paper = AutopilotConfig()
    assert tuned.controller.name == "fxteso-asmc"
    assert (tuned.asmc, tuned.fxteso) != (paper.asmc, paper.fxteso), "the best candidate beat the paper's gains"
    expected = SearchSpace("fxteso-asmc").gains(
        [np.log(float(best[g.name]) / g.low) / np.log(g.high / g.low) for g in CONTROLLER_GROUPS["fxteso-asmc"]])
    for section, fields in expected.items():
        for field, values in fields.items():
            np.testing.assert_allclose(getattr(getattr(tuned, section), field), values, rtol=1e-4)
    assert tuned.neso == paper.neso and tuned.vehicle == paper.vehicle  # nothing else changed

    holdout = pq.read_table(out / "holdout" / "results.parquet").to_pylist()
    assert sorted(r["point"] for r in holdout) == ["paper gains", "tuned gains"]
    assert all(r["seed"] >= HOLDOUT_FIRST_SEED for r in holdout)  # seeds the tuning never saw
    table = (out / "table1.md").read_text()
    assert "position RMSE x" in table and "0.0866" in table and "‖τ‖" in table


def test_tune_refuses_a_budget_below_five(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "gcs_tools.cli", "tune", "--budget", "3", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.strip() == \
        "sitl: error: --budget: must be >= 5 candidate gain sets (got 3)"
