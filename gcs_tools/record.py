"""`sitl record FILE` — keep Zenoh telemetry as JSON lines; `sitl plot FILE` — plot a record.

A record has one JSON object per line: ``{"rx": unix time s, "key": "sitl/<vehicle>/<topic>", "payload": {...}}``
for samples, and ``{"rx", "key": "sitl/<vehicle>", "liveliness": "PUT"|"DELETE"}`` for vehicles coming and
going. Payloads are exactly what was published (docs/zenoh.md).
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import time
from pathlib import Path

import numpy as np
import zenoh

from gcs_tools.monitor import add_connect_argument, open_client, split_key, vehicle_key


def record(session: zenoh.Session, path: Path, key: str, duration_s: float | None) -> dict[str, int]:
    """Write every sample under ``key`` to ``path`` until ``duration_s`` passes (or Ctrl-C)."""
    lines: queue.SimpleQueue[tuple[str, str]] = queue.SimpleQueue()  # (count name, JSON line)
    counts = {"samples": 0, "liveliness": 0, "undecodable": 0}

    def on_sample(sample: zenoh.Sample) -> None:
        raw = sample.payload.to_bytes()
        try:
            payload = json.loads(raw)
        except ValueError:
            payload, counts["undecodable"] = raw.decode("utf-8", "replace"), counts["undecodable"] + 1
        lines.put(("samples", json.dumps({"rx": time.time(), "key": str(sample.key_expr), "payload": payload})))

    def on_token(sample: zenoh.Sample) -> None:
        kind = "PUT" if sample.kind == zenoh.SampleKind.PUT else "DELETE"
        lines.put(("liveliness", json.dumps({"rx": time.time(), "key": str(sample.key_expr), "liveliness": kind})))

    deadline = math.inf if duration_s is None else time.monotonic() + duration_s
    with path.open("w", encoding="utf-8") as fh:
        subs = [session.liveliness().declare_subscriber(key, on_token, history=True),
                session.declare_subscriber(f"{key}/**", on_sample)]
        try:
            while True:
                try:
                    kind, line = lines.get(timeout=0.1)
                except queue.Empty:
                    if time.monotonic() >= deadline:
                        break
                    continue
                fh.write(line + "\n")
                counts[kind] += 1
                if time.monotonic() >= deadline:
                    break
        except KeyboardInterrupt:
            pass
        for sub in subs:
            sub.undeclare()
        while True:  # what arrived before the undeclare
            try:
                kind, line = lines.get_nowait()
            except queue.Empty:
                break
            fh.write(line + "\n")
            counts[kind] += 1
    return counts


def run_record(args: argparse.Namespace) -> int:
    session = open_client(args.connect, "sitl record")
    if session is None:
        return 1
    path = Path(args.file)
    path.parent.mkdir(parents=True, exist_ok=True)
    with session:
        counts = record(session, path, vehicle_key(args.vehicle), args.duration)
    print(f"sitl record: {counts['samples']} samples, {counts['liveliness']} liveliness events -> {path}")
    return 0


def load_record(path: str | Path) -> tuple[dict[str, dict[str, list[dict]]], int]:
    """Samples of a record grouped ``{vehicle: {topic: [payload, ...]}}`` and the count of bad lines."""
    out: dict[str, dict[str, list[dict]]] = {}
    bad = 0
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            try:
                entry = json.loads(line)
                parsed = split_key(entry["key"]) if "payload" in entry else None
            except (ValueError, KeyError, TypeError, AttributeError):
                bad += 1
                continue
            if parsed is not None and isinstance(entry["payload"], dict):
                vehicle, topic = parsed
                out.setdefault(vehicle, {}).setdefault(topic, []).append(entry["payload"])
    return out, bad


def series(samples: list[dict], field: str) -> tuple[list[float], list[list[float]]]:
    """(t, values) of a vector field over samples sorted by t, skipping samples without it."""
    rows = sorted((s["t"], s[field]) for s in samples
                  if isinstance(s.get("t"), (int, float)) and isinstance(s.get(field), list))
    return [r[0] for r in rows], [[math.nan if v is None else v for v in r[1]] for r in rows]


def _array(samples: list[dict], field: str, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, (N, width) values) of a vector field; samples without it (None: not flying a setpoint) are NaN."""
    rows = sorted((s["t"], s.get(field)) for s in samples if isinstance(s.get("t"), (int, float)))
    t = np.array([r[0] for r in rows], dtype=float)
    v = np.full((len(rows), width), np.nan)
    for i, (_, value) in enumerate(rows):
        if isinstance(value, list) and len(value) >= width:
            v[i] = [math.nan if x is None else x for x in value[:width]]
    return t, v


