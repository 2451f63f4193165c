"""The parameter store under abuse (issue 11): any file content, kill -9 after an acknowledged PARAM_SET,
flight-critical parameters while armed, groups applied as a whole, and the STATUSTEXT rate limit.

The process tests run the real autopilot (``python -m autopilot``) and speak to it over UDP with pymavlink;
the armed refusal flies the plant too (paced lockstep, on the ground).
"""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.config import AutopilotConfig
from autopilot.mavlink.param_file import read_values
from autopilot.mavlink.params import PARAM_TABLE, ParamStore, decode_value, encode_value
from autopilot.mavlink.statustext import StatusTextLimiter
from gcs_tools.launch import AUTOPILOT_READY, TwoProcessFlight, kill_group, reserve_udp_port, spawn_logged, wait_ready
from mavharness import GroundLink

REAL32, INT32 = M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32
GCS_LINE = re.compile(r"autopilot: GCS link: listening on [\d.]+:(\d+)")
DEFAULTS = AutopilotConfig()

#: File contents that must give a warning line or defaults, never a traceback (name, bytes).
FUZZ = [
    ("400-digit integer", b'{"params": {"NOM_MASS": 1' + b"0" * 400 + b"}}"),
    ("5000-digit integer", b'{"params": {"NOM_MASS": 1' + b"0" * 5000 + b"}}"),
    ("100 000 nested brackets", b"[" * 100_000),
    ("100 000 nested objects", b'{"params": ' + b'{"a": ' * 100_000),
    ("binary junk", bytes(range(256)) * 8),
    ("empty", b""),
    ("a list", b"[1, 2, 3]"),
    ("params a list", b'{"params": [1, 2]}'),
    ("wrong value types", b'{"params": {"NOM_MASS": "heavy", "THR_MAX": [30], "ESO_SUBSTEPS": 8.5, '
                          b'"NAV_DLL_ACT": true, "CTRL_TYPE": null, "ASMC_LAM_Z": {"a": 1}}}'),
    ("non-finite numbers", b'{"params": {"NOM_MASS": NaN, "THR_MAX": Infinity, "THR_MIN": -Infinity}}'),
    ("a huge key", b'{"params": {"' + b"K" * 100_000 + b'": 1}}'),
    ("100 000 unknown keys", json.dumps({"params": {f"JUNK{i}": i for i in range(100_000)}}).encode()),
    ("larger than 1 MiB", b'{"params": {}, "pad": "' + b" " * (1 << 20) + b'"}'),
    ("truncated", b'{"format": "fxt-sitl parameters", "version": 1, "params": {"NOM_MASS": 1.'),
]


# ------------------------------------------------------------------------------------------------ the file
@pytest.mark.parametrize("name, content", FUZZ, ids=[n for n, _ in FUZZ])
def test_any_file_content_gives_warning_lines_or_defaults_never_an_exception(tmp_path, name, content):
    path = tmp_path / "params.json"
    path.write_bytes(content)
    store = ParamStore(path=path)
    assert store.warnings and all("\n" not in w and len(w) < 400 for w in store.warnings), store.warnings
    assert len(store.warnings) <= 22
    assert store.config == DEFAULTS  # nothing in these files is a usable value
    assert store.set("MPC_XY_CRUISE", 4.0).accepted  # the first save keeps the file aside, byte for byte
    assert (tmp_path / "params.json.bad").read_bytes() == content
    assert read_values(path)[0] == {"MPC_XY_CRUISE": 4.0}
    assert sum("kept as params.json.bad" in w for w in store.warnings) == 1  # said once
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.json", "params.json.bad"]  # no temp file
    store.close()


def test_an_unreadable_file_is_kept_aside_not_overwritten(tmp_path):
    path = tmp_path / "params.json"
    path.write_text(json.dumps({"params": {"NOM_MASS": 2.0}}))
    path.chmod(0)
    if os.access(path, os.R_OK):  # root reads anything: a directory where the file should be is unreadable too
        path.chmod(0o644)
        path.unlink()
        path.mkdir()
        (path / "inside").write_text("kept")
    store = ParamStore(path=path)
    assert store.config == DEFAULTS and len(store.warnings) == 1 and "cannot read" in store.warnings[0]
    assert store.set("NOM_MASS", 1.8).accepted
    bad = tmp_path / "params.json.bad"
    assert bad.exists() and read_values(path)[0] == {"NOM_MASS": 1.8}
    store.close()


def test_a_valid_file_is_not_kept_aside_and_stale_temp_files_are_removed(tmp_path):
    path = tmp_path / "params.json"
    path.write_text(json.dumps({"params": {"NOM_MASS": 2.0}}))
    (tmp_path / ".params.json.x1y2.tmp").write_text("half a file a kill -9 left")
    (tmp_path / "other.tmp").write_text("not ours")
    store = ParamStore(path=path)
    assert store.config.vehicle.mass_kg == 2.0 and store.warnings == []
    assert store.set("NOM_MASS", 2.5).accepted
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.tmp", "params.json"]
    store.close()


