"""`sitl report DIR` — Table 1 metrics and the flight's figures from any flight's log folder.

Reads, in this order of preference:

- a multi-flight folder of ``sitl fly --seeds K`` / ``--controller all`` (``summary.json`` and
  ``<controller>/seed_<k>/``): the mean ± sd tables, ``rmse_by_seed.png`` and the comparison figures;
- ``flight.csv`` / ``flight.csv.gz`` / ``flight.npz`` (``sitl fly``, in-process or two-process);
- ``plant.csv`` + ``autopilot.csv`` (two processes started by hand, ``sitl up --log-dir``, ``sitl latency``),
  merged tick by tick (gcs_tools.flightlogs, gcs_tools.mavlink_flight). Metrics then cover the armed ticks
  only; in a ground-station session they compare with the ground station's setpoints, not eq 78. If the
  processes' summaries are there, the session summary (flight time, misses, failsafes, crashes) is printed.

Writes ``--out`` (default ``DIR/report``): ``metrics.json`` and ``plots/``; the flight's own files are never
touched. ``sitl plot DIR`` draws only the figures (default ``DIR/plots``).
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs_tools.metrics import FlightRecord, flight_metrics

FLIGHT_LOGS = ("flight.csv", "flight.csv.gz", "flight.npz")


class ReportError(RuntimeError):
    """The folder holds no flight log this command can read; the message is one line."""


@dataclass
class Flight:
    """One flight read back: the record (masked to the ticks that count), who flew it, from which files."""

    record: FlightRecord
    controller: str = "?"
    seed: int | None = None
    source: str = ""
    note: str = ""
    identity: dict = field(default_factory=dict)


def read_columns(path: str | Path) -> dict[str, np.ndarray]:
    """A flight log written by ``sitl fly`` (flight.csv, .csv.gz or .npz) → ``{column: array}``."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="ascii") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def select(record: FlightRecord, mask: np.ndarray) -> FlightRecord:
    """The ticks of ``record`` where ``mask`` holds."""
    out = {}
    for f in dataclasses.fields(record):
        value = getattr(record, f.name)
        out[f.name] = {k: np.asarray(v)[mask] for k, v in value.items()} if f.name == "extra" else value[mask]
    return FlightRecord(**out)


def _json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def load_folder(directory: str | Path) -> Flight:
    """The flight logged in ``directory`` (see the module docstring); ReportError if there is none."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ReportError(f"{directory}: no such folder")
    for name in FLIGHT_LOGS:
        path = directory / name
        if path.exists():
            meta = _json(directory / "metrics.json")
            try:
                record = FlightRecord.from_columns(read_columns(path))
            except (KeyError, ValueError) as exc:
                raise ReportError(f"{path}: not a sitl fly flight log ({exc})") from None
            return Flight(record, str(meta.get("controller", "?")), meta.get("seed"), str(path),
                          identity={k: meta[k] for k in ("controller", "seed", "mode", "sim_time_s", "wall_time_s")
                                    if k in meta})
    if (directory / "plant.csv").exists() and (directory / "autopilot.csv").exists():
        return _two_process(directory)
    raise ReportError(f"{directory}: no flight log here (flight.csv, flight.csv.gz, flight.npz, or plant.csv + "
                      f"autopilot.csv)")


def _two_process(directory: Path) -> Flight:
    from gcs_tools.flightlogs import load_flight
    from gcs_tools.mavlink_flight import record_from_logs

    try:
        merged = load_flight(directory)
        record = record_from_logs(merged)
    except (KeyError, ValueError, OSError) as exc:
        raise ReportError(f"{directory}: cannot read plant.csv + autopilot.csv ({exc})") from None
    summary = _json(directory / "autopilot_summary.json")
    scenario = summary.get("scenario", "?")
    armed = merged.get("autopilot.armed", np.ones(len(record)))
    mask = (armed > 0.5) & np.isfinite(record.position_ref).all(axis=1)
    rate = 1.0 / float(np.median(np.diff(record.t_s))) if len(record) > 1 else 100.0
    note = f"the {mask.sum() / rate:.1f} s armed of {len(record) / rate:.1f} s logged"
    if scenario == "none":
        note += "; setpoints from the ground station, not eq 78"
    return Flight(select(record, mask),
                  str(summary.get("controller", "?")), summary.get("seed"),
                  f"{directory / 'plant.csv'} + autopilot.csv", note,
                  identity={"controller": summary.get("controller"), "seed": summary.get("seed"),
                            "scenario": scenario, "mode": "two-process logs"})


def _session_lines(directory: Path) -> list[str]:
    if not (directory / "plant_summary.json").exists():
        return []
    from gcs_tools.session import format_session_summary, session_summary

    return format_session_summary(session_summary(directory))


def _console():
    from rich.console import Console

    return Console(highlight=False) if sys.stdout.isatty() else Console(width=160, highlight=False)


def _meta(flight: Flight, note: str = ""):
    from gcs_tools.plots import PlotMeta

    return PlotMeta(seed=flight.seed if isinstance(flight.seed, int) else None, note=note)


def _draw(records: dict, out_dir: Path, meta, seed_runs=None) -> list[Path]:
    from gcs_tools.plots import PlotWorkers

    with PlotWorkers() as workers:
        return workers.plot(records, out_dir, meta, seed_runs=seed_runs)


def plot_folder(directory: str | Path, out: str | Path | None = None) -> int:
    """`sitl plot DIR`: the flight's figures into ``out`` (default ``DIR/plots``)."""
    directory = Path(directory)
    try:
        flight = load_folder(directory)
    except ReportError as exc:
        print(f"sitl plot: error: {exc}", file=sys.stderr)
        return 1
    if len(flight.record) < 2:
        print(f"sitl plot: error: {directory}: fewer than two armed ticks to plot", file=sys.stderr)
        return 1
    out_dir = Path(out) if out else directory / "plots"
    paths = _draw({flight.controller: flight.record}, out_dir, _meta(flight, flight.note))
    print(f"sitl plot: {len(paths)} figures of {flight.source} -> {out_dir}/: {', '.join(p.name for p in paths)}")
    return 0


