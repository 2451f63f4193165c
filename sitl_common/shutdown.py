"""Shutdown always completes: once asked to stop (SIGTERM, SIGINT), a process exits within a deadline whatever
is stuck — a log write blocked on a full pipe or a hung disk, a socket, a library's close().

:func:`arm_exit_deadline` (idempotent, safe in a signal handler) starts two watchdogs: a daemon thread that, if
the process is still there after ``deadline_s``, prints one line naming where the main thread is stuck (from a
helper thread, given 0.1 s: stderr itself may be what blocks) and leaves with ``os._exit(1)``; and, 0.3 s
later, :mod:`faulthandler`'s C thread (it needs no interpreter lock, so it also ends a process stuck inside C
code that holds it) dumping every thread's traceback and exiting. A process that finishes its own shutdown in
time never hears of either.
"""

from __future__ import annotations

import faulthandler
import os
import sys
import threading
from typing import Callable

#: Seconds from the stop request to the forced exit (both processes promise SIGTERM → exit within 2 s).
EXIT_DEADLINE_S = 1.5
#: The C watchdog's extra margin after the Python one (s).
BACKSTOP_S = 0.3

_armed = threading.Event()


def _stuck_at() -> str:
    frame = sys._current_frames().get(threading.main_thread().ident)
    if frame is None:
        return "unknown"
    code = frame.f_code
    return f"{os.path.basename(code.co_filename)}:{frame.f_lineno} in {code.co_name}"


def arm_exit_deadline(name: str, deadline_s: float = EXIT_DEADLINE_S,
                      emit: Callable[[str], None] | None = None) -> None:
    """Exit ``deadline_s`` from now unless the process has exited by itself; ``name`` starts the line printed."""
    if _armed.is_set():
        return
    _armed.set()
    try:
        faulthandler.dump_traceback_later(deadline_s + BACKSTOP_S, exit=True, file=sys.__stderr__)
    except (ValueError, OSError, AttributeError):  # no usable stderr: the Python watchdog alone
        pass

    def say(line: str) -> None:
        try:
            (emit or (lambda text: print(text, file=sys.__stderr__, flush=True)))(line)
        except Exception:  # noqa: BLE001 - nothing may stop the exit
            pass

    def expire() -> None:
        line = (f"{name}: error: shutdown did not complete within {deadline_s:g} s (stuck at {_stuck_at()}); "
                f"exiting")
        speaker = threading.Thread(target=say, args=(line,), daemon=True)  # stderr itself may be what blocks
        speaker.start()
        speaker.join(0.1)
        os._exit(1)

    timer = threading.Timer(deadline_s, expire)
    timer.daemon = True
    timer.start()


__all__ = ["arm_exit_deadline", "EXIT_DEADLINE_S"]
