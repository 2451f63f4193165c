"""A fault-injecting UDP proxy for the HIL link: real sockets between a real plant and a real autopilot.

    proxy = FaultProxy(to_autopilot=Faults(jitter_s=(0.001, 0.013)), to_plant=Faults(loss=0.05), seed=1)
    with TwoProcessFlight(..., hil_relay=proxy.start) as flight:   # the autopilot sends to the proxy
        ...
    proxy.stop(); proxy.stats

The autopilot talks to the proxy's *downstream* socket (127.0.0.1, any port: what :meth:`FaultProxy.start`
returns); the proxy forwards from its *upstream* socket to the plant, which takes that socket for its peer,
and forwards the plant's datagrams back to the last address the autopilot sent from. Each direction has its
own :class:`Faults`, applied per datagram (one MAVLink frame each, as the contract says): loss, a fixed
delay, uniform jitter on top (datagrams overtake each other when it exceeds their spacing), duplication
(the copy ``duplicate_delay_s`` after the original), reordering (held back by ``reorder_delay_s``, so the
next ones overtake it), and one-shot late copies of the n-th frame of a message id (:class:`LateCopy`).
Every random draw comes from one seeded generator per direction: same seed, same faults (for the same
sequence of datagrams).
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field

LOOPBACK = "127.0.0.1"


@dataclass(frozen=True)
class LateCopy:
    """One extra copy of the ``nth`` (1-based) datagram whose MAVLink message id is ``msgid``, sent
    ``delay_s`` after the original."""

    msgid: int
    nth: int
    delay_s: float


@dataclass(frozen=True)
class Faults:
    """What happens to the datagrams of one direction (probabilities per datagram, times in s)."""

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: tuple[float, float] = (0.0, 0.0)  # extra delay, uniform in [lo, hi]
    duplicate: float = 0.0
    duplicate_delay_s: float = 0.0
    reorder: float = 0.0
    reorder_delay_s: float = 0.005
    late_copies: tuple[LateCopy, ...] = ()


def msgid_of(data: bytes) -> int | None:
    """The message id of a MAVLink 2 frame at the start of ``data`` (None for anything else)."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    return None


@dataclass
class DirectionStats:
    datagrams: int = 0
    forwarded: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0
    late_copies: int = 0
    max_delay_s: float = 0.0
    by_msgid: dict[int, int] = field(default_factory=dict)


class _Direction:
    def __init__(self, faults: Faults, seed: int) -> None:
        self.faults = faults
        self.rng = random.Random(seed)
        self.stats = DirectionStats()

    def schedule(self, data: bytes, now: float) -> list[float]:
        """Send times of the copies of one datagram (none if lost)."""
        f, rng, st = self.faults, self.rng, self.stats
        st.datagrams += 1
        msgid = msgid_of(data)
        if msgid is not None:
            st.by_msgid[msgid] = st.by_msgid.get(msgid, 0) + 1
        # the draws are made in the same order for every datagram (same seed, same faults)
        lost, jitter, dup, reorder = rng.random(), rng.uniform(*f.jitter_s), rng.random(), rng.random()
        times = []
        if lost >= f.loss:
            t = now + f.delay_s + jitter
            if reorder < f.reorder:
                st.reordered += 1
                t += f.reorder_delay_s
            times.append(t)
            if dup < f.duplicate:
                st.duplicated += 1
                times.append(t + f.duplicate_delay_s)
        else:
            st.lost += 1
        for copy in f.late_copies:
            if msgid == copy.msgid and st.by_msgid[msgid] == copy.nth:
                st.late_copies += 1
                times.append(now + f.delay_s + copy.delay_s)
        for t in times:
            st.max_delay_s = max(st.max_delay_s, t - now)
        return times


class FaultProxy:
    """The proxy (a daemon thread); :meth:`start` fits ``TwoProcessFlight(hil_relay=...)``."""

    def __init__(self, *, to_plant: Faults = Faults(), to_autopilot: Faults = Faults(), seed: int = 0) -> None:
        self._down = _Direction(to_plant, seed * 2 + 1)  # autopilot → plant
        self._up = _Direction(to_autopilot, seed * 2 + 2)  # plant → autopilot
        self._autopilot_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the autopilot's side
        self._plant_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the plant's side
        for sock in (self._autopilot_sock, self._plant_sock):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind((LOOPBACK, 0))
            sock.setblocking(False)
        self._plant: tuple[str, int] | None = None
        self._autopilot: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, socket.socket, bytes, str]] = []
        self._seq = 0
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._run, name="faultproxy", daemon=True)

    @property
    def port(self) -> int:
        """Where the autopilot sends its HIL traffic."""
        return self._autopilot_sock.getsockname()[1]

    @property
    def stats(self) -> dict[str, DirectionStats]:
        return {"to_plant": self._down.stats, "to_autopilot": self._up.stats}

    def start(self, plant_port: int) -> int:
        """Forward to the plant at 127.0.0.1:``plant_port``; → the port the autopilot must send to."""
        self._plant = (LOOPBACK, plant_port)
        self._thread.start()
        return self.port

    def stop(self) -> None:
        self._halt.set()
        if self._thread.is_alive():
            self._thread.join(5)
        for sock in (self._autopilot_sock, self._plant_sock):
            sock.close()

    def __enter__(self) -> "FaultProxy":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        socks = [self._autopilot_sock, self._plant_sock]
        while not self._halt.is_set():
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, to = heapq.heappop(self._queue)
                dest = self._plant if to == "plant" else self._autopilot
                if dest is not None:
                    try:
                        sock.sendto(data, dest)
                        (self._down if to == "plant" else self._up).stats.forwarded += 1
                    except OSError:  # the other side is not there (yet / any more): like a lost datagram
                        pass
            wait = 0.05 if not self._queue else max(0.0, self._queue[0][0] - time.monotonic())
            ready, _, _ = select.select(socks, (), (), min(wait, 0.05))
            now = time.monotonic()
            for sock in ready:
                for _ in range(256):
                    try:
                        data, addr = sock.recvfrom(65535)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:  # an ICMP error of an earlier send
                        continue
                    if sock is self._autopilot_sock:
                        self._autopilot = addr
                        self._enqueue(self._down, data, now, self._plant_sock, "plant")
                    elif addr == self._plant:
                        self._enqueue(self._up, data, now, self._autopilot_sock, "autopilot")

    def _enqueue(self, direction: _Direction, data: bytes, now: float, sock: socket.socket, to: str) -> None:
        for t in direction.schedule(data, now):
            self._seq += 1
            heapq.heappush(self._queue, (t, self._seq, sock, data, to))


__all__ = ["FaultProxy", "Faults", "LateCopy", "DirectionStats", "msgid_of"]
