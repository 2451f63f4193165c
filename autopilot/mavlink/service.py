"""The one small interface of the autopilot's MAVLink microservices (parameters, missions, commands).

A service is built with ``send(msg, peer)`` and ``mav`` (a pymavlink ``MAVLink`` encoder with
srcSystem=1, srcComponent=1), and exposes:

- ``handles``: the message type names it consumes (``msg.get_type()``);
- ``handle(msg, peer, now_s)``: one incoming message (the host routes by type);
- ``poll(now_s)``: timeouts, retries and paced output, called every loop turn.

A ``peer`` is the ``(host, port)`` the message came from; ``send(msg, None)`` broadcasts to every
ground station the host knows. Services only act on messages addressed to us (target_system 1 or 0,
target_component 1 or 0) and never raise on network input. The autopilot hosts them on its GCS link
(:class:`autopilot.mavlink.gcs.GcsLink`) behind its router (:class:`autopilot.mavlink.router.Router`).
"""

from __future__ import annotations

from typing import Callable, Protocol

from pymavlink.dialects.v20 import common as mavlink2

Peer = tuple[str, int]
SendFn = Callable[[mavlink2.MAVLink_message, "Peer | None"], None]

SYSTEM_ID = 1  #: the autopilot's sysid
COMPONENT_ID = 1  #: the autopilot's compid (MAVSDK and QGC treat only compid 1 as the autopilot)

#: AUTOPILOT_VERSION.capabilities: the one place that says what these services implement (both profiles);
#: a feature adds its bit here when it lands. Parameters use the bytewise encoding (INT32 bits carried in the
#: float field), as PX4 and MAVSDK's non-ArduPilot path expect; offboard setpoints (SetpointService) take
#: SET_POSITION_TARGET_LOCAL_NED, _GLOBAL_INT and SET_ATTITUDE_TARGET; MISSION_FENCE / MISSION_RALLY: the mission
#: service stores geofence and rally plans (QGroundControl then downloads them on connect and offers its GeoFence
#: and Rally editors). No FTP: every FILE_TRANSFER_PROTOCOL is NAKed.
PROTOCOL_CAPABILITIES = (mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                         | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2)


class Service(Protocol):
    handles: frozenset[str]

    def handle(self, msg: mavlink2.MAVLink_message, peer: Peer, now_s: float) -> None: ...

    def poll(self, now_s: float) -> None: ...


def addressed_to_us(msg, system_id: int = SYSTEM_ID, component_id: int = COMPONENT_ID) -> bool:
    """True when ``msg`` targets this system/component or broadcasts (0); messages without targets pass."""
    return (getattr(msg, "target_system", 0) in (0, system_id)
            and getattr(msg, "target_component", 0) in (0, component_id))


__all__ = ["Service", "Peer", "SendFn", "SYSTEM_ID", "COMPONENT_ID", "PROTOCOL_CAPABILITIES", "addressed_to_us"]
