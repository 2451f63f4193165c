"""`sitl fly SCENARIO` — fly the paper's 60 s scenario in-process or over MAVLink; write metrics, the flight log
and plots; print Table 1 beside the paper's values.

Writes into ``--out`` (one flight) or ``--out/<controller>/seed_<k>/`` (several): ``metrics.json`` (Table 1's
metrics), ``flight.csv`` (one row per 10 ms tick; ``--log-format csv.gz`` or ``npz`` for many flights), the
two-process logs without ``--inprocess``, and ``plots/`` (gcs_tools.plots: Figures 3, 5–9 and more). Several
flights add ``summary.json`` (mean ± sd per controller) and ``plots/rmse_by_seed.png``; ``--jobs N`` flies N at
once. Configuration: flag > environment > file > default (gcs_tools.configs).
"""

from __future__ import annotations

import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from autopilot.config import CONTROLLER_NAMES, AutopilotConfig
from gcs_tools.configs import autopilot_config, flags, plant_config
from gcs_tools.metrics import AXES, METRIC_NAMES, PAPER_TABLE1, FlightRecord, flight_metrics, summarize
from sitl_common.config import ConfigError
from sitl_plant.config import PlantConfig

SCENARIOS = ("paper",)
LOG_FORMATS = ("csv", "csv.gz", "npz")
SECTIONS = (("position", "Quadrotor position error [m]"),
            ("disturbance_estimation", "Disturbance estimation error [m/s²]"),
            ("position_estimation", "Position estimation error [m]"))


def register(sub) -> None:
    p = sub.add_parser("fly", help="fly a scenario (default: the paper's, eq 78 in severe turbulence)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", choices=SCENARIOS, help="paper: eq 78 for 60 s in the paper's severe wind")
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
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="flights at once for several flights (default 1)")
    p.add_argument("--log-format", choices=LOG_FORMATS, default="csv",
                   help="flight log: csv (default), csv.gz (gzip, ~3x smaller) or npz (numpy, compressed, "
                        "columnar, fastest to write and read)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=run)


# --------------------------------------------------------------------------------------------- inputs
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


def _check(args) -> None:
    if not (args.duration > 0 and math.isfinite(args.duration)):
        raise ConfigError(f"--duration: must be > 0 (got {args.duration})")
    if args.jobs < 1:
        raise ConfigError(f"--jobs: must be >= 1 (got {args.jobs})")


# --------------------------------------------------------------------------------------------- flying
def log_name(log_format: str) -> str:
    return f"flight.{log_format}"


def write_columns(path: Path, cols: dict[str, np.ndarray]) -> None:
    """Columnar log, one row per tick: CSV (header row; ``.csv.gz`` gzipped) that numpy.genfromtxt(names=True)
    and pandas.read_csv read, or ``.npz`` (numpy.load: one array per column)."""
    path = Path(path)
    if path.suffix == ".npz":
        np.savez_compressed(path, **{n: np.asarray(v, dtype=float) for n, v in cols.items()})
        return
    names = list(cols)
    data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])
    # the text numpy.savetxt(fmt="%.9g", delimiter=",") writes, formatted in one pass (~2x faster)
    row = ",".join(["%.9g"] * len(names)) + "\n"
    text = ",".join(names) + "\n" + (row * len(data)) % tuple(data.ravel().tolist())
    if path.name.endswith(".gz"):
        import gzip

        with gzip.open(path, "wt", encoding="latin1", newline="") as fh:
            fh.write(text)
    else:
        path.write_bytes(text.encode("latin1"))


