"""`sitl wind`: write Von Kármán turbulence deviations at fixed altitude and airspeed to CSV.

    sitl wind --intensity severe --altitude 5 --airspeed 15 --duration 600 --rate 100 --seed 0 --out wind.csv

The CSV has the header ``t,u,v,w`` (s, m/s; mean wind not included; u → north, v → east, w → down as in
eq 23). A short table compares each component's σ (eqs 29-30, and what the rational filters of eqs 24-26
produce) with the standard deviation measured on the record.

The turbulence is the plant's: its ``wind`` section and ``sim.seed`` come from ``--config`` and the
``SITL_PLANT_WIND__*`` / ``SITL_PLANT_SIM__SEED`` environment, which these flags override. Below
``wind.min_altitude_m`` (10 ft = 3.048 m, the floor of MIL-HDBK-1797's low-altitude model) the scales of the
floor are used, with a warning; ``--min-altitude`` moves the floor.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from gcs_tools.configs import plant_config
from sitl_common.config import ConfigError, from_dict
from sitl_plant.config import KNOT_MPS, W20_PRESETS_KT, WindParams
from sitl_plant.wind import VonKarmanTurbulence


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `sitl wind` (values are checked in :func:`run`, so errors are one line naming the field)."""
    presets = ", ".join(f"{k} {v:g} kt" for k, v in W20_PRESETS_KT.items())
    parser.add_argument("--intensity", default=None, metavar="{light,moderate,severe}",
                        help=f"turbulence intensity, W20 = {presets} (default: the plant's wind.intensity, severe)")
    parser.add_argument("--w20", default=None, metavar="KT", help="custom W20 wind speed at 20 ft, knots")
    parser.add_argument("--altitude", default="5", metavar="M", help="altitude above ground, m (default 5)")
    parser.add_argument("--min-altitude", default=None, metavar="M",
                        help="altitude floor of the scales, m (default: wind.min_altitude_m, 3.048 = 10 ft)")
    parser.add_argument("--airspeed", default="15", metavar="MPS", help="airspeed V of eq 31, m/s (default 15)")
    parser.add_argument("--duration", default="600", metavar="S", help="record length, s (default 600)")
    parser.add_argument("--rate", default="100", metavar="HZ", help="sample rate, Hz (default 100)")
    parser.add_argument("--seed", default=None, metavar="N", help="random seed (default: the plant's sim.seed, 0)")
    parser.add_argument("--altitude-units", default=None, metavar="{paper,handbook}",
                        help="paper: metres into eqs 27-30 (default); handbook: feet, as MIL-HDBK-1797")
    parser.add_argument("--config", default=None, metavar="FILE",
                        help="plant TOML configuration (its wind section and sim.seed)")
    parser.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write")


def register(subparsers) -> None:
    parser = subparsers.add_parser("wind", help="write Von Kármán turbulence at fixed altitude/airspeed to CSV",
                                   description=__doc__.splitlines()[0])
    add_arguments(parser)
    parser.set_defaults(func=run)


