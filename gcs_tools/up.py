"""`sitl up` — start the plant (real time) and the autopilot for ground stations to connect to.

The plant paces 100 Hz ticks on the wall clock (``--speed-factor`` like PX4_SIM_SPEED_FACTOR) and the
autopilot waits, disarmed, for a ground station: QGroundControl on this machine picks it up by itself (the
autopilot sends to UDP 127.0.0.1:14550), MAVSDK connects with ``udpin://0.0.0.0:14540``, pymavlink/MAVProxy
with ``udpin:0.0.0.0:14550`` or ``udpout:127.0.0.1:18570``; ``sitl mission run``, ``sitl takeoff`` … work
against it. Runs until Ctrl-C (or ``--duration`` seconds), then stops both processes and prints a summary
(flight time, deadline misses, failsafes, crashes); if either exits on its own the other is stopped and the
exit status is 1.

Wind: calm by default, as in PX4 SITL (no mean wind, no turbulence) — unless the plant configuration (file or
``SITL_PLANT_WIND__*``) sets it; ``--wind-intensity severe`` is the paper's wind (mean −8, 10, 6 m/s NED and
severe Von Kármán turbulence), ``light``/``moderate`` the same mean with milder turbulence.

Logs (plant.csv, autopilot.csv, tlogs, summaries, process output) go to ``--log-dir`` and stay there; without
it to a temporary folder that is deleted on stop unless ``--keep`` is given. Either way the folder is printed.

Several vehicles (``--vehicles N``, gcs_tools/fleet.py), numbered as PX4's multi-vehicle SITL numbers its
instances: vehicle i has MAVLink sysid i, its plant on HIL port 4560+i-1, its GCS link on 18570+i-1 sending to
the shared 14550 (QGroundControl shows them all) and to 14540+i-1 (MAVSDK), Zenoh keys sitl/<i>/..., its own
log folder (vehicle-<i>/) and parameter file (autopilot_params-<i>.json for i > 1), and stands 3(i-1) m north
of vehicle 1. Address one with ``sitl takeoff --vehicle 2``, ``sitl mission run --vehicle 2 FILE``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from autopilot.config import GCS_PROFILES, AutopilotConfig, ZenohParams
from gcs_tools.configs import autopilot_config, flags, plant_config
from gcs_tools.fleet import (MAX_VEHICLES, QGC_PORT, connectable, vehicle_autopilot, vehicle_log_dir,
                             vehicle_plant)
from gcs_tools.launch import (AUTOPILOT_READY, PLANT_READY, FlightError, process_error, spawn_logged, terminate,
                              toml_dumps, wait_ready)
from gcs_tools.session import format_session_summary, session_summary
from gcs_tools.signing import add_signing_argument, signing_key_file
from sitl_common.config import ConfigError, to_dict
from sitl_common.mavlink_signing import read_key_file
from sitl_plant.config import PlantConfig

GCS_LINE = "autopilot: GCS link: "
ZENOH_LINE = "autopilot: Zenoh telemetry: "


CALM = {"wind": {"intensity": "none", "mean_ned_mps": [0.0, 0.0, 0.0]}}  # sitl up's default: PX4 SITL's still air
LOOPBACK_PLANT = {"link": {"listen_host": "127.0.0.1"}}  # the HIL port stays on this machine unless asked


def resolve(args) -> tuple[PlantConfig, AutopilotConfig]:
    """Both configurations as the processes will see them: flag > environment > file > sitl up's defaults
    (calm air, ./autopilot_params.json) > field defaults. A bad value is refused here, before anything starts."""
    wind = args.wind_intensity
    plant = plant_config(args.plant_config, defaults={**LOOPBACK_PLANT, **(CALM if wind in (None, "none") else {})},
                         overrides=flags(**{"sim.seed": args.seed, "link.speed_factor": args.speed_factor,
                                            "link.listen_host": args.plant_host, "link.listen_port": args.plant_port,
                                            "wind.intensity": wind}))
    autopilot = autopilot_config(args.autopilot_config, defaults={"gcs": {"param_file": "autopilot_params.json"}},
                                 overrides=flags(**{"controller.name": args.controller,
                                                    "gcs.listen_port": args.gcs_port, "gcs.outputs": args.gcs_output,
                                                    "gcs.param_file": args.params, "gcs.profile": args.gcs_profile,
                                                    "gcs.signing_key_file": signing_key_file(args)}))
    if autopilot.gcs.signing_key_file:  # a key that cannot be read stops here, before anything starts
        try:
            read_key_file(autopilot.gcs.signing_key_file)
        except ValueError as exc:
            raise ConfigError(f"gcs.signing_key_file: {exc}") from None
    return plant, autopilot


def plant_args(plant: PlantConfig, config_file: Path, log_dir: Path) -> list[str]:
    link = plant.link
    # paced lockstep (docs/hil-contract.md §Clocks): a busy machine slows simulated time, never flies held commands
    return ["-m", "sitl_plant", "--config", str(config_file), "--paced", "--speed-factor", repr(link.speed_factor),
            "--host", link.listen_host, "--port", str(link.listen_port), "--seed", str(plant.sim.seed),
            "--restart-on-peer-change", "--log-dir", str(log_dir)]


def autopilot_args(args, autopilot: AutopilotConfig, seed: int, plant_port: int, log_dir: Path,
                   zenoh_connect: list[str] | None = None) -> list[str]:
    """The autopilot's command line; ``autopilot`` is this vehicle's configuration (gcs_tools.fleet), whose
    identity (sysid, GCS port and outputs, parameter file, Zenoh key space) goes as flags, so that neither the
    environment nor the file can give two vehicles the same one. ``zenoh_connect``: where a second vehicle
    joins the first's Zenoh session (default: ``--zenoh-connect`` / ``--zenoh-listen`` as given)."""
    gcs = autopilot.gcs
    out = ["-m", "autopilot", "--plant", f"127.0.0.1:{plant_port}", "--scenario", "none", "--seed", str(seed),
           "--controller", autopilot.controller.name, "--sysid", str(gcs.system_id),
           "--gcs-port", str(gcs.listen_port), "--params", gcs.param_file, "--gcs-profile", gcs.profile,
           "--log-dir", str(log_dir),
           "--zenoh-vehicle", autopilot.zenoh.vehicle]
    for o in gcs.outputs:
        out += ["--gcs-output", o]
    if zenoh_connect is not None:  # the default listen endpoint given with a connect one means: no listener
        out += [a for e in zenoh_connect for a in ("--zenoh-connect", e)] + ["--zenoh-listen", ZenohParams().listen[0]]
    else:
        for endpoint in args.zenoh_connect or ():
            out += ["--zenoh-connect", endpoint]
        for endpoint in args.zenoh_listen or ():
            out += ["--zenoh-listen", endpoint]
    if args.autopilot_config:
        out += ["--config", str(Path(args.autopilot_config).resolve())]
    if gcs.signing_key_file:
        out += ["--signing-key", str(Path(gcs.signing_key_file).resolve())]
    return out


