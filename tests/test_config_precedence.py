"""Configuration precedence, as the README states it, for every `sitl` command: flag > environment > file >
default; an invalid environment value is refused like a flag (one line naming the field and the variable,
exit status 2); a process that fails is one line naming it and its error, never a traceback."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_tools import launch
from gcs_tools.cli import build_parser
from gcs_tools.launch import TwoProcessFlight
from gcs_tools.up import describe_wind, resolve


def sitl(cwd: Path, *args: str, env: dict | None = None, timeout: float = 120.0) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if not k.startswith(("AUTOPILOT_", "SITL_PLANT_"))}
    environ.update(env or {})
    return subprocess.run([sys.executable, "-m", "gcs_tools.cli", *args], cwd=cwd, env=environ, capture_output=True,
                          text=True, timeout=timeout)


def fly(tmp_path: Path, *args: str, env: dict | None = None) -> dict:
    out = sitl(tmp_path, "fly", "paper", "--inprocess", "--duration", "0.5", "--no-plots", "--out", "run", *args,
               env=env)
    assert out.returncode == 0, out.stderr
    return json.loads((tmp_path / "run" / "metrics.json").read_text())


def test_sitl_fly_takes_the_controller_and_seed_from_the_environment_unless_a_flag_says(tmp_path):
    env = {"AUTOPILOT_CONTROLLER__NAME": "neso-asmc", "SITL_PLANT_SIM__SEED": "3"}
    m = fly(tmp_path, env=env)
    assert (m["controller"], m["seed"]) == ("neso-asmc", 3)
    m = fly(tmp_path, "--controller", "asmc-nodc", "--seed", "1", env=env)
    assert (m["controller"], m["seed"]) == ("asmc-nodc", 1)
    assert fly(tmp_path)["controller"] == "fxteso-asmc"  # the default


def test_file_is_below_the_environment(tmp_path):
    (tmp_path / "ap.toml").write_text('[controller]\nname = "asmc-nodc"\n')
    assert fly(tmp_path, "--autopilot-config", "ap.toml")["controller"] == "asmc-nodc"
    m = fly(tmp_path, "--autopilot-config", "ap.toml", env={"AUTOPILOT_CONTROLLER__NAME": "neso-asmc"})
    assert m["controller"] == "neso-asmc"


@pytest.mark.parametrize("args, env, field", [
    (("fly", "paper", "--inprocess", "--out", "x"), {"AUTOPILOT_CONTROLLER__NAME": "pid"}, "controller.name"),
    (("fly", "paper", "--out", "x"), {"SITL_PLANT_AIRFRAME__MASS_KG": "-2"}, "airframe.mass_kg"),
    (("latency", "--out", "x"), {"SITL_PLANT_LINK__SPEED_FACTOR": "fast"}, "link.speed_factor"),
    (("up",), {"AUTOPILOT_GCS__LISTEN_PORT": "abc"}, "gcs.listen_port"),
    (("wind", "--out", "w.csv"), {"SITL_PLANT_WIND__INTENSITY": "strong"}, "wind.intensity"),
])
def test_an_invalid_environment_value_is_refused_in_one_line_naming_field_and_variable(tmp_path, args, env, field):
    out = sitl(tmp_path, *args, env=env, timeout=30)
    assert out.returncode == 2, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    (var,) = env
    assert len(lines) == 1 and field in lines[0] and var in lines[0], out.stderr
    assert not (tmp_path / "x").exists() and not (tmp_path / "w.csv").exists()  # nothing flown or written


def test_an_environment_value_a_flag_overrides_is_not_used(tmp_path):
    m = fly(tmp_path, "--controller", "neso-asmc", env={"AUTOPILOT_CONTROLLER__NAME": "pid"})
    assert m["controller"] == "neso-asmc"


def test_sitl_latency_and_the_processes_follow_the_environment(tmp_path):
    out = sitl(tmp_path, "latency", "--duration", "0.5", "--out", "lat", env={"AUTOPILOT_CONTROLLER__NAME": "neso-asmc"})
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "lat" / "autopilot_summary.json").read_text())["controller"] == "neso-asmc"


def test_sitl_wind_reads_the_plants_wind_section_and_warns_below_the_altitude_floor(tmp_path):
    out = sitl(tmp_path, "wind", "--duration", "2", "--altitude", "2", "--out", "w.csv",
               env={"SITL_PLANT_WIND__INTENSITY": "light"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("sitl wind: light, W20 15 kt") and "altitude 3.048 m" in out.stdout
    assert "below the model's floor wind.min_altitude_m = 3.048 m" in out.stderr
    out = sitl(tmp_path, "wind", "--duration", "2", "--altitude", "2", "--min-altitude", "1", "--out", "w.csv")
    assert "altitude 2 m" in out.stdout and "warning" not in out.stderr


def _up_args(*argv: str):
    return build_parser().parse_args(["up", *argv])


def test_sitl_up_flies_in_calm_air_unless_asked_and_the_papers_wind_is_one_flag_away(monkeypatch):
    for key in list(os.environ):
        if key.startswith(("AUTOPILOT_", "SITL_PLANT_")):
            monkeypatch.delenv(key)
    plant, autopilot = resolve(_up_args())
    assert plant.wind.intensity == "none" and plant.wind.mean_ned_mps == (0.0, 0.0, 0.0)
    assert "calm" in describe_wind(plant) and autopilot.gcs.param_file == "autopilot_params.json"
    plant, _ = resolve(_up_args("--wind-intensity", "severe"))
    assert plant.wind.intensity == "severe" and plant.wind.mean_ned_mps == (-8.0, 10.0, 6.0)  # the paper's
    monkeypatch.setenv("SITL_PLANT_WIND__MEAN_NED_MPS", "1,2,0")
    monkeypatch.setenv("AUTOPILOT_GCS__PARAM_FILE", "mine.json")
    plant, autopilot = resolve(_up_args())
    assert plant.wind.mean_ned_mps == (1.0, 2.0, 0.0) and plant.wind.intensity == "none"  # environment > default
    assert autopilot.gcs.param_file == "mine.json"
    _, autopilot = resolve(_up_args("--params", "flag.json"))
    assert autopilot.gcs.param_file == "flag.json"


def test_a_failed_process_is_one_line_naming_it_and_its_error(tmp_path):
    squatter = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    squatter.bind(("127.0.0.1", 0))
    port = squatter.getsockname()[1]
    try:
        with pytest.raises(launch.FlightError) as exc:
            TwoProcessFlight(tmp_path, duration_s=0.3, ports=(port, 0)).start()
        message = str(exc.value)
        assert "\n" not in message and message.startswith("sitl-plant exited with status 1 before it was ready")
        assert f"cannot listen on UDP 127.0.0.1:{port}" in message and "plant.log" in message
        out = sitl(tmp_path, "up", "--plant-port", str(port), "--gcs-port", "0", "--duration", "1", timeout=30)
    finally:
        squatter.close()
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sitl up: error: sitl-plant exited with status 1"), out.stderr
    assert "Traceback" not in out.stderr