def fly_once(args, controller: str, seed: int, out_dir: Path, progress=None,
             on_record=None) -> tuple[dict, FlightRecord]:
    """One flight → (metrics dict, record); writes metrics.json and the flight log into out_dir.
    ``on_record(record)`` is called as soon as the record exists, before the logs are written (the plot
    workers start drawing meanwhile)."""
    plant_cfg, ap_cfg = _configs(args, controller, seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.inprocess:
        from gcs_tools.inprocess import fly_inprocess

        result = fly_inprocess(plant_cfg, ap_cfg, duration_s=args.duration, progress=progress)
        record, wall, sim = result.record, result.wall_time_s, result.sim_time_s
    else:
        from gcs_tools.mavlink_flight import fly_mavlink

        record, wall, sim = fly_mavlink(out_dir, plant_cfg, ap_cfg, duration_s=args.duration)
    if on_record is not None:
        on_record(record)
    metrics = {"controller": controller, "seed": seed, "sim_time_s": sim, "wall_time_s": wall,
               "mode": "inprocess" if args.inprocess else "mavlink-lockstep"}
    metrics.update(flight_metrics(record))
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    write_columns(out_dir / log_name(getattr(args, "log_format", "csv")), record.as_columns())
    return metrics, record


def _fly_job(args, controller: str, seed: int, out_dir: Path, keep_record: bool) -> tuple[dict, FlightRecord | None]:
    """One flight of a multi-flight run in a worker process (the record comes back only when it is drawn)."""
    metrics, record = fly_once(args, controller, seed, out_dir)
    return metrics, record if keep_record else None


# --------------------------------------------------------------------------------------------- console
def _progress(console: Console) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(), TimeElapsedColumn(),
                    console=console, transient=True, disable=not console.is_terminal)


def _fmt(v) -> str:
    if isinstance(v, dict):
        return f"{_fmt(v['mean'])} ± {_fmt(v['sd'])}"
    if v == 0:
        return "0"
    if not math.isfinite(v):
        return "—"
    return f"{v:.4g}" if 1e-3 <= abs(v) < 1e4 else f"{v:.3g}"


def torque_note(metrics_by_controller: dict[str, dict], samples: int) -> str:
    """One line on why our ‖τ‖ is far below Table 1's (docs/control.md §8)."""
    c, m = next(iter(metrics_by_controller.items()))
    tau = m["control_norms"]["torque"]
    tau = tau["mean"] if isinstance(tau, dict) else tau
    paper, n = PAPER_TABLE1["fxteso-asmc"]["control_norms"][1], max(samples, 1)
    return (f"‖τ‖ is the 2-norm over {n} samples: Table 1's {paper:.0f} N m would be {paper / math.sqrt(n):.1f} N m "
            f"rms, against the paper's own ±0.1 N m (Fig. 9d); ours ({c}) is {tau / math.sqrt(n):.2f} N m rms, "
            f"mostly sensor-noise chatter (docs/control.md §8).")


def print_table(console: Console, metrics_by_controller: dict[str, dict], title: str, samples: int,
                paper_rows: bool = True) -> None:
    """Table 1's layout: per section and axis, one row per controller and under it the paper's row (unless
    ``paper_rows`` is false: a flight that is not the paper's)."""
    for key, heading in SECTIONS:
        table = Table(title=f"{heading} — {title}", title_justify="left", caption_justify="left",
                      caption="dim rows: the paper's Table 1" if key == "position" and paper_rows else None)
        table.add_column("axis")
        table.add_column("controller", no_wrap=True)
        for name in METRIC_NAMES:
            table.add_column(name.upper(), justify="right")
        for axis in AXES:
            for i, (controller, m) in enumerate(metrics_by_controller.items()):
                table.add_row(axis if i == 0 else "", controller, *[_fmt(m[key][axis][n]) for n in METRIC_NAMES])
                paper = PAPER_TABLE1.get(controller, {}).get(key) if paper_rows else None
                if paper is not None:
                    table.add_row("", "  paper", *[_fmt(paper[axis][n]) for n in METRIC_NAMES], style="dim")
        console.print(table)
    table = Table(title=f"Norms of control — {title}", title_justify="left")
    for col in ("controller", "‖T‖ [N]", "‖τ‖ [N m]", "paper ‖T‖", "paper ‖τ‖"):
        table.add_column(col, justify="right")
    for controller, m in metrics_by_controller.items():
        paper = PAPER_TABLE1.get(controller, {}).get("control_norms", (None, None))
        table.add_row(controller, _fmt(m["control_norms"]["thrust"]), _fmt(m["control_norms"]["torque"]),
                      *("—" if v is None else f"{v:.1f}" for v in paper))
    console.print(table)
    if paper_rows:
        console.print(torque_note(metrics_by_controller, samples), style="dim")


