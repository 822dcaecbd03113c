"""Checking the fields of a saved state before anything is applied (type, shape, range).

A saved state (an FMU state, possibly read back from bytes a master stored) is a flat mapping of
field names to plain values: None, bool, int, float, str or NumPy arrays. Each layer checks the
fields it defines with these helpers (the integrator and the solvers theirs, the FMU slaves
theirs) and raises :class:`StateError` naming the field and the rule, so that a malformed or
foreign state is refused before it can reach the compiled solver.
"""
from __future__ import annotations

import math

import numpy as np


class StateError(ValueError):
    """The fields are not a valid saved state; the message says which field and why."""


def require(fields: dict, name: str, kinds, what: str = ""):
    """``fields[name]``, which must exist and be of Python type ``kinds`` (a type or tuple)."""
    if name not in fields:
        raise StateError(f"field {name} is missing")
    value = fields[name]
    if isinstance(value, bool) and kinds in (int, float) or not isinstance(value, kinds):
        raise StateError(f"field {name}: a {type(value).__name__} where {what or kinds} is expected")
    return value


def require_float(fields: dict, name: str, finite: bool = True, low=-math.inf, high=math.inf) -> float:
    value = require(fields, name, float, "a float")
    if finite and not math.isfinite(value):
        raise StateError(f"field {name} = {value}: it must be finite")
    if not low <= value <= high and not (not finite and math.isnan(value)):
        raise StateError(f"field {name} = {value}: it must lie in [{low}, {high}]")
    return value


def require_int(fields: dict, name: str, low: int, high: int) -> int:
    value = require(fields, name, int, "an integer")
    if not low <= value <= high:
        raise StateError(f"field {name} = {value}: it must lie in [{low}, {high}]")
    return value


def require_array(fields: dict, name: str, dtype, shape: tuple, finite: bool = True) -> np.ndarray:
    value = require(fields, name, np.ndarray, "an array")
    if value.dtype != np.dtype(dtype) or value.shape != tuple(shape):
        raise StateError(f"field {name}: a {value.dtype} array of shape {value.shape}, "
                         f"{np.dtype(dtype)} of shape {tuple(shape)} expected")
    if finite and value.dtype.kind in "fc" and not np.all(np.isfinite(value)):
        raise StateError(f"field {name}: its values must be finite")
    return value


def require_names(fields: dict, expected) -> None:
    """The fields must be exactly ``expected`` (an iterable of names)."""
    expected = set(expected)
    missing, extra = sorted(expected - set(fields)), sorted(set(fields) - expected)
    if missing:
        raise StateError(f"field {missing[0]} is missing" + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    if extra:
        raise StateError(f"unexpected field {extra[0]}" + (f" (and {len(extra) - 1} more)" if len(extra) > 1 else ""))
