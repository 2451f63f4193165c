"""The autopilot's columnar flight log ``autopilot.csv`` (one row per HIL tick, buffered writes).

Columns (:data:`AUTOPILOT_COLUMNS`): ``t_us`` (the HIL_SENSOR time the row belongs to, the plant's
clock), ``armed``, ``valid`` (1: the sample was accepted and the controller stepped; 0: rejected and the
previous command held or motors stopped), the reference (position, velocity, acceleration NED, yaw and
its derivatives), the measurements used (position NED, Euler ZYX, gyro, accelerometer), the FxtESO
estimates ``z1``/``z2``/``z3`` per channel (x, y, z, roll, pitch, yaw), the nominal input fed to each
observer, the sliding variables, the adaptive gains, thrust, torques, the four motor commands
(eq 13 numbering) and the desired roll/pitch. Every value is a number (``nan`` where absent), so
``numpy.genfromtxt(path, delimiter=",", names=True)`` or ``pandas.read_csv`` read it directly.

The log holds no wall-clock values, so two lockstep runs with the same seed write identical files
(timing goes to ``autopilot_timing.csv``, see :mod:`autopilot.timing`). Rows are formatted after the
reply has been sent and written every ``flush_rows`` rows.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from autopilot.control.types import CHANNELS
from sitl_common.logfile import CsvLog, Emit
from sitl_common.logtable import NAN, Group, LogLayout

_XYZ = ("x", "y", "z")
_NAN3 = (NAN,) * 3
_NAN4 = (NAN,) * 4
_NAN6 = (NAN,) * 6


def _ref(get: Callable[[Any], tuple], width: int) -> Callable[[Any], tuple]:
    nan = (NAN,) * width
    return lambda r: nan if r.reference is None else get(r.reference)


def _meas(get: Callable[[Any], tuple]) -> Callable[[Any], tuple]:
    return lambda r: _NAN3 if r.measurement is None or get(r.measurement) is None else tuple(get(r.measurement))


def _cmd(get: Callable[[Any], tuple], width: int) -> Callable[[Any], tuple]:
    nan = (NAN,) * width
    return lambda r: nan if r.command is None else get(r.command)


#: ``autopilot.csv``, one row per tick of a :class:`autopilot.core.TickRecord` (t_us, armed, valid, reference,
#: measurement, command): the three integer columns first.
AUTOPILOT_LOG = LogLayout([
    Group(("t_us",), lambda r: (r.t_us,), "t_us"),
    Group(("armed",), lambda r: (int(r.armed),), "armed"),
    Group(("valid",), lambda r: (int(r.valid),), "valid"),
    Group(("ref_x_m", "ref_y_m", "ref_z_m"), _ref(lambda f: tuple(f.position_ned_m), 3), "reference.position_ned_m"),
    Group(("ref_vx_mps", "ref_vy_mps", "ref_vz_mps"), _ref(lambda f: tuple(f.velocity_ned_mps), 3), "reference.velocity_ned_mps"),
    Group(("ref_ax_mps2", "ref_ay_mps2", "ref_az_mps2"), _ref(lambda f: tuple(f.acceleration_ned_mps2), 3), "reference.acceleration_ned_mps2"),
    Group(("ref_yaw_rad", "ref_yaw_rate_rad_s", "ref_yaw_acc_rad_s2"),
          _ref(lambda f: (float(f.yaw_rad), float(f.yaw_rate_rad_s), float(f.yaw_acc_rad_s2)), 3)),
    Group(tuple(f"meas_{a}_m" for a in _XYZ), _meas(lambda m: m.position_ned_m), "measurement.position_ned_m"),
    Group(("meas_roll_rad", "meas_pitch_rad", "meas_yaw_rad"), _meas(lambda m: m.euler_rad), "measurement.euler_rad"),
    Group(tuple(f"meas_gyro_{a}_rad_s" for a in _XYZ), _meas(lambda m: m.gyro_rad_s)),
    Group(tuple(f"meas_acc_{a}_mps2" for a in _XYZ), _meas(lambda m: m.accel_mps2)),
    Group(tuple(f"z1_{c}" for c in CHANNELS), _cmd(lambda c: c.diagnostics.z1, 6), "command.diagnostics.z1"),  # estimated output (m, rad)
    Group(tuple(f"z2_{c}" for c in CHANNELS), _cmd(lambda c: c.diagnostics.z2, 6), "command.diagnostics.z2"),  # its rate (m/s, rad/s)
    Group(tuple(f"z3_{c}" for c in CHANNELS), _cmd(lambda c: c.diagnostics.z3, 6), "command.diagnostics.z3"),  # total disturbance (m/s², rad/s²)
    Group(tuple(f"nominal_input_{c}" for c in CHANNELS), _cmd(lambda c: c.diagnostics.nominal_input, 6),
          "command.diagnostics.nominal_input"),
    Group(tuple(f"sigma_{c}" for c in CHANNELS), _cmd(lambda c: c.diagnostics.sigma, 6), "command.diagnostics.sigma"),
    Group(tuple(f"gain_k1_{c}" for c in CHANNELS), _cmd(lambda c: c.diagnostics.gain_k1, 6), "command.diagnostics.gain_k1"),
    Group(("thrust_n",), _cmd(lambda c: (float(c.thrust_n),), 1), "command.thrust_n"),
    Group(("torque_roll_nm", "torque_pitch_nm", "torque_yaw_nm"), _cmd(lambda c: tuple(c.torque_nm), 3), "command.torque_nm"),
    Group(tuple(f"motor{i}_rad_s" for i in range(1, 5)), _cmd(lambda c: tuple(c.motor_speeds_rad_s), 4), "command.motor_speeds_rad_s"),
    Group(("desired_roll_rad", "desired_pitch_rad"),
          _cmd(lambda c: (float(c.diagnostics.desired_roll_rad), float(c.diagnostics.desired_pitch_rad)), 2)),
], n_int=3)
AUTOPILOT_COLUMNS = AUTOPILOT_LOG.columns


class FlightLog(CsvLog):
    """``autopilot.csv``: rows of :data:`AUTOPILOT_LOG`, one per :class:`autopilot.core.TickRecord`."""

    def __init__(self, path: str | Path, flush_rows: int = 500, emit: Emit | None = None) -> None:
        super().__init__(path, AUTOPILOT_COLUMNS, flush_rows, eager=True, float_format="%.9g",
                         n_int_columns=AUTOPILOT_LOG.n_int, emit=emit)

    def log_tick(self, rec: Any) -> None:
        self.append(AUTOPILOT_LOG.row(rec))


__all__ = ["AUTOPILOT_LOG", "AUTOPILOT_COLUMNS", "FlightLog"]
