"""Parallel test workers, each in its own network namespace.

`make test` runs the suite on two pytest-xdist workers. Many tests open the fixed ports a ground station expects
(14550, 14540, 18570, 4560, 7447), so two workers on one loopback would collide. Each worker therefore moves
itself into a private network namespace (Linux, root: `unshare(CLONE_NEWNET)`, loopback brought up) before it
collects a test: every process a test starts (plant, autopilot, Zenoh router, MAVSDK's server, MAVProxy) inherits
it, and 127.0.0.1 is the worker's own. Tests that must reach the machine's own network — the Docker engine's
published ports — take the :func:`host_network` fixture, which switches back for the module's duration.

Without xdist (plain `pytest`), or where namespaces cannot be made (not root), nothing changes: tests then share
the machine's loopback and must run one at a time (`make test` only asks for workers when it can give each one a
namespace).
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import socket
import struct

import pytest

CLONE_NEWNET = 0x40000000
_SIOCGIFFLAGS, _SIOCSIFFLAGS, _IFF_UP = 0x8913, 0x8914, 0x1

_host_netns_fd: int | None = None  # the namespace this worker started in (None: not moved)


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def _loopback_up() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        ifreq = fcntl.ioctl(s, _SIOCGIFFLAGS, struct.pack("16sH14s", b"lo", 0, b""))
        flags = struct.unpack("16sH14s", ifreq)[1]
        fcntl.ioctl(s, _SIOCSIFFLAGS, struct.pack("16sH14s", b"lo", flags | _IFF_UP, b""))


def _setns(fd: int) -> None:
    if _libc().setns(fd, CLONE_NEWNET) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"setns: {os.strerror(err)}")


def pytest_configure(config) -> None:
    global _host_netns_fd
    if not os.environ.get("PYTEST_XDIST_WORKER") or _host_netns_fd is not None:
        return
    host = os.open("/proc/self/ns/net", os.O_RDONLY)
    if _libc().unshare(CLONE_NEWNET) != 0:
        os.close(host)
        err = ctypes.get_errno()
        raise pytest.UsageError(f"xdist worker: cannot make a private network namespace ({os.strerror(err)}): "
                                f"run the tests without -n (they share fixed ports)")
    _loopback_up()
    _host_netns_fd = host


@pytest.fixture(scope="module")
def host_network():
    """The machine's own network namespace for this module's tests (a worker's private one otherwise)."""
    if _host_netns_fd is None:
        yield
        return
    private = os.open("/proc/self/ns/net", os.O_RDONLY)
    _setns(_host_netns_fd)
    try:
        yield
    finally:
        _setns(private)
        os.close(private)


#: The longest test files (minutes each: real-time MAVSDK examples, the Docker images and stack, the README's
#: commands, Table 1's twenty flights) go first, so the two workers start on different ones and finish together.
LONGEST_FIRST = ("test_mavsdk_examples.py", "test_compose.py", "test_readme.py", "test_paper_flight.py",
                 "test_qgc_sequence.py")


def pytest_collection_modifyitems(config, items) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(LONGEST_FIRST)))  # stable: files keep their order
