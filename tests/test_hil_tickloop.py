"""sitl_common.tickloop: garbage collection in idle time, and the opt-in SCHED_FIFO priority of the tick loops.

IdleCollector: cyclic garbage made while it is active is not collected behind the loop's back, but is
freed by the next ``idle()`` once CPython's own threshold is reached; the generations follow CPython's
rule; ``stop()`` puts automatic collection back. set_fifo_priority (in a child process): SCHED_FIFO when
permitted, else exactly one warning line and normal scheduling.
"""

from __future__ import annotations

import gc
import os
import weakref

import pytest

from sitl_common.tickloop import IdleCollector


class Node:
    def __init__(self) -> None:
        self.me = self  # a reference cycle: only the cyclic collector frees it


@pytest.fixture
def collector():
    was = gc.isenabled()
    c = IdleCollector()
    c.start()
    yield c
    c.stop()
    gc.unfreeze()  # the test process's objects back in view
    (gc.enable if was else gc.disable)()


def test_cycles_wait_for_idle_then_go(collector):
    assert not gc.isenabled() and collector.idle() == -1  # nothing allocated yet: nothing to do
    threshold0 = collector.thresholds[0]
    gone = []
    refs = []
    for _ in range(threshold0 + 10):  # more than CPython's threshold: it would have collected by now
        n = Node()
        refs.append(weakref.ref(n, lambda _: gone.append(1)))
        del n
    assert not gone  # automatic collection is off: nothing ran in the middle of "the tick"
    assert collector.idle() == 0
    assert len(gone) == threshold0 + 10 and all(r() is None for r in refs)
    assert collector.collections == [1, 0, 0]


def test_older_generations_on_cpythons_schedule(collector):
    t0, t1, _ = collector.thresholds
    gens = []
    for _ in range(t1 + 1):
        keep = [Node() for _ in range(t0 + 1)]  # survivors, so the counts keep rising
        gens.append(collector.idle())
        del keep
    assert gens[:t1] == [0] * t1 and gens[t1] == 1  # every t1-th young collection is a generation-1 one
    assert collector.collections[:2] == [t1, 1]


def test_stop_restores_automatic_collection():
    was = gc.isenabled()
    gc.enable()
    c = IdleCollector()
    c.start()
    assert not gc.isenabled()
    c.stop()
    assert gc.isenabled() and c.idle() == -1
    gc.unfreeze()
    (gc.enable if was else gc.disable)()


_FIFO_CHILD = """
import os, sys
from sitl_common.tickloop import set_fifo_priority
if sys.argv[1] == "drop":
    os.setgid(65534); os.setuid(65534)  # nobody: no CAP_SYS_NICE
ok = set_fifo_priority(7, print)
print("policy", os.sched_getscheduler(0) == os.SCHED_FIFO, ok)
"""


def _fifo_child(mode: str) -> str:
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", _FIFO_CHILD, mode], capture_output=True, text=True,
                          timeout=60, check=True).stdout


def test_fifo_priority_is_set_or_refused_in_one_line():
    out = _fifo_child("keep")  # as this user: set if permitted, else one warning
    if "policy True True" in out:
        assert "running at real-time priority SCHED_FIFO 7" in out
    else:
        assert "policy False False" in out and out.count("warning: cannot run at real-time priority") == 1


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="the test drops root privileges in a child: it needs to start as root (CI does)")
def test_fifo_priority_without_privileges_degrades_to_normal():
    out = _fifo_child("drop")
    assert "policy False False" in out and out.count("warning: cannot run at real-time priority") == 1
    assert "running at normal priority" in out


def test_rt_priority_argument_is_checked():
    import argparse

    from sitl_common.tickloop import rt_priority_arg

    assert rt_priority_arg("0") == 0 and rt_priority_arg("99") == 99
    for bad in ("-1", "100", "high"):
        with pytest.raises(argparse.ArgumentTypeError, match="0..99"):
            rt_priority_arg(bad)
