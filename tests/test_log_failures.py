"""Logs never stop the flight (sitl_common.logfile): a full disk disables each log with one warning line, the
flight goes on, close() never raises, and SIGTERM ends both processes within 2 s whatever failed.

The disks are real: ``/dev/full`` (every write fails with ENOSPC) as each log file, and a 200 kB tmpfs that
fills up during a flight (needs root to mount; skipped otherwise).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from gcs_tools.launch import AUTOPILOT_READY, PLANT_READY, fly_two_process, kill_group, spawn_logged, wait_ready
from sitl_common.logfile import CsvLog, LogFile, write_json
from sitl_common.mavlink_wire import TlogWriter

FULL = Path("/dev/full")
needs_dev_full = pytest.mark.skipif(not FULL.exists(), reason="no /dev/full on this system")


@needs_dev_full
def test_each_writer_disables_itself_once_and_never_raises(tmp_path):
    lines: list[str] = []
    csv = CsvLog(FULL, ("a", "b"), flush_rows=10, emit=lines.append)
    eager = CsvLog(FULL, ("t", "x"), flush_rows=10, eager=True, float_format="%.9g", n_int_columns=1,
                   emit=lines.append)
    tlog = TlogWriter(FULL, emit=lines.append)
    raw = LogFile(FULL, binary=True, emit=lines.append, buffering=0)
    for k in range(20_000):  # far more than any buffer
        csv.append((k, 0.5))
        csv.idle()
        eager.append((k, 0.25))
        tlog.write(b"\xfd" + bytes(40))
        raw.write(b"x")
    for log in (csv, eager, tlog, raw):
        log.close()
        log.close()  # idempotent
    assert len(lines) == 4 and all("disabled (write failed: No space left on device)" in m for m in lines), lines
    assert not (csv.active or eager.active or tlog.active or raw.active)
    # a summary that cannot be written leaves nothing half-written behind
    assert not write_json(FULL, {"a": 1}, emit=lines.append) and "cannot write full" in lines[-1]
    assert FULL.is_char_device()  # written to, not renamed over
    assert write_json(tmp_path / "s.json", {"a": 1}) and json.loads((tmp_path / "s.json").read_text()) == {"a": 1}
    assert not list(tmp_path.glob("*.tmp"))
    # a directory that does not exist: one line at open, nothing raised later
    gone = CsvLog(tmp_path / "no" / "such.csv", ("a",), emit=lines.append)
    gone.append((1,))
    gone.close()
    assert "cannot open" in lines[-1]


@needs_dev_full
def test_a_flight_with_every_log_on_a_full_disk_flies_to_the_end(tmp_path):
    out = tmp_path / "flight"
    out.mkdir()
    logs = ("plant.csv", "plant_timing.csv", "plant.tlog", "autopilot.csv", "autopilot.tlog",
            "autopilot_timing.csv")
    for name in logs:
        (out / name).symlink_to(FULL)
    art = fly_two_process(out, seed=2, duration_s=3.0)  # raises unless both exit 0
    plant, autopilot = art.summaries()
    assert plant["ticks"] == 300 and plant["resends"] == 0 and plant["crashes"] == 0
    assert autopilot["link"]["ticks"] == 300 and sum(autopilot["link"]["rejected"].values()) == 0
    for name, log in [(n, art.plant_log) for n in logs[:3]] + [(n, art.autopilot_log) for n in logs[3:]]:
        text = log.read_text()
        assert text.count(f"log {name} disabled") == 1, (name, text)
    assert "Traceback" not in art.plant_log.read_text() + art.autopilot_log.read_text()


@pytest.fixture
def small_disk(tmp_path):
    """A 200 kB tmpfs (root only)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mnt = tmp_path / "small"
    mnt.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(mnt)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.decode(errors='replace').strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _start_pair(tmp_path: Path, disk: Path) -> tuple[subprocess.Popen, subprocess.Popen]:
    """A plant and an autopilot flying paced lockstep until signalled, their logs on ``disk``, their output not."""
    # paced at 15x: the 60 s scenario outlasts the test (unpaced, an idle machine flies it in ~2 s and the
    # autopilot exits at its end), and the logs still fill the disk within the first seconds
    plant = spawn_logged(["-m", "sitl_plant", "--port", "0", "--seed", "1", "--paced", "--speed-factor", "15",
                          "--log-dir", str(disk / "plant")], tmp_path / "plant.log")
    port = int(wait_ready(plant, tmp_path / "plant.log", PLANT_READY, "sitl-plant").group(2))
    autopilot = spawn_logged(["-m", "autopilot", "--plant", f"127.0.0.1:{port}", "--bind", "127.0.0.1:0",
                              "--scenario", "paper", "--no-gcs", "--no-zenoh", "--log-dir", str(disk / "autopilot")],
                             tmp_path / "autopilot.log")
    wait_ready(autopilot, tmp_path / "autopilot.log", AUTOPILOT_READY, "autopilot")
    return plant, autopilot


def _sigterm_exit_s(proc: subprocess.Popen) -> float:
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        kill_group(proc)
    return time.monotonic() - t0


def test_a_disk_that_fills_up_during_the_flight_stops_no_process(tmp_path, small_disk):
    plant, autopilot = _start_pair(tmp_path, small_disk)
    try:
        time.sleep(2.0)  # ~30 s of flight; the disk is full after the first few
        assert plant.poll() is None and autopilot.poll() is None
        df = os.statvfs(small_disk)
        assert df.f_bavail * df.f_frsize < 8192  # it did fill up
        autopilot_exit_s = _sigterm_exit_s(autopilot)
        time.sleep(0.5)  # the plant notices the silence, still flying its loop
        plant_exit_s = _sigterm_exit_s(plant)
    finally:
        kill_group(autopilot)
        kill_group(plant)
    print(f"SIGTERM to exit: autopilot {autopilot_exit_s:.2f} s, plant {plant_exit_s:.2f} s")
    assert autopilot_exit_s < 2.0 and plant_exit_s < 2.0
    out = (tmp_path / "plant.log").read_text()
    assert plant.returncode == 0 and "Traceback" not in out
    assert out.count("log plant.csv disabled") == 1 and "No space left on device" in out
    ticks = int(re.search(r"summary \(\w+\): (\d+) ticks", out).group(1))
    assert ticks > 1000  # it flew on, long after the disk was full
    assert "cannot write plant_summary.json" in out or (small_disk / "plant" / "plant_summary.json").exists()
    ap_out = (tmp_path / "autopilot.log").read_text()
    assert ap_out.count("log autopilot.csv disabled") == 1


def test_the_autopilot_exits_cleanly_when_even_its_summary_cannot_be_written(tmp_path, small_disk):
    plant, autopilot = _start_pair(tmp_path, small_disk)
    try:
        time.sleep(1.0)
        _sigterm_exit_s(autopilot)
    finally:
        kill_group(autopilot)
        kill_group(plant)
    ap_out = (tmp_path / "autopilot.log").read_text()
    assert autopilot.returncode == 0 and "Traceback" not in ap_out, ap_out[-2000:]
