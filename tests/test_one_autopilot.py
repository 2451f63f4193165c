"""The plant serves one autopilot per flight (docs/hil-contract.md §Start and peer), real processes over UDP.

A spoofed HEARTBEAT and a second autopilot started by mistake cannot take the vehicle from the autopilot
flying it: the flight is exactly the undisturbed one. Only when that autopilot falls silent (killed) for
``link.takeover_silence_s`` does the other one take over, once.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.launch import AUTOPILOT_READY, TwoProcessFlight, fly_two_process, kill_group, spawn_logged, wait_ready

SEED = 6


def test_a_spoof_and_a_second_autopilot_cannot_steal_the_vehicle(tmp_path):
    reference = fly_two_process(tmp_path / "reference", seed=SEED, duration_s=4.0)
    # long enough that a stall of the flying autopilot on a loaded machine (a CPU hog on every core: 0.5 s
    # happens) is no silence
    silence_s = 2.0
    silence = {"link": {"takeover_silence_s": silence_s}}
    second_log = tmp_path / "second.log"
    second = None
    with TwoProcessFlight(tmp_path / "flight", seed=SEED, duration_s=4.0, paced=True,
                          plant_overrides=silence) as flight:
        plant_address = ("127.0.0.1", flight.artifacts.plant_port)
        spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # one forged autopilot HEARTBEAT
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        spoof.sendto(mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 128, 0,
                                          mavlink.MAV_STATE_ACTIVE).pack(mav), plant_address)
        spoof.close()
        second = spawn_logged(["-m", "autopilot", "--plant", f"127.0.0.1:{plant_address[1]}", "--bind",
                               "127.0.0.1:0", "--scenario", "paper", "--no-gcs", "--no-zenoh", "--log-dir",
                               str(tmp_path / "second")], second_log)
        try:
            second_port = int(wait_ready(second, second_log, AUTOPILOT_READY, "second autopilot").group(2))
            time.sleep(1.0)  # both autopilots talk to the plant (the second one HEARTBEATs every 20 ms)
            os.kill(flight.autopilot.pid, signal.SIGKILL)  # the flying one dies: silence
            assert flight.plant.wait(timeout=30) == 0
            second.send_signal(signal.SIGTERM)
            assert second.wait(timeout=10) == 0
        finally:
            kill_group(second)
    art = flight.artifacts
    out = art.plant_log.read_text()
    takeovers = re.findall(r"autopilot at 127\.0\.0\.1:(\d+) takes over from .* \(silent for ([\d.]+) s\)", out)
    assert len(takeovers) == 1 and int(takeovers[0][0]) == second_port and float(takeovers[0][1]) >= silence_s
    plant, _ = art.summaries()
    assert plant["bad_input"]["not_peer_heartbeat"] >= 20  # the spoof and the second autopilot, dropped
    assert plant["ticks"] == 400 and plant["held_ticks"] == 0
    # until the first autopilot died (> 1 s in), the flight was exactly the undisturbed one
    rows = 100 + 1
    flown = (art.out_dir / "plant.csv").read_bytes().splitlines()[:rows]
    assert flown == (reference.out_dir / "plant.csv").read_bytes().splitlines()[:rows]
    assert "physics reset" not in second_log.read_text()  # it took the flight over where it was
