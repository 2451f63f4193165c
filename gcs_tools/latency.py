"""`sitl latency` — fly the paper scenario in real time over UDP and report the loop's timing against its targets.

    sitl latency [--duration S] --out DIR [--controller NAME] [--seed N] [--speed-factor X] [--zenoh]
                 [--rt-priority N] [--json]

Prints a summary against the targets of the README (:data:`TARGETS`: round trip p50 ≤ 0.4 ms, p99 ≤ 1 ms,
tick-period error p99 ≤ 0.5 ms, no missed ticks; measured on an idle 2-core machine) and writes
``DIR/latency.json``::

    {"ticks", "deadline_misses", "rtt_ms": {"p50","p90","p99","max","mean","n"},
     "compute_ms": {…}, "period_error_ms": {…}, "targets": […], …}

(printed instead of the summary with ``--json``) and ``DIR/latency.png`` (histograms), beside the two processes'
logs. Definitions: ``rtt_ms`` is the plant's HIL_SENSOR-sent → matching HIL_ACTUATOR_CONTROLS-received time;
``compute_ms`` the autopilot's HIL_SENSOR-handled → controller-step-done time; ``period_error_ms`` the plant's
``|Δ send time − period|`` between consecutive ticks (period = 1/(rate · speed factor)); percentiles as in
:mod:`autopilot.timing`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from autopilot.timing import distribution, period_errors
from gcs_tools.flightlogs import read_csv
from sitl_common.tickloop import rt_priority_arg


def latency_report(directory: str | Path, period_ms: float) -> dict:
    """The latency.json content from a flight's ``plant_timing.csv`` and ``autopilot_timing.csv``."""
    directory = Path(directory)
    plant = read_csv(directory / "plant_timing.csv")
    autopilot = read_csv(directory / "autopilot_timing.csv")
    return _report(plant, autopilot, period_ms)


def _report(plant: dict, autopilot: dict, period_ms: float) -> dict:
    return {
        "ticks": int(plant["t_us"].size),
        "deadline_misses": int(np.nansum(plant["deadline_miss"])),
        "rtt_ms": distribution(plant["rtt_us"] * 1e-3),
        "compute_ms": distribution(autopilot["compute_us"] * 1e-3),
        "period_error_ms": distribution(period_errors(plant["send_ns"] * 1e-6, period_ms)),
        "period_ms": period_ms,
    }


