"""The in-process and lockstep flights of this tree against another commit's, side by side in one sitting.

    python -m benchmarks.against [REV] [--rounds N] [--only inprocess lockstep]     (make bench AGAINST=REV)

REV (default ``HEAD~1``) is exported with ``git archive`` into a temporary directory; each round flies the same
flight once in either tree, alternating (the machine is shared and noisy: only figures measured interleaved
compare). Both trees run on this interpreter and its packages, each in its own process with its own sources
first on ``PYTHONPATH`` (the launched plant and autopilot processes inherit it), with compiled bytecode cached
for both. Figures are the best of the rounds (the least disturbed run) and the median:

- inprocess: the 60 s paper flight in one process (``fly_inprocess``), CPU seconds;
- lockstep: the 60 s paper flight as two processes over UDP (``fly_two_process``), wall seconds from launch
  and the plant's loop alone.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# Each snippet runs with one tree first on sys.path and prints one JSON object of figures (seconds).
_INPROCESS = """
import json, time
from gcs_tools.inprocess import fly_inprocess
from sitl_plant.config import load_config as plant_config
from autopilot.config import load_config as autopilot_config
pc, ac = plant_config(), autopilot_config()
fly_inprocess(pc, ac, duration_s=2.0)  # warm-up: imports, first-call caches
c0 = time.process_time()
fly_inprocess(pc, ac, duration_s=60.0)
print(json.dumps({"cpu_s": time.process_time() - c0}))
"""

_LOCKSTEP = """
import json, sys, tempfile
from pathlib import Path
from gcs_tools.launch import fly_two_process
with tempfile.TemporaryDirectory() as tmp:
    art = fly_two_process(Path(tmp), "fxteso-asmc", 0, duration_s=float(sys.argv[1]))
    plant, _ = art.summaries()
print(json.dumps({"wall_s": art.wall_time_s, "loop_s": plant["wall_time_s"]}))
"""

BENCHES = {"inprocess": (_INPROCESS, "60"), "lockstep": (_LOCKSTEP, "60")}


def export_tree(rev: str, dest: Path) -> str:
    """``git archive`` of ``rev`` unpacked into ``dest``; returns the commit's short hash and subject."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", rev], capture_output=True)
    if archive.returncode:
        raise SystemExit(f"benchmarks.against: cannot export {rev!r}: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return subprocess.run(["git", "-C", str(REPO), "log", "-1", "--format=%h %s", rev],
                          capture_output=True, text=True).stdout.strip()[:72]


def run_in(tree: Path, snippet: str, arg: str, cache: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONPYCACHEPREFIX=str(cache))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    out = subprocess.run([sys.executable, "-c", snippet, arg], cwd=tree, env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"benchmarks.against: the flight failed in {tree}:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", nargs="?", default="HEAD~1", help="the commit to compare against (default HEAD~1)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved runs per tree (default 5)")
    ap.add_argument("--only", nargs="*", choices=sorted(BENCHES), default=None)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-against-") as tmp:
        other, cache = Path(tmp) / "other", Path(tmp) / "pycache"
        other.mkdir()
        label = export_tree(args.rev, other)
        trees = {"this tree": REPO, args.rev: other}
        print(f"against {args.rev}: {label}; {args.rounds} interleaved rounds, best (median)", flush=True)
        for name in args.only or BENCHES:
            snippet, arg = BENCHES[name]
            for tree in trees.values():  # warm the bytecode cache (and the page cache) of both trees
                run_in(tree, snippet, "1" if name == "lockstep" else arg, cache)
            figures: dict[str, list[dict]] = {k: [] for k in trees}
            for _ in range(args.rounds):
                for key, tree in trees.items():
                    figures[key].append(run_in(tree, snippet, arg, cache))
            for metric in figures["this tree"][0]:
                this = [f[metric] for f in figures["this tree"]]
                that = [f[metric] for f in figures[args.rev]]
                print(f"{name:9s} {metric:6s}: this tree {min(this):7.3f} s ({statistics.median(this):.3f}), "
                      f"{args.rev} {min(that):7.3f} s ({statistics.median(that):.3f}) -> ratio "
                      f"{min(this) / min(that):.3f} best, {statistics.median(this) / statistics.median(that):.3f} "
                      f"median", flush=True)


if __name__ == "__main__":
    main()
