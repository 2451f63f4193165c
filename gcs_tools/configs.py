"""The `sitl` commands resolve the plant's and the autopilot's configuration exactly as the processes do.

Precedence, for every command: flag > environment (``SITL_PLANT_*``, ``AUTOPILOT_*``) > TOML file
(``--plant-config`` / ``--autopilot-config``) > the command's own default (``sitl up``: calm air) > the
field's default (the paper's Section 5). A command loads both trees before it starts anything, so a bad
value — from a flag, a file or the environment — is refused at once with one line naming the field (and
the variable it came from), exit status 2.
"""

from __future__ import annotations

from typing import Any, Mapping

from autopilot.config import AutopilotConfig
from sitl_common.config import load
from sitl_plant.config import PlantConfig

PLANT_ENV_PREFIX = "SITL_PLANT"  # as sitl_plant.config.load_config
AUTOPILOT_ENV_PREFIX = "AUTOPILOT"  # as autopilot.config.load_config


def flags(**dotted: Any) -> dict:
    """``flags(**{"controller.name": "neso-asmc", "run.seed": None})`` → ``{"controller": {"name": …}}``:
    the flags that were given (None: not given) as an override tree."""
    tree: dict = {}
    for path, value in dotted.items():
        if value is None:
            continue
        *sections, leaf = path.split(".")
        node = tree
        for section in sections:
            node = node.setdefault(section, {})
        node[leaf] = value
    return tree


def plant_config(path: str | None = None, overrides: Mapping[str, Any] | None = None,
                 defaults: Mapping[str, Any] | None = None,
                 environ: Mapping[str, str] | None = None) -> PlantConfig:
    """The plant's configuration: field defaults < ``defaults`` < file < environment < ``overrides``."""
    return load(PlantConfig, path, env_prefix=PLANT_ENV_PREFIX, environ=environ, overrides=overrides,
                defaults=defaults)


def autopilot_config(path: str | None = None, overrides: Mapping[str, Any] | None = None,
                     defaults: Mapping[str, Any] | None = None,
                     environ: Mapping[str, str] | None = None) -> AutopilotConfig:
    """The autopilot's configuration: field defaults < ``defaults`` < file < environment < ``overrides``."""
    return load(AutopilotConfig, path, env_prefix=AUTOPILOT_ENV_PREFIX, environ=environ, overrides=overrides,
                defaults=defaults)


__all__ = ["flags", "plant_config", "autopilot_config", "PLANT_ENV_PREFIX", "AUTOPILOT_ENV_PREFIX"]
