"""MAVLink 2 message signing (mavlink.io ``guide/message_signing``): keys, key files, signing and checking frames.

Part of the one codec (:mod:`sitl_common.mavlink_wire`): :class:`~sitl_common.mavlink_wire.FrameEncoder` signs
its frames with a :class:`Signing` once a key is set, and the GCS link checks incoming frames with
:meth:`Signing.check`. No sockets here; the clock (UNIX seconds) is passed in by the owner.

A signed frame carries the ``IFLAG_SIGNED`` incompatibility flag and a 13-byte trailer after its CRC: the
sender's link id (1 byte), a timestamp (6 bytes, little-endian, 10 µs units since 2015-01-01 00:00 UTC) and
the first 6 bytes of SHA-256(secret key + the frame from its magic byte up to the timestamp). A frame is
accepted when its signature matches and its timestamp is newer than the last one of its stream, a stream
being (link id, system id, component id); a stream not seen before may start at most one minute behind our
own timestamp (the spec's replay rule, as pymavlink's ``check_signature``).

Key files hold one line: 64 hexadecimal digits (the 32-byte key itself; what SETUP_SIGNING installs is saved
so) or any other text, a passphrase whose SHA-256 is the key — what MAVProxy's ``signing setup PASSPHRASE``
derives.
"""

from __future__ import annotations

import hashlib
import os
import struct
from collections import OrderedDict
from pathlib import Path

KEY_LEN = 32
SIGNATURE_LEN = 13  # link id (1) + timestamp (6) + signature (6)
SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01 00:00:00 UTC
REPLAY_WINDOW = 6_000_000  # 60 s in timestamp units (10 µs): how far behind a new stream may start
MAX_STREAMS = 256  # streams whose last timestamp is kept (least recently used forgotten first)
_TIMESTAMP = struct.Struct("<Q")


def timestamp_from_unix(unix_s: float) -> int:
    """The signing timestamp (10 µs units since 2015-01-01 UTC) of a UNIX time."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * 100_000))


def key_from_text(text: str) -> bytes:
    """A key file's text → the 32-byte key: 64 hex digits are the key, anything else is a passphrase (SHA-256)."""
    text = text.strip()
    if not text:
        raise ValueError("empty (a passphrase or 64 hexadecimal digits expected)")
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode("utf-8")).digest()


def read_key_file(path: str | os.PathLike) -> bytes:
    """The key of a key file; ValueError with one line naming the file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"signing key file {path}: cannot read it ({getattr(exc, 'strerror', None) or exc})") \
            from None
    try:
        return key_from_text(text)
    except ValueError as exc:
        raise ValueError(f"signing key file {path}: {exc}") from None


def write_key_file(path: str | os.PathLike, key: bytes) -> None:
    """Save ``key`` as 64 hex digits, readable by the owner only, atomically (a temp file renamed)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(key.hex() + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def read_timestamp_file(path: str | os.PathLike) -> int | None:
    """The timestamp a previous run saved (None: no file, or not a number)."""
    try:
        return max(0, int(Path(path).read_text().strip()))
    except (OSError, ValueError):
        return None


def write_timestamp_file(path: str | os.PathLike, timestamp: int) -> None:
    """Save ``timestamp`` atomically (a temp file renamed); OSError for the caller to report."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(f"{timestamp}\n")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def frame_is_signed(frame: bytes) -> bool:
    return len(frame) > 2 and frame[0] == 0xFD and bool(frame[2] & 0x01)


def frame_link_id(frame: bytes) -> int:
    return frame[-SIGNATURE_LEN]


def frame_timestamp(frame: bytes) -> int:
    return _TIMESTAMP.unpack(frame[-12:-6] + b"\x00\x00")[0]


class Signing:
    """One link's signing state: the secret key (None: signing off), our link id and timestamp, and the last
    timestamp of each incoming stream.

    :meth:`trailer` signs an outgoing frame; :meth:`check` an incoming one. ``unix_s`` is the wall clock now
    (our timestamp never goes back: it is the larger of the clock and one past the last we used or accepted).
    """

    def __init__(self, key: bytes | None = None, link_id: int = 0):
        self.key: bytes | None = None
        self.link_id = link_id & 0xFF
        self.timestamp = 0
        #: a new stream's first timestamp must be above this: our timestamp saved before a restart (frames
        #: captured before it cannot be replayed after it)
        self.floor = 0
        self.streams: OrderedDict[tuple[int, int, int], int] = OrderedDict()
        self.set_key(key)

    def resume(self, saved_timestamp: int, unix_s: float) -> None:
        """Continue from a timestamp saved by the previous run (capped at the clock: a peer's clock running
        ahead must not lock out everyone after a restart)."""
        self.floor = min(saved_timestamp, timestamp_from_unix(unix_s))
        self.timestamp = max(self.timestamp, self.floor)

    @property
    def active(self) -> bool:
        return self.key is not None

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Install ``key`` (None or all zero bytes: signing off, as SETUP_SIGNING with a zero key asks)."""
        if key is not None and len(key) != KEY_LEN:
            raise ValueError(f"a signing key has {KEY_LEN} bytes, got {len(key)}")
        self.key = None if key is None or not any(key) else bytes(key)
        self.timestamp = max(self.timestamp, initial_timestamp)
        self.streams.clear()

    def _now(self, unix_s: float) -> int:
        self.timestamp = max(self.timestamp + 1, timestamp_from_unix(unix_s))
        return self.timestamp

    def trailer(self, signed_part: bytes, unix_s: float) -> bytes:
        """The 13 bytes that follow the CRC of ``signed_part`` (the frame from its magic byte to its CRC, with
        the signed flag already set)."""
        head = bytes((self.link_id,)) + _TIMESTAMP.pack(self._now(unix_s))[:6]
        return head + hashlib.sha256(self.key + signed_part + head).digest()[:6]

    def check(self, frame: bytes, unix_s: float) -> str | None:
        """None when ``frame`` (a CRC-checked MAVLink 2 frame) is signed with our key and fresh; else why not:
        ``unsigned``, ``bad_signature``, ``replayed`` (not newer than its stream's last) or ``stale`` (a new
        stream more than a minute behind, or not after :attr:`floor`)."""
        if not frame_is_signed(frame):
            return "unsigned"
        if hashlib.sha256(self.key + frame[:-6]).digest()[:6] != frame[-6:]:
            return "bad_signature"
        ts = frame_timestamp(frame)
        stream = (frame[-SIGNATURE_LEN], frame[5], frame[6])
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return "replayed"
            self.streams.move_to_end(stream)
        else:
            if ts + REPLAY_WINDOW < max(self.timestamp, timestamp_from_unix(unix_s)) or ts <= self.floor:
                return "stale"
            while len(self.streams) >= MAX_STREAMS:
                self.streams.popitem(last=False)
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        return None


__all__ = ["Signing", "KEY_LEN", "SIGNATURE_LEN", "REPLAY_WINDOW", "SIGNING_EPOCH_UNIX_S", "timestamp_from_unix",
           "key_from_text", "read_key_file", "write_key_file", "read_timestamp_file", "write_timestamp_file", "frame_is_signed", "frame_link_id", "frame_timestamp"]