def zenoh_join(args, autopilot: AutopilotConfig) -> list[str] | None:
    """Where vehicles 2..N join Zenoh: nowhere new when every vehicle joins a router (``--zenoh-connect`` or
    the configuration's ``zenoh.connect``, or a json5 file); else vehicle 1's own listen endpoints, so one
    client on tcp/127.0.0.1:7447 (``sitl monitor``) sees the whole fleet through vehicle 1 (a Zenoh peer
    routes for its clients)."""
    z = autopilot.zenoh
    if args.zenoh_connect or z.connect or z.config_file or os.environ.get("ZENOH_CONFIG"):
        return None
    return [connectable(e) for e in (args.zenoh_listen or z.listen)]


@dataclass
class VehicleProcesses:
    """One vehicle of ``sitl up``: its configurations, log folder and processes."""

    index: int
    plant_cfg: PlantConfig
    autopilot_cfg: AutopilotConfig
    log_dir: Path
    plant: subprocess.Popen | None = None
    autopilot: subprocess.Popen | None = None
    plant_port: int = 0

    @property
    def name(self) -> str:
        return f"vehicle {self.index}"

    def processes(self):
        return (("sitl-plant", self.plant, self.log_dir / "plant.log"),
                ("autopilot", self.autopilot, self.log_dir / "autopilot.log"))


def start_plant(v: VehicleProcesses) -> None:
    v.log_dir.mkdir(parents=True, exist_ok=True)
    tree = to_dict(v.plant_cfg)
    for section in ("link", "log"):  # the flags carry these
        tree.pop(section)
    config_file = v.log_dir / "plant_config.toml"
    config_file.write_text(toml_dumps(tree))
    v.plant = spawn_logged(plant_args(v.plant_cfg, config_file, v.log_dir), v.log_dir / "plant.log")


def log_line(path: Path, prefix: str, default: str) -> str:
    """The rest of the first line of a process log that starts with ``prefix``."""
    text = path.read_text(errors="replace")
    return next((line[len(prefix):] for line in text.splitlines() if line.startswith(prefix)), default)


