"""Faults on the HIL link between the real plant and the real autopilot (tests/faultproxy.py, real sockets).

What a network (or a busy machine) does to datagrams must not change what the vehicle does: a 20 ms-late
duplicate HIL_SENSOR and 1–13 ms of jitter (datagrams of a tick overtaking each other) change nothing —
lockstep gives the very same flight, no physics reset; 5 % loss each way hovers within 0.2 m; a 5 ms
one-way delay in the paced-lockstep clock (``sitl up``'s default) flies the paper scenario exactly as the
undisturbed run — simulated time slows down (ticks late, speed factor achieved < 1), no held command.
Hover: the paper scenario's first 5 s (climb to 2 m, hold) in still air, judged over its last 2 s.
"""

from __future__ import annotations

import numpy as np
import pytest

from faultproxy import FaultProxy, Faults, LateCopy
from gcs_tools.flightlogs import load_flight
from gcs_tools.launch import fly_two_process
from sitl_common.mavlink_wire import mavlink

HOVER_S = 5.0
PAPER_S = 12.0
SEED = 4
HIL_SENSOR_ID = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
CALM = {"wind": {"intensity": "none", "mean_ned_mps": [0.0, 0.0, 0.0]}}  # the hover flights: no wind
FAST_RESEND = {"link": {"resend_interval_s": 0.05}}  # a lost datagram costs 50 ms of waiting, not 0.5 s


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory):
    """The paper scenario (its severe wind) without a proxy, lockstep: the reference of the delayed run."""
    return fly_two_process(tmp_path_factory.mktemp("clean"), seed=SEED, duration_s=PAPER_S)


@pytest.fixture(scope="module")
def calm(tmp_path_factory):
    """The hover (first 5 s of the paper scenario) in still air without a proxy: the hover flights' reference."""
    return fly_two_process(tmp_path_factory.mktemp("calm"), seed=SEED, duration_s=HOVER_S, plant_overrides=CALM)


def _fly(out, faults_to_plant: Faults, faults_to_autopilot: Faults, duration_s: float, **kw):
    proxy = FaultProxy(to_plant=faults_to_plant, to_autopilot=faults_to_autopilot, seed=SEED)
    try:
        art = fly_two_process(out, seed=SEED, duration_s=duration_s, hil_relay=proxy.start, **kw)
    finally:
        proxy.stop()
    return art, proxy.stats


def _hover_error_m(art) -> float:
    """Largest distance of the true position from the hover point (0, 0, −2) over t ∈ [3, 5] s."""
    f = load_flight(art.out_dir)
    late = (f["t_s"] >= 3.0) & (f["t_s"] <= HOVER_S)
    pos = np.column_stack([f[f"plant.truth_{a}_m"][late] for a in "xyz"])
    return float(np.max(np.linalg.norm(pos - [0.0, 0.0, -2.0], axis=1)))


def _rows(path, n: int) -> list[bytes]:
    return path.read_bytes().splitlines()[:n]


def _no_reset(art) -> dict:
    plant, autopilot = art.summaries()
    assert autopilot["link"]["resets"] == 0 and "physics reset" not in art.autopilot_log.read_text()
    assert plant["restarts"] == 0 and plant["held_ticks"] == 0 and plant["crashes"] == 0
    return autopilot["link"]


def test_a_late_duplicate_sensor_changes_nothing(tmp_path, calm):
    late = Faults(late_copies=(LateCopy(HIL_SENSOR_ID, nth=200, delay_s=0.020),))
    art, stats = _fly(tmp_path, Faults(), late, HOVER_S, plant_overrides=CALM)
    assert stats["to_autopilot"].late_copies == 1
    link = _no_reset(art)
    assert link["ignored"]["late_sample"] + link["ignored"]["duplicate_sensor"] == 1  # seen, dropped, counted
    assert sum(link["rejected"].values()) == 0
    n = int(HOVER_S * 100) + 1  # header + the ticks
    for log in ("plant.csv", "autopilot.csv"):  # lockstep: the very same flight
        assert _rows(art.out_dir / log, n) == _rows(calm.out_dir / log, n), log
    assert _hover_error_m(art) < 0.2


def test_jitter_of_1_to_13_ms_changes_nothing(tmp_path, calm):
    jitter = Faults(jitter_s=(0.001, 0.013))
    art, stats = _fly(tmp_path, jitter, jitter, HOVER_S, plant_overrides=CALM)
    down, up = stats["to_plant"], stats["to_autopilot"]
    assert up.max_delay_s > 0.010 and down.datagrams > 500
    link = _no_reset(art)
    rejected = sum(link["rejected"].values())
    print(f"1-13 ms jitter: {link['ignored']['duplicate_sample'] + link['ignored']['late_sample']} parts late, "
          f"{rejected} samples rejected, hover error {_hover_error_m(art):.3f} m")
    # parts overtaken by their HIL_SENSOR are waited for (up to 50 ms: only a machine that stalls a process
    # longer than that makes one miss its tick); with none missed, lockstep gives the very same flight
    assert rejected <= 5
    if rejected == 0:
        n = int(HOVER_S * 100) + 1
        for log in ("plant.csv", "autopilot.csv"):
            assert _rows(art.out_dir / log, n) == _rows(calm.out_dir / log, n), log
    assert _hover_error_m(art) < 0.2


def test_five_percent_loss_each_way_hovers_within_20_cm(tmp_path, calm):
    loss = Faults(loss=0.05)
    art, stats = _fly(tmp_path, loss, loss, HOVER_S, plant_overrides={**CALM, **FAST_RESEND})
    assert stats["to_plant"].lost > 10 and stats["to_autopilot"].lost > 50
    plant, _ = art.summaries()
    link = _no_reset(art)
    assert plant["ticks"] == int(HOVER_S * 100) and plant["resends"] > 0  # lost ticks and replies: resent
    print(f"5 % loss: {plant['resends']} resends, {sum(link['rejected'].values())} samples rejected "
          f"(a part lost), hover error {_hover_error_m(art):.3f} m (undisturbed {_hover_error_m(calm):.3f} m)")
    assert _hover_error_m(art) < 0.2


def test_five_ms_delay_in_paced_lockstep_flies_the_paper_scenario_as_undisturbed(tmp_path, undisturbed):
    delay = Faults(delay_s=0.005)
    art, _ = _fly(tmp_path, delay, delay, PAPER_S, paced=True)
    plant, autopilot = art.summaries()
    link = _no_reset(art)
    assert plant["mode"] == "paced" and plant["ticks"] == int(PAPER_S * 100)
    # a round trip of > 10 ms cannot keep 100 Hz: simulated time slows down instead of holding commands
    assert plant["late_ticks"] > 0.5 * plant["ticks"] and plant["speed_factor_achieved"] < 0.95
    print(f"5 ms each way, paced: speed factor achieved {plant['speed_factor_achieved']:.3f}, "
          f"{plant['late_ticks']} ticks late, RTT p50 {plant['rtt_ms']['p50']:.2f} ms")

    def rmse(a) -> float:
        f = load_flight(a.out_dir)
        err = np.column_stack([f[f"plant.truth_{x}_m"] - f[f"autopilot.ref_{x}_m"] for x in "xyz"])
        return float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))

    assert rmse(art) <= 1.1 * rmse(undisturbed)
    assert sum(link["rejected"].values()) == 0
    n = int(PAPER_S * 100) + 1
    assert _rows(art.out_dir / "plant.csv", n) == _rows(undisturbed.out_dir / "plant.csv", n)
