"""docker-compose.yml with the real Docker engine, and the compose files, Dockerfile and .dockerignore offline.

Offline (no engine needed): the compose tool validates both files; every service command and health check is
parsed by the package's own argparse parsers; environment names load through the config loaders; ports and
endpoints agree with the code; the Dockerfile takes its base image as a build argument, installs the
dependencies before the source and runs as a non-root user.

With the engine (skipped, with one line, only where no Docker engine answers `docker info`): the images are
built offline by `make images`'s script (docker/build-images.sh: a Debian base made with debootstrap, wheels
downloaded on the host; seconds when nothing changed), the stack comes up with the offline override
(project ``fxtsitltest``; the published ports 7447/tcp, 14550/udp, 18570/udp of the host must be free), and
from the host:
a pymavlink ground station on UDP 14550 hears the vehicle; a second one, speaking first to the published
127.0.0.1:18570, sets a parameter and flies it (arm, takeoff to 5 m, land) while the zenoh container is
restarted mid-flight and telemetry resumes on the host; `sitl monitor --once` sees the vehicle through the
published 7447; the monitor profile runs; stopping the plant container trips the sensor failsafe (STATUSTEXT)
and the autopilot's health check turns unhealthy, starting it makes both healthy again; a restarted autopilot
container keeps the parameter (its volume) and takes the plant back; `compose down` leaves nothing running.

The figures (build time, time to healthy, telemetry gap) are printed: ``pytest -s tests/test_compose.py``.
The compose tool is ``docker compose`` when the docker CLI has it, else Debian's ``docker-compose``; set
SITL_COMPOSE (e.g. ``SITL_COMPOSE=/path/to/docker-compose-v2``) to choose.
"""

from __future__ import annotations

import bisect
import importlib
import importlib.metadata
import json
import math
import os
import re
import shlex
import shutil
import socket
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest
import yaml

from autopilot.config import load_config as load_autopilot_config
from autopilot.telemetry.zenoh_bridge import DEFAULT_LISTEN
from sitl_common.config import ConfigError
from sitl_plant.config import load_config as load_plant_config

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"
OFFLINE = ROOT / "docker-compose.offline.yml"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SCRIPTS = PYPROJECT["project"]["scripts"]
SITL_SERVICES = ("plant", "autopilot", "monitor")
#: zenohd's command-line flags (zenohd/src/main.rs, zenoh 1.x).
ZENOHD_FLAGS = {"-c", "--config", "-l", "--listen", "-e", "--connect", "-i", "--id", "-P", "--plugin",
                "--plugin-search-dir", "--no-timestamp", "--no-multicast-scouting", "--rest-http-port", "--cfg",
                "--adminspace-permissions"}
LOADERS = {"SITL_PLANT": load_plant_config, "AUTOPILOT": load_autopilot_config}
PROJECT = "fxtsitltest"
#: Bounds of the engine tests (measured figures are printed; see docs/docker.md for what they were here).
HEALTHY_WITHIN_S = 90.0  # `up -d` returned → every service healthy
TELEMETRY_WITHIN_S = 30.0  # `restart zenoh` returned → the next sample on the host
UNHEALTHY_WITHIN_S = 45.0  # the plant stopped → Docker reports the autopilot unhealthy


