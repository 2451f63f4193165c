"""`autopilot` — the vehicle process: FxtESO-ASMC at 100 Hz over the MAVLink HIL link to a plant.

    autopilot [--config FILE] [--plant HOST:PORT] [--bind HOST:PORT] [--scenario {none,paper}]
              [--controller NAME] [--log-dir DIR] [--seed N]
              [--sysid N] [--gcs-port N] [--gcs-output HOST:PORT ...] [--gcs-profile {px4,generic}]
              [--params FILE] [--signing-key FILE] [--no-gcs]
              [--zenoh-connect ENDPOINT] [--zenoh-listen ENDPOINT] [--zenoh-config FILE] [--zenoh-vehicle ID]
              [--no-zenoh] [--rt-priority N]

Ground stations (docs/gcs-telemetry.md): the GCS link listens on UDP 18570 and sends to 127.0.0.1:14550
(QGroundControl) and 127.0.0.1:14540 (MAVSDK) by default; with scenario ``none`` they arm and fly it.

Configuration: defaults < FILE < ``AUTOPILOT_*`` environment < these flags. Stops cleanly on SIGINT or
SIGTERM (logs flushed, summary printed). Exit status 0, or 2 on a configuration error (one line naming
the field).
"""

from __future__ import annotations

import gc

if __name__ == "__main__":  # the process (not a test importing this module): start-up only makes long-lived
    gc.disable()  # objects, so no collection during the imports (~20 ms); the tick loop freezes them and
    # collects in its idle time (sitl_common.tickloop)

import argparse  # noqa: E402
import signal
import sys

from autopilot.config import CONTROLLER_NAMES, GCS_PROFILES, ConfigError, load_config
from sitl_common.mavlink_wire import parse_host_port
from sitl_common.tickloop import rt_priority_arg, set_fifo_priority
from autopilot.telemetry.zenoh_bridge import add_cli_arguments as add_zenoh_arguments
from autopilot.telemetry.zenoh_bridge import cli_overrides as zenoh_overrides


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="autopilot", description=__doc__.splitlines()[0].split(" — ")[1])
    p.add_argument("--config", metavar="FILE", help="TOML configuration file")
    p.add_argument("--plant", metavar="HOST:PORT", help="the plant's HIL address (default 127.0.0.1:4560)")
    p.add_argument("--bind", metavar="HOST:PORT", help="the autopilot's own HIL socket (default 0.0.0.0:0, any port)")
    p.add_argument("--scenario", choices=("none", "paper"),
                   help="paper: arm and fly eq 78 in Offboard from the first sample, then exit (default: none, "
                        "flown by ground stations)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="length of the scenario in seconds of vehicle time (default: its own, 60 s for paper)")
    p.add_argument("--controller", choices=CONTROLLER_NAMES, help="controller to fly (default fxteso-asmc)")
    p.add_argument("--log-dir", metavar="DIR", help="write autopilot.csv, autopilot_timing.csv, autopilot.tlog here")
    p.add_argument("--seed", type=int, metavar="N", help="the run's seed (recorded with the logs)")
    g = p.add_argument_group("ground stations (docs/gcs-telemetry.md)")
    g.add_argument("--sysid", type=int, metavar="N", help="the vehicle's MAVLink system id, MAV_SYS_ID (default 1)")
    g.add_argument("--gcs-port", type=int, metavar="N", help="GCS link port to listen on (default 18570; 0 = any)")
    g.add_argument("--gcs-output", metavar="HOST:PORT", action="append", default=None,
                   help="send telemetry here (repeatable; default 127.0.0.1:14550 and 127.0.0.1:14540)")
    g.add_argument("--gcs-profile", choices=GCS_PROFILES,
                   help="px4 (default): PX4's MAVLink interface, emulated (HEARTBEAT autopilot PX4, PX4's modes and "
                        "parameters; docs/px4-interface.md); generic: MAV_AUTOPILOT_GENERIC, as before")
    g.add_argument("--params", metavar="FILE", help="parameter file, saved on PARAM_SET and loaded at start "
                                                    "(default: none, values live only in this run)")
    g.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key file (a passphrase or 64 hex digits; docs/security.md): sign what "
                        "is sent, refuse unsigned input (env AUTOPILOT_GCS__SIGNING_KEY_FILE)")
    g.add_argument("--no-gcs", action="store_true", help="no GCS link")
    p.add_argument("--rt-priority", type=rt_priority_arg, default=0, metavar="N",
                   help="run the control loop at SCHED_FIFO priority N (1-99; needs root or CAP_SYS_NICE, else a "
                        "warning and normal priority; default 0: normal)")
    add_zenoh_arguments(p)
    return p


