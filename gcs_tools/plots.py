"""The figures of a flight for a control engineer: the paper's Figures 3 and 5–9, and what they leave out.

Input: one or several :class:`~gcs_tools.metrics.FlightRecord` (``{label: record}``; several labels overlay
controllers flown on the same seed) and a :class:`PlotMeta` (seed and notes for the titles).

===================== ================ ==============================================================
file                  paper            draws
===================== ================ ==============================================================
top_view.png          Fig. 5a, 8a      north–east path vs reference, start/end marked, legend beside it
trajectory_3d.png     —                3-D path (east, north, altitude) vs reference
position_tracking.png Fig. 5b–d, 8b–d, x, y, altitude vs reference; the tracking error in cm with its RMSE;
                      Table 1          the error zoomed to a 4 s steady-state window
attitude.png          Fig. 6a–b, 8e–f, roll, pitch, yaw (unwrapped on every trace) vs desired, degrees; the
                      9a               attitude errors
controls.png          Fig. 6d, 9c–d    thrust and torques: every tick (light) + 0.5 s mean, rms; 5 s zoom
adaptive_gains.png    Fig. 6c, 9b      adaptive gains K1 (ζ1 for NESO-ASMC) of the six channels, with units
disturbance.png       Fig. 7           true total disturbance ξ3 vs its estimate ẑ3 per axis; right: the error
position_estimate.png Table 1, Fig. 4  estimate − truth per axis in mm, over the sensor noise
wind.png              Fig. 3           wind at the vehicle per axis, its mean and the configured mean
rmse_by_seed.png      Table 1          multi-seed runs: position RMSE per axis and controller over the seeds
===================== ================ ==============================================================

Every figure is a pure function ``records, meta -> FigureSpec`` (panels of series, labels, limits, notes: numpy
only); :class:`Canvas` turns a spec into a matplotlib figure, and takes the next spec of the same layout
without being rebuilt (:func:`render` keeps one per figure name in each process).

Speed (``sitl fly`` draws nine figures after a flight of about a second): :class:`PlotWorkers` are started
before the flight, load matplotlib while it flies and build their figures and ticks on a
:func:`sample_record` (one worker at a time, so the flight keeps a core), so that when the record arrives
each process only draws its share of the figures in parallel (axes and ticks exist: a third less work);
layouts are fixed (no tight_layout pass) and do not depend on the data (a long series has both a line and
a band; the data picks one); long series are drawn as a min/max envelope per pixel column
(:func:`envelope`), and a dense noise band as one filled band (:func:`band`) instead of thousands of
zigzags; PNGs are written unfiltered at zlib level 1 (:func:`write_png`). What remains is matplotlib's own
cost per axes and per string (ticks, labels, frame; a text layout is ~1 ms in matplotlib 3.11), which is
why related signals share a panel (29 axes). Profile: ``python -m cProfile`` of :func:`draw` per figure;
``python -m benchmarks.mainjob`` times the whole job.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import struct
import sys
import threading
import traceback
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from gcs_tools.metrics import AXES, PAPER_TABLE1, FlightRecord

COLORS = {"fxteso-asmc": "tab:blue", "neso-asmc": "tab:orange", "asmc-nodc": "tab:green"}
OTHER_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")
REF = {"color": "k", "lw": 1.0, "ls": "--"}
DPI = 100
MAX_POINTS = 3000  # per line: longer series are drawn as a min/max envelope of half as many columns
BAND_COLUMNS = 1000  # a dense noisy series is drawn as a filled min/max band of this many columns
ZOOM_S = 4.0  # steady-state zoom window of the position and attitude figures
ZOOM_CONTROLS_S = 5.0
STEADY_AFTER_S = 10.0  # after the take-off climb and the start of the circle (eq 78: t = 5 s, 10 s)
SMOOTH_S = 0.5
AXIS_NAMES = ("north x", "east y", "altitude −z")
NICE_STEPS = (1, 2, 2.5, 5, 10)
PREDRAW_TICKS = 9  # tick objects per axis made before the data arrives (MaxNLocator(7) gives up to 9)


@dataclass(frozen=True)
class PlotMeta:
    """What the titles say: the ``seed`` drawn, the ``seeds`` flown when several were, a ``note`` (the flight's
    mode or log folder) and the configured mean wind, if known."""

    seed: int | None = None
    seeds: tuple[int, ...] = ()
    note: str = ""
    mean_wind_ned_mps: tuple[float, float, float] | None = None

    def who(self, labels: Sequence[str]) -> str:
        text = " vs ".join(labels)
        if self.seed is not None:
            text += f", seed {self.seed}"
            if len(self.seeds) > 1:
                text += f" (drawn; seeds {self.seeds[0]}–{self.seeds[-1]} flown)"
        return text


# ----------------------------------------------------------------------------------------------- specs
@dataclass
class Series:
    """One line: data, matplotlib style, legend text (None: not in the legend)."""

    x: np.ndarray
    y: np.ndarray
    style: dict
    label: str | None = None
    z: np.ndarray | None = None  # 3-D panels


@dataclass
class Panel:
    series: list[Series]
    ylabel: str = ""
    xlabel: str = ""
    zlabel: str = ""
    title: str = ""
    spans: tuple[tuple[float, float], ...] = ()  # shaded x intervals
    legend: str | None = "upper right"  # a matplotlib loc, "outside" (right of the axes) or None
    ncol: int = 1
    ylim: tuple[float, float] | None = None
    note: str = ""  # small text at the bottom left (what is off scale)
    equal: bool = False
    xticks: tuple[tuple[float, ...], tuple[str, ...]] | None = None


@dataclass
class FigureSpec:
    name: str
    title: str
    paper: str
    size: tuple[float, float]
    grid: tuple[int, int]
    panels: list[Panel]  # row-major
    width_ratios: tuple[float, ...] | None = None
    sharex: bool = False  # all panels of a column share t (tick labels only on the bottom row)
    projection: str | None = None  # "3d": one 3-D panel
    adjust: dict = field(default_factory=dict)  # subplots_adjust
    subtitle: str = ""  # under the title, small: the flight's mode or log folder (PlotMeta.note)

    def layout_key(self) -> tuple:
        return (self.name, self.grid, self.projection, tuple(
            (tuple((s.label is not None, s.z is None and len(s.x) > 2 * BAND_COLUMNS) for s in p.series),
             len(p.spans), p.legend, p.ncol) for p in self.panels))


# --------------------------------------------------------------------------------------------- helpers
def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to at most ``max_points`` samples keeping every column's min and max (a noise band looks
    exactly as wide as it is); shorter series are returned as they are. NaNs propagate to their column."""
    n = len(t)
    if n <= max_points:
        return t, y
    cols = max_points // 2
    starts = np.linspace(0, n, cols + 1).astype(int)[:-1]
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    return np.repeat(t[starts], 2), np.column_stack([lo, hi]).ravel()