def load(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


@pytest.fixture(scope="module")
def compose() -> dict:
    return load(COMPOSE)


def compose_tool() -> list[str] | None:
    """``docker compose`` (v2 plugin) if the docker CLI has it, else ``docker-compose``; SITL_COMPOSE overrides."""
    if os.environ.get("SITL_COMPOSE"):
        return shlex.split(os.environ["SITL_COMPOSE"])
    if shutil.which("docker") and subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    return ["docker-compose"] if shutil.which("docker-compose") else None


def parse_command(argv: list[str]):
    """The parsed arguments of a service command or health check: a console script of this package, or
    ``python -m MODULE`` of a module with a ``build_parser`` (argparse exits on an unknown flag)."""
    if argv[:2] == ["python", "-m"]:
        module, args = argv[2], argv[3:]
    else:
        assert argv[0] in SCRIPTS, f"{argv[0]} is not a console script of this package"
        module, args = SCRIPTS[argv[0]].split(":")[0], argv[1:]
    return importlib.import_module(module).build_parser().parse_args(args)


def env_of(service: dict) -> dict[str, str]:
    env = service.get("environment", {})
    if isinstance(env, list):
        env = dict(item.split("=", 1) for item in env)
    return {k: str(v) for k, v in env.items()}


def health_test(service: dict) -> list[str]:
    test = service["healthcheck"]["test"]
    assert test[0] == "CMD", test
    return test[1:]


# ================================================================================ offline: the files
@pytest.mark.skipif(compose_tool() is None, reason="no compose tool (make sysdeps installs Debian's docker-compose)")
def test_the_compose_tool_validates_both_files(tmp_path):
    tool = compose_tool()
    for files in ([COMPOSE], [COMPOSE, OFFLINE]):
        args = [a for f in files for a in ("-f", str(f))]
        ok = subprocess.run([*tool, *args, "config", "-q"], capture_output=True, text=True)
        assert ok.returncode == 0, ok.stderr
        services = subprocess.run([*tool, *args, "--profile", "monitor", "config", "--services"],
                                  capture_output=True, text=True, check=True).stdout.split()
        assert sorted(services) == ["autopilot", "monitor", "plant", "zenoh"]
    broken = tmp_path / "docker-compose.yml"  # the validator does reject a mistake
    broken.write_text(COMPOSE.read_text().replace("      interval: 5s", "      intervall: 5s"))
    bad = subprocess.run([*tool, "-f", str(broken), "config", "-q"], capture_output=True, text=True)
    assert bad.returncode != 0 and "intervall" in bad.stderr


def test_services_images_profiles_and_health_checks(compose):
    services = compose["services"]
    assert set(services) == {"zenoh", "plant", "autopilot", "monitor"}
    assert services["zenoh"]["image"] == f"eclipse/zenoh:{importlib.metadata.version('eclipse-zenoh')}"
    for name in SITL_SERVICES:
        s = services[name]
        assert s["image"] == "fxt-sitl:latest" and s["build"] == "." and s["init"] is True
    assert services["monitor"]["profiles"] == ["monitor"]
    assert all("profiles" not in services[n] for n in ("zenoh", "plant", "autopilot"))
    for name in ("zenoh", "plant", "autopilot"):
        assert services[name]["healthcheck"]["test"][0] in ("CMD", "CMD-SHELL")
    depends = services["autopilot"]["depends_on"]
    # each of plant and autopilot is healthy only once the other flies with it: started, not healthy
    assert depends["plant"]["condition"] == "service_started"
    assert depends["zenoh"]["condition"] == "service_started"  # the autopilot flies without the router
    assert services["monitor"]["depends_on"]["zenoh"]["condition"] == "service_healthy"
    assert "host.docker.internal:host-gateway" in services["autopilot"]["extra_hosts"]


def test_every_command_and_health_check_is_a_real_entry_point_with_valid_flags(compose):
    services = compose["services"]
    parsed = {name: parse_command(services[name]["command"]) for name in SITL_SERVICES}
    assert parsed["plant"].realtime and parsed["plant"].port == 4560 and parsed["plant"].restart_on_peer_change
    assert parsed["autopilot"].plant == "plant:4560"
    assert parsed["monitor"].func.__module__ == "gcs_tools.monitor" and parsed["monitor"].connect == ["tcp/zenoh:7447"]
    auto = parse_command(health_test(services["autopilot"]))
    assert auto.service == "autopilot" and auto.vehicle == "1" and auto.max_age == 1.0
    assert parse_command(health_test(services["plant"])).service == "plant"
    zenoh_flags = [a for a in services["zenoh"]["command"] if a.startswith("-")]
    assert zenoh_flags and set(zenoh_flags) <= ZENOHD_FLAGS
    offline = load(OFFLINE)["services"]["zenoh"]
    router = parse_command(offline["command"])
    assert router.func.__name__ == "run_router" and router.listen == ["tcp/0.0.0.0:7447"]
    check = parse_command(health_test(offline))
    assert check.service == "router" and check.connect == ["tcp/127.0.0.1:7447"]


def test_environment_names_load_through_the_config_loaders(compose):
    for name in ("plant", "autopilot"):
        env = env_of(compose["services"][name])
        assert env
        prefix = "SITL_PLANT" if name == "plant" else "AUTOPILOT"
        assert all(v.startswith(prefix + "_") for v in env), env
        config = LOADERS[prefix](environ=env)  # raises ConfigError naming an unknown or invalid field
        for var, value in env.items():
            node = config
            for part in var[len(prefix) + 1:].lower().split("__"):
                node = getattr(node, part)
            shown = ",".join(node) if isinstance(node, tuple) else str(node)
            assert shown.lower() == value.lower() or float(shown) == float(value), (var, node, value)
    with pytest.raises(ConfigError, match="unknown field"):
        load_autopilot_config(environ={"AUTOPILOT_ZENOH__CONECT": "tcp/zenoh:7447"})


def test_ports_and_endpoints_agree_with_the_code(compose):
    services = compose["services"]
    plant_port = parse_command(services["plant"]["command"]).port
    assert plant_port == load_plant_config(environ={}).link.listen_port == 4560
    assert parse_command(services["autopilot"]["command"]).plant.endswith(f":{plant_port}")
    # Zenoh: the router listens on 7447, the port of the bridge's default endpoint, published for host monitors
    zcmd = services["zenoh"]["command"]
    router_listen = zcmd[zcmd.index("--listen") + 1]
    default_port = DEFAULT_LISTEN[0].rsplit(":", 1)[1]
    assert router_listen.endswith(f":{default_port}")
    assert f"127.0.0.1:{default_port}:{default_port}/tcp" in services["zenoh"]["ports"]
    offline_router = load(OFFLINE)["services"]["zenoh"]["command"]
    assert offline_router[offline_router.index("--listen") + 1] == router_listen
    ap = load_autopilot_config(environ=env_of(services["autopilot"]))
    assert ap.zenoh.connect == (f"tcp/zenoh:{default_port}",)
    assert parse_command(services["monitor"]["command"]).connect == [f"tcp/zenoh:{default_port}"]
    assert parse_command(health_test(services["autopilot"])).connect[0] in ap.zenoh.listen
    # GCS: telemetry to the host's QGroundControl, and the speak-first port published on the host's loopback
    assert "host.docker.internal:14550" in ap.gcs.outputs
    assert f"127.0.0.1:{ap.gcs.listen_port}:{ap.gcs.listen_port}/udp" in services["autopilot"]["ports"]


def sitl_compose(*args: str) -> str:
    """The real `sitl compose …` command's output."""
    return run([sys.executable, "-m", "gcs_tools.cli", "compose", *args]).stdout


def test_the_generated_override_adds_vehicles_that_are_vehicle_1_but_for_their_identity(compose, tmp_path):
    base = compose["services"]
    override = tmp_path / "docker-compose.vehicles.yml"
    override.write_text(sitl_compose("--vehicles", "3"))
    added = load(override)
    assert sorted(added["services"]) == ["autopilot-2", "autopilot-3", "plant-2", "plant-3"]
    assert sorted(added["volumes"]) == ["autopilot-params-2", "autopilot-params-3"]
    vehicle1 = {"plant": load_plant_config(environ=env_of(base["plant"])),
                "autopilot": load_autopilot_config(environ=env_of(base["autopilot"]))}
    for i in (2, 3):
        plant, autopilot = added["services"][f"plant-{i}"], added["services"][f"autopilot-{i}"]
        for name, service in (("plant", plant), ("autopilot", autopilot)):  # the rest is vehicle 1's, as it is
            same = {k: v for k, v in base[name].items() if k not in ("build", "command", "environment", "ports",
                                                                     "volumes", "depends_on", "healthcheck")}
            assert {k: service[k] for k in same} == same, name
            assert {k: v for k, v in service["healthcheck"].items() if k != "test"} == \
                {k: v for k, v in base[name]["healthcheck"].items() if k != "test"}
        # the plant: PX4's instance port, its own seed, 3 m north
        p1, pi = parse_command(base["plant"]["command"]), parse_command(plant["command"])
        assert pi.port == p1.port + i - 1 and (pi.realtime, pi.restart_on_peer_change) == (True, True)
        cfg = load_plant_config(environ=env_of(plant))
        assert cfg.sim.seed == vehicle1["plant"].sim.seed + i - 1
        assert cfg.wind == vehicle1["plant"].wind and cfg.link.listen_host == vehicle1["plant"].link.listen_host
        north_m = math.radians(cfg.sensors.home_lat_deg - vehicle1["plant"].sensors.home_lat_deg) * 6371000.0
        assert north_m == pytest.approx(3.0 * (i - 1)) and cfg.sensors.home_lon_deg == pytest.approx(
            vehicle1["plant"].sensors.home_lon_deg)
        # the autopilot: sysid i, its plant, GCS port and outputs as PX4's instance i-1, key space sitl/<i>
        assert parse_command(autopilot["command"]).plant == f"plant-{i}:{pi.port}"
        ap, ap1 = load_autopilot_config(environ=env_of(autopilot)), vehicle1["autopilot"]
        assert (ap.gcs.system_id, ap.zenoh.vehicle) == (i, str(i)) and ap1.gcs.system_id == 1
        assert ap.gcs.listen_port == ap1.gcs.listen_port + i - 1 == 18570 + i - 1
        assert ap.gcs.outputs == ("host.docker.internal:14550", f"host.docker.internal:{14540 + i - 1}")
        assert ap.zenoh.connect == ap1.zenoh.connect and ap.zenoh.listen == ap1.zenoh.listen
        assert ap.gcs.param_file == ap1.gcs.param_file and autopilot["volumes"] == [f"autopilot-params-{i}:/data"]
        assert autopilot["ports"] == [f"127.0.0.1:{ap.gcs.listen_port}:{ap.gcs.listen_port}/udp"]
        assert set(autopilot["depends_on"]) == {f"plant-{i}", "zenoh"}
        check = parse_command(health_test(autopilot))
        assert check.service == "autopilot" and check.vehicle == str(i) and check.connect[0] in ap.zenoh.listen
    tool = compose_tool()
    if tool is not None:  # and the compose tool takes it with both files
        files = [a for f in (COMPOSE, OFFLINE, override) for a in ("-f", str(f))]
        ok = subprocess.run([*tool, *files, "config", "-q"], capture_output=True, text=True)
        assert ok.returncode == 0, ok.stderr


def dockerfile_instructions() -> list[str]:
    """The Dockerfile's instructions, continuation lines joined, comments dropped."""
    text = re.sub(r"\\\n\s*", " ", (ROOT / "Dockerfile").read_text())
    return [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]


def test_dockerfile_takes_its_base_as_an_argument_and_layers_dependencies_before_the_source():
    lines = dockerfile_instructions()
    assert lines[0] == "ARG BASE_IMAGE=python:3.11-slim"
    froms = [ln for ln in lines if ln.startswith("FROM ")]
    assert froms == ["FROM ${BASE_IMAGE} AS deps", "FROM ${BASE_IMAGE}"]
    final = lines[lines.index(froms[1]):]
    users = [ln.split()[1] for ln in final if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    copied = {ln.split()[-2]: i for i, ln in enumerate(final) if ln.startswith("COPY ")}
    deps = next(i for i, ln in enumerate(final) if ln.startswith("COPY --from=deps /opt/venv"))
    packages = [p.rstrip("*") for p in PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]]
    assert set(packages) <= set(copied)
    assert deps < min(copied[p] for p in packages)  # editing the source keeps the dependency layer
    cmd = next(ln for ln in final if ln.startswith("CMD"))
    assert yaml.safe_load(cmd[3:])[0] in SCRIPTS
    ignored = [ln.strip() for ln in (ROOT / ".dockerignore").read_text().splitlines()
               if ln.strip() and not ln.startswith("#")]
    assert {".git", ".venv", "tests"} <= set(ignored)
    assert not {"pyproject.toml", "README.md", "docker", "docker/wheels", *packages} & set(ignored)


def test_the_dependency_list_is_pyprojects_build_requirements_and_dependencies():
    out = subprocess.run([sys.executable, str(ROOT / "docker" / "requirements.py"), str(ROOT / "pyproject.toml")],
                         capture_output=True, text=True, check=True).stdout.split("\n")[:-1]
    assert out == PYPROJECT["build-system"]["requires"] + PYPROJECT["project"]["dependencies"]


# ================================================================================ the real engine
def engine_answers() -> bool:
    return shutil.which("docker") is not None and \
        subprocess.run(["docker", "info"], capture_output=True, timeout=60).returncode == 0


needs_engine = pytest.mark.skipif(not engine_answers(), reason="no Docker engine answers `docker info` here")


def run(args: list[str], timeout_s: float = 120.0, check: bool = True, env: dict | None = None
        ) -> subprocess.CompletedProcess:
    out = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s,
                         env=None if env is None else {**os.environ, **env})
    if check and out.returncode != 0:
        raise AssertionError(f"{shlex.join(args)} exited {out.returncode}:\n{out.stdout[-2000:]}{out.stderr[-3000:]}")
    return out


