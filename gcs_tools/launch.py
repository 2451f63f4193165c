"""Start the plant and the autopilot as two processes on loopback, fly, collect exit codes and logs.

:func:`fly_two_process` is the blocking one-call form; :class:`TwoProcessFlight` is the same as a context
manager for callers that act during the flight (tests sending traffic at the running processes). Both
processes log into ``out_dir``; their stdout/stderr go to ``plant.log`` and ``autopilot.log`` there.
``out_dir`` may be relative to the caller's working directory: it is resolved once, here, and both
processes get absolute paths (they run with ``out_dir`` as their working directory).
Both processes start at the same moment (start-up, ~0.2–0.4 s each, overlaps on two cores): the plant's
port is chosen before either starts (:func:`reserve_udp_port` when it is 0; a plant that then cannot bind
it is started again on another), and the autopilot's fast connect HEARTBEAT (every 20 ms until the
plant answers, docs/hil-contract.md §Timing) starts the flight as soon as the plant listens. Readiness is
read from the processes' own start lines (``sitl-plant: listening on HOST:PORT`` and ``autopilot: ready:
HIL HOST:PORT``). Whatever goes wrong (a timeout, an early exit, an exception in the caller), both
processes are killed by process group before the error propagates: nothing is ever orphaned.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

PLANT_READY = re.compile(r"sitl-plant: listening on ([\d.]+):(\d+)")
AUTOPILOT_READY = re.compile(r"autopilot: ready: HIL ([\d.]+):(\d+)")
LOOPBACK = "127.0.0.1"


class FlightError(RuntimeError):
    """A two-process flight failed. ``str()`` is one line naming the process and its error (the last line it
    logged); :attr:`detail` holds the tails of the process logs for whoever wants more."""

    def __init__(self, message: str, detail: str = "") -> None:
        super().__init__(message)
        self.detail = detail


@dataclass
class FlightArtifacts:
    """Where one flight's logs are, and how its processes ended."""

    out_dir: Path
    plant_port: int = 0
    autopilot_port: int = 0
    plant_returncode: int | None = None
    autopilot_returncode: int | None = None
    wall_time_s: float = math.nan
    config_files: dict[str, Path] = field(default_factory=dict)

    def path(self, name: str) -> Path:
        return self.out_dir / name

    @property
    def plant_csv(self) -> Path:
        return self.path("plant.csv")

    @property
    def plant_timing_csv(self) -> Path:
        return self.path("plant_timing.csv")

    @property
    def plant_tlog(self) -> Path:
        return self.path("plant.tlog")

    @property
    def plant_summary(self) -> Path:
        return self.path("plant_summary.json")

    @property
    def plant_log(self) -> Path:
        return self.path("plant.log")

    @property
    def autopilot_csv(self) -> Path:
        return self.path("autopilot.csv")

    @property
    def autopilot_timing_csv(self) -> Path:
        return self.path("autopilot_timing.csv")

    @property
    def autopilot_tlog(self) -> Path:
        return self.path("autopilot.tlog")

    @property
    def autopilot_summary(self) -> Path:
        return self.path("autopilot_summary.json")

    @property
    def autopilot_log(self) -> Path:
        return self.path("autopilot.log")

    def summaries(self) -> tuple[dict, dict]:
        """(plant_summary.json, autopilot_summary.json) as dicts ({} where missing)."""
        def read(p: Path) -> dict:
            return json.loads(p.read_text()) if p.exists() else {}
        return read(self.plant_summary), read(self.autopilot_summary)


