"""The main job end to end: `sitl fly paper --inprocess` (start-up, flight, metrics, flight.csv, tables, figures)
against the flight's own wall time, with and without the figures, runs alternating.

    python -m benchmarks.mainjob [--repeat N]      (also: python -m benchmarks.run --only mainjob)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time


def _run(plots: bool) -> tuple[float, float]:
    """(end-to-end wall s, the flight's wall s from metrics.json) of one `sitl fly paper --inprocess`."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AUTOPILOT_", "SITL_PLANT_"))}
    with tempfile.TemporaryDirectory(prefix="bench-mainjob-") as cwd:
        args = [sys.executable, "-m", "gcs_tools.cli", "fly", "paper", "--inprocess", "--out", "runs/paper"]
        t0 = time.perf_counter()
        subprocess.run(args + ([] if plots else ["--no-plots"]), cwd=cwd, env=env, check=True, capture_output=True)
        wall = time.perf_counter() - t0
        with open(os.path.join(cwd, "runs", "paper", "metrics.json")) as fh:
            return wall, json.load(fh)["wall_time_s"]


def bench_mainjob(repeat: int) -> None:
    runs = {True: [], False: []}
    for _ in range(max(1, repeat)):
        for plots in (True, False):
            runs[plots].append(_run(plots))
    for plots, label in ((True, "with figures"), (False, "--no-plots  ")):
        wall = statistics.median(r[0] for r in runs[plots])
        flight = statistics.median(r[1] for r in runs[plots])
        ratio = statistics.median(r[0] / r[1] for r in runs[plots])
        print(f"main job {label}: end to end median {wall:.2f} s (best {min(r[0] for r in runs[plots]):.2f} s), "
              f"flight {flight:.2f} s, ratio {ratio:.2f} (target with figures <= 2x the flight)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    bench_mainjob(ap.parse_args().repeat)


if __name__ == "__main__":
    main()