class Stack:
    """The compose project under test: the tool, the files, the project name."""

    def __init__(self, tool: list[str], *extra: Path):
        self.tool, self.extra = tool, extra
        self.base = [*tool, "-p", PROJECT, *(a for f in (COMPOSE, OFFLINE, *extra) for a in ("-f", str(f)))]

    def with_file(self, path: Path) -> "Stack":
        """The same project with one more compose file (``sitl compose --vehicles N``'s override)."""
        return Stack(self.tool, *self.extra, path)

    def __call__(self, *args: str, timeout_s: float = 180.0, check: bool = True) -> subprocess.CompletedProcess:
        return run([*self.base, *args], timeout_s, check)

    def container(self, service: str) -> str:
        return self("ps", "-q", service).stdout.strip()

    def health(self, service: str) -> str:
        cid = self.container(service)
        if not cid:
            return "absent"
        out = run(["docker", "inspect", "--format", "{{.State.Health.Status}}", cid], check=False)
        return out.stdout.strip() or "unknown"

    def wait_health(self, services: tuple[str, ...], status: str, within_s: float) -> float:
        """Seconds until every service reports ``status``; AssertionError (with the health logs) after ``within_s``."""
        t0 = time.monotonic()
        while True:
            states = {s: self.health(s) for s in services}
            if all(v == status for v in states.values()):
                return time.monotonic() - t0
            if time.monotonic() - t0 > within_s:
                logs = {s: self.health_log(s) for s in services}
                raise AssertionError(f"not all {status} within {within_s:g} s: {states}\n{logs}\n"
                                     f"{self('logs', '--tail', '30', check=False).stdout}")
            time.sleep(0.5)

    def health_log(self, service: str) -> str:
        cid = self.container(service)
        out = run(["docker", "inspect", "--format", "{{json .State.Health}}", cid], check=False).stdout
        try:
            return " | ".join(e["Output"].strip() for e in json.loads(out)["Log"][-2:])
        except (ValueError, KeyError, TypeError):
            return out.strip()

    def leftovers(self) -> list[str]:
        label = f"label=com.docker.compose.project={PROJECT}"
        return [*run(["docker", "ps", "-aq", "--filter", label]).stdout.split(),
                *run(["docker", "network", "ls", "-q", "--filter", label]).stdout.split()]


