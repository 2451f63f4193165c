"""Typed configuration: frozen dataclass trees loaded from TOML and environment.

One loader serves every process. A configuration is a tree of frozen dataclasses
whose fields carry defaults; :func:`load` overlays a TOML file, then environment
variables, then explicit overrides, converts every value to its field's type and
calls each dataclass's ``validate()`` (if any). Every error names the field as a
dotted path, e.g. ``airframe.mass_kg: must be > 0 (got -1.0)``.

Environment variables: ``<PREFIX>_<SECTION>__<FIELD>`` (double underscore between
levels), e.g. ``SITL_PLANT_AIRFRAME__MASS_KG=2.2``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Mapping, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field."""


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, path: str) -> Any:
    """Convert ``value`` (from TOML or an env string) to annotation ``tp``."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a table, got {value!r}")
        return _build(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{path}: invalid value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            choices = ", ".join(repr(a) for a in args)
            raise ConfigError(f"{path}: must be one of {choices} (got {value!r})")
        return value
    if origin is tuple:
        if isinstance(value, str):
            value = [v.strip() for v in value.strip("()[] ").split(",") if v.strip()]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("1", "true", "yes", "on", "0", "false", "no", "off"):
            return value.lower() in ("1", "true", "yes", "on")
        raise ConfigError(f"{path}: expected true or false (got {value!r})")
    if tp is float:
        try:
            out = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{path}: expected a number (got {value!r})") from None
        if isinstance(value, bool) or not math.isfinite(out):
            raise ConfigError(f"{path}: must be a finite number (got {value!r})")
        return out
    if tp is int:
        if isinstance(value, bool):
            raise ConfigError(f"{path}: expected an integer (got {value!r})")
        try:
            out = int(value) if not isinstance(value, float) else None
        except (TypeError, ValueError):
            out = None
        if out is None:
            raise ConfigError(f"{path}: expected an integer (got {value!r})")
        return out
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string (got {value!r})")
        return value
    return value


def _build(cls: type[T], data: Mapping[str, Any], path: str) -> T:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{path}." if path else ""
        raise ConfigError(f"{where}{unknown[0]}: unknown field")
    kwargs = {}
    for name, raw in data.items():
        kwargs[name] = _convert(raw, hints[name], f"{path}.{name}" if path else name)
    base = cls()  # defaults
    obj = dataclasses.replace(base, **kwargs)
    _validate_tree(obj, path)
    return obj


def _validate_tree(obj: Any, path: str) -> None:
    validate = getattr(obj, "validate", None)
    if validate is None:
        return
    try:
        validate()
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(f"{path}.{msg}" if path else msg) from None


def check(cond: bool, field: str, message: str, value: Any) -> None:
    """Raise ConfigError naming ``field`` unless ``cond`` holds (for ``validate()``)."""
    if not cond:
        raise ConfigError(f"{field}: {message} (got {value!r})")


def check_positive(obj: Any, *fields: str, allow_zero: bool = False) -> None:
    """Check that each named numeric field (scalar or tuple) is > 0 (or >= 0)."""
    for name in fields:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            ok = v >= 0 if allow_zero else v > 0
            if not (isinstance(v, (int, float)) and math.isfinite(v) and ok):
                raise ConfigError(f"{name}: must be {'>= 0' if allow_zero else '> 0'} (got {value!r})")


def _set_path(tree: dict, keys: list[str], value: Any) -> None:
    node = tree
    for key in keys[:-1]:
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise ConfigError(f"{'.'.join(keys)}: conflicts with a scalar value")
    node[keys[-1]] = value


def _merge(base: dict, extra: Mapping[str, Any]) -> dict:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def env_overrides(prefix: str, environ: Mapping[str, str] | None = None) -> dict:
    """Collect ``PREFIX_A__B=value`` variables into a nested dict ``{a: {b: value}}``."""
    return _env_tree(prefix, environ)[0]


def _env_tree(prefix: str, environ: Mapping[str, str] | None) -> tuple[dict, dict[str, str]]:
    """(nested override dict, {dotted field: variable name}) of the ``PREFIX_*`` environment variables."""
    environ = os.environ if environ is None else environ
    tree: dict = {}
    names: dict[str, str] = {}
    head = prefix.upper() + "_"
    for key, value in environ.items():
        if key.startswith(head) and key != head:
            parts = [p.lower() for p in key[len(head):].split("__")]
            _set_path(tree, parts, value)
            names[".".join(parts)] = key
    return tree, names


def _leaves(tree: Mapping[str, Any], prefix: str = "") -> set[str]:
    out: set[str] = set()
    for key, value in tree.items():
        dotted = f"{prefix}.{key}" if prefix else key
        out |= _leaves(value, dotted) if isinstance(value, Mapping) else {dotted}
    return out


def load(
    cls: type[T],
    path: str | os.PathLike | None = None,
    *,
    env_prefix: str | None = None,
    environ: Mapping[str, str] | None = None,
    overrides: Mapping[str, Any] | None = None,
    defaults: Mapping[str, Any] | None = None,
) -> T:
    """Build ``cls`` from field defaults < ``defaults`` < TOML file < environment < ``overrides``.

    ``defaults`` are a command's own defaults (``sitl up`` flies in calm air); ``overrides`` its flags. An
    invalid value taken from the environment is refused like a flag: the message names the field and the
    variable (``controller.name: unknown controller … (got 'pid'; from AUTOPILOT_CONTROLLER__NAME)``).
    """
    data: dict = dict(defaults or {})
    if path is not None:
        p = Path(path)
        try:
            with p.open("rb") as fh:
                data = _merge(data, tomllib.load(fh))
        except FileNotFoundError:
            raise ConfigError(f"config file {p}: not found") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config file {p}: {exc}") from None
    names: dict[str, str] = {}
    if env_prefix:
        env, names = _env_tree(env_prefix, environ)
        data = _merge(data, env)
    if overrides:
        data = _merge(data, overrides)
        for dotted in _leaves(overrides):
            names.pop(dotted, None)  # a flag wins: that variable is not used
    try:
        return _build(cls, data, "")
    except ConfigError as exc:
        field_path = str(exc).split(":", 1)[0]
        var = next((v for f, v in names.items() if field_path == f or field_path.startswith(f + "[")
                    or field_path.startswith(f + ".")), None)
        if var is None:
            raise
        message = str(exc)
        message = message[:-1] + f"; from {var})" if message.endswith(")") else f"{message} (from {var})"
        raise ConfigError(message) from None


def from_dict(cls: type[T], data: Mapping[str, Any]) -> T:
    """Build ``cls`` from a nested dict (defaults fill the rest)."""
    return _build(cls, data, "")


def to_dict(obj: Any) -> dict:
    """Nested plain dict of a config tree (tuples become lists), for TOML/JSON dumps."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v

    return plain(obj)


def replace_path(obj: T, dotted: str, value: Any) -> T:
    """Return a copy of the tree with field ``a.b.c`` set to ``value`` (converted, validated)."""
    data = to_dict(obj)
    _set_path(data, dotted.split("."), value)
    return from_dict(type(obj), data)
