"""The figures (gcs_tools.plots): what each draws is checked on its spec (pure numpy), and the drawing on real
PNGs — a reused figure draws the same pixels as a fresh one, the worker processes the same as this one."""

import dataclasses
import math

import numpy as np
import pytest

from autopilot.config import load_config as load_autopilot
from gcs_tools import plots
from gcs_tools.inprocess import fly_inprocess
from gcs_tools.metrics import PAPER_TABLE1, flight_metrics
from sitl_plant.config import load_config as load_plant

DURATION_S = 20.0


@pytest.fixture(scope="module")
def record():
    return fly_inprocess(load_plant(environ={}), load_autopilot(environ={}), duration_s=DURATION_S).record


def _panel_series(spec, ylabel_start):
    return next(p for p in spec.panels if p.ylabel.startswith(ylabel_start)).series


def test_envelope_keeps_every_columns_extremes_and_bounds_the_points():
    rng = np.random.default_rng(1)
    t = np.arange(100_000) * 0.01
    y = rng.normal(size=t.size)
    y[54_321] = 40.0  # a one-sample spike survives
    te, ye = plots.envelope(t, y, max_points=2000)
    assert len(te) <= 2000 and ye.max() == 40.0 and ye.min() == y.min()
    assert np.all(np.diff(te) >= 0)
    short_t, short_y = plots.envelope(t[:50], y[:50])
    assert short_t is t[:50] or np.array_equal(short_t, t[:50])


def test_yaw_is_unwrapped_on_every_trace_of_the_attitude_figure(record):
    spec = plots.attitude({"fxteso-asmc": record}, plots.PlotMeta(seed=0))
    yaw = _panel_series(spec, "yaw")
    true = next(s for s in yaw if s.label == "true")
    desired = next(s for s in yaw if s.label == "desired")
    assert np.max(np.abs(np.diff(true.y))) < 5.0  # degrees per tick: no ±360° jumps
    assert desired.y[-1] > 180.0 and true.y[-1] > 180.0  # ψ_d = 0.3 (t − 5) rad: past half a turn at 20 s
    assert abs(true.y[-1] - desired.y[-1]) < 20.0  # both traces on the same unwrapped branch
    error = [s for s in _panel_series(spec, "attitude error")]
    assert all(np.nanmax(np.abs(s.y)) <= 180.0 for s in error)


def test_tracking_error_legend_matches_table1_rmse(record):
    spec = plots.position_tracking({"fxteso-asmc": record}, plots.PlotMeta(seed=0))
    error = next(p for p in spec.panels if p.ylabel == "error [cm]" and p.legend)
    metrics = flight_metrics(record)["position"]
    for series, axis in zip(error.series, "xyz"):
        cm = float(series.label.split("rms ")[1].split(" cm")[0])
        assert cm == pytest.approx(100 * metrics[axis]["rmse"], abs=0.051)
    zoom = spec.panels[-1]
    lo, hi = float(zoom.series[0].x[0]), float(zoom.series[0].x[-1])
    assert hi - lo == pytest.approx(plots.ZOOM_S, abs=0.02) and lo >= record.t_s[-1] / 2  # a steady-state window


def test_robust_limits_show_the_body_and_name_what_is_off_scale():
    t = np.arange(1000) * 0.01
    y = np.sin(t)
    y[500] = 40.0
    ylim, note = plots.robust_ylim(t, [y], q=0.5, unit=" N m")
    assert ylim[1] < 2.0 and "max 40 N m at 5.0 s" in note
    assert plots.robust_ylim(t, [np.sin(t)], q=0.5) == (None, "")


def test_seed_chart_marks_table1_for_every_controller_the_paper_has():
    runs = {c: [{"position": {a: {"rmse": 0.1 + 0.01 * s} for a in "xyz"}} for s in range(4)]
            for c in ("fxteso-asmc", "neso-asmc", "asmc-nodc")}
    spec = plots.rmse_by_seed(runs, plots.PlotMeta(seeds=(0, 1, 2, 3)))
    for panel, axis in zip(spec.panels, "xyz"):
        diamonds = [s for s in panel.series if s.style.get("marker") == "D" and len(s.y)]
        assert sorted(float(s.y[0]) for s in diamonds) == sorted(PAPER_TABLE1[c]["position"][axis]["rmse"]
                                                                  for c in runs)
        points = [s for s in panel.series if s.style.get("marker") == "o" and len(s.y)]
        assert [len(s.y) for s in points] == [4, 4, 4]


def _pixels(path):
    import matplotlib.image

    return matplotlib.image.imread(str(path))