def _describe(args, controllers: list[str], seeds: list[int], plant: PlantConfig) -> str:
    seed_text = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}–{seeds[-1]}"
    mode = "in-process" if args.inprocess else "two processes over MAVLink (lockstep)"
    wind = "no" if plant.wind.intensity == "none" else plant.wind.intensity
    return (f"sitl fly {args.scenario}: {', '.join(controllers)}, {seed_text}, {args.duration:g} s, {mode}; "
            f"eq 78 in {wind} Von Kármán turbulence")


def _wrote(console: Console, path: Path, what: str) -> None:
    console.print(f"wrote {path}  [dim]{what}[/]", highlight=False)


# --------------------------------------------------------------------------------------------- run
def run(args) -> int:
    t_start = time.perf_counter()
    _check(args)
    # a bad flag, file or environment value is refused before anything flies; one that a flag overrides is
    # not used (--controller all overrides controller.name too)
    flag = _controllers(args.controller, "")[0] if args.controller is not None else None
    plant_cfg, ap_cfg = _configs(args, flag, args.seed)
    controllers = _controllers(args.controller, ap_cfg.controller.name)
    seeds = _seeds(args, plant_cfg.sim.seed)
    out = Path(args.out)
    console = Console(highlight=False) if sys.stdout.isatty() else Console(width=160, highlight=False)
    single = len(controllers) == 1 and len(seeds) == 1
    console.print(_describe(args, controllers, seeds, plant_cfg))

    from gcs_tools.plots import PlotMeta, PlotWorkers

    meta = PlotMeta(seed=seeds[0], seeds=tuple(seeds), mean_wind_ned_mps=plant_cfg.wind.mean_ned_mps,
                    note="" if args.inprocess else "two processes, MAVLink lockstep")
    # the drawing processes load matplotlib and pre-draw their figures while a single flight flies
    ticks = int(round(args.duration * plant_cfg.sim.control_rate_hz))
    workers = PlotWorkers(predraw=(controllers, meta, ticks)) if not args.no_plots and single else None
    try:
        submit = None if workers is None else \
            (lambda rec: workers.submit({controllers[0]: rec}, out / "plots", meta))  # draw while logs are written
        results, records, fly_s = _fly_all(args, console, controllers, seeds, out, single, submit)
        if single:
            m = results[controllers[0]][0]
            rate = m["sim_time_s"] / max(m["wall_time_s"], 1e-9)
            console.print(f"flight: {m['sim_time_s']:.0f} s simulated in {m['wall_time_s']:.2f} s wall "
                          f"({rate:.0f}× real time)")
            print_table(console, {controllers[0]: m}, f"{controllers[0]}, seed {m['seed']}", len(records[controllers[0]]))
            run_dir = out
        else:
            summary = {c: summarize(r) for c, r in results.items()}
            out.mkdir(parents=True, exist_ok=True)
            (out / "summary.json").write_text(json.dumps({"seeds": seeds, "controllers": controllers,
                                                           "summary": summary, "runs": results}, indent=2) + "\n")
            console.print(f"{len(controllers) * len(seeds)} flights in {fly_s:.1f} s")
            print_table(console, summary, f"mean ± sd over seeds {seeds[0]}–{seeds[-1]}",
                        len(next(iter(records.values()))))
        _report_files(console, args, out, controllers, seeds, single)
        if not args.no_plots:
            t_plot = time.perf_counter()
            if workers is None:
                workers = PlotWorkers()
                workers.submit(records, out / "plots", meta, results)
            paths = _collect(console, workers)
            console.print(f"wrote {out / 'plots'}/  [dim]{len(paths)} figures in {time.perf_counter() - t_plot:.2f} s: "
                          f"{', '.join(p.name for p in paths)}[/]", highlight=False)
    finally:
        if workers is not None:
            workers.close()
    console.print(f"[dim]done in {time.perf_counter() - t_start:.2f} s[/]")
    return 0


