"""MAVProxy as the tests drive it: the real `mavproxy.py` headless, its console fed through stdin.

MAVProxy 1.8.75 is installed by `make` under `.venv/mavproxy` (`pip install --target`, without its GUI
dependencies: headless, the GUI modules are never loaded) and run with that folder on PYTHONPATH.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

MAVPROXY_VERSION = "1.8.75"
REPO = Path(__file__).resolve().parents[1]


def mavproxy_path() -> Path:
    """``.venv/mavproxy``, or the test fails saying how to install it."""
    target = Path(sys.prefix) / "mavproxy"
    if not (target / f"mavproxy-{MAVPROXY_VERSION}.dist-info").is_dir():
        pytest.fail(f"MAVProxy {MAVPROXY_VERSION} is not in {target}: run make (or {sys.executable} -m pip install "
                    f"--no-deps --target {target} mavproxy=={MAVPROXY_VERSION} pyserial defusedxml pynmeagps)")
    return target


class MavProxy:
    """MAVProxy on the vehicle's stream (``udpin`` on ``port``), its stdout collected line by line (own process
    group). ``args`` are extra MAVProxy options (e.g. ``--source-system=253``, ``--default-modules=signing,arm``)."""

    def __init__(self, port: int, cwd: Path, *args: str, state_dir: Path | None = None):
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(mavproxy_path()), str(REPO)]), PYTHONUNBUFFERED="1")
        state = [f"--state-basedir={state_dir}"] if state_dir is not None else ["--no-state"]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}", *state, *args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
            cwd=cwd, start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def output(self) -> str:
        return "\n".join(self.lines)

    def expect(self, pattern: str, timeout_s: float, start: int = 0) -> str | None:
        """The first line from ``start`` on matching ``pattern`` (a regular expression) within ``timeout_s``."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in self.lines[start:]:
                if rx.search(line):
                    return line
            time.sleep(0.05)
        return None

    def wait_for(self, text: str, timeout_s: float) -> bool:
        return self.expect(re.escape(text), timeout_s) is not None

    def close(self) -> str:
        """Stop it (its process group); its last lines."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.proc.pid, 9)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=5.0)
        return "\n".join(self.lines[-30:])