class GroundStation:
    """A pymavlink ground station (sysid 255, compid 190, as QGroundControl): a thread reads every message
    and, when ``speak`` is set, sends our HEARTBEAT at 1 Hz (a ``udpout:`` link speaks first). It flies vehicle
    ``system_id`` and keeps that vehicle's messages; :attr:`heard` is every sysid whose HEARTBEAT arrived."""

    def __init__(self, url: str, speak: bool, system_id: int = 1):
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.ml = mavutil.mavlink
        self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190, dialect="common")
        self.speak = speak
        self.system_id = system_id
        self.heard: set[int] = set()
        self.times: list[float] = []
        self.messages: list = []
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            if self.speak and time.monotonic() >= next_hb:
                next_hb = time.monotonic() + 1.0
                self.send(lambda mav: mav.heartbeat_send(self.ml.MAV_TYPE_GCS, self.ml.MAV_AUTOPILOT_INVALID,
                                                         0, 0, self.ml.MAV_STATE_ACTIVE))
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.2)
            except OSError:
                continue
            if msg is not None and msg.get_type() == "HEARTBEAT":
                self.heard.add(msg.get_srcSystem())
            if msg is not None and msg.get_type() != "BAD_DATA" and msg.get_srcSystem() == self.system_id:
                with self._lock:
                    self.times.append(time.monotonic())
                    self.messages.append(msg)

    def send(self, write) -> None:
        with self._send_lock:
            write(self.conn.mav)

    def wait(self, types, where=None, timeout_s: float = 10.0, after: float | None = None):
        """The first message of ``types`` (matching ``where``) received after ``after`` (default now)."""
        types = {types} if isinstance(types, str) else set(types)
        after = time.monotonic() if after is None else after
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                start = bisect.bisect_left(self.times, after)
                found = next((m for m in self.messages[start:]
                              if m.get_type() in types and (where is None or where(m))), None)
            if found is not None or time.monotonic() > deadline:
                return found
            time.sleep(0.05)

    def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG to our vehicle, resent with a rising ``confirmation`` until its COMMAND_ACK; → result."""
        params = (*params, *(0.0,) * (7 - len(params)))
        for confirmation in range(5):
            t = time.monotonic()
            self.send(lambda mav: mav.command_long_send(self.system_id, 1, command, confirmation, *params))
            ack = self.wait("COMMAND_ACK", lambda m: m.command == command, timeout_s=1.5, after=t)
            if ack is not None:
                return ack.result
        raise AssertionError(f"no COMMAND_ACK for command {command}")

    def armed(self, timeout_s: float = 5.0) -> bool:
        hb = self.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1, timeout_s)
        assert hb is not None, "the vehicle stopped sending HEARTBEAT"
        return bool(hb.base_mode & self.ml.MAV_MODE_FLAG_SAFETY_ARMED)

    def altitude_m(self, timeout_s: float = 5.0) -> float:
        pos = self.wait("GLOBAL_POSITION_INT", None, timeout_s)
        assert pos is not None, "no GLOBAL_POSITION_INT"
        return pos.relative_alt * 1e-3

    def param(self, name: str, timeout_s: float = 3.0) -> float | None:
        for _ in range(3):
            t = time.monotonic()
            self.send(lambda mav: mav.param_request_read_send(self.system_id, 1, name.encode(), -1))
            value = self.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout_s, after=t)
            if value is not None:
                return value.param_value
        return None

    def said(self) -> list[str]:
        """The vehicle's STATUSTEXTs so far (for failure messages)."""
        with self._lock:
            return [m.text for m in self.messages if m.get_type() == "STATUSTEXT"]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.conn.close()


