"""Checks shared by every config dataclass: each failure names the field, the value and what is allowed."""
from __future__ import annotations

import math
from typing import Any, Iterable


class ConfigError(ValueError):
    """A configuration value is outside what the model allows."""


def _fmt(value: Any) -> str:
    return repr(value)


def check_range(field: str, value: float, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise ConfigError unless lo <= value <= hi (strict where *_open)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{field} = {_fmt(value)} is not a number") from None
    if math.isnan(v):
        raise ConfigError(f"{field} = nan is not allowed")
    bad_lo = lo is not None and (v <= lo if lo_open else v < lo)
    bad_hi = hi is not None and (v >= hi if hi_open else v > hi)
    if bad_lo or bad_hi:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ConfigError(f"{field} = {_fmt(value)} is outside the allowed range {left}{lo_s}, {hi_s}{right}")


def check_positive(field: str, value: float) -> None:
    check_range(field, value, 0.0, None, lo_open=True)


def check_int(field: str, value: Any, lo: int | None = None, hi: int | None = None) -> None:
    if isinstance(value, bool) or int(value) != value:
        raise ConfigError(f"{field} = {_fmt(value)} must be an integer")
    check_range(field, value, lo, hi)


def check_choice(field: str, value: Any, allowed: Iterable[Any]) -> None:
    allowed = list(allowed)
    if value not in allowed:
        raise ConfigError(f"{field} = {_fmt(value)} is not one of {allowed}")


def check_vector(field: str, value: Any, length: int) -> None:
    try:
        n = len(value)
    except TypeError:
        raise ConfigError(f"{field} = {_fmt(value)} must be a sequence of {length} numbers") from None
    if n != length:
        raise ConfigError(f"{field} = {_fmt(value)} must have {length} entries, not {n}")
    for i, v in enumerate(value):
        check_range(f"{field}[{i}]", v)


def check_array(name: str, value, shape: tuple, dtype=float, finite: bool = True):
    """`value` as a numpy array of `shape` (None: any size on that axis), else a ConfigError that
    names it, its shape and the one expected; non-finite entries are refused unless finite=False."""
    import numpy as np

    a = np.asarray(value, dtype=dtype)
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ConfigError(f"{name} has shape {a.shape}, expected {want}")
    if finite and not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} holds non-finite values (nan or inf); only finite values are allowed")
    return a