def _fly_all(args, console: Console, controllers: list[str], seeds: list[int], out: Path, single: bool,
             on_record=None):
    """Fly every (controller, seed); → ({controller: [metrics]}, {controller: record of seeds[0]}, wall s).
    A single flight's record goes to ``on_record`` as soon as it exists."""
    results: dict[str, list[dict]] = {c: [] for c in controllers}
    records: dict[str, FlightRecord] = {}
    t0 = time.perf_counter()
    with _progress(console) as progress:
        if single:
            c, s = controllers[0], seeds[0]
            what = "flying" if args.inprocess else "flying over MAVLink (two processes)"
            task = progress.add_task(f"{what}: {c}, seed {s}", total=None if not args.inprocess else 1)
            metrics, record = fly_once(args, c, s, out,
                                       progress=lambda k, n: progress.update(task, completed=k, total=n),
                                       on_record=on_record)
            results[c].append(metrics)
            records[c] = record
            return results, records, time.perf_counter() - t0
        flights = [(c, s) for c in controllers for s in seeds]
        task = progress.add_task(f"{len(flights)} flights", total=len(flights))
        done: dict[tuple[str, int], dict] = {}
        if args.jobs == 1:
            for c, s in flights:
                progress.update(task, description=f"{c}, seed {s}")
                metrics, record = fly_once(args, c, s, out / c / f"seed_{s}")
                done[(c, s)] = metrics
                if s == seeds[0]:
                    records[c] = record
                progress.advance(task)
        else:
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")  # this process has threads (the progress bar)
            with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
                futures = {pool.submit(_fly_job, args, c, s, out / c / f"seed_{s}", s == seeds[0]): (c, s)
                           for c, s in flights}
                for future in as_completed(futures):
                    c, s = futures[future]
                    metrics, record = future.result()
                    done[(c, s)] = metrics
                    if record is not None:
                        records[c] = record
                    progress.update(task, description=f"{len(done)}/{len(flights)} ({args.jobs} at once)")
                    progress.advance(task)
        for c, s in flights:
            results[c].append(done[(c, s)])
    return results, {c: records[c] for c in controllers}, time.perf_counter() - t0


def _report_files(console: Console, args, out: Path, controllers, seeds, single: bool) -> None:
    log = log_name(args.log_format)
    if single:
        _wrote(console, out / "metrics.json", "Table 1 metrics, run identity, wall time")
        _wrote(console, out / log, "one row per 10 ms tick: truth, measurements, estimates, gains, commands")
        if not args.inprocess:
            _wrote(console, out, "also plant.csv, autopilot.csv, *_timing.csv, plant.tlog, autopilot.tlog "
                                 "(mavlogdump.py), *_summary.json, *.log")
        return
    _wrote(console, out / "summary.json", "mean ± sd per controller, and every run's metrics")
    total = sum((out / c / f"seed_{s}" / log).stat().st_size for c in controllers for s in seeds)
    hint = "" if args.log_format != "csv" else "; --log-format npz or csv.gz writes them 2–3× smaller"
    _wrote(console, out / "<controller>" / "seed_<k>",
           f"metrics.json and {log} of each of {len(controllers) * len(seeds)} flights ({total / 1e6:.0f} MB{hint})")


def _collect(console: Console, workers) -> list[Path]:
    """Wait for the figures submitted to ``workers``, with a line (a bar on a terminal) while they are drawn."""
    n = workers.submitted
    where = f"in {workers.processes} processes" if workers.processes else "here"
    if not console.is_terminal:
        console.print(f"plotting {n} figures {where} …")
        return workers.collect()
    with _progress(console) as progress:
        task = progress.add_task(f"plotting {n} figures {where}", total=n)
        return workers.collect(on_done=lambda p: progress.advance(task))


if __name__ == "__main__":
    from gcs_tools.cli import main

    sys.exit(main(["fly", *sys.argv[1:]]))