def take_off(gcs: GroundStation, altitude_m: float = 5.0, within_s: float = 60.0) -> None:
    ml = gcs.ml
    assert gcs.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == ml.MAV_RESULT_ACCEPTED
    nan = math.nan
    # COMMAND_INT in GLOBAL_RELATIVE_ALT_INT: above home in either profile (a COMMAND_LONG's param7 is AMSL for PX4)
    for attempt in range(3):  # as a ground station does: a lost command or ACK is sent again
        t = time.monotonic()
        gcs.send(lambda mav: mav.command_int_send(gcs.system_id, 1, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                  ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0.0, 0.0, 0.0, nan, 2**31 - 1,
                                                  2**31 - 1, altitude_m))
        ack = gcs.wait("COMMAND_ACK", lambda m: m.command == ml.MAV_CMD_NAV_TAKEOFF, timeout_s=1.5, after=t)
        if ack is not None:
            break
    assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED
    reached = gcs.wait("GLOBAL_POSITION_INT", lambda m: m.relative_alt * 1e-3 > altitude_m - 0.3, within_s)
    assert reached is not None, f"not at {altitude_m:g} m within {within_s:g} s (at {gcs.altitude_m():.1f} m; " \
        f"the vehicle said {gcs.said()[-5:]})"


def wait_disarmed(gcs: GroundStation, within_s: float) -> None:
    deadline = time.monotonic() + within_s
    while gcs.armed():
        assert time.monotonic() < deadline, f"still armed after {within_s:g} s"