def band(x: np.ndarray, y: np.ndarray, columns: int = BAND_COLUMNS) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(x, low, high) per column if the series is a dense noise band — more than two samples a column, and a
    median column height over 1 % of its range and over 2× the step from column to column (noise, not a
    steep smooth curve) — drawn as one filled band, as such a dense line looks, at a fraction of the cost of
    stroking thousands of zigzags; None for a series better drawn as a line."""
    n = len(x)
    if n <= 2 * columns or not np.isfinite(y).any():
        return None
    starts = np.linspace(0, n, columns + 1).astype(int)[:-1]
    lo, hi = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    height = np.nanmedian(hi - lo)
    span = np.nanmax(y) - np.nanmin(y)
    step = np.nanmedian(np.abs(np.diff(0.5 * (hi + lo))))
    if not (span > 0 and height > 0.01 * span and height > 2.0 * step):
        return None
    return x[starts], lo, hi


def moving_mean(y: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (at the edges: over the samples there are)."""
    if n <= 1 or len(y) < n:
        return y
    kernel = np.ones(n)
    return np.convolve(y, kernel, "same") / np.convolve(np.ones_like(y), kernel, "same")


def unwrap_yaw(euler: np.ndarray) -> np.ndarray:
    """Euler angles with yaw unwrapped (continuous, as ψ_d of eq 78 is); NaNs stay in place."""
    out = np.array(euler, dtype=float, copy=True)
    yaw = out[:, 2]
    ok = np.isfinite(yaw)
    if ok.any():
        yaw[ok] = np.unwrap(yaw[ok])
    return out


