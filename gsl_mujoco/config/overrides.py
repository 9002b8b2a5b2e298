"""Overrides of nested config dataclasses by dotted names, e.g. ``gsl eval --set supervisor.d_sigma=30``:
ablations become one command instead of an edited copy of the tree."""
from __future__ import annotations

import dataclasses

from ._validate import ConfigError

__all__ = ["parse_overrides", "apply_overrides"]

_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def parse_overrides(items) -> dict:
    """['supervisor.d_sigma=30', 'pf.forgetting=1'] -> {'supervisor.d_sigma': '30', 'pf.forgetting': '1'}."""
    out = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r} must look like section.field=value (e.g. supervisor.d_sigma=30)")
        out[key.strip()] = value.strip()
    return out


def apply_overrides(cfg, overrides: dict):
    """A copy of the frozen dataclass `cfg` with each dotted field set to its value (a string is
    converted to the field's current type; every dataclass re-validates its new values)."""
    for key, value in (overrides or {}).items():
        cfg = _set(cfg, key.split("."), value, key)
    return cfg


def _set(cfg, path: list, value, key: str):
    names = [f.name for f in dataclasses.fields(cfg)]
    if path[0] not in names:
        raise ConfigError(f"--set {key}: {type(cfg).__name__} has no field {path[0]!r}; fields: {names}")
    current = getattr(cfg, path[0])
    if len(path) > 1:
        if not dataclasses.is_dataclass(current):
            raise ConfigError(f"--set {key}: {path[0]!r} is a value, not a section")
        new = _set(current, path[1:], value, key)
    elif dataclasses.is_dataclass(current):
        raise ConfigError(f"--set {key}: {path[0]!r} is a section; name one of its fields "
                          f"{[f.name for f in dataclasses.fields(current)]}")
    else:
        new = _convert(current, value, key)
    return dataclasses.replace(cfg, **{path[0]: new})


def _convert(current, value, key: str):
    """`value` (a string, or already typed) as the type of `current`."""
    if not isinstance(value, str):
        return value
    try:
        if isinstance(current, bool):
            if value.lower() not in _TRUE + _FALSE:
                raise ValueError
            return value.lower() in _TRUE
        if isinstance(current, tuple):
            kind = type(current[0]) if current else float
            return tuple(kind(v) for v in value.split(","))
        if isinstance(current, (int, float)):
            return type(current)(value)
    except ValueError:
        raise ConfigError(f"--set {key}={value!r}: expected a {type(current).__name__} "
                          f"like the default {current!r}") from None
    return value
