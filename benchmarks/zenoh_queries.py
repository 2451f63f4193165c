"""A Zenoh query flood against the control loop (issue 11): deadline misses with and without it.

    python -m benchmarks.zenoh_queries [--duration S] [--rate HZ] [--repeat N] [--out DIR] [--param-sets]
                                       [--rt-priority N]

Flies the paper scenario in free-running real time (``sitl latency``'s clock: a tick whose reply misses its
deadline is a miss, counted by the plant) with Zenoh telemetry on, for ``--duration`` s. In the second half a
client asks ``sitl/1/snapshot`` and ``sitl/1/params`` (alternately) at ``--rate`` queries per second. Prints
the deadline misses, the round trip and the autopilot process's CPU use (all its threads, from /proc) of the
quiet half and of the flooded half, and the replies received. ``--param-sets``: a PARAM_SET flood over the GCS
link instead (each accepted write saved, write + fsync + rename, before its PARAM_VALUE), replies = echoes. Opens Zenoh's port
7447: run it in a network namespace of its own. The machine is shared: compare figures of one sitting.
"""

from __future__ import annotations

import argparse
import os
import re
import select
import socket
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from autopilot.timing import distribution
from gcs_tools.flightlogs import read_csv
from gcs_tools.launch import TwoProcessFlight


QUIET_FROM_S = 2.0  # the quiet half's figures start here (after start-up)


def flood(rate_hz: float, start_s: float, stop: threading.Event, counts: dict) -> None:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", '["tcp/127.0.0.1:7447"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    keys = ("sitl/1/snapshot", "sitl/1/params")

    def on_reply(reply) -> None:
        counts["ok" if reply.ok is not None else "err"] += 1

    try:
        time.sleep(max(0.0, start_s - time.monotonic()))
        t0, k = time.monotonic(), 0
        while not stop.is_set():
            session.get(keys[k % 2], on_reply, timeout=2.0)
            counts["sent"] += 1
            k += 1
            time.sleep(max(0.0, t0 + k / rate_hz - time.monotonic()))
        time.sleep(0.5)  # the last replies
    finally:
        session.close()


def param_flood(rate_hz: float, start_s: float, stop: threading.Event, counts: dict, port: int) -> None:
    """PARAM_SETs of MPC_XY_CRUISE (alternating values) at ``rate_hz``; each echo (PARAM_VALUE) counted."""
    from pymavlink.dialects.v20 import common as mavlink2

    mav, parser = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190), mavlink2.MAVLink(None)
    parser.robust_parsing = True
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        time.sleep(max(0.0, start_s - time.monotonic()))
        t0, k = time.monotonic(), 0
        while not stop.is_set():
            msg = mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", 4.0 + 0.5 * (k % 2), mavlink2.MAV_PARAM_TYPE_REAL32)
            sock.sendto(msg.pack(mav), ("127.0.0.1", port))
            counts["sent"] += 1
            k += 1
            while (left := t0 + k / rate_hz - time.monotonic()) > 0:
                if select.select([sock], [], [], left)[0]:
                    msgs = parser.parse_buffer(sock.recv(65535)) or []
                    counts["ok"] += sum(m.get_type() == "PARAM_VALUE" for m in msgs)


def run(out: Path, duration_s: float, rate_hz: float, kind: str = "queries", rt_priority: int = 0) -> dict:
    flight = TwoProcessFlight(out, scenario="paper", duration_s=duration_s, realtime=True, zenoh=True, gcs=True,
                              rt_priority=rt_priority,
                              autopilot_overrides={"gcs": {"listen_port": 0, "outputs": [],
                                                           "param_file": str(out.resolve() / "params.json")}})
    counts = {"sent": 0, "ok": 0, "err": 0}
    stop = threading.Event()
    flight.start()
    half_s = duration_s / 2.0
    if kind == "queries":
        thread = threading.Thread(target=flood, args=(rate_hz, time.monotonic() + half_s, stop, counts), daemon=True)
    else:
        port = int(re.search(r"GCS link: listening on [\d.]+:(\d+)", flight.artifacts.autopilot_log.read_text()).group(1))
        thread = threading.Thread(target=param_flood, args=(rate_hz, time.monotonic() + half_s, stop, counts, port),
                                  daemon=True)
    if rate_hz > 0:
        thread.start()
    try:
        time.sleep(QUIET_FROM_S)  # start-up (imports, first ticks) is not the loop's cost
        cpu = [_cpu_s(flight.autopilot.pid)]
        time.sleep(max(0.0, half_s - QUIET_FROM_S - 0.2))
        cpu.append(_cpu_s(flight.autopilot.pid))  # the quiet half
        time.sleep(half_s - 0.6)
        cpu.append(_cpu_s(flight.autopilot.pid))  # the flooded half, to just before the end
        flight.wait()
    finally:
        stop.set()
        flight.kill()
    if rate_hz > 0:
        thread.join(5.0)
    plant = read_csv(out / "plant_timing.csv")
    t_s = plant["t_us"] * 1e-6
    miss = np.nan_to_num(plant["deadline_miss"]).astype(bool)
    quiet = (t_s >= QUIET_FROM_S) & (t_s < half_s)
    flooded = t_s >= half_s + 0.5  # the flood starts on the wall clock, ~at half time
    rtt_ms = plant["rtt_us"] * 1e-3
    return {"quiet_misses": int(miss[quiet].sum()), "quiet_ticks": int(quiet.sum()),
            "flood_misses": int(miss[flooded].sum()), "flood_ticks": int(flooded.sum()),
            "quiet_rtt_ms": distribution(rtt_ms[quiet]), "flood_rtt_ms": distribution(rtt_ms[flooded]),
            "quiet_cpu_pct": 100 * (cpu[1] - cpu[0]) / (half_s - QUIET_FROM_S - 0.2),
            "flood_cpu_pct": 100 * (cpu[2] - cpu[1]) / (half_s - 0.6), **counts}


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.zenoh_queries", description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=20.0, metavar="S")
    p.add_argument("--rate", type=float, default=150.0, metavar="HZ", help="queries per second (0: none)")
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="both control loops at SCHED_FIFO N (other processes' load out of the figures)")
    p.add_argument("--param-sets", action="store_true",
                   help="flood PARAM_SETs over the GCS link instead (each saved: write + fsync before its echo)")
    p.add_argument("--out", metavar="DIR", help="keep the flights' logs here")
    args = p.parse_args(argv)
    base = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="zenoh_queries_"))
    for i in range(args.repeat):
        r = run(base / f"run{i}", args.duration, args.rate, "param_sets" if args.param_sets else "queries",
                args.rt_priority)
        print(f"run {i}: quiet half {r['quiet_misses']} misses / {r['quiet_ticks']} ticks; "
              f"{args.rate:g} {'PARAM_SETs' if args.param_sets else 'queries'}/s half {r['flood_misses']} misses / {r['flood_ticks']} ticks; "
              f"queries sent {r['sent']}, replies {r['ok']} ok, {r['err']} errors; round trip p99/max ms quiet "
              f"{r['quiet_rtt_ms']['p99']:.2f}/{r['quiet_rtt_ms']['max']:.2f}, flooded "
              f"{r['flood_rtt_ms']['p99']:.2f}/{r['flood_rtt_ms']['max']:.2f}; autopilot CPU quiet "
              f"{r['quiet_cpu_pct']:.1f} %, flooded {r['flood_cpu_pct']:.1f} %", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
