"""MAVLink 2 on the wire, for both processes: datagram decoder, frame encoder, UDP socket, .tlog writer.

This is the codec of the MAVLink contract (docs/hil-contract.md), not physics: like pymavlink, both the
plant and the autopilot use it. It works from pymavlink's own message tables (struct formats, field
orders, CRC extras) with a direct ``struct`` path and the C CRC (``fastcrc``, which pymavlink also
prefers), several times faster than pymavlink's byte-wise ``MAVLink.parse_buffer`` and ``pack()``.

- :class:`DatagramDecoder` — every UDP datagram is decoded on its own (one bad datagram can never poison
  the next). :meth:`~DatagramDecoder.split` gives CRC-checked frames with their :class:`Layout` (the fast
  path: ``layout.unpack(frame)`` is one ``struct`` call, no message object);
  :meth:`~DatagramDecoder.decode` gives ordinary pymavlink message objects of the common dialect, built
  directly. Unusable frames are dropped and counted per kind (:data:`DROP_KINDS`), the first of each kind
  reported once through ``on_first_drop(kind, detail)``.
- :class:`FrameEncoder` — MAVLink 2 frames, byte for byte what pymavlink's ``pack()`` produces
  (trailing zero bytes of the payload trimmed, at least one kept): :meth:`~FrameEncoder.frame` from the
  payload values in wire order (the fast path for a process's own messages), :meth:`~FrameEncoder.pack`
  from a pymavlink message object; signed (:mod:`sitl_common.mavlink_signing`) once its ``signing`` has a key.
- :class:`TlogWriter` — pymavlink's ``mavlogfile`` format (8-byte big-endian wall-clock µs + raw frame); a
  write error disables it with one warning line (:mod:`sitl_common.logfile`), it never raises.
- :class:`MavlinkSocket` — a non-blocking UDP socket drained in bounded bursts; everything valid that
  crosses it goes to the optional tlog, after the frame has been sent or handed on.
- :func:`parse_host_port`, :func:`resolve_ipv4` — ``HOST:PORT`` arguments.
"""

from __future__ import annotations

import errno
import socket
import struct
import time
from collections.abc import Callable, Iterator, Sequence
from operator import itemgetter
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl_common.logfile import LogFile
from sitl_common.mavlink_signing import SIGNATURE_LEN, Signing

try:  # pymavlink itself prefers fastcrc when installed
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - slow but correct fallback
    _mcrf4xx = None

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
HEADER_V2 = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)

IFLAG_SIGNED = 0x01

#: Why a frame (or a whole datagram) was dropped, with the text of its one warning line.
DROP_REASONS: dict[str, str] = {
    "not_mavlink": "datagram that does not start with a MAVLink start marker (random bytes)",
    "mavlink1": "MAVLink 1 frame (the link speaks MAVLink 2 only)",
    "truncated": "MAVLink frame shorter than its header says",
    "bad_header": "MAVLink frame with unknown incompatibility flags",
    "bad_crc": "MAVLink frame with a bad checksum (corrupted)",
    "unknown_id": "MAVLink frame with a message id outside the common dialect",
}
DROP_KINDS = tuple(DROP_REASONS)

_CRC = struct.Struct("<H")
_HEADER = struct.Struct("<BBBBBBHB")  # the MAVLink 2 header after the magic byte
_Header = mavlink.MAVLink_header
_TLOG_TIME = struct.Struct(">Q")
#: socket errors that are not about this socket's input (an ICMP error from an earlier send)
_TRANSIENT_ERRNOS = (errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH)


def _crc16(data: bytes, crc_extra_byte: bytes) -> int:
    """MAVLink's CRC-16/MCRF4XX over ``data`` followed by the message's CRC_EXTRA byte."""
    if _mcrf4xx is not None:
        return _mcrf4xx(crc_extra_byte, _mcrf4xx(data, 0xFFFF))
    crc = mavlink.x25crc(data)
    crc.accumulate(crc_extra_byte)
    return crc.crc


