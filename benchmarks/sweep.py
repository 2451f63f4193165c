"""`sitl sweep` scaling (issue 13 §1): flights per minute with 1 and 2 Dask workers, and the engine's overhead.

    python -m benchmarks.sweep [--flights N] [--duration S] [--workers 1 2 ...] [--repeat R]

Three ways to fly the same N flights (fxteso-asmc, seeds 0..N-1, the paper's scenario), one after another in
one sitting: a plain loop of ``fly_inprocess`` in this process (the reference), then the sweep engine on a
LocalCluster of 1 and of 2 single-threaded worker processes. Cluster start-up and a warm-up flight per worker
(imports) are outside the timings. Figures:

- flights per minute for each, and the 2-worker / 1-worker ratio (target ≥ 1.8× on 2 cores);
- the engine's overhead per flight: 1-worker wall time per flight minus the flight's own time
  (``wall_time_s`` of its row: the ``fly_inprocess`` call), as a share of the flight's own time (target ≤ 5 %);
  it holds building the configs, the metrics and row, Dask's scheduling and the row's way back.

The 1- and 2-worker runs alternate ``--repeat`` times (default 2) and the medians are compared. "Workers busy"
(Σ flight times ÷ (wall × workers)) tells whether the engine keeps every worker fed: near 100 % with a ratio
below 2× means the flights themselves ran slower, i.e. the cores were shared with other work.

The machine is shared: compare figures measured in one run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gcs_tools.inprocess import fly_inprocess
from gcs_tools.sweep_engine import SweepRunner
from gcs_tools.sweep_grid import FlightSpec, flight_configs


def specs(n: int, duration_s: float, first_seed: int = 0) -> list[FlightSpec]:
    return [FlightSpec("fxteso-asmc", s, duration_s) for s in range(first_seed, first_seed + n)]


def plain_loop(flights: list[FlightSpec]) -> float:
    t0 = time.perf_counter()
    for spec in flights:
        plant, autopilot, trajectory = flight_configs(spec)
        fly_inprocess(plant, autopilot, spec.duration_s, trajectory)
    return time.perf_counter() - t0


def on_dask(workers: int, flights: list[FlightSpec]) -> tuple[float, list[dict]]:
    with SweepRunner(workers=workers) as runner:
        list(runner.fly(specs(workers, 2.0, first_seed=10_000)))  # warm-up: imports in every worker
        t0 = time.perf_counter()
        rows = list(runner.fly(flights))
        return time.perf_counter() - t0, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=16)
    ap.add_argument("--duration", type=float, default=60.0, metavar="S")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=2, help="rounds of (1, 2, ... workers), interleaved; medians")
    args = ap.parse_args()
    flights = specs(args.flights, args.duration)
    loop = plain_loop(flights)
    print(f"plain loop in one process: {args.flights} flights of {args.duration:g} s in {loop:.1f} s "
          f"-> {60 * args.flights / loop:.1f} flights/min")
    per_minute: dict[int, list[float]] = {n: [] for n in args.workers}
    overheads = []
    for _ in range(args.repeat):
        for n in args.workers:
            wall, rows = on_dask(n, flights)
            assert all(r["ok"] for r in rows), [r["error"] for r in rows if r["error"]]
            per_minute[n].append(60 * len(rows) / wall)
            line = (f"sweep engine, {n} worker{'s' if n > 1 else ''}: {wall:.1f} s "
                    f"-> {per_minute[n][-1]:.1f} flights/min")
            own = float(np.mean([r["wall_time_s"] for r in rows]))
            line += (f"; workers busy flying {100 * own * len(rows) / (wall * n):.0f} % of the time, "
                     f"{1e3 * own:.0f} ms per flight")
            if n == 1:
                overhead = wall / len(rows) - own
                overheads.append(overhead / own)
                line += (f"; per flight {1e3 * wall / len(rows):.0f} ms in all: engine overhead "
                         f"{1e3 * overhead:.1f} ms = {100 * overhead / own:.1f} %")
            print(line, flush=True)
    median = {n: float(np.median(v)) for n, v in per_minute.items()}
    if overheads:
        print(f"engine overhead per flight, median: {100 * np.median(overheads):.1f} % of the flight (target <= 5 %)")
    for n in median:
        if n > 1 and 1 in median:
            print(f"scaling {n} workers / 1 worker (medians): {median[n] / median[1]:.2f}x (target >= 1.8x on 2 cores)")


if __name__ == "__main__":
    main()
