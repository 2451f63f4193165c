"""Shared step: the README's two processes started by hand — `sitl-plant --lockstep` waiting for an autopilot,
then `autopilot --scenario paper` — both logging into a folder given relative to ``cwd``."""

from pathlib import Path

from gcs_tools.launch import PLANT_READY, kill_group, spawn_logged, terminate, wait_ready


def fly_by_hand(cwd: Path, log_dir: str, duration_s: float) -> None:
    """Plant for ``duration_s`` simulated seconds; the autopilot (which waits for a plant forever) is stopped
    with SIGTERM once the plant has exited; both must end with status 0."""
    plant = spawn_logged(["-m", "sitl_plant", "--host", "127.0.0.1", "--port", "0", "--lockstep", "--duration",
                          f"{duration_s:g}", "--log-dir", log_dir], cwd / "plant.out", cwd=cwd)
    autopilot = None
    try:
        port = wait_ready(plant, cwd / "plant.out", PLANT_READY, "sitl-plant").group(2)
        autopilot = spawn_logged(["-m", "autopilot", "--plant", f"127.0.0.1:{port}", "--scenario", "paper",
                                  "--no-gcs", "--no-zenoh", "--log-dir", log_dir], cwd / "autopilot.out", cwd=cwd)
        assert plant.wait(60) == 0
        assert terminate(autopilot) == 0
    finally:
        kill_group(autopilot)
        kill_group(plant)
