"""Monte Carlo grids: a TOML file of axes (every combination is flown) and fixed values, and the flight specs
they expand to (docs/monte-carlo.md).

    [axes]                              # every combination of these lists, for every controller and seed
    w20_kt = [15, 30, 45]               # Von Kármán W20, kt (0 = no turbulence)
    mass_error = [-0.125, 0.0, 0.125]   # autopilot's nominal mass vs the plant's: m_u = (1 + e) m
    autopilot.asmc.lam = [[1, 1, 2, 8, 8, 2], [2, 2, 4, 8, 8, 2]]   # any autopilot config field
    trajectory.omega_rad_s = [0.3, 0.5]                              # any PaperTrajectory field (eq 78)

    [fixed]                             # one value for every flight
    noise_scale = 2.0
    plant.wind.mean_ned_mps = [0.0, 0.0, 0.0]                        # any plant config field

A flight is fully defined by its :class:`FlightSpec` (controller, seed, duration and the values of every key):
:func:`flight_configs` builds its plant and autopilot configurations from the defaults and those values only
(no environment), so the same spec flies the same flight on any worker.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.config import CONTROLLER_NAMES, AutopilotConfig
from autopilot.config import load_config as load_autopilot_config
from autopilot.guidance.trajectory import PaperTrajectory
from sitl_common.config import ConfigError
from sitl_plant.config import KNOT_MPS, PlantConfig
from sitl_plant.config import load_config as load_plant_config

#: Named axes (what a researcher varies most), with what each sets.
SHORTCUTS = {
    "w20_kt": "plant wind: W20 in kt (intensity 'custom'; 0 = intensity 'none')",
    "mass_error": "autopilot vehicle.mass_kg = (1 + e) × plant airframe.mass_kg (paper: −0.125)",
    "inertia_error": "autopilot vehicle.inertia_kgm2 = (1 + e) × plant airframe.inertia_kgm2, every axis",
    "mean_wind_ned_mps": "plant wind.mean_ned_mps (N, E, D), m/s",
    "noise_scale": "plant sensors.noise_scale: every sensor noise mean and sd × this",
}
#: Config fields a shortcut owns: giving both is ambiguous.
_OWNED = {
    "w20_kt": ("plant.wind.w20_kt", "plant.wind.intensity"),
    "mass_error": ("autopilot.vehicle.mass_kg",),
    "inertia_error": ("autopilot.vehicle.inertia_kgm2",),
    "mean_wind_ned_mps": ("plant.wind.mean_ned_mps",),
    "noise_scale": ("plant.sensors.noise_scale",),
}
#: Set by the sweep itself, not by a grid.
_RESERVED = {"plant.sim.seed": "--seeds", "autopilot.controller.name": "--controllers"}
_ROOTS = {"plant": PlantConfig, "autopilot": AutopilotConfig, "trajectory": PaperTrajectory}
SECTIONS = ("axes", "fixed")


@dataclass(frozen=True)
class FlightSpec:
    """Everything that defines one flight; ``params`` are (key, value) pairs in grid order, lists as tuples."""

    controller: str
    seed: int
    duration_s: float
    params: tuple[tuple[str, Any], ...] = ()
    point: str = "default"  # the grid point's label: its axis values

    @property
    def flight_id(self) -> str:
        """Stable 16-hex-digit id of the flight (its identity for --resume)."""
        body = [self.controller, self.seed, float(self.duration_s), sorted((k, _canonical(v)) for k, v in self.params)]
        return hashlib.sha256(json.dumps(body).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Grid:
    """Axes (key → values, file order) and fixed values (key → value)."""

    axes: tuple[tuple[str, tuple], ...] = ()
    fixed: tuple[tuple[str, Any], ...] = ()

    @property
    def points(self) -> list[tuple[str, tuple[tuple[str, Any], ...]]]:
        """(label, params) of every combination of the axes, the fixed values appended."""
        keys = [k for k, _ in self.axes]
        out = []
        for values in itertools.product(*(v for _, v in self.axes)):
            label = ", ".join(f"{k}={format_value(v)}" for k, v in zip(keys, values)) or "default"
            out.append((label, tuple(zip(keys, values)) + self.fixed))
        return out

    def flights(self, controllers: list[str], seeds: list[int], duration_s: float) -> list[FlightSpec]:
        """Every flight: grid point × controller × seed (points outermost, so early results span controllers)."""
        return [FlightSpec(c, s, duration_s, params, label)
                for label, params in self.points for c in controllers for s in seeds]


def format_value(v: Any) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _canonical(v: Any) -> Any:
    """JSON-able value where 15 and 15.0 are the same."""
    if isinstance(v, (tuple, list)):
        return [_canonical(x) for x in v]
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v)
    return v


def _frozen(v: Any) -> Any:
    return tuple(_frozen(x) for x in v) if isinstance(v, list) else v


def _set(tree: dict, dotted: str, value: Any) -> None:
    *head, last = dotted.split(".")
    for k in head:
        tree = tree.setdefault(k, {})
    tree[last] = list(value) if isinstance(value, tuple) else value


def flight_configs(spec: FlightSpec) -> tuple[PlantConfig, AutopilotConfig, PaperTrajectory]:
    """The plant, autopilot and trajectory of one flight (defaults < the spec's values); ConfigError names the key."""
    plant: dict = {"sim": {"seed": spec.seed}}
    autopilot: dict = {"controller": {"name": spec.controller}}
    trajectory: dict = {}
    errors: dict = {}
    for key, value in spec.params:
        root, _, rest = key.partition(".")
        if key == "w20_kt":
            plant.setdefault("wind", {}).update({"intensity": "custom", "w20_kt": value} if value else
                                                {"intensity": "none"})
        elif key == "noise_scale":
            _set(plant, "sensors.noise_scale", value)
        elif key == "mean_wind_ned_mps":
            _set(plant, "wind.mean_ned_mps", value)
        elif root == "plant":
            _set(plant, rest, value)
        elif root == "autopilot":
            _set(autopilot, rest, value)
        elif root == "trajectory":
            trajectory[rest] = value
        elif key in ("mass_error", "inertia_error"):
            errors[key] = value
    plant_cfg = _load("plant", load_plant_config, plant)
    if "mass_error" in errors:
        _set(autopilot, "vehicle.mass_kg", (1.0 + errors["mass_error"]) * plant_cfg.airframe.mass_kg)
    if "inertia_error" in errors:
        _set(autopilot, "vehicle.inertia_kgm2", tuple((1.0 + errors["inertia_error"]) * j
                                                      for j in plant_cfg.airframe.inertia_kgm2))
    autopilot_cfg = _load("autopilot", load_autopilot_config, autopilot)
    return plant_cfg, autopilot_cfg, PaperTrajectory(**trajectory)


def _load(root: str, loader, overrides: dict):
    try:
        return loader(overrides=overrides, environ={})
    except ConfigError as exc:
        raise ConfigError(f"{root}.{exc}") from None


def effective_parameters(plant: PlantConfig, autopilot: AutopilotConfig) -> dict[str, float]:
    """The physical quantities of a flight whatever the grid named: W20 (kt), |mean wind| (m/s), mass and
    inertia errors of the autopilot's model (fractions; inertia: mean over the axes) and the noise scale."""
    ja, jp = autopilot.vehicle.inertia_kgm2, plant.airframe.inertia_kgm2
    return {"w20_kt": plant.wind.w20_mps / KNOT_MPS,
            "mean_wind_mps": math.sqrt(sum(w * w for w in plant.wind.mean_ned_mps)),
            "mass_error": autopilot.vehicle.mass_kg / plant.airframe.mass_kg - 1.0,
            "inertia_error": sum(a / p - 1.0 for a, p in zip(ja, jp)) / 3.0,
            "noise_scale": plant.sensors.noise_scale}


#: The effective parameters of the paper's Section 5 flight (for "the paper's conditions" in reports).
PAPER_CONDITIONS = effective_parameters(PlantConfig(), AutopilotConfig())


# -- loading and validation ------------------------------------------------------------------------------------

def load_grid(path: str | Path | None) -> Grid:
    """Read and check a grid TOML; ConfigError (one line, naming the key) on anything wrong."""
    if path is None:
        return Grid()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"grid file {p}: not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"grid file {p}: {exc}") from None
    return grid_from_dict(data)


def grid_from_dict(data: dict) -> Grid:
    for section in data:
        if section not in SECTIONS:
            raise ConfigError(f"{section}: unknown section; a grid has [axes] (lists to combine) and [fixed] "
                              "(one value for every flight)")
    axes = _flatten(data.get("axes", {}), "axes")
    fixed = _flatten(data.get("fixed", {}), "fixed")
    seen: dict[str, str] = {}
    for section, items in (("axes", axes), ("fixed", fixed)):
        for key, value in items.items():
            where = f"{section}.{key}"
            _check_key(key, where)
            if key in seen:
                raise ConfigError(f"{where}: also given in [{seen[key]}]")
            seen[key] = section
            if section == "axes":
                if not isinstance(value, list) or not value:
                    raise ConfigError(f"{where}: must be a non-empty list of values (got {value!r}); "
                                      "put a single value under [fixed]")
                values = [_frozen(v) for v in value]
                if len(set(map(json.dumps, map(_canonical, values)))) != len(values):
                    raise ConfigError(f"{where}: repeats a value")
                for i, v in enumerate(values):
                    _check_value(key, v, f"{where}[{i}]")
            else:
                _check_value(key, _frozen(value), where)
    for shortcut, owned in _OWNED.items():
        for key in owned:
            if shortcut in seen and key in seen:
                raise ConfigError(f"{seen[key]}.{key}: conflicts with {seen[shortcut]}.{shortcut}, which sets it")
    return Grid(axes=tuple((k, tuple(_frozen(v) for v in vs)) for k, vs in axes.items()),
                fixed=tuple((k, _frozen(v)) for k, v in fixed.items()))


def _flatten(table: Any, where: str) -> dict[str, Any]:
    """Nested TOML tables → dotted keys (``plant.wind.w20_kt``); a leaf is anything but a table."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: must be a table")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update({f"{key}.{k}": v for k, v in _flatten(value, f"{where}.{key}").items()})
        else:
            out[key] = value
    return out


def _check_key(key: str, where: str) -> None:
    if key in SHORTCUTS:
        return
    if key in _RESERVED:
        raise ConfigError(f"{where}: set by the sweep; use {_RESERVED[key]}")
    root, _, rest = key.partition(".")
    if root not in _ROOTS or not rest:
        raise ConfigError(f"{where}: unknown key; use one of {', '.join(SHORTCUTS)} or a field under "
                          "plant., autopilot. or trajectory.")
    cls = _ROOTS[root]
    parts = rest.split(".")
    for i, part in enumerate(parts):
        names = {f.name: f for f in dataclasses.fields(cls)}
        if part not in names:
            raise ConfigError(f"{where}: unknown field {'.'.join(parts[:i + 1])} of the {root} config")
        hint = typing.get_type_hints(cls)[part]
        if i < len(parts) - 1:
            if not dataclasses.is_dataclass(hint):
                raise ConfigError(f"{where}: {'.'.join(parts[:i + 1])} is a value, not a section")
            cls = hint
        elif dataclasses.is_dataclass(hint):
            raise ConfigError(f"{where}: {rest} is a section; name one of its fields")


def _check_value(key: str, value: Any, where: str) -> None:
    """One value on the defaults: the configs build (so its type and range are right)."""
    if key.startswith("trajectory."):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{where}: expected a number (got {value!r})")
        positive = key == "trajectory.omega_rad_s"  # the circle's radius is 1/ω
        if value < 0 or (positive and value == 0):
            raise ConfigError(f"{where}: must be {'> 0' if positive else '>= 0'} (got {value!r})")
        return
    if key in ("mass_error", "inertia_error", "w20_kt", "noise_scale") and (
            isinstance(value, bool) or not isinstance(value, (int, float))):
        raise ConfigError(f"{where}: expected a number (got {value!r})")
    if key in ("mass_error", "inertia_error") and not value > -1.0:
        raise ConfigError(f"{where}: must be > -1, a fraction of the plant's value (got {value!r})")
    if key == "w20_kt" and not value >= 0.0:
        raise ConfigError(f"{where}: must be >= 0 kt (got {value!r})")
    try:
        flight_configs(FlightSpec(CONTROLLER_NAMES[0], 0, 1.0, ((key, value),)))
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(f"{where}: {msg.removeprefix(key + ': ')}") from None


__all__ = ["FlightSpec", "Grid", "SHORTCUTS", "PAPER_CONDITIONS", "load_grid", "grid_from_dict", "flight_configs",
           "effective_parameters", "format_value"]
