"""Latency statistics (autopilot.timing, gcs_tools.latency): computed right on synthetic data, and
`sitl latency` end to end on a short real-time flight."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from autopilot.timing import TickTimer, distribution, period_errors
from gcs_tools.cli import main as sitl_main
from gcs_tools.latency import TARGETS, latency_report


def _percentile_by_hand(values, q):
    """Linear interpolation between order statistics at rank q/100·(n−1) (numpy's default definition)."""
    x = sorted(values)
    rank = q / 100.0 * (len(x) - 1)
    lo = math.floor(rank)
    hi = min(lo + 1, len(x) - 1)
    return x[lo] + (x[hi] - x[lo]) * (rank - lo)


def test_percentiles_on_known_samples():
    d = distribution(np.arange(1, 101, dtype=float))  # 1 … 100
    assert d["p50"] == pytest.approx(50.5) and d["p90"] == pytest.approx(90.1)
    assert d["p99"] == pytest.approx(99.01) and d["max"] == 100.0 and d["mean"] == pytest.approx(50.5)
    assert d["n"] == 100
    rng = np.random.default_rng(1)
    sample = rng.lognormal(-1.0, 0.5, 997).tolist()
    d = distribution(sample)
    for key, q in (("p50", 50), ("p90", 90), ("p99", 99)):
        assert d[key] == pytest.approx(_percentile_by_hand(sample, q), rel=1e-12)
    assert d["max"] == max(sample)


def test_nans_are_ignored_and_empty_is_nan():
    d = distribution([3.0, float("nan"), 1.0, 2.0])
    assert d["p50"] == 2.0 and d["n"] == 3 and d["max"] == 3.0
    for empty in ([], [float("nan")] * 4):
        d = distribution(empty)
        assert d["n"] == 0 and all(math.isnan(d[k]) for k in ("p50", "p90", "p99", "max"))


def test_period_error_is_the_absolute_deviation_of_each_interval():
    period = 10.0
    jitter = np.array([0.0, 0.3, -0.2, 0.0, 1.5, 0.0])
    stamps = np.arange(jitter.size) * period + jitter
    # intervals 10.3, 9.5, 10.2, 11.5, 8.5 → errors 0.3, 0.5, 0.2, 1.5, 1.5
    np.testing.assert_allclose(period_errors(stamps, period), [0.3, 0.5, 0.2, 1.5, 1.5], atol=1e-12)
    # a perfectly paced clock with a constant offset has zero error; NaN stamps are skipped
    np.testing.assert_allclose(period_errors(1e9 + np.arange(50) * period, period), 0.0, atol=1e-6)
    assert period_errors([5.0], period).size == 0
    np.testing.assert_allclose(period_errors([0.0, float("nan"), 10.0, 20.5], period), [0.0, 0.5])


def test_tick_timer_summary_over_chunk_boundaries():
    timer = TickTimer(period_s=0.01)
    n = 5000  # more than one 4096-row chunk
    rng = np.random.default_rng(2)
    compute_us = rng.uniform(80, 200, n)
    recv = (np.arange(n) * 10_000_000 + rng.normal(0, 20_000, n)).astype(np.int64)  # 10 ms ± 20 µs
    for k in range(n):
        timer.record(k * 10_000, int(recv[k]), int(recv[k] + compute_us[k] * 1e3), int(recv[k] + compute_us[k] * 1e3 + 15_000))
    assert timer.ticks == n and timer.table().shape == (n, 4)
    assert np.array_equal(timer.table()[:, 0], np.arange(n) * 10_000)
    s = timer.summary()
    assert s["ticks"] == n
    assert s["compute_ms"]["p50"] == pytest.approx(np.percentile(np.round(compute_us * 1e3) * 1e-6, 50), abs=1e-6)
    assert s["turnaround_ms"]["p50"] == pytest.approx(s["compute_ms"]["p50"] + 0.015, abs=1e-3)
    expected = np.abs(np.diff(recv * 1e-6) - 10.0)
    assert s["period_error_ms"]["p99"] == pytest.approx(np.percentile(expected, 99), rel=1e-9)
    assert np.array_equal(timer.recent(10), timer.table()[-10:])
    assert np.array_equal(timer.recent(5000 - 4096 + 3), timer.table()[-(5000 - 4096 + 3):])


def test_latency_report_from_timing_files(tmp_path):
    rtt_us = [200.0, 250.0, float("nan"), 300.0, 1000.0]
    send_ns = [0, 10_000_000, 20_100_000, 30_000_000, 40_000_000]
    with open(tmp_path / "plant_timing.csv", "w") as fh:
        fh.write("tick,t_us,send_ns,reply_ns,rtt_us,deadline_ns,late_us,deadline_miss,resends,step_us\n")
        for k, (rtt, send) in enumerate(zip(rtt_us, send_ns)):
            fh.write(f"{k},{k * 10000},{send},{send + (rtt * 1e3 if rtt == rtt else 0)},{rtt},{send},0,"
                     f"{int(rtt != rtt)},0,100\n")
    with open(tmp_path / "autopilot_timing.csv", "w") as fh:
        fh.write("t_us,recv_ns,computed_ns,reply_ns,compute_us,reply_us\n")
        for k, c in enumerate((100.0, 110.0, 120.0, 130.0, 140.0)):
            fh.write(f"{k * 10000},0,0,0,{c},{c + 10}\n")
    r = latency_report(tmp_path, period_ms=10.0)
    assert r["ticks"] == 5 and r["deadline_misses"] == 1
    assert r["rtt_ms"]["p50"] == pytest.approx(0.275) and r["rtt_ms"]["max"] == pytest.approx(1.0)
    assert r["compute_ms"]["p50"] == pytest.approx(0.12)
    # intervals 10, 10.1, 9.9, 10 ms → errors 0, 0.1, 0.1, 0
    assert r["period_error_ms"]["max"] == pytest.approx(0.1) and r["period_error_ms"]["p50"] == pytest.approx(0.05)


def test_sitl_latency_command_flies_in_real_time_and_writes_its_report(tmp_path, capsys):
    out = tmp_path / "lat"
    assert sitl_main(["latency", "--duration", "2", "--out", str(out)]) == 0
    report = json.loads((out / "latency.json").read_text())
    assert report["ticks"] == 200
    for key in ("rtt_ms", "compute_ms", "period_error_ms"):
        assert set(report[key]) >= {"p50", "p90", "p99", "max"}
        assert 0.0 <= report[key]["p50"] <= report[key]["p99"] <= report[key]["max"]
    assert report["rtt_ms"]["n"] >= 190 and report["compute_ms"]["n"] >= 190
    assert report["compute_ms"]["p50"] < report["rtt_ms"]["p50"]  # the round trip contains the compute
    assert (out / "latency.png").stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert '"deadline_misses"' not in printed  # a summary, not raw JSON
    for what, *_ in TARGETS:  # every README target, measured, with its verdict
        assert re.search(rf"{re.escape(what)}\s+\S+.*\s(ok|MISSED)$", printed, re.M), what
    assert re.search(r"^\d of 4 targets met", printed, re.M)
    assert [t["what"] for t in report["targets"]] == [t[0] for t in TARGETS]
    assert sitl_main(["latency", "--duration", "0.5", "--out", str(tmp_path / "lat2"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ticks"] == 50
    plant = json.loads((out / "plant_summary.json").read_text())
    assert plant["mode"] != "lockstep"
