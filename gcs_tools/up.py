"""`sitl up` — start the plant (real time) and the autopilot for ground stations to connect to.

The plant paces 100 Hz ticks on the wall clock (``--speed-factor`` like PX4_SIM_SPEED_FACTOR) and the
autopilot waits, disarmed, for a ground station: QGroundControl on this machine picks it up by itself (the
autopilot sends to UDP 127.0.0.1:14550), MAVSDK connects with ``udpin://0.0.0.0:14540``, pymavlink/MAVProxy
with ``udpin:0.0.0.0:14550`` or ``udpout:127.0.0.1:18570``; ``sitl mission run``, ``sitl takeoff`` … work
against it. Runs until Ctrl-C (or ``--duration`` seconds), then stops both processes and prints a summary
(flight time, deadline misses, failsafes, crashes); if either exits on its own, or hangs (no HEARTBEAT from
the autopilot, or no plant samples reaching it, for 5 s: sitl up is one of the autopilot's GCS outputs), the
other is stopped, the error says which, and the exit status is 1.

Wind: calm by default, as in PX4 SITL (no mean wind, no turbulence) — unless the plant configuration (file or
``SITL_PLANT_WIND__*``) sets it; ``--wind-intensity severe`` is the paper's wind (mean −8, 10, 6 m/s NED and
severe Von Kármán turbulence), ``light``/``moderate`` the same mean with milder turbulence.

Logs (plant.csv, autopilot.csv, tlogs, summaries, process output) go to ``--log-dir`` and stay there; without
it to a temporary folder that is deleted on stop unless ``--keep`` is given. Either way the folder is printed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import sys
import tempfile
import time
from pathlib import Path

from autopilot.config import AutopilotConfig
from gcs_tools.configs import autopilot_config, flags, plant_config
from gcs_tools.launch import (AUTOPILOT_READY, PLANT_READY, FlightError, process_error, spawn_logged, terminate,
                              toml_dumps, wait_ready)
from gcs_tools.session import format_session_summary, session_summary
from gcs_tools.signing import add_signing_argument, signing_key_file
from sitl_common.config import ConfigError, to_dict
from sitl_common.mavlink_signing import read_key_file
from sitl_plant.config import PlantConfig

GCS_LINE = "autopilot: GCS link: "
ZENOH_LINE = "autopilot: Zenoh telemetry: "
#: A process that shows no sign of life this long (s) has hung: sitl up says which and stops both.
HANG_S = 5.0
_GYRO = 1  # MAV_SYS_STATUS_SENSOR_3D_GYRO: healthy while the plant's samples reach the autopilot


class Liveness:
    """Both processes' signs of life, from the autopilot's own MAVLink stream (``sitl up`` is one of its outputs,
    sending nothing): its HEARTBEAT (1 Hz) says the autopilot's loop runs; SYS_STATUS's gyro health (1 Hz) says
    the plant's samples reach it (the sensor failsafe clears it once they stop)."""

    def __init__(self, now_s: float) -> None:
        from sitl_common.mavlink_wire import DatagramDecoder

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = f"127.0.0.1:{self.sock.getsockname()[1]}"
        self._decoder = DatagramDecoder()
        self.heartbeat_s = self.samples_s = now_s  # (start: the grace before the first of each)

    def poll(self, now_s: float) -> str | None:
        """None while both live, else which process hung and why."""
        for _ in range(1000):  # bounded: a flood of telemetry cannot keep us here
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            for lay, frame in self._decoder.split(data):
                if frame[6] != 1:  # not the autopilot component
                    continue
                if lay.msgid == 0:  # HEARTBEAT
                    self.heartbeat_s = now_s
                elif lay.msgid == 1 and lay.unpack(frame)[lay.index("onboard_control_sensors_health")] & _GYRO:
                    self.samples_s = now_s
        if now_s - self.heartbeat_s > HANG_S:
            return f"the autopilot hung (running, but no HEARTBEAT for {now_s - self.heartbeat_s:.0f} s)"
        if now_s - self.samples_s > HANG_S:
            return (f"the sitl-plant hung (running, but no sensor samples reached the autopilot for "
                    f"{now_s - self.samples_s:.0f} s)")
        return None

    def close(self) -> None:
        self.sock.close()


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
                                                    "gcs.param_file": args.params,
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
                   watch: str | None = None) -> list[str]:
    """``watch``: one more GCS output (HOST:PORT) besides the configured ones, for :class:`Liveness`."""
    gcs = autopilot.gcs
    out = ["-m", "autopilot", "--plant", f"127.0.0.1:{plant_port}", "--scenario", "none", "--seed", str(seed),
           "--controller", autopilot.controller.name, "--gcs-port", str(gcs.listen_port), "--params", gcs.param_file,
           "--log-dir", str(log_dir)]
    for o in (*gcs.outputs, watch) if watch else gcs.outputs:
        out += ["--gcs-output", o]
    for endpoint in args.zenoh_connect or ():
        out += ["--zenoh-connect", endpoint]
    for endpoint in args.zenoh_listen or ():
        out += ["--zenoh-listen", endpoint]
    if args.autopilot_config:
        out += ["--config", str(Path(args.autopilot_config).resolve())]
    if gcs.signing_key_file:
        out += ["--signing-key", str(Path(gcs.signing_key_file).resolve())]
    return out


