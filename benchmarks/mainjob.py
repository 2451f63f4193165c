"""The main job end to end: `sitl fly paper --inprocess` (start-up, flight, metrics, flight.csv, tables, figures)
against the flight's own wall time, with and without the figures, runs alternating; and the CPU seconds of
each run's processes (the CLI and its plot workers: what a loaded machine's noise does not change much).

    python -m benchmarks.mainjob [--repeat N]      (also: python -m benchmarks.run --only mainjob)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(plots: bool) -> tuple[float, float, float]:
    """(end-to-end wall s, the flight's wall s from metrics.json, CPU s of the run's processes: the CLI and its
    plot workers) of one `sitl fly paper --inprocess`."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AUTOPILOT_", "SITL_PLANT_"))}
    with tempfile.TemporaryDirectory(prefix="bench-mainjob-") as cwd:
        args = [sys.executable, "-m", "gcs_tools.cli", "fly", "paper", "--inprocess", "--out", "runs/paper"]
        cpu0, t0 = _children_cpu_s(), time.perf_counter()
        subprocess.run(args + ([] if plots else ["--no-plots"]), cwd=cwd, env=env, check=True, capture_output=True)
        wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
        with open(os.path.join(cwd, "runs", "paper", "metrics.json")) as fh:
            return wall, json.load(fh)["wall_time_s"], cpu


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def bench_mainjob(repeat: int) -> None:
    runs = {True: [], False: []}
    load_before = _load()
    for _ in range(max(1, repeat)):
        for plots in (True, False):
            runs[plots].append(_run(plots))
    print(f"load average (1, 5, 15 min) before: {load_before}, after: {_load()}")
    for plots, label in ((True, "with figures"), (False, "--no-plots  ")):
        wall = statistics.median(r[0] for r in runs[plots])
        flight = statistics.median(r[1] for r in runs[plots])
        ratios = [r[0] / r[1] for r in runs[plots]]
        cpu = statistics.median(r[2] for r in runs[plots])
        print(f"main job {label}: end to end median {wall:.2f} s (best {min(r[0] for r in runs[plots]):.2f} s), "
              f"flight median {flight:.2f} s (best {min(r[1] for r in runs[plots]):.2f} s), ratio median "
              f"{statistics.median(ratios):.2f} (best {min(ratios):.2f}; target with figures <= 2x the flight), "
              f"CPU median {cpu:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    bench_mainjob(ap.parse_args().repeat)


if __name__ == "__main__":
    main()