def toml_dumps(tree: Mapping[str, Any]) -> str:
    """A nested dict of tables of scalars/lists → TOML text (enough for config overrides)."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            return "nan" if v != v else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        raise TypeError(f"cannot write {v!r} to TOML")

    lines: list[str] = []

    def table(prefix: str, node: Mapping[str, Any]) -> None:
        scalars = {k: v for k, v in node.items() if not isinstance(v, Mapping)}
        if prefix and scalars:
            lines.append(f"[{prefix}]")
        lines.extend(f"{k} = {value(v)}" for k, v in scalars.items())
        if scalars:
            lines.append("")
        for k, v in node.items():
            if isinstance(v, Mapping):
                table(f"{prefix}.{k}" if prefix else k, v)

    table("", tree)
    return "\n".join(lines)


def _tail(path: Path, n: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


def last_error(path: Path, what: str) -> str:
    """The last line a process logged, without its ``what: `` prefix (its error message, or a traceback's
    exception line), and where the whole log is."""
    lines = [ln.strip() for ln in _tail(path, 40).splitlines() if ln.strip()]
    line = lines[-1] if lines else "no output"
    for prefix in (f"{what}: error: ", f"{what}: "):
        if line.startswith(prefix):
            line = line[len(prefix):]
            break
    return f"{line} (log: {path})"


def process_error(what: str, proc: subprocess.Popen, log_path: Path, when: str = "") -> FlightError:
    """``FlightError("sitl-plant exited with status 2 before it was ready: <its last line> (log: …)")``."""
    return FlightError(f"{what} exited with status {proc.returncode}{when}: {last_error(log_path, what)}",
                       _tail(log_path))


def spawn_logged(args: list[str], log_path: Path, cwd: Path | None = None, python: str = sys.executable,
                 env: Mapping[str, str] | None = None) -> subprocess.Popen:
    """``python *args`` in its own process group, stdout+stderr written to ``log_path``; ``env`` replaces
    the environment when given."""
    with open(log_path, "w", buffering=1) as log:  # the child keeps its own copy of the descriptor
        return subprocess.Popen([python, *args], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True, cwd=cwd, env=None if env is None else dict(env))


def wait_ready(proc: subprocess.Popen, log_path: Path, pattern: re.Pattern, what: str,
               timeout_s: float = 20.0) -> re.Match:
    """Wait until ``pattern`` appears in the process log; FlightError if it exits or times out first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = log_path.read_text(errors="replace") if log_path.exists() else ""
        match = pattern.search(text)
        if match:
            return match
        if proc.poll() is not None:
            raise process_error(what, proc, log_path, " before it was ready")
        time.sleep(0.01)
    raise FlightError(f"{what} not ready after {timeout_s:g} s: {last_error(log_path, what)}", _tail(log_path))


