"""MAVLink FTP, refused: every FILE_TRANSFER_PROTOCOL request is answered with a NAK (docs/px4-interface.md §2.3).

MAVProxy first asks for its parameters as a file (``@PARAM/param.pck`` over FTP) whatever AUTOPILOT_VERSION says,
and falls back to PARAM_REQUEST_LIST only after 3 × 1 s of unanswered retries; a NAK makes it fall back at once.
The vehicle does not declare the FTP capability.
"""

from __future__ import annotations

from autopilot.mavlink.service import SYSTEM_ID, Peer, SendFn

OPCODE_NAK = 129  #: MAV_FTP_OPCODE_NAK
ERR_FILE_NOT_FOUND = 10  #: MAV_FTP_ERR_FILENOTFOUND: what PX4 answers for a file it does not have
_HEADER = 12  #: seq u16, session u8, opcode u8, size u8, req_opcode u8, burst_complete u8, padding u8, offset u32


class FtpRefusal:
    """Answers each FILE_TRANSFER_PROTOCOL addressed to us with a NAK (FileNotFound; session kept, seq + 1)."""

    handles = frozenset({"FILE_TRANSFER_PROTOCOL"})

    def __init__(self, send: SendFn, mav, system_id: int = SYSTEM_ID):
        self._send = send
        self.system_id = system_id
        self.mav = mav
        self.counters = {"refused": 0}

    def handle(self, msg, peer: Peer, now_s: float) -> None:
        if msg.target_system not in (0, self.system_id) or msg.target_component not in (0, 1):
            return
        request = bytes(msg.payload)
        if len(request) < _HEADER:
            return
        seq = (request[0] | request[1] << 8) + 1 & 0xFFFF
        reply = bytes((seq & 0xFF, seq >> 8, request[2], OPCODE_NAK, 1, request[3], 0, 0, 0, 0, 0, 0,
                       ERR_FILE_NOT_FOUND))
        self.counters["refused"] += 1
        self._send(self.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                          list(reply.ljust(251, b"\0"))), peer)

    def poll(self, now_s: float) -> None:
        pass


__all__ = ["FtpRefusal"]
