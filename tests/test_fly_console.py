"""What `sitl fly` shows while it works: a progress bar that moves during a single flight, a line while it
plots, every file named, Table 1 with the paper's values for every metric the paper reports, the ‖τ‖ note;
and `--jobs N` flies the same flights as one at a time."""

import json
import os
import pty
import re
import subprocess
import sys
from pathlib import Path

SITL = [sys.executable, "-m", "gcs_tools.cli"]


def _env() -> dict:
    return {k: v for k, v in os.environ.items() if not k.startswith(("AUTOPILOT_", "SITL_PLANT_"))}


def test_the_progress_bar_moves_during_a_single_flight(tmp_path):
    main, child = pty.openpty()
    proc = subprocess.Popen([*SITL, "fly", "paper", "--inprocess", "--duration", "30", "--no-plots", "--out", "run"],
                            cwd=tmp_path, stdin=child, stdout=child, stderr=child, env={**_env(), "COLUMNS": "100"})
    os.close(child)
    chunks = []
    while True:
        try:
            data = os.read(main, 65536)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(main)
    assert proc.wait(60) == 0
    text = b"".join(chunks).decode("utf-8", "replace")
    shown = {int(p) for p in re.findall(r"flying: fxteso-asmc, seed 0\S*\s.*?(\d+)%", text)}
    assert len({p for p in shown if 0 < p < 100}) >= 3, sorted(shown)  # it moved, not 0 → 100 %


def test_tables_carry_the_papers_values_and_every_file_is_named(tmp_path):
    out = subprocess.run([*SITL, "fly", "paper", "--inprocess", "--duration", "4", "--out", "run"], cwd=tmp_path,
                         env=_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    for heading in ("Quadrotor position error", "Disturbance estimation error", "Position estimation error",
                    "Norms of control"):
        assert heading in text
    paper_rows = re.findall(r"│\s+│\s+paper\s+│(.*)│", text)
    assert len(paper_rows) == 9  # three sections × three axes, all five metrics each
    assert all(len(row.split("│")) == 5 for row in paper_rows)
    assert "0.2166" in text and "0.00119" in text  # the paper's disturbance x and position-estimation x RMSE
    assert len(re.findall(r"‖τ‖ is the 2-norm over 400 samples", text)) == 1
    assert re.search(r"plotting \d+ figures", text)
    for name in ("run/metrics.json", "run/flight.csv", "run/plots/"):
        assert f"wrote {name}" in text, name


def test_jobs_fly_the_same_flights(tmp_path):
    args = ["fly", "paper", "--inprocess", "--controller", "all", "--seeds", "2", "--duration", "2", "--no-plots"]
    for jobs in ("1", "2"):
        out = subprocess.run([*SITL, *args, "--jobs", jobs, "--out", f"j{jobs}"], cwd=tmp_path, env=_env(),
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
    one, two = (json.loads((tmp_path / f"j{j}" / "summary.json").read_text()) for j in "12")
    assert one["summary"] == two["summary"]
    for c in one["runs"]:
        for a, b in zip(one["runs"][c], two["runs"][c]):
            assert {k: v for k, v in a.items() if k != "wall_time_s"} == {k: v for k, v in b.items() if k != "wall_time_s"}
    assert sorted(p.name for p in (tmp_path / "j2" / "neso-asmc").iterdir()) == ["seed_0", "seed_1"]
