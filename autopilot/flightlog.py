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
reply has been sent and written every ``flush_rows`` rows. The writer is :class:`sitl_common.logfile.CsvLog`
(the plant's too): a write error disables the log with one warning line, the flight goes on.
"""

from __future__ import annotations

from pathlib import Path

from autopilot.control.types import CHANNELS, Command, Measurement, Reference
from sitl_common.logfile import CsvLog, Emit

_XYZ = ("x", "y", "z")

#: Integer columns come first (formatted with %d), then floats (%.9g: exact for the float32 wire values).
INT_COLUMNS = ("t_us", "armed", "valid")
FLOAT_COLUMNS = (
    "ref_x_m", "ref_y_m", "ref_z_m",
    "ref_vx_mps", "ref_vy_mps", "ref_vz_mps",
    "ref_ax_mps2", "ref_ay_mps2", "ref_az_mps2",
    "ref_yaw_rad", "ref_yaw_rate_rad_s", "ref_yaw_acc_rad_s2",
    *(f"meas_{a}_m" for a in _XYZ),
    "meas_roll_rad", "meas_pitch_rad", "meas_yaw_rad",
    *(f"meas_gyro_{a}_rad_s" for a in _XYZ),
    *(f"meas_acc_{a}_mps2" for a in _XYZ),
    *(f"z1_{c}" for c in CHANNELS),  # estimated output (m, rad)
    *(f"z2_{c}" for c in CHANNELS),  # estimated rate (m/s, rad/s)
    *(f"z3_{c}" for c in CHANNELS),  # estimated total disturbance (m/s², rad/s²)
    *(f"nominal_input_{c}" for c in CHANNELS),
    *(f"sigma_{c}" for c in CHANNELS),
    *(f"gain_k1_{c}" for c in CHANNELS),
    "thrust_n", "torque_roll_nm", "torque_pitch_nm", "torque_yaw_nm",
    *(f"motor{i}_rad_s" for i in range(1, 5)),
    "desired_roll_rad", "desired_pitch_rad",
)
AUTOPILOT_COLUMNS = INT_COLUMNS + FLOAT_COLUMNS

_NAN = float("nan")
_NAN3 = (_NAN,) * 3
_NO_REFERENCE = (_NAN,) * 12
_NO_MEASUREMENT = (_NAN,) * 12
_NO_COMMAND = (_NAN,) * (6 * 6 + 4 + 4 + 2)


def reference_values(ref: Reference | None) -> tuple:
    if ref is None:
        return _NO_REFERENCE
    return (*ref.position_ned_m, *ref.velocity_ned_mps, *ref.acceleration_ned_mps2,
            float(ref.yaw_rad), float(ref.yaw_rate_rad_s), float(ref.yaw_acc_rad_s2))


def measurement_values(meas: Measurement | None) -> tuple:
    if meas is None:
        return _NO_MEASUREMENT
    gyro = _NAN3 if meas.gyro_rad_s is None else meas.gyro_rad_s
    accel = _NAN3 if meas.accel_mps2 is None else meas.accel_mps2
    return (*meas.position_ned_m, *meas.euler_rad, *gyro, *accel)


def command_values(cmd: Command | None) -> tuple:
    if cmd is None:
        return _NO_COMMAND
    d = cmd.diagnostics
    return (*d.z1, *d.z2, *d.z3, *d.nominal_input, *d.sigma, *d.gain_k1, float(cmd.thrust_n), *cmd.torque_nm,
            *cmd.motor_speeds_rad_s,
            float(d.desired_roll_rad), float(d.desired_pitch_rad))


def autopilot_row(t_us: int, armed: bool, valid: bool, ref: Reference | None, meas: Measurement | None,
                  cmd: Command | None) -> tuple:
    """One row of :data:`AUTOPILOT_COLUMNS` (``None`` parts become NaN)."""
    return (t_us, int(armed), int(valid), *reference_values(ref), *measurement_values(meas), *command_values(cmd))


class FlightLog(CsvLog):
    """``autopilot.csv``: :func:`autopilot_row` rows under :data:`AUTOPILOT_COLUMNS`."""

    def __init__(self, path: str | Path, flush_rows: int = 500, emit: Emit | None = None) -> None:
        super().__init__(path, AUTOPILOT_COLUMNS, flush_rows, eager=True, float_format="%.9g",
                         n_int_columns=len(INT_COLUMNS), emit=emit)

    def log_tick(self, t_us: int, armed: bool, valid: bool, ref: Reference | None, meas: Measurement | None,
                 cmd: Command | None) -> None:
        self.append(autopilot_row(t_us, armed, valid, ref, meas, cmd))


__all__ = ["AUTOPILOT_COLUMNS", "INT_COLUMNS", "FLOAT_COLUMNS", "autopilot_row", "CsvLog", "FlightLog"]