def _number(name: str, text: str, *, minimum: float, strict: bool) -> float:
    """Parse option ``--name`` as a finite float > minimum (strict) or >= minimum; ConfigError otherwise."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a number (got {text!r})") from None
    ok = math.isfinite(value) and (value > minimum if strict else value >= minimum)
    if not ok:
        raise ConfigError(f"{name}: must be {'>' if strict else '>='} {minimum:g} (got {text})")
    return value


def wind_params(intensity: str | None, w20_kt: str | None, altitude_units: str | None,
                min_altitude_m: str | None = None, config: str | None = None) -> WindParams:
    """WindParams from the CLI options over the plant's configuration (file < environment < flags);
    ``--w20`` implies the custom intensity."""
    data: dict = {}
    if altitude_units is not None:
        data["altitude_units"] = altitude_units
    if min_altitude_m is not None:
        data["min_altitude_m"] = _number("min-altitude", min_altitude_m, minimum=0.0, strict=True)
    if w20_kt is not None:
        if intensity not in (None, "custom"):
            raise ConfigError(f"intensity: --w20 sets a custom W20; drop --intensity (got {intensity!r})")
        data.update(intensity="custom", w20_kt=_number("w20", w20_kt, minimum=0.0, strict=True))
    elif intensity is not None:
        data["intensity"] = intensity
    from_dict(WindParams, data)  # the flags alone first: their errors name the option
    return plant_config(config, overrides={"wind": data}).wind


def run(args: argparse.Namespace) -> int:
    params = wind_params(args.intensity, args.w20, args.altitude_units, args.min_altitude, args.config)
    altitude = _number("altitude", args.altitude, minimum=0.0, strict=False)
    airspeed = _number("airspeed", args.airspeed, minimum=0.0, strict=False)
    duration = _number("duration", args.duration, minimum=0.0, strict=True)
    rate = _number("rate", args.rate, minimum=0.0, strict=True)
    if args.seed is None:
        seed = plant_config(args.config).sim.seed
    else:
        try:
            seed = int(args.seed)
        except ValueError:
            raise ConfigError(f"seed: expected an integer (got {args.seed!r})") from None
    if seed < 0:
        raise ConfigError(f"seed: must be >= 0 (got {seed})")
    n = int(round(duration * rate))
    if n < 2:
        raise ConfigError(f"duration: gives {n} sample(s) at {rate:g} Hz; need at least 2 (got {args.duration})")
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"out: cannot create {str(out.parent)!r}: {exc.strerror or exc}") from None

    dt = 1.0 / rate
    turbulence = VonKarmanTurbulence(params, np.random.default_rng(seed), dt)
    record = turbulence.record(n, altitude, airspeed)
    t = dt * np.arange(1, n + 1)
    try:
        np.savetxt(out, np.column_stack([t, record]), fmt="%.6f", delimiter=",", header="t,u,v,w", comments="")
    except OSError as exc:
        raise ConfigError(f"out: cannot write {str(out)!r}: {exc.strerror or exc}") from None

    if altitude < params.min_altitude_m:
        print(f"sitl wind: warning: altitude {altitude:g} m is below the model's floor wind.min_altitude_m = "
              f"{params.min_altitude_m:g} m (10 ft, MIL-HDBK-1797 low altitude); the scales of "
              f"{params.min_altitude_m:g} m are used (--min-altitude M moves the floor)", file=sys.stderr)
    if airspeed < params.min_airspeed_mps:
        print(f"sitl wind: warning: airspeed {airspeed:g} m/s is below wind.min_airspeed_mps = "
              f"{params.min_airspeed_mps:g} m/s (keeps L/V finite); {params.min_airspeed_mps:g} m/s is used",
              file=sys.stderr)
    l_u, l_v, l_w, *sigma = turbulence.scales(altitude)
    print(f"sitl wind: {params.intensity}, W20 {params.w20_mps / KNOT_MPS:g} kt, seed {seed}, "
          f"altitude {max(altitude, params.min_altitude_m):g} m ({params.altitude_units} units), "
          f"airspeed {max(airspeed, params.min_airspeed_mps):g} m/s, "
          f"{n} samples at {rate:g} Hz -> {out}")
    print(f"{'':4}{'L [m]':>9}{'σ eq 29-30':>12}{'σ filter':>10}{'σ measured':>12}{'error':>8}")
    measured = record.std(axis=0)
    for name, scale, s_eq, s_filter, s_meas in zip("uvw", (l_u, l_v, l_w), sigma,
                                                    turbulence.filter_std(altitude), measured):
        err = f"{100.0 * (s_meas / s_eq - 1.0):+.1f}%" if s_eq > 0 else "-"
        print(f"{name:4}{scale:9.2f}{s_eq:12.3f}{s_filter:10.3f}{s_meas:12.3f}{err:>8}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """`sitl wind` on its own (same exit codes as `sitl`): 0 ok, 2 bad input."""
    from gcs_tools.cli import main_for

    return main_for(register, ["wind", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
