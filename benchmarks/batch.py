"""Throughput of the batch engine against the scalar one, side by side in one run (flights per core-second).

    python -m benchmarks.batch [--sizes 1 10 100 1000] [--duration 60] [--scalar-flights 4] [--controller NAME]

The paper flight (eq 78, severe turbulence, seeds 0..N-1) flown by the scalar in-process engine
(``fly_inprocess``) and by ``fly_batch`` at each N. CPU time of this process (``time.process_time``: one core;
numpy runs single-threaded here); the scalar engine is measured before and after the batches and averaged, so
drift of a shared machine shows as the spread of those two figures. The batch flies with ``record="metrics"``
(what ``flight_metrics`` needs). Checks on the way that the flights both engines flew have identical metrics.
"""

from __future__ import annotations

import argparse
import resource
import time

from autopilot.config import load_config as load_autopilot_config
from gcs_tools.batch_engine import fly_batch
from gcs_tools.inprocess import fly_inprocess
from gcs_tools.metrics import flight_metrics
from sitl_common import libm
from sitl_plant.config import load_config as load_plant_config


def _configs(n: int, controller: str):
    plants = [load_plant_config(overrides={"sim": {"seed": s}}, environ={}) for s in range(n)]
    pilots = [load_autopilot_config(overrides={"controller": {"name": controller}}, environ={})] * n
    return plants, pilots


def bench_scalar(flights: int, duration_s: float, controller: str) -> tuple[float, list[dict]]:
    """Flights per core-second of the scalar engine, and the metrics it flew."""
    plants, pilots = _configs(flights, controller)
    metrics = []
    t0 = time.process_time()
    for p, a in zip(plants, pilots):
        metrics.append(flight_metrics(fly_inprocess(p, a, duration_s).record))
    return flights / (time.process_time() - t0), metrics


def bench_batch(n: int, duration_s: float, controller: str) -> tuple[float, list[dict]]:
    plants, pilots = _configs(n, controller)
    t0 = time.process_time()
    records = fly_batch(plants, pilots, duration_s, record="metrics")
    metrics = [flight_metrics(r) for r in records]
    cpu = time.process_time() - t0
    assert all(r.status.outcome == "ok" for r in records), [r.status for r in records if r.status.outcome != "ok"]
    return n / cpu, metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 10, 100, 1000])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per flight")
    ap.add_argument("--scalar-flights", type=int, default=4)
    ap.add_argument("--controller", default="fxteso-asmc")
    args = ap.parse_args()
    print(f"libm: {', '.join(f'{k} {v}' for k, v in libm.CHOICE.items())}")
    print(f"{args.controller}, {args.duration:g} s flights; CPU time of one process")
    before, reference = bench_scalar(args.scalar_flights, args.duration, args.controller)
    print(f"scalar engine (before): {before:8.3f} flights per core-second")
    rows = []
    for n in args.sizes:
        rate, metrics = bench_batch(n, args.duration, args.controller)
        same = all(m == r for m, r in zip(metrics, reference))
        rows.append((n, rate))
        print(f"batch N = {n:5d}: {rate:8.3f} flights per core-second   (metrics of the first "
              f"{min(n, len(reference))} identical to the scalar engine's: {'yes' if same else 'NO'})", flush=True)
    after, _ = bench_scalar(args.scalar_flights, args.duration, args.controller)
    scalar = 0.5 * (before + after)
    print(f"scalar engine (after):  {after:8.3f} flights per core-second; mean {scalar:.3f}")
    print("\n    N   flights/core-s   x scalar")
    for n, rate in rows:
        print(f"{n:5d}   {rate:14.3f}   {rate / scalar:8.1f}")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak resident memory {peak_mb:.0f} MB (target at N = 1000: >= 20x the scalar engine)")


if __name__ == "__main__":
    main()
