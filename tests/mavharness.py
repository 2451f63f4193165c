"""Test harness for the MAVLink services: the product's own GCS socket and router, and a ground-station side.

- :class:`ServiceHost` hosts services exactly as the autopilot does — on a :class:`autopilot.mavlink.gcs.GcsLink`
  (the product's socket, codec and peer table) behind a :class:`autopilot.mavlink.router.Router` — in a thread,
  with a 1 Hz HEARTBEAT, so a protocol test talks to the same code paths a ground station meets in flight.
- :class:`GroundLink` is the ground side: a plain UDP socket with pymavlink's encoder and parser (sysid 255,
  compid 190 as QGroundControl), ``send``, ``receive``, ``expect``.
- :func:`make_encoder` gives a pymavlink encoder (no file) for building messages.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from typing import Callable, Iterable

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.config import GcsParams
from autopilot.mavlink.gcs import GcsLink
from autopilot.mavlink.router import Router
from autopilot.vehicle.modes import FlightMode, base_mode

Peer = tuple[str, int]


def make_encoder(system_id: int = 1, component_id: int = 1) -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)


def encode(mav: mavlink2.MAVLink, msg) -> bytes:
    """Pack ``msg`` with ``mav``'s ids and sequence number, then advance the sequence (as MAVLink.send)."""
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


def decode_datagram(decoder: mavlink2.MAVLink, data: bytes) -> list:
    try:
        return decoder.parse_buffer(data) or []
    except Exception:
        return []


class ServiceHost:
    """The product's GCS link + router hosting ``add``-ed services in a thread (``start``/``close``)."""

    def __init__(self, bind: Peer = ("127.0.0.1", 0), targets: Iterable[Peer] = (), *, heartbeat: bool = True,
                 max_peers: int = 16, rx_budget: int = 256):
        params = GcsParams(listen_host=bind[0], listen_port=bind[1], outputs=tuple(f"{h}:{p}" for h, p in targets),
                           max_peers=max_peers, rx_budget=rx_budget)
        self.link = GcsLink(params, log=lambda text: None)
        self.router = Router(log=lambda text: None)
        self.address: Peer = self.link.address
        self.mav = self.link.mav
        self.heartbeat = heartbeat
        self.stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next_heartbeat_s = 0.0

    @property
    def errors(self) -> int:
        return self.router.service_errors

    def add(self, service):
        return self.router.add(service)

    def send(self, msg, peer: Peer | None) -> None:
        self.link.send(msg, peer)

    def step(self, timeout_s: float = 0.005) -> None:
        select.select([self.link.fileno()], [], [], timeout_s)
        now = time.monotonic()
        for msg, peer in self.link.receive():
            self.router.dispatch(msg, peer, now)
        self.router.poll(now)
        if self.heartbeat and now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + 1.0
            self.link.send(self.mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC,
                                                     base_mode(False), FlightMode.HOLD.custom_mode,
                                                     mavlink2.MAV_STATE_STANDBY), None)

    def run(self) -> None:
        while not self.stop.is_set():
            self.step()

    def start(self) -> "ServiceHost":
        self._thread = threading.Thread(target=self.run, name="service-host", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self.stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.link.close()

    def __enter__(self) -> "ServiceHost":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class GroundLink:
    """The ground side of a UDP link: its own socket, a pymavlink encoder/decoder with a ground station's ids."""

    def __init__(self, vehicle: Peer, system_id: int = 255, component_id: int = 190):
        self.vehicle = vehicle
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = make_encoder(system_id, component_id)
        self._decoder = mavlink2.MAVLink(None)
        self._decoder.robust_parsing = True

    def send(self, msg) -> None:
        self.sock.sendto(encode(self.mav, msg), self.vehicle)

    def receive(self, timeout_s: float) -> list:
        """Messages arriving within ``timeout_s`` (returns at the first datagram)."""
        readable, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        if not readable:
            return []
        data, _ = self.sock.recvfrom(65535)
        return decode_datagram(self._decoder, data)

    def expect(self, types: str | Iterable[str], timeout_s: float = 2.0,
               where: Callable[[object], bool] | None = None):
        """The first message of one of ``types`` (matching ``where``) within ``timeout_s``, else None."""
        wanted = {types} if isinstance(types, str) else set(types)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            for msg in self.receive(left):
                if msg.get_type() in wanted and (where is None or where(msg)):
                    return msg
        return None

    def drain(self) -> None:
        """Forget what has arrived so far (a late answer to an earlier request must not be read as the next)."""
        while self.receive(0.0):
            pass

    def close(self) -> None:
        self.sock.close()


__all__ = ["ServiceHost", "GroundLink", "make_encoder", "encode", "decode_datagram"]