def crc_x25(data: bytes, crc_extra: int | bytes) -> int:
    """MAVLink's CRC-16/MCRF4XX over ``data`` followed by the message's CRC_EXTRA (an int or one byte)."""
    return _crc16(data, bytes((crc_extra,)) if isinstance(crc_extra, int) else crc_extra)


class Layout:
    """How one message type maps between its wire bytes and a pymavlink message object.

    The *wire tuple* is ``struct.unpack`` of the payload: fields in wire order (``cls.ordered_fieldnames``,
    largest types first), arrays flattened; :meth:`index` says where a field sits in it. :meth:`message`
    builds the pymavlink object directly (``__new__`` + its attribute dict, exactly what the generated
    ``__init__`` methods assign: plain fields, arrays as lists, and for ``char[]`` fields the raw bytes in
    ``_<name>_raw`` plus the text up to the first NUL) — the same object pymavlink's decoder returns,
    without two Python ``__init__`` calls per message.
    """

    __slots__ = ("cls", "name", "msgid", "struct", "size", "crc_extra", "crc_extra_byte", "_starts", "_zeros",
                 "_base", "_wire_names", "_scalar_names", "_scalar_get", "_arrays", "_chars", "_encode_plan")

    def __init__(self, cls: type) -> None:
        self.cls = cls
        self.name = cls.msgname
        self.msgid = cls.id
        self.struct = cls.unpacker
        self.size = cls.unpacker.size
        self.crc_extra = cls.crc_extra
        self.crc_extra_byte = bytes((cls.crc_extra,))
        self._zeros = bytes(self.size)
        lengths = cls.lengths  # per wire-ordered field: number of struct items
        starts = [sum(lengths[:i]) for i in range(len(lengths))]
        self._starts = dict(zip(cls.ordered_fieldnames, starts))
        is_char = [cls.fieldtypes[cls.fieldnames.index(n)] == "char" for n in cls.ordered_fieldnames]
        self._base = {"_fieldnames": cls.fieldnames, "_type": cls.msgname, "_signed": False, "_link_id": None,
                      "_instances": None, "_instance_field": cls.instance_field,
                      "_instance_offset": cls.instance_offset, "_payload": None}
        # decode: one wire item per field (the common case) → zip the names with the tuple; otherwise
        # scalars through one itemgetter, numeric arrays as list slices, char arrays by hand
        self._wire_names = None
        if all(n == 1 for n in lengths) and not any(is_char):
            self._wire_names = tuple(cls.ordered_fieldnames)
        scalars, self._arrays, self._chars = [], [], []
        for name, start, n, char in zip(cls.ordered_fieldnames, starts, lengths, is_char):
            if char:
                self._chars.append((name, start))
            elif n > 1:  # pymavlink gives length-1 arrays as scalars
                self._arrays.append((name, start, start + n))
            else:
                scalars.append((name, start))
        self._scalar_names = tuple(name for name, _ in scalars)
        self._scalar_get = itemgetter(*(i for _, i in scalars)) if len(scalars) > 1 else None
        if len(scalars) == 1:
            index = scalars[0][1]
            self._scalar_get = lambda wire: (wire[index],)
        # encode: wire-ordered attribute names (char arrays from their raw bytes), 1 = a numeric array
        self._encode_plan = tuple(("_" + name + "_raw", 0) if char else (name, int(array_length > 1))
                                  for name, char, array_length in zip(cls.ordered_fieldnames, is_char,
                                                                      cls.array_lengths))

    def index(self, field: str) -> int:
        """Position of ``field`` (its first item, for an array) in the wire tuple."""
        return self._starts[field]

    def unpack(self, frame: bytes) -> tuple:
        """The wire tuple of an unsigned or signed MAVLink 2 frame of this type (trimmed zeros restored,
        unknown extension bytes ignored; any payload of a valid frame decodes)."""
        plen = frame[1]
        if plen >= self.size:
            return self.struct.unpack_from(frame, HEADER_V2)
        return self.struct.unpack(frame[HEADER_V2:HEADER_V2 + plen] + self._zeros[plen:])

    def message(self, frame: bytes) -> Any:
        """The pymavlink message object of a CRC-checked frame of this type (header, buffer and CRC set)."""
        plen = frame[1]
        if plen >= self.size:
            wire = self.struct.unpack_from(frame, HEADER_V2)
        else:  # the sender trimmed trailing zero bytes
            wire = self.struct.unpack(frame[HEADER_V2:HEADER_V2 + plen] + self._zeros[plen:])
        attrs = self._base.copy()
        if self._wire_names is not None:
            attrs.update(zip(self._wire_names, wire))
        else:
            if self._scalar_get is not None:
                attrs.update(zip(self._scalar_names, self._scalar_get(wire)))
            for name, start, stop in self._arrays:
                attrs[name] = list(wire[start:stop])
            for name, start in self._chars:
                raw = wire[start].rstrip(b"\x00")
                attrs["_" + name + "_raw"] = raw
                attrs[name] = raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
        crc_at = HEADER_V2 + plen
        attrs["_header"] = _Header(self.msgid, frame[2], frame[3], plen, frame[4], frame[5], frame[6])
        attrs["_msgbuf"] = frame
        attrs["_crc"] = frame[crc_at] | (frame[crc_at + 1] << 8)
        msg = self.cls.__new__(self.cls)
        msg.__dict__ = attrs
        return msg

    def values(self, msg: Any) -> list:
        """A message object's payload values in wire order, arrays flattened (what :attr:`struct` packs)."""
        values: list = []
        for name, is_array in self._encode_plan:
            if is_array:
                values.extend(getattr(msg, name))
            else:
                values.append(getattr(msg, name))
        return values


