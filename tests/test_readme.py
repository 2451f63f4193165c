"""The README is tested: every command block runs as written, shortened, from a fresh working directory.

A temporary folder stands for the root of a fresh clone after `make`: it holds a symlink `.venv` to the venv
running these tests (so `.venv/bin/sitl` is the installed tool) and a copy of `examples/`; PATH starts with
`.venv/bin` (as after `source .venv/bin/activate`), so `$ sitl ...` lines work too. Every path the README gives
is relative to that folder. The blocks run in README order, in that one folder (a later block may read what an
earlier one wrote, as a reader's would).

Substitution rules (the only differences from the README's text):

1. durations: every `--duration S` becomes `--duration min(S, 2)`; a `sitl fly`, `sitl sweep` or `sitl tune`
   line without one gets `--duration 2`; `--seeds K` becomes `--seeds 2`, `--budget N` becomes `--budget
   min(N, 5)`.
2. `sitl up` gets `--speed-factor 4` (the ground-station block flies a takeoff, RTL and a mission).
3. commands that run until Ctrl-C (`sitl up`, `sitl monitor` without `--once`) and lines ending in `&` run in
   the background: the next line starts once they printed their first line (at most 20 s; 2 s for `sitl
   monitor`, which draws its table in place), as a reader waits for "sitl up: plant on …" before typing the
   next command in another terminal. At the end of the block the Ctrl-C ones get SIGINT (Ctrl-C), the last
   started first; every background process must then exit with status 0.
4. `make` lines are skipped (CI runs `make test`; `make fly` is the first `sitl fly` line).
5. the Docker blocks (those with a `docker` command) are skipped here: tests/test_compose.py runs the offline
   block's commands against the real engine (the registry block cannot run on a machine without a registry).

`sh` blocks are run line by line with bash; in a plain block, each `$ COMMAND` line is run and the next line
is the first line it must print. Every foreground command must exit 0 unless its block says otherwise with an
expected `$` output. The README's Python monitoring script is run by tests/test_monitor_tools.py.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix) if (Path(sys.prefix) / "bin" / "sitl").exists() else None  # the venv running the tests
MAX_DURATION_S = 2.0
SEEDS = 2
BUDGET = 5
SPEED_FACTOR = 4
FIRST_LINE_S = 20.0
COMMAND_TIMEOUT_S = 240.0


def blocks(text: str) -> list[tuple[str, list[str]]]:
    """(language, lines) of every fenced block of the README."""
    return [(lang, body.splitlines()) for lang, body in re.findall(r"```(\w*)\n(.*?)```", text, re.S)]


def shorten(line: str) -> str:
    """Rules 1 and 2 of the module docstring."""
    code, comment = re.match(r"(.*?)(\s+#.*)?$", line).groups()
    code = re.sub(r"--duration (\d+(?:\.\d+)?)", lambda m: f"--duration {min(float(m.group(1)), MAX_DURATION_S):g}",
                  code)
    code = re.sub(r"--seeds \d+", f"--seeds {SEEDS}", code)
    code = re.sub(r"--budget (\d+)", lambda m: f"--budget {min(int(m.group(1)), BUDGET)}", code)
    if re.search(r"\bsitl (fly|sweep|tune)\b", code) and "--duration" not in code:
        code += f" --duration {MAX_DURATION_S:g}"
    if re.search(r"\bsitl up\b", code):
        code += f" --speed-factor {SPEED_FACTOR}"
    return code.strip() + (comment or "")


def runs_until_ctrl_c(code: str) -> bool:
    return bool(re.search(r"\bsitl up\b", code) or (re.search(r"\bsitl monitor\b", code) and "--once" not in code))


class Shell:
    """The reader's terminal(s) in the fresh clone's folder."""

    def __init__(self, cwd: Path) -> None:
        self.cwd = cwd
        env = {k: v for k, v in os.environ.items() if not k.startswith(("AUTOPILOT_", "SITL_PLANT_"))}
        env["PATH"] = f"{cwd / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
        self.env = env
        self.log = cwd / "readme-commands.log"

    def start(self, code: str) -> subprocess.Popen:
        proc = subprocess.Popen(["bash", "-c", code], cwd=self.cwd, env=self.env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True)
        proc.started = time.monotonic()  # type: ignore[attr-defined]
        return proc

    def note(self, code: str, proc: subprocess.Popen, out: str) -> None:
        """What ran, how long, what it printed: readme-commands.log in the clone, for a failing run."""
        with open(self.log, "a") as fh:
            fh.write(f"\n$ {code}    [{time.monotonic() - proc.started:.1f} s, exit {proc.returncode}]\n{out}")

    def run_block(self, lines: list[str]) -> None:
        background: list[tuple[str, subprocess.Popen, bool]] = []  # (code, process, ends with Ctrl-C)
        try:
            for raw in lines:
                line = shorten(raw)
                code = re.sub(r"\s+#.*$", "", line).strip()
                if not code or code.startswith("make "):
                    continue
                if code.endswith("&") or runs_until_ctrl_c(code):
                    proc = self.start(code.rstrip("&").strip())
                    background.append((code, proc, not code.endswith("&")))
                    _first_line(proc, 2.0 if re.search(r"\bsitl monitor\b", code) else FIRST_LINE_S)
                    continue
                proc = self.start(code)
                out = _finish(proc, code)
                self.note(code, proc, out)
                assert proc.returncode == 0, f"{code}\n-> exit status {proc.returncode}\n{out[-3000:]}"
            for code, proc, ctrl_c in reversed(background):
                if ctrl_c and proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGINT)
                rest, _ = proc.communicate(timeout=60)
                self.note(code, proc, rest)
                assert proc.returncode == 0, f"{code}\n-> {proc.returncode}\n{rest[-3000:]}"
        finally:
            for _, proc, _ in background:
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()

    def run_dollar(self, lines: list[str]) -> None:
        """`$ COMMAND` lines, each followed by the first line it prints."""
        for i, line in enumerate(lines):
            if not line.startswith("$ "):
                continue
            expected = lines[i + 1] if i + 1 < len(lines) and not lines[i + 1].startswith("$ ") else None
            proc = self.start(line[2:])
            out, _ = proc.communicate(timeout=COMMAND_TIMEOUT_S)
            self.note(line[2:], proc, out)
            if expected is not None:
                assert out.strip().splitlines()[0] == expected, f"{line}\n{out}"


def _first_line(proc: subprocess.Popen, timeout_s: float) -> None:
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    sel.select(timeout_s)  # the banner (or nothing, and the reader goes on anyway)
    sel.close()


def _finish(proc: subprocess.Popen, code: str) -> str:
    """Wait for a foreground command; its output."""
    deadline = time.monotonic() + COMMAND_TIMEOUT_S
    while True:
        try:
            out, _ = proc.communicate(timeout=0.2)  # keeps reading: a chatty command never blocks on its pipe
            return out
        except subprocess.TimeoutExpired:
            pass
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"{code}: still running after {COMMAND_TIMEOUT_S:g} s")


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    if VENV is None:
        pytest.fail(f"run the tests with the project's venv (no sitl next to {sys.executable})")
    root = tmp_path_factory.mktemp("fresh-clone")
    (root / ".venv").symlink_to(VENV, target_is_directory=True)
    shutil.copytree(ROOT / "examples", root / "examples")
    return root


def test_shorten_follows_the_documented_rules():
    assert shorten(".venv/bin/sitl latency --duration 60 --out runs/latency    # real time") == \
        ".venv/bin/sitl latency --duration 2 --out runs/latency    # real time"
    assert shorten("sitl fly paper --inprocess --seeds 10 --out x") == \
        "sitl fly paper --inprocess --seeds 2 --out x --duration 2"
    assert shorten("sitl tune --controller fxteso-asmc --seeds 20 --budget 200 --out runs/tune  # gains") == \
        "sitl tune --controller fxteso-asmc --seeds 2 --budget 5 --out runs/tune --duration 2  # gains"
    assert shorten("sitl sweep --grid g.toml --seeds 20 --out e") == "sitl sweep --grid g.toml --seeds 2 --out e --duration 2"
    assert shorten(".venv/bin/sitl up                    # terminal 1") == \
        ".venv/bin/sitl up --speed-factor 4                    # terminal 1"
    assert runs_until_ctrl_c(".venv/bin/sitl monitor") and not runs_until_ctrl_c("sitl monitor --once")


def test_every_readme_command_block_works_as_written(clone):
    text = (ROOT / "README.md").read_text()
    shell = Shell(clone)
    ran = 0
    for lang, lines in blocks(text):
        if lang == "sh" and any(re.match(r"\s*docker(-compose)?\s", line) for line in lines):
            continue  # rule 5
        if lang == "sh":
            shell.run_block(lines)
            ran += 1
        elif not lang and any(line.startswith("$ ") for line in lines):
            shell.run_dollar(lines)
            ran += 1
    assert ran >= 7, ran
    # what the blocks promise is there, where they say, relative to the clone
    runs = clone / "runs"
    assert json.loads((runs / "paper" / "metrics.json").read_text())["controller"] == "fxteso-asmc"
    assert (runs / "paper" / "report" / "plots" / "position_tracking.png").is_file()
    summary = json.loads((runs / "table1" / "summary.json").read_text())
    assert summary["seeds"] == list(range(SEEDS)) and len(summary["controllers"]) == 3
    assert (runs / "table1" / "plots" / "rmse_by_seed.png").is_file()
    assert (runs / "paper-udp" / "plant.tlog").stat().st_size > 0
    assert (runs / "wind.csv").read_text().startswith("t,u,v,w")
    assert (runs / "hand" / "report" / "metrics.json").is_file()
    assert (runs / "latency" / "latency.json").is_file()
    assert (runs / "flight.png").stat().st_size > 20_000
    assert not list(clone.glob("*.csv")) and not list(clone.glob("*.png"))  # nothing outside runs/


def test_sitl_latency_checks_the_targets_the_readme_states():
    from gcs_tools.latency import TARGETS

    text = (ROOT / "README.md").read_text()
    target = {key: re.search(rf"\| real time, 5 min: {key}[^|]*\|[^|]*\| ([^|]+) \|", text).group(1).strip()
              for key in ("sensor→actuator round trip p50 / p99", "tick-period error p99", "missed ticks")}
    values = {(key, stat): limit for _, key, stat, limit, _ in TARGETS}
    assert target["sensor→actuator round trip p50 / p99"] == \
        f"≤ {values[('rtt_ms', 'p50')]:g} / {values[('rtt_ms', 'p99')]:g} ms"
    assert target["tick-period error p99"] == f"≤ {values[('period_error_ms', 'p99')]:g} ms"
    assert target["missed ticks"] == f"{values[('deadline_misses', None)]:g}"
