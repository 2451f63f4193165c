"""The paper flight over MAVLink: plant and autopilot as two processes in lockstep, read back as the same
:class:`~gcs_tools.metrics.FlightRecord` the in-process runner produces, so metrics and plots are one code path.
"""

from __future__ import annotations

from pathlib import Path

from autopilot.config import AutopilotConfig
from gcs_tools.flightlogs import load_record, record_from_logs
from gcs_tools.launch import fly_two_process
from gcs_tools.metrics import FlightRecord
from sitl_common.config import to_dict
from sitl_plant.config import PlantConfig


def fly_mavlink(out_dir: Path, plant_config: PlantConfig, autopilot_config: AutopilotConfig,
                duration_s: float = 60.0) -> tuple[FlightRecord, float, float]:
    """Fly the paper scenario over UDP in lockstep; return (record, wall time s, simulated time s).

    The two processes get the full configuration trees (so TOML files given to ``sitl fly`` reach both);
    the plant's ``sim.seed`` seeds the flight.
    """
    plant_tree = to_dict(plant_config)
    plant_tree.pop("link", None)  # the launcher chooses ports and clock
    plant_tree.pop("log", None)
    art = fly_two_process(out_dir, controller=autopilot_config.controller.name, seed=plant_config.sim.seed,
                          duration_s=duration_s, plant_overrides=plant_tree,
                          autopilot_overrides=_autopilot_tree(autopilot_config))
    record = load_record(out_dir)
    return record, art.wall_time_s, len(record) / plant_config.sim.control_rate_hz


def _autopilot_tree(config: AutopilotConfig) -> dict:
    tree = to_dict(config)
    for section in ("hil", "gcs", "log", "zenoh"):  # process wiring stays with the launcher
        tree.pop(section, None)
    return tree


__all__ = ["fly_mavlink", "record_from_logs"]
