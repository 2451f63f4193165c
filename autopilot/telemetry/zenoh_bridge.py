"""Zenoh telemetry bridge of the autopilot: non-blocking publishing off the 100 Hz control path.

``ZenohBridge.publish(topic, payload)`` rate-limits per topic, appends to a bounded queue (oldest dropped
and counted) and returns; a worker thread encodes JSON and puts on ``sitl/<vehicle>/<topic>``. The bridge
also holds the liveliness token ``sitl/<vehicle>`` and the queryables ``sitl/<vehicle>/snapshot`` (and
``…/params`` when given a callback), answered by a thread of their own, at most :data:`QUERY_RATE_HZ` per
second each (a flood beyond is dropped inside zenoh), from a reply rebuilt at most every :data:`QUERY_REFRESH_S`.
Key space, payloads and deployment: docs/zenoh.md.

Session (see :func:`build_zenoh_config`): by default a peer LISTENING on tcp/127.0.0.1:7447 with multicast
scouting off, so a client connecting there sees the data with no router. With ``connect`` endpoints, a json5
``config_file`` or $ZENOH_CONFIG it joins a router; zenoh's connect retry keeps trying while the router is
down or after it dies, and publishing never waits for it (puts use CongestionControl.DROP).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import logging
import math
import os
import threading
import time
from typing import Any, Callable, Mapping

import zenoh

from autopilot.config import AutopilotConfig, ZenohParams
from autopilot.telemetry import schema
from autopilot.telemetry.schema import MAVLINK_PREFIX, schema_id
from sitl_common.config import ConfigError

log = logging.getLogger("autopilot.telemetry")

DEFAULT_LISTEN = ZenohParams().listen
#: zenoh's reconnection schedule for connect endpoints (ms): first retry, ceiling, growth factor.
CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
EARLY_S = 0.5e-3  # rate-gate tolerance for early samples, s (well under a 100 Hz tick)
_RESERVED_SNAPSHOT_KEYS = frozenset({"schema", "t", "vehicle", "topics", "bridge"})
QUERY_REFRESH_S = 0.1  # a queryable's reply is rebuilt at most this often; queries in between get the last one
QUERY_RATE_HZ = 50.0  # queries answered per second per queryable, at most (a monitor asks 1-2 a second)
QUERY_BACKLOG = 8  # queries waiting per queryable; zenoh drops the oldest beyond (never reaching Python)
QUERY_IDLE_S = 0.01  # how often the query thread looks for queries when there were none


def build_zenoh_config(params: ZenohParams, environ: Mapping[str, str] | None = None,
                       *, listen: tuple[str, ...] | None = None, connect: tuple[str, ...] | None = None
                       ) -> zenoh.Config:
    """The session's zenoh.Config.

    A json5 file (``params.config_file``, else $ZENOH_CONFIG) is taken as it is, except that ``connect``
    endpoints, if given, replace its connect list. Otherwise: peer mode, multicast scouting off, listening
    on ``params.listen`` (dropped when ``connect`` is given and ``listen`` is the default, so joining a
    router on this host does not fight it for 7447), connecting to ``params.connect`` with retries forever.
    """
    environ = os.environ if environ is None else environ
    listen = params.listen if listen is None else listen
    connect = params.connect if connect is None else connect
    path = params.config_file or environ.get("ZENOH_CONFIG", "")
    if path:
        field = "zenoh.config_file" if params.config_file else "ZENOH_CONFIG"
        try:
            conf = zenoh.Config.from_file(path)
        except Exception as exc:  # zenoh.ZError or OSError, with the parser's text
            raise ConfigError(f"{field}: cannot load {path!r}: {str(exc).splitlines()[0]}") from None
        if connect:
            conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
        return conf
    if connect and tuple(listen) == DEFAULT_LISTEN:
        listen = ()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("connect/exit_on_failure", "false")
    conf.insert_json5("connect/timeout_ms", "-1")
    conf.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    return conf


def encode_json(payload: Any) -> bytes:
    """Strict JSON: NaN/inf become null, numpy values and bytes become numbers and lists."""
    try:
        return json.dumps(payload, allow_nan=False, default=_json_default, separators=(",", ":")).encode()
    except ValueError:  # a non-finite float somewhere
        return json.dumps(_json_safe(payload), allow_nan=False, default=_json_default, separators=(",", ":")).encode()


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):  # numpy arrays and scalars
        return _json_safe(obj.tolist())
    if isinstance(obj, (bytes, bytearray)):
        return list(obj)
    if isinstance(obj, (set, tuple)):
        return list(obj)
    return str(obj)


def _json_safe(obj: Any) -> Any:
    """NaN and ±inf → None (strict JSON), through dicts and lists."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


