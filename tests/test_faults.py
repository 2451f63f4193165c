"""One behaviour per fault, on every path (docs/commander.md, "Faults"): the same faults injected into a scripted
flight (the paper's scenario in Offboard) and a ground-station flight (takeoff, Hold) give the same reaction,
because both run the one vehicle core. Flown in-process through that core (gcs_tools.inprocess.InProcessFlight);
the two-process versions of the sensor and restart faults are in tests/test_autopilot_link.py,
tests/test_hil_faults.py and tests/test_one_autopilot.py.

| fault                                    | reaction                                                            |
| ---------------------------------------- | ------------------------------------------------------------------- |
| samples lost, shorter than the timeout   | the last command held                                               |
| samples lost for failsafe.sensor_timeout_s | in the air: open-loop descent (Descend), then closed-loop Land when samples return |
| controller output non-finite             | never flown: the last command held, one STATUSTEXT; lasting the timeout: Descend |
| controller raises                        | the same; working again (it is still run, output discarded): Land   |
| plant restart (its marker)               | a new vehicle, disarmed; a scripted scenario starts over            |
"""

from __future__ import annotations

import math

import pytest

from autopilot.config import load_config
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.types import Output
from gcs_tools.inprocess import InProcessFlight
from sitl_plant.config import load_config as plant_config

PATHS = ("scripted", "ground-station")


class FaultyController:
    """The real controller, made to fail on demand: ``mode`` "nan" returns non-finite motor speeds, "raise"
    raises (a bug), None passes through."""

    def __init__(self, real, mode=None):
        self.real, self.mode = real, mode

    def __getattr__(self, name):
        return getattr(self.real, name)

    def update(self, t, meas, ref):
        cmd = self.real.update(t, meas, ref)
        if self.mode == "nan":
            cmd.motor_speeds_rad_s = (math.nan,) * 4
        elif self.mode == "raise":
            raise RuntimeError("injected controller bug")
        return cmd


def fly_to_hover(path: str) -> tuple[InProcessFlight, list[str]]:
    """A flight in the air and settled, on one of the two paths; the process log lines it wrote."""
    lines: list[str] = []
    pc = plant_config(overrides={"wind": {"intensity": "none", "mean_ned_mps": [0.0, 0.0, 0.0]}})
    config = load_config(overrides={"run": {"scenario": "paper" if path == "scripted" else "none"},
                                    "commander": {"disarm_preflight_s": 0.0}})
    flight = InProcessFlight(pc, config, keep_ticks=False)
    flight.core._log, flight.core._log_severity = lines.append, 7  # the process log, every message (as PX4's console)
    for _ in range(50):
        flight.tick()
    c = flight.core.vehicle.commander
    if path == "ground-station":
        assert c.arm() == 0 and c.takeoff(3.0) == 0
    for _ in range(700):  # 7 s: climbed and flying (the paper's hover at 2 m, or the takeoff to 3 m)
        flight.tick()
    assert c.in_air and flight.core.vehicle.setpoint.output is Output.CLOSED_LOOP
    return flight, lines


def _motors(flight):
    return tuple(flight.core.vehicle._motors)


@pytest.mark.parametrize("path", PATHS)
def test_short_sample_loss_holds_the_last_command_then_flies_on(path):
    flight, _ = fly_to_hover(path)
    mode = flight.core.vehicle.commander.mode
    before = _motors(flight)
    for _ in range(20):  # 0.2 s, under the 0.5 s timeout
        flight.tick(sensors_ok=False)
        assert _motors(flight) == before
    for _ in range(100):
        flight.tick()
    assert flight.core.vehicle.commander.mode is mode and flight.core.vehicle.commander.in_air


@pytest.mark.parametrize("path", PATHS)
def test_sensor_timeout_descends_open_loop_then_lands_when_samples_return(path):
    flight, lines = fly_to_hover(path)
    v = flight.core.vehicle
    for _ in range(60):  # 0.6 s
        flight.tick(sensors_ok=False)
    assert v.commander.mode is FlightMode.DESCEND and v.setpoint.output is Output.OPEN_LOOP
    m = _motors(flight)
    assert m[0] == m[1] == m[2] == m[3] > 0.0  # level, collective thrust only
    assert "[critical] Failsafe: sensor data lost, descending" in lines
    for _ in range(50):
        flight.tick()
    assert v.commander.mode is FlightMode.LAND and v.setpoint.output is Output.CLOSED_LOOP  # closed loop again


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("fault", ("nan", "raise"))
def test_a_failing_controller_never_reaches_the_motors_and_a_lasting_fault_descends(path, fault):
    flight, lines = fly_to_hover(path)
    v = flight.core.vehicle
    held = _motors(flight)
    v.controller = FaultyController(v.controller, fault)
    for _ in range(20):  # 0.2 s: the last good command held
        flight.tick()
        assert _motors(flight) == held and all(math.isfinite(w) for w in _motors(flight))
    name = "ArithmeticError" if fault == "nan" else "RuntimeError"
    assert f"[critical] Controller fault: {name}" in lines
    for _ in range(40):  # past the timeout: the control-loss failsafe
        flight.tick()
    assert v.commander.mode is FlightMode.DESCEND and v.setpoint.output is Output.OPEN_LOOP
    assert "[critical] Failsafe: control output lost, descending" in lines
    assert all(math.isfinite(w) for w in _motors(flight))


@pytest.mark.parametrize("path", PATHS)
def test_a_controller_that_works_again_lands_under_closed_loop_control(path):
    flight, lines = fly_to_hover(path)
    v = flight.core.vehicle
    v.controller = faulty = FaultyController(v.controller, "nan")
    for _ in range(60):
        flight.tick()
    assert v.commander.mode is FlightMode.DESCEND
    faulty.mode = None  # the fault clears: observed working again while descending
    for _ in range(20):
        flight.tick()
    assert v.commander.mode is FlightMode.LAND and v.setpoint.output is Output.CLOSED_LOOP
    assert "[info] Control output regained" in lines


@pytest.mark.parametrize("path", PATHS)
def test_a_plant_restart_gives_a_new_disarmed_vehicle_and_a_scenario_starts_over(path):
    flight, _ = fly_to_hover(path)
    old = flight.core.vehicle
    flight.restart_plant()
    flight.tick()
    v = flight.core.vehicle
    assert v is not old and flight.core.resets == 1
    if path == "scripted":  # the commander arms it again and the scenario flies from t = 0
        assert v.commander.armed and v.commander.mode is FlightMode.OFFBOARD
        assert v.commander.scenario_time_s == pytest.approx(0.0)
    else:  # nothing re-arms a ground-station flight: on the ground, waiting
        assert not v.commander.armed and v.setpoint.output is Output.OFF
