"""Start-up of a two-process flight (gcs_tools.launch): order does not matter, a taken port is survived.

- an autopilot started before its plant exists (its HEARTBEATs refused by the empty port) still finds the
  plant when it comes up, and the flight misses no tick;
- the launcher starts plant and autopilot at once on a port it reserved; when that port is taken in
  between, the plant cannot bind and the launcher starts both again on another port.
"""

from __future__ import annotations

import json
import socket

import pytest

import gcs_tools.launch as launch
from gcs_tools.launch import (AUTOPILOT_READY, PLANT_READY, TwoProcessFlight, kill_group, reserve_udp_port,
                              spawn_logged, terminate, wait_ready)


def test_autopilot_started_before_the_plant_connects_and_flies(tmp_path):
    port = reserve_udp_port()
    ap_log, plant_log = tmp_path / "autopilot.log", tmp_path / "plant.log"
    autopilot = spawn_logged(["-m", "autopilot", "--plant", f"127.0.0.1:{port}", "--bind", "127.0.0.1:0",
                              "--scenario", "paper", "--no-gcs", "--no-zenoh", "--log-dir", str(tmp_path)], ap_log)
    plant = None
    try:
        wait_ready(autopilot, ap_log, AUTOPILOT_READY, "autopilot")  # sending HEARTBEATs to nobody
        plant = spawn_logged(["-m", "sitl_plant", "--host", "127.0.0.1", "--port", str(port), "--lockstep",
                              "--duration", "0.5", "--log-dir", str(tmp_path)], plant_log)
        wait_ready(plant, plant_log, PLANT_READY, "sitl-plant")
        assert plant.wait(timeout=60) == 0
        assert terminate(autopilot) == 0
    finally:
        kill_group(plant)
        kill_group(autopilot)
    summary = json.loads((tmp_path / "plant_summary.json").read_text())
    assert summary["ticks"] == 50 and summary["resends"] == 0 and summary["peer_losses"] == 0
    assert not summary["bad_input"]
    ap = json.loads((tmp_path / "autopilot_summary.json").read_text())
    assert ap["link"]["ticks"] == 50 and sum(ap["drops"].values()) == 0
    assert ap["link"]["heartbeats"] >= 2  # at least one refused before the plant, one that started it


def test_launcher_restarts_both_on_another_port_when_the_reserved_one_is_taken(tmp_path, monkeypatch):
    squatter = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    squatter.bind(("127.0.0.1", 0))
    taken = squatter.getsockname()[1]
    offers = [taken]
    monkeypatch.setattr(launch, "reserve_udp_port", lambda: offers.pop() if offers else reserve_udp_port())
    try:
        with TwoProcessFlight(tmp_path, "fxteso-asmc", seed=1, duration_s=0.3) as flight:
            art = flight.wait()
    finally:
        squatter.close()
    assert not offers and art.plant_port != taken
    plant, autopilot = art.summaries()
    assert plant["ticks"] == 30 and autopilot["link"]["ticks"] == 30
    assert "gcs" not in autopilot  # a scripted flight has no ground-station link unless asked


def test_a_given_plant_port_in_use_is_an_error_not_a_retry(tmp_path):
    squatter = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    squatter.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(launch.FlightError, match="cannot listen"):
            TwoProcessFlight(tmp_path, duration_s=0.3, ports=(squatter.getsockname()[1], 0)).start()
    finally:
        squatter.close()
