"""STATUSTEXT rate limit per cause: what a flood of bad requests costs the ground stations is bounded.

A *cause* is a message's severity and its text with every run of digits blanked (``"cannot set current item
7 (0 items)"`` and ``"… item 8 …"`` are one cause). Each cause may send a burst of ``burst`` messages, then
one per ``interval_s``; what is held back is counted and reported per cause, ``report_s`` after the first
of a run was held back, in one STATUSTEXT (``"141 more: <text>"``). The GCS link applies it to every STATUSTEXT it sends
(:meth:`autopilot.mavlink.gcs.GcsLink.send`): one limiter, one place. Pure: times are passed in.
"""

from __future__ import annotations

import re
from collections import OrderedDict
from dataclasses import dataclass

_DIGITS = re.compile(r"\d+")


def statustext(mav, severity: int, text: str):
    """A STATUSTEXT message: ``text`` as UTF-8, cut to the field's 50 bytes."""
    return mav.statustext_encode(int(severity), text.encode("utf-8", "replace")[:50], 0, 0)


@dataclass
class _Cause:
    tokens: float
    refill_s: float  # when tokens were last refilled
    held: int = 0  # held back since the last report
    last_text: str = ""
    held_since_s: float = 0.0  # when the first of them was held back


class StatusTextLimiter:
    """``admit(severity, text, now_s)`` → send it or not; ``reports(now_s)`` → ``(severity, text)`` summaries due.

    At most ``max_causes`` causes are tracked (least recently seen forgotten first, its count reported).
    ``suppressed`` counts every message held back so far.
    """

    def __init__(self, burst: int = 5, interval_s: float = 1.0, report_s: float = 2.0, max_causes: int = 64):
        self.burst, self.interval_s, self.report_s, self.max_causes = burst, interval_s, report_s, max_causes
        self._causes: OrderedDict[tuple[int, str], _Cause] = OrderedDict()
        self._orphans: list[tuple[int, str]] = []  # reports of causes forgotten with a count
        self._holding: dict[tuple[int, str], None] = {}  # causes with a count to report (ordered: deterministic)
        self.suppressed = 0

    @staticmethod
    def cause(severity: int, text: str) -> tuple[int, str]:
        return int(severity), _DIGITS.sub("#", text)

    def admit(self, severity: int, text: str, now_s: float) -> bool:
        key = self.cause(severity, text)
        c = self._causes.pop(key, None)
        if c is None:
            c = _Cause(float(self.burst), now_s)
            while len(self._causes) >= self.max_causes:
                old_key, old = self._causes.popitem(last=False)
                if old.held:
                    self._holding.pop(old_key, None)
                    self._orphans.append((old_key[0], _summary(old)))
        self._causes[key] = c  # most recently seen last
        c.tokens = min(float(self.burst), c.tokens + (now_s - c.refill_s) / self.interval_s)
        c.refill_s = now_s
        if c.tokens >= 1.0:
            c.tokens -= 1.0
            return True
        if not c.held:
            c.held_since_s = now_s
            self._holding[key] = None
        c.held += 1
        c.last_text = text
        self.suppressed += 1
        return False

    def reports(self, now_s: float) -> list[tuple[int, str]]:
        """The summaries due now (each cause at most every ``report_s``); cheap when there are none."""
        out, self._orphans = self._orphans, []
        for key in [k for k in self._holding if now_s - self._causes[k].held_since_s >= self.report_s]:
            c = self._causes[key]
            out.append((key[0], _summary(c)))
            c.held = 0
            self._holding.pop(key, None)
        return out


def _summary(c: _Cause) -> str:
    return f"{c.held} more: {c.last_text}"


__all__ = ["StatusTextLimiter", "statustext"]