def port_in_use(kind: int, port: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a closed connection's TIME_WAIT is no user
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


@pytest.fixture(scope="module")
def stack(request, host_network):
    """The images built offline (cached), the stack up and healthy; torn down (volume too) at the end."""
    tool = compose_tool()
    assert tool is not None, "a Docker engine answers but no compose tool is installed: run `make sysdeps`"
    busy = [f"{port}/{name}" for kind, port, name in ((socket.SOCK_STREAM, 7447, "tcp"),
                                                      (socket.SOCK_DGRAM, 14550, "udp"),
                                                      (socket.SOCK_DGRAM, 18570, "udp")) if port_in_use(kind, port)]
    assert not busy, f"the host ports the compose file publishes or sends to are taken: {busy}"
    t0 = time.monotonic()
    built = run(["sh", "docker/build-images.sh"], timeout_s=1800.0, env={"PIP": f"{sys.executable} -m pip"})
    print(f"\n[compose] make images: {time.monotonic() - t0:.1f} s ({built.stdout.strip().splitlines()[-2]})")
    s = Stack(tool)
    s("down", "-v", "--remove-orphans", check=False)
    gcs14550 = GroundStation("udpin:0.0.0.0:14550", speak=False)  # QGroundControl's port on the host
    try:
        t0 = time.monotonic()
        s("up", "-d")
        s.healthy_s = s.wait_health(("zenoh", "plant", "autopilot"), "healthy", HEALTHY_WITHIN_S)
        s.up_s = time.monotonic() - t0
        s.qgc = gcs14550
        s.gcs = GroundStation("udpout:127.0.0.1:18570", speak=True)  # through the published port
        yield s
    finally:
        if hasattr(s, "gcs"):
            s.gcs.close()
        gcs14550.close()
        if request.session.testsfailed:  # what the services said, before they go
            print(s("logs", "--no-color", "--tail", "80", check=False).stdout)
        s("down", "-v", "--remove-orphans", check=False)


@needs_engine
def test_the_image_is_non_root_python_3_11_with_consistent_dependencies(stack):
    out = run(["docker", "run", "--rm", "fxt-sitl:latest", "sh", "-c",
               "id -u; python3 -c 'import sys; print(sys.version_info[:2])'; pip check"]).stdout.split("\n")
    assert out[0] != "0" and out[1] == "(3, 11)" and "No broken requirements" in out[2], out
    size = run(["docker", "image", "inspect", "--format", "{{.Size}}", "fxt-sitl:latest"]).stdout
    print(f"\n[compose] fxt-sitl:latest {int(size) / 1e6:.0f} MB")


@needs_engine
def test_every_service_is_healthy_within_the_bound(stack):
    print(f"\n[compose] up -d → all healthy: {stack.healthy_s:.1f} s after up returned "
          f"({stack.up_s:.1f} s from up)")
    assert stack.health("plant") == stack.health("autopilot") == stack.health("zenoh") == "healthy"
    for service, text in (("plant", "HIL ticks exchanged"), ("autopilot", "HIL ticks answered"),
                          ("zenoh", "routes queries")):
        assert text in stack.health_log(service)


@needs_engine
def test_host_ground_stations_hear_and_fly_the_vehicle_through_a_zenoh_restart(stack):
    import zenoh

    hb = stack.qgc.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1, timeout_s=10, after=0.0)
    assert hb is not None and hb.type == stack.qgc.ml.MAV_TYPE_QUADROTOR, "no vehicle HEARTBEAT on UDP 14550"
    assert stack.gcs.wait("HEARTBEAT", None, timeout_s=10) is not None, "no answer on 127.0.0.1:18570"
    monitor = run([sys.executable, "-m", "gcs_tools.cli", "monitor", "--once", "--connect", "tcp/127.0.0.1:7447"])
    assert re.search(r"^\s*1\s+HOLD", monitor.stdout, re.M), monitor.stdout
    # a parameter for the restart test further down (saved in the autopilot's volume)
    stack.gcs.send(lambda mav: mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 3.5, stack.gcs.ml.MAV_PARAM_TYPE_REAL32))
    assert stack.gcs.param("MPC_XY_CRUISE") == pytest.approx(3.5)

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", '["tcp/127.0.0.1:7447"]')
    samples: list[float] = []
    with zenoh.open(conf) as session:
        sub = session.declare_subscriber("sitl/1/position", lambda _: samples.append(time.monotonic()))
        try:
            take_off(stack.gcs, 5.0)
            assert samples, "no telemetry on the host before the restart"
            t0 = time.monotonic()
            stack("restart", "zenoh")
            restarted = time.monotonic()
            while not (samples and samples[-1] > restarted) and time.monotonic() - restarted < TELEMETRY_WITHIN_S:
                time.sleep(0.05)
            assert samples[-1] > restarted, f"no telemetry on the host {TELEMETRY_WITHIN_S:g} s after the restart"
            first = next(t for t in samples if t > restarted)
            around = [t for t in samples if t <= first]
            gap = max(b - a for a, b in zip(around, around[1:]))
            print(f"\n[compose] zenoh restart ({restarted - t0:.1f} s): telemetry on the host "
                  f"{first - restarted:.1f} s after it returned; longest gap {gap:.1f} s")
            # the vehicle flew on without the router (a real-time plant on a loaded machine wanders in height)
            altitude = stack.gcs.altitude_m()
            assert stack.gcs.armed() and altitude > 1.0, (altitude, stack.gcs.said())
            print(f"[compose] ... the vehicle at {altitude:.1f} m, armed")
        finally:
            sub.undeclare()
    ml = stack.gcs.ml
    assert stack.gcs.command(ml.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan) \
        == ml.MAV_RESULT_ACCEPTED
    wait_disarmed(stack.gcs, 60.0)
    assert abs(stack.gcs.altitude_m()) < 0.5
    stack.wait_health(("zenoh", "autopilot"), "healthy", HEALTHY_WITHIN_S)