_LAYOUTS: dict[int, Layout] = {}


def layout(msgid: int) -> Layout | None:
    """The cached layout of a common-dialect message id (None if the id is unknown)."""
    lay = _LAYOUTS.get(msgid)
    if lay is None:
        cls = mavlink.mavlink_map.get(msgid)
        if cls is None:
            return None
        lay = _LAYOUTS[msgid] = Layout(cls)
    return lay


class DatagramDecoder:
    """One datagram → its CRC-checked frames; drops are counted per kind in :attr:`drops`."""

    def __init__(self, on_first_drop: Callable[[str, str], None] | None = None) -> None:
        self.drops: dict[str, int] = {kind: 0 for kind in DROP_KINDS}
        self.frames = 0
        self._on_first_drop = on_first_drop

    def _drop(self, kind: str, detail: str) -> None:
        self.drops[kind] += 1
        if self.drops[kind] == 1 and self._on_first_drop is not None:
            self._on_first_drop(kind, detail)

    def split(self, data: bytes) -> list[tuple[Layout, bytes]]:
        """``[(layout, frame bytes)]`` of the valid MAVLink 2 frames of one datagram, in order.

        A datagram must start with a frame: one that does not is dropped whole (``not_mavlink``), as is
        the rest of a datagram after a frame whose length cannot be trusted (``truncated``, ``bad_header``).
        A frame with an unknown id or a bad CRC is skipped by its length and the next one is read.
        """
        out = []
        pos, end = 0, len(data)
        while pos < end:
            magic = data[pos]
            if magic != MAGIC_V2:
                if magic == MAGIC_V1:
                    self._drop("mavlink1", "MAVLink 1 frame (this link speaks MAVLink 2 only)")
                    if end - pos < 2:
                        break
                    pos += 8 + data[pos + 1]
                    continue
                self._drop("not_mavlink", f"datagram of {end - pos} bytes without a MAVLink magic byte")
                break
            if end - pos < HEADER_V2 + 2:
                self._drop("truncated", f"{end - pos} bytes, shorter than a MAVLink 2 header")
                break
            plen, incompat = data[pos + 1], data[pos + 2]
            if incompat & ~IFLAG_SIGNED:
                self._drop("bad_header", f"unknown incompat_flags 0x{incompat:02x}")
                break
            crc_end = pos + HEADER_V2 + plen
            total = HEADER_V2 + plen + 2 + (SIGNATURE_LEN if incompat & IFLAG_SIGNED else 0)
            if end - pos < total:
                self._drop("truncated", f"frame needs {total} bytes, datagram has {end - pos}")
                break
            msgid = data[pos + 7] | (data[pos + 8] << 8) | (data[pos + 9] << 16)
            lay = _LAYOUTS.get(msgid) or layout(msgid)
            if lay is None:
                self._drop("unknown_id", f"message id {msgid}")
            elif data[crc_end] | (data[crc_end + 1] << 8) != _crc16(data[pos + 1:crc_end], lay.crc_extra_byte):
                self._drop("bad_crc", f"checksum mismatch in message id {msgid}")
            else:
                out.append((lay, data if pos == 0 and total == end else data[pos:pos + total]))
                self.frames += 1
            pos += total
        return out

    def decode(self, data: bytes) -> list[tuple[Any, bytes]]:
        """``[(pymavlink message, frame bytes)]`` of the valid frames of one datagram."""
        out = []
        for lay, frame in self.split(data):
            out.append((lay.message(frame), frame))
        return out

    @property
    def dropped(self) -> int:
        return sum(self.drops.values())


