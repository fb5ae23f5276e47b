"""Host-side argument validation shared by every component.

Checks only run on concrete values: under `jax.jit`, `jax.vmap` or `jax.grad` the leaves are
tracers and are left alone (their values are checked by the caller before tracing, or reported
through the result code of [`imrax.simulate`][]).
"""

from __future__ import annotations

import math

import jax
import jax.core  # explicit, for type checkers (jax imports it anyway)
import numpy as np


def _concrete(value):
    """Return `value` as a numpy array, or `None` when it is a tracer."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def check_finite(value, name: str) -> None:
    arr = _concrete(value)
    if arr is not None and not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite, got {value!r}: replace NaN/inf by a number.")


def check_positive(value, name: str, unit: str = "") -> None:
    """Raise `ValueError` unless `value` is finite and > 0."""
    check_finite(value, name)
    arr = _concrete(value)
    if arr is not None and not np.all(arr > 0):
        raise ValueError(f"`{name}` must be positive, got {_fmt(arr)}{unit}: pass a value > 0.")


def check_nonnegative(value, name: str, unit: str = "") -> None:
    """Raise `ValueError` unless `value` is finite and >= 0."""
    check_finite(value, name)
    arr = _concrete(value)
    if arr is not None and not np.all(arr >= 0):
        raise ValueError(
            f"`{name}` must be non-negative, got {_fmt(arr)}{unit}: pass a value >= 0."
        )


def _fmt(arr) -> str:
    if arr.ndim == 0:
        x = float(arr)
        return f"{x:g}" if math.isfinite(x) else str(x)
    return np.array2string(arr, threshold=6)


def check_fraction(value, name: str) -> None:
    """Raise `ValueError` unless `value` is finite and in [0, 1]."""
    check_finite(value, name)
    arr = _concrete(value)
    if arr is not None and not np.all((arr >= 0) & (arr <= 1)):
        raise ValueError(f"`{name}` must lie in [0, 1], got {_fmt(arr)}: pass a fraction.")
