"""The autopilot's one message router: decoded MAVLink messages (or raw frames) → the service that handles them.

A service (``autopilot.mavlink.service.Service``) declares the message names it ``handles`` and gets
``handle(msg, peer, now_s)`` for each, ``poll(now_s)`` every loop turn; a service may also take CRC-checked
frames directly (``handle_frame(layout, frame, peer, now_s)``: the HIL fast path, no message object built).
Service exceptions are counted and logged once per service, never raised: nothing from the network takes the
loop down.
"""

from __future__ import annotations

import sys
from typing import Any, Callable

from sitl_common.mavlink_wire import Layout, Peer


def _stderr(text: str) -> None:
    print(f"autopilot: {text}", file=sys.stderr, flush=True)


class Router:
    """Message type → service, one per socket (HIL, GCS)."""

    def __init__(self, log: Callable[[str], None] = _stderr) -> None:
        self._routes: dict[str, Any] = {}
        self.services: list[Any] = []
        self.unrouted: dict[str, int] = {}
        self.service_errors = 0
        self._log = log
        self._failed: set[int] = set()

    def add(self, service: Any) -> Any:
        for name in service.handles:
            self._routes[name] = service
        self.services.append(service)
        return service

    def dispatch(self, msg: Any, peer: Peer, now_s: float) -> None:
        name = msg.get_type()
        service = self._routes.get(name)
        if service is None:
            self.unrouted[name] = self.unrouted.get(name, 0) + 1
            return
        self._guard(service, service.handle, msg, peer, now_s)

    def dispatch_frame(self, lay: Layout, frame: bytes, peer: Peer, now_s: float) -> None:
        """A CRC-checked frame: to its service's ``handle_frame`` if it has one (no message object is
        built), else as a message object to ``handle``."""
        service = self._routes.get(lay.name)
        handle_frame = getattr(service, "handle_frame", None)
        if handle_frame is None:
            self.dispatch(lay.message(frame), peer, now_s)
        else:
            self._guard(service, handle_frame, lay, frame, peer, now_s)

    def poll(self, now_s: float) -> None:
        for service in self.services:
            self._guard(service, service.poll, now_s)

    def _guard(self, service: Any, fn: Callable, *args) -> None:
        try:
            fn(*args)
        except Exception as exc:
            self.service_errors += 1
            if id(service) not in self._failed:
                self._failed.add(id(service))
                self._log(f"warning: {type(service).__name__} failed on input ({exc!r}); dropped and counted")


__all__ = ["Router"]
