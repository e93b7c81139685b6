"""Argument checks of the Python API, at construction (never in the hot loop).

Each raises InputTypeError (a TypeError) for a value of the wrong type and ScenarioError (a
ValueError) for a wrong value, naming the argument (`key`) and what it got.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .exceptions import InputTypeError, ScenarioError
from .text import show

SHOWN = 60  # [characters] of an argument's value in a message (blf_pin.text.show's limit)


def per_joint(value: Any, key: str, *, n: int | None = None, positive: bool = True, nonnegative: bool = False,
              finite: bool = True, scalar_ok: bool = False) -> np.ndarray:
    """A per-joint vector of floats (length n if given; a scalar is broadcast with `scalar_ok`),
    every entry finite (unless not `finite`) and > 0 (`positive`) or >= 0 (`nonnegative`)."""
    try:
        if value is None or isinstance(value, (str, bytes, dict)):
            raise TypeError
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputTypeError(f"expected numbers, got {show(value, SHOWN)}", key=key) from None
    if a.ndim == 0 and scalar_ok and n is not None:
        a = np.full(n, float(a))
    if a.ndim != 1 or a.size == 0 or (n is not None and a.size != n):
        want = f"{n} values (one per joint)" if n is not None else "a vector of values (one per joint)"
        raise ScenarioError(f"expected {want}, got shape {a.shape}", key=key)
    bad = np.isnan(a) | (~np.isfinite(a) if finite else False)
    if positive:
        bad |= ~(a > 0)
    elif nonnegative:
        bad |= ~(a >= 0)
    if bad.any():
        i = int(np.argmax(bad))
        need = " and ".join(part for part in ("finite" if finite else "not NaN", "> 0" if positive else
                                           (">= 0" if nonnegative else "")) if part)
        raise ScenarioError(f"must be {need}, got {float(a[i])!r} (entry {i})", key=key)
    return a


def number(value: Any, key: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    """A finite real number (not a bool), > 0 or >= 0 if asked."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"expected a number, got {show(value, SHOWN)}", key=key)
    x = float(value)
    if not math.isfinite(x):
        raise ScenarioError(f"must be finite, got {show(value, SHOWN)}", key=key)
    if positive and not x > 0:
        raise ScenarioError(f"must be > 0, got {show(value, SHOWN)}", key=key)
    if nonnegative and not x >= 0:
        raise ScenarioError(f"must be >= 0, got {show(value, SHOWN)}", key=key)
    return x
