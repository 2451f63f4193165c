"""`sitl compose --vehicles N` — a compose override that adds vehicles 2..N to docker-compose.yml's vehicle 1.

    sitl compose --vehicles 2 > docker-compose.vehicles.yml
    docker compose -f docker-compose.yml -f docker-compose.vehicles.yml up -d     # (+ the offline override)

Vehicle i gets services ``plant-<i>`` and ``autopilot-<i>``: the base file's ``plant`` and ``autopilot`` with
vehicle i's identity, numbered as ``sitl up --vehicles N`` and PX4's multi-vehicle SITL number them
(gcs_tools/fleet.py): sysid i, HIL port 4560+i-1, the GCS link on 18570+i-1 (published on the host's
127.0.0.1:18570+i-1/udp), telemetry to the host's shared 14550 and to 14540+i-1, Zenoh key space sitl/<i>
through the same router, plant seed i-1, 3(i-1) m north of vehicle 1, parameters in its own volume
``autopilot-params-<i>``. The services use the image ``fxt-sitl:latest`` the base file builds (or ``make
images``). tests/test_compose.py checks that each added service is the base one but for these fields.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from gcs_tools.fleet import MAX_VEHICLES, offset_port, vehicle_outputs, vehicle_plant
from sitl_plant.config import PlantConfig

HIL_PORT, GCS_PORT = 4560, 18570  # vehicle 1's, as in docker-compose.yml
HOST_OUTPUTS = ("host.docker.internal:14550", "host.docker.internal:14540")  # QGC and MAVSDK on the host
HEALTH = {"interval": "5s", "timeout": "5s", "retries": 3, "start_period": "30s"}


def vehicle_services(i: int) -> dict[str, dict]:
    """``plant-<i>`` and ``autopilot-<i>`` (i >= 2) as compose service definitions."""
    hil, gcs = offset_port(HIL_PORT, i), offset_port(GCS_PORT, i)
    home = vehicle_plant(PlantConfig(), i).sensors
    common = {"image": "fxt-sitl:latest", "init": True, "restart": "unless-stopped"}
    plant = {**common,
             "command": ["sitl-plant", "--realtime", f"--port={hil}", "--restart-on-peer-change"],
             "environment": {"SITL_PLANT_WIND__INTENSITY": "severe", "SITL_PLANT_SIM__SEED": str(i - 1),
                             "SITL_PLANT_LINK__LISTEN_HOST": "0.0.0.0",
                             "SITL_PLANT_SENSORS__HOME_LAT_DEG": repr(home.home_lat_deg),
                             "SITL_PLANT_SENSORS__HOME_LON_DEG": repr(home.home_lon_deg)},
             "healthcheck": {"test": ["CMD", "python", "-m", "gcs_tools.health", "plant"], **HEALTH}}
    autopilot = {**common,
                 "command": ["autopilot", "--plant", f"plant-{i}:{hil}"],
                 "environment": {"AUTOPILOT_HIL__BIND_HOST": "0.0.0.0", "AUTOPILOT_GCS__LISTEN_HOST": "0.0.0.0",
                                 "AUTOPILOT_ZENOH__CONNECT": "tcp/zenoh:7447",
                                 "AUTOPILOT_ZENOH__LISTEN": "tcp/127.0.0.1:7448",
                                 "AUTOPILOT_ZENOH__VEHICLE": str(i),
                                 "AUTOPILOT_GCS__OUTPUTS": ",".join(vehicle_outputs(HOST_OUTPUTS, i)),
                                 "AUTOPILOT_GCS__LISTEN_PORT": str(gcs),
                                 "AUTOPILOT_GCS__PARAM_FILE": "/data/autopilot_params.json",
                                 "AUTOPILOT_GCS__SYSTEM_ID": str(i)},
                 "volumes": [f"autopilot-params-{i}:/data"],
                 "ports": [f"127.0.0.1:{gcs}:{gcs}/udp"],
                 "extra_hosts": ["host.docker.internal:host-gateway"],
                 "depends_on": {f"plant-{i}": {"condition": "service_started"},
                                "zenoh": {"condition": "service_started"}},
                 "healthcheck": {"test": ["CMD", "python", "-m", "gcs_tools.health", "autopilot", "--connect",
                                          "tcp/127.0.0.1:7448", "--vehicle", str(i)], **HEALTH}}
    return {f"plant-{i}": plant, f"autopilot-{i}": autopilot}


def override(n: int) -> dict[str, Any]:
    """The override adding vehicles 2..n (none for n = 1)."""
    services: dict[str, dict] = {}
    for i in range(2, n + 1):
        services.update(vehicle_services(i))
    return {"services": services, "volumes": {f"autopilot-params-{i}": {} for i in range(2, n + 1)}}


def to_yaml(node: Any, indent: int = 0) -> list[str]:
    """Block-style YAML of dicts, lists and scalars (scalars as JSON, which YAML reads as they are)."""
    pad = "  " * indent
    lines: list[str] = []
    items = node.items() if isinstance(node, dict) else ((None, v) for v in node)
    for key, value in items:
        head = f"{pad}{key}:" if key is not None else f"{pad}-"
        if isinstance(value, (dict, list)) and value:
            lines.append(head)
            lines.extend(to_yaml(value, indent + 1))
        else:
            lines.append(f"{head} {json.dumps(value) if not isinstance(value, (dict, list)) else '{}'}")
    return lines


def run(args) -> int:
    if not 1 <= args.vehicles <= MAX_VEHICLES:
        print(f"sitl compose: error: --vehicles must be in [1, {MAX_VEHICLES}] (got {args.vehicles})",
              file=sys.stderr)
        return 2
    head = [f"# sitl compose --vehicles {args.vehicles}: the vehicles beside docker-compose.yml's vehicle 1 "
            f"(docs/docker.md).",
            "#   docker compose -f docker-compose.yml [-f docker-compose.offline.yml] -f THIS_FILE up -d"]
    print("\n".join(head + to_yaml(override(args.vehicles))))
    return 0


def register(sub) -> None:
    p = sub.add_parser("compose", help="a compose override file for N vehicles (to stdout)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--vehicles", type=int, required=True, metavar="N",
                   help=f"vehicles in all, 1..{MAX_VEHICLES} (vehicle 1 is docker-compose.yml's own)")
    p.set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    from gcs_tools.cli import main_for

    return main_for(register, argv)


if __name__ == "__main__":
    sys.exit(main())
