"""The plant's logs (the I/O edge; docs/hil-contract.md §Logs).

- ``plant.csv``: one row per control tick, columns :data:`PLANT_COLUMNS` — truth at the tick's start
  ``t_us``, the mean acceleration over the tick that starts there, the command flown over it and the noisy
  measurements sent at ``t_us``. Numbers only (``nan`` where absent), so ``numpy.genfromtxt(...,
  names=True, delimiter=",")`` or ``pandas.read_csv`` read it directly.
- ``plant_timing.csv``: one row per tick, columns :data:`TIMING_COLUMNS` (monotonic ns since the run's start).
- ``plant.tlog``: every MAVLink frame the plant sent or accepted (``sitl_common.mavlink_wire.TlogWriter``,
  pymavlink's ``mavlogfile`` format), readable by ``mavlogdump.py``.
- ``plant_summary.json``: :func:`timing_summary` plus the bad-input counters.

The tick loop only stores a row's ingredients (references to the tick's truth and measurement objects,
raw clock stamps); :meth:`CsvLog.idle` turns them into numbers and text while the autopilot computes, and
writes every ``flush_rows`` rows and on close, so logging stays off the sensor→actuator path. The writers
are :mod:`sitl_common.logfile`'s (the autopilot's too): a write error disables that log with one warning
line and the flight goes on.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, NamedTuple, Sequence

import numpy as np

from sitl_common.logfile import CsvLog, Emit, write_json
from sitl_common.logtable import Group, LogLayout

_XYZ = ("x", "y", "z")
_NED = ("n", "e", "d")

class PlantTick(NamedTuple):
    """The ingredients of one ``plant.csv`` row (the tick loop stores them; the row is made later)."""

    t_us: int
    truth: Any  # at the tick's start
    stepped: Any  # the truth after the step over the tick
    command: Sequence[float]  # motor speeds flown over the tick, rad/s
    armed: bool
    held: bool
    measurement: Any  # sent at the tick's start


#: ``plant.csv``, one row per :class:`PlantTick`.
#: The truth and the measurement are those at the tick's start ``t_us``; ``acc_mean`` is (v(t+dt) − v(t))/dt over
#: the tick that starts there; ``held`` = 1: no reply in time, the previous command was flown (real time).
PLANT_LOG = LogLayout([
    Group(("t_us",), path="t_us"),
    Group(tuple(f"truth_{a}_m" for a in _XYZ), path="truth.position_ned_m"),  # NED position
    Group(tuple(f"truth_v{a}_mps" for a in _NED), path="truth.velocity_ned_mps"),  # NED velocity
    Group(("truth_roll_rad", "truth_pitch_rad", "truth_yaw_rad"), path="truth.euler_rad"),  # ZYX Euler
    Group(("truth_p_rad_s", "truth_q_rad_s", "truth_r_rad_s"), path="truth.omega_body_rad_s"),  # FRD body rates
    Group(("truth_qw", "truth_qx", "truth_qy", "truth_qz"), path="truth.quaternion"),  # body->NED quaternion
    Group(tuple(f"wind_{a}_mps" for a in _NED), path="truth.wind_ned_mps"),
    Group(tuple(f"drag_{a}_n" for a in _NED), path="truth.drag_force_ned_n"),
    Group(tuple(f"motor{i}_rad_s" for i in range(1, 5)), path="truth.motor_speeds_rad_s"),  # eq 13 numbering
    Group(("truth_on_ground",), lambda r: (float(bool(r.truth.on_ground)),)),
    Group(tuple(f"acc_mean_{a}_mps2" for a in _NED), path="stepped.mean_acceleration_ned_mps2"),
    Group(tuple(f"cmd{i}_rad_s" for i in range(1, 5)), lambda r: tuple(r.command), "command"),  # flown over the tick
    Group(("armed", "held"), lambda r: (int(r.armed), int(r.held))),
    Group(tuple(f"meas_{a}_m" for a in _XYZ), path="measurement.position_ned_m"),
    Group(("meas_roll_rad", "meas_pitch_rad", "meas_yaw_rad"), path="measurement.euler_rad"),
    Group(tuple(f"meas_gyro_{a}_rad_s" for a in _XYZ), path="measurement.gyro_rad_s"),
    Group(tuple(f"meas_acc_{a}_mps2" for a in _XYZ), path="measurement.accel_mps2"),  # specific force, FRD
    Group(tuple(f"meas_mag_{a}_gauss" for a in _XYZ), path="measurement.mag_gauss"),
    Group(("meas_pressure_hpa", "meas_pressure_alt_m", "meas_temperature_c"),
          lambda r: (float(r.measurement.pressure_hpa), float(r.measurement.pressure_altitude_m),
                     float(r.measurement.temperature_c))),
    Group(("gps_new", "gps_lat_deg", "gps_lon_deg", "gps_alt_m"),
          lambda r: (float(bool(r.measurement.gps_new_fix)), float(r.measurement.gps_lat_deg),
                     float(r.measurement.gps_lon_deg), float(r.measurement.gps_alt_m))),
    Group(tuple(f"gps_v{a}_mps" for a in _NED), path="measurement.gps_velocity_ned_mps"),
], n_int=1)
PLANT_COLUMNS = PLANT_LOG.columns

TIMING_COLUMNS: tuple[str, ...] = (
    "tick", "t_us",
    "send_ns",  # HIL_SENSOR handed to the socket: just before its sendto (first send of the tick)
    "reply_ns",  # matching HIL_ACTUATOR_CONTROLS received (nan: none in time)
    "rtt_us",  # reply_ns - send_ns
    "deadline_ns",  # real time: the tick's absolute deadline (nan in lockstep)
    "late_us",  # real time: send_ns - deadline_ns
    "deadline_miss", "resends",
    "step_us",  # plant compute per tick: physics step + sensors + encoding of the next tick
)

class PlantFlightLog(CsvLog):
    """plant.csv; :meth:`record` takes the truth and measurement at the tick's start and the step's result
    (objects the plant does not change afterwards: they are read when the row is formatted)."""

    def __init__(self, path: str | Path, flush_rows: int = 1000, emit: Emit | None = None):
        super().__init__(path, PLANT_COLUMNS, flush_rows, emit=emit)

    def record(self, t_us: int, truth_at_t: Any, stepped: Any, cmd_rad_s: Sequence[float], armed: bool,
               held: bool, meas_at_t: Any) -> None:
        self.append(PlantTick(t_us, truth_at_t, stepped, cmd_rad_s, armed, held, meas_at_t))

    def _row(self, item: PlantTick) -> tuple:
        return PLANT_LOG.row(item)


class PlantTimingLog(CsvLog):
    """plant_timing.csv (:data:`TIMING_COLUMNS`); :meth:`record` takes the raw stamps of one tick."""

    def __init__(self, path: str | Path, flush_rows: int = 1000, emit: Emit | None = None):
        super().__init__(path, TIMING_COLUMNS, flush_rows, emit=emit)

    def record(self, tick: int, t_us: int, send_ns: int, reply_ns: float, deadline_ns: float, missed: bool,
               resends: int, step_ns: int) -> None:
        """Stamps in ns since the run's first tick (``reply_ns``/``deadline_ns`` NaN when absent)."""
        self.append((tick, t_us, send_ns, reply_ns, deadline_ns, missed, resends, step_ns))

    def _row(self, item: tuple) -> list[float | int]:
        tick, t_us, send_ns, reply_ns, deadline_ns, missed, resends, step_ns = item
        return [tick, t_us, send_ns, reply_ns, (reply_ns - send_ns) * 1e-3, deadline_ns,
                (send_ns - deadline_ns) * 1e-3, int(missed), resends, step_ns * 1e-3]