def save_histograms(directory: str | Path, period_ms: float, path: str | Path) -> None:
    """Histograms of RTT, compute time and period error (log counts) into a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = Path(directory)
    plant = read_csv(directory / "plant_timing.csv")
    autopilot = read_csv(directory / "autopilot_timing.csv")
    series = (("sensor → actuator round trip (plant)", plant["rtt_us"] * 1e-3),
              ("controller compute (autopilot)", autopilot["compute_us"] * 1e-3),
              ("tick period error (plant)", period_errors(plant["send_ns"] * 1e-6, period_ms)))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, (title, values) in zip(axes, series):
        values = values[np.isfinite(values)]
        if values.size:
            ax.hist(values, bins=80, color="tab:blue")
            for q, style in ((50, "--"), (99, ":")):
                ax.axvline(np.percentile(values, q), color="k", linestyle=style, label=f"p{q}")
            ax.legend()
        ax.set_yscale("log")
        ax.set_xlabel("ms")
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: (what, report key, statistic, target ≤, unit): the README's real-time targets.
TARGETS = (
    ("sensor → actuator round trip p50", "rtt_ms", "p50", 0.4, "ms"),
    ("sensor → actuator round trip p99", "rtt_ms", "p99", 1.0, "ms"),
    ("tick-period error p99", "period_error_ms", "p99", 0.5, "ms"),
    ("missed ticks (deadline misses)", "deadline_misses", None, 0, ""),
)


def check_targets(report: dict) -> list[dict]:
    """Each target with the measured value and whether it is met (NaN, no sample: not met)."""
    out = []
    for what, key, stat, target, unit in TARGETS:
        value = report[key] if stat is None else report[key][stat]
        out.append({"what": what, "measured": value, "target": target, "unit": unit,
                    "met": bool(value == value and value <= target)})
    return out


def format_report(report: dict) -> str:
    """The summary: the targets, met or not, then the other figures (compute, maxima)."""
    rows = check_targets(report)
    lines = [f"{'':36s}{'measured':>12s}{'target':>10s}"]
    for r in rows:
        value = f"{r['measured']:.3f} {r['unit']}" if r["unit"] else f"{r['measured']}"
        target = f"≤ {r['target']:g} {r['unit']}" if r["unit"] else f"{r['target']:g}"
        lines.append(f"  {r['what']:34s}{value:>12s}{target:>10s}   {'ok' if r['met'] else 'MISSED'}")
    c, t, p = report["compute_ms"], report["rtt_ms"], report["period_error_ms"]
    lines.append(f"  {'controller compute p50 / p99':34s}{c['p50']:.3f} / {c['p99']:.3f} ms (HIL_SENSOR handled → "
                 f"command ready)")
    lines.append(f"  {'worst round trip / period error':34s}{t['max']:.3f} / {p['max']:.3f} ms")
    met = sum(r["met"] for r in rows)
    lines.append(f"{met} of {len(rows)} targets met" + ("" if met == len(rows) else
                 " (the targets are for an idle machine; other busy processes delay the loop)"))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from gcs_tools.configs import autopilot_config, flags, plant_config
    from gcs_tools.launch import fly_two_process

    out = Path(args.out)
    # flag > environment > default, resolved (and a bad value refused) before anything starts
    plant = plant_config(overrides=flags(**{"sim.seed": args.seed, "link.speed_factor": args.speed_factor}))
    autopilot = autopilot_config(overrides=flags(**{"controller.name": args.controller}))
    period_ms = 1e3 / (plant.sim.control_rate_hz * plant.link.speed_factor)
    art = fly_two_process(out, autopilot.controller.name, plant.sim.seed, realtime=True, duration_s=args.duration,
                          speed_factor=plant.link.speed_factor, zenoh=args.zenoh, rt_priority=args.rt_priority)
    report = latency_report(art.out_dir, period_ms)
    report["wall_time_s"] = art.wall_time_s
    report["zenoh"] = bool(args.zenoh)
    report["rt_priority"] = _rt_priority_granted(art, args.rt_priority)
    report["targets"] = check_targets(report)
    (out / "latency.json").write_text(json.dumps(report, indent=2) + "\n")
    save_histograms(art.out_dir, period_ms, out / "latency.png")
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"sitl latency: {report['ticks']} ticks in real time (x{plant.link.speed_factor:g}, "
          f"{report['wall_time_s']:.1f} s), {autopilot.controller.name}, seed {plant.sim.seed}, "
          f"Zenoh {'on' if args.zenoh else 'off'}, priority {report['rt_priority'] or 'normal'}")
    print(format_report(report))
    print(f"wrote {out / 'latency.json'}, {out / 'latency.png'} (histograms); the flight's logs are in {out}/")
    return 0


def _rt_priority_granted(art, asked: int) -> int:
    """The SCHED_FIFO priority both processes actually ran at (0: normal, also if either was refused)."""
    if asked <= 0:
        return 0
    logs = [art.plant_log, art.autopilot_log]
    granted = all(f"running at real-time priority SCHED_FIFO {asked}" in p.read_text(errors="replace") for p in logs)
    return asked if granted else 0


def register(subparsers) -> None:
    p = subparsers.add_parser("latency", help="fly in real time over UDP and report loop timing",
                              description=__doc__.split("\n\n")[0].split(" — ")[1])
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="simulated seconds (default 60)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (logs, latency.json, latency.png)")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="controller to fly (default: AUTOPILOT_CONTROLLER__NAME or fxteso-asmc)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of the plant's random streams (default: SITL_PLANT_SIM__SEED or 0)")
    p.add_argument("--speed-factor", type=float, default=None, metavar="X",
                   help="real-time speed factor (default: SITL_PLANT_LINK__SPEED_FACTOR or 1)")
    p.add_argument("--zenoh", action="store_true",
                   help="fly with the autopilot's Zenoh telemetry on (compare the loop's figures with and without)")
    p.add_argument("--rt-priority", type=rt_priority_arg, default=0, metavar="N",
                   help="run both tick loops at SCHED_FIFO priority N (1-99): no preemption by other busy "
                        "processes; needs root or CAP_SYS_NICE, else a warning and normal priority (default 0)")
    p.add_argument("--json", action="store_true", help="print latency.json instead of the summary")
    p.set_defaults(func=run)


__all__ = ["latency_report", "save_histograms", "format_report", "check_targets", "TARGETS", "register"]
