"""Table 1 metrics computed from a flight record (pure functions of arrays).

Per axis x, y, z: MSE, RMSE, IAE, ISE, ITAE of three errors —
position (truth − reference), disturbance estimation (true total disturbance − FxtESO/NESO
ẑ3, m/s²) and position estimation (truth − ẑ1) — plus the control norms ‖T‖ and ‖τ‖, the
2-norms over the samples (Section 5, Table 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

AXES = ("x", "y", "z")
METRIC_NAMES = ("mse", "rmse", "iae", "ise", "itae")


@dataclass
class FlightRecord:
    """A flight as arrays sampled once per control tick (N samples, NED, SI units).

    Row k holds the state at t_k, the command computed from it, and the true mean acceleration
    over [t_k, t_k+1] — so ``disturbance_true = mean_acc − nominal_input`` is the total disturbance
    the observer is asked to estimate (docs/decisions.md).
    """

    t_s: np.ndarray
    position_true: np.ndarray  # (N, 3)
    position_ref: np.ndarray  # (N, 3)
    position_est: np.ndarray  # (N, 3) observer ẑ1
    position_meas: np.ndarray  # (N, 3)
    disturbance_true: np.ndarray  # (N, 3) m/s²
    disturbance_est: np.ndarray  # (N, 3) ẑ3, m/s²
    thrust_n: np.ndarray  # (N,)
    torque_nm: np.ndarray  # (N, 3)
    euler_true: np.ndarray  # (N, 3)
    euler_est: np.ndarray  # (N, 3)
    euler_ref: np.ndarray  # (N, 3) desired roll, pitch (position loop) and reference yaw
    gain_k1: np.ndarray  # (N, 6)
    sigma: np.ndarray  # (N, 6)
    motor_speeds_rad_s: np.ndarray  # (N, 4)
    wind_ned_mps: np.ndarray  # (N, 3)
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_s)

    def as_columns(self) -> dict[str, np.ndarray]:
        """Flat column dict (``position_true_x`` …) for a columnar log."""
        cols: dict[str, np.ndarray] = {}
        for f in fields(self):
            if f.name == "extra":
                continue
            arr = np.asarray(getattr(self, f.name))
            if arr.ndim == 1:
                cols[f.name] = arr
            else:
                suffixes = _suffixes(f.name, arr.shape[1])
                for j, s in enumerate(suffixes):
                    cols[f"{f.name}_{s}"] = arr[:, j]
        for k, v in self.extra.items():
            cols[k] = np.asarray(v)
        return cols

    @classmethod
    def from_columns(cls, cols: dict[str, np.ndarray]) -> "FlightRecord":
        kwargs = {}
        known = set()
        for f in fields(cls):
            if f.name == "extra":
                continue
            if f.name in cols:
                kwargs[f.name] = np.asarray(cols[f.name])
                known.add(f.name)
                continue
            width = {"gain_k1": 6, "sigma": 6, "motor_speeds_rad_s": 4}.get(f.name, 3)
            names = [f"{f.name}_{s}" for s in _suffixes(f.name, width)]
            kwargs[f.name] = np.column_stack([np.asarray(cols[n]) for n in names])
            known.update(names)
        kwargs["extra"] = {k: np.asarray(v) for k, v in cols.items() if k not in known}
        return cls(**kwargs)


def _suffixes(name: str, width: int) -> tuple[str, ...]:
    if width == 6:
        return ("x", "y", "z", "roll", "pitch", "yaw")
    if width == 4:
        return ("1", "2", "3", "4")
    if name.startswith(("euler", "torque")):
        return ("roll", "pitch", "yaw")
    return AXES


def error_metrics(t_s: np.ndarray, error: np.ndarray) -> dict[str, float]:
    """MSE, RMSE, IAE, ISE, ITAE of one error signal sampled at t_s (rectangle rule, dt from t)."""
    t = np.asarray(t_s, dtype=float)
    e = np.asarray(error, dtype=float)
    if len(t) < 2:
        raise ValueError("need at least two samples")
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
    mse = float(np.mean(e**2))
    return {
        "mse": mse,
        "rmse": float(np.sqrt(mse)),
        "iae": float(np.sum(np.abs(e) * dt)),
        "ise": float(np.sum(e**2 * dt)),
        "itae": float(np.sum((t - t[0]) * np.abs(e) * dt)),
    }


def per_axis(t_s: np.ndarray, error: np.ndarray) -> dict[str, dict[str, float]]:
    return {axis: error_metrics(t_s, error[:, i]) for i, axis in enumerate(AXES)}


def flight_metrics(rec: FlightRecord) -> dict:
    """The metrics.json body (without run identity fields)."""
    return {
        "position": per_axis(rec.t_s, rec.position_true - rec.position_ref),
        "disturbance_estimation": per_axis(rec.t_s, rec.disturbance_true - rec.disturbance_est),
        "position_estimation": per_axis(rec.t_s, rec.position_true - rec.position_est),
        "control_norms": {
            "thrust": float(np.linalg.norm(rec.thrust_n)),
            "torque": float(np.linalg.norm(rec.torque_nm)),
        },
    }


#: A flight has diverged when a sample is not finite, the vehicle tilts past 90° or the position error exceeds this.
DIVERGED_POSITION_ERROR_M = 10.0
#: A flight has crashed when it is back on the ground (z ≥ 0, NED) after having climbed above this height.
CRASH_CLIMB_HEIGHT_M = 0.5


def tilt_rad(euler_rad: np.ndarray) -> np.ndarray:
    """Angle between the body z axis and the vertical, arccos(cos φ cos θ), per row of (roll, pitch, yaw)."""
    e = np.asarray(euler_rad, dtype=float)
    return np.arccos(np.clip(np.cos(e[:, 0]) * np.cos(e[:, 1]), -1.0, 1.0))


#: The FlightRecord fields :func:`flight_metrics` and :func:`flight_outcome` read (besides ``t_s`` and
#: ``position_ref``): what a record kept only for metrics must hold.
METRIC_FIELDS = ("position_true", "position_est", "disturbance_true", "disturbance_est", "thrust_n", "torque_nm",
                 "euler_true")


def flight_outcome(rec: FlightRecord) -> dict:
    """Max tilt and the crashed / diverged flags of one flight (thresholds above)."""
    finite = all(np.all(np.isfinite(a)) for a in (rec.position_true, rec.euler_true, rec.thrust_n, rec.torque_nm))
    tilt = tilt_rad(rec.euler_true)
    error = np.linalg.norm(rec.position_true - rec.position_ref, axis=1)
    z = rec.position_true[:, 2]
    climbed = np.flatnonzero(z < -CRASH_CLIMB_HEIGHT_M)
    crashed = bool(climbed.size and np.any(z[climbed[0]:] >= -1e-9))
    max_tilt = float(np.nanmax(tilt)) if len(tilt) else 0.0
    diverged = not finite or max_tilt >= np.pi / 2 or bool(np.nanmax(error) > DIVERGED_POSITION_ERROR_M)
    return {"max_tilt_rad": max_tilt, "crashed": crashed, "diverged": diverged}


def summarize(runs: list[dict]) -> dict:
    """Mean and sample standard deviation of every numeric leaf over several metrics dicts."""

    def walk(values: list):
        first = values[0]
        if isinstance(first, dict):
            return {k: walk([v[k] for v in values]) for k in first}
        arr = np.asarray(values, dtype=float)
        return {"mean": float(arr.mean()), "sd": float(arr.std(ddof=1)) if len(arr) > 1 else 0.0}

    keys = ("position", "disturbance_estimation", "position_estimation", "control_norms")
    return {k: walk([r[k] for r in runs]) for k in keys}


def _table(rows: dict[str, tuple[float, float, float, float, float]]) -> dict[str, dict[str, float]]:
    return {axis: dict(zip(METRIC_NAMES, values)) for axis, values in rows.items()}


#: Table 1 of the paper, every value it prints: per controller, the MSE, RMSE, IAE, ISE, ITAE per axis of the
#: position error (m), the disturbance-estimation error (m/s²) and the position-estimation error (m) — the
#: last two only for the observer-based controllers — and the control norms (‖T‖, ‖τ‖). ``position_rmse`` and
#: ``control_norms`` are the tuples earlier reports used.
PAPER_TABLE1 = {
    "fxteso-asmc": {
        "position": _table({"x": (0.0075, 0.0866, 4.1990, 0.4472, 104.3), "y": (0.0111, 0.1054, 3.5910, 0.6640, 77.02),
                            "z": (0.0465, 0.2156, 3.1020, 2.7910, 34.13)}),
        "disturbance_estimation": _table({"x": (0.0469, 0.2166, 9.9390, 2.8160, 302.7),
                                          "y": (0.0875, 0.2958, 13.51, 5.25, 377.2),
                                          "z": (0.4698, 0.6854, 29.25, 28.19, 729.3)}),
        "position_estimation": _table({"x": (1.41e-6, 1.19e-3, 0.0569, 8.50e-5, 1.7110),
                                       "y": (1.43e-6, 1.19e-3, 0.0572, 8.62e-5, 1.7180),
                                       "z": (5.43e-6, 2.33e-3, 0.0655, 3.26e-4, 1.799)}),
        "control_norms": (1717.70, 395.9815),
    },
    "neso-asmc": {
        "position": _table({"x": (0.0566, 0.2379, 6.0870, 3.3990, 114.7), "y": (0.2925, 0.5408, 11.65, 17.55, 117.30),
                            "z": (0.1499, 0.3872, 6.0870, 8.9940, 39.97)}),
        "disturbance_estimation": _table({"x": (0.0586, 0.2421, 11.00, 3.5190, 305.2),
                                          "y": (0.1059, 0.3254, 14.34, 6.3550, 364.6),
                                          "z": (1.0988, 1.0482, 33.37, 65.94, 699.5)}),
        "position_estimation": _table({"x": (1.38e-6, 1.17e-3, 0.0562, 8.30e-5, 1.6484),
                                       "y": (1.40e-6, 1.18e-3, 0.0565, 8.43e-5, 1.69),
                                       "z": (6.95e-6, 2.63e-3, 0.0697, 4.17e-4, 1.768)}),
        "control_norms": (1721.80, 1041.7),
    },
    "asmc-nodc": {  # "FxtESO-ASMC w/o DC"
        "position": _table({"x": (0.0413, 0.2032, 9.186, 2.481, 234.9), "y": (0.0536, 0.2315, 8.7970, 3.214, 153.8),
                            "z": (0.0917, 0.3028, 8.0420, 5.50, 77.95)}),
        "control_norms": (1716.80, 785.2556),
    },
}
for _row in PAPER_TABLE1.values():
    _row["position_rmse"] = tuple(_row["position"][a]["rmse"] for a in AXES)
