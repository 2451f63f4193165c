"""`sitl tune` — tune a controller's gains for mean position RMSE over seeds, through the sweep engine on Dask;
writes the best gains as an autopilot TOML, the history and a before/after Table 1 on held-out seeds
(docs/monte-carlo.md, "Tuning")."""

from __future__ import annotations

import csv
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autopilot.config import CONTROLLER_NAMES, AutopilotConfig
from autopilot.config import load_config as load_autopilot_config
from gcs_tools.metrics import AXES, PAPER_TABLE1
from gcs_tools.sweep import check_duration
from gcs_tools.sweep_engine import SweepRunner
from gcs_tools.sweep_grid import FlightSpec, load_grid
from gcs_tools.sweep_report import flew, stats, write_tables
from sitl_common.config import ConfigError

METHODS = ("de", "cma")
#: A flight that crashed, diverged or failed counts as this position RMSE (m) in the objective.
PENALTY_RMSE_M = 10.0
#: Held-out seeds start here (tuning uses 0..K-1).
HOLDOUT_FIRST_SEED = 1000
_XY, _Z, _XYZ, _RP, _ATT = (0, 1), (2,), (0, 1, 2), (3, 4), (3, 4, 5)
_BANDWIDTH_FXTESO = (("kappa1", 1), ("kappa2", 2), ("kappa3", 3), ("eps1", 1), ("eps2", 2), ("eps3", 3))
_BANDWIDTH_NESO = (("q1", 1), ("q2", 2), ("q3", 3))


@dataclass(frozen=True)
class GainGroup:
    """One search variable: a factor f on the paper's gains; each ``(field, power)`` of ``section`` is multiplied
    by f**power on ``channels`` (power 1, 2, 3 for an observer's gains scales its bandwidth by f)."""

    name: str  # its column in history.csv (docs/monte-carlo.md lists each with its equation)
    section: str
    fields: tuple[tuple[str, int], ...]
    channels: tuple[int, ...]
    low: float
    high: float

    def apply(self, config: AutopilotConfig, factor: float, tree: dict) -> None:
        """Write this group's scaled gains into ``tree`` ({section: {field: 6-list}}), starting from ``config``."""
        for name, power in self.fields:
            values = tree.setdefault(self.section, {}).setdefault(name, list(getattr(getattr(config, self.section),
                                                                                      name)))
            for c in self.channels:
                values[c] *= factor ** power


#: The tuned gains per controller, each a factor on the paper's value, log-uniform within [low, high].
_SURFACES = (GainGroup("lam_xy", "asmc", (("lam", 1),), _XY, 0.25, 4.0),  # λ of every sliding surface
             GainGroup("lam_z", "asmc", (("lam", 1),), _Z, 0.25, 4.0),
             GainGroup("lam_rp", "asmc", (("lam", 1),), _RP, 0.25, 4.0))
GAIN_GROUPS = {
    "asmc": _SURFACES + (
        GainGroup("k2_xy", "asmc", (("k2", 1),), _XY, 0.25, 4.0),
        GainGroup("k2_z", "asmc", (("k2", 1),), _Z, 0.25, 4.0),
        GainGroup("k2_rp", "asmc", (("k2", 1),), _RP, 0.25, 4.0),
        GainGroup("k_rate_xyz", "asmc", (("k_rate", 1),), _XYZ, 0.25, 4.0),
    ),
    "fxteso": (
        GainGroup("fxteso_bandwidth_xyz", "fxteso", _BANDWIDTH_FXTESO, _XYZ, 0.5, 2.0),
        GainGroup("fxteso_bandwidth_att", "fxteso", _BANDWIDTH_FXTESO, _ATT, 0.5, 2.0),
    ),
    "neso": _SURFACES + (
        GainGroup("zeta3_xy", "neso", (("zeta3", 1),), _XY, 0.25, 4.0),
        GainGroup("zeta3_z", "neso", (("zeta3", 1),), _Z, 0.25, 4.0),
        GainGroup("neso_bandwidth_xyz", "neso", _BANDWIDTH_NESO, _XYZ, 0.5, 2.0),
    ),
}
CONTROLLER_GROUPS = {"fxteso-asmc": GAIN_GROUPS["asmc"] + GAIN_GROUPS["fxteso"],
                     "asmc-nodc": GAIN_GROUPS["asmc"],
                     "neso-asmc": GAIN_GROUPS["neso"]}


