"""`sitl sweep` — Monte Carlo over controllers × seeds × a grid's axes on Dask: one result row per flight,
summary.md and the envelope figures (docs/monte-carlo.md)."""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from autopilot.config import CONTROLLER_NAMES
from gcs_tools.sweep_engine import ENGINES, SweepRunner
from gcs_tools.sweep_grid import FlightSpec, Grid, flight_configs, load_grid
from gcs_tools.sweep_report import read_table, summary_markdown, write_figures, write_tables
from sitl_common.config import ConfigError

JOURNAL = "results.jsonl"  # appended as flights land; results.parquet / .csv are rebuilt from it


def register(sub) -> None:
    p = sub.add_parser("sweep", help="Monte Carlo: controllers × seeds × grid axes on Dask, envelope report",
                       description=__doc__)
    p.add_argument("--controllers", default=",".join(CONTROLLER_NAMES), metavar="A,B",
                   help=f"comma-separated, from {', '.join(CONTROLLER_NAMES)} (default: all three)")
    p.add_argument("--seeds", type=int, default=10, metavar="K", help="seeds 0..K-1 per grid point (default 10)")
    p.add_argument("--out", default="runs/sweep", metavar="DIR", help="output folder (default runs/sweep)")
    p.add_argument("--grid", metavar="FILE.toml", help="axes and fixed values (default: the paper's flight only)")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="simulated seconds (default 60)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786",
                   help="an existing Dask scheduler (default: $DASK_SCHEDULER_ADDRESS, else a LocalCluster)")
    p.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--engine", choices=ENGINES, default="scalar",
                   help="scalar: one flight per task; batch: chunks of --batch-size flights per task")
    p.add_argument("--batch-size", type=int, default=256, metavar="N", help="flights per batch task (default 256)")
    p.add_argument("--resume", action="store_true", help="keep the rows already in DIR and fly only the rest")
    p.add_argument("--keep-logs", action="store_true", help="also write each flight's CSV under DIR/logs")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)


def parse_controllers(text: str) -> list[str]:
    names = [c.strip() for c in text.split(",") if c.strip()]
    if names == ["all"]:
        return list(CONTROLLER_NAMES)
    for name in names:
        if name not in CONTROLLER_NAMES:
            raise ConfigError(f"--controllers: unknown controller {name!r}; choose from {', '.join(CONTROLLER_NAMES)}")
    if not names or len(set(names)) != len(names):
        raise ConfigError(f"--controllers: give each controller once (got {text!r})")
    return names


def check_duration(duration_s: float) -> None:
    if not duration_s > 0:
        raise ConfigError(f"--duration: must be > 0 (got {duration_s})")


# -- the result store ------------------------------------------------------------------------------------------------

def read_rows(out: Path) -> list[dict]:
    """Rows already in ``out``: the journal (an unfinished last line ignored), else results.parquet."""
    journal = out / JOURNAL
    if journal.exists():
        rows = []
        for line in journal.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut short by a kill
                continue
        return rows
    if (out / "results.parquet").exists():
        return read_table(out / "results.parquet")
    return []


def latest(rows: list[dict], order: list[FlightSpec]) -> list[dict]:
    """One row per flight (its last), in the sweep's order (rows of other sweeps in DIR after them)."""
    last = {r["flight_id"]: r for r in rows}
    rank = {s.flight_id: i for i, s in enumerate(order)}
    return sorted(last.values(), key=lambda r: rank.get(r["flight_id"], len(rank)))


def precheck(grid: Grid, controllers: list[str], duration_s: float) -> list[str]:
    """One warning per grid point whose configs do not build (its flights will be error rows)."""
    warnings = []
    for label, params in grid.points:
        for c in controllers:
            try:
                flight_configs(FlightSpec(c, 0, duration_s, params, label))
            except ConfigError as exc:
                warnings.append(f"grid point {label}: {exc} (its flights will be error rows)")
                break
    return warnings


# -- the command ----------------------------------------------------------------------------------------------------

def fly_into_journal(runner: SweepRunner, todo: list[FlightSpec], journal_path: Path,
                     console: Console) -> tuple[list[dict], bool]:
    """Fly ``todo``, appending each row to the journal as it lands, with a progress bar; (rows, interrupted)."""
    flown, failed = [], 0
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[failed]}"),
               TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
    try:
        with runner, journal_path.open("a") as journal, \
                Progress(*columns, console=console, disable=not console.is_terminal) as progress:
            task = progress.add_task(f"flying on {_n(runner.n_workers, 'worker')}", total=len(todo), failed="")
            for row in runner.fly(todo):
                journal.write(json.dumps(row) + "\n")
                journal.flush()
                flown.append(row)
                failed += not row["ok"]
                progress.update(task, advance=1, failed=f"{failed} failed" if failed else "")
    except KeyboardInterrupt:
        return flown, True
    return flown, False


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def run(args) -> int:
    controllers = parse_controllers(args.controllers)
    if args.seeds < 1:
        raise ConfigError(f"--seeds: must be >= 1 (got {args.seeds})")
    check_duration(args.duration)
    grid = load_grid(args.grid)
    specs = grid.flights(controllers, list(range(args.seeds)), args.duration)
    out = Path(args.out)
    existing = read_rows(out)
    if existing and not args.resume:
        raise ConfigError(f"--out: {out} already holds {len(existing)} result rows; pass --resume to continue "
                          "that sweep, or choose another folder")
    done = {r["flight_id"] for r in existing if r.get("error_kind") != "engine"}  # lost tasks are flown again
    todo = [s for s in specs if s.flight_id not in done]
    console = Console(stderr=True)
    for warning in precheck(grid, controllers, args.duration)[:5]:
        console.print(f"[yellow]warning:[/] {warning}", highlight=False)
    runner = SweepRunner(args.scheduler, args.workers, args.engine, args.batch_size,
                         logs_dir=out / "logs" if args.keep_logs else None)
    out.mkdir(parents=True, exist_ok=True)
    shape = f"{_n(len(controllers), 'controller')} × {_n(len(grid.points), 'grid point')} × {_n(args.seeds, 'seed')}"
    console.print(f"{_n(len(specs), 'flight')} ({shape}, {args.duration:g} s each); {len(specs) - len(todo)} already "
                  f"in {out}, {len(todo)} to fly", highlight=False)
    signal.signal(signal.SIGTERM, _interrupt)  # a batch system's stop: finish the files like Ctrl-C
    t0 = time.perf_counter()
    flown, interrupted = fly_into_journal(runner, todo, out / JOURNAL, console) if todo else ([], False)
    wall = time.perf_counter() - t0
    rows = latest(existing + flown, specs)
    write_tables(rows, out)
    (out / "summary.md").write_text(summary_markdown(rows))
    figures = [] if args.no_plots or not rows else write_figures(rows, out)
    print(f"flew {_n(len(flown), 'flight')} in {wall:.1f} s ({60 * len(flown) / max(wall, 1e-9):.0f} per minute); "
          f"{sum(not r['ok'] for r in rows)} of {len(rows)} rows failed (crashed, diverged or error)")
    print(f"wrote {out / 'results.parquet'}, {out / 'results.csv'}, {out / 'summary.md'}"
          + "".join(f", {p}" for p in figures))
    if interrupted:
        print(f"interrupted: {len(rows)} of {len(specs)} flights are in {out}; --resume flies the rest",
              file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    from gcs_tools.cli import main

    sys.exit(main(["sweep", *sys.argv[1:]]))
