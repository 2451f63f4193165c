"""`sitl monitor` — a live terminal view of one or many vehicles over Zenoh; `sitl router` — a zenoh router.

Vehicles are discovered by their liveliness tokens ``sitl/<vehicle>``; each row shows the latest
``status``, ``position``, ``state``, ``attitude``, ``wind`` samples and the bridged MAVLink SYS_STATUS and
GPS_RAW_INT (docs/zenoh.md) in 80 columns; ``--wide`` adds ``estimator`` and ``timing``.
``--once`` queries every vehicle's ``sitl/<vehicle>/snapshot`` and prints one table.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time

import zenoh
from rich import box
from rich.console import Console
from rich.live import Live
from rich.table import Table

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def open_client(endpoints: list[str] | None, prog: str) -> zenoh.Session | None:
    """A client session to ``endpoints`` (default tcp/127.0.0.1:7447), or None after a one-line error."""
    endpoints = endpoints or [DEFAULT_ENDPOINT]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    conf.insert_json5("scouting/multicast/enabled", "false")
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{prog}: error: no zenoh node answers at {', '.join(endpoints)} "
              f"(is the autopilot or a router running?): {first}", file=sys.stderr)
        return None


def vehicle_key(vehicle: str | None) -> str:
    """Key expression of the vehicles to watch: ``sitl/*`` for all, else ``sitl/<id>``."""
    return "sitl/*" if vehicle in (None, "", "all") else f"sitl/{vehicle}"


def split_key(key: str) -> tuple[str, str] | None:
    """``sitl/<vehicle>/<topic>`` → (vehicle, topic); None for other keys."""
    parts = key.split("/", 2)
    if len(parts) != 3 or parts[0] != "sitl":
        return None
    return parts[1], parts[2]


class FleetView:
    """Latest payload per vehicle and topic, fed from zenoh callbacks (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.latest: dict[str, dict[str, dict]] = {}
        self.alive: dict[str, bool] = {}
        self.last_rx: dict[str, float] = {}
        self.bad_samples = 0

    def on_sample(self, sample: zenoh.Sample) -> None:
        try:
            parsed = split_key(str(sample.key_expr))
            payload = json.loads(sample.payload.to_bytes())
            if parsed is None or not isinstance(payload, dict):
                raise ValueError("not a sitl telemetry sample")
        except Exception:  # malformed traffic is counted, never fatal
            self.bad_samples += 1
            return
        self.update(*parsed, payload)

    def update(self, vehicle: str, topic: str, payload: dict) -> None:
        with self._lock:
            self.latest.setdefault(vehicle, {})[topic] = payload
            self.alive.setdefault(vehicle, True)
            self.last_rx[vehicle] = time.monotonic()

    def load_snapshot(self, snapshot: dict) -> None:
        vehicle = str(snapshot.get("vehicle", "?"))
        for topic, payload in (snapshot.get("topics") or {}).items():
            if isinstance(payload, dict):
                self.update(vehicle, topic, payload)
        with self._lock:
            self.latest.setdefault(vehicle, {})["snapshot"] = snapshot
            self.alive[vehicle] = True

    def on_liveliness(self, sample: zenoh.Sample) -> None:
        parts = str(sample.key_expr).split("/")
        if len(parts) == 2 and parts[0] == "sitl":
            with self._lock:
                self.alive[parts[1]] = sample.kind == zenoh.SampleKind.PUT
                self.latest.setdefault(parts[1], {})

    def table(self, now: float | None = None, wide: bool = False) -> Table:
        """The fleet as a table: :data:`COLUMNS` (fits 80 columns), or with ``wide`` :data:`WIDE_COLUMNS` too."""
        now = time.monotonic() if now is None else now
        columns = COLUMNS + (WIDE_COLUMNS if wide else ())
        table = Table(title="fxt-sitl vehicles on Zenoh", box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
                      title_justify="left")
        for col in columns:
            table.add_column(col, justify="left" if col in ("vehicle", "mode", "GPS") else "right", no_wrap=True)
        with self._lock:
            rows = [(v, dict(self.latest.get(v, {})), self.alive.get(v, False), self.last_rx.get(v))
                    for v in sorted(set(self.latest) | set(self.alive))]
        for vehicle, topics, alive, rx in rows:
            cells = vehicle_row(vehicle, topics, alive, None if rx is None else now - rx)
            table.add_row(*(cells if wide else cells[:len(COLUMNS)]))
        return table


def _fmt(values, scale: float = 1.0, digits: int = 2) -> str:
    if values is None:
        return "—"
    if not isinstance(values, (list, tuple)):
        values = [values]
    return " ".join("—" if v is None or not math.isfinite(v) else f"{v * scale:.{digits}f}" for v in values)


#: The compact table (80 columns): what a pilot looks at.
COLUMNS = ("vehicle", "mode", "alt m", "m/s", "hdg°", "batt", "GPS", "item", "wind m/s", "age s")
#: ``--wide`` adds the engineer's columns.
WIDE_COLUMNS = ("t s", "N E D m", "roll pitch yaw °", "disturb. x y z m/s²", "p99 period/cpu ms", "drops")
GPS_FIX = {0: "none", 1: "none", 2: "2D", 3: "3D", 4: "DGPS", 5: "RTKf", 6: "RTK"}


def _mavlink(topics: dict[str, dict], name: str) -> dict:
    return (topics.get(f"mavlink/{name}") or {}).get("fields") or {}


def vehicle_row(vehicle: str, topics: dict[str, dict], alive: bool, age_s: float | None) -> list[str]:
    """The cells of one vehicle's row (:data:`COLUMNS` then :data:`WIDE_COLUMNS`); a vehicle whose token went
    away is shown red."""
    status = topics.get("status", {})
    pos = topics.get("position", {})
    att = topics.get("attitude", {})
    est = topics.get("estimator", {})
    wind = topics.get("wind", {})
    timing = topics.get("timing", {})
    state = topics.get("state", {})
    t = max((p.get("t", -math.inf) for p in topics.values() if isinstance(p.get("t"), (int, float))),
            default=None)
    ned = pos.get("position_ned_m")
    alt = pos.get("altitude_m", -ned[2] if isinstance(ned, list) and ned[2] is not None else None)
    vel = state.get("velocity_ned_mps")
    speed = math.hypot(vel[0], vel[1]) if isinstance(vel, list) and None not in vel[:2] else None
    euler = att.get("euler_rad")
    heading = round(math.degrees(euler[2])) % 360 if isinstance(euler, list) and euler[2] is not None else None
    battery = _mavlink(topics, "SYS_STATUS").get("battery_remaining")
    gps = _mavlink(topics, "GPS_RAW_INT")
    gps_txt = f"{GPS_FIX.get(gps.get('fix_type'), '?')} {gps.get('satellites_visible', '?')}" if gps else "—"
    current, count = status.get("mission_current"), status.get("mission_count")
    item = f"{current}/{count}" if count else "—"
    wind_txt = "—"  # on the ground the drag inversion of the disturbance estimate means nothing
    landed = status.get("landed_state") == "on_ground" or status.get("armed") is False
    if wind.get("wind_ned_mps") is not None and not landed:
        wind_txt = f"{wind.get('horizontal_speed_mps', 0.0):.1f}@{wind.get('direction_from_deg', 0.0):03.0f}"
    dist = est.get("disturbance_estimate")
    armed = status.get("armed")
    period = (timing.get("period_error_ms") or {}).get("p99")
    compute = (timing.get("compute_ms") or {}).get("p99")
    drops = (timing.get("telemetry") or topics.get("snapshot", {}).get("bridge") or {}).get("dropped")
    mode = str(status.get("mode", "—"))
    if armed is not None:
        mode += " [bold red]armed[/]" if armed else " disarmed"
    return [f"[green]{vehicle}[/]" if alive else f"[red]{vehicle} (gone)[/]", mode, _fmt(alt), _fmt(speed, digits=1),
            _fmt(heading, digits=0), "—" if battery is None or battery < 0 else f"{battery}%", gps_txt, item,
            wind_txt, _fmt(age_s, digits=1),
            _fmt(t, digits=1), _fmt(ned), _fmt(euler, math.degrees(1), 1),
            _fmt(dist[:3] if isinstance(dist, list) else None), f"{_fmt(period)}/{_fmt(compute)}",
            "—" if drops is None else str(drops)]


def _snapshots(session: zenoh.Session, view: FleetView, key: str, timeout_s: float) -> None:
    """Fill ``view`` from the snapshot queryable of every vehicle matching ``key``."""
    for reply in session.get(f"{key}/snapshot", timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            snap = json.loads(reply.ok.payload.to_bytes())
            if isinstance(snap, dict):
                view.load_snapshot(snap)
        except ValueError:
            view.bad_samples += 1


def discover(session: zenoh.Session, key: str, timeout_s: float, settle_s: float = 0.3) -> list[str]:
    """Vehicle ids whose liveliness token matches ``key``, waiting up to ``timeout_s`` for the first.

    Tokens come from a history subscriber and repeated liveliness queries (a query made while a peer is
    joining the network can come back empty), collected for ``settle_s`` after the first is seen.
    """
    found: set[str] = set()

    def add(k) -> None:
        parts = str(k).split("/")
        if len(parts) == 2:
            found.add(parts[1])

    sub = session.liveliness().declare_subscriber(
        key, lambda s: add(s.key_expr) if s.kind == zenoh.SampleKind.PUT else None, history=True)
    deadline = time.monotonic() + timeout_s
    first_seen = None
    try:
        while True:
            for reply in session.liveliness().get(key, timeout=min(1.0, timeout_s)):
                if reply.ok is not None:
                    add(reply.ok.key_expr)
            now = time.monotonic()
            if found and first_seen is None:
                first_seen = now
            if now >= deadline or (first_seen is not None and now - first_seen >= settle_s):
                return sorted(found)
            time.sleep(0.1)
    finally:
        sub.undeclare()


def run_monitor(args: argparse.Namespace) -> int:
    session = open_client(args.connect, "sitl monitor")
    if session is None:
        return 1
    console = Console() if sys.stdout.isatty() else Console(width=200 if args.wide else 80)
    key = vehicle_key(args.vehicle)
    view = FleetView()
    with session:
        if args.once:
            vehicles = discover(session, key, args.timeout)
            for vehicle in vehicles:
                view.alive[vehicle] = True
            if vehicles:
                _snapshots(session, view, key, args.timeout)
            deadline = time.monotonic() + args.timeout
            while time.monotonic() < deadline:  # a vehicle that joined a moment ago: its queryable comes later
                missing = [v for v in vehicles if "snapshot" not in view.latest.get(v, {})]
                if not missing:
                    break
                for vehicle in missing:
                    _snapshots(session, view, vehicle_key(vehicle), min(1.0, args.timeout))
            if not view.latest and not vehicles:
                print(f"sitl monitor: no vehicle {'' if key == 'sitl/*' else key + ' '}found within "
                      f"{args.timeout:g} s", file=sys.stderr)
                return 1
            console.print(view.table(wide=args.wide))
            return 0
        session.liveliness().declare_subscriber(key, view.on_liveliness, history=True)
        session.declare_subscriber(f"{key}/**", view.on_sample)
        _snapshots(session, view, key, args.timeout)
        deadline = math.inf if args.duration is None else time.monotonic() + args.duration
        try:
            with Live(view.table(wide=args.wide), console=console, refresh_per_second=4) as live:
                while time.monotonic() < deadline:
                    time.sleep(0.25)
                    live.update(view.table(wide=args.wide))
        except KeyboardInterrupt:
            pass
    return 0


def run_router(args: argparse.Namespace) -> int:
    """A zenoh router in this Python process (the eclipse-zenoh runtime in router mode), until interrupted."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps(args.listen or [DEFAULT_ENDPOINT]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        print(f"sitl router: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    print(f"sitl router: zenoh router {session.zid()} listening on {', '.join(args.listen or [DEFAULT_ENDPOINT])}",
          flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        stop.wait()
    except KeyboardInterrupt:
        pass
    session.close()
    return 0


def add_connect_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", metavar="ENDPOINT", action="append", default=None,
                        help=f"zenoh endpoint of the autopilot or a router (default {DEFAULT_ENDPOINT}; repeatable)")
    parser.add_argument("--vehicle", metavar="ID|all", default="all", help="vehicle id to watch (default all)")


def register(subparsers) -> None:
    p = subparsers.add_parser("monitor", help="live terminal view of the vehicles on Zenoh",
                              description="A live table of every vehicle on Zenoh (discovered by its liveliness "
                                          "token): mode and arming, altitude, speed, attitude, battery, GPS, "
                                          "mission item, wind, loop timing; 80 columns wide. --once prints one "
                                          "table from the vehicles' snapshots.")
    add_connect_argument(p)
    p.add_argument("--once", action="store_true", help="print one snapshot table and exit (1 if no vehicle)")
    p.add_argument("--timeout", type=float, default=3.0, metavar="S", help="discovery/query timeout (default 3 s)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--wide", action="store_true",
                   help="also N E D, attitude, disturbance estimate, loop timing, telemetry drops (~170 columns)")
    p.set_defaults(func=run_monitor)
    r = subparsers.add_parser("router", help="run a zenoh router (Python runtime) for machines without zenohd",
                              description="Run a zenoh router in this process (the eclipse-zenoh runtime in router "
                                          "mode, the same code zenohd runs) until Ctrl-C or SIGTERM. Start every "
                                          "autopilot with --zenoh-connect tcp/HOST:7447 and point monitors at it.")
    r.add_argument("--listen", metavar="ENDPOINT", action="append", default=None,
                   help=f"listen endpoint (default {DEFAULT_ENDPOINT}; repeatable)")
    r.set_defaults(func=run_router)
