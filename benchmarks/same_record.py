"""Does this tree fly the in-process paper flight exactly as another commit does? (a speed-up must not change it)

    python -m benchmarks.same_record [REV] [--duration S]

REV (default ``main``) is exported as :mod:`benchmarks.against` does; each tree flies seed 0 with ``fly_inprocess``
in its own process and saves every array of the FlightRecord (``extra`` ones too); then every array is compared:
bit for bit (NaN equal to NaN), ``t_s`` to 1e-14 s. Prints one line per differing array and exits 1 if any differs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.against import REPO, export_tree, run_in

_DUMP = """
import dataclasses, json, sys
import numpy as np
from gcs_tools.inprocess import fly_inprocess
from sitl_plant.config import load_config as plant_config
from autopilot.config import load_config as autopilot_config
out, duration = sys.argv[1].split("|")
record = fly_inprocess(plant_config(), autopilot_config(), duration_s=float(duration)).record
arrays = {f.name: getattr(record, f.name) for f in dataclasses.fields(record) if f.name != "extra"}
arrays.update({"extra." + k: v for k, v in record.extra.items()})  # extra columns, by name
np.savez(out, **{k: np.asarray(v) for k, v in arrays.items()})
print(json.dumps({"saved": out}))
"""


def differences(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> list[str]:
    """The arrays of two saved records that differ (by name, with why)."""
    out = [f"{k}: only in one record" for k in sorted(set(a) ^ set(b))]
    for k in sorted(set(a) & set(b)):
        x, y = a[k], b[k]
        if x.shape != y.shape or x.dtype != y.dtype:
            out.append(f"{k}: shape/dtype {x.shape} {x.dtype} vs {y.shape} {y.dtype}")
        elif k == "t_s":
            if not np.allclose(x, y, rtol=0.0, atol=1e-14):
                out.append(f"{k}: differs by up to {np.max(np.abs(x - y)):.3g} s")
        elif not np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"):
            out.append(f"{k}: {int(np.sum(~((x == y) | (np.isnan(x) & np.isnan(y)))))} values differ")
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", nargs="?", default="main", help="the commit to compare against (default main)")
    ap.add_argument("--duration", type=float, default=60.0, help="seconds flown (default 60, the paper's)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="same-record-") as tmp:
        other, cache = Path(tmp) / "other", Path(tmp) / "pycache"
        other.mkdir()
        label = export_tree(args.rev, other)
        saved = {}
        for name, tree in (("this tree", REPO), (args.rev, other)):
            path = Path(tmp) / f"{'this' if tree is REPO else 'other'}.npz"
            run_in(tree, _DUMP, f"{path}|{args.duration}", cache)
            saved[name] = dict(np.load(path))
        diff = differences(saved["this tree"], saved[args.rev])
    n = len(saved["this tree"])
    print(f"against {args.rev} ({label}): {n} arrays, " + ("identical" if not diff else f"{len(diff)} differ"))
    for line in diff:
        print("  " + line)
    sys.exit(1 if diff else 0)


if __name__ == "__main__":
    main()