def wrap_deg(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def rms(y: np.ndarray) -> float:
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    return math.sqrt(float(np.mean(y * y))) if y.size else math.nan


def robust_ylim(t: np.ndarray, ys: Sequence[np.ndarray], after_s: float | None = None, q: float = 0.0,
                unit: str = "") -> tuple[tuple[float, float] | None, str]:
    """Y limits that show the body of the data when a few samples would squash it: the range after
    ``after_s`` (and between the ``q`` and 100 − ``q`` percentiles), unless the whole range is at most 1.5× as
    wide. Returns (limits or None for autoscale, a note naming what is off scale)."""
    t = np.asarray(t)
    keep = np.ones(len(t), bool) if after_s is None else t >= t[0] + after_s
    body = np.concatenate([np.asarray(y)[keep] for y in ys])
    full = np.concatenate([np.asarray(y) for y in ys])
    body, full = body[np.isfinite(body)], full[np.isfinite(full)]
    if body.size < 2 or full.size < 2:
        return None, ""
    lo, hi = (np.percentile(body, (q, 100.0 - q)) if q else (body.min(), body.max()))
    span = max(hi - lo, 1e-12)
    if full.max() - full.min() <= 1.5 * span:
        return None, ""
    pad = 0.08 * span
    lo, hi = float(lo - pad), float(hi + pad)
    out = []
    for word, pick in (("min", np.nanargmin), ("max", np.nanargmax)):
        per_series = [(float(np.asarray(y)[pick(y)]), float(t[pick(y)])) for y in ys if np.isfinite(y).any()]
        value, when = (min if word == "min" else max)(per_series)
        if value < lo or value > hi:
            out.append(f"{word} {value:.3g}{unit} at {when:.1f} s")
    return (lo, hi), "off scale: " + ", ".join(out)


def _window(t: np.ndarray, length_s: float) -> tuple[float, float]:
    """A steady-state zoom window ``length_s`` long, from two thirds of the flight."""
    t0, t1 = float(t[0]), float(t[-1])
    start = max(t0, min(t0 + (t1 - t0) * 2.0 / 3.0, t1 - length_s))
    return start, min(t1, start + length_s)


def _in(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (t >= lo) & (t <= hi)


def _rate_hz(t: np.ndarray) -> float:
    return 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 100.0


def color(label: str, i: int) -> str:
    return COLORS.get(label, OTHER_COLORS[i % len(OTHER_COLORS)])


def _line(x, y, label=None, **style) -> Series:
    return Series(np.asarray(x, float), np.asarray(y, float), style, label)


def _items(records: dict[str, FlightRecord]):
    return [(label, rec, color(label, i)) for i, (label, rec) in enumerate(records.items())]


def _title(what: str, records: dict, meta: PlotMeta) -> str:
    return f"{what} — {meta.who(list(records))}"


# --------------------------------------------------------------------------------------------- figures
def top_view(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    first = next(iter(records.values()))
    series = [_line(first.position_ref[:, 1], first.position_ref[:, 0], "reference (eq 78)", **REF)]
    for label, rec, c in _items(records):
        p = rec.position_true
        series.append(_line(p[:, 1], p[:, 0], label, color=c, lw=1.1))
        series.append(_line(p[:1, 1], p[:1, 0], None, color=c, marker="o", ms=6, ls="none", zorder=5))
        series.append(_line(p[-1:, 1], p[-1:, 0], None, color=c, marker="s", ms=6, ls="none", zorder=5))
    series.append(_line([], [], "start", color="k", marker="o", ms=6, ls="none"))
    series.append(_line([], [], "end", color="k", marker="s", ms=6, ls="none"))
    panel = Panel(series, ylabel="north x [m]", xlabel="east y [m]", legend="outside", equal=True)
    return FigureSpec("top_view", _title("Top view", records, meta), "paper Fig. 5a, 8a", (8.5, 6.0), (1, 1),
                      [panel], adjust={"left": 0.09, "right": 0.72, "bottom": 0.1, "top": 0.92})


def trajectory_3d(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    first = next(iter(records.values()))
    r = first.position_ref
    series = [Series(r[:, 1], r[:, 0], REF, "reference (eq 78)", z=-r[:, 2])]
    for label, rec, c in _items(records):
        p = rec.position_true
        series.append(Series(p[:, 1], p[:, 0], {"color": c, "lw": 1.1}, label, z=-p[:, 2]))
    panel = Panel(series, ylabel="north x [m]", xlabel="east y [m]", zlabel="altitude −z [m]", legend="upper left")
    return FigureSpec("trajectory_3d", _title("Trajectory in 3-D", records, meta), "", (8.0, 6.5), (1, 1), [panel],
                      projection="3d", adjust={"left": 0.0, "right": 0.96, "bottom": 0.03, "top": 0.95})


AXIS_STYLES = ("-", "--", ":")  # x, y, z (or φ, θ, ψ) when several controllers share a panel
AXIS_COLORS = ("tab:blue", "tab:orange", "tab:green")  # x, y, z (or φ, θ, ψ) for one flight


def _per_axis(records: dict[str, FlightRecord], t_of, values_of, names: Sequence[str], unit: str,
              digits: int = 1, lw: float = 0.8, window: tuple[float, float] | None = None) -> list[Series]:
    """Three signals per flight in one panel: one flight in three colours, each named with its rms; several
    flights one colour each, x/y/z as solid/dashed/dotted, one legend entry per flight with the three rms."""
    series = []
    single = len(records) == 1
    for label, rec, c in _items(records):
        t, v = t_of(rec), values_of(rec)
        keep = np.ones(len(t), bool) if window is None else _in(t, *window)
        rms_text = "/".join(f"{rms(v[:, i]):.{digits}f}" for i in range(3))
        for i in range(3):
            if single:
                text = f"{names[i]}: rms {rms(v[:, i]):.{digits}f} {unit}" if window is None else None
                series.append(_line(t[keep], v[keep, i], text, color=AXIS_COLORS[i], lw=lw))
            else:
                text = f"{label}: rms {rms_text} {unit}" if i == 0 and window is None else None
                series.append(_line(t[keep], v[keep, i], text, color=c, lw=lw, ls=AXIS_STYLES[i]))
    return series


def _styles_note(records: dict, names: Sequence[str]) -> str:
    return "" if len(records) == 1 else f"{names[0]} solid, {names[1]} dashed, {names[2]} dotted"


def position_tracking(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    """x, y, altitude against eq 78; the tracking error in cm with its RMSE; the error zoomed to a 4 s
    steady-state window (shaded above)."""
    first = next(iter(records.values()))
    lo, hi = _window(first.t_s, ZOOM_S)
    panels = []
    for i in range(3):
        sign = -1.0 if i == 2 else 1.0
        series = [_line(first.t_s, sign * first.position_ref[:, i], "reference (eq 78)", **REF)]
        series += [_line(rec.t_s, sign * rec.position_true[:, i], label, color=c, lw=1.0)
                   for label, rec, c in _items(records)]
        panels.append(Panel(series, ylabel=f"{AXIS_NAMES[i]} [m]", spans=((lo, hi),),
                            legend="upper right" if i == 0 else None, ncol=len(records) + 1))
    error_cm = lambda rec: 100.0 * (rec.position_true - rec.position_ref) * np.array([1.0, 1.0, -1.0])
    names = ("x", "y", "altitude")
    errors = _per_axis(records, lambda r: r.t_s, error_cm, names, "cm")
    ylim, note = robust_ylim(first.t_s, [s.y for s in errors], after_s=5.0, unit=" cm")
    panels.append(Panel(errors + [_line(first.t_s[[0, -1]], [0.0, 0.0], None, color="k", lw=0.6)],
                        ylabel="error [cm]", spans=((lo, hi),), ylim=ylim, note=note, ncol=3,
                        title="tracking error = flown − reference (Table 1)" + (f"; {_styles_note(records, names)}"
                                                                               if len(records) > 1 else "")))
    zoom = _per_axis(records, lambda r: r.t_s, error_cm, names, "cm", lw=1.1, window=(lo, hi))
    panels.append(Panel(zoom, ylabel="error [cm]", legend=None, xlabel="t [s]",
                        title=f"zoom: the error over {lo:.0f}–{hi:.0f} s, steady state"))
    return FigureSpec("position_tracking", _title("Position tracking", records, meta), "paper Fig. 5b–d, 8b–d",
                      (10.0, 11.0), (5, 1), panels,
                      adjust={"left": 0.09, "right": 0.98, "bottom": 0.05, "top": 0.94, "hspace": 0.32})


def attitude(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    """Roll, pitch, yaw (unwrapped on every trace) against the desired attitude; the attitude errors."""
    first = next(iter(records.values()))
    single = len(records) == 1
    names = ("roll φ [°]", "pitch θ [°]", "yaw ψ, unwrapped [°]")
    full: list[list[Series]] = [[] for _ in range(3)]
    for label, rec, c in _items(records):
        true, ref = np.degrees(unwrap_yaw(rec.euler_true)), np.degrees(unwrap_yaw(rec.euler_ref))
        for i in range(3):
            if single:
                full[i].append(_line(rec.t_s, ref[:, i], "desired", color="k", lw=0.8, ls="--"))
            full[i].append(_line(rec.t_s, true[:, i], "true" if single else label, color=c, lw=0.9))
    def error_deg(rec):
        return wrap_deg(np.degrees(unwrap_yaw(rec.euler_true)) - np.degrees(unwrap_yaw(rec.euler_ref)))

    if single:
        errors = _per_axis(records, lambda r: r.t_s, error_deg, ("φ − φd", "θ − θd", "ψ − ψd"), "°", digits=2, lw=0.7)
        error_name, error_title = "attitude error [°]", "true − desired"
    else:  # nine noisy traces would be unreadable: each controller's tilt error
        errors = []
        for label, rec, c in _items(records):
            tilt = np.hypot(*error_deg(rec)[:, :2].T)
            errors.append(_line(rec.t_s, tilt, f"{label}: rms {rms(tilt):.2f}°", color=c, lw=0.7))
        error_name, error_title = "tilt error [°]", "tilt error |(φ − φd, θ − θd)|"
    ylim, note = robust_ylim(first.t_s, [s.y for s in errors], q=0.1, unit="°")
    panels = [Panel(full[i], ylabel=names[i], legend="upper left" if i == 0 else None, ncol=3) for i in range(3)]
    panels.append(Panel(errors, ylabel=error_name, legend="upper left", ncol=3, ylim=ylim, note=note,
                        xlabel="t [s]", title=error_title))
    return FigureSpec("attitude", _title("Attitude", records, meta), "paper Fig. 6a–b, 8e–f, 9a", (10.0, 9.0),
                      (4, 1), panels, sharex=True,
                      adjust={"left": 0.09, "right": 0.98, "bottom": 0.06, "top": 0.93, "hspace": 0.18})


def controls(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    """Thrust and torques: every tick (light) and a 0.5 s moving mean, rms in the legend; the torques of a
    5 s window, every tick."""
    first = next(iter(records.values()))
    lo, hi = _window(first.t_s, ZOOM_CONTROLS_S)
    names = ("thrust T [N]", "roll torque τφ [N m]", "pitch torque τθ [N m]", "yaw torque τψ [N m]")
    full: list[list[Series]] = [[] for _ in range(4)]
    raw: list[list[np.ndarray]] = [[] for _ in range(4)]
    for label, rec, c in _items(records):
        signals = np.column_stack([rec.thrust_n, rec.torque_nm])
        n_smooth = max(1, int(round(SMOOTH_S * _rate_hz(rec.t_s))))
        for i in range(4):
            y = signals[:, i]
            full[i].append(_line(rec.t_s, y, None, color=c, lw=0.5, alpha=0.35))
            full[i].append(_line(rec.t_s, moving_mean(y, n_smooth), f"{label}: rms {rms(y):.3g}", color=c, lw=1.3))
            raw[i].append(y)
    panels = []
    for i in range(4):
        ylim, note = robust_ylim(first.t_s, raw[i], q=0.05, unit=" N" if i == 0 else " N m")
        panels.append(Panel(full[i], ylabel=names[i], spans=((lo, hi),), ylim=ylim, note=note,
                            title="light: every 10 ms tick; dark: 0.5 s moving mean" if i == 0 else ""))
    zoom = _per_axis(records, lambda r: r.t_s, lambda r: r.torque_nm, ("τφ", "τθ", "τψ"), "N m", digits=3, lw=0.9,
                     window=(lo, hi))
    panels.append(Panel(zoom, ylabel="torque [N m]", legend=None, xlabel="t [s]",
                        title=f"zoom {lo:.0f}–{hi:.0f} s, every tick: τφ blue, τθ orange, τψ green"
                        if len(records) == 1 else f"zoom {lo:.0f}–{hi:.0f} s: {_styles_note(records, 'φθψ')}"))
    return FigureSpec("controls", _title("Control inputs", records, meta), "paper Fig. 6d, 9c–d", (10.0, 11.0),
                      (5, 1), panels, adjust={"left": 0.1, "right": 0.98, "bottom": 0.05, "top": 0.94,
                                              "hspace": 0.32})


def adaptive_gains(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    """K1 of the position channels (eq 47; ζ1 of eq 84 for NESO-ASMC), one panel each, and the three
    attitude gains together."""
    panels = []
    for i, axis in enumerate(AXES):
        series = [_line(rec.t_s, rec.gain_k1[:, i], label if i == 0 else None, color=c, lw=1.0)
                  for label, rec, c in _items(records)]
        panels.append(Panel(series, ylabel=f"K1 {axis} [m^½ s^-3/2]", legend="upper right" if i == 0 else None,
                            title="position subsystem, eqs 46–47" if i == 0 else ""))
    att = _per_axis(records, lambda r: r.t_s, lambda r: r.gain_k1[:, 3:], ("K1φ", "K1θ", "K1ψ"), "", digits=3,
                    lw=0.8)
    panels.append(Panel(att, ylabel="K1 φ θ ψ [rad^½ s^-3/2]", ncol=3, xlabel="t [s]",
                        title="attitude subsystem, eqs 46–47" + (f"; {_styles_note(records, 'φθψ')}"
                                                                 if len(records) > 1 else "")))
    return FigureSpec("adaptive_gains", _title("Adaptive gains K1 (ζ1 of eq 84 for NESO-ASMC)", records, meta),
                      "paper Fig. 6c, 9b", (10.0, 9.0), (4, 1), panels, sharex=True,
                      adjust={"left": 0.09, "right": 0.98, "bottom": 0.06, "top": 0.93, "hspace": 0.2})


def disturbance(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    """Per axis: the true total disturbance ξ3 against the estimate ẑ3; beside it the error (Table 1)."""
    first = next(iter(records.values()))
    panels = []
    for i, axis in enumerate(AXES):
        left, right = [], []
        for label, rec, c in _items(records):
            left.append(_line(rec.t_s, rec.disturbance_est[:, i], f"{label}: estimate ẑ3", color=c, lw=1.0))
            err = rec.disturbance_true[:, i] - rec.disturbance_est[:, i]
            right.append(_line(rec.t_s, err, f"{label}: RMSE {rms(err):.3f} m/s²", color=c, lw=0.7))
        left.append(_line(first.t_s, first.disturbance_true[:, i], "true ξ3", color="k", lw=0.5, alpha=0.6))
        panels.append(Panel(left, ylabel=f"ξ3 {axis} [m/s²]", legend="upper right" if i == 0 else None, ncol=2,
                            title="total disturbance (wind drag + mass error) and its estimate" if i == 0 else "",
                            xlabel="t [s]" if i == 2 else ""))
        panels.append(Panel(right, ylabel=f"error ξ3 − ẑ3, {axis} [m/s²]",
                            title="estimation error (Table 1: disturbance estimation)" if i == 0 else "",
                            xlabel="t [s]" if i == 2 else ""))
    return FigureSpec("disturbance", _title("Disturbance estimation", records, meta), "paper Fig. 7", (12.0, 8.0),
                      (3, 2), panels, width_ratios=(1.5, 1.0), sharex=True,
                      adjust={"left": 0.07, "right": 0.98, "bottom": 0.07, "top": 0.92, "hspace": 0.12,
                              "wspace": 0.22})


def position_estimate(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    """ẑ1 − truth per axis in mm (0.5 s means; the rms of every tick in the legend) over the sensor noise
    (measured − truth): the observer follows the noise's 5 mm mean, most of Table 1's position-estimation
    error."""
    first = next(iter(records.values()))
    noise = 1e3 * (first.position_meas[:, 0] - first.position_true[:, 0])
    series = [_line(first.t_s, noise, f"sensor noise x, every tick: mean {np.nanmean(noise):+.1f} mm, "
                                      f"σ {np.nanstd(noise):.1f} mm (y, z alike)", color="0.78", lw=0.5)]
    single = len(records) == 1
    for label, rec, c in _items(records):
        err = 1e3 * (rec.position_est - rec.position_true)
        n_smooth = max(1, int(round(SMOOTH_S * _rate_hz(rec.t_s))))
        for i, axis in enumerate(AXES):
            if single:
                text = f"ẑ1 − true, {axis}: rms {rms(err[:, i]):.2f} mm"
                style = {"color": AXIS_COLORS[i]}
            else:
                text = f"{label}: rms {'/'.join(f'{rms(err[:, j]):.2f}' for j in range(3))} mm" if i == 0 else None
                style = {"color": c, "ls": AXIS_STYLES[i]}
            series.append(_line(rec.t_s, moving_mean(err[:, i], n_smooth), text, lw=1.1, **style))
    ylim, note = robust_ylim(first.t_s, [s.y for s in series], after_s=0.5, unit=" mm")
    panel = Panel(series, ylabel="position estimate − truth [mm]", ylim=ylim, note=note, ncol=2, xlabel="t [s]",
                  title="lines: 0.5 s means of ẑ1 − truth; the rms (every tick) is Table 1's RMSE"
                        + (f"; {_styles_note(records, 'xyz')}" if not single else ""))
    return FigureSpec("position_estimate", _title("Position estimation error", records, meta),
                      "Table 1; noise: paper Fig. 4", (10.0, 4.8), (1, 1), [panel],
                      adjust={"left": 0.08, "right": 0.98, "bottom": 0.12, "top": 0.84})


def wind(records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    """The wind at the vehicle per axis (north, east, down) with its mean over the flight (dashed) and the
    configured mean wind (dotted, if known)."""
    label, first = next(iter(records.items()))
    series = []
    t_ends = first.t_s[[0, -1]]
    for i, name in enumerate(("north", "east", "down")):
        w = first.wind_ned_mps[:, i]
        mean = float(np.nanmean(w))
        series.append(_line(first.t_s, w, f"{name}: mean {mean:+.2f} m/s, σ {np.nanstd(w):.2f}", color=AXIS_COLORS[i],
                            lw=0.7))
        series.append(_line(t_ends, [mean, mean], None, color=AXIS_COLORS[i], lw=1.4, ls="--"))
        if meta.mean_wind_ned_mps is not None:
            m = meta.mean_wind_ned_mps[i]
            series.append(_line(t_ends, [m, m], None, color="k", lw=0.9, ls=":"))
    configured = "" if meta.mean_wind_ned_mps is None else "; dotted: the configured mean wind"
    panel = Panel(series, ylabel="wind [m/s]", ncol=3, xlabel="t [s]", title=f"dashed: the mean over the flight{configured}")
    return FigureSpec("wind", f"Wind at the vehicle (mean + Von Kármán turbulence) — {meta.who([label])}",
                      "paper Fig. 3", (10.0, 4.8), (1, 1), [panel],
                      adjust={"left": 0.08, "right": 0.98, "bottom": 0.12, "top": 0.84})


def rmse_by_seed(runs: dict[str, list[dict]], meta: PlotMeta) -> FigureSpec:
    """Position RMSE per axis (panel) and controller (a column of points, one per seed, and mean ± sd beside
    it) with the paper's Table 1 value as a red diamond. ``runs``: ``{controller: [metrics.json dicts]}``."""
    labels = list(runs)
    panels = []
    for k, axis in enumerate(AXES):
        series = []
        for j, label in enumerate(labels):
            v = np.array([m["position"][axis]["rmse"] for m in runs[label]])
            jitter = np.linspace(-0.12, 0.12, len(v)) if len(v) > 1 else np.zeros(1)
            series.append(_line(j + jitter, v, None, color=color(label, j), marker="o", ms=4, ls="none", alpha=0.75))
            mean, sd = float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0
            series.append(_line([j + 0.3, j + 0.3], [mean - sd, mean + sd], None, color="k", lw=1.2))
            series.append(_line([j + 0.3], [mean], None, color="k", marker="_", ms=14, mew=2, ls="none"))
            paper = PAPER_TABLE1.get(label, {}).get("position", {}).get(axis, {}).get("rmse")
            if paper is not None:
                series.append(_line([j], [paper], None, color="tab:red", marker="D", ms=8, mfc="none", mew=1.6,
                                    ls="none"))
        if k == 2:  # the legend, once, beside the last panel
            series += [_line([], [], "one seed", color="0.45", marker="o", ms=4, ls="none"),
                       _line([], [], "mean ± sd", color="k", marker="_", ms=14, mew=2, ls="-", lw=1.2),
                       _line([], [], "paper Table 1", color="tab:red", marker="D", ms=8, mfc="none", mew=1.6,
                             ls="none")]
        panels.append(Panel(series, ylabel="position RMSE [m]" if k == 0 else "", title=AXIS_NAMES[k],
                            legend="outside" if k == 2 else None, xticks=(tuple(range(len(labels))), tuple(labels))))
    n = len(next(iter(runs.values())))
    seeds = f" ({meta.seeds[0]}–{meta.seeds[-1]})" if meta.seeds else ""
    return FigureSpec("rmse_by_seed", f"Position RMSE over {n} seeds{seeds}, per controller and axis", "paper Table 1",
                      (12.0, 4.8), (1, 3), panels, adjust={"left": 0.06, "right": 0.86, "bottom": 0.12, "top": 0.86,
                                                           "wspace": 0.25})


FIGURES: dict[str, Callable[[dict, PlotMeta], FigureSpec]] = {  # file stem → spec; see the module docstring
    "top_view": top_view, "trajectory_3d": trajectory_3d, "position_tracking": position_tracking,
    "attitude": attitude, "controls": controls, "adaptive_gains": adaptive_gains, "disturbance": disturbance,
    "position_estimate": position_estimate, "wind": wind,
}
#: Two workers, about equal work each (panels and points drawn: 14 and 15 axes).
SHARES = (("disturbance", "controls", "top_view", "wind"),
          ("position_tracking", "attitude", "adaptive_gains", "trajectory_3d", "position_estimate"))


def _use_agg() -> None:
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg")


class Canvas:
    """A matplotlib figure built from a :class:`FigureSpec`; :meth:`update` takes the next spec of the same
    layout (new data, labels, limits) without rebuilding axes and ticks — what makes redrawing cheap."""

    def __init__(self, spec: FigureSpec) -> None:
        _use_agg()
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.collections import PolyCollection
        from matplotlib.ticker import MaxNLocator

        self.key = spec.layout_key()
        self.fig = fig = Figure(figsize=spec.size, dpi=DPI)
        FigureCanvasAgg(fig)
        rows, cols = spec.grid
        if spec.projection == "3d":
            axes = [fig.add_subplot(projection="3d")]
        else:
            grid = fig.subplots(rows, cols, squeeze=False, sharex="col" if spec.sharex else False,
                                gridspec_kw={"width_ratios": spec.width_ratios} if spec.width_ratios else None)
            axes = list(grid.ravel())
        fig.subplots_adjust(**spec.adjust)
        self.axes = axes
        self.lines: list[list] = []
        self.spans: list[list] = []
        self.legends: list = []
        self.notes: list = []
        for ax, panel in zip(axes, spec.panels):
            if spec.projection != "3d":
                ax.xaxis.set_major_locator(MaxNLocator(7, steps=NICE_STEPS))
                ax.yaxis.set_major_locator(MaxNLocator(5, steps=NICE_STEPS))
                ax.grid(True, alpha=0.4)
            if panel.equal:
                ax.set_aspect("equal", adjustable="datalim")
            lines, handles = [], []
            for s in panel.series:
                if spec.projection == "3d":
                    art = ax.plot([], [], [], **s.style)[0]
                else:  # a long series gets a band too: drawn as a band or a line, whichever the data is (update)
                    art = ax.plot([], [], **s.style)[0]
                    if len(s.x) > 2 * BAND_COLUMNS:  # a collection: relim() skips it, _limits adds its extent
                        colour = s.style.get("color")  # outlined as thick as half the line: no gaps where thin
                        coll = PolyCollection([], linewidths=0.5 * s.style.get("lw", 1.0), facecolors=colour,
                                              edgecolors=colour, alpha=s.style.get("alpha", 1.0),
                                              zorder=s.style.get("zorder", 2))
                        ax.add_collection(coll, autolim=False)
                        art = (art, coll)
                lines.append(art)
                if s.label is not None:
                    handles.append(art[0] if isinstance(art, tuple) else art)  # a band's legend: its line style
            self.lines.append(lines)
            self.spans.append([ax.axvspan(0.0, 1.0, color="0.88", zorder=0, lw=0) for _ in panel.spans])
            legend = None
            if panel.legend and handles:
                kw = {"fontsize": 8, "ncol": panel.ncol}
                if panel.legend == "outside":
                    kw.update(loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
                else:
                    kw.update(loc=panel.legend, framealpha=0.85)
                legend = ax.legend(handles, [" "] * len(handles), **kw)
            self.legends.append(legend)
            self.notes.append(ax.text(0.005, 0.02, "", transform=ax.transAxes, fontsize=7, color="tab:red",
                                      va="bottom") if spec.projection != "3d" else None)
        self.title = fig.text(0.01, 0.995, "", fontsize=11, ha="left", va="top")
        self.subtitle = fig.text(0.01, 0.968, "", fontsize=8, ha="left", va="top", color="0.35")
        self.paper = fig.text(0.99, 0.995, "", fontsize=9, ha="right", va="top", color="0.35")

    def update(self, spec: FigureSpec) -> "Canvas":
        if spec.layout_key() != self.key:
            raise ValueError(f"{spec.name}: another layout; build a new Canvas")
        self.title.set_text(spec.title)
        self.subtitle.set_text(spec.subtitle)
        self.paper.set_text(spec.paper)
        for ax, panel, lines, spans, legend, note in zip(self.axes, spec.panels, self.lines, self.spans,
                                                         self.legends, self.notes):
            bands = []
            for line, s in zip(lines, panel.series):
                if s.z is not None:
                    line.set_data_3d(s.x, s.y, s.z)
                    continue
                line, coll = line if isinstance(line, tuple) else (line, None)
                b = band(s.x, s.y) if coll is not None else None
                if b is not None:  # a dense noise band: the band, and the line empty (its legend entry stays)
                    x, lo, hi = b
                    coll.set_verts([np.column_stack([np.r_[x, x[::-1]], np.r_[hi, lo[::-1]]])])
                    line.set_data([], [])
                    bands.append(s)
                else:
                    if coll is not None:
                        coll.set_verts([])
                    line.set_data(*envelope(s.x, s.y))
            for rect, (lo, hi) in zip(spans, panel.spans):
                rect.set_x(lo)
                rect.set_width(hi - lo)
            if legend is not None:
                for text, s in zip(legend.get_texts(), [s for s in panel.series if s.label is not None]):
                    text.set_text(s.label)
            if note is not None:
                note.set_text(panel.note)
            ax.set_ylabel(panel.ylabel)
            ax.set_xlabel(panel.xlabel)
            ax.set_title(panel.title, fontsize=9)
            if panel.xticks is not None:
                ax.set_xticks(panel.xticks[0], panel.xticks[1], fontsize=8)
                ax.set_xlim(-0.6, len(panel.xticks[0]) - 0.4)
            if spec.projection == "3d":
                self._limits_3d(ax, panel)
            else:
                self._limits(ax, panel, bands)
        return self

    @staticmethod
    def _limits(ax, panel: Panel, bands: list[Series]) -> None:
        ax.relim()
        for s in bands:  # a band: its corners
            finite = np.isfinite(s.y)
            if finite.any():
                ax.update_datalim([[np.min(s.x), np.min(s.y[finite])], [np.max(s.x), np.max(s.y[finite])]])
        ax.set_autoscaley_on(True)
        ax.set_autoscalex_on(panel.xticks is None)
        ax.autoscale_view()
        if panel.ylim is not None:
            ax.set_ylim(panel.ylim)
        elif panel.xticks is not None:
            ax.set_ylim(bottom=0.0)

    @staticmethod
    def _limits_3d(ax, panel: Panel) -> None:
        ax.set_zlabel(panel.zlabel)
        data = [np.concatenate([s.x for s in panel.series]), np.concatenate([s.y for s in panel.series]),
                np.concatenate([s.z for s in panel.series])]
        for setter, values in zip((ax.set_xlim3d, ax.set_ylim3d, ax.set_zlim3d), data):
            values = values[np.isfinite(values)]
            if values.size:
                lo, hi = float(values.min()), float(values.max())
                pad = 0.05 * max(hi - lo, 1e-3)
                setter(lo - pad, hi + pad)
        ax.view_init(elev=25, azim=-60)

    def save(self, path: str | Path) -> Path:
        """Draw and write the PNG (:func:`write_png`)."""
        self.fig.canvas.draw()
        return write_png(path, np.asarray(self.fig.canvas.buffer_rgba())[..., :3], DPI)

    def draw(self) -> None:
        self.fig.canvas.draw()


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def write_png(path: str | Path, rgb: np.ndarray, dpi: float) -> Path:
    """An (H, W, 3) uint8 image as an 8-bit RGB PNG, rows unfiltered, deflated at level 1: a figure is mostly
    flat colour, which deflate packs as well as PNG's adaptive filters do (Pillow's way), in under half the
    time — drawing, not compressing, is what a reader waits for."""
    h, w, _ = rgb.shape
    rows = np.zeros((h, 3 * w + 1), np.uint8)  # filter byte 0 (none), then the row
    rows[:, 1:] = rgb.reshape(h, 3 * w)
    ppm = int(round(dpi / 0.0254))
    data = b"".join([b"\x89PNG\r\n\x1a\n",
                     _png_chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)),
                     _png_chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1)),
                     _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), 1)), _png_chunk(b"IEND", b"")])
    Path(path).write_bytes(data)
    return Path(path)


_CANVASES: dict[str, Canvas] = {}  # this process's built figures, by name (kept for the next draw)


def render(spec: FigureSpec, path: str | Path) -> Path:
    """Draw ``spec`` to ``path``, reusing this process's figure of the same name and layout if there is one."""
    canvas = _CANVASES.get(spec.name)
    if canvas is None or canvas.key != spec.layout_key():
        canvas = _CANVASES[spec.name] = Canvas(spec)
    return canvas.update(spec).save(path)


def build(name: str, records: dict[str, FlightRecord], meta: PlotMeta) -> FigureSpec:
    """The spec of figure ``name`` of :data:`FIGURES`, with the meta's note as subtitle."""
    spec = FIGURES[name](records, meta)
    spec.subtitle = meta.note
    return spec


def draw(name: str, records: dict[str, FlightRecord], meta: PlotMeta, out_dir: str | Path) -> Path:
    """Figure ``name`` of :data:`FIGURES` to ``out_dir/name.png``."""
    return render(build(name, records, meta), Path(out_dir) / f"{name}.png")


def _warm_up() -> None:
    """Load matplotlib and render one small figure (Agg, fonts, mathtext caches) before the data arrives."""
    _use_agg()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot([0.0, 1.0], [0.0, 1.0])
    ax.set_title("ẑ3 ξ3 [m/s²] φ θ ψ τ ‖")
    fig.canvas.draw()


def sample_record(n: int, rate_hz: float = 100.0) -> FlightRecord:
    """A flight-shaped record of ``n`` ticks (eq 78's climb, circle and yaw ramp, a noisy vehicle in gusts,
    roughly the paper flight's ranges) on which a worker builds and draws its figures before the real record
    arrives: axes, ticks and text layouts exist then, and the real drawing reuses them. Deterministic (a
    warm-up, never drawn to a file)."""
    rng = np.random.default_rng(0)
    t = np.arange(n) / rate_hz
    noise = lambda scale, k=3: scale * rng.standard_normal((n, k))
    w = 2.0 * math.pi / 30.0
    ref = np.column_stack([-10.0 / 3.0 * (1.0 - np.cos(w * t)), 10.0 / 3.0 * np.sin(w * t),
                           -2.0 - 5.0 * np.clip(t / 10.0, 0.0, 1.0)])
    true = ref + 0.01 * np.sin(np.outer(t, (0.7, 0.9, 1.1)))
    disturbance = np.array([-0.6, 1.4, 2.7]) + np.sin(np.outer(t, (0.3, 0.5, 0.2))) + noise(0.3)
    euler_ref = np.column_stack([0.2 * np.sin(w * t), 0.2 * np.cos(w * t), 16.5 * t / max(t[-1], 1.0)])
    euler_true = euler_ref + noise(0.003)
    euler_true[:, 2] = (euler_true[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
    gains = np.outer(np.clip(t / 20.0, 0.0, 1.0), (1.3, 2.9, 0.9, 0.2, 0.35, 0.6)) + 0.01
    return FlightRecord(
        t_s=t, position_true=true, position_ref=ref, position_est=true + noise(0.003),
        position_meas=true + 0.005 + noise(0.005), disturbance_true=disturbance,
        disturbance_est=np.column_stack([moving_mean(disturbance[:, i], 25) for i in range(3)]),
        thrust_n=22.0 + noise(0.4, 1)[:, 0],
        torque_nm=noise(1.0) * (0.3, 0.35, 0.01), euler_true=euler_true, euler_est=euler_true + noise(0.001),
        euler_ref=euler_ref, gain_k1=gains, sigma=noise(0.02, 6), motor_speeds_rad_s=636.0 + noise(43.0, 4),
        wind_ned_mps=np.array([-6.0, 10.6, 5.5]) + noise(0.7))


def _predraw(conn, names: Sequence[str], predraw, turns=None, k: int = 0) -> None:
    """Build the figures ``names`` on a :func:`sample_record` (``predraw``: labels, meta, ticks), with their
    tick objects, until a request arrives: what is left is built then, nothing waits for this. Building and
    ticks are ~35 % of a figure's first draw, and the real drawing reuses them; drawing the sample too would
    save little more for a lot of CPU. ``turns`` (shared by the workers:
    [whose turn, then a finished flag per worker]; this is worker ``k``) lets them pre-draw one figure at a
    time in turn: the flight keeps a core to itself, and each worker gets its first figures ready."""
    labels, meta, n = predraw
    records = {label: sample_record(n) for label in labels}
    try:
        for name in names:
            while turns is not None and not _my_turn(turns, k):
                if conn.poll(0.01):
                    return
            if conn.poll():
                return
            canvas = _CANVASES[name] = Canvas(build(name, records, meta))
            for ax in canvas.axes:  # the ticks a draw would make (not the drawing itself: that is wasted work)
                ax.xaxis.get_major_ticks(PREDRAW_TICKS)
                ax.yaxis.get_major_ticks(PREDRAW_TICKS)
            if turns is not None:
                _pass_turn(turns, k)
    finally:
        if turns is not None:
            with turns.get_lock():
                turns[1 + k] = 1
                if turns[0] == k:
                    _pass_turn(turns, k)


def _my_turn(turns, k: int) -> bool:
    with turns.get_lock():
        return turns[0] == k


def _pass_turn(turns, k: int) -> None:
    """The turn to the next worker still pre-drawing (back to ``k`` if none is)."""
    with turns.get_lock():
        p = len(turns) - 1
        nxt = (k + 1) % p
        while nxt != k and turns[1 + nxt]:
            nxt = (nxt + 1) % p
        turns[0] = nxt


def _serve(conn, names: Sequence[str], predraw=None, turns=None, k: int = 0) -> None:
    """Draw ``names`` for every ("plot", records, meta, out_dir, extra) received, answering ("done", path) per
    file and ("end", None) per request; ("stop",) or a closed pipe ends it. ``predraw``: see :func:`_predraw`."""
    if predraw is not None:
        _predraw(conn, names, predraw, turns, k)
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg[0] == "stop":
            return
        _, records, meta, out_dir, extra = msg
        try:
            for name in names:
                conn.send(("done", draw(name, records, meta, out_dir)))
            for spec_fn, args, filename in extra:
                conn.send(("done", render(spec_fn(*args), Path(out_dir) / filename)))
            conn.send(("end", None))
        except Exception:
            conn.send(("error", traceback.format_exc()))


def _worker(shares: list, fork: bool, predraw=None, turns=None, first: int = 0) -> None:
    """A drawing process: warms matplotlib up, then (``fork``) forks one process per further (pipe, names)
    share — they inherit the loaded matplotlib, so it is imported once — and serves the first share itself."""
    _warm_up()
    children = []
    if fork:
        for k, (conn, names) in enumerate(shares[1:], start=1):
            pid = os.fork()
            if pid == 0:
                for j, (other, _) in enumerate(shares):
                    if j != k:
                        other.close()
                _serve(conn, names, predraw, turns, first + k)
                os._exit(0)
            children.append(pid)
        for conn, _ in shares[1:]:
            conn.close()
    _serve(*shares[0], predraw, turns, first)
    for pid in children:
        os.waitpid(pid, 0)


def default_processes() -> int:
    """Two drawing processes with two or more cores, none (draw here) on one."""
    return 2 if (os.cpu_count() or 1) >= 2 else 0


class PlotWorkers:
    """Processes that draw the figures, started *before* a flight: matplotlib loads while it flies (on the other
    core), and when the records arrive each process draws its share of :data:`FIGURES` (:data:`SHARES`).

    ``with PlotWorkers() as w: ...fly...; w.submit(records, out_dir, meta); ...; paths = w.collect()``
    (or ``w.plot(...)``, both at once). ``processes=0`` draws in this process, in :meth:`collect`. On Linux one process loads matplotlib and forks the others (imported once); elsewhere each is
    spawned and loads it. ``predraw=(labels, meta, ticks)`` (the flight to come): while waiting, the processes
    build their figures and ticks on a :func:`sample_record`, one process at a time (the flight keeps the
    other core), so that the real drawing reuses them (:func:`_predraw`).
    """

    def __init__(self, processes: int | None = None,
                 predraw: tuple[Sequence[str], PlotMeta, int] | None = None) -> None:
        self.processes = default_processes() if processes is None else max(0, int(processes))
        self.shares = [tuple(FIGURES)] if self.processes <= 1 else \
            [tuple(n for i, share in enumerate(SHARES) if i % self.processes == k for n in share)
             for k in range(self.processes)]
        self._conns: list = []
        self._procs: list = []
        self._job: tuple = ()
        self._senders: list = []
        self.submitted = 0  # figures of the last submit()
        if not self.processes:
            return
        fork = sys.platform.startswith("linux")
        ctx = multiprocessing.get_context("fork" if fork else "spawn")
        pipes = [ctx.Pipe() for _ in self.shares]
        turns = ctx.Array("i", 1 + len(self.shares)) if predraw is not None else None  # see _predraw
        self._conns = [parent for parent, _ in pipes]
        children = [child for _, child in pipes]
        groups = [list(zip(children, self.shares))] if fork else [[pair] for pair in zip(children, self.shares)]
        for group in groups:
            proc = ctx.Process(target=_worker, args=(group, fork, predraw, turns, len(self._procs)), daemon=True)
            proc.start()
            self._procs.append(proc)
        for child in children:
            child.close()

    def submit(self, records: dict[str, FlightRecord], out_dir: str | Path, meta: PlotMeta,
               seed_runs: dict[str, list[dict]] | None = None) -> None:
        """Start drawing every figure of :data:`FIGURES` (and rmse_by_seed.png given ``seed_runs``) into
        ``out_dir``; :meth:`collect` waits for them. The caller goes on meanwhile (writes logs, prints tables)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        extra = [(rmse_by_seed, (seed_runs, meta), "rmse_by_seed.png")] if seed_runs else []
        self._job = (records, out, meta, extra)
        self.submitted = len(FIGURES) + len(extra)
        # sent from threads: a worker still drawing its sample figure reads the pipe only when that is done,
        # and the caller need not wait for it
        self._senders = [threading.Thread(target=conn.send, daemon=True,
                                          args=(("plot", records, meta, out, extra if i == len(self._conns) - 1
                                                 else []),)) for i, conn in enumerate(self._conns)]
        for sender in self._senders:
            sender.start()

    def collect(self, on_done: Callable[[Path], None] | None = None) -> list[Path]:
        """The paths of the submitted figures, in :data:`FIGURES` order, once all are written; ``on_done(path)``
        is called as each file is written."""
        records, out, meta, extra = self._job
        for sender in self._senders:
            sender.join()
        paths: list[Path] = []

        def done(path) -> None:
            paths.append(Path(path))
            if on_done:
                on_done(paths[-1])

        if not self._conns:
            for name in FIGURES:
                done(draw(name, records, meta, out))
            for spec_fn, args, filename in extra:
                done(render(spec_fn(*args), out / filename))
        else:
            from multiprocessing.connection import wait

            pending = list(self._conns)
            while pending:
                for conn in wait(pending):
                    kind, value = conn.recv()
                    if kind == "done":
                        done(value)
                    elif kind == "end":
                        pending.remove(conn)
                    else:
                        raise RuntimeError(f"plotting failed in a worker:\n{value}")
        order = {f"{n}.png": i for i, n in enumerate([*FIGURES, "rmse_by_seed"])}
        return sorted(paths, key=lambda p: order.get(p.name, len(order)))

    def plot(self, records: dict[str, FlightRecord], out_dir: str | Path, meta: PlotMeta,
             seed_runs: dict[str, list[dict]] | None = None,
             on_done: Callable[[Path], None] | None = None) -> list[Path]:
        """:meth:`submit` then :meth:`collect`."""
        self.submit(records, out_dir, meta, seed_runs)
        return self.collect(on_done)

    def close(self) -> None:
        for conn in self._conns:
            try:
                conn.send(("stop",))
                conn.close()
            except (OSError, ValueError):
                pass
        for proc in self._procs:
            proc.join(timeout=5.0)
            if proc.is_alive():
                proc.kill()
        self._conns, self._procs = [], []

    def __enter__(self) -> "PlotWorkers":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def plot_flights(records: dict[str, FlightRecord], out_dir: str | Path, meta: PlotMeta | None = None,
                 processes: int | None = 0) -> list[Path]:
    """Every figure of :data:`FIGURES` for ``{label: record}`` in ``out_dir`` (here, or in ``processes``
    workers); returns the paths."""
    with PlotWorkers(processes) as workers:
        return workers.plot(records, out_dir, meta or PlotMeta())


__all__ = ["FIGURES", "FigureSpec", "Panel", "Series", "PlotMeta", "PlotWorkers", "Canvas", "plot_flights",
           "rmse_by_seed", "build", "draw", "render", "envelope", "band", "moving_mean", "unwrap_yaw", "robust_ylim",
           "default_processes", "sample_record", "write_png"]