def _percentiles(values: Iterable[float]) -> dict[str, float] | None:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if a.size == 0:
        return None
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    return {"p50": float(p50), "p90": float(p90), "p99": float(p99), "max": float(a.max()),
            "mean": float(a.mean())}


def timing_summary(send_ns: Sequence[float], reply_ns: Sequence[float], misses: int, period_ns: float,
                   realtime: bool) -> dict[str, Any]:
    """Round trip (sensor sent → matching reply) and, in real time, tick-period error statistics (ms).

    period error = |Δsend − period| between consecutive ticks (period already divided by the speed factor).
    """
    send = np.asarray(send_ns, dtype=float)
    reply = np.asarray(reply_ns, dtype=float)
    out: dict[str, Any] = {"ticks": int(send.size), "deadline_misses": int(misses),
                           "rtt_ms": _percentiles(((reply - send) * 1e-6).tolist())}
    if realtime and send.size > 1:
        out["period_error_ms"] = _percentiles((np.abs(np.diff(send) - period_ns) * 1e-6).tolist())
    else:
        out["period_error_ms"] = None
    return out


__all__ = ["PLANT_COLUMNS", "PLANT_LOG", "PlantTick", "TIMING_COLUMNS", "CsvLog", "PlantFlightLog", "PlantTimingLog",
           "timing_summary", "write_json"]