def run(args: argparse.Namespace) -> int:
    from gcs_tools.fly import print_table

    directory = Path(args.dir)
    console = _console()
    out = Path(args.out) if args.out else directory / "report"
    t0 = time.perf_counter()
    if (directory / "summary.json").exists():
        return _multi(console, directory, out, args)
    try:
        flight = load_folder(directory)
    except ReportError as exc:
        print(f"sitl report: error: {exc}", file=sys.stderr)
        return 1
    console.print(f"sitl report: {flight.source} — {flight.controller}, seed {flight.seed}"
                  + (f" ({flight.note})" if flight.note else ""))
    for line in _session_lines(directory):
        console.print(f"  {line}")
    if len(flight.record) < 2:
        console.print("no armed ticks with a setpoint: nothing to measure or plot")
        return 0
    metrics = {**flight.identity, "source": flight.source, "ticks": len(flight.record), "note": flight.note,
               **flight_metrics(flight.record)}
    out.mkdir(parents=True, exist_ok=True)
    print_table(console, {flight.controller: metrics}, f"{flight.controller}, seed {flight.seed}", len(flight.record),
                paper_rows=flight.identity.get("scenario", "paper") == "paper")
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str) + "\n")
    console.print(f"wrote {out / 'metrics.json'}")
    if not args.no_plots:
        paths = _draw({flight.controller: flight.record}, out / "plots", _meta(flight, flight.note))
        console.print(f"wrote {out / 'plots'}/  [dim]{', '.join(p.name for p in paths)}[/]")
    console.print(f"[dim]done in {time.perf_counter() - t0:.2f} s[/]")
    return 0


def _multi(console, directory: Path, out: Path, args) -> int:
    from gcs_tools.fly import print_table
    from gcs_tools.plots import PlotMeta

    doc = _json(directory / "summary.json")
    try:
        summary, runs, seeds = doc["summary"], doc["runs"], list(doc["seeds"])
    except (KeyError, TypeError):
        print(f"sitl report: error: {directory / 'summary.json'}: not a sitl fly summary", file=sys.stderr)
        return 1
    console.print(f"sitl report: {directory} — {', '.join(summary)}, seeds {seeds[0]}–{seeds[-1]}")
    records = {}
    for controller in summary:
        try:
            records[controller] = load_folder(directory / controller / f"seed_{seeds[0]}").record
        except ReportError:
            pass
    samples = len(next(iter(records.values()))) if records else 6000
    print_table(console, summary, f"mean ± sd over seeds {seeds[0]}–{seeds[-1]}", samples)
    if not args.no_plots:
        meta = PlotMeta(seed=seeds[0], seeds=tuple(seeds))
        if records:
            paths = _draw(records, out / "plots", meta, seed_runs=runs)
        else:
            from gcs_tools.plots import render, rmse_by_seed

            (out / "plots").mkdir(parents=True, exist_ok=True)
            paths = [render(rmse_by_seed(runs, meta), out / "plots" / "rmse_by_seed.png")]
        console.print(f"wrote {out / 'plots'}/  [dim]{', '.join(p.name for p in paths)}[/]")
    return 0


def register(sub) -> None:
    p = sub.add_parser("report", help="Table 1 metrics and figures from any flight's log folder",
                       description=__doc__.split("\n\n")[0].split(" — ")[1],
                       epilog="Reads flight.csv (.csv.gz, .npz) of sitl fly, plant.csv + autopilot.csv of two "
                              "processes (by hand, sitl up --log-dir, sitl latency), or a multi-flight folder.")
    p.add_argument("dir", metavar="DIR", help="the flight's log folder")
    p.add_argument("--out", default=None, metavar="DIR", help="where metrics.json and plots/ go (default DIR/report)")
    p.add_argument("--no-plots", action="store_true", help="metrics and tables only")
    p.set_defaults(func=run)


__all__ = ["load_folder", "read_columns", "select", "plot_folder", "Flight", "ReportError", "FLIGHT_LOGS"]
