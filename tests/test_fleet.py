"""gcs_tools.fleet: vehicle i of N numbered as PX4's multi-vehicle SITL numbers instance i-1; vehicle 1 of one
is the single vehicle, unchanged (the same objects)."""

import math

from autopilot.config import AutopilotConfig
from gcs_tools.fleet import (vehicle_autopilot, vehicle_log_dir, vehicle_outputs, vehicle_param_file,
                             vehicle_plant)
from sitl_common.config import from_dict
from sitl_plant.config import PlantConfig


def test_vehicle_1_alone_is_the_single_vehicle_unchanged(tmp_path):
    plant, autopilot = PlantConfig(), from_dict(AutopilotConfig, {"gcs": {"param_file": "p.json"}})
    assert vehicle_plant(plant, 1) is plant and vehicle_autopilot(autopilot, 1, 1) is autopilot
    assert vehicle_log_dir(tmp_path, 1, 1) == tmp_path


def test_vehicle_i_takes_px4_instance_i_minus_1s_ports_sysid_keys_seed_and_spawn_point(tmp_path):
    plant = from_dict(PlantConfig, {"sim": {"seed": 7}})
    autopilot = from_dict(AutopilotConfig, {"gcs": {"param_file": "/data/p.json"}})
    for i in (1, 2, 3):
        p, a = vehicle_plant(plant, i), vehicle_autopilot(autopilot, i, 3)
        assert p.link.listen_port == 4560 + i - 1 and p.sim.seed == 7 + i - 1
        north_m = math.radians(p.sensors.home_lat_deg - plant.sensors.home_lat_deg) * 6371000.0
        assert math.isclose(north_m, 3.0 * (i - 1), abs_tol=1e-6)
        assert p.sensors.home_lon_deg == plant.sensors.home_lon_deg and p.wind == plant.wind
        assert (a.gcs.system_id, a.gcs.listen_port, a.zenoh.vehicle) == (i, 18570 + i - 1, str(i))
        assert a.gcs.outputs == ("127.0.0.1:14550", f"127.0.0.1:{14540 + i - 1}")  # QGC's port is shared
        assert a.gcs.param_file == ("/data/p.json" if i == 1 else f"/data/p-{i}.json")
        assert vehicle_log_dir(tmp_path, i, 3) == tmp_path / f"vehicle-{i}"
        assert a.controller == autopilot.controller and a.hil == autopilot.hil  # the rest is vehicle 1's


def test_any_free_port_stays_any_and_other_outputs_are_offset():
    plant = from_dict(PlantConfig, {"link": {"listen_port": 0}})
    assert vehicle_plant(plant, 2).link.listen_port == 0
    assert vehicle_outputs(("10.0.0.5:14550", "gcs.lan:14600"), 3) == ("10.0.0.5:14550", "gcs.lan:14602")
    assert vehicle_param_file("", 2) == ""