class RawMessage:
    """A message the common dialect lacks, given by name, id, CRC_EXTRA and its packed payload (wire order); the
    encoder frames it like any other (e.g. PROTOCOL_VERSION, the standard-modes messages)."""

    def __init__(self, name: str, msgid: int, crc_extra: int, payload: bytes):
        self.name, self.msgid, self.crc_extra, self.payload = name, msgid, crc_extra, payload

    def get_type(self) -> str:
        return self.name

    def to_dict(self) -> dict:
        return {"mavpackettype": self.name, "msgid": self.msgid, "payload": self.payload.hex()}


class FrameEncoder:
    """MAVLink 2 frames with our own ids and sequence counter; signed while ``signing`` has a key."""

    def __init__(self, src_system: int, src_component: int, signing: Signing | None = None) -> None:
        self.src_system = src_system
        self.src_component = src_component
        self.seq = 0
        self.signing = signing
        #: a pymavlink encoder with the same ids, for building messages with ``mav.<name>_encode(...)``
        self.mav = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)

    def frame(self, lay: Layout, *wire_values: Any) -> bytes:
        """A frame of ``lay``'s type from its payload values in wire order (arrays flattened): the fast path."""
        return self._frame(lay.msgid, lay.crc_extra_byte, lay.struct.pack(*wire_values))

    def pack(self, msg: Any) -> bytes:
        """The frame of a pymavlink message object (or of a :class:`RawMessage`)."""
        if isinstance(msg, RawMessage):
            return self._frame(msg.msgid, bytes((msg.crc_extra,)), msg.payload)
        lay = layout(type(msg).id)  # not msg.id: some messages have a field named "id"
        return self.frame(lay, *lay.values(msg))

    def _frame(self, msgid: int, crc_extra_byte: bytes, payload: bytes) -> bytes:
        payload = payload.rstrip(b"\x00") or b"\x00"
        seq = self.seq
        self.seq = (seq + 1) & 0xFF
        signing = self.signing
        signed = signing is not None and signing.key is not None
        body = _HEADER.pack(len(payload), IFLAG_SIGNED if signed else 0, 0, seq, self.src_system,
                            self.src_component, msgid & 0xFFFF, msgid >> 16) + payload
        frame = b"\xfd" + body + _CRC.pack(_crc16(body, crc_extra_byte))
        return frame + signing.trailer(frame, time.time()) if signed else frame


class TlogWriter:
    """A MAVLink telemetry log in pymavlink's ``mavlogfile`` format: 8-byte big-endian µs UNIX time + frame.

    A :class:`~sitl_common.logfile.LogFile`: an error (full disk, …) disables it with one warning line
    through ``emit``; :meth:`write` and :meth:`close` never raise."""

    def __init__(self, path, emit: Callable[[str], None] | None = None) -> None:
        self.path = path
        self._file = LogFile(path, binary=True, emit=emit, buffering=1 << 16)

    @property
    def active(self) -> bool:
        return self._file.active

    def write(self, frame: bytes, t_unix_us: int | None = None) -> None:
        if not self._file.active:
            return
        if t_unix_us is None:
            t_unix_us = time.time_ns() // 1000
        self._file.write(_TLOG_TIME.pack(t_unix_us) + frame)

    def close(self) -> None:
        self._file.close()