class SearchSpace:
    """Unit cube ↔ gain factors (log-uniform) ↔ autopilot config overrides."""

    def __init__(self, controller: str, base: AutopilotConfig | None = None):
        self.controller, self.groups = controller, CONTROLLER_GROUPS[controller]
        self.base = base or AutopilotConfig()
        self.dim = len(self.groups)

    def factors(self, u) -> np.ndarray:
        lo, hi = np.array([g.low for g in self.groups]), np.array([g.high for g in self.groups])
        return lo * (hi / lo) ** np.clip(np.asarray(u, dtype=float), 0.0, 1.0)

    @property
    def paper_point(self) -> np.ndarray:
        """The unit-cube point of the paper's gains (every factor 1)."""
        return np.array([math.log(1.0 / g.low) / math.log(g.high / g.low) for g in self.groups])

    def gains(self, u) -> dict[str, dict[str, list[float]]]:
        """{section: {field: 6 gains}} of the point (rounded to 6 significant digits, as the TOML keeps them)."""
        tree: dict = {}
        for group, f in zip(self.groups, self.factors(u)):
            group.apply(self.base, float(f), tree)
        return {s: {k: [float(f"{x:.6g}") for x in v] for k, v in fields.items()} for s, fields in tree.items()}

    def params(self, u) -> tuple[tuple[str, tuple], ...]:
        return tuple((f"autopilot.{s}.{k}", tuple(v)) for s, fields in self.gains(u).items() for k, v in fields.items())


def flight_objective(row: dict) -> float:
    """Mean of the three axes' position RMSE (m); a crashed, diverged or failed flight counts PENALTY_RMSE_M."""
    if not row.get("ok"):
        return PENALTY_RMSE_M
    return sum(row[f"position_rmse_{a}"] for a in AXES) / 3.0


class Evaluator:
    """Flies candidate gain sets over the tuning seeds (all candidates of a generation at once) and logs each."""

    def __init__(self, runner: SweepRunner, space: SearchSpace, seeds: list[int], duration_s: float,
                 fixed: tuple = (), budget: int = 0):
        self.runner, self.space, self.seeds, self.duration_s, self.fixed = runner, space, seeds, duration_s, fixed
        self.budget = budget
        self.history: list[dict] = []
        self.best: tuple[float, np.ndarray] = (math.inf, space.paper_point)
        self.generation = 0

    def specs(self, u, seeds: list[int], label: str) -> list[FlightSpec]:
        params = self.fixed + self.space.params(u)
        return [FlightSpec(self.space.controller, s, self.duration_s, params, label) for s in seeds]

    def __call__(self, population) -> list[float]:
        requested = [np.asarray(u, dtype=float) for u in population]
        population = requested[:max(self.budget - len(self.history), 0)]  # never past the budget
        specs = {i: self.specs(u, self.seeds, f"evaluation {len(self.history) + i}") for i, u in enumerate(population)}
        owner = {s.flight_id: i for i, group in specs.items() for s in group}
        rows: dict[int, list[dict]] = {i: [] for i in specs}
        t0 = time.perf_counter()
        for row in self.runner.fly([s for group in specs.values() for s in group]):
            rows[owner[row["flight_id"]]].append(row)
        wall = time.perf_counter() - t0
        out = []
        for i, u in enumerate(population):
            objective = float(np.mean([flight_objective(r) for r in rows[i]]))
            if objective < self.best[0]:
                self.best = (objective, u.copy())
            out.append(objective)
            entry = {"evaluation": len(self.history), "generation": self.generation, "objective_m": objective,
                     "best_m": self.best[0], "failed": sum(not r["ok"] for r in rows[i])}
            entry.update({f"rmse_{a}_m": float(np.nanmean([r[f"position_rmse_{a}"] for r in rows[i]])) for a in AXES})
            entry.update(thrust_norm=float(np.nanmean([r["thrust_norm"] for r in rows[i]])),
                         torque_norm=float(np.nanmean([r["torque_norm"] for r in rows[i]])))
            entry.update({g.name: float(f) for g, f in zip(self.space.groups, self.space.factors(u))})
            self.history.append(entry)
        print(f"generation {self.generation}: {len(population)} evaluations in {wall:.1f} s; best {self.best[0]:.4f} m"
              f" (paper gains {self.history[0]['objective_m']:.4f} m)", flush=True)
        self.generation += 1
        return out + [math.inf] * (len(requested) - len(out))