@needs_engine
def test_the_monitor_profile_shows_the_vehicle(stack):
    out = stack("--profile", "monitor", "run", "--rm", "-T", "monitor",
                "sitl", "monitor", "--connect", "tcp/zenoh:7447", "--duration", "4")
    assert "fxt-sitl vehicles on Zenoh" in out.stdout and re.search(r"\b1\b.*HOLD", out.stdout), out.stdout


@needs_engine
def test_stopping_the_plant_trips_the_sensor_failsafe_and_the_health_check(stack):
    take_off(stack.gcs, 5.0)
    t0 = time.monotonic()
    stack("stop", "plant")
    text = stack.qgc.wait("STATUSTEXT", lambda m: "sensor data lost" in m.text.lower(), timeout_s=10, after=t0)
    assert text is not None, "no sensor-failsafe STATUSTEXT on UDP 14550"
    print(f"\n[compose] plant stopped: '{text.text}' on the host within {time.monotonic() - t0:.1f} s")
    assert text.severity <= stack.qgc.ml.MAV_SEVERITY_CRITICAL, text
    unhealthy_s = stack.wait_health(("autopilot",), "unhealthy", UNHEALTHY_WITHIN_S)
    assert "last HIL tick" in stack.health_log("autopilot")
    print(f"[compose] ... autopilot unhealthy {unhealthy_s:.1f} s after the stop")
    stack("start", "plant")
    back_s = stack.wait_health(("plant", "autopilot"), "healthy", HEALTHY_WITHIN_S)
    print(f"[compose] plant started: plant and autopilot healthy after {back_s:.1f} s")
    wait_disarmed(stack.gcs, 30.0)  # a new flight on the ground


