"""The in-process log tables hold the very numbers the CSV rows of the same ticks hold, including ticks that lack
a part (before the first measurement, a sensor dropout): LogLayout.table against LogLayout.row."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.config import load_config as autopilot_config
from autopilot.flightlog import AUTOPILOT_LOG
from gcs_tools.inprocess import InProcessFlight
from sitl_common.logtable import NAN, Group, LogLayout
from sitl_plant.config import load_config as plant_config
from sitl_plant.flightlog import PLANT_LOG


@pytest.fixture(scope="module")
def flight() -> InProcessFlight:
    """1.5 s of the paper flight with the samples of ticks 40-42 and 100 lost (the vehicle gets none)."""
    f = InProcessFlight(plant_config(), autopilot_config())
    for k in range(150):
        f.tick(sensors_ok=k not in (40, 41, 42, 100))
    return f


def _rows(layout: LogLayout, items) -> dict[str, np.ndarray]:
    rows = np.array([layout.row(item) for item in items], dtype=float)
    return {name: rows[:, j] for j, name in enumerate(layout.columns)}


@pytest.mark.parametrize("which", ["autopilot", "plant"])
def test_table_equals_the_csv_rows(flight, which):
    layout, items = (AUTOPILOT_LOG, flight.ticks) if which == "autopilot" else (PLANT_LOG, flight.plant_ticks)
    table, rows = layout.table(items), _rows(layout, items)
    assert set(table) == set(layout.columns)
    for name in layout.columns:
        np.testing.assert_array_equal(table[name], rows[name], err_msg=name)
    if which == "autopilot":  # the lost samples are NaN, the ticks around them are not
        meas_x = table["meas_x_m"]
        assert np.isnan(meas_x[[40, 41, 42, 100]]).all() and np.isfinite(meas_x[[39, 43, 99, 101]]).all()


def test_absent_parts_anywhere():
    """Items lacking the path's part (None) at the start, in the middle and at the end: NaN there, values elsewhere."""
    class Part:
        def __init__(self, k):
            self.ab = (k, -k)

    class Item:
        def __init__(self, part):
            self.part = part

    layout = LogLayout([Group(("a", "b"), lambda r: (NAN, NAN) if r.part is None else r.part.ab, "part.ab")])
    items = [Item(None if k in (0, 3, 4, 9) else Part(k)) for k in range(10)]
    table = layout.table(items)
    expected_a = [np.nan if k in (0, 3, 4, 9) else k for k in range(10)]
    np.testing.assert_array_equal(table["a"], expected_a)
    np.testing.assert_array_equal(table["b"], [-v for v in expected_a])
    assert layout.table([])["a"].shape == (0,)