def optimise(method: str, evaluate: Evaluator, space: SearchSpace, budget: int, seed: int) -> None:
    """Spend at most ``budget`` evaluations; the paper's gains are the first candidate."""
    if method == "de":
        from scipy.optimize import differential_evolution
        from scipy.stats import qmc

        members = min(budget, max(5, space.dim + 1))
        init = np.vstack([space.paper_point, qmc.LatinHypercube(d=space.dim, rng=seed).random(members - 1)])
        differential_evolution(lambda u: math.inf, [(0.0, 1.0)] * space.dim, init=init,
                               maxiter=budget // members - 1, polish=False, rng=seed, updating="deferred",
                               workers=lambda _f, population: evaluate(list(population)), tol=0.0)
    else:
        import cma

        evaluate([space.paper_point])
        popsize = max(2, min(budget - 1, 4 + int(3 * math.log(space.dim))))
        es = cma.CMAEvolutionStrategy(space.paper_point, 0.2, {"bounds": [0.0, 1.0], "popsize": popsize,
                                                                "seed": seed + 1, "verbose": -9})
        while len(evaluate.history) + popsize <= budget:
            population = es.ask()
            es.tell(population, evaluate(population))


# -- outputs ---------------------------------------------------------------------------------------------------------

def tuned_toml(space: SearchSpace, u, comment: str) -> str:
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += ["", "[controller]", f'name = "{space.controller}"']
    for section, fields in space.gains(u).items():
        lines += ["", f"[{section}]"]
        lines += [f"{name} = [{', '.join(f'{x:.6g}' for x in values)}]" for name, values in fields.items()]
    return "\n".join(lines) + "\n"


def write_history(history: list[dict], path: Path) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)


def table1_markdown(controller: str, before: list[dict], after: list[dict], seeds: list[int], duration_s: float) -> str:
    """Before/after Table 1 (mean ± sd over the held-out seeds) beside the paper's values."""
    def cell(rows, name):
        s = stats(np.array([r[name] for r in flew(rows)], dtype=float))
        return f"{s['mean']:.4g} ± {s['sd']:.2g}" if s["n"] else "–"

    paper = PAPER_TABLE1.get(controller)
    failed = f"paper gains {sum(not r['ok'] for r in before)}, tuned {sum(not r['ok'] for r in after)}"
    lines = [f"# {controller}: paper gains vs tuned gains on held-out seeds", "",
             f"Seeds {seeds[0]}…{seeds[-1]} ({len(seeds)} flights each, {duration_s:g} s; not used for tuning). "
             f"Failed flights: {failed}.", "",
             "| quantity | paper gains | tuned gains | change | paper, Table 1 |", "| --- | --- | --- | --- | --- |"]
    for i, a in enumerate(AXES):
        for metric, unit in (("rmse", "m"), ("iae", "m·s"), ("itae", "m·s²")):
            name = f"position_{metric}_{a}"
            ref = f"{paper['position_rmse'][i]}" if paper and metric == "rmse" else ""
            lines.append(f"| position {metric.upper()} {a} [{unit}] | {cell(before, name)} | {cell(after, name)} | "
                         f"{_change(before, after, name)} | {ref} |")
    for name, label, k in (("thrust_norm", "‖T‖ [N]", 0), ("torque_norm", "‖τ‖ [N·m]", 1)):
        ref = f"{paper['control_norms'][k]}" if paper else ""
        lines.append(f"| {label} | {cell(before, name)} | {cell(after, name)} | {_change(before, after, name)} "
                     f"| {ref} |")
    return "\n".join(lines) + "\n"


def _change(before: list[dict], after: list[dict], name: str) -> str:
    b = np.nanmean([r[name] for r in flew(before)]) if flew(before) else math.nan
    a = np.nanmean([r[name] for r in flew(after)]) if flew(after) else math.nan
    return f"{100 * (a / b - 1):+.1f} %" if math.isfinite(a) and math.isfinite(b) and b else "–"


# -- the command ----------------------------------------------------------------------------------------------------

