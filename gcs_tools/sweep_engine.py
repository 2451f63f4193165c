"""Fly many flight specs on Dask and turn each flight into one result row (docs/monte-carlo.md).

Every row comes from :func:`flight_row` (a flight's parameters and its Table 1 metrics), whichever engine flew
it: ``scalar`` runs :func:`gcs_tools.inprocess.fly_inprocess` once per Dask task, ``batch`` sends chunks of
flights per task to :func:`gcs_tools.batch_engine.fly_batch`. A flight that raises becomes a row with its
error (``error_kind = "flight"``); a task the cluster loses becomes rows with ``error_kind = "engine"``.
"""

from __future__ import annotations

import logging
import math
import os
import time
import traceback
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from gcs_tools.metrics import AXES, METRIC_NAMES, FlightRecord, flight_metrics, flight_outcome
from gcs_tools.sweep_grid import SHORTCUTS, FlightSpec, effective_parameters, flight_configs, format_value
from sitl_common.config import ConfigError

ENGINES = ("scalar", "batch")
#: Physical parameters every row carries (from the flight's configs, whatever the grid named).
PARAMETER_COLUMNS = ("w20_kt", "mean_wind_mps", "mass_error", "inertia_error", "noise_scale")
METRIC_COLUMNS = (
    tuple(f"position_{m}_{a}" for m in METRIC_NAMES for a in AXES)
    + tuple(f"disturbance_rmse_{a}" for a in AXES)
    + tuple(f"position_estimation_rmse_{a}" for a in AXES)
    + ("thrust_norm", "torque_norm", "max_tilt_deg"))
FLAG_COLUMNS = ("ok", "crashed", "diverged")


# -- one row per flight ------------------------------------------------------------------------------------------

def _identity(spec: FlightSpec, engine: str) -> dict:
    row = {"flight_id": spec.flight_id, "controller": spec.controller, "seed": spec.seed, "point": spec.point,
           "duration_s": float(spec.duration_s), "engine": engine}
    try:
        plant, autopilot, _ = flight_configs(spec)
        row.update(effective_parameters(plant, autopilot))
    except Exception:  # the configs do not build: the row still says what was asked
        values = dict(spec.params)
        row.update({k: float(values[k]) if isinstance(values.get(k), (int, float)) else math.nan
                    for k in PARAMETER_COLUMNS})
    for key, value in spec.params:
        if key not in SHORTCUTS:
            row[key] = format_value(value) if isinstance(value, tuple) else value
    return row


def flight_row(spec: FlightSpec, record: FlightRecord, wall_time_s: float, engine: str = "scalar",
               diverged: bool = False) -> dict:
    """The result row of one flown flight: its parameters, metrics, outcome flags and wall time."""
    m = flight_metrics(record)
    outcome = flight_outcome(record)
    row = _identity(spec, engine)
    for name in METRIC_NAMES:
        row.update({f"position_{name}_{a}": m["position"][a][name] for a in AXES})
    row.update({f"disturbance_rmse_{a}": m["disturbance_estimation"][a]["rmse"] for a in AXES})
    row.update({f"position_estimation_rmse_{a}": m["position_estimation"][a]["rmse"] for a in AXES})
    diverged = bool(diverged or outcome["diverged"])
    row.update(thrust_norm=m["control_norms"]["thrust"], torque_norm=m["control_norms"]["torque"],
               max_tilt_deg=math.degrees(outcome["max_tilt_rad"]), ok=not (outcome["crashed"] or diverged),
               crashed=outcome["crashed"], diverged=diverged, error="", error_kind="",
               wall_time_s=float(wall_time_s), finished_unix_s=time.time(), worker=_worker_name())
    return row


def error_row(spec: FlightSpec, error: BaseException | str, kind: str, engine: str = "scalar",
              wall_time_s: float = math.nan) -> dict:
    """The row of a flight that did not fly to the end: NaN metrics, its error as one line."""
    if isinstance(error, BaseException):
        error = f"{type(error).__name__}: {error}".splitlines()[0] if str(error) else type(error).__name__
    row = _identity(spec, engine)
    row.update({c: math.nan for c in METRIC_COLUMNS})
    row.update(ok=False, crashed=False, diverged=False, error=str(error), error_kind=kind,
               wall_time_s=float(wall_time_s), finished_unix_s=time.time(), worker=_worker_name())
    return row


def _worker_name() -> str:
    return f"{os.uname().nodename}:{os.getpid()}"


def _write_log(logs_dir: str | None, spec: FlightSpec, record: FlightRecord) -> None:
    if logs_dir:
        from gcs_tools.fly import write_columns

        path = Path(logs_dir) / spec.controller / f"seed{spec.seed}_{spec.flight_id}.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_columns(path, record.as_columns())


# -- Dask tasks (run on the workers) ------------------------------------------------------------------------------