def describe_wind(plant: PlantConfig) -> str:
    w = plant.wind
    mean = "no mean wind" if not any(w.mean_ned_mps) else "mean " + ", ".join(f"{v:g}" for v in w.mean_ned_mps) + \
        " m/s NED"
    turbulence = "no turbulence" if w.intensity == "none" else f"{w.intensity} turbulence"
    calm = " (calm)" if w.intensity == "none" and not any(w.mean_ned_mps) else ""
    return f"{mean}, {turbulence}{calm}"


def run(args) -> int:
    plant_cfg, ap_cfg = resolve(args)
    keep = args.log_dir is not None or args.keep
    run_dir = Path(args.log_dir).resolve() if args.log_dir else Path(tempfile.mkdtemp(prefix="sitl-up-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    tree = to_dict(plant_cfg)
    for section in ("link", "log"):  # the flags carry these
        tree.pop(section)
    config_file = run_dir / "plant_config.toml"
    config_file.write_text(toml_dumps(tree))
    plant = autopilot = None
    liveness = Liveness(time.monotonic())
    started = False
    stopping = []
    previous = {s: signal.signal(s, lambda *_: stopping.append(True)) for s in (signal.SIGINT, signal.SIGTERM)}
    status = 0
    try:
        plant = spawn_logged(plant_args(plant_cfg, config_file, run_dir), run_dir / "plant.log")
        m = wait_ready(plant, run_dir / "plant.log", PLANT_READY, "sitl-plant")
        plant_port = int(m.group(2))
        autopilot = spawn_logged(autopilot_args(args, ap_cfg, plant_cfg.sim.seed, plant_port, run_dir,
                                                liveness.address), run_dir / "autopilot.log")
        wait_ready(autopilot, run_dir / "autopilot.log", AUTOPILOT_READY, "autopilot")
        started = True
        text = (run_dir / "autopilot.log").read_text(errors="replace")
        gcs = next((line[len(GCS_LINE):] for line in text.splitlines() if line.startswith(GCS_LINE)), "disabled")
        gcs = gcs.replace(f", {liveness.address}", "").replace(liveness.address, "none")  # (sitl up's own watch)
        zenoh = next((line[len(ZENOH_LINE):] for line in text.splitlines() if line.startswith(ZENOH_LINE)), "off")
        print(f"sitl up: plant on {plant_cfg.link.listen_host}:{plant_port} (real time "
              f"x{plant_cfg.link.speed_factor:g}; {describe_wind(plant_cfg)}), controller {ap_cfg.controller.name}, "
              f"autopilot GCS link {gcs}")
        print("  QGroundControl: just start it (it listens on UDP 14550)   MAVSDK: udpin://0.0.0.0:14540")
        print("  pymavlink / MAVProxy: udpin:0.0.0.0:14550   sitl mission run FILE, sitl takeoff, sitl land ...")
        print(f"  Zenoh: {zenoh}   sitl monitor")
        print(f"  logs: {run_dir}" + ("" if keep else " (deleted on stop; --keep or --log-dir DIR keeps them)")
              + ("   Ctrl-C stops both" if not args.duration else f"   stops after {args.duration:g} s"), flush=True)
        deadline = time.monotonic() + args.duration if args.duration else None
        liveness.heartbeat_s = liveness.samples_s = time.monotonic()  # both just said they are ready
        while not stopping and (deadline is None or time.monotonic() < deadline):
            for name, proc, log in (("sitl-plant", plant, "plant.log"), ("autopilot", autopilot, "autopilot.log")):
                if proc.poll() is not None:
                    print(f"sitl up: error: {process_error(name, proc, run_dir / log)}", file=sys.stderr)
                    status = 1
                    break
            if status:
                break
            hung = liveness.poll(time.monotonic())
            if hung is not None:
                print(f"sitl up: error: {hung}; stopping both", file=sys.stderr)
                status = 1
                break
            time.sleep(0.2)
        print("sitl up: stopping", flush=True)
        return status
    except FlightError as exc:
        print(f"sitl up: error: {exc}", file=sys.stderr)
        return 1
    finally:
        liveness.close()
        for proc in (autopilot, plant):
            if proc is not None and proc.poll() is None:
                os.kill(proc.pid, signal.SIGCONT)  # a stopped process (SIGSTOP, Ctrl-Z) cannot handle SIGTERM
        terminate(autopilot)
        terminate(plant)
        for s, handler in previous.items():
            signal.signal(s, handler)
        if started:
            for line in format_session_summary(session_summary(run_dir, plant_cfg.sim.control_rate_hz)):
                print(f"  {line}")
        if keep:
            print(f"sitl up: logs kept in {run_dir}", flush=True)
        else:
            shutil.rmtree(run_dir, ignore_errors=True)


def register(sub) -> None:
    p = sub.add_parser("up", help="start plant (real time) and autopilot for a ground station",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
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
