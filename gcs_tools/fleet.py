"""Several vehicles at once, numbered the way PX4's multi-vehicle SITL numbers its instances.

Vehicle ``i`` (1-based) is PX4 instance ``i - 1`` (docs/gcs-telemetry.md §Several vehicles has the table):

- MAVLink system id ``i`` (PX4's rcS: ``MAV_SYS_ID = px4_instance + 1``);
- the plant's HIL port ``4560 + i - 1`` (px4-rc.mavlinksim: ``simulator_tcp_port=$((4560+px4_instance))``);
- the GCS link listens on ``18570 + i - 1`` (px4-rc.mavlink: ``udp_gcs_port_local``) and sends to the one shared
  QGroundControl port 14550 and to the offboard/API port ``14540 + i - 1`` (``udp_offboard_port_remote``);
- Zenoh keys ``sitl/<i>/…``; its own log folder and parameter file (PX4: ``rootfs/<instance>/``);
- spawned :data:`SPAWN_SPACING_M` × (i − 1) north of vehicle 1 (PX4's sitl_multiple_run.sh: ``Y = 3 N``): its
  home is moved, so each vehicle's local frame starts where it stands, as PX4's EKF origin does.

Vehicle 1 of one is exactly the single vehicle: every function here is the identity for ``i = 1, n = 1``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from autopilot.config import AutopilotConfig
from sitl_common.geo import ned_to_geodetic
from sitl_plant.config import PlantConfig

QGC_PORT = 14550  #: every vehicle's telemetry goes here (QGroundControl tells them apart by sysid)
SPAWN_SPACING_M = 3.0  #: between neighbouring vehicles, north (PX4's sitl_multiple_run.sh)
MAX_VEHICLES = 10  #: PX4 gives instances past 9 one shared offboard port (px4-rc.mavlink): 10 at most here


def offset_port(port: int, i: int) -> int:
    """PX4's instance offset: ``port + i - 1``; 0 (any free port) stays 0."""
    return port + i - 1 if port else 0


def vehicle_outputs(outputs: tuple[str, ...], i: int) -> tuple[str, ...]:
    """The GCS outputs of vehicle ``i``: the QGroundControl port (14550) is shared, every other port (the
    offboard/API port 14540) is offset by ``i - 1``."""
    out = []
    for text in outputs:
        host, _, port = text.rpartition(":")
        out.append(text if int(port) == QGC_PORT else f"{host}:{offset_port(int(port), i)}")
    return tuple(out)


def vehicle_param_file(path: str, i: int) -> str:
    """Vehicle 1 keeps the parameter file; vehicle ``i`` > 1 has its own beside it (``NAME-<i>.json``)."""
    if i == 1 or not path:
        return path
    p = Path(path)
    return str(p.with_name(f"{p.stem}-{i}{p.suffix}"))


def vehicle_log_dir(run_dir: Path, i: int, n: int) -> Path:
    """One vehicle: the run folder itself (as ever); several: ``vehicle-<i>/`` in it."""
    return run_dir if n == 1 else run_dir / f"vehicle-{i}"


def vehicle_plant(plant: PlantConfig, i: int) -> PlantConfig:
    """Vehicle ``i``'s plant: HIL port offset, seed ``sim.seed + i - 1`` (its own noise and turbulence, still
    reproducible), home :data:`SPAWN_SPACING_M` × (i − 1) north."""
    if i == 1:
        return plant
    s = plant.sensors
    lat, lon, _ = ned_to_geodetic(SPAWN_SPACING_M * (i - 1), 0.0, 0.0, s.home_lat_deg, s.home_lon_deg, s.home_alt_m)
    return dataclasses.replace(
        plant, link=dataclasses.replace(plant.link, listen_port=offset_port(plant.link.listen_port, i)),
        sim=dataclasses.replace(plant.sim, seed=plant.sim.seed + i - 1),
        sensors=dataclasses.replace(s, home_lat_deg=lat, home_lon_deg=lon))


def vehicle_autopilot(autopilot: AutopilotConfig, i: int, n: int) -> AutopilotConfig:
    """Vehicle ``i`` of ``n``'s autopilot: sysid ``i``, GCS port and outputs offset, its own parameter file,
    Zenoh key space ``sitl/<i>``. With ``n = 1`` the configuration as it is."""
    if n == 1:
        return autopilot
    g = autopilot.gcs
    gcs = dataclasses.replace(g, system_id=i, listen_port=offset_port(g.listen_port, i),
                              outputs=vehicle_outputs(g.outputs, i), param_file=vehicle_param_file(g.param_file, i))
    return dataclasses.replace(autopilot, gcs=gcs, zenoh=dataclasses.replace(autopilot.zenoh, vehicle=str(i)))


def connectable(endpoint: str) -> str:
    """A listen endpoint as a neighbour on this host connects to it (``0.0.0.0`` → ``127.0.0.1``)."""
    return endpoint.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")


__all__ = ["QGC_PORT", "SPAWN_SPACING_M", "MAX_VEHICLES", "offset_port", "vehicle_outputs", "vehicle_param_file",
           "vehicle_log_dir", "vehicle_plant", "vehicle_autopilot", "connectable"]
