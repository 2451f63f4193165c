"""`sitl fly SCENARIO` — fly the paper's 60 s scenario in-process or over MAVLink, write metrics,
a Table-1-style table, logs and plots."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from autopilot.config import CONTROLLER_NAMES, AutopilotConfig
from gcs_tools.configs import autopilot_config, flags, plant_config
from gcs_tools.metrics import AXES, METRIC_NAMES, PAPER_TABLE1, FlightRecord, flight_metrics, summarize
from sitl_common.config import ConfigError
from sitl_plant.config import PlantConfig

SCENARIOS = ("paper",)
SECTIONS = (("position", "Quadrotor position error [m]"),
            ("disturbance_estimation", "Disturbance estimation error [m/s²]"),
            ("position_estimation", "Position estimation error [m]"))


def register(sub) -> None:
    p = sub.add_parser("fly", help="fly a scenario (default: the paper's, eq 78 in severe turbulence)",
                       description=__doc__)
    p.add_argument("scenario", choices=SCENARIOS)
    p.add_argument("--inprocess", action="store_true",
                   help="plant and controller in one process (no sockets); default: two processes over MAVLink")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help=f"one of {', '.join(CONTROLLER_NAMES)}, or 'all' (default: the autopilot configuration's "
                        "controller.name, fxteso-asmc)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--seed", type=int, default=None,
                   help="seed of every random stream (default: the plant configuration's sim.seed, 0)")
    g.add_argument("--seeds", type=int, default=None, metavar="K", help="fly seeds 0..K-1 and report mean ± sd")
    p.add_argument("--out", default="runs/paper", metavar="DIR", help="output folder (default runs/paper)")
    p.add_argument("--plant-config", metavar="FILE", help="plant TOML (defaults: the paper's Section 5)")
    p.add_argument("--autopilot-config", metavar="FILE", help="autopilot TOML (defaults: the paper's gains)")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="simulated seconds (default 60)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=run)


def _controllers(name: str | None, configured: str) -> list[str]:
    if name is None:
        return [configured]
    if name == "all":
        return list(CONTROLLER_NAMES)
    if name not in CONTROLLER_NAMES:
        raise ConfigError(f"controller.name: unknown controller; choose one of {', '.join(CONTROLLER_NAMES)} "
                          f"or all (got {name!r})")
    return [name]


def _seeds(args, configured: int) -> list[int]:
    if args.seeds is not None:
        if args.seeds < 1:
            raise ConfigError(f"--seeds: must be >= 1 (got {args.seeds})")
        return list(range(args.seeds))
    seed = configured if args.seed is None else args.seed
    if seed < 0:
        raise ConfigError(f"sim.seed: must be >= 0 (got {seed})")
    return [seed]


def _configs(args, controller: str | None = None, seed: int | None = None) -> tuple[PlantConfig, AutopilotConfig]:
    """Both configurations, flag > environment > file > default (gcs_tools.configs)."""
    plant = plant_config(args.plant_config, overrides=flags(**{"sim.seed": seed}))
    autopilot = autopilot_config(args.autopilot_config, overrides=flags(**{"controller.name": controller}))
    return plant, autopilot


def fly_once(args, controller: str, seed: int, out_dir: Path, progress=None) -> tuple[dict, FlightRecord]:
    """One flight → (metrics dict, record); writes metrics.json and flight.csv into out_dir."""
    if args.duration <= 0:
        raise ConfigError(f"--duration: must be > 0 (got {args.duration})")
    plant_cfg, ap_cfg = _configs(args, controller, seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.inprocess:
        from gcs_tools.inprocess import fly_inprocess

        result = fly_inprocess(plant_cfg, ap_cfg, duration_s=args.duration, progress=progress)
        record, wall, sim = result.record, result.wall_time_s, result.sim_time_s
    else:
        from gcs_tools.mavlink_flight import fly_mavlink

        record, wall, sim = fly_mavlink(out_dir, plant_cfg, ap_cfg, duration_s=args.duration)
    metrics = {"controller": controller, "seed": seed, "sim_time_s": sim, "wall_time_s": wall,
               "mode": "inprocess" if args.inprocess else "mavlink-lockstep"}
    metrics.update(flight_metrics(record))
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    write_columns(out_dir / "flight.csv", record.as_columns())
    return metrics, record


def write_columns(path: Path, cols: dict[str, np.ndarray]) -> None:
    """Columnar CSV (header + one row per tick): numpy.genfromtxt(names=True) and pandas.read_csv read it."""
    names = list(cols)
    data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt="%.9g")


def run(args) -> int:
    controllers = _controllers(args.controller, "")
    # a bad file or environment value is refused before anything flies (one the flags override is not used)
    plant_cfg, ap_cfg = _configs(args, controllers[0] or None, args.seed)
    controllers = _controllers(args.controller, ap_cfg.controller.name)
    seeds = _seeds(args, plant_cfg.sim.seed)
    out = Path(args.out)
    console = Console()
    if not console.is_terminal:
        console = Console(width=160)  # files and pipes get the whole table
    single = len(controllers) == 1 and len(seeds) == 1
    results: dict[str, list[dict]] = {c: [] for c in controllers}
    first_records: dict[str, FlightRecord] = {}
    with Progress(console=console, transient=True, disable=not console.is_terminal and single) as progress:
        task = progress.add_task("flying", total=len(controllers) * len(seeds))
        for controller in controllers:
            for seed in seeds:
                progress.update(task, description=f"{controller} seed {seed}")
                run_dir = out if single else out / controller / f"seed_{seed}"
                metrics, record = fly_once(args, controller, seed, run_dir)
                results[controller].append(metrics)
                first_records.setdefault(controller, record)
                if not args.no_plots and single:
                    from gcs_tools.plots import plot_flights

                    plot_flights({controller: record}, run_dir / "plots")
                progress.advance(task)
    if not args.no_plots and not single:
        from gcs_tools.plots import plot_flights

        plot_flights(first_records, out / "plots")
    if single:
        m = results[controllers[0]][0]
        print_table(console, {controllers[0]: m}, title=f"{controllers[0]}, seed {m['seed']} "
                    f"({m['sim_time_s']:.0f} s simulated in {m['wall_time_s']:.2f} s wall, "
                    f"{m['sim_time_s'] / max(m['wall_time_s'], 1e-9):.0f}× real time)")
        console.print(f"wrote {out / 'metrics.json'}")
    else:
        summary = {c: summarize(r) for c, r in results.items()}
        summary_doc = {"seeds": seeds, "controllers": controllers, "summary": summary,
                       "runs": {c: r for c, r in results.items()}}
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(summary_doc, indent=2) + "\n")
        print_table(console, summary, title=f"mean ± sd over seeds {seeds[0]}…{seeds[-1]}", stats=True)
        console.print(f"wrote {out / 'summary.json'}")
    return 0


def _fmt(v) -> str:
    if isinstance(v, dict):
        return f"{_fmt(v['mean'])} ± {_fmt(v['sd'])}"
    if v == 0:
        return "0"
    return f"{v:.4g}" if 1e-3 <= abs(v) < 1e4 else f"{v:.3e}"


def print_table(console: Console, metrics_by_controller: dict[str, dict], title: str, stats: bool = False) -> None:
    """Table 1 layout: per section and axis, one row per controller (and the paper's RMSE for reference)."""
    for key, heading in SECTIONS:
        table = Table(title=f"{heading} — {title}", title_justify="left")
        table.add_column("axis"); table.add_column("controller", no_wrap=True)
        for name in METRIC_NAMES:
            table.add_column(name.upper(), justify="right")
        if key == "position":
            table.add_column("paper RMSE", justify="right")
        for i, axis in enumerate(AXES):
            for controller, m in metrics_by_controller.items():
                row = [axis, controller] + [_fmt(m[key][axis][n]) for n in METRIC_NAMES]
                if key == "position":
                    row.append(f"{PAPER_TABLE1[controller]['position_rmse'][i]:.4f}")
                table.add_row(*row)
        console.print(table)
    table = Table(title=f"Norms of control — {title}", title_justify="left")
    for col in ("controller", "‖T‖", "‖τ‖", "paper ‖T‖", "paper ‖τ‖"):
        table.add_column(col, justify="right")
    for controller, m in metrics_by_controller.items():
        paper = PAPER_TABLE1[controller]["control_norms"]
        table.add_row(controller, _fmt(m["control_norms"]["thrust"]), _fmt(m["control_norms"]["torque"]),
                      f"{paper[0]:.1f}", f"{paper[1]:.1f}")
    console.print(table)


if __name__ == "__main__":
    from gcs_tools.cli import main

    sys.exit(main(["fly", *sys.argv[1:]]))