def describe_wind(plant: PlantConfig) -> str:
    w = plant.wind
    mean = "no mean wind" if not any(w.mean_ned_mps) else "mean " + ", ".join(f"{v:g}" for v in w.mean_ned_mps) + \
        " m/s NED"
    turbulence = "no turbulence" if w.intensity == "none" else f"{w.intensity} turbulence"
    calm = " (calm)" if w.intensity == "none" and not any(w.mean_ned_mps) else ""
    return f"{mean}, {turbulence}{calm}"


def run(args) -> int:
    plant_cfg, ap_cfg = resolve(args)
    n = args.vehicles
    if not 1 <= n <= MAX_VEHICLES:
        print(f"sitl up: error: --vehicles must be in [1, {MAX_VEHICLES}] (got {n})", file=sys.stderr)
        return 2
    keep = args.log_dir is not None or args.keep
    run_dir = Path(args.log_dir).resolve() if args.log_dir else Path(tempfile.mkdtemp(prefix="sitl-up-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    fleet = [VehicleProcesses(i, vehicle_plant(plant_cfg, i), vehicle_autopilot(ap_cfg, i, n),
                              vehicle_log_dir(run_dir, i, n)) for i in range(1, n + 1)]
    join = zenoh_join(args, ap_cfg) if n > 1 else None
    started = False
    stopping = []
    previous = {s: signal.signal(s, lambda *_: stopping.append(True)) for s in (signal.SIGINT, signal.SIGTERM)}
    status = 0
    try:
        for v in fleet:  # every plant first, then every autopilot: the start-ups overlap
            start_plant(v)
        for v in fleet:
            m = wait_ready(v.plant, v.log_dir / "plant.log", PLANT_READY, "sitl-plant")
            v.plant_port = int(m.group(2))
            v.autopilot = spawn_logged(autopilot_args(args, v.autopilot_cfg, v.plant_cfg.sim.seed, v.plant_port,
                                                      v.log_dir, join if v.index > 1 else None),
                                       v.log_dir / "autopilot.log")
        for v in fleet:
            wait_ready(v.autopilot, v.log_dir / "autopilot.log", AUTOPILOT_READY, "autopilot")
        started = True
        print_banner(args, fleet, run_dir, keep)
        deadline = time.monotonic() + args.duration if args.duration else None
        while not stopping and (deadline is None or time.monotonic() < deadline):
            gone = next(((v, name, proc, log) for v in fleet for name, proc, log in v.processes()
                         if proc.poll() is not None), None)
            if gone is not None:
                v, name, proc, log = gone
                where = f"{v.name}: " if n > 1 else ""
                print(f"sitl up: error: {where}{process_error(name, proc, log)}", file=sys.stderr)
                status = 1
                break
            time.sleep(0.2)
        print("sitl up: stopping", flush=True)
        return status
    except FlightError as exc:
        print(f"sitl up: error: {exc}", file=sys.stderr)
        return 1
    finally:
        for v in fleet:
            terminate(v.autopilot)
        for v in fleet:
            terminate(v.plant)
        for s, handler in previous.items():
            signal.signal(s, handler)
        if started:
            for v in fleet:
                if n > 1:
                    print(f"  {v.name}:")
                for line in format_session_summary(session_summary(v.log_dir, v.plant_cfg.sim.control_rate_hz)):
                    print(f"  {'  ' if n > 1 else ''}{line}")
        if keep:
            print(f"sitl up: logs kept in {run_dir}", flush=True)
        else:
            shutil.rmtree(run_dir, ignore_errors=True)