def reserve_udp_port(host: str = LOOPBACK) -> int:
    """A UDP port on ``host`` that was free a moment ago (bound to port 0, read, released) for a process
    about to bind it; the caller retries with another if that process finds it taken after all."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def kill_group(proc: subprocess.Popen | None) -> None:
    """SIGKILL the process group we created for ``proc`` (start_new_session) and reap it."""
    if proc is None or proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:  # pragma: no cover - a SIGKILLed process always goes
        pass


def terminate(proc: subprocess.Popen | None, timeout_s: float = 10.0) -> int | None:
    """SIGTERM (the process flushes its logs), then SIGKILL of its process group if it does not go."""
    if proc is None:
        return None
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            kill_group(proc)
    return proc.returncode


class TwoProcessFlight:
    """``with TwoProcessFlight(...) as flight: ...; artifacts = flight.wait()`` — plant and autopilot at once.

    ``gcs``: the autopilot's ground-station link (UDP 18570 → 14550/14540), presenting ``gcs_profile`` (px4 or
    generic; None: the configuration's, px4 by default); by default on for scenario
    ``none`` (flown from ground stations) or when ``autopilot_overrides`` has a ``gcs`` table, off for
    scripted flights (like ``zenoh``: no telemetry nobody asked for, ~50 ms less start-up).

    The plant's clock (docs/hil-contract.md §Clocks): lockstep (default), ``paced`` (lockstep paced to the
    wall clock at ``speed_factor``) or ``realtime`` (free-running; ``lockstep=False`` says the same).
    ``hil_relay(plant_port) -> port``: called once the plant's port is chosen, before the autopilot starts;
    the autopilot sends its HIL traffic to 127.0.0.1 at the port it returns (a fault-injection proxy).
    """

    PORT_ATTEMPTS = 3  # a reserved plant port taken by someone else in between: start again on another

    def __init__(self, out_dir: str | Path, controller: str = "fxteso-asmc", seed: int = 0, *,
                 lockstep: bool = True, duration_s: float = 60.0, realtime: bool = False,
                 speed_factor: float = 1.0, plant_overrides: Mapping[str, Any] | None = None,
                 autopilot_overrides: Mapping[str, Any] | None = None, ports: tuple[int, int] | None = None,
                 scenario: str = "paper", ready_timeout_s: float = 20.0, python: str = sys.executable,
                 zenoh: bool = False, gcs: bool | None = None, env: Mapping[str, str] | None = None,
                 rt_priority: int = 0, paced: bool = False,
                 hil_relay: Callable[[int], int] | None = None, gcs_profile: str | None = None) -> None:
        self.out_dir = Path(out_dir).resolve()  # the children run in out_dir: every path they get is absolute
        self.controller = controller
        self.seed = int(seed)
        self.realtime = bool(realtime) or not lockstep  # free-running real time
        self.clock = "realtime" if self.realtime else "paced" if paced else "lockstep"
        self.hil_relay = hil_relay
        self.duration_s = float(duration_s)
        self.speed_factor = float(speed_factor)
        self.plant_overrides = dict(plant_overrides or {})
        self.autopilot_overrides = dict(autopilot_overrides or {})
        self.ports = ports or (0, 0)
        self.scenario = scenario
        self.ready_timeout_s = ready_timeout_s
        self.python = python
        self.zenoh = bool(zenoh)  # scripted flights publish no Zenoh telemetry unless asked
        self.gcs = (scenario == "none" or "gcs" in self.autopilot_overrides) if gcs is None else bool(gcs)
        self.env = env  # the processes' environment (default: this one)
        self.gcs_profile = gcs_profile  # --gcs-profile px4|generic (None: the configuration's, px4 by default)
        self.rt_priority = int(rt_priority)  # > 0: both tick loops at SCHED_FIFO this priority (if permitted)
        self.plant: subprocess.Popen | None = None
        self.autopilot: subprocess.Popen | None = None
        self.artifacts = FlightArtifacts(self.out_dir)
        self._t0 = math.nan

    # --- start -----------------------------------------------------------------------------------------------
    def _plant_args(self, port: int) -> list[str]:
        args = ["-m", "sitl_plant", "--host", LOOPBACK, "--port", str(port), "--seed", str(self.seed),
                "--duration", repr(self.duration_s), "--log-dir", str(self.out_dir)]
        args.append(f"--{self.clock}")
        if self.clock != "lockstep":
            args += ["--speed-factor", repr(self.speed_factor)]
        if "plant" in self.artifacts.config_files:
            args += ["--config", str(self.artifacts.config_files["plant"])]
        if self.rt_priority:
            args += ["--rt-priority", str(self.rt_priority)]
        return args

    def _autopilot_args(self, plant_port: int) -> list[str]:
        args = ["-m", "autopilot", "--plant", f"{LOOPBACK}:{plant_port}", "--bind", f"{LOOPBACK}:{self.ports[1]}",
                "--scenario", self.scenario, "--controller", self.controller, "--seed", str(self.seed),
                "--log-dir", str(self.out_dir)]
        if not self.zenoh:
            args.append("--no-zenoh")
        if not self.gcs:
            args.append("--no-gcs")
        if self.gcs_profile is not None:
            args += ["--gcs-profile", self.gcs_profile]
        if "autopilot" in self.artifacts.config_files:
            args += ["--config", str(self.artifacts.config_files["autopilot"])]
        if self.rt_priority:
            args += ["--rt-priority", str(self.rt_priority)]
        return args

    def start(self) -> "TwoProcessFlight":
        """Start both processes at once; return when both have printed their ready lines."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        art = self.artifacts
        for name, tree in (("plant", self.plant_overrides), ("autopilot", self.autopilot_overrides)):
            if tree:
                art.config_files[name] = self.out_dir / f"{name}_overrides.toml"
                art.config_files[name].write_text(toml_dumps(tree))
        try:
            for attempt in range(1, self.PORT_ATTEMPTS + 1):
                port = self.ports[0] or reserve_udp_port()
                self._t0 = time.perf_counter()
                self.plant = spawn_logged(self._plant_args(port), art.plant_log, self.out_dir, self.python, self.env)
                hil_port = self.hil_relay(port) if self.hil_relay is not None else port
                self.autopilot = spawn_logged(self._autopilot_args(hil_port), art.autopilot_log, self.out_dir,
                                              self.python, self.env)
                try:
                    art.plant_port = int(wait_ready(self.plant, art.plant_log, PLANT_READY, "sitl-plant",
                                                    self.ready_timeout_s).group(2))
                    break
                except FlightError as exc:
                    # the reserved port was taken in between (the plant cannot listen on it): another port
                    if self.ports[0] or "cannot listen" not in str(exc) or attempt == self.PORT_ATTEMPTS:
                        raise
                    self.kill()
            art.autopilot_port = int(wait_ready(self.autopilot, art.autopilot_log, AUTOPILOT_READY, "autopilot",
                                                self.ready_timeout_s).group(2))
        except BaseException:
            self.kill()
            raise
        return self

    # --- finish ----------------------------------------------------------------------------------------------
    def default_timeout_s(self) -> float:
        if self.clock != "lockstep":
            return 30.0 + self.duration_s / self.speed_factor * 1.5
        return 60.0 + 2.0 * self.duration_s  # lockstep runs faster than real time on any sane machine

    def wait(self, timeout_s: float | None = None) -> FlightArtifacts:
        """Wait for the plant to finish its duration, then stop the autopilot (SIGTERM, flush, exit)."""
        art = self.artifacts
        timeout_s = self.default_timeout_s() if timeout_s is None else timeout_s
        try:
            try:
                art.plant_returncode = self.plant.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                raise FlightError(f"the flight did not finish within {timeout_s:g} s (logs: {self.out_dir})",
                                  self._tails()) from None
            art.wall_time_s = time.perf_counter() - self._t0
            art.autopilot_returncode = self.stop_autopilot()
        except BaseException:
            self.kill()
            raise
        for what, proc, log in (("sitl-plant", self.plant, art.plant_log),
                                ("autopilot", self.autopilot, art.autopilot_log)):
            if proc.returncode != 0:
                error = process_error(what, proc, log)
                error.detail = self._tails()
                raise error
        return art

    def _tails(self) -> str:
        art = self.artifacts
        return f"--- plant.log\n{_tail(art.plant_log)}\n--- autopilot.log\n{_tail(art.autopilot_log)}"

    def stop_autopilot(self, timeout_s: float = 10.0) -> int | None:
        return terminate(self.autopilot, timeout_s)

    def kill(self) -> None:
        """Kill both process groups (idempotent)."""
        kill_group(self.autopilot)
        kill_group(self.plant)

    def __enter__(self) -> "TwoProcessFlight":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.kill()