class _RateGate:
    """Admits at most ``rate_hz`` samples per second on a fixed time grid: no drift, no burst after a pause.

    A sample up to :data:`EARLY_S` (or a quarter interval) early takes its grid slot, so loop jitter or float
    rounding of a loop's clock does not push it to the next tick; the long-run rate stays ``rate_hz``.
    """

    __slots__ = ("interval", "next_due", "early")

    def __init__(self, rate_hz: float) -> None:
        self.interval = 1.0 / rate_hz if rate_hz > 0 else math.inf
        self.early = min(EARLY_S, 0.25 * self.interval) if rate_hz > 0 else 0.0
        self.next_due = -math.inf

    def due(self, now: float) -> bool:
        return now >= self.next_due - self.early and self.interval != math.inf

    def admit(self, now: float) -> bool:
        if now < self.next_due - self.early or self.interval == math.inf:
            return False
        nxt = self.next_due + self.interval
        self.next_due = nxt if nxt > now else now + self.interval
        return True


class ZenohBridge:
    """Publishes telemetry of one vehicle on ``sitl/<vehicle>/…`` (docs/zenoh.md).

    ``snapshot()`` (optional) returns extra fields merged into the ``…/snapshot`` reply (e.g. status,
    params); ``parameters()`` (optional) answers ``…/params``. Both run on a zenoh thread: return copies.
    """

    def __init__(self, config: ZenohParams, vehicle_id: str | None = None, *,
                 snapshot: Callable[[], Mapping[str, Any]] | None = None,
                 parameters: Callable[[], Mapping[str, Any]] | None = None,
                 environ: Mapping[str, str] | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        if vehicle_id is not None:
            config = dataclasses.replace(config, vehicle=str(vehicle_id))
            config.validate()  # ConfigError naming the field for a bad id
        self.config = config
        self.vehicle = config.vehicle
        self.prefix = f"sitl/{self.vehicle}"
        self._clock = clock
        self._snapshot_cb = snapshot
        self._parameters_cb = parameters
        self._rates = dataclasses.asdict(config.rates)
        self._gates: dict[str, _RateGate] = {}
        self._queue: collections.deque = collections.deque(maxlen=config.queue_size)
        self._cond = threading.Condition(threading.Lock())
        self._counts = dict.fromkeys(("published", "throttled", "dropped", "sent", "errors", "queue_max",
                                      "queries", "query_builds"), 0)
        self._replies: dict[str, tuple[float, bytes]] = {}  # key -> (built at, encoded reply)
        self._inflight = 0
        self._closing = False
        self._closed = False
        self._latest: dict[str, Any] = {}
        self._latest_lock = threading.Lock()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._failed_topics: set[str] = set()
        self.session = self._open(environ)
        self._token = self.session.liveliness().declare_token(self.prefix)
        served = [("snapshot", self.snapshot)] + ([("params", self._params)] if parameters is not None else [])
        self._served = [(self.session.declare_queryable(f"{self.prefix}/{name}",
                                                        zenoh.handlers.RingChannel(QUERY_BACKLOG)),
                         f"{self.prefix}/{name}", build) for name, build in served]
        self._queryables = [q for q, _, _ in self._served]
        self._worker = threading.Thread(target=self._run, name=f"zenoh-bridge-{self.vehicle}", daemon=True)
        self._worker.start()
        self._query_worker = threading.Thread(target=self._serve_queries, name=f"zenoh-queries-{self.vehicle}",
                                              daemon=True)
        self._query_worker.start()

    def describe(self) -> str:
        """One line for the log: the key space and how the session is reached."""
        how = ("connect " + ", ".join(self.config.connect)) if self.config.connect else \
            ("listen " + ", ".join(self.config.listen))
        return f"{self.prefix}/** ({how})"

    # ------------------------------------------------------------------ session
    def _open(self, environ) -> zenoh.Session:
        conf = build_zenoh_config(self.config, environ)
        try:
            session = zenoh.open(conf)
        except zenoh.ZError as exc:
            text = str(exc)
            own_config = self.config.config_file or (os.environ if environ is None else environ).get("ZENOH_CONFIG")
            if own_config or self.config.connect or "Address already in use" not in text:
                raise ConfigError(f"zenoh: cannot open a session: {text.splitlines()[0]}") from None
            # Another node (a vehicle or a router) holds the endpoint: join it as a peer instead.
            log.warning("zenoh: %s is taken; joining the node there as a peer", ", ".join(self.config.listen))
            session = zenoh.open(build_zenoh_config(self.config, environ, listen=(), connect=self.config.listen))
        log.info("zenoh: session %s, vehicle %s (listen %s, connect %s)", session.zid(), self.vehicle,
                 list(self.config.listen), list(self.config.connect))
        return session

    # ------------------------------------------------------------------ control-path API
    def _gate(self, topic: str) -> _RateGate:
        gate = self._gates.get(topic)
        if gate is None:
            base = "mavlink" if topic.startswith(MAVLINK_PREFIX) else topic
            gate = self._gates[topic] = _RateGate(self._rates.get(f"{base}_hz", math.inf))
        return gate

    def due(self, topic: str, now: float | None = None) -> bool:
        """Whether :meth:`publish` would take ``topic`` now (lets the loop skip building a payload)."""
        return not self._closing and self._gate(topic).due(self._clock() if now is None else now)

    def publish(self, topic: str, payload: Mapping[str, Any], now: float | None = None) -> bool:
        """Queue ``payload`` for ``sitl/<vehicle>/<topic>``; False if rate-limited, disabled or closed.

        Never blocks on the network: a full queue drops its oldest entry (counted in ``dropped``). The
        bridge owns ``payload`` afterwards. Topics outside the documented key space are not rate-limited.
        """
        if self._closing:
            return False
        if not self._gate(topic).admit(self._clock() if now is None else now):
            self._counts["throttled"] += 1
            return False
        with self._cond:
            queue = self._queue
            if len(queue) == queue.maxlen:
                self._counts["dropped"] += 1
            queue.append((topic, payload))
            self._counts["published"] += 1
            if len(queue) > self._counts["queue_max"]:
                self._counts["queue_max"] = len(queue)
            self._cond.notify()
        return True

    def publish_mavlink(self, message, t_s: float, now: float | None = None) -> bool:
        """Forward a pymavlink message to ``mavlink/<MSG>`` (rate-limited per type before any encoding)."""
        topic = schema.mavlink_topic(message)
        if not self.due(topic, now):
            self._counts["throttled"] += 1
            return False
        return self.publish(topic, schema.mavlink(t_s, message), now)

    def stats(self) -> dict[str, int]:
        """Counters: published = sent + errors + dropped + pending; throttled (rate limit); queue_max."""
        with self._cond:
            return {**self._counts, "pending": len(self._queue) + self._inflight}

    # ------------------------------------------------------------------ worker
    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closing:
                    self._cond.wait()
                if not self._queue:
                    return
                batch = list(self._queue)
                self._queue.clear()
                self._inflight = len(batch)
            for topic, payload in batch:
                ok = self._send(topic, payload)
                with self._cond:
                    self._inflight -= 1
                    self._counts["sent" if ok else "errors"] += 1
                time.sleep(0)  # hand the GIL to the control loop between samples

    def _send(self, topic: str, payload: Any) -> bool:
        try:
            data = encode_json(payload)
            pub = self._publishers.get(topic)
            if pub is None:
                pub = self._publishers[topic] = self.session.declare_publisher(
                    f"{self.prefix}/{topic}", encoding=zenoh.Encoding.APPLICATION_JSON,
                    congestion_control=zenoh.CongestionControl.DROP)
            pub.put(data)
        except Exception as exc:  # a bad key or payload must not stop the worker
            if topic not in self._failed_topics:
                self._failed_topics.add(topic)
                log.warning("zenoh: cannot publish %s/%s: %s", self.prefix, topic, exc)
            return False
        with self._latest_lock:
            self._latest[topic] = payload
        return True

    # ------------------------------------------------------------------ queries
    def snapshot(self) -> dict[str, Any]:
        """The ``…/snapshot`` reply: the latest payload of every topic, bridge counters, the callback's extras."""
        with self._latest_lock:
            latest = dict(self._latest)
        snap = {"schema": schema_id("snapshot"), "t": self.snapshot_time(), "vehicle": self.vehicle,
                "topics": latest, "bridge": self.stats()}
        if self._snapshot_cb is not None:
            snap.update({k: v for k, v in dict(self._snapshot_cb()).items() if k not in _RESERVED_SNAPSHOT_KEYS})
        return snap

    def _params(self) -> dict[str, Any]:
        return {"schema": schema_id("params"), "t": self.snapshot_time(), "vehicle": self.vehicle,
                "params": dict(self._parameters_cb())}

    def snapshot_time(self) -> float:
        """Simulation time of the newest sample sent (0 before the first)."""
        with self._latest_lock:
            return max((p.get("t", 0.0) for p in self._latest.values() if isinstance(p, dict)), default=0.0)

    def _reply_bytes(self, key: str, build: Callable[[], Mapping[str, Any]]) -> bytes:
        """The encoded reply for ``key``: rebuilt at most every :data:`QUERY_REFRESH_S`, so a query flood costs
        the process (and the control loop beside it, which shares the interpreter) a bounded amount of work."""
        self._counts["queries"] += 1
        now = time.monotonic()
        cached = self._replies.get(key)
        if cached is not None and now - cached[0] < QUERY_REFRESH_S:
            return cached[1]
        data = encode_json(build())
        self._counts["query_builds"] += 1
        self._replies[key] = (now, data)
        return data

    def _serve_queries(self) -> None:
        """The queries' own thread: takes at most one query per queryable from its ring (zenoh keeps
        :data:`QUERY_BACKLOG` and drops the oldest unanswered beyond, without the interpreter), answers it, and
        comes back at most :data:`QUERY_RATE_HZ` times a second: a flood of any rate costs a bounded amount of
        work, off the control path."""
        while not self._closing:
            served = False
            for queryable, key, build in self._served:
                try:
                    query = queryable.try_recv()
                except Exception:  # the session is going away
                    return
                if query is not None:
                    self._reply(query, key, build)
                    query.drop()  # the reply is final now, not when the object is collected
                    served = True
            time.sleep(1.0 / QUERY_RATE_HZ if served else QUERY_IDLE_S)

    def _reply(self, query: zenoh.Query, key: str, build: Callable[[], Mapping[str, Any]]) -> None:
        try:
            query.reply(key, self._reply_bytes(key, build), encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception as exc:  # never let a callback error escape into zenoh's thread
            log.warning("zenoh: query on %s failed: %s", key, exc)
            try:
                query.reply_err(str(exc))
            except Exception:
                pass

    # ------------------------------------------------------------------ lifecycle
    def close(self, timeout_s: float = 0.5) -> None:
        """Flush the queue, withdraw the token and queryables, close the session — each step given at most
        ``timeout_s``: a peer that stopped reading its socket blocks zenoh's close, and the process must still
        exit (docs/reliability.md; the token goes with the process's connections all the same)."""
        if self._closed:
            return
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        self._worker.join(timeout_s)
        self._query_worker.join(timeout_s)  # out of the rings before they are undeclared
        self._closed = True

        def release() -> None:
            for entity in (*self._queryables, *self._publishers.values(), self._token):
                try:
                    entity.undeclare()
                except Exception:
                    pass
            self.session.close()

        closer = threading.Thread(target=release, name="zenoh-close", daemon=True)
        closer.start()
        closer.join(timeout_s)
        if closer.is_alive():
            log.warning("zenoh: the session did not close within %g s (a peer not reading?); leaving it", timeout_s)

    def __enter__(self) -> "ZenohBridge":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------- hosting in the autopilot

_OBSERVERS = {"fxteso-asmc": "fxteso", "asmc-nodc": "fxteso", "neso-asmc": "neso"}


class TickTelemetry:
    """A :class:`autopilot.core.VehicleCore` listener: after each tick's reply, publishes the topics that are due.

    ``rec`` is the core's TickRecord (t_us, armed, reference, measurement, command, wind estimate). ``status()``
    (optional) returns the keyword arguments of :func:`schema.status`; by default mode is the run's
    scenario. Payloads are built only for due topics, so a tick costs a few dict look-ups otherwise.
    It also counts the ticks answered and when the last one was (:meth:`loop_state`, for ``sitl health``).
    """

    def __init__(self, bridge: ZenohBridge, config: AutopilotConfig, timer=None,
                 status: Callable[[], Mapping[str, Any]] | None = None) -> None:
        self.bridge = bridge
        self.vehicle = config.vehicle
        self.controller_name = config.controller.name
        self.observer = _OBSERVERS.get(config.controller.name)
        self.rate_hz = config.controller.rate_hz
        self.timer = timer
        self.window = max(1, int(round(config.controller.rate_hz)))  # timing over the last second of ticks
        self.status = status or (lambda: {"mode": config.run.scenario.upper(), "armed": self._armed})
        self._armed = False
        self.ticks = 0
        self._last_tick_s: float | None = None

    def loop_state(self) -> dict:
        """The ``loop`` of the snapshot: HIL ticks answered so far, wall-clock seconds since the last (None
        before the first), the loop's rate."""
        last = self._last_tick_s
        return {"ticks": self.ticks, "since_tick_s": None if last is None else time.monotonic() - last,
                "rate_hz": self.rate_hz}

    def __call__(self, rec) -> None:
        self.ticks += 1
        self._last_tick_s = time.monotonic()
        b, t = self.bridge, rec.t_us * 1e-6
        self._armed = bool(rec.armed)
        meas, cmd, ref = rec.measurement, rec.command, rec.reference
        diag = cmd.diagnostics if cmd is not None else None
        if meas is not None:
            if b.due("position"):
                b.publish("position", schema.position(t, meas, ref))
            if b.due("attitude"):
                b.publish("attitude", schema.attitude(t, meas, diag, ref))
        if diag is not None:
            if b.due("state"):
                b.publish("state", schema.state(t, diag))
            if b.due("estimator"):
                b.publish("estimator", schema.estimator(t, diag, self.observer))
            if b.due("controller"):
                b.publish("controller", schema.controller(t, cmd, self.controller_name))
        wind = rec.wind_ned_mps
        if wind is not None and b.due("wind"):  # the vehicle's one estimate, only while it has one (in the air)
            b.publish("wind", schema.wind(t, wind, diag.z3[:3] if diag is not None else None))
        if b.due("status"):
            b.publish("status", schema.status(t, **{"controller": self.controller_name, **self.status()}))
        if self.timer is not None and b.due("timing") and self.timer.ticks:
            summary = self.timer.summary(self.timer.recent(self.window))
            b.publish("timing", schema.timing(t, summary, rate_hz=self.rate_hz, telemetry=b.stats()))


def attach_telemetry(app, environ: Mapping[str, str] | None = None) -> ZenohBridge | None:
    """Host a bridge in an ``AutopilotApp`` (its ``config``, ``core.listeners``, ``timer``); None when
    ``zenoh.enabled`` is false. The caller closes the returned bridge when the app closes."""
    config: AutopilotConfig = app.config
    if not config.zenoh.enabled:
        return None
    store = getattr(app, "store", None)
    core_status = getattr(app.core, "status", None)

    def snapshot() -> dict:
        snap = {"controller": config.controller.name, "scenario": config.run.scenario, "loop": ticks.loop_state()}
        if core_status is not None:
            snap["status"] = core_status()
        return snap

    def parameter_values() -> dict:
        return {spec.id: store.value(i) for i, spec in enumerate(store.specs)}

    bridge = ZenohBridge(config.zenoh, snapshot=snapshot, parameters=parameter_values if store is not None else None,
                         environ=environ)
    ticks = TickTelemetry(bridge, config, getattr(app, "timer", None), status=core_status)
    app.core.listeners.append(ticks)
    return bridge


# ---------------------------------------------------------------------- command line (for `autopilot`)

def add_cli_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``--zenoh-*`` flags of the ``autopilot`` command (see :func:`apply_cli_arguments`)."""
    group = parser.add_argument_group("zenoh telemetry (docs/zenoh.md)")
    group.add_argument("--zenoh-connect", metavar="ENDPOINT", action="append", default=None,
                       help="join a zenoh router, e.g. tcp/zenoh:7447 (repeatable)")
    group.add_argument("--zenoh-listen", metavar="ENDPOINT", action="append", default=None,
                       help="listen endpoint (default tcp/127.0.0.1:7447; repeatable)")
    group.add_argument("--zenoh-config", metavar="FILE", default=None,
                       help="zenoh json5 config file (default: $ZENOH_CONFIG)")
    group.add_argument("--zenoh-vehicle", metavar="ID", default=None, help="key space sitl/<ID>/ (default 1)")
    group.add_argument("--no-zenoh", action="store_true", help="disable Zenoh telemetry")


def cli_overrides(args: argparse.Namespace) -> dict:
    """Config overrides ``{"zenoh": {...}}`` from the flags of :func:`add_cli_arguments`."""
    out: dict[str, Any] = {}
    if getattr(args, "zenoh_connect", None):
        out["connect"] = list(args.zenoh_connect)
    if getattr(args, "zenoh_listen", None):
        out["listen"] = list(args.zenoh_listen)
    if getattr(args, "zenoh_config", None):
        out["config_file"] = args.zenoh_config
    if getattr(args, "zenoh_vehicle", None):
        out["vehicle"] = args.zenoh_vehicle
    if getattr(args, "no_zenoh", False):
        out["enabled"] = False
    return {"zenoh": out} if out else {}


__all__ = ["ZenohBridge", "TickTelemetry", "attach_telemetry", "build_zenoh_config", "encode_json",
           "add_cli_arguments", "cli_overrides",
           "DEFAULT_LISTEN", "CONNECT_RETRY"]