def mode_segments(status: list[dict]) -> list[tuple[float, float, str, bool]]:
    """(t_start, t_end, mode, armed) of each stretch of the same mode and arming state, from status samples."""
    rows = sorted((s["t"], str(s.get("mode", "?")), bool(s.get("armed")))
                  for s in status if isinstance(s.get("t"), (int, float)))
    out: list[tuple[float, float, str, bool]] = []
    for t, mode, armed in rows:
        if out and out[-1][2:] == (mode, armed):
            out[-1] = (out[-1][0], t, mode, armed)
        else:
            if out:
                out[-1] = (out[-1][0], t, *out[-1][2:])
            out.append((t, t, mode, armed))
    return out


GROUND_H_M = 0.2  # below this altitude the vehicle is taken as on the ground (touching down, or landed)


def on_ground(status: list[dict], position: list[dict], t: np.ndarray) -> np.ndarray:
    """True at times t where the vehicle is on the ground: the latest status says on_ground or disarmed, or the
    measured altitude is below GROUND_H_M (a vehicle that touched down in Land is still armed for a moment)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros(len(t), bool)
    rows = sorted((s["t"], s.get("landed_state") == "on_ground" or not s.get("armed"))
                  for s in status if isinstance(s.get("t"), (int, float)))
    if rows:
        ts = np.array([r[0] for r in rows])
        flags = np.array([r[1] for r in rows])
        idx = np.searchsorted(ts, t, side="right") - 1
        out |= np.where(idx >= 0, flags[np.clip(idx, 0, None)], True)
    tp, pos = _array(position, "position_ned_m", 3)
    if tp.size:
        out |= np.interp(t, tp, -pos[:, 2]) < GROUND_H_M
    return out


MODE_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")


def plot_record(data: dict[str, dict[str, list[dict]]], out: str | Path) -> int:
    """Altitude and position against their setpoints, attitude (yaw unwrapped) against the desired one, the
    estimated wind (hidden while on the ground, where the drag inversion means nothing), flight modes shaded;
    one colour per vehicle. Returns the number of series drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gcs_tools.plots import unwrap_yaw

    fig, axes = plt.subplots(5, 1, figsize=(11, 11), sharex=True)
    drawn = 0
    modes_seen: dict[str, str] = {}
    for k, vehicle in enumerate(sorted(data)):
        topics = data[vehicle]
        c = MODE_COLORS[k % len(MODE_COLORS)] if len(data) > 1 else None
        tag = f"{vehicle} " if len(data) > 1 else ""
        t, pos = _array(topics.get("position", []), "position_ned_m", 3)
        _, ref = _array(topics.get("position", []), "reference_ned_m", 3)
        if t.size:
            axes[0].plot(t, -pos[:, 2], color=c or "tab:blue", lw=1.0, label=f"{tag}altitude")
            axes[0].plot(t, -ref[:, 2], color=c or "k", lw=0.9, ls="--", label=f"{tag}setpoint")
            for i, (name, col) in enumerate((("north", "tab:blue"), ("east", "tab:orange"))):
                axes[1].plot(t, pos[:, i], color=c or col, lw=1.0, label=f"{tag}{name}")
                axes[1].plot(t, ref[:, i], color=c or col, lw=0.9, ls="--", label=f"{tag}{name} setpoint")
            drawn += 6
        t, att = _array(topics.get("attitude", []), "euler_rad", 3)
        _, want = _array(topics.get("attitude", []), "desired_euler_rad", 3)
        if t.size:
            att, want = np.degrees(unwrap_yaw(att)), np.degrees(unwrap_yaw(want))
            want[on_ground(topics.get("status", []), topics.get("position", []), t), :2] = np.nan  # no tilt wanted
            for i, (name, col) in enumerate((("roll", "tab:blue"), ("pitch", "tab:orange"))):
                axes[2].plot(t, att[:, i], color=c or col, lw=0.9, label=f"{tag}{name}")
                axes[2].plot(t, want[:, i], color=c or col, lw=0.8, ls="--", alpha=0.8, label=f"{tag}{name} desired")
            axes[3].plot(t, att[:, 2], color=c or "tab:green", lw=1.0, label=f"{tag}yaw")
            axes[3].plot(t, want[:, 2], color=c or "k", lw=0.8, ls="--", label=f"{tag}yaw desired")
            drawn += 6
        t, w = _array(topics.get("wind", []), "wind_ned_mps", 3)
        if t.size:
            w[on_ground(topics.get("status", []), topics.get("position", []), t)] = np.nan
            axes[4].plot(t, np.hypot(w[:, 0], w[:, 1]), color=c or "tab:blue", lw=0.9, label=f"{tag}horizontal")
            axes[4].plot(t, -w[:, 2], color=c or "tab:green", lw=0.9, ls="-." if c else "-", label=f"{tag}up")
            drawn += 2
        for t0, t1, mode, armed in mode_segments(topics.get("status", [])):
            label = mode if armed else f"{mode} (disarmed)"
            color = modes_seen.setdefault(label, MODE_COLORS[len(modes_seen) % len(MODE_COLORS)])
            for ax in axes:
                ax.axvspan(t0, t1, color=color, alpha=0.12 if armed else 0.05, lw=0)
    for label, color in modes_seen.items():
        axes[0].plot([], [], color=color, lw=6, alpha=0.3, label=f"mode {label}")
    names = ("altitude h = −z [m]", "north, east [m]", "roll, pitch [°]", "yaw, unwrapped [°]",
             "estimated wind [m/s]")
    for ax, name in zip(axes, names):
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="upper left", fontsize=7, ncol=4, framealpha=0.8)
    axes[4].set_title("wind from the observer's disturbance estimate (eq 22 inverted; its vertical part also "
                      "carries the nominal-mass error); hidden on the ground", fontsize=8)
    axes[2].set_title("desired tilt hidden on the ground", fontsize=8)
    axes[-1].set_xlabel("simulation time [s]   (shaded: flight mode)")
    fig.suptitle(f"fxt-sitl Zenoh record — vehicle {', '.join(sorted(data))}", x=0.01, ha="left", fontsize=11)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.95, bottom=0.05, hspace=0.15)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return drawn


