"""The batch engine: N paper flights in one pass, plant and controller vectorised over flights (docs/batch-engine.md).

``fly_batch`` pairs :class:`sitl_plant.batch.BatchPlant` with :class:`autopilot.control.batch.BatchController`
the way :func:`gcs_tools.inprocess.fly_inprocess` pairs the scalar ones, tick by tick: sample the sensors at t_k
-> controller -> plant integrates [t_k, t_k+1] with the motor speeds held. Each flight keeps its own
configuration and random streams, and its record holds the floats the scalar engine's would (tests compare them
bit for bit), so :func:`gcs_tools.metrics.flight_metrics` serves both engines.

Flights that stop -- diverged (a non-finite state in the plant or the controller, or a non-finite measurement,
which the scalar controller refuses with an error) or crashed (a :class:`CrashRule`) -- are frozen: dropped from
the batch at that tick, their record rows after it NaN, their ``status`` saying why and when; the others fly on
unaffected.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from autopilot.config import AutopilotConfig
from autopilot.control.batch import BatchController
from autopilot.guidance.trajectory import PaperTrajectory
from gcs_tools.flightlogs import record_time_s
from gcs_tools.metrics import METRIC_FIELDS, FlightRecord
from sitl_plant.batch import BatchPlant
from sitl_plant.config import PlantConfig

#: Record fields and widths (1: a (T,) column) of ``record="full"`` (everything the scalar engine records) and
#: ``record="metrics"`` (what :func:`flight_metrics` reads, besides the shared ``t_s`` and ``position_ref``).
FULL_FIELDS = {"position_true": 3, "position_est": 3, "position_meas": 3, "disturbance_true": 3,
               "disturbance_est": 3, "thrust_n": 1, "torque_nm": 3, "euler_true": 3, "euler_est": 3, "euler_ref": 3,
               "gain_k1": 6, "sigma": 6, "motor_speeds_rad_s": 4, "wind_ned_mps": 3}
METRICS_FIELDS = METRIC_FIELDS


@dataclass(frozen=True)
class CrashRule:
    """When a flight counts as crashed and stops (None: that rule is off; both off by default, as the scalar
    engine, which flies on whatever happens)."""

    max_tilt_rad: float | None = None  # tilt (angle of the body z axis from the vertical) beyond this
    max_touchdown_speed_mps: float | None = None  # reaching the ground faster than this


@dataclass(frozen=True)
class FlightStatus:
    """How a batch flight ended. ``outcome``: ``"ok"`` (flew the whole duration), ``"diverged"`` (a non-finite
    state) or ``"crashed"`` (a :class:`CrashRule`). The record holds data for t < ``t_end_s`` (rows after it are
    NaN, so the metrics of a stopped flight are NaN)."""

    outcome: Literal["ok", "diverged", "crashed"]
    reason: str  # "" when ok
    t_end_s: float
    max_tilt_rad: float  # largest tilt flown (up to t_end_s)
    wall_time_s: float  # this flight's share of its batch's wall time


class BatchFlightRecord(FlightRecord):
    """A :class:`FlightRecord` with the batch outcome in ``status`` (an attribute, not a dataclass field, so it
    is no column of :meth:`as_columns`). ``t_s`` and ``position_ref`` are shared by the flights of a trajectory
    and read-only."""

    status: FlightStatus


def fly_batch(plant_configs: Sequence[PlantConfig], autopilot_configs: Sequence[AutopilotConfig],
              duration_s: float = 60.0, trajectories: Sequence[PaperTrajectory] | None = None, *,
              crash: CrashRule = CrashRule(), record: Literal["full", "metrics"] = "full") -> list[BatchFlightRecord]:
    """Fly flight i with ``plant_configs[i]``, ``autopilot_configs[i]`` and ``trajectories[i]`` (default: eq 78)
    for ``duration_s``; return one record per flight, in order, each with its ``status``.

    Flights are grouped by controller and rates, each group flown as one batch. ``record="metrics"`` keeps only
    the arrays :func:`~gcs_tools.metrics.flight_metrics` reads (the others are empty (0, k) arrays): 0.8 MB per
    60 s flight instead of 2.4 MB.
    """
    n_flights = len(plant_configs)
    if len(autopilot_configs) != n_flights:
        raise ValueError(f"autopilot_configs: need one per plant config ({n_flights}), got {len(autopilot_configs)}")
    if trajectories is None:
        trajectories = [PaperTrajectory()] * n_flights
    elif len(trajectories) != n_flights:
        raise ValueError(f"trajectories: need one per plant config ({n_flights}), got {len(trajectories)}")
    if not (duration_s > 0.0 and math.isfinite(duration_s)):
        raise ValueError(f"duration_s: must be a finite number > 0 (got {duration_s!r})")
    if record not in ("full", "metrics"):
        raise ValueError(f"record: must be 'full' or 'metrics' (got {record!r})")
    groups: dict[tuple, list[int]] = {}
    for i, (pc, ac) in enumerate(zip(plant_configs, autopilot_configs)):
        rate_hz = pc.sim.control_rate_hz
        if abs(rate_hz - ac.controller.rate_hz) > 1e-9:
            raise ValueError(f"flight {i}: controller.rate_hz ({ac.controller.rate_hz:g}) must equal the plant's "
                             f"sim.control_rate_hz ({rate_hz:g})")
        groups.setdefault((ac.controller.name, rate_hz, pc.sim.plant_rate_hz), []).append(i)
    out: list[BatchFlightRecord | None] = [None] * n_flights
    for members in groups.values():
        records = _fly_group([plant_configs[i] for i in members], [autopilot_configs[i] for i in members],
                             duration_s, [trajectories[i] for i in members], crash, record)
        for i, rec in zip(members, records):
            out[i] = rec
    return out  # type: ignore[return-value]


def _reference_tables(trajectories: Sequence, n: int, dt: float):
    """Per distinct trajectory, its samples at t_k = k dt by its own ``sample`` (as the scalar engine):
    (index of each flight's trajectory, dict of arrays (n_traj, n, ...))."""
    seen: dict = {}
    distinct: list = []
    index = []
    for traj in trajectories:
        try:
            hash(traj)
            key = ("value", traj)
        except TypeError:  # unhashable: by identity
            key = ("id", id(traj))
        if key not in seen:
            seen[key] = len(distinct)
            distinct.append(traj)
        index.append(seen[key])
    tables = {"position": np.empty((len(distinct), n, 3)), "velocity": np.empty((len(distinct), n, 3)),
              "acceleration": np.empty((len(distinct), n, 3)), "yaw": np.empty((len(distinct), n, 3))}
    for j, traj in enumerate(distinct):
        for k in range(n):
            ref = traj.sample(k * dt)
            tables["position"][j, k] = ref.position_ned_m
            tables["velocity"][j, k] = ref.velocity_ned_mps
            tables["acceleration"][j, k] = ref.acceleration_ned_mps2
            tables["yaw"][j, k] = (ref.yaw_rad, ref.yaw_rate_rad_s, ref.yaw_acc_rad_s2)
    for table in tables.values():
        table.flags.writeable = False
    return np.array(index), tables


def _fly_group(plant_configs, autopilot_configs, duration_s, trajectories, crash: CrashRule, record: str):
    wall0 = time.perf_counter()
    plant = BatchPlant(plant_configs)
    controller = BatchController(autopilot_configs)
    n_lanes = len(plant_configs)
    dt = 1.0 / plant_configs[0].sim.control_rate_hz
    n = int(round(duration_s * plant_configs[0].sim.control_rate_hz))
    traj_index, refs = _reference_tables(trajectories, n, dt)
    shared_ref = len(refs["position"]) == 1
    fields = FULL_FIELDS if record == "full" else {f: FULL_FIELDS[f] for f in METRICS_FIELDS}
    rec = _Recorder(fields, n_lanes, n)

    flight = np.arange(n_lanes)  # lane -> flight number (lanes shrink when flights stop)
    status: dict[int, tuple[str, str, float]] = {}
    min_tilt_cos = np.ones(n_lanes)  # per flight: smallest cos(tilt) flown
    tilt_limit = None if crash.max_tilt_rad is None else math.cos(crash.max_tilt_rad)

    with np.errstate(all="ignore"):  # a diverging lane may overflow; it is frozen below, the others unaffected
        for k in range(n):
            truth = plant.truth
            meas_pos, meas_euler = plant.measure()
            if shared_ref:
                rp, rv, ra, yaw_ref = (refs["position"][0, k], refs["velocity"][0, k], refs["acceleration"][0, k],
                                       refs["yaw"][0, k])
            else:
                j = traj_index[flight]
                rp, rv, ra = (refs["position"][j, k].T, refs["velocity"][j, k].T, refs["acceleration"][j, k].T)
                yaw_ref = refs["yaw"][j, k].T
            cmd = controller.update(meas_pos, meas_euler, rp, rv, ra, yaw_ref)
            after = plant.step(cmd.motor_speeds_rad_s)

            rec.write(k, {
                "position_true": truth.position_ned_m, "position_est": cmd.z1[:3], "position_meas": meas_pos,
                "disturbance_true": [a - b for a, b in zip(after.mean_acceleration_ned_mps2, cmd.nominal_input[:3])],
                "disturbance_est": cmd.z3[:3], "thrust_n": cmd.thrust_n, "torque_nm": cmd.torque_nm,
                "euler_true": truth.euler_rad, "euler_est": cmd.z1[3:],
                "euler_ref": (cmd.desired_roll_rad, cmd.desired_pitch_rad, np.broadcast_to(yaw_ref[0], flight.shape)),
                "gain_k1": cmd.gain_k1, "sigma": cmd.sigma, "motor_speeds_rad_s": cmd.motor_speeds_rad_s,
                "wind_ned_mps": truth.wind_ned_mps})

            if rec.full():
                rec.flush(flight)
            _, qx, qy, _ = after.quaternion
            tilt_cos = 1.0 - 2.0 * (qx * qx + qy * qy)
            min_tilt_cos[flight] = np.minimum(min_tilt_cos[flight], tilt_cos)
            diverged = ~np.isfinite(_checksum(plant, controller) + sum(meas_pos) + sum(meas_euler))
            stop = diverged.copy()
            if tilt_limit is not None:
                stop_tilt = ~stop & (tilt_cos < tilt_limit)
                stop |= stop_tilt
            if crash.max_touchdown_speed_mps is not None:
                stop_hard = ~stop & (after.touchdown_speed_mps > crash.max_touchdown_speed_mps)
                stop |= stop_hard
            if stop.any():
                t_end = (k + 1) * dt
                for lane in np.flatnonzero(stop).tolist():
                    if diverged[lane]:
                        status[int(flight[lane])] = ("diverged", "non-finite state or measurement", t_end)
                    elif tilt_limit is not None and tilt_cos[lane] < tilt_limit:
                        tilt = math.degrees(math.acos(max(-1.0, float(tilt_cos[lane]))))
                        status[int(flight[lane])] = ("crashed", f"tilt {tilt:.1f} deg > "
                                                     f"{math.degrees(crash.max_tilt_rad):.1f} deg", t_end)
                    else:
                        status[int(flight[lane])] = ("crashed", f"touchdown at {after.touchdown_speed_mps[lane]:.2f} "
                                                     f"m/s > {crash.max_touchdown_speed_mps:g} m/s", t_end)
                keep = np.flatnonzero(~stop)
                rec.flush(flight)
                flight = flight[keep]
                if keep.size == 0:
                    break
                plant.keep(keep)
                controller.keep(keep)

    rec.flush(flight)
    for i, (_, _, t_end) in status.items():  # rows after a flight stopped: NaN
        rec.blank(i, int(round(t_end / dt)))
    wall_share = (time.perf_counter() - wall0) / n_lanes
    t_s = record_time_s(np.rint(np.arange(n) * 1e6 / plant_configs[0].sim.control_rate_hz))  # as the logs give it
    t_s.flags.writeable = False
    empty = {f: np.empty((0, w)) if w > 1 else np.empty(0) for f, w in FULL_FIELDS.items() if f not in rec.arrays}
    out = []
    for i in range(n_lanes):
        r = BatchFlightRecord(t_s=t_s, position_ref=refs["position"][traj_index[i]],
                              **{f: a[i] for f, a in rec.arrays.items()}, **empty)
        outcome, reason, t_end = status.get(i, ("ok", "", n * dt))
        r.status = FlightStatus(outcome, reason, t_end, math.acos(max(-1.0, min(1.0, float(min_tilt_cos[i])))),
                                wall_share)
        out.append(r)
    return out


def _checksum(plant: BatchPlant, controller: BatchController) -> np.ndarray:
    """Per lane, a sum of every state the flight carries: non-finite exactly when one of them is."""
    s = plant.state
    total = (sum(s.position_ned_m) + sum(s.velocity_ned_mps) + sum(s.quaternion) + sum(s.omega_body_rad_s)
             + sum(plant.wind.last_wind))
    obs, laws = controller.observers, controller.laws
    return (total + obs.z1.sum(axis=0) + obs.z2.sum(axis=0) + obs.z3.sum(axis=0) + laws.gain.sum(axis=0)
            + laws.integral.sum(axis=0) + controller.filters.r.sum(axis=0) + controller.filters.r_dot.sum(axis=0))


class _Recorder:
    """The record arrays, one contiguous (T,) or (T, k) array per flight and field as in the scalar engine,
    written through a small per-tick buffer (lanes last) that is flushed every ``_BLOCK`` ticks.

    (Per flight rather than one (N, T, k) block: below numpy's 4 MB threshold for transparent huge pages, whose
    compaction on a busy machine made the first touch of a 768 MB block take seconds.)
    """

    _BLOCK = 64

    def __init__(self, fields: dict[str, int], n_lanes: int, n_ticks: int):
        self.arrays = {f: [np.empty((n_ticks,) if w == 1 else (n_ticks, w)) for _ in range(n_lanes)]
                       for f, w in fields.items()}
        self._width = fields
        self._buffers: dict[str, np.ndarray] = {}
        self._start = 0  # tick of the buffer's first row
        self._rows = 0

    def write(self, k: int, values: dict) -> None:
        """Row k of every recorded field for the flying lanes (rows of (N,) arrays or (w, N) arrays)."""
        if self._rows == 0:
            self._start = k
            lanes = np.shape(values["thrust_n"])[-1]
            self._buffers = {f: np.empty((self._BLOCK, w, lanes)) for f, w in self._width.items()}
        for name, buf in self._buffers.items():
            value = values[name]
            if self._width[name] == 1:
                buf[self._rows, 0] = value
            else:
                for j, row in enumerate(value):
                    buf[self._rows, j] = row
        self._rows += 1

    def full(self) -> bool:
        return self._rows == self._BLOCK

    def flush(self, flights: np.ndarray) -> None:
        """Move the buffered rows of the lanes (flying ``flights``, flight numbers) into the flights' arrays."""
        if self._rows == 0:
            return
        k0, k1 = self._start, self._start + self._rows
        for name, buf in self._buffers.items():
            block = buf[:self._rows].transpose(2, 0, 1)  # (lanes, ticks, w)
            if self._width[name] == 1:
                block = block[:, :, 0]
            arrays = self.arrays[name]
            for lane, flight in enumerate(flights.tolist()):
                arrays[flight][k0:k1] = block[lane]
        self._rows = 0

    def blank(self, flight: int, from_tick: int) -> None:
        """NaN from ``from_tick`` on for one flight (it stopped there)."""
        for arrays in self.arrays.values():
            arrays[flight][from_tick:] = np.nan


__all__ = ["fly_batch", "CrashRule", "FlightStatus", "BatchFlightRecord", "FULL_FIELDS", "METRICS_FIELDS"]
