"""``sitl-plant``: the airframe process on the MAVLink HIL link (docs/hil-contract.md).

    sitl-plant [--config FILE] [--host H] [--port N] [--lockstep | --paced | --realtime] [--speed-factor X]
               [--seed N] [--duration S] [--log-dir DIR] [--wind-intensity {none,light,moderate,severe}]
               [--restart-on-peer-change] [--peer-timeout S] [--takeover-silence S] [--rt-priority N]

Listens on UDP 127.0.0.1:4560 (``--host 0.0.0.0`` for other machines; ``--port 0``: any free port; the
"listening on HOST:PORT" line names it), starts flying when an autopilot's HEARTBEAT arrives, stops after
``--duration`` seconds of simulated time or on SIGINT/SIGTERM, flushing its logs (a log that cannot be
written is dropped with one warning line; the flight goes on). Exit status: 0 done, 1 cannot bind or
create the log directory, 2 bad configuration.
"""

from __future__ import annotations

import gc

if __name__ == "__main__":  # the process (not a test importing this module): start-up only makes long-lived
    gc.disable()  # objects, so no collection during the imports (~20 ms); the tick loop freezes them and
    # collects in its idle time (sitl_common.tickloop)

import argparse  # noqa: E402
import os
import signal
import sys
from pathlib import Path
from typing import Any, Sequence

