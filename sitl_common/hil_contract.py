"""The HIL contract's MAVLink 2 messages (docs/hil-contract.md): the wire layouts both processes read and write.

The plant and the autopilot share nothing but this contract; each side takes the field offsets it needs
from these layouts (``Layout.index``).
"""

from __future__ import annotations

from sitl_common.mavlink_wire import layout, mavlink

ATTITUDE = layout(mavlink.MAVLINK_MSG_ID_ATTITUDE)
ODOMETRY = layout(mavlink.MAVLINK_MSG_ID_ODOMETRY)
HIL_GPS = layout(mavlink.MAVLINK_MSG_ID_HIL_GPS)
HIL_SENSOR = layout(mavlink.MAVLINK_MSG_ID_HIL_SENSOR)
HIL_ACTUATOR_CONTROLS = layout(mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS)
HEARTBEAT = layout(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
NAMED_VALUE_INT = layout(mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT)

#: HIL_SENSOR.fields_updated bit 31 (HIL_SENSOR_UPDATED_RESET, "full reset performed in sim"): set on tick 0
#: of every flight the plant starts — its restart marker (docs/hil-contract.md §Time and restarts).
SENSOR_RESET_FLAG = mavlink.HIL_SENSOR_UPDATED_RESET
#: NAMED_VALUE_INT name of the plant's held-tick report (free-running real time): ``value`` = ticks flown so
#: far with a held command, ``time_boot_ms`` = the tick it comes with (docs/hil-contract.md §Clocks).
HELD_TICKS_NAME = b"SIM_HELD"

__all__ = ["ATTITUDE", "ODOMETRY", "HIL_GPS", "HIL_SENSOR", "HIL_ACTUATOR_CONTROLS", "HEARTBEAT", "NAMED_VALUE_INT",
           "SENSOR_RESET_FLAG", "HELD_TICKS_NAME"]
