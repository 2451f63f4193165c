"""Process-level settings of a tick loop (both processes): garbage collection in idle time, real-time priority.

:class:`IdleCollector` — Python's cyclic garbage collector, moved off the sensor→actuator path. CPython
collects automatically whenever allocations outnumber deallocations by ``threshold0`` (700): in the middle
of whatever code allocates — a controller step, a physics step — adding 30–100 µs to that tick (a young
collection) or 0.2–1 ms (generation 1). The collector freezes the start-up objects (``gc.freeze``: they
leave the collector's view, so no collection ever walks them), turns automatic collection off and runs the
same generational schedule by hand from :meth:`IdleCollector.idle`, which the loop calls where it has time
to spare: after the reply went out (autopilot), after the tick was sent (plant, lockstep) or before it
sleeps until the next deadline (plant, real time). Memory stays bounded exactly as with automatic
collection, as long as ``idle()`` is called regularly (every tick, and from the loop's timeouts).

:func:`set_fifo_priority` — opt-in ``SCHED_FIFO`` for the calling thread (``--rt-priority N`` of both
processes, as PX4's POSIX build runs its tasks when it may): another busy process on the machine can then
no longer preempt a tick. Needs root or ``CAP_SYS_NICE`` (or an ``RLIMIT_RTPRIO``); without them it says
so in one line and the loop runs at normal priority.
"""

from __future__ import annotations

import gc
import os
from typing import Callable


class IdleCollector:
    """``start()`` once before the loop, ``idle()`` in the loop's idle time, ``stop()`` after it."""

    def __init__(self) -> None:
        self.thresholds = gc.get_threshold()
        self.collections = [0, 0, 0]
        self._was_enabled = gc.isenabled()
        self.active = False

    def start(self, collect: bool = False) -> None:
        """Freeze what start-up left, then take automatic collection off. Without ``collect`` the few
        hundred cyclic objects start-up leaves are frozen with the rest instead of spending ~10 ms on a
        full collection just before the first tick (the processes turn collection off before their
        imports: start-up makes long-lived objects, collecting them frees nothing)."""
        if collect:
            gc.collect()
        gc.freeze()
        self._was_enabled = gc.isenabled()
        gc.disable()
        self.active = True

    def idle(self) -> int:
        """Collect the generation CPython would have collected by now (none most of the time: one
        ``gc.get_count()``); → the generation collected, or -1."""
        if not self.active:
            return -1
        t0, t1, t2 = self.thresholds
        c0, c1, c2 = gc.get_count()
        if t0 <= 0 or c0 < t0:
            return -1
        gen = 2 if c1 >= t1 and c2 >= t2 else 1 if c1 >= t1 else 0
        gc.collect(gen)
        self.collections[gen] += 1
        return gen

    def stop(self) -> None:
        """Automatic collection back as it was."""
        if self.active and self._was_enabled:
            gc.enable()
        self.active = False


def rt_priority_arg(text: str) -> int:
    """argparse type of ``--rt-priority``: an integer 0..99 (0 = normal scheduling)."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer 0..99 (got {text!r})") from None
    if not 0 <= value <= 99:
        raise argparse.ArgumentTypeError(f"must be 0..99 (0 = normal scheduling; got {value})")
    return value


def set_fifo_priority(priority: int, emit: Callable[[str], None]) -> bool:
    """``SCHED_FIFO`` at ``priority`` (1–99) for the calling thread; 0 = leave the scheduling alone.

    → True if set. Not permitted or not available (not Linux): one line through ``emit``, False."""
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (PermissionError, OSError, AttributeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else type(exc).__name__
        emit(f"warning: cannot run at real-time priority SCHED_FIFO {priority} ({reason}; needs root, "
             f"CAP_SYS_NICE or an rtprio limit): running at normal priority")
        return False
    emit(f"running at real-time priority SCHED_FIFO {priority}")
    return True


__all__ = ["IdleCollector", "set_fifo_priority", "rt_priority_arg"]
