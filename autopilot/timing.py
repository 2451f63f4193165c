"""Per-tick timing of the autopilot's control loop and the latency statistics over it.

The recorder keeps, per HIL tick, monotonic nanosecond stamps of: the HIL_SENSOR handed to the link
(``recv_ns``), the controller step done (``computed_ns``) and the HIL_ACTUATOR_CONTROLS handed to the
socket (``reply_ns``). The statistics functions are pure (arrays in, numbers out) and are shared by
``sitl latency``, which applies them to the plant's round trips and tick periods as well.

Definitions (used everywhere, tested in tests/test_latency_stats.py):

- percentiles are numpy's default (linear interpolation between order statistics);
- the *period error* of tick k ≥ 1 is ``|(t_k − t_{k−1}) − T|`` for the nominal period ``T``: the
  absolute deviation of each measured interval from the nominal one (a late tick followed by an
  on-time one gives two errors, as a jitter measure should).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sitl_common.logfile import Emit, LogFile

PERCENTILES = {"p50": 50.0, "p90": 90.0, "p99": 99.0}
TIMING_COLUMNS = ("t_us", "recv_ns", "computed_ns", "reply_ns", "compute_us", "reply_us")


def distribution(values_ms) -> dict[str, float]:
    """``{"p50","p90","p99","max","mean","n"}`` of a sample (NaNs ignored; all NaN/empty → NaN, n = 0)."""
    x = np.asarray(values_ms, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {**{k: float("nan") for k in PERCENTILES}, "max": float("nan"), "mean": float("nan"), "n": 0}
    out = {k: float(np.percentile(x, q)) for k, q in PERCENTILES.items()}
    out["max"] = float(x.max())
    out["mean"] = float(x.mean())
    out["n"] = int(x.size)
    return out


def period_errors(stamps, period) -> np.ndarray:
    """``|Δstamp − period|`` for consecutive stamps (same unit as ``period``); NaN stamps are skipped."""
    t = np.asarray(stamps, dtype=float).ravel()
    t = t[np.isfinite(t)]
    if t.size < 2:
        return np.zeros(0)
    return np.abs(np.diff(t) - period)


class TickTimer:
    """Records the three stamps of every tick (chunked numpy storage) and summarises them."""

    _CHUNK = 4096

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._chunks: list[np.ndarray] = []
        self._cur = np.empty((self._CHUNK, 4), dtype=np.int64)
        self._n = 0  # rows used in _cur
        self.ticks = 0

    def record(self, t_us: int, recv_ns: int, computed_ns: int, reply_ns: int) -> None:
        row = self._cur[self._n]
        row[0] = t_us
        row[1] = recv_ns
        row[2] = computed_ns
        row[3] = reply_ns
        self._n += 1
        self.ticks += 1
        if self._n == self._CHUNK:
            self._chunks.append(self._cur)
            self._cur = np.empty((self._CHUNK, 4), dtype=np.int64)
            self._n = 0

    def table(self) -> np.ndarray:
        """All rows so far, shape ``(ticks, 4)``: t_us, recv_ns, computed_ns, reply_ns."""
        return np.concatenate([*self._chunks, self._cur[: self._n]]) if self.ticks else np.zeros((0, 4), np.int64)

    def recent(self, n: int) -> np.ndarray:
        """The last ``n`` rows (or fewer), cheap enough for a 1 Hz telemetry summary."""
        if n <= self._n or not self._chunks:
            return self._cur[max(0, self._n - n): self._n].copy()
        return self.table()[-n:]

    def summary(self, rows: np.ndarray | None = None) -> dict:
        """Compute time, receive→reply time and receive-period error (ms) over ``rows`` (default: all)."""
        rows = self.table() if rows is None else rows
        recv, computed, reply = (rows[:, i].astype(float) for i in (1, 2, 3))
        return {
            "ticks": int(rows.shape[0]),
            "compute_ms": distribution((computed - recv) * 1e-6),
            "turnaround_ms": distribution((reply - recv) * 1e-6),
            "period_error_ms": distribution(period_errors(recv * 1e-6, self.period_s * 1e3)),
        }

    def write_csv(self, path: str | Path, emit: Emit | None = None) -> None:
        """``autopilot_timing.csv``; a write error gives one warning line (through ``emit``), never raises."""
        fh = LogFile(path, emit=emit)
        fh.write(",".join(TIMING_COLUMNS) + "\n")
        for t_us, recv, computed, reply in self.table().tolist():
            if not fh.write(f"{t_us},{recv},{computed},{reply},{(computed - recv) / 1e3:.3f},"
                            f"{(reply - recv) / 1e3:.3f}\n"):
                break
        fh.close()


__all__ = ["PERCENTILES", "TIMING_COLUMNS", "distribution", "period_errors", "TickTimer"]
