"""Soak: a long `sitl up` hover with a ground station, a Zenoh monitor and fuzz traffic (issue 11; not a test).

    python -m benchmarks.soak --minutes 30 [--fuzz-hz 100] [--keep DIR]

`sitl up` (paced lockstep, calm air) is started on free ports; `sitl takeoff 3 --wait` lifts the vehicle; then,
for the rest of the run, at once:

- a ground station (pymavlink, sitl's own ``Link``): HEARTBEAT at 1 Hz, a PARAM_REQUEST_READ every 0.5 s
  (its round trip to the PARAM_VALUE measured), the vehicle's HEARTBEAT gaps and crash reports followed;
- a Zenoh monitor (a subscriber to ``sitl/<v>/**``): samples counted, the longest gap of the status topic;
- fuzz at the GCS port from another socket, ``--fuzz-hz`` datagrams/s: random bytes, frames with a bad CRC,
  truncated frames, valid PARAM_SET/COMMAND_LONG/MISSION_* with nonsense values;
- both processes' resident memory (``/proc/PID/status`` VmRSS) sampled every 10 s.

At the end `sitl up` stops and prints its session summary; this prints the figures: deadline misses and late
ticks, speed factor achieved, the HIL round trip p50/p99 (plant_summary.json), the ground station's parameter
round trip p50/p99 and longest HEARTBEAT gap, the Zenoh samples and longest status gap, the fuzz counts, the
hover's altitude range (the vehicle's GLOBAL_POSITION_INT), and each process's RSS after the first minute and at
the end (growth in MB and MB/h). Nothing is asserted. Ports are picked free; run it where nothing else flies.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

SITL = [sys.executable, "-m", "gcs_tools.cli"]
RSS_EVERY_S = 10.0
WARMUP_S = 60.0  # RSS growth is counted from here (imports, caches and buffers are in place by then)


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def children(pid: int) -> dict[str, int]:
    out = {}
    for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
        cmd = Path(f"/proc/{child}/cmdline").read_bytes()
        out["plant" if b"sitl_plant" in cmd else "autopilot"] = int(child)
    return out


def fuzz(address: tuple[str, int], rate_hz: float, stop: threading.Event, counts: dict, seed: int = 11) -> None:
    """Datagrams at ``rate_hz`` until ``stop``: random bytes, bad CRCs, truncated and nonsense-valued frames."""
    from pymavlink.dialects.v20 import common as M

    rng = random.Random(seed)
    mav = M.MAVLink(None, srcSystem=77, srcComponent=190)
    valid = [mav.param_set_encode(1, 1, b"NOM_MASS", float("nan"), M.MAV_PARAM_TYPE_REAL32),
             mav.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32),
             mav.command_long_encode(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0),
             mav.command_long_encode(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 1e9),
             mav.mission_count_encode(1, 1, 65535, 0), mav.mission_request_int_encode(1, 1, 4242, 0),
             mav.mission_set_current_encode(1, 1, 999), mav.param_request_read_encode(1, 1, b"", -7)]
    frames = [m.pack(mav) for m in valid]
    period = 1.0 / rate_hz
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        next_t = time.monotonic()
        while not stop.is_set():
            kind = rng.randrange(4)
            frame = frames[rng.randrange(len(frames))]
            if kind == 0:
                data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280)))
            elif kind == 1:
                i = rng.randrange(10, len(frame))
                data = frame[:i] + bytes([frame[i] ^ 0xFF]) + frame[i + 1:]
            elif kind == 2:
                data = frame[:rng.randrange(1, len(frame))]
            else:
                data = frame
            try:
                s.sendto(data, address)
                counts[("random", "bad_crc", "truncated", "valid")[kind]] += 1
            except OSError:
                counts["send_errors"] += 1
            next_t += period
            stop.wait(max(0.0, next_t - time.monotonic()))


def zenoh_monitor(endpoint: str, vehicle: str, stop: threading.Event, out: dict) -> None:
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    last = {"status": None}

    def on_sample(sample) -> None:
        out["samples"] += 1
        if str(sample.key_expr).endswith("/status"):
            now = time.monotonic()
            if last["status"] is not None:
                out["max_status_gap_s"] = max(out["max_status_gap_s"], now - last["status"])
            last["status"] = now

    sub = session.declare_subscriber(f"sitl/{vehicle}/**", on_sample)
    stop.wait()
    sub.undeclare()
    session.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.soak", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=30.0, help="length of the hover (default 30)")
    p.add_argument("--fuzz-hz", type=float, default=100.0, help="fuzz datagrams per second (default 100)")
    p.add_argument("--keep", metavar="DIR", help="keep sitl up's logs here (default: a temporary folder)")
    args = p.parse_args(argv)
    run_s = args.minutes * 60.0
    log_dir = Path(args.keep).resolve() if args.keep else Path(tempfile.mkdtemp(prefix="soak-"))
    gs_port, zenoh_port = free_port(), free_port(socket.SOCK_STREAM)
    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    up = subprocess.Popen([*SITL, "up", "--plant-port", "0", "--gcs-port", "0", "--gcs-output",
                           f"127.0.0.1:{gs_port}", "--zenoh-listen", endpoint, "--params",
                           str(log_dir / "params.json"), "--log-dir", str(log_dir), "--duration", repr(run_s + 30.0)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    banner = up.stdout.readline()
    print(banner, end="", flush=True)
    m = re.search(r"GCS link listening on [\d.]+:(\d+)", banner)
    pids = children(up.pid)
    connect = ["--connect", f"udpin:127.0.0.1:{gs_port}"]
    r = subprocess.run([*SITL, "takeoff", "3", "--wait", "--max-time", "60", *connect], capture_output=True, text=True)
    print(r.stdout.strip() or r.stderr.strip(), flush=True)

    from gcs_tools.mission_cmd import Link

    link = Link(f"udpin:127.0.0.1:{gs_port}", 10.0)
    gcs_port = m.group(1) if m else None
    stop = threading.Event()
    fuzz_counts = {"random": 0, "bad_crc": 0, "truncated": 0, "valid": 0, "send_errors": 0}
    zen = {"samples": 0, "max_status_gap_s": 0.0}
    threads = [threading.Thread(target=zenoh_monitor, args=(endpoint, "1", stop, zen), daemon=True)]
    if gcs_port is not None:
        threads.append(threading.Thread(target=fuzz, args=(("127.0.0.1", int(gcs_port)), args.fuzz_hz, stop,
                                                           fuzz_counts), daemon=True))
    for t in threads:
        t.start()
    rss: dict[str, list[tuple[float, float]]] = {name: [] for name in pids}
    param_rtt_ms, alt_m, heartbeat_gap_s = [], [], 0.0
    t0 = time.monotonic()
    next_rss, next_param, last_hb, asked = t0, t0, t0, None
    ml = link.mavutil.mavlink
    try:
        while (now := time.monotonic()) - t0 < run_s and up.poll() is None:
            if now >= next_rss:
                for name, pid in pids.items():
                    rss[name].append((now - t0, rss_mb(pid)))
                next_rss += RSS_EVERY_S
            if now >= next_param:
                link.send(link.mav.param_request_read_encode(link.target[0], 1, b"MPC_XY_CRUISE", -1))
                asked, next_param = now, now + 0.5
            msg = link.recv(("HEARTBEAT", "PARAM_VALUE", "GLOBAL_POSITION_INT"), 0.2)
            if msg is None:
                continue
            kind, now = msg.get_type(), time.monotonic()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                heartbeat_gap_s, last_hb = max(heartbeat_gap_s, now - last_hb), now
            elif kind == "PARAM_VALUE" and msg.param_id == "MPC_XY_CRUISE" and asked is not None:
                param_rtt_ms.append((now - asked) * 1e3)
                asked = None
            elif kind == "GLOBAL_POSITION_INT":
                alt_m.append(msg.relative_alt * 1e-3)
    finally:
        stop.set()
        link.close()
        for t in threads:
            t.join(5.0)
        if up.poll() is None:
            up.send_signal(2)  # Ctrl-C: sitl up stops both and prints its summary
        rest, _ = up.communicate(timeout=60)
    print(rest, end="")
    plant = json.loads((log_dir / "plant_summary.json").read_text()) if (log_dir / "plant_summary.json").exists() else {}
    autopilot = json.loads((log_dir / "autopilot_summary.json").read_text()) \
        if (log_dir / "autopilot_summary.json").exists() else {}

    def pct(values, q) -> float:
        return float(np.percentile(values, q)) if values else math.nan

    rtt = plant.get("rtt_ms", {})
    print(f"\nsoak: {(time.monotonic() - t0) / 60:.1f} min hover; plant {plant.get('ticks')} ticks, deadline misses "
          f"{plant.get('deadline_misses')}, late ticks {plant.get('late_ticks')}, speed factor achieved "
          f"{plant.get('speed_factor_achieved')}, crashes {plant.get('crashes')} (autopilot {autopilot.get('crashes')})")
    print(f"  HIL round trip p50 {rtt.get('p50', math.nan):.3f} ms, p99 {rtt.get('p99', math.nan):.3f} ms, max "
          f"{rtt.get('max', math.nan):.2f} ms; autopilot compute p99 "
          f"{autopilot.get('timing', {}).get('compute_ms', {}).get('p99', math.nan):.3f} ms")
    print(f"  ground station: {len(param_rtt_ms)} parameter reads, round trip p50 {pct(param_rtt_ms, 50):.1f} ms, "
          f"p99 {pct(param_rtt_ms, 99):.1f} ms; longest HEARTBEAT gap {heartbeat_gap_s:.2f} s; altitude "
          f"{min(alt_m, default=math.nan):.2f}..{max(alt_m, default=math.nan):.2f} m; crash reports {len(link.crashes)}")
    print(f"  Zenoh: {zen['samples']} samples, longest status gap {zen['max_status_gap_s']:.2f} s")
    print(f"  fuzz: {fuzz_counts}; the autopilot dropped {sum(autopilot.get('gcs', {}).get('drops', {}).values())} "
          f"bad frames, service errors {autopilot.get('gcs', {}).get('service_errors')}")
    for name, samples in rss.items():
        after = [mb for t, mb in samples if t >= WARMUP_S] or [mb for _, mb in samples]
        if after:
            hours = max((samples[-1][0] - max(WARMUP_S, samples[0][0])) / 3600.0, 1e-9)
            growth = after[-1] - after[0]
            print(f"  RSS {name}: {after[0]:.1f} MB after {WARMUP_S:.0f} s, {after[-1]:.1f} MB at the end: "
                  f"{growth:+.2f} MB ({growth / hours:+.2f} MB/h)")
    print(f"  logs: {log_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