Peer = tuple[str, int]


class MavlinkSocket:
    """A non-blocking UDP socket speaking MAVLink 2, drained in bounded bursts (it never blocks).

    ``receive(budget)`` yields decoded message objects, ``receive_frames(budget, until_ns)`` returns raw
    CRC-checked frames (the fast path); ``send``/``send_frames`` send one frame per datagram. Every valid
    frame that crosses the socket is written to the optional tlog, after it has been handed on (received)
    or after the whole batch went out (sent), so the tlog never delays the traffic. Socket errors are
    counted (:attr:`send_errors`, :attr:`recv_errors`), never raised.
    """

    def __init__(self, bind: Peer, encoder: FrameEncoder, decoder: DatagramDecoder,
                 tlog: TlogWriter | None = None, rcvbuf_bytes: int = 1 << 20) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
        except OSError:
            pass
        try:
            self.sock.bind(bind)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.encoder = encoder
        self.decoder = decoder
        self.tlog = tlog
        self.send_errors = 0
        self.recv_errors = 0
        self.datagrams = 0
        self.last_handed_ns = 0
        self._tlog_pending: list[tuple[int, bytes]] = []  # received frames not yet in the tlog

    @property
    def address(self) -> Peer:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def _datagrams(self, budget: int) -> Iterator[tuple[bytes, Peer]]:
        """Up to ``budget`` datagrams waiting on the socket, as ``(data, source)``."""
        recvfrom = self.sock.recvfrom
        for _ in range(budget):
            try:
                data, peer = recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno in _TRANSIENT_ERRNOS:  # not a datagram: an ICMP error from an earlier send
                    continue
                self.recv_errors += 1
                return
            self.datagrams += 1
            yield data, peer

    def receive(self, budget: int) -> Iterator[tuple[Any, Peer]]:
        """Yield ``(message, source)`` for up to ``budget`` datagrams waiting on the socket (never blocks).

        The burst's frames go to the tlog (stamped when received) once the burst has been handed on."""
        tlog = self.tlog
        if tlog is None:
            for data, peer in self._datagrams(budget):
                for msg, _ in self.decoder.decode(data):
                    yield msg, peer
            return
        received: list[tuple[int, bytes]] = []
        try:
            for data, peer in self._datagrams(budget):
                t_unix_us = time.time_ns() // 1000
                for msg, frame in self.decoder.decode(data):
                    received.append((t_unix_us, frame))
                    yield msg, peer
        finally:
            for t_unix_us, frame in received:
                tlog.write(frame, t_unix_us)

    def receive_frames(self, budget: int, until_ns: float | None = None, stop_on: Layout | None = None,
                       defer_tlog: bool = False) -> list[tuple[Layout, bytes, Peer, int]]:
        """``[(layout, frame, source, monotonic receive ns)]`` of up to ``budget`` waiting datagrams.

        Never blocks. The burst stops early once ``time.monotonic_ns()`` passes ``until_ns`` (a flood cannot
        make a deadline late), and after a datagram holding a frame of type ``stop_on`` (the caller wants
        it at once; what is still queued waits for the next call). The frames go to the tlog before this
        returns or, with ``defer_tlog``, at the next send (or :meth:`write_tlog`, :meth:`close`: call one
        before closing the tlog), off the path from the reply or sample just received to the next send."""
        out = []
        split = self.decoder.split
        monotonic_ns = time.monotonic_ns
        for data, peer in self._datagrams(budget):
            recv_ns = monotonic_ns()
            wanted = False
            for lay, frame in split(data):
                out.append((lay, frame, peer, recv_ns))
                wanted = wanted or lay is stop_on
            if wanted or (until_ns is not None and recv_ns >= until_ns):
                break
        if self.tlog is not None and out:
            t_unix_us = time.time_ns() // 1000
            pending = self._tlog_pending
            pending.extend((t_unix_us, frame) for _, frame, _, _ in out)
            if not defer_tlog or len(pending) >= 1024:  # deferred: bounded even if this side seldom sends
                self.write_tlog()
        return out

    def send(self, msg: Any, peer: Peer) -> bytes | None:
        """Pack and send one message object; → its frame, None if the socket refused it."""
        frame = self.encoder.pack(msg)
        return frame if self.send_frames((frame,), peer) else None

    def send_frame_to(self, frame: bytes, peers: Sequence[Peer]) -> int:
        """One frame to each of ``peers`` (a broadcast); written to the tlog once. → how many took it."""
        sent = 0
        for peer in peers:
            try:
                self.sock.sendto(frame, peer)
                sent += 1
            except OSError as exc:  # counted, never raised
                if exc.errno in _TRANSIENT_ERRNOS and self._retry(frame, peer):
                    sent += 1
                else:
                    self.send_errors += 1
        if self.tlog is not None:
            self.write_tlog()
            self.tlog.write(frame)
        return sent

    def send_frames(self, frames: Sequence[bytes], peer: Peer) -> int:
        """Send each frame as one datagram, back to back; → how many the socket took.

        :attr:`last_handed_ns` is ``time.monotonic_ns()`` just before the last frame went to the kernel (a
        send that wakes a peer on this core may only return after the peer ran). A send refused with an ICMP
        error that belongs to an *earlier* datagram (ECONNREFUSED: nobody listened there yet) is retried
        once, so this datagram still goes out. The tlog is written after the batch: first the frames
        received since the last write (:meth:`receive_frames` defers them), then the ones sent."""
        sendto = self.sock.sendto
        monotonic_ns = time.monotonic_ns
        sent = []
        for frame in frames:
            self.last_handed_ns = monotonic_ns()
            try:
                sendto(frame, peer)
            except OSError as exc:  # counted, never raised
                if exc.errno not in _TRANSIENT_ERRNOS or not self._retry(frame, peer):
                    self.send_errors += 1
                    continue
            sent.append(frame)
        if self.tlog is not None:
            self.write_tlog()
            t_unix_us = time.time_ns() // 1000
            for frame in sent:
                self.tlog.write(frame, t_unix_us)
        return len(sent)

    def _retry(self, frame: bytes, peer: Peer) -> bool:
        try:
            self.sock.sendto(frame, peer)
            return True
        except OSError:
            return False

    def write_tlog(self) -> None:
        """Write the received frames still waiting for the tlog (stamped when they were received)."""
        pending = self._tlog_pending
        if pending and self.tlog is not None:
            write = self.tlog.write
            for t_unix_us, frame in pending:
                write(frame, t_unix_us)
        pending.clear()

    def close(self) -> None:
        self.write_tlog()
        self.sock.close()