def overrides_from_args(args: argparse.Namespace) -> dict:
    """CLI flags → a config override tree; ConfigError names the flag on a malformed address."""
    tree: dict = {}

    def put(section: str, key: str, value) -> None:
        if value is not None:
            tree.setdefault(section, {})[key] = value

    for flag, host_key, port_key, default_port in (("plant", "plant_host", "plant_port", 4560),
                                                    ("bind", "bind_host", "bind_port", 0)):
        text = getattr(args, flag)
        if text is not None:
            try:
                host, port = parse_host_port(text, default_port, allow_zero=flag == "bind")
            except ValueError as exc:
                raise ConfigError(f"--{flag}: {exc}") from None
            put("hil", host_key, host)
            put("hil", port_key, port)
    put("run", "scenario", args.scenario)
    put("run", "duration_s", args.duration)
    put("run", "seed", args.seed)
    put("controller", "name", args.controller)
    put("log", "dir", args.log_dir)
    put("gcs", "system_id", args.sysid)
    put("gcs", "listen_port", args.gcs_port)
    put("gcs", "outputs", args.gcs_output)
    put("gcs", "param_file", args.params)
    put("gcs", "profile", args.gcs_profile)
    put("gcs", "signing_key_file", args.signing_key)
    if args.no_gcs:
        put("gcs", "enabled", False)
    tree.update(zenoh_overrides(args))
    return tree


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = load_config(args.config, overrides=overrides_from_args(args))
        from autopilot.app import AutopilotApp, stderr_log

        app = AutopilotApp(config)
    except (ConfigError, ValueError) as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"autopilot: error: cannot open the HIL or GCS socket: {exc}", file=sys.stderr)
        return 2
    signal.set_wakeup_fd(app.wakeup_fd())  # SIGTERM/SIGINT end the loop's poll at once
    signal.signal(signal.SIGTERM, app.stop)
    signal.signal(signal.SIGINT, app.stop)
    if app.gcs is not None:
        gh, gp = app.gcs_address
        outputs = ", ".join(f"{h}:{p}" for h, p in app.gcs.link.outputs) or "none"
        signing = ", MAVLink 2 signing on" if app.gcs.link.signing.active else ""
        print(f"autopilot: GCS link: listening on {gh}:{gp}, sending to {outputs}{signing}", flush=True)
    host, port = app.hil_address
    if app.telemetry is not None:
        print(f"autopilot: Zenoh telemetry: {app.telemetry.describe()}", flush=True)
    print(f"autopilot: ready: HIL {host}:{port} -> plant {app.plant[0]}:{app.plant[1]}, controller "
          f"{app.config.controller.name}, scenario {app.config.run.scenario}", flush=True)
    set_fifo_priority(args.rt_priority, stderr_log)  # this thread only: telemetry threads keep their priority
    try:
        app.run()
    finally:
        signal.set_wakeup_fd(-1)  # before close() closes the pipe
        summary = app.close()
    if app.core.done:
        where = f"; logs in {app.log_dir} (`sitl report {app.log_dir}`: Table 1 and the figures)" if app.log_dir \
            else ""
        stderr_log(f"scenario {app.config.run.scenario} flown{where}")
    t = summary["timing"]
    stderr_log(f"stopped after {summary['link']['ticks']} ticks; compute p50 {t['compute_ms']['p50']:.3f} ms, "
               f"p99 {t['compute_ms']['p99']:.3f} ms; dropped {sum(summary['drops'].values())} bad frames; "
               f"rejected {sum(summary['link']['rejected'].values())} samples")
    # Done and flushed. A launcher's SIGTERM may cross our own exit (a scenario ends as the plant does): the
    # interpreter's shutdown restores the default handler, which would end us with -15; ignored ones it keeps.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return 0


if __name__ == "__main__":
    sys.exit(main())
