"""`sitl report DIR` and `sitl plot DIR` read any flight's logs: an in-process folder (flight.csv, .csv.gz or
.npz), a two-process folder (plant.csv + autopilot.csv: `sitl fly`, by hand, `sitl up --log-dir`) and a
multi-flight folder; the metrics they compute are the ones `sitl fly` computed while flying."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hand_flight import fly_by_hand
from gcs_tools.plots import FIGURES

SITL = [sys.executable, "-m", "gcs_tools.cli"]


def sitl(cwd: Path, *args: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AUTOPILOT_", "SITL_PLANT_"))}
    out = subprocess.run([*SITL, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    return out


def ok(out: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return out


def same_metrics(a: dict, b: dict, rel: float = 1e-6) -> None:
    for section in ("position", "disturbance_estimation", "position_estimation"):
        for axis in "xyz":
            for name, value in a[section][axis].items():
                assert b[section][axis][name] == pytest.approx(value, rel=rel, abs=1e-12), (section, axis, name)
    for name in ("thrust", "torque"):
        assert b["control_norms"][name] == pytest.approx(a["control_norms"][name], rel=rel)


@pytest.mark.parametrize("log_format", ["csv", "npz"])
def test_report_of_an_inprocess_folder_reproduces_its_metrics(tmp_path, log_format):
    plots = log_format == "csv"  # the figures once
    ok(sitl(tmp_path, "fly", "paper", "--inprocess", "--duration", "6", "--no-plots", "--log-format", log_format,
            "--out", "run"))
    assert (tmp_path / "run" / f"flight.{log_format}").is_file()
    out = ok(sitl(tmp_path, "report", "run", *(() if plots else ("--no-plots",))))
    flown = json.loads((tmp_path / "run" / "metrics.json").read_text())
    reported = json.loads((tmp_path / "run" / "report" / "metrics.json").read_text())
    same_metrics(flown, reported)
    assert "Quadrotor position error" in out.stdout and "paper" in out.stdout
    if plots:
        for name in FIGURES:
            assert (tmp_path / "run" / "report" / "plots" / f"{name}.png").stat().st_size > 20_000


def test_report_of_two_process_logs_alone_matches_what_sitl_fly_computed(tmp_path):
    ok(sitl(tmp_path, "fly", "paper", "--duration", "6", "--no-plots", "--out", "udp"))
    logs = tmp_path / "logs_only"
    logs.mkdir()
    for name in ("plant.csv", "autopilot.csv", "plant_summary.json", "autopilot_summary.json"):
        (logs / name).write_bytes((tmp_path / "udp" / name).read_bytes())
    out = ok(sitl(tmp_path, "report", "logs_only", "--no-plots"))
    same_metrics(json.loads((tmp_path / "udp" / "metrics.json").read_text()),
                 json.loads((logs / "report" / "metrics.json").read_text()))
    assert "plant.csv + autopilot.csv" in out.stdout and "deadline misses 0" in out.stdout


def test_report_and_plot_of_hand_started_processes(tmp_path):
    fly_by_hand(tmp_path, "hand", 4.0)
    out = ok(sitl(tmp_path, "report", "hand"))
    m = json.loads((tmp_path / "hand" / "report" / "metrics.json").read_text())
    assert m["controller"] == "fxteso-asmc" and m["ticks"] >= 390
    assert 0.0 < m["position"]["z"]["rmse"] < 2.0
    assert "Norms of control" in out.stdout
    out = ok(sitl(tmp_path, "plot", "hand", "--out", "hand_plots"))
    assert f"{len(FIGURES)} figures" in out.stdout and (tmp_path / "hand_plots" / "attitude.png").stat().st_size > 20_000


def test_report_of_a_multi_seed_folder_and_of_an_empty_one(tmp_path):
    ok(sitl(tmp_path, "fly", "paper", "--inprocess", "--seeds", "2", "--duration", "3", "--no-plots",
            "--log-format", "csv.gz", "--out", "seeds"))
    out = ok(sitl(tmp_path, "report", "seeds"))
    assert "mean ± sd over seeds 0–1" in out.stdout
    assert (tmp_path / "seeds" / "report" / "plots" / "rmse_by_seed.png").stat().st_size > 20_000
    (tmp_path / "empty").mkdir()
    out = sitl(tmp_path, "report", "empty")
    assert out.returncode == 1 and len(out.stderr.strip().splitlines()) == 1 and "no flight log" in out.stderr