def register(sub) -> None:
    p = sub.add_parser("tune", help="tune a controller's gains for mean position RMSE over seeds (on Dask)",
                       description=__doc__)
    p.add_argument("--controller", default="fxteso-asmc", choices=CONTROLLER_NAMES, help="the controller to tune (default fxteso-asmc)")
    p.add_argument("--seeds", type=int, default=20, metavar="K", help="tuning seeds 0..K-1 (default 20)")
    p.add_argument("--holdout-seeds", type=int, default=None, metavar="H",
                   help=f"held-out seeds {HOLDOUT_FIRST_SEED}..{HOLDOUT_FIRST_SEED}+H-1 for the before/after table "
                        "(default: as many as --seeds)")
    p.add_argument("--out", default="runs/tune", metavar="DIR", help="output folder (default runs/tune)")
    p.add_argument("--budget", type=int, default=200, metavar="N",
                   help="candidate gain sets to fly, each over every tuning seed (default 200)")
    p.add_argument("--method", choices=METHODS, default="de",
                   help="de: scipy differential evolution; cma: CMA-ES (the cma package)")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="simulated seconds (default 60)")
    p.add_argument("--grid", metavar="FILE.toml", help="conditions to tune in: a grid with [fixed] values only")
    p.add_argument("--seed", type=int, default=0, help="the optimiser's random seed (default 0)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786", help="an existing Dask scheduler")
    p.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: one per core)")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.seeds < 1:
        raise ConfigError(f"--seeds: must be >= 1 (got {args.seeds})")
    holdout_n = args.seeds if args.holdout_seeds is None else args.holdout_seeds
    if holdout_n < 1:
        raise ConfigError(f"--holdout-seeds: must be >= 1 (got {holdout_n})")
    if args.budget < 5:
        raise ConfigError(f"--budget: must be >= 5 candidate gain sets (got {args.budget})")
    check_duration(args.duration)
    grid = load_grid(args.grid)
    if grid.axes:
        raise ConfigError(f"--grid: {grid.axes[0][0]}: sitl tune flies one condition; put its values under [fixed]")
    tuned_keys = {f"autopilot.{g.section}.{f}" for g in CONTROLLER_GROUPS[args.controller] for f, _ in g.fields}
    for key, _ in grid.fixed:
        if key in tuned_keys:
            raise ConfigError(f"fixed.{key}: is tuned; leave it out of the grid")
    space = SearchSpace(args.controller)
    seeds = list(range(args.seeds))
    holdout = list(range(HOLDOUT_FIRST_SEED, HOLDOUT_FIRST_SEED + holdout_n))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with SweepRunner(args.scheduler, args.workers) as runner:
        print(f"tuning {args.controller}: {space.dim} gain factors, {args.method}, budget {args.budget} × "
              f"{len(seeds)} seeds × {args.duration:g} s on {runner.n_workers} workers", flush=True)
        evaluate = Evaluator(runner, space, seeds, args.duration, grid.fixed, args.budget)
        optimise(args.method, evaluate, space, args.budget, args.seed)
        best_objective, best_u = evaluate.best
        toml_path = out / "tuned.toml"
        toml_path.write_text(tuned_toml(space, best_u, (
            f"sitl tune --controller {args.controller} --method {args.method} --budget {args.budget}: "
            f"mean position RMSE over seeds 0..{len(seeds) - 1} ({args.duration:g} s)\n"
            f"{best_objective:.5f} m (paper gains: {evaluate.history[0]['objective_m']:.5f} m). "
            f"Fly it with: autopilot --config {toml_path.name}\n"
            "Factors on the paper's gains: " + ", ".join(f"{g.name} {f:.4g}" for g, f in
                                                      zip(space.groups, space.factors(best_u))))))
        tuned = load_autopilot_config(toml_path, environ={})  # what the autopilot will load
        tuned_params = tuple((f"autopilot.{s}.{k}", tuple(getattr(getattr(tuned, s), k)))
                             for s, fields in space.gains(best_u).items() for k in fields)
        paper_specs = evaluate.specs(space.paper_point, holdout, "paper gains")
        tuned_specs = [FlightSpec(args.controller, s, args.duration, grid.fixed + tuned_params, "tuned gains")
                       for s in holdout]
        by_id = {r["flight_id"]: r for r in runner.fly(paper_specs + tuned_specs)}
    before, after = [by_id[s.flight_id] for s in paper_specs], [by_id[s.flight_id] for s in tuned_specs]
    write_history(evaluate.history, out / "history.csv")
    (out / "holdout").mkdir(exist_ok=True)
    write_tables(before + after, out / "holdout")
    table = table1_markdown(args.controller, before, after, holdout, args.duration)
    (out / "table1.md").write_text(table)
    print(table)
    print(f"{len(evaluate.history)} evaluations in {time.perf_counter() - t0:.0f} s; wrote {toml_path}, "
          f"{out / 'history.csv'}, {out / 'table1.md'}, {out / 'holdout' / 'results.parquet'}")
    return 0


if __name__ == "__main__":
    from gcs_tools.cli import main

    sys.exit(main(["tune", *sys.argv[1:]]))