def test_a_reused_figure_draws_the_same_pixels_as_a_fresh_one(record, tmp_path):
    meta = plots.PlotMeta(seed=0)
    other = dataclasses.replace(record, thrust_n=record.thrust_n * 1.5, torque_nm=-record.torque_nm)
    plots.draw("controls", {"fxteso-asmc": other}, meta, tmp_path)  # built and drawn on other data first
    reused = plots.draw("controls", {"fxteso-asmc": record}, meta, tmp_path)
    plots._CANVASES.clear()
    fresh = plots.render(plots.build("controls", {"fxteso-asmc": record}, meta), tmp_path / "fresh.png")
    assert np.array_equal(_pixels(reused), _pixels(fresh))


def test_a_figure_predrawn_on_the_sample_record_draws_the_real_one_as_a_fresh_one(record, tmp_path):
    import multiprocessing

    meta = plots.PlotMeta(seed=0, mean_wind_ned_mps=(-8.0, 10.0, 6.0))
    names = ["controls", "disturbance"]  # noise bands on both data, lines and bands on the sample
    idle, _ = multiprocessing.Pipe()  # no request arrives: every figure is pre-drawn
    plots._CANVASES.clear()
    plots._predraw(idle, names, (["fxteso-asmc"], meta, len(record)))
    built = {n: plots._CANVASES[n] for n in names}
    (tmp_path / "reused").mkdir(), (tmp_path / "fresh").mkdir()
    reused = [plots.draw(n, {"fxteso-asmc": record}, meta, tmp_path / "reused") for n in names]
    assert all(plots._CANVASES[n] is built[n] for n in names)  # the sample's figures were reused
    plots._CANVASES.clear()
    fresh = [plots.draw(n, {"fxteso-asmc": record}, meta, tmp_path / "fresh") for n in names]
    for a, b in zip(reused, fresh):
        assert np.array_equal(_pixels(a), _pixels(b)), a.name
    # a long series drawn as a noise band on one record and as a line on the next, on the same figure
    noisy = plots.sample_record(6000)
    calm = dataclasses.replace(noisy, thrust_n=20.0 + np.sin(noisy.t_s), torque_nm=0.1 * np.cos(noisy.t_s)[:, None]
                               * np.ones(3))
    assert plots.band(noisy.t_s, noisy.thrust_n) is not None and plots.band(calm.t_s, calm.thrust_n) is None
    plots.draw("controls", {"fxteso-asmc": noisy}, meta, tmp_path / "reused")
    reused = plots.draw("controls", {"fxteso-asmc": calm}, meta, tmp_path / "reused")
    plots._CANVASES.clear()
    assert np.array_equal(_pixels(reused), _pixels(plots.draw("controls", {"fxteso-asmc": calm}, meta,
                                                               tmp_path / "fresh")))


def test_a_dense_noise_band_is_drawn_as_the_band_a_dense_line_fills():
    t = np.arange(6000) * 0.01
    noisy = np.random.default_rng(2).normal(size=t.size)
    x, lo, hi = plots.band(t, noisy)
    assert len(x) == plots.BAND_COLUMNS and np.all(lo <= hi) and lo.min() == noisy.min() and hi.max() == noisy.max()
    assert plots.band(t, np.sin(t)) is None  # a smooth curve stays a line
    assert plots.band(t[:1500], noisy[:1500]) is None  # fewer than two samples a column: a line


def test_workers_draw_every_figure_and_the_same_as_this_process(record, tmp_path):
    meta = plots.PlotMeta(seed=0, mean_wind_ned_mps=(-8.0, 10.0, 6.0))
    with plots.PlotWorkers(processes=2) as workers:
        done = []
        paths = workers.plot({"fxteso-asmc": record}, tmp_path / "workers", meta, on_done=done.append)
    assert [p.name for p in paths] == [f"{n}.png" for n in plots.FIGURES] and len(done) == len(plots.FIGURES)
    here = plots.plot_flights({"fxteso-asmc": record}, tmp_path / "here", meta, processes=0)
    for a, b in zip(paths, here):
        assert a.stat().st_size > 20_000
        assert np.array_equal(_pixels(a), _pixels(b)), a.name


def test_comparison_figures_overlay_the_controllers(record, tmp_path):
    other = fly_inprocess(load_plant(environ={}), load_autopilot(overrides={"controller": {"name": "asmc-nodc"}},
                                                                 environ={}), duration_s=DURATION_S).record
    records = {"fxteso-asmc": record, "asmc-nodc": other}
    meta = plots.PlotMeta(seed=0, seeds=(0, 1, 2))
    spec = plots.top_view(records, meta)
    labels = [s.label for s in spec.panels[0].series if s.label]
    assert {"fxteso-asmc", "asmc-nodc", "reference (eq 78)"} <= set(labels)
    assert spec.panels[0].legend == "outside"  # beside the path, never on it
    assert "seed 0 (drawn; seeds 0–2 flown)" in spec.title
    paths = plots.plot_flights(records, tmp_path, meta)
    assert len(paths) == len(plots.FIGURES) and all(p.stat().st_size > 20_000 for p in paths)
    assert math.isfinite(plots.rms(record.thrust_n))