def test_a_saved_pair_refused_as_a_whole_leaves_the_defaults(tmp_path):
    """THR_MIN 20 N alone would fit under THR_MAX 30 N but above the weight (no descent); THR_MAX 10 N alone
    is below the weight (no hover): the inconsistent pair is skipped together, the rest of the file applies."""
    path = tmp_path / "params.json"
    path.write_text(json.dumps({"params": {"THR_MIN": 20.0, "THR_MAX": 10.0, "MPC_XY_CRUISE": 4.0,
                                           "BAT_LOW_THR": 0.05, "BAT_CRIT_THR": 0.5}}))
    store = ParamStore(path=path)
    v = store.config.vehicle
    assert (v.thrust_min_n, v.thrust_max_n) == (DEFAULTS.vehicle.thrust_min_n, DEFAULTS.vehicle.thrust_max_n)
    assert store.config.failsafe == DEFAULTS.failsafe and store.config.guidance.cruise_speed_mps == 4.0
    assert any("THR_MIN, THR_MAX skipped together" in w for w in store.warnings), store.warnings
    assert any("BAT_LOW_THR, BAT_CRIT_THR skipped together" in w for w in store.warnings), store.warnings
    store.close()


@pytest.mark.parametrize("pid, value", [("THR_MAX", 15.0), ("THR_MIN", 18.0), ("NOM_MASS", 3.2),
                                        ("NOM_CT", 4e-6)])
def test_a_write_that_would_leave_the_vehicle_unflyable_is_refused(pid, value):
    """Hover needs THR_MIN < m g < THR_MAX and 4 C_T Omega_max^2 > m g (m g = 17.2 N by default)."""
    store = ParamStore()
    before = store.get(pid)
    result = store.set(pid, value)
    assert not result.accepted and "weight" in result.reason and store.get(pid) == before


def test_flight_critical_parameters_are_refused_while_armed_unless_com_param_armed():
    armed = {"on": True}
    store = ParamStore(armed=lambda: armed["on"])
    for pid, value in (("NOM_MASS", 0.5), ("THR_MAX", 40.0), ("NAV_DLL_ACT", 0), ("COM_DL_LOSS_T", 300.0),
                       ("CTRL_TYPE", 1), ("BAT_CRIT_THR", 0.0), ("COM_PARAM_ARMED", 1)):
        result = store.set(pid, value)
        assert not result.accepted and "refused while armed" in result.reason, pid
    assert store.config == DEFAULTS
    assert store.set("ASMC_LAM_Z", 3.0).accepted and store.set("MPC_XY_CRUISE", 4.0).accepted  # gains stay live
    assert store.set("NOM_MASS", DEFAULTS.vehicle.mass_kg).accepted  # the value it has: no change, accepted
    armed["on"] = False
    assert store.set("COM_PARAM_ARMED", 1).accepted
    armed["on"] = True
    assert store.set("NOM_MASS", 1.9).accepted and store.set("COM_PARAM_ARMED", 0).accepted
    assert not store.set("NOM_MASS", 1.75).accepted


def test_every_flight_critical_field_is_a_parameter():
    from autopilot.mavlink.params import FLIGHT_CRITICAL, PARAM_GROUPS

    paths = {s.path for s in PARAM_TABLE}
    sections = {p.split(".")[0] for p in paths}
    assert all(p in paths or p in sections for p in FLIGHT_CRITICAL)
    assert all(p in paths for group in PARAM_GROUPS for p in group)


# ------------------------------------------------------------------------------------------------ rate limit
def test_statustext_limiter_bursts_then_one_per_interval_and_reports_what_it_held():
    lim = StatusTextLimiter(burst=5, interval_s=1.0, report_s=2.0)
    sent = [t for t in range(1000) if lim.admit(4, f"Mission: cannot set current item {t}", t * 0.01)]
    assert sent[:5] == [0, 1, 2, 3, 4] and len(sent) == 14  # 10 s: the burst, then one per second
    assert all(99 <= b - a <= 101 for a, b in zip(sent[5:], sent[6:]))
    assert lim.admit(6, "Armed", 9.99)  # another cause has its own budget
    reports = lim.reports(9.99)
    assert reports == [(4, "986 more: Mission: cannot set current item 999")] and lim.suppressed == 986
    assert lim.reports(20.0) == []


def test_statustext_limiter_reports_held_counts_only_after_report_s():
    lim = StatusTextLimiter(burst=1, interval_s=10.0, report_s=2.0)
    assert lim.admit(4, "x 1", 0.0) and not lim.admit(4, "x 2", 0.5)
    assert lim.reports(2.4) == [] and lim.reports(2.5) == [(4, "1 more: x 2")]