def resolve_ipv4(host: str, port: int) -> Peer:
    """``(dotted IPv4, port)`` for a host name or address; raises ValueError with a clear message."""
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except socket.gaierror as exc:
        raise ValueError(f"cannot resolve host {host!r}: {exc.strerror}") from None
    return infos[0][4][0], port


def parse_host_port(text: str, default_port: int | None = None, allow_zero: bool = False) -> tuple[str, int]:
    """``"HOST:PORT"`` (or ``"HOST"`` with a default port) → ``(host, port)``; ValueError names the problem.

    ``allow_zero``: port 0 (any free port) is valid, for addresses to bind."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = text, ""
    if not port_text:
        if default_port is None:
            raise ValueError(f"expected HOST:PORT, got {text!r}")
        port = default_port
    else:
        try:
            port = int(port_text)
        except ValueError:
            raise ValueError(f"port must be an integer in {text!r}") from None
    if not (0 if allow_zero else 1) <= port < 65536:
        raise ValueError(f"port must be in {0 if allow_zero else 1}..65535 in {text!r}")
    return host or "127.0.0.1", port


__all__ = ["DROP_KINDS", "DROP_REASONS", "DatagramDecoder", "FrameEncoder", "Layout", "MavlinkSocket", "RawMessage",
           "TlogWriter",
           "crc_x25", "layout", "resolve_ipv4", "parse_host_port", "Peer", "mavlink", "MAGIC_V1", "MAGIC_V2",
           "HEADER_V2"]
