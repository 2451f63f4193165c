"""What happened in a plant + autopilot session, from the logs both processes leave in their log folder.

Read by ``sitl up`` when it stops and by ``sitl report`` on any two-process folder:

- ``plant_summary.json`` / ``autopilot_summary.json`` (written by each process as it stops): ticks,
  simulated time, deadline misses, restarts, controller errors, motor stops;
- the crashes each process detected (``crashes``, ``crash_events``: the plant on its truth, the autopilot on its
  estimate; docs/hil-contract.md §Crashes, docs/reliability.md);
- ``plant.csv``: time in the air (``truth_on_ground``), time armed, and each touchdown with its vertical speed;
- ``gcs.tlog`` (the ground-station link, both directions): the vehicle's STATUSTEXT messages; those that begin
  with ``Failsafe:`` are the failsafes it took (docs/commander.md).
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np

from gcs_tools.flightlogs import read_csv

STATUSTEXT_ID = 253
_TLOG_HEADER = 8  # big-endian µs UNIX time before each frame


def _json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def statustexts(tlog: str | Path) -> list[str]:
    """The STATUSTEXT texts in a tlog, in order (MAVLink 2 frames; other messages are skipped unparsed)."""
    from sitl_common.mavlink_wire import layout

    try:
        data = Path(tlog).read_bytes()
    except OSError:
        return []
    lay = layout(STATUSTEXT_ID)
    out, pos, n = [], 0, len(data)
    while pos + _TLOG_HEADER + 12 <= n:
        start = pos + _TLOG_HEADER
        if data[start] != 0xFD:  # not a MAVLink 2 frame where one should start: the file is cut or foreign
            break
        length = 12 + data[start + 1] + (13 if data[start + 2] & 1 else 0)
        msgid = int.from_bytes(data[start + 7:start + 10], "little")
        if msgid == STATUSTEXT_ID:
            try:
                out.append(str(lay.message(data[start:start + length]).text))
            except (struct.error, ValueError, IndexError):
                pass
        pos = start + length
    return out


def touchdowns(t_s: np.ndarray, on_ground: np.ndarray, vd_mps: np.ndarray, window: int = 20) -> list[tuple[float, float]]:
    """(time s, fastest descent m/s in the ``window`` ticks before contact) of every air → ground transition
    (a gentle landing settles at z = 0 a few ticks before the plant calls it resting)."""
    ground = np.asarray(on_ground) > 0.5
    vd = np.asarray(vd_mps)
    idx = np.flatnonzero(~ground[:-1] & ground[1:])
    return [(float(t_s[i + 1]), float(np.max(vd[max(0, i + 1 - window):i + 1]))) for i in idx]


def session_summary(log_dir: str | Path, control_rate_hz: float = 100.0) -> dict:
    """Flight time, deadline misses, failsafes and crashes of the session logged in ``log_dir``."""
    log_dir = Path(log_dir)
    plant, autopilot = _json(log_dir / "plant_summary.json"), _json(log_dir / "autopilot_summary.json")
    out: dict = {"log_dir": str(log_dir), "sim_time_s": plant.get("sim_time_s"), "ticks": plant.get("ticks"),
                 "deadline_misses": plant.get("deadline_misses"), "restarts": plant.get("restarts"),
                 "controller_errors": autopilot.get("controller_errors"),
                 "motor_stops": autopilot.get("motor_stops"),
                 "plant_crashes": plant.get("crashes"), "autopilot_crashes": autopilot.get("crashes"),
                 "crash_events": {"plant": plant.get("crash_events") or [],
                                  "autopilot": autopilot.get("crash_events") or []}}
    csv = log_dir / "plant.csv"
    if csv.exists():
        cols = read_csv(csv)
        dt = 1.0 / control_rate_hz
        t_s = np.arange(cols["t_us"].size) * dt  # session time across restarts (each row is one tick)
        downs = touchdowns(t_s, cols["truth_on_ground"], cols["truth_vd_mps"])
        out.update(airborne_s=float(np.sum(cols["truth_on_ground"] < 0.5) * dt),
                   armed_s=float(np.sum(cols["armed"] > 0.5) * dt), touchdowns=len(downs),
                   hardest_touchdown_mps=max((v for _, v in downs), default=None))
    texts = statustexts(log_dir / "gcs.tlog")
    out["failsafes"] = [t for t in texts if t.startswith("Failsafe")]
    out["statustexts"] = len(texts)
    return out


def format_session_summary(s: dict) -> list[str]:
    """A few lines for the console (missing figures shown as '?')."""
    def num(key: str, fmt: str = "{:g}") -> str:
        return "?" if s.get(key) is None else fmt.format(s[key])

    lines = [f"simulated {num('sim_time_s', '{:.1f}')} s ({num('ticks')} ticks), in the air "
             f"{num('airborne_s', '{:.1f}')} s, armed {num('armed_s', '{:.1f}')} s; deadline misses "
             f"{num('deadline_misses')}, plant restarts {num('restarts')}"]
    hard = "" if s.get("hardest_touchdown_mps") is None else f" (hardest {s['hardest_touchdown_mps']:.2f} m/s)"
    lines.append(f"touchdowns {num('touchdowns')}{hard}; controller errors {num('controller_errors')}, motor stops "
                 f"{num('motor_stops')}")
    events = s.get("crash_events") or {}

    def first(who: str) -> str:  # the first crash that process saw
        e = (events.get(who) or [None])[0]
        if not isinstance(e, dict):
            return ""
        unit = "deg" if e.get("kind") == "tilt" else "m/s"
        return f" (first: {e.get('kind')} {e.get('value', math.nan):.1f} {unit} at {e.get('t_s', math.nan):.1f} s)"

    lines.append(f"crashes: plant {num('plant_crashes')}{first('plant')}, autopilot {num('autopilot_crashes')}"
                 f"{first('autopilot')}")
    fs = s.get("failsafes") or []
    lines.append(f"failsafes {len(fs)}" + (": " + "; ".join(fs) if fs else ""))
    return lines


__all__ = ["session_summary", "format_session_summary", "statustexts", "touchdowns"]