# ------------------------------------------------------------------------------------------------ processes
class Autopilot:
    """``python -m autopilot`` alone (no plant: its GCS link and parameters serve all the same)."""

    def __init__(self, out: Path, params: Path):
        out.mkdir(parents=True, exist_ok=True)
        self.log = out / "autopilot.log"
        self.proc = spawn_logged(["-m", "autopilot", "--plant", f"127.0.0.1:{reserve_udp_port()}", "--scenario",
                                  "none", "--no-zenoh", "--gcs-port", "0", "--gcs-output", "127.0.0.1:9",
                                  "--params", str(params), "--log-dir", str(out)], self.log, out)
        try:
            wait_ready(self.proc, self.log, AUTOPILOT_READY, "autopilot")
            self.gcs_port = int(GCS_LINE.search(self.log.read_text()).group(1))
        except BaseException:
            kill_group(self.proc)
            raise
        self.link = GroundLink(("127.0.0.1", self.gcs_port))

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def close(self) -> None:
        self.link.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except Exception:
                kill_group(self.proc)


def set_param(g: GroundLink, pid: str, value, ptype=REAL32, timeout_s: float = 2.0):
    g.drain()
    g.send(g.mav.param_set_encode(1, 1, pid.encode(), encode_value(value, ptype), ptype))
    return g.expect("PARAM_VALUE", timeout_s, where=lambda m: m.param_id == pid)


def read_param(g: GroundLink, pid: str):
    g.drain()
    g.send(g.mav.param_request_read_encode(1, 1, pid.encode(), -1))
    msg = g.expect("PARAM_VALUE", 2.0, where=lambda m: m.param_id == pid)
    return decode_value(msg.param_value, msg.param_type)


WRITES = [("NOM_MASS", 1.9, REAL32), ("MPC_XY_CRUISE", 4.25, REAL32), ("ESO_SUBSTEPS", 32, INT32),
          ("ASMC_LAM_Z", 2.75, REAL32)]


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """Autopilot A starts on a corrupt parameter file, acknowledges WRITES, is killed (-9) 100 ms after the
    last acknowledgement; autopilot B starts on the same file. Yields B and what A's run showed."""
    out = tmp_path_factory.mktemp("params_kill")
    params = out / "params.json"
    corrupt = b"[" * 100_000
    params.write_bytes(corrupt)
    a = Autopilot(out / "a", params)
    ack_ms = []
    try:
        for pid, value, ptype in WRITES:
            t0 = time.perf_counter()
            echo = set_param(a.link, pid, value, ptype)
            ack_ms.append((time.perf_counter() - t0) * 1e3)
            assert echo is not None and decode_value(echo.param_value, ptype) == pytest.approx(value)
        time.sleep(0.1)
        os.kill(a.proc.pid, signal.SIGKILL)
        a.proc.wait(5)
        a_log = a.text()
    finally:
        a.close()
    print(f"\n[params] PARAM_SET -> acknowledgement (write + fsync first) ms: {[round(x, 1) for x in ack_ms]}")
    b = Autopilot(out / "b", params)
    try:
        yield {"b": b, "a_log": a_log, "params": params, "corrupt": corrupt, "ack_ms": ack_ms}
    finally:
        b.close()


def test_a_corrupt_file_starts_the_autopilot_with_one_warning_line_and_is_kept_aside(killed):
    log = killed["a_log"]
    assert "Traceback" not in log and "nested too deeply" in log
    lines = [line for line in log.splitlines() if "parameters:" in line]
    assert len(lines) == 1 and "kept as params.json.bad" in lines[0], log  # one line: ignored, kept aside
    assert (killed["params"].parent / "params.json.bad").read_bytes() == killed["corrupt"]


def test_acknowledged_param_sets_survive_kill_9_100_ms_later(killed):
    b = killed["b"]
    for pid, value, _ in WRITES:
        assert read_param(b.link, pid) == pytest.approx(value), pid
    assert [p.name for p in killed["params"].parent.iterdir() if p.name.endswith(".tmp")] == []
    assert "warning" not in b.text()


