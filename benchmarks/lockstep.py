"""Two-process loop speed (issue 3 §4): the 60 s lockstep flight and the real-time round trip.

    python -m benchmarks.lockstep [--only lockstep|realtime ...] [--duration S] [--repeat N] [--no-bytecode-cache]

- lockstep: ``fly_two_process(dir, "fxteso-asmc", 0, duration_s=60)``; wall time from launch to plant exit
  (what ``sitl fly paper`` waits for: both processes' start-up included) and the plant's loop alone
  (``plant_summary.json``), each as × real time (target ≥ 20× from launch, aim 50×), with the start-up and
  per-tick breakdown.
- realtime: the same flight paced in real time for ``--duration`` s (default 30): sensor→actuator round
  trip p50/p99 (targets ≤ 0.4 / ≤ 1 ms), autopilot compute p50, tick-period error p99 (≤ 0.5 ms),
  deadline misses — the figures of ``sitl latency``.

Start-up counts compiled bytecode as an installed package has it: when this environment forbids writing
it (``PYTHONDONTWRITEBYTECODE``, so every process would compile the project's sources again, ~0.1 s each),
the flights get a bytecode cache in a temporary directory (``PYTHONPYCACHEPREFIX``), filled by one short
warm-up flight; ``--no-bytecode-cache`` measures the environment as it is. Both processes bind port 0 on
127.0.0.1 (no collisions with anything else running). The machine is shared: compare figures measured in
one sitting, interleaved.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from gcs_tools.latency import latency_report
from gcs_tools.launch import fly_two_process

LOCKSTEP_S = 60.0
REALTIME_S = 30.0
PERIOD_MS = 10.0  # 100 Hz, the default control rate
_ENV: dict[str, str] | None = None  # the flights' environment (None: this process's)


def use_bytecode_cache(cache_dir: Path) -> None:
    """Flights get compiled bytecode in ``cache_dir`` if this environment forbids writing it; one warm-up."""
    global _ENV
    if not sys.flags.dont_write_bytecode:
        return
    _ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    _ENV["PYTHONPYCACHEPREFIX"] = str(cache_dir)
    with tempfile.TemporaryDirectory(prefix="bench-warmup-") as tmp:
        fly_two_process(Path(tmp), "fxteso-asmc", 0, duration_s=0.5, env=_ENV)
    print(f"note: PYTHONDONTWRITEBYTECODE is set here; flights use a bytecode cache in {cache_dir} "
          f"(as an installed package would; --no-bytecode-cache to measure without)", flush=True)


def bench_lockstep(repeat: int = 1, duration_s: float = LOCKSTEP_S) -> list[dict]:
    """Fly ``repeat`` lockstep flights; print and return wall times and real-time factors."""
    results = []
    for i in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench-lockstep-") as tmp:
            art = fly_two_process(Path(tmp), "fxteso-asmc", 0, duration_s=duration_s, env=_ENV)
            plant, autopilot = art.summaries()
        loop_s = plant["wall_time_s"]
        res = {"wall_s": art.wall_time_s, "x_real_time": duration_s / art.wall_time_s, "loop_s": loop_s,
               "loop_x_real_time": duration_s / loop_s, "startup_and_exit_s": art.wall_time_s - loop_s,
               "rtt_p50_ms": plant["rtt_ms"]["p50"], "compute_p50_ms": autopilot["timing"]["compute_ms"]["p50"],
               "turnaround_p50_ms": autopilot["timing"]["turnaround_ms"]["p50"]}
        results.append(res)
        print(f"lockstep {duration_s:g} s flight [{i + 1}/{repeat}]: {res['wall_s']:.2f} s wall from launch "
              f"= {res['x_real_time']:.1f}x real time (target >= 20x, aim 50x); plant loop {loop_s:.2f} s = "
              f"{res['loop_x_real_time']:.1f}x; start-up + exit {res['startup_and_exit_s']:.2f} s; per tick "
              f"{loop_s / duration_s * 1e4:.0f} us: RTT p50 {res['rtt_p50_ms'] * 1e3:.0f} us (autopilot "
              f"turnaround {res['turnaround_p50_ms'] * 1e3:.0f}, compute {res['compute_p50_ms'] * 1e3:.0f})",
              flush=True)
    return results


def bench_realtime(repeat: int = 1, duration_s: float = REALTIME_S) -> list[dict]:
    """Fly ``repeat`` real-time flights of ``duration_s``; print and return the latency figures."""
    results = []
    for i in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench-realtime-") as tmp:
            art = fly_two_process(Path(tmp), "fxteso-asmc", 0, duration_s=duration_s, realtime=True, env=_ENV)
            rep = latency_report(art.out_dir, PERIOD_MS)
        res = {"ticks": rep["ticks"], "deadline_misses": rep["deadline_misses"],
               "rtt_p50_ms": rep["rtt_ms"]["p50"], "rtt_p99_ms": rep["rtt_ms"]["p99"],
               "compute_p50_ms": rep["compute_ms"]["p50"], "period_error_p99_ms": rep["period_error_ms"]["p99"]}
        results.append(res)
        print(f"realtime {duration_s:g} s flight [{i + 1}/{repeat}]: {res['ticks']} ticks, "
              f"RTT p50 {res['rtt_p50_ms']:.3f} ms / p99 {res['rtt_p99_ms']:.3f} ms (targets 0.4 / 1), "
              f"compute p50 {res['compute_p50_ms']:.3f} ms, period error p99 {res['period_error_p99_ms']:.3f} ms "
              f"(target 0.5), deadline misses {res['deadline_misses']}", flush=True)
    return results


BENCHES = {"lockstep": bench_lockstep, "realtime": bench_realtime}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=sorted(BENCHES), default=None)
    ap.add_argument("--duration", type=float, default=None, metavar="S",
                    help=f"simulated seconds (default {LOCKSTEP_S:g} lockstep, {REALTIME_S:g} real time)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-bytecode-cache", action="store_true",
                    help="measure start-up as this environment is (PYTHONDONTWRITEBYTECODE: sources compiled "
                         "in every process)")
    args = ap.parse_args()
    cache = tempfile.TemporaryDirectory(prefix="bench-pycache-")
    if not args.no_bytecode_cache:
        use_bytecode_cache(Path(cache.name))
    for name in args.only or BENCHES:
        if args.duration is None:
            BENCHES[name](args.repeat)
        else:
            BENCHES[name](args.repeat, args.duration)
    cache.cleanup()


if __name__ == "__main__":
    main()
