"""What a sweep's rows say: results tables (Parquet, CSV), summary.md and the envelope figures (docs/monte-carlo.md).

Pure functions of the rows (one dict per flight, as :mod:`gcs_tools.sweep_engine` makes them) and files.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gcs_tools.metrics import AXES, PAPER_TABLE1
from gcs_tools.sweep_grid import PAPER_CONDITIONS

PERCENTILES = (5, 50, 95)
#: The figures :func:`write_figures` may write (each only when the sweep has what it shows).
FIGURES = ("envelope_rmse_vs_w20.png", "success_map.png", "rmse_boxplots.png")


# -- tables --------------------------------------------------------------------------------------------------------

def columns(rows: list[dict]) -> dict[str, list]:
    """Column name → values (union of the rows' keys in first-seen order; None where a row lacks one)."""
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    return {n: [row.get(n) for row in rows] for n in names}


def write_tables(rows: list[dict], out: Path) -> tuple[Path, Path]:
    """``results.parquet`` and ``results.csv`` in ``out`` (one row per flight)."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    arrays = {}
    for name, values in columns(rows).items():
        try:
            arrays[name] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types across old and new rows: keep them as text
            arrays[name] = pa.array([None if v is None else str(v) for v in values])
    table = pa.table(arrays)
    parquet, csv = out / "results.parquet", out / "results.csv"
    pq.write_table(table, parquet)
    pa_csv.write_csv(table, csv)
    return parquet, csv


def read_table(path: Path) -> list[dict]:
    """Rows of a results.parquet."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


# -- statistics ------------------------------------------------------------------------------------------------------

def _array(rows: list[dict], name: str) -> np.ndarray:
    return np.array([math.nan if r.get(name) is None else r[name] for r in rows], dtype=float)


def group(rows: list[dict], *keys: str) -> dict[tuple, list[dict]]:
    """Rows by the values of ``keys``, in first-seen order."""
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return out


def flew(rows: list[dict]) -> list[dict]:
    """The flights that flew to the end (no error row): crashed and diverged ones included."""
    return [r for r in rows if not r.get("error")]


def stats(values: np.ndarray) -> dict[str, float]:
    v = values[np.isfinite(values)]
    if not len(v):
        return {"n": 0, "mean": math.nan, "sd": math.nan, **{f"p{p}": math.nan for p in PERCENTILES}}
    pct = np.percentile(v, PERCENTILES)
    return {"n": len(v), "mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
            **{f"p{p}": float(x) for p, x in zip(PERCENTILES, pct)}}


def _fmt(x: float, digits: int = 4) -> str:
    """``digits`` significant digits, but every digit before the point (1707, not 1.71e+03)."""
    if not math.isfinite(x):
        return "–"
    before_point = int(math.floor(math.log10(abs(x)))) + 1 if x else 1
    return f"{x:.{max(digits, before_point)}g}"


def _cell(s: dict) -> str:
    if not s["n"]:
        return "–"
    return f"{_fmt(s['mean'])} ± {_fmt(s['sd'], 2)} ({_fmt(s['p5'], 3)} / {_fmt(s['p50'], 3)} / {_fmt(s['p95'], 3)})"


def at_paper_conditions(rows: list[dict]) -> list[dict]:
    """Rows flown at the paper's Section 5 conditions (W20 45 kt, mass error −12.5 %, its wind and noise)."""
    return [r for r in rows if all(r.get(k) is not None and math.isclose(r[k], v, rel_tol=1e-9, abs_tol=1e-12)
                                   for k, v in PAPER_CONDITIONS.items())]


def summary_markdown(rows: list[dict], title: str = "Sweep summary") -> str:
    """summary.md: counts, then per controller and grid point mean ± sd (p5 / p50 / p95) of the metrics."""
    failed = [r for r in rows if not r.get("ok")]
    errors = [r for r in rows if r.get("error")]
    lines = [f"# {title}", "",
             f"{len(rows)} flights; {len(rows) - len(failed)} held (no crash, no divergence, no error), "
             f"{sum(bool(r.get('crashed')) for r in rows)} crashed, {sum(bool(r.get('diverged')) for r in rows)} "
             f"diverged, {len(errors)} errors.", "",
             "Cells: mean ± sd (p5 / p50 / p95) over the flights that flew to the end (crashed and diverged "
             "included); *held* = share of the point's flights with no crash, divergence or error. Position "
             "RMSE in m, ‖T‖ in N, ‖τ‖ in N·m (2-norms over the samples, Table 1), tilt in degrees.", ""]
    header = ("| controller | grid point | flights | held | RMSE x | RMSE y | RMSE z | disturbance RMSE (mean x, y, z) "
              "| ‖T‖ | ‖τ‖ | max tilt |")
    lines += [header, "|" + " --- |" * (header.count("|") - 1)]
    by_controller = sorted(group(rows, "controller", "point").items(),
                           key=lambda kv: list(dict.fromkeys(r["controller"] for r in rows)).index(kv[0][0]))
    for (controller, point), group_rows in by_controller:
        done = flew(group_rows)
        held = sum(bool(r.get("ok")) for r in group_rows) / len(group_rows)
        dist = np.nanmean([_array(done, f"disturbance_rmse_{a}") for a in AXES], axis=0) if done else np.array([])
        cells = [_cell(stats(_array(done, f"position_rmse_{a}"))) for a in AXES]
        cells += [_cell(stats(dist)), _cell(stats(_array(done, "thrust_norm"))),
                  _cell(stats(_array(done, "torque_norm"))), _cell(stats(_array(done, "max_tilt_deg")))]
        lines.append(f"| {controller} | {point} | {len(group_rows)} | {held:.0%} | " + " | ".join(cells) + " |")
    lines += ["", "Paper, Table 1 (one flight at W20 = 45 kt, mass error −12.5 %): position RMSE x / y / z [m], "
              "‖T‖, ‖τ‖:", ""]
    for controller, t in PAPER_TABLE1.items():
        (x, y, z), (thrust, torque) = t["position_rmse"], t["control_norms"]
        lines.append(f"- {controller}: {x} / {y} / {z}; ‖T‖ = {thrust}, ‖τ‖ = {torque}")
    if errors:
        lines += ["", "## Errors", "", "| flights | error |", "| --- | --- |"]
        counts: dict[str, int] = {}
        for r in errors:
            counts[r["error"]] = counts.get(r["error"], 0) + 1
        for msg, n in sorted(counts.items(), key=lambda kv: -kv[1])[:20]:
            lines.append(f"| {n} | {msg.replace('|', '/')} |")
    return "\n".join(lines) + "\n"


# -- figures ---------------------------------------------------------------------------------------------------------

def _distinct(rows: list[dict], name: str) -> list[float]:
    return sorted({round(r[name], 9) for r in rows if r.get(name) is not None and math.isfinite(r[name])})


def _pooled_note(rows: list[dict], shown: tuple[str, ...]) -> str:
    """Which other varied quantities a figure pools over (empty when none)."""
    varied = [k for k in PAPER_CONDITIONS if k not in shown and len(_distinct(rows, k)) > 1]
    return f"; pooled over {', '.join(varied)}" if varied else ""


def _duration_note(rows: list[dict]) -> str:
    durations = sorted({r["duration_s"] for r in rows})
    return " of " + ", ".join(f"{d:g}" for d in durations) + " s" if durations else ""


def write_figures(rows: list[dict], out: Path) -> list[Path]:
    """The envelope figures that the sweep's axes allow (see :data:`FIGURES`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    colors = {c: f"C{i}" for i, c in enumerate(controllers)}
    done = flew(rows)
    paths = []

    w20s = _distinct(done, "w20_kt")
    if len(w20s) > 1:
        # one row of panels per mass error when it takes a few values (its effect would blur the bands), else pooled
        masses = _distinct(done, "mass_error")
        panel_rows = [(f"mass error {100 * m:+.1f} %", [r for r in done if round(r["mass_error"], 9) == m])
                      for m in masses] if 1 < len(masses) <= 4 else [("", done)]
        shown = ("w20_kt", "mass_error") if panel_rows[0][0] else ("w20_kt",)
        fig, grid = plt.subplots(len(panel_rows), 3, figsize=(13, 0.6 + 3.4 * len(panel_rows)), sharex=True,
                                 sharey="col", squeeze=False)
        for axes, (row_label, subset) in zip(grid, panel_rows):
            for ax, a in zip(axes, AXES):
                for c in controllers:
                    by_w = [_array([r for r in subset if r["controller"] == c and round(r["w20_kt"], 9) == w],
                                   f"position_rmse_{a}") for w in w20s]
                    pct = np.array([np.nanpercentile(v, (10, 25, 50, 75, 90)) if np.isfinite(v).any()
                                    else [math.nan] * 5 for v in by_w])
                    ax.fill_between(w20s, pct[:, 0], pct[:, 4], color=colors[c], alpha=0.15, lw=0)
                    ax.fill_between(w20s, pct[:, 1], pct[:, 3], color=colors[c], alpha=0.3, lw=0)
                    ax.plot(w20s, pct[:, 2], "o-", color=colors[c], label=c)
                ax.set_title(f"{a} axis" + (f", {row_label}" if row_label else ""), fontsize=10)
                ax.set_xticks(w20s)
                ax.grid(True, alpha=0.4)
            axes[0].set_ylabel("position RMSE [m]")
        for ax in grid[-1]:
            ax.set_xlabel("W20 [kt]")
        grid[0][0].legend(title="median; bands 25–75 %, 10–90 %", fontsize=8, title_fontsize=8)
        fig.suptitle(f"Position RMSE vs turbulence W20 ({len(done)} flights{_duration_note(done)}"
                     f"{_pooled_note(done, shown)})")
        paths.append(_save(fig, out / FIGURES[0], plt))

    masses, winds = _distinct(rows, "mass_error"), _distinct(rows, "w20_kt")
    if len(masses) > 1 or len(winds) > 1:
        fig, axes = plt.subplots(1, len(controllers), figsize=(4.0 * len(controllers) + 1.5, 4.0), squeeze=False,
                                 layout="constrained")
        for ax, c in zip(axes[0], controllers):
            share = np.full((len(winds), len(masses)), math.nan)
            count = np.zeros_like(share, dtype=int)
            for (w, m), g in group([r for r in rows if r["controller"] == c and r.get("w20_kt") is not None
                                    and r.get("mass_error") is not None], "w20_kt", "mass_error").items():
                i, j = winds.index(round(w, 9)), masses.index(round(m, 9))
                share[i, j] = 100.0 * sum(bool(r["ok"]) for r in g) / len(g)
                count[i, j] = len(g)
            im = ax.imshow(share, origin="lower", cmap="RdYlGn", vmin=0, vmax=100, aspect="auto")
            for i in range(len(winds)):
                for j in range(len(masses)):
                    if count[i, j]:
                        ax.text(j, i, f"{share[i, j]:.0f} %\nn={count[i, j]}", ha="center", va="center", fontsize=8)
            ax.set_xticks(range(len(masses)), [f"{100 * m:+.1f}" for m in masses])
            ax.set_yticks(range(len(winds)), [f"{w:g}" for w in winds])
            ax.set_xlabel("mass error of the autopilot's model [%]")
            ax.set_title(c)
        axes[0][0].set_ylabel("W20 [kt]")
        fig.colorbar(im, ax=axes[0].tolist(), label="flights held [%]\n(no crash, divergence or error)", shrink=0.9)
        fig.suptitle(f"Flights held per mass error and W20 ({len(rows)} flights{_duration_note(rows)}"
                     f"{_pooled_note(rows, ('w20_kt', 'mass_error'))})")
        paths.append(_save(fig, out / FIGURES[1], plt, tight=False))

    paper = at_paper_conditions(done)
    box_rows, where = (paper, "at the paper's conditions (W20 45 kt, mass error −12.5 %)") if paper else \
        (done, "all flights, not at the paper's conditions")
    if box_rows:
        fig, axes = plt.subplots(1, 3, figsize=(13, 4.4))
        for ax, (i, a) in zip(axes, enumerate(AXES)):
            data = [_array([r for r in box_rows if r["controller"] == c], f"position_rmse_{a}") for c in controllers]
            data = [d[np.isfinite(d)] for d in data]
            ax.boxplot(data, showfliers=True, medianprops={"color": "black"})
            ax.set_xticks(range(1, len(controllers) + 1), controllers, fontsize=8)
            for k, c in enumerate(controllers, start=1):
                if c in PAPER_TABLE1:
                    ax.plot([k - 0.35, k + 0.35], [PAPER_TABLE1[c]["position_rmse"][i]] * 2, "--", color="crimson",
                            lw=1.5, label="paper, Table 1 (one 60 s flight)" if k == 1 else None)
                    ax.plot(k + 0.35, PAPER_TABLE1[c]["position_rmse"][i], "<", color="crimson", ms=7)
            ax.set_title(f"position RMSE, {a} axis")
            ax.grid(True, axis="y", alpha=0.4)
        axes[0].set_ylabel("RMSE [m]")
        axes[0].legend(fontsize=8)
        fig.suptitle(f"Position RMSE per controller, {where}: {len(box_rows)} flights{_duration_note(box_rows)}")
        paths.append(_save(fig, out / FIGURES[2], plt))
    return paths


def _save(fig, path: Path, plt, tight: bool = True) -> Path:
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = ["columns", "write_tables", "read_table", "summary_markdown", "write_figures", "group", "stats", "flew",
           "at_paper_conditions", "FIGURES"]