def run_plot(args: argparse.Namespace) -> int:
    path = Path(args.file)
    if path.is_dir():  # a flight's log folder: the flight's figures (gcs_tools.report)
        from gcs_tools.report import plot_folder

        return plot_folder(path, args.out)
    try:
        data, bad = load_record(path)
    except OSError as exc:
        print(f"sitl plot: error: cannot read {args.file}: {exc.strerror}", file=sys.stderr)
        return 1
    if args.vehicle not in (None, "all"):
        data = {k: v for k, v in data.items() if k == args.vehicle}
    if not any(series(topics.get(topic, []), field)[0] for topics in data.values() for topic, field in PLOTTED):
        print(f"sitl plot: error: no position, attitude or wind samples in {args.file}", file=sys.stderr)
        return 1
    out = Path(args.out) if args.out else path.with_suffix(".png")
    out.parent.mkdir(parents=True, exist_ok=True)
    drawn = plot_record(data, out)
    note = f" ({bad} unreadable lines skipped)" if bad else ""
    print(f"sitl plot: {drawn} series from {len(data)} vehicle(s) -> {out}{note}")
    return 0


PLOTTED = (("position", "position_ned_m"), ("attitude", "euler_rad"), ("wind", "wind_ned_mps"))


def register(subparsers) -> None:
    p = subparsers.add_parser("record", help="record Zenoh telemetry to a JSON-lines file",
                              description="Record every Zenoh telemetry sample of the vehicles (and their coming "
                                          "and going) to a JSON-lines file, for `sitl plot`.")
    p.add_argument("file", metavar="FILE", help="JSON-lines file to write")
    add_connect_argument(p)
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.set_defaults(func=run_record)
    q = subparsers.add_parser("plot", help="plot a `sitl record` file, or a flight's log folder",
                              description="Plot a `sitl record` JSON-lines file (altitude and position against "
                                          "their setpoints, attitude, estimated wind, flight modes shaded) or a "
                                          "flight's log folder (the figures of `sitl fly`, see `sitl report`).")
    q.add_argument("file", metavar="FILE|DIR", help="a `sitl record` file, or a folder with flight.csv or "
                                                    "plant.csv + autopilot.csv")
    q.add_argument("--out", default=None, metavar="PNG|DIR",
                   help="the PNG to write (default: FILE with .png) or, for a folder, where the figures go "
                        "(default DIR/plots)")
    q.add_argument("--vehicle", metavar="ID|all", default="all", help="vehicle of the record to plot (default all)")
    q.set_defaults(func=run_plot)