def test_a_flood_of_bad_mission_set_current_gives_a_bounded_number_of_statustext(killed):
    b = killed["b"]
    g = b.link
    g.drain()
    n = 300
    texts = []
    t0 = time.monotonic()
    for i in range(n):  # 150/s for 2 s: each one is refused (no mission) and would say so
        g.send(g.mav.mission_set_current_encode(1, 1, 5 + i))
        texts += [m.text for m in g.receive(0.0) if m.get_type() == "STATUSTEXT"]
        time.sleep(max(0.0, t0 + (i + 1) / 150.0 - time.monotonic()))
    deadline = time.monotonic() + 4.0  # the held-back count is reported 2 s after the first was held
    while time.monotonic() < deadline and not any(" more: " in t for t in texts):
        texts += [m.text for m in g.receive(0.2) if m.get_type() == "STATUSTEXT"]
    refusals = [t for t in texts if t.startswith("Mission: cannot set current")]
    reports = [t for t in texts if " more: Mission: cannot set current" in t]
    print(f"\n[params] {n} bad MISSION_SET_CURRENT in {time.monotonic() - t0:.1f} s -> {len(refusals)} refusals, "
          f"reports {reports}")
    assert 5 <= len(refusals) <= 5 + 4  # the burst, then one per second
    assert reports and sum(int(t.split()[0]) for t in reports) + len(refusals) <= n
    assert "STATUSTEXT rate limit:" in b.text()


@pytest.fixture(scope="module")
def armed_flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("params_armed")
    flight = TwoProcessFlight(out, scenario="none", duration_s=120.0, paced=True,
                              autopilot_overrides={"gcs": {"listen_port": 0, "outputs": [], "param_file": ""},
                                                   "commander": {"disarm_preflight_s": 0.0}})
    flight.start()
    port = int(GCS_LINE.search(flight.artifacts.autopilot_log.read_text()).group(1))
    g = GroundLink(("127.0.0.1", port))
    try:
        yield g
    finally:
        g.close()
        flight.stop_autopilot()
        flight.kill()


def _command(g: GroundLink, command: int, *params: float):
    p = list(params) + [0.0] * (7 - len(params))
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        g.drain()
        g.send(g.mav.command_long_encode(1, 1, command, 0, *p))
        ack = g.expect("COMMAND_ACK", 1.0, where=lambda m: m.command == command)
        if ack is not None and ack.result != M.MAV_RESULT_TEMPORARILY_REJECTED:
            return ack.result
        time.sleep(0.2)  # no sensor data yet
    return None


def test_flight_critical_parameter_writes_are_refused_over_mavlink_while_armed(armed_flight):
    g = armed_flight
    assert _command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED
    try:
        g.drain()
        g.send(g.mav.param_set_encode(1, 1, b"NOM_MASS", 0.1, REAL32))
        got = []
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and not ({"PARAM_VALUE", "STATUSTEXT"} <= {m.get_type() for m in got}):
            got += [m for m in g.receive(0.2) if m.get_type() in ("PARAM_VALUE", "STATUSTEXT")]
        echo = next(m for m in got if m.get_type() == "PARAM_VALUE")
        assert echo.param_id == "NOM_MASS" and echo.param_value == pytest.approx(1.75)  # unchanged
        assert any("NOM_MASS: refused while armed" in m.text for m in got if m.get_type() == "STATUSTEXT")
        assert decode_value(set_param(g, "COM_PARAM_ARMED", 1, INT32).param_value, INT32) == 0
        assert decode_value(set_param(g, "NAV_DLL_ACT", 0, INT32).param_value, INT32) == 2
        assert decode_value(set_param(g, "COM_DL_LOSS_T", 300, INT32).param_value, INT32) == 10  # PX4's INT32
        assert set_param(g, "ASMC_LAM_Z", 2.5).param_value == pytest.approx(2.5)  # a gain stays live
    finally:
        assert _command(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0) == M.MAV_RESULT_ACCEPTED
    assert set_param(g, "NOM_MASS", 1.8).param_value == pytest.approx(1.8)  # disarmed: accepted
    assert set_param(g, "NOM_MASS", 1.75).param_value == pytest.approx(1.75)


def test_a_file_that_cannot_be_written_warns_once_and_the_write_is_still_applied_and_acknowledged(tmp_path):
    from autopilot.mavlink.params import ParamService
    from mavharness import make_encoder

    (tmp_path / "not_a_dir").write_text("a file where the directory should be")
    store = ParamStore(path=tmp_path / "not_a_dir" / "params.json")
    sent = []
    service = ParamService(lambda m, p: sent.append(m), make_encoder(), store)
    mav = make_encoder(255, 190)
    for k, value in enumerate((1.8, 1.9, 2.0)):
        msg = mav.param_set_encode(1, 1, b"NOM_MASS", value, REAL32)
        msg._header = M.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
        service.handle(msg, ("127.0.0.1", 9), float(k))
        service.poll(float(k))
        assert store.file.flush()
        service.poll(float(k) + 0.001)
    assert [m.param_value for m in sent] == pytest.approx([1.8, 1.9, 2.0]) and store.get("NOM_MASS") == 2.0
    assert sum("could not save" in w for w in store.warnings) == 1, store.warnings  # once, not per write
    assert len(store.warnings) == 2 and "cannot read" in store.warnings[0]  # (at start: the path is no file)
    store.close()
