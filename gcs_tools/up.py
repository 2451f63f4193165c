"""`sitl up` — start the plant (real time) and the autopilot for ground stations to connect to.

The plant paces 100 Hz ticks on the wall clock (``--speed-factor`` like PX4_SIM_SPEED_FACTOR) and the
autopilot waits, disarmed, for a ground station: QGroundControl on this machine picks it up by itself (the
autopilot sends to UDP 127.0.0.1:14550), MAVSDK connects with ``udpin://0.0.0.0:14540``, pymavlink/MAVProxy
with ``udpin:0.0.0.0:14550`` or ``udpout:127.0.0.1:18570``; ``sitl mission run``, ``sitl takeoff`` … work
against it. Runs until Ctrl-C (or ``--duration`` seconds), then stops both processes; if either exits on its
own the other is stopped and the exit status is 1. Process output goes to ``plant.log`` / ``autopilot.log`` in
``--log-dir`` (which also gets the flight logs) or in a temporary directory.
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

from gcs_tools.launch import AUTOPILOT_READY, PLANT_READY, FlightError, spawn_logged, terminate, wait_ready

GCS_LINE = "autopilot: GCS link: "
ZENOH_LINE = "autopilot: Zenoh telemetry: "


def plant_args(args, log_dir: Path | None) -> list[str]:
    # paced lockstep (docs/hil-contract.md §Clocks): a busy machine slows simulated time, never flies held commands
    out = ["-m", "sitl_plant", "--paced", "--speed-factor", repr(args.speed_factor), "--host", args.plant_host,
           "--port", str(args.plant_port), "--seed", str(args.seed), "--restart-on-peer-change"]
    if args.wind_intensity is not None:
        out += ["--wind-intensity", args.wind_intensity]
    if args.plant_config:
        out += ["--config", args.plant_config]
    if log_dir is not None:
        out += ["--log-dir", str(log_dir)]
    return out


def autopilot_args(args, plant_port: int, log_dir: Path | None) -> list[str]:
    out = ["-m", "autopilot", "--plant", f"127.0.0.1:{plant_port}", "--scenario", "none", "--seed", str(args.seed),
           "--controller", args.controller, "--gcs-port", str(args.gcs_port)]
    for o in args.gcs_output or ():
        out += ["--gcs-output", o]
    out += ["--params", args.params]
    for endpoint in args.zenoh_connect or ():
        out += ["--zenoh-connect", endpoint]
    for endpoint in args.zenoh_listen or ():
        out += ["--zenoh-listen", endpoint]
    if args.autopilot_config:
        out += ["--config", args.autopilot_config]
    if log_dir is not None:
        out += ["--log-dir", str(log_dir)]
    return out


def run(args) -> int:
    log_dir = Path(args.log_dir).resolve() if args.log_dir else None
    run_dir = log_dir if log_dir is not None else Path(tempfile.mkdtemp(prefix="sitl-up-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    plant = autopilot = None
    stopping = []
    previous = {s: signal.signal(s, lambda *_: stopping.append(True)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        plant = spawn_logged(plant_args(args, log_dir), run_dir / "plant.log")
        m = wait_ready(plant, run_dir / "plant.log", PLANT_READY, "sitl-plant")
        plant_port = int(m.group(2))
        autopilot = spawn_logged(autopilot_args(args, plant_port, log_dir), run_dir / "autopilot.log")
        wait_ready(autopilot, run_dir / "autopilot.log", AUTOPILOT_READY, "autopilot")
        text = (run_dir / "autopilot.log").read_text(errors="replace")
        gcs = next((line[len(GCS_LINE):] for line in text.splitlines() if line.startswith(GCS_LINE)), "disabled")
        zenoh = next((line[len(ZENOH_LINE):] for line in text.splitlines() if line.startswith(ZENOH_LINE)), "off")
        print(f"sitl up: plant on {args.plant_host}:{plant_port} (real time x{args.speed_factor:g}), "
              f"autopilot GCS link {gcs}")
        print("  QGroundControl: just start it (it listens on UDP 14550)   MAVSDK: udpin://0.0.0.0:14540")
        print("  pymavlink / MAVProxy: udpin:0.0.0.0:14550   sitl mission run FILE, sitl takeoff, sitl land ...")
        print(f"  Zenoh: {zenoh}   sitl monitor")
        print(f"  logs: {run_dir}   Ctrl-C stops both", flush=True)
        deadline = time.monotonic() + args.duration if args.duration else None
        while not stopping and (deadline is None or time.monotonic() < deadline):
            for name, proc, log in (("sitl-plant", plant, "plant.log"), ("autopilot", autopilot, "autopilot.log")):
                if proc.poll() is not None:
                    tail = "\n".join((run_dir / log).read_text(errors="replace").splitlines()[-10:])
                    print(f"sitl up: error: {name} exited with status {proc.returncode}:\n{tail}", file=sys.stderr)
                    return 1
            time.sleep(0.2)
        print("sitl up: stopping", flush=True)
        return 0
    except FlightError as exc:
        print(f"sitl up: error: {exc}", file=sys.stderr)
        return 1
    finally:
        terminate(autopilot)
        terminate(plant)
        for s, handler in previous.items():
            signal.signal(s, handler)
        if log_dir is None and not args.keep:
            shutil.rmtree(run_dir, ignore_errors=True)


def register(sub) -> None:
    p = sub.add_parser("up", help="start plant (real time) and autopilot for a ground station",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--speed-factor", type=float, default=1.0, metavar="X", help="real-time speed factor (default 1)")
    p.add_argument("--wind-intensity", choices=("none", "light", "moderate", "severe"),
                   help="Von Karman turbulence preset of the plant (default: the plant's configuration)")
    p.add_argument("--plant-host", default="127.0.0.1", help="the plant's HIL address (default 127.0.0.1)")
    p.add_argument("--plant-port", type=int, default=4560, help="the plant's HIL port (default 4560, PX4's; 0 = any)")
    p.add_argument("--gcs-port", type=int, default=18570, help="autopilot GCS link port (default 18570, PX4's)")
    p.add_argument("--gcs-output", metavar="HOST:PORT", action="append",
                   help="telemetry destinations (repeatable; default 127.0.0.1:14550 and 127.0.0.1:14540)")
    p.add_argument("--controller", default="fxteso-asmc", help="controller (default fxteso-asmc)")
    p.add_argument("--params", metavar="FILE", default="autopilot_params.json",
                   help="autopilot parameter file, saved on PARAM_SET and reloaded (default ./autopilot_params.json)")
    p.add_argument("--zenoh-connect", metavar="ENDPOINT", action="append",
                   help="join a zenoh router (default: the autopilot listens on tcp/127.0.0.1:7447 itself)")
    p.add_argument("--zenoh-listen", metavar="ENDPOINT", action="append",
                   help="the autopilot's own zenoh endpoint (default tcp/127.0.0.1:7447)")
    p.add_argument("--plant-config", metavar="FILE", help="plant TOML configuration")
    p.add_argument("--autopilot-config", metavar="FILE", help="autopilot TOML configuration")
    p.add_argument("--seed", type=int, default=0, help="seed of the plant's random streams (default 0)")
    p.add_argument("--log-dir", metavar="DIR", help="flight logs and process output here (default: a temp dir)")
    p.add_argument("--keep", action="store_true", help="keep the temporary directory of process output")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    from gcs_tools.cli import main_for

    return main_for(register, argv)


if __name__ == "__main__":
    sys.exit(main())
