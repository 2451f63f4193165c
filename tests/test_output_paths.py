"""Every command that writes files accepts relative and absolute output paths from any working directory.

The real `sitl` executable runs with a fresh temporary folder as its working directory (not the repo), as a
newcomer runs it; the two-process commands start their children in the output folder, so a path relative to
the caller must still reach them (issue 12: `runs/paper-udp/plant_overrides.toml: not found`,
`runs/latency/runs/latency/`).
"""

import subprocess
import sys
from pathlib import Path

import pytest

from hand_flight import fly_by_hand

SITL = [sys.executable, "-m", "gcs_tools.cli"]
TWO_PROCESS_LOGS = ("plant.csv", "autopilot.csv", "plant_timing.csv", "autopilot_timing.csv", "plant.log",
                    "autopilot.log")


def sitl(cwd: Path, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    out = subprocess.run([*SITL, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"sitl {' '.join(args)} -> {out.returncode}\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    return out


def only_entry(cwd: Path) -> list[str]:
    """What landed in the working directory (nothing outside the output folder)."""
    return sorted(p.name for p in cwd.iterdir())


@pytest.mark.parametrize("absolute", [False, True], ids=["relative", "absolute"])
def test_sitl_fly_two_process_writes_where_it_was_told(tmp_path, absolute):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    out = (tmp_path / "elsewhere" / "udp") if absolute else Path("runs/paper-udp")
    sitl(cwd, "fly", "paper", "--duration", "1", "--no-plots", "--out", str(out))
    folder = out if absolute else cwd / out
    for name in ("metrics.json", "flight.csv", *TWO_PROCESS_LOGS):
        assert (folder / name).is_file(), name
    assert not (folder / "runs").exists()  # no nested runs/paper-udp/runs/paper-udp
    assert only_entry(cwd) == ([] if absolute else ["runs"])


def test_sitl_fly_inprocess_and_wind_write_relative_paths(tmp_path):
    sitl(tmp_path, "fly", "paper", "--inprocess", "--duration", "1", "--no-plots", "--out", "runs/paper")
    assert (tmp_path / "runs/paper/metrics.json").is_file() and (tmp_path / "runs/paper/flight.csv").is_file()
    sitl(tmp_path, "wind", "--duration", "2", "--out", "wind.csv")
    assert (tmp_path / "wind.csv").read_text().startswith("t,u,v,w")


def test_sitl_latency_with_a_relative_out_writes_its_report_there(tmp_path):
    sitl(tmp_path, "latency", "--duration", "1", "--out", "runs/latency")
    folder = tmp_path / "runs/latency"
    for name in ("latency.json", "latency.png", *TWO_PROCESS_LOGS):
        assert (folder / name).is_file(), name
    assert not (folder / "runs").exists()


def test_hand_started_processes_and_sitl_up_take_relative_log_dirs(tmp_path):
    fly_by_hand(tmp_path, "runs/hand", 1.0)
    for name in ("plant.csv", "autopilot.csv", "plant_summary.json", "autopilot_summary.json"):
        assert (tmp_path / "runs/hand" / name).is_file(), name
    sitl(tmp_path, "up", "--plant-port", "0", "--gcs-port", "0", "--gcs-output", "127.0.0.1:9", "--zenoh-listen",
         "tcp/127.0.0.1:0", "--params", "params.json", "--log-dir", "runs/up", "--duration", "2")
    for name in ("plant.csv", "autopilot.csv", "plant.log", "autopilot.log"):
        assert (tmp_path / "runs/up" / name).is_file(), name