def fly_two_process(out_dir: str | Path, controller: str = "fxteso-asmc", seed: int = 0, lockstep: bool = True,
                    duration_s: float = 60.0, realtime: bool = False,
                    plant_overrides: Mapping[str, Any] | None = None,
                    autopilot_overrides: Mapping[str, Any] | None = None,
                    ports: tuple[int, int] | None = None, *, speed_factor: float = 1.0,
                    timeout_s: float | None = None, zenoh: bool = False, gcs: bool = False,
                    env: Mapping[str, str] | None = None, rt_priority: int = 0, paced: bool = False,
                    hil_relay: Callable[[int], int] | None = None) -> FlightArtifacts:
    """Fly ``controller`` on the paper scenario with plant and autopilot as two processes; return the logs.

    ``lockstep`` (default), ``paced`` (plant ``--paced``) or ``realtime`` (plant ``--realtime``); ``ports`` = (plant, autopilot) UDP ports
    on 127.0.0.1 (0 = any free port); overrides are config trees written to TOML and passed with
    ``--config``; ``zenoh`` keeps the autopilot's Zenoh telemetry on, ``gcs`` its ground-station link;
    ``env`` replaces the processes' environment; ``rt_priority`` > 0 runs both tick loops at SCHED_FIFO
    (``--rt-priority``; a warning line and normal priority where not permitted). Raises :class:`FlightError`
    (one line naming the process and its error; the log tails in ``detail``) if either process fails or it
    times out.
    """
    with TwoProcessFlight(out_dir, controller, seed, lockstep=lockstep and not realtime, duration_s=duration_s,
                          realtime=realtime, speed_factor=speed_factor, plant_overrides=plant_overrides,
                          autopilot_overrides=autopilot_overrides, ports=ports, zenoh=zenoh, gcs=gcs,
                          env=env, rt_priority=rt_priority, paced=paced, hil_relay=hil_relay) as flight:
        return flight.wait(timeout_s)


__all__ = ["fly_two_process", "TwoProcessFlight", "FlightArtifacts", "FlightError", "toml_dumps", "spawn_logged",
           "last_error", "process_error",
           "wait_ready", "kill_group", "terminate", "reserve_udp_port", "PLANT_READY", "AUTOPILOT_READY"]
