"""The plant's clocks against slow autopilots (docs/hil-contract.md §Clocks), real processes over UDP.

- paced lockstep (``sitl up``'s default): a reply slower than a tick slows simulated time down — every
  tick flown with its own reply, ticks counted late, the speed factor achieved reported;
- free-running real time (timing tests): a reply after its deadline is a held tick, applied when it
  arrives (as PX4's simulators do: the latest actuator message is what flies), and the held ticks are
  reported to the autopilot (NAMED_VALUE_INT ``SIM_HELD``); a run of them gives one warning line on both
  sides and is counted.
"""

from __future__ import annotations

import heapq
import json
import os
import signal
import threading
import time

import numpy as np

from gcs_tools.launch import TwoProcessFlight
from test_plant_link import (HOVER_FRACTION, PERIOD_US, Autopilot, PlantProcess, cycling_fraction, load_csv,
                             recent_reply)


class SlowAutopilot(threading.Thread):
    """Answers every HIL_SENSOR ``delay_s`` after it arrived (a schedule, not a sleep: no drift), with
    ``fraction(k)`` on all four motors for the k-th tick; collects the plant's SIM_HELD reports."""

    def __init__(self, plant_address, delay_s: float, fraction=lambda k: HOVER_FRACTION):
        super().__init__(daemon=True)
        self.ap = Autopilot(plant_address)
        self.delay_s, self.fraction = delay_s, fraction
        self.sensor_times: list[int] = []
        self.held_reports: list[tuple[int, int]] = []  # (time_boot_ms, value)
        self.halt = threading.Event()

    def run(self) -> None:
        self.ap.heartbeat()
        due: list[tuple[float, int, int]] = []
        while not self.halt.is_set():
            timeout = 0.2 if not due else max(0.0, due[0][0] - time.monotonic())
            m = self.ap.recv(timeout)
            now = time.monotonic()
            while due and due[0][0] <= now:
                _, t_us, k = heapq.heappop(due)
                self.ap.reply(t_us, (self.fraction(k),) * 4)
            if m is None:
                continue
            if m.get_type() == "NAMED_VALUE_INT" and m.name == "SIM_HELD":
                self.held_reports.append((m.time_boot_ms, m.value))
            elif m.get_type() == "HIL_SENSOR":
                if m.time_usec in self.sensor_times:
                    continue  # a resend
                self.sensor_times.append(m.time_usec)
                heapq.heappush(due, (now + self.delay_s, m.time_usec, len(self.sensor_times) - 1))

    def finish(self) -> None:
        self.halt.set()
        self.join(5)
        self.ap.close()


def test_paced_lockstep_slows_simulated_time_instead_of_holding(tmp_path):
    log_dir = tmp_path / "logs"
    with PlantProcess("--paced", "--duration", "1", "--log-dir", str(log_dir), "--wind-intensity", "none") as plant:
        flyer = SlowAutopilot(plant.address, delay_s=0.02, fraction=cycling_fraction)  # two ticks' worth per reply
        flyer.start()
        assert plant.wait(30) == 0
        flyer.finish()
    summary = json.loads((log_dir / "plant_summary.json").read_text())
    print("\n".join(line for line in plant.lines if "speed factor" in line or "summary" in line))
    assert summary["mode"] == "paced" and summary["ticks"] == 100
    assert summary["held_ticks"] == 0 and summary["deadline_misses"] == 0 and summary["late_replies"] == 0
    assert summary["late_ticks"] >= 90 and summary["speed_factor"] == 1.0
    assert 0.2 < summary["speed_factor_achieved"] < 0.7  # ~0.5: 20 ms per 10 ms tick
    data = load_csv(log_dir / "plant.csv")
    assert np.array_equal(data["t_us"], np.arange(100) * PERIOD_US) and np.all(data["held"] == 0)
    expected = np.array([cycling_fraction(k) for k in range(100)], dtype=np.float32) * 1000.0  # each tick its own reply
    np.testing.assert_allclose(data["cmd1_rad_s"], expected, rtol=1e-6)
    assert "paced lockstep, speed factor 1" in plant.output()


def test_realtime_flies_late_replies_on_arrival_and_reports_held_ticks(tmp_path):
    log_dir = tmp_path / "logs"
    with PlantProcess("--realtime", "--duration", "2", "--log-dir", str(log_dir), "--wind-intensity", "none",
                      "--peer-timeout", "5") as plant:
        flyer = SlowAutopilot(plant.address, delay_s=0.015, fraction=cycling_fraction)  # always half a tick late
        flyer.start()
        assert plant.wait(30) == 0
        flyer.finish()
    summary = json.loads((log_dir / "plant_summary.json").read_text())
    data = load_csv(log_dir / "plant.csv")
    held = data["held"] == 1
    assert summary["held_ticks"] == int(held.sum()) >= 150 and summary["late_replies"] >= 100
    # PX4's simulators fly an actuator message from its arrival on: every reply here comes after its tick's
    # deadline, so without applying late replies nothing would ever be flown but the initial zeros; with
    # it, each tick flies the reply to a tick just before it (the previous one on a quiet machine)
    cmd = data["cmd1_rad_s"]
    flown = [recent_reply(cmd[k], k) for k in range(10, data.shape[0])]
    assert sum(j is not None for j in flown) > 0.8 * len(flown), flown
    print(f"held ticks flying the previous tick's reply: {sum(j == k for k, j in enumerate(flown, 9))} "
          f"of {len(flown)}")
    # the held ticks were reported with the ticks, as a count that only grows
    values = [v for _, v in flyer.held_reports]
    assert len(values) > 20 and values == sorted(values) and values[-1] <= summary["held_ticks"]
    assert summary["held_runs"] >= 1 and summary["max_held_run"] >= 100
    out = plant.output()
    assert out.count("ticks in a row flown with a held command") == summary["held_runs"]


def test_a_stalled_autopilot_in_real_time_is_told_and_warns(tmp_path):
    """SIGSTOP the real autopilot for 0.3 s in a real-time flight: the plant holds ~30 ticks and warns; the
    autopilot, back, counts the reported run and warns once (its commander's failsafe hooks in there)."""
    calm = {"wind": {"intensity": "none", "mean_ned_mps": [0.0, 0.0, 0.0]}}
    with TwoProcessFlight(tmp_path, seed=3, duration_s=3.0, realtime=True, plant_overrides=calm) as flight:
        time.sleep(1.5)
        os.kill(flight.autopilot.pid, signal.SIGSTOP)
        time.sleep(0.3)
        os.kill(flight.autopilot.pid, signal.SIGCONT)
        art = flight.wait()
    plant, autopilot = art.summaries()
    link = autopilot["link"]
    print(f"plant held {plant['held_ticks']} (longest run {plant['max_held_run']}), late replies applied "
          f"{plant['late_replies']}; autopilot told of {link['held_ticks']}, longest run {link['max_held_run']}")
    assert plant["held_ticks"] >= 20 and plant["held_runs"] >= 1 and plant["max_held_run"] >= 20
    assert link["held_ticks"] >= 20 and link["held_runs"] >= 1 and link["max_held_run"] >= 10
    assert link["resets"] == 0
    assert "ticks in a row with a held command" in art.autopilot_log.read_text()
    assert "ticks in a row flown with a held command" in art.plant_log.read_text()
