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

__all__ = ["ATTITUDE", "ODOMETRY", "HIL_GPS", "HIL_SENSOR", "HIL_ACTUATOR_CONTROLS", "HEARTBEAT"]