@needs_engine
def test_a_restarted_autopilot_keeps_its_parameters_and_takes_the_plant_back(stack):
    stack("restart", "autopilot")
    t0 = time.monotonic()
    back_s = stack.wait_health(("autopilot", "plant"), "healthy", HEALTHY_WITHIN_S)
    print(f"\n[compose] autopilot restarted: healthy after {back_s:.1f} s")
    assert stack.gcs.wait("HEARTBEAT", None, timeout_s=10, after=t0) is not None
    assert stack.gcs.param("MPC_XY_CRUISE") == pytest.approx(3.5)  # from /data, the volume
    plant_log = stack("logs", "plant").stdout
    assert "takes over" in plant_log and "flight restarted from t = 0" in plant_log, plant_log[-2000:]


@needs_engine
def test_a_second_vehicle_from_the_generated_override_flies_by_sysid_while_vehicle_1_stays_down(stack, tmp_path):
    override = tmp_path / "docker-compose.vehicles.yml"
    override.write_text(sitl_compose("--vehicles", "2"))
    fleet = stack.with_file(override)
    t0 = time.monotonic()
    fleet("up", "-d", "plant-2", "autopilot-2")  # vehicle 1's services stay as they are
    healthy_s = fleet.wait_health(("plant-2", "autopilot-2"), "healthy", HEALTHY_WITHIN_S)
    print(f"\n[compose] vehicle 2 added: healthy {healthy_s:.1f} s after up returned "
          f"({time.monotonic() - t0:.1f} s from up)")
    gcs2 = GroundStation("udpout:127.0.0.1:18571", speak=True, system_id=2)  # vehicle 2's published port
    try:
        take_off(gcs2, 3.0)
        assert {1, 2} <= stack.qgc.heard, stack.qgc.heard  # QGroundControl's 14550 on the host hears both
        assert not stack.gcs.armed() and abs(stack.gcs.altitude_m()) < 0.3  # vehicle 1 stays on the ground
        seen = run([sys.executable, "-m", "gcs_tools.cli", "monitor", "--once", "--connect", "tcp/127.0.0.1:7447",
                    "--timeout", "5"]).stdout
        rows = {m.group(1): line for line in seen.splitlines() if (m := re.match(r"\s*(\d+)\s", line))}
        assert set(rows) == {"1", "2"} and "disarmed" in rows["1"] and "disarmed" not in rows["2"], seen
        assert gcs2.command(gcs2.ml.MAV_CMD_NAV_LAND) == gcs2.ml.MAV_RESULT_ACCEPTED
        wait_disarmed(gcs2, 40.0)
        print(f"[compose] vehicle 2: takeoff to 3 m and landed by sysid, {time.monotonic() - t0:.1f} s in all")
    finally:
        gcs2.close()
        fleet("rm", "-sf", "plant-2", "autopilot-2", check=False)  # vehicle 1's stack as the next test finds it
        run(["docker", "volume", "rm", "-f", f"{PROJECT}_autopilot-params-2"], check=False)


@needs_engine
def test_compose_down_leaves_nothing_running(stack):
    assert stack.leftovers()
    stack("down")
    assert stack.leftovers() == []