from sitl_plant.config import ConfigError, load_config
from sitl_common.mavlink_wire import TlogWriter
from sitl_common.shutdown import arm_exit_deadline
from sitl_common.tickloop import rt_priority_arg, set_fifo_priority
from sitl_common.logfile import write_json
from sitl_plant.flightlog import PlantFlightLog, PlantTimingLog
from sitl_plant.hil_link import InputCounters, PlantLink, PlantRunner, format_summary


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sitl-plant", description="Quadrotor plant on a MAVLink HIL UDP link.")
    ap.add_argument("--config", metavar="FILE", help="plant TOML configuration")
    ap.add_argument("--host", help="UDP address to listen on (default 127.0.0.1; 0.0.0.0: every interface)")
    ap.add_argument("--port", type=int, help="UDP port to listen on (default 4560; 0 = any free port)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="step on each reply, as fast as it goes (default)")
    mode.add_argument("--paced", action="store_true",
                      help="lockstep paced to the wall clock at the speed factor: a slow autopilot slows "
                           "simulated time down")
    mode.add_argument("--realtime", action="store_true",
                      help="free-running real time: a late reply is a held tick (timing tests)")
    ap.add_argument("--speed-factor", type=float, metavar="X", help="wall-clock speed factor of --paced and "
                                                                    "--realtime (default 1)")
    ap.add_argument("--seed", type=int, help="seed of every random stream (sim.seed)")
    ap.add_argument("--duration", type=float, metavar="S", help="stop after S seconds of simulated time")
    ap.add_argument("--log-dir", metavar="DIR", help="write plant.csv, plant_timing.csv, plant.tlog, "
                                                     "plant_summary.json here")
    ap.add_argument("--wind-intensity", choices=("none", "light", "moderate", "severe"),
                    help="Von Karman turbulence preset (wind.intensity)")
    ap.add_argument("--restart-on-peer-change", action="store_true",
                    help="a HEARTBEAT from a new autopilot address restarts the flight from t = 0")
    ap.add_argument("--peer-timeout", type=float, metavar="S", help="report the peer lost after S s")
    ap.add_argument("--takeover-silence", type=float, metavar="S",
                    help="another autopilot takes over only after the peer has been silent S s (default 2)")
    ap.add_argument("--rt-priority", type=rt_priority_arg, default=0, metavar="N",
                    help="run the tick loop at SCHED_FIFO priority N (1-99; needs root or CAP_SYS_NICE, "
                         "else a warning and normal priority; default 0: normal)")
    return ap


def overrides_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Command-line options as a config-override tree (validated by the config loader)."""
    link: dict[str, Any] = {}
    for opt, key in (("host", "listen_host"), ("port", "listen_port"), ("speed_factor", "speed_factor"),
                     ("duration", "duration_s"), ("peer_timeout", "peer_timeout_s"),
                     ("takeover_silence", "takeover_silence_s")):
        if getattr(args, opt) is not None:
            link[key] = getattr(args, opt)
    for clock in ("lockstep", "paced", "realtime"):
        if getattr(args, clock):
            link["clock"] = clock
    if args.restart_on_peer_change:
        link["restart_on_peer_change"] = True
    out: dict[str, Any] = {"link": link}
    if args.seed is not None:
        out["sim"] = {"seed": args.seed}
    if args.wind_intensity is not None:
        out["wind"] = {"intensity": args.wind_intensity}
    if args.log_dir is not None:
        out["log"] = {"dir": args.log_dir}
    return out


def _tighten_timer_slack(slack_ns: int = 1000) -> None:
    """Linux: let ``select`` timeouts fire within 1 µs instead of the default 50 µs timer slack (real-time
    pacing wakes ~40 µs closer to each deadline); elsewhere, or if refused, nothing changes."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None).prctl(29, slack_ns, 0, 0, 0)  # PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        pass


def _emit(line: str) -> None:
    try:
        print(f"sitl-plant: {line}", flush=True)
    except (OSError, ValueError):  # stdout closed by a launcher that went away: keep flying, stay quiet
        pass


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = load_config(args.config, overrides=overrides_from_args(args))
    except ConfigError as exc:
        print(f"sitl-plant: configuration error: {exc}", file=sys.stderr)
        return 2

    from sitl_plant.plant import Plant  # after the config check: a bad option never pays the import

    log_dir = Path(config.log.dir) if config.log.dir else None
    flightlog = timing_log = tlog = None
    counters = InputCounters(_emit)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    try:
        link = PlantLink(config.link.listen_host, config.link.listen_port, counters,
                         rx_budget=config.link.rx_budget, wake_fd=wake_r)
    except OSError as exc:
        print(f"sitl-plant: cannot listen on UDP {config.link.listen_host}:{config.link.listen_port}: "
              f"{exc.strerror or exc}", file=sys.stderr)
        return 1
    if log_dir is not None:
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f"sitl-plant: cannot create the log directory {log_dir}: {exc.strerror or exc}", file=sys.stderr)
            link.close()
            return 1
        # each log disables itself with one warning line if it cannot be written (sitl_common.logfile)
        flightlog = PlantFlightLog(log_dir / "plant.csv", config.log.flush_rows, emit=_emit)
        timing_log = PlantTimingLog(log_dir / "plant_timing.csv", config.log.flush_rows, emit=_emit)
        if config.log.tlog:
            tlog = TlogWriter(log_dir / "plant.tlog", emit=_emit)
            link.tlog = tlog

    runner = PlantRunner(Plant(config), link, config, _emit, flightlog=flightlog, timing_log=timing_log)

    def on_signal(signum: int, _frame: Any) -> None:  # whatever then blocks the shutdown, exit within 2 s
        arm_exit_deadline("sitl-plant")
        runner.stop = True

    if config.link.paced:
        _tighten_timer_slack()
    set_fifo_priority(args.rt_priority, _emit)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        summary = runner.run()
    finally:
        link.close()  # first: it writes the received frames still waiting for the tlog
        for log in (flightlog, timing_log, tlog):
            if log is not None:
                log.close()  # never raises (sitl_common.logfile)
    for line in format_summary(summary):
        _emit(line)
    if log_dir is not None:
        write_json(log_dir / "plant_summary.json", summary, emit=_emit)
    return 0


if __name__ == "__main__":
    status = main()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a launcher that went away closed the pipe: exit all the same
            pass
    os._exit(status)  # logs, summary and socket are closed: skip the interpreter's ~30 ms teardown