def fly_scalar(specs: list[FlightSpec], logs_dir: str | None = None) -> list[dict]:
    """Task: fly each spec with the scalar in-process engine, one row each."""
    from gcs_tools.inprocess import fly_inprocess

    rows = []
    for spec in specs:
        t0 = time.perf_counter()
        try:
            plant, autopilot, trajectory = flight_configs(spec)
            t1 = time.perf_counter()
            result = fly_inprocess(plant, autopilot, duration_s=spec.duration_s, trajectory=trajectory)
            wall = time.perf_counter() - t1  # the flight's own time: fly_inprocess, its set-up included
        except Exception as exc:  # noqa: BLE001 -- any failure of one flight is that flight's row
            rows.append(error_row(spec, exc, "flight", "scalar", time.perf_counter() - t0))
            continue
        rows.append(flight_row(spec, result.record, wall, "scalar"))
        _write_log(logs_dir, spec, result.record)
    return rows


def fly_batch_chunk(specs: list[FlightSpec], logs_dir: str | None = None) -> list[dict]:
    """Task: fly a chunk of specs (one duration) in one pass of the batch engine, one row each."""
    from gcs_tools.batch_engine import fly_batch

    rows: dict[int, dict] = {}
    built = []
    for i, spec in enumerate(specs):
        try:
            built.append((i, spec, *flight_configs(spec)))
        except Exception as exc:  # noqa: BLE001
            rows[i] = error_row(spec, exc, "flight", "batch", 0.0)
    if built:
        t0 = time.perf_counter()
        try:
            result = fly_batch([b[2] for b in built], [b[3] for b in built], duration_s=specs[0].duration_s,
                               trajectories=[b[4] for b in built], record="full" if logs_dir else "metrics")
            records, diverged = _batch_result(result, len(built))
        except Exception as exc:  # noqa: BLE001 -- the chunk's flights share the failure
            wall = (time.perf_counter() - t0) / len(built)
            rows.update({i: error_row(spec, exc, "flight", "batch", wall) for i, spec, *_ in built})
        else:
            wall = (time.perf_counter() - t0) / len(built)  # the pass's wall time shared by its flights
            for (i, spec, *_), record, div in zip(built, records, diverged):
                rows[i] = flight_row(spec, record, wall, "batch", diverged=div)
                _write_log(logs_dir, spec, record)
    return [rows[i] for i in range(len(specs))]


def _batch_result(records, n: int) -> tuple[list[FlightRecord], list[bool]]:
    """``fly_batch``'s records and per-flight divergence flags (a flight the engine stopped as non-finite)."""
    if len(records) != n:
        raise RuntimeError(f"batch engine returned {len(records)} records for {n} flights")
    return list(records), [r.status.outcome == "diverged" for r in records]


# -- the cluster ---------------------------------------------------------------------------------------------------

def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class SweepRunner:
    """A Dask client (a LocalCluster of ``workers`` single-threaded processes, or the scheduler at ``scheduler`` /
    ``DASK_SCHEDULER_ADDRESS``) that flies specs and yields rows as flights complete."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None, engine: str = "scalar",
                 batch_size: int = 256, logs_dir: str | Path | None = None):
        if engine not in ENGINES:
            raise ConfigError(f"--engine: must be one of {', '.join(ENGINES)} (got {engine!r})")
        if workers is not None and workers < 1:
            raise ConfigError(f"--workers: must be >= 1 (got {workers})")
        if batch_size < 1:
            raise ConfigError(f"--batch-size: must be >= 1 (got {batch_size})")
        self.engine, self.batch_size = engine, batch_size
        self.logs_dir = str(logs_dir) if logs_dir else None
        self.address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
        self.workers = workers or default_workers()
        self.cluster = self.client = None

    def __enter__(self) -> "SweepRunner":
        from dask.distributed import Client, LocalCluster

        if self.address:
            self.client = Client(self.address, timeout="30s")
        else:
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                        dashboard_address=":0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    @property
    def n_workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"]) if self.client else 0

    def fly(self, specs: Iterable[FlightSpec]) -> Iterator[dict]:
        """Yield one row per spec as the flights complete (in completion order)."""
        from dask.distributed import as_completed

        specs = list(specs)
        if not specs:
            return
        size = self.batch_size if self.engine == "batch" else 1
        task: Callable = fly_batch_chunk if self.engine == "batch" else fly_scalar
        chunks = [specs[i:i + size] for i in range(0, len(specs), size)]
        futures = self.client.map(task, chunks, logs_dir=self.logs_dir, pure=False)
        chunk_of = {f.key: c for f, c in zip(futures, chunks)}
        try:
            for future in as_completed(futures):
                try:
                    rows = future.result()
                except Exception as exc:  # noqa: BLE001 -- a lost worker or task: its flights' rows say so
                    rows = [error_row(s, exc, "engine", self.engine) for s in chunk_of[future.key]]
                    logging.getLogger(__name__).debug("task failed: %s", traceback.format_exc())
                future.release()
                yield from rows
        finally:
            self.client.cancel([f for f in futures if not f.done()])


__all__ = ["ENGINES", "PARAMETER_COLUMNS", "METRIC_COLUMNS", "FLAG_COLUMNS", "SweepRunner", "flight_row",
           "error_row", "fly_scalar", "fly_batch_chunk", "default_workers"]
