"""A flight's logs → one table merged by ``t_us`` → the :class:`~gcs_tools.metrics.FlightRecord` metrics and plots
read: the one code path from either runner.

The two-process runner (and a hand-started or ``sitl up`` flight) leaves the processes' CSV logs; the in-process
runner keeps its ticks in memory and builds the same columns from the same log layouts
(:data:`autopilot.flightlog.AUTOPILOT_LOG`, :data:`sitl_plant.flightlog.PLANT_LOG`). Both become tables of
columns, :func:`merge_tables` joins them, :func:`record_from_logs` maps them onto a FlightRecord.

:func:`load_flight` returns ``dict[str, np.ndarray]`` (all arrays the same length, one entry per tick
present in every log found):

- ``t_us`` (int64) and ``t_s``;
- ``plant.<column>`` from ``plant.csv`` (truth, wind, mean acceleration, flown command, measurements sent);
- ``autopilot.<column>`` from ``autopilot.csv`` (reference, measurements used, FxtESO estimates,
  nominal inputs, sliding variables, gains, thrust, torques, motor commands);
- ``timing.<column>`` from ``autopilot_timing.csv`` and ``plant_timing.<column>`` from
  ``plant_timing.csv`` when present.

Both processes key a row by the tick's HIL_SENSOR time, so a plant row (truth at ``t_us`` and what
happened over the tick) and an autopilot row (the command computed from the measurement at ``t_us``)
with the same ``t_us`` belong together. If a log restarts its clock (a physics reset), only the last
segment is used.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from gcs_tools.metrics import FlightRecord

SOURCES = (  # (file, key prefix, required)
    ("plant.csv", "plant", True),
    ("autopilot.csv", "autopilot", True),
    ("autopilot_timing.csv", "timing", False),
    ("plant_timing.csv", "plant_timing", False),
)


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """A numeric CSV with a header row → ``{column: float array}`` (``nan`` fields allowed)."""
    path = Path(path)
    with path.open(encoding="ascii") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    if data.shape[0] == 0:
        data = np.zeros((0, len(header)))
    if data.shape[1] != len(header):
        raise ValueError(f"{path.name}: {data.shape[1]} columns, header names {len(header)}")
    return {name: data[:, i] for i, name in enumerate(header)}


def _last_segment(t_us: np.ndarray) -> slice:
    """Rows after the last time the clock went back (or repeated)."""
    back = np.flatnonzero(np.diff(t_us) <= 0)
    return slice(int(back[-1]) + 1 if back.size else 0, None)


def load_flight(directory: str | Path) -> dict[str, np.ndarray]:
    """Merge the flight logs in ``directory`` by ``t_us`` (inner join over the logs present)."""
    directory = Path(directory)
    tables: list[tuple[str, dict[str, np.ndarray]]] = []
    for name, prefix, required in SOURCES:
        path = directory / name
        if not path.exists():
            if required:
                raise FileNotFoundError(f"{path}: no such flight log")
            continue
        table = read_csv(path)
        if "t_us" not in table:
            raise ValueError(f"{path.name}: no t_us column")
        tables.append((prefix, table))
    return merge_tables(tables)


def merge_tables(tables: Sequence[tuple[str, dict[str, np.ndarray]]]) -> dict[str, np.ndarray]:
    """``[(prefix, table)]`` → one table keyed ``prefix.column``, inner-joined on ``t_us`` (of each table only the
    segment after its clock last went back)."""
    segments = []
    for prefix, table in tables:
        seg = _last_segment(table["t_us"])
        segments.append((prefix, {k: v[seg] for k, v in table.items()}))
    tables = segments
    common = tables[0][1]["t_us"]
    for _, table in tables[1:]:
        common = np.intersect1d(common, table["t_us"])
    out: dict[str, np.ndarray] = {"t_us": common.astype(np.int64), "t_s": common * 1e-6}
    for prefix, table in tables:
        idx = np.searchsorted(table["t_us"], common)
        for key, values in table.items():
            if key != "t_us":
                out[f"{prefix}.{key}"] = values[idx]
    return out


def columns(flight: dict[str, np.ndarray], prefix: str) -> list[str]:
    """The column names of one source in a merged flight (without the prefix)."""
    head = prefix + "."
    return [k[len(head):] for k in flight if k.startswith(head)]


CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")
_RPY = ("roll", "pitch", "yaw")

#: FlightRecord field ← the log columns it is made of (prefix "plant." or "autopilot.").
_RECORD_FIELDS: dict[str, tuple[str, ...]] = {
    "position_true": tuple(f"plant.truth_{c}_m" for c in "xyz"),
    "position_ref": tuple(f"autopilot.ref_{c}_m" for c in "xyz"),
    "position_est": tuple(f"autopilot.z1_{c}" for c in "xyz"),
    "position_meas": tuple(f"plant.meas_{c}_m" for c in "xyz"),
    "disturbance_est": tuple(f"autopilot.z3_{c}" for c in "xyz"),
    "thrust_n": ("autopilot.thrust_n",),
    "torque_nm": tuple(f"autopilot.torque_{c}_nm" for c in _RPY),
    "euler_true": tuple(f"plant.truth_{c}_rad" for c in _RPY),
    "euler_est": tuple(f"autopilot.z1_{c}" for c in _RPY),
    "euler_ref": ("autopilot.desired_roll_rad", "autopilot.desired_pitch_rad", "autopilot.ref_yaw_rad"),
    "gain_k1": tuple(f"autopilot.gain_k1_{c}" for c in CHANNELS),
    "sigma": tuple(f"autopilot.sigma_{c}" for c in CHANNELS),
    "motor_speeds_rad_s": tuple(f"autopilot.motor{i}_rad_s" for i in range(1, 5)),
    "wind_ned_mps": tuple(f"plant.wind_{c}_mps" for c in "ned"),
}
#: disturbance_true = the plant's mean acceleration over the tick − the observers' nominal input b̂u
_ACC_MEAN = tuple(f"plant.acc_mean_{c}_mps2" for c in "ned")
_NOMINAL = tuple(f"autopilot.nominal_input_{c}" for c in "xyz")


def record_columns(prefix: str) -> tuple[str, ...]:
    """The columns of the ``prefix`` log ("plant" or "autopilot") a FlightRecord is made of."""
    names = [n for cols in (*_RECORD_FIELDS.values(), _ACC_MEAN, _NOMINAL) for n in cols]
    head = prefix + "."
    return tuple(dict.fromkeys(n[len(head):] for n in names if n.startswith(head)))


def record_time_s(t_us: np.ndarray) -> np.ndarray:
    """A record's time axis from its ticks' HIL times (µs): seconds since the first tick."""
    t_s = np.asarray(t_us, dtype=float) * 1e-6
    return t_s - t_s[0]


def record_from_logs(flight: dict[str, np.ndarray]) -> FlightRecord:
    """Map the merged plant + autopilot columns onto a FlightRecord (row k: state at t_k)."""
    def stack(names: tuple[str, ...]) -> np.ndarray:
        return flight[names[0]] if len(names) == 1 else np.column_stack([flight[n] for n in names])

    fields = {name: stack(cols) for name, cols in _RECORD_FIELDS.items()}
    return FlightRecord(t_s=record_time_s(flight["t_us"]), disturbance_true=stack(_ACC_MEAN) - stack(_NOMINAL),
                        **fields)


def load_record(directory: str | Path) -> FlightRecord:
    """The FlightRecord of the flight logs in ``directory``."""
    return record_from_logs(load_flight(directory))


__all__ = ["load_flight", "load_record", "merge_tables", "record_columns", "record_from_logs", "record_time_s",
           "read_csv",
           "columns", "SOURCES"]
