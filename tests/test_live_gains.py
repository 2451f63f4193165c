"""A live gain change (PARAM_SET) rebuilds the controller through its own state API (export_state/import_state):
observers, adaptive gains, super-twisting integrals, command filters, desired attitude and clock carry over, so
the estimate does not restart and the command does not step. These tests fail if any of that is dropped."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.config import load_config
from autopilot.control.controllers import make_controller
from autopilot.control.state import StateMismatch
from gcs_tools.inprocess import InProcessFlight
from sitl_plant.config import load_config as plant_config


def _paper_flight(controller: str, seconds: float = 8.0) -> InProcessFlight:
    """The paper's scenario in its severe turbulence: adaptive gains well above their minimum, filters moving."""
    flight = InProcessFlight(plant_config(), load_config(overrides={"controller": {"name": controller},
                                                                    "run": {"scenario": "paper"}}), keep_ticks=False)
    for _ in range(int(seconds * 100)):
        flight.tick()
    return flight


@pytest.mark.parametrize("controller", ("fxteso-asmc", "neso-asmc"))
def test_a_gain_change_keeps_every_piece_of_dynamic_state(controller):
    flight = _paper_flight(controller)
    v = flight.core.vehicle
    old = v.controller
    gains = [ch.law.gain for ch in old.position.channels + old.attitude.channels]
    k_min = [(ch.law.k1 if hasattr(ch.law, "k1") else ch.law.zeta1).k_min
             for ch in old.position.channels + old.attitude.channels]
    assert any(g > m * 1.5 for g, m in zip(gains, k_min)), (gains, k_min)  # adapted: a drop would show
    assert any(abs(f.r_dot) > 1e-4 for f in old.attitude.filters)  # the command filters are moving
    before = old.export_state()
    lam = list(v.config.asmc.lam)
    lam[0] *= 1.2  # a live PARAM_SET of λ_x (what params.py hands the vehicle)
    v.reconfigure(dataclasses.replace(v.config, asmc=dataclasses.replace(v.config.asmc, lam=tuple(lam))))
    v.after_tick()
    new = v.controller
    assert new is not old and new.position.channels[0].lam == pytest.approx(lam[0]) and v.rebuilds == 1
    assert new.export_state() == before  # observers, gains, integrals, filters, attitude, clock: all carried
    assert [ch.law.gain for ch in new.position.channels + new.attitude.channels] == gains
    assert [(f.r, f.r_dot) for f in new.attitude.filters] == [(f.r, f.r_dot) for f in old.attitude.filters]


def test_the_command_does_not_step_across_a_gain_change():
    """The same flight flown on with and without a (tiny) gain change: the next commands agree closely."""
    a, b = _paper_flight("fxteso-asmc"), _paper_flight("fxteso-asmc")
    v = b.core.vehicle
    k2 = list(v.config.asmc.k2)
    k2[2] *= 1.001
    v.reconfigure(dataclasses.replace(v.config, asmc=dataclasses.replace(v.config.asmc, k2=tuple(k2))))
    for flight in (a, b):
        flight.tick()
    np.testing.assert_allclose(b.core.vehicle._motors, a.core.vehicle._motors, rtol=1e-3)


def test_a_state_that_does_not_fit_is_refused_whole():
    config = load_config()
    fx = _paper_flight("fxteso-asmc", 2.0).core.vehicle.controller  # flown: its clock and gains differ
    neso = make_controller("neso-asmc", config)
    state = fx.export_state()
    before = neso.export_state()
    with pytest.raises(StateMismatch):
        neso.import_state(state)
    assert neso.export_state() == before  # nothing half-imported