def print_banner(args, fleet: list[VehicleProcesses], run_dir: Path, keep: bool) -> None:
    """What is running and how to reach it: one block for one vehicle (as ever), one line per vehicle for more."""
    first = fleet[0]
    plant_cfg, ap_cfg = first.plant_cfg, first.autopilot_cfg
    zenoh = log_line(first.log_dir / "autopilot.log", ZENOH_LINE, "off")
    where = f"real time x{plant_cfg.link.speed_factor:g}; {describe_wind(plant_cfg)}"
    if len(fleet) == 1:
        print(f"sitl up: plant on {plant_cfg.link.listen_host}:{first.plant_port} ({where}), controller "
              f"{ap_cfg.controller.name}, autopilot GCS link {log_line(first.log_dir / 'autopilot.log', GCS_LINE, 'disabled')}")
        print("  QGroundControl: just start it (it listens on UDP 14550)   MAVSDK: udpin://0.0.0.0:14540")
        print("  pymavlink / MAVProxy: udpin:0.0.0.0:14550   sitl mission run FILE, sitl takeoff, sitl land ...")
    else:
        print(f"sitl up: {len(fleet)} vehicles ({where}), controller {ap_cfg.controller.name}; QGroundControl "
              f"(UDP 14550) shows them all")
        for v in fleet:
            g = v.autopilot_cfg.gcs
            api = next((o.rpartition(":")[2] for o in g.outputs if int(o.rpartition(":")[2]) != QGC_PORT), None)
            print(f"  {v.name}: sysid {g.system_id}, plant {v.plant_cfg.link.listen_host}:{v.plant_port}, GCS link "
                  f"{log_line(v.log_dir / 'autopilot.log', GCS_LINE, 'disabled')}"
                  + (f" (MAVSDK udpin://0.0.0.0:{api})" if api else "")
                  + f", Zenoh sitl/{v.autopilot_cfg.zenoh.vehicle}, logs {v.log_dir.name}/")
        print("  sitl takeoff --vehicle N, sitl mission run --vehicle N FILE ... address one by sysid")
    print(f"  Zenoh: {zenoh}   sitl monitor")
    print(f"  logs: {run_dir}" + ("" if keep else " (deleted on stop; --keep or --log-dir DIR keeps them)")
          + (("   Ctrl-C stops both" if len(fleet) == 1 else "   Ctrl-C stops them all") if not args.duration
             else f"   stops after {args.duration:g} s"), flush=True)


def register(sub) -> None:
    p = sub.add_parser("up", help="start plant (real time) and autopilot for a ground station",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--vehicles", type=int, default=1, metavar="N",
                   help=f"N plants and N autopilots (1..{MAX_VEHICLES}), numbered as PX4's multi-vehicle SITL: vehicle "
                        "i has sysid i, HIL port 4560+i-1, GCS link 18570+i-1, MAVSDK 14540+i-1, all on QGC's "
                        "14550, Zenoh sitl/<i>, stands 3(i-1) m north of vehicle 1 (default 1)")
    p.add_argument("--speed-factor", type=float, default=None, metavar="X",
                   help="real-time speed factor (default: the plant configuration's link.speed_factor, 1)")
    p.add_argument("--wind-intensity", choices=("none", "light", "moderate", "severe"), default=None,
                   help="none: calm air (the default, unless the plant configuration sets the wind); light, "
                        "moderate, severe: the configured mean wind (the paper's -8, 10, 6 m/s) and that "
                        "Von Karman turbulence; severe is the paper's flight")
    p.add_argument("--plant-host", default=None, metavar="HOST",
                   help="the plant's HIL address (default 127.0.0.1)")
    p.add_argument("--plant-port", type=int, default=None, metavar="N",
                   help="the plant's HIL port (default 4560, PX4's; 0 = any)")
    p.add_argument("--gcs-port", type=int, default=None, metavar="N",
                   help="autopilot GCS link port (default 18570, PX4's)")
    p.add_argument("--gcs-output", metavar="HOST:PORT", action="append",
                   help="telemetry destinations (repeatable; default 127.0.0.1:14550 and 127.0.0.1:14540)")
    p.add_argument("--gcs-profile", choices=GCS_PROFILES, default=None,
                   help="the interface ground stations see: px4 (default; PX4's, emulated) or generic")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="controller (default: the autopilot configuration's controller.name, fxteso-asmc)")
    p.add_argument("--params", metavar="FILE", default=None,
                   help="autopilot parameter file, saved on PARAM_SET and reloaded (default ./autopilot_params.json)")
    add_signing_argument(p)
    p.add_argument("--zenoh-connect", metavar="ENDPOINT", action="append",
                   help="join a zenoh router (default: the autopilot listens on tcp/127.0.0.1:7447 itself)")
    p.add_argument("--zenoh-listen", metavar="ENDPOINT", action="append",
                   help="the autopilot's own zenoh endpoint (default tcp/127.0.0.1:7447)")
    p.add_argument("--plant-config", metavar="FILE", help="plant TOML configuration")
    p.add_argument("--autopilot-config", metavar="FILE", help="autopilot TOML configuration")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of the plant's random streams (default: the plant configuration's sim.seed, 0)")
    p.add_argument("--log-dir", metavar="DIR", help="keep the flight logs and process output here "
                                                    "(default: a temporary folder, deleted on stop)")
    p.add_argument("--keep", action="store_true", help="keep the temporary log folder (its path is printed)")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    from gcs_tools.cli import main_for

    return main_for(register, argv)


if __name__ == "__main__":
    sys.exit(main())
