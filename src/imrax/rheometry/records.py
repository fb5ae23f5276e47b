r"""The record type: a measured bubble radius-vs-time record and its validation.

This is the data layer of the inversion API (with `readers`, `datasets` and `events`).
Every loader returns a
[`imrax.rheometry.RadiusData`][], a pytree whose leaves are the frame times, the radii and
the per-frame weights, so that it can be passed as `args` to a jitted loss.

Conventions, enforced by every loader:

- SI units: times in s, radii in m. Unit strings are converted once, at load time.
- Times are finite and strictly increasing (one row per video frame).
- Radii are finite and positive. A frame with no radius (`NaN` in the file) is dropped by
  default (`nan="drop"`) or rejected (`nan="error"`).
- Weights are finite and non-negative; a zero weight masks a frame (it stays in the record
  but does not count in `R_max`, the collapse finder or a weighted loss).
- At least 5 frames with a positive weight remain.

Validation is host-side (numpy, before any tracing) and raises `ValueError` with a message
that names the offending argument, column or file, and says how to fix it.

The real records in `shared/data/real/` (see its `README.md` and `PROVENANCE.md`) are read
from where they are, never copied: [`imrax.rheometry.real_data_dir`][] finds them.
"""

import math
from collections.abc import Callable, Sequence
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike
from jaxtyping import Array, Float

__all__ = ["RadiusData", "from_arrays"]


_MIN_VALID_FRAMES = 5

# Divisors from the unit to SI. Dividing by an exact integer power of ten is correctly
# rounded, so e.g. "37.04 us" -> 3.704e-05 s is the closest double to the decimal value.
_TIME_UNITS = {"s": 1.0, "ms": 1e3, "us": 1e6, "µs": 1e6, "μs": 1e6}
_RADIUS_UNITS = {"m": 1.0, "mm": 1e3, "um": 1e6, "µm": 1e6, "μm": 1e6}
_PIXEL_UNIT = "px"

NanPolicy = Literal["drop", "error"]
NonpositivePolicy = Literal["error", "drop"]
CombinePolicy = Literal["mean", "first", "second"]


def _float_dtype():
    """float64 when `jax_enable_x64` is on, float32 otherwise (never warns)."""
    return jax.dtypes.canonicalize_dtype(jnp.float64)


def _as_float_array(x) -> Array:
    if isinstance(x, jax.Array):  # also tracers: keep this traceable
        return jnp.asarray(x, dtype=_float_dtype())
    return jnp.asarray(np.asarray(x, dtype=np.float64), dtype=_float_dtype())


class RadiusData(eqx.Module):
    r"""A measured bubble radius record $R(t)$, in SI units.

    A pytree: `t`, `R` and `weights` are array leaves (float64 when `jax_enable_x64` is
    on), `name` and `source` are static metadata. Build one with
    [`imrax.rheometry.from_arrays`][] or a `load_*` function, which validate the values;
    calling the constructor directly only checks shapes (so it also works on tracers).

    **Arguments:**

    - `t`: frame times [s], shape `(n_t,)`, strictly increasing.
    - `R`: bubble radius at each frame [m], shape `(n_t,)`, positive.
    - `weights`: per-frame weight [-], shape `(n_t,)`, non-negative; `None` means all ones.
        A zero weight masks the frame.
    - `name`: a short label for plots and reports.
    - `source`: where the record came from (usually the file path).
    """

    t: Float[Array, " n_t"]
    R: Float[Array, " n_t"]
    weights: Float[Array, " n_t"]
    name: str = eqx.field(static=True)
    source: str = eqx.field(static=True)

    def __init__(
        self,
        t: ArrayLike,
        R: ArrayLike,
        weights: ArrayLike | None = None,
        *,
        name: str = "",
        source: str = "",
    ):
        self.t = _as_float_array(t)
        self.R = _as_float_array(R)
        self.weights = jnp.ones_like(self.R) if weights is None else _as_float_array(weights)
        self.name = str(name)
        self.source = str(source)

    def __check_init__(self):
        if self.t.ndim != 1:
            raise ValueError(
                f"`t` must be 1-D (one time per frame), got shape {self.t.shape}: "
                "flatten it or pass a single record."
            )
        if self.R.shape != self.t.shape:
            raise ValueError(
                f"`R` must have the same shape as `t`, got {self.R.shape} and "
                f"{self.t.shape}: pass one radius per frame time."
            )
        if self.weights.shape != self.t.shape:
            raise ValueError(
                f"`weights` must have the same shape as `t`, got {self.weights.shape} and "
                f"{self.t.shape}: pass one weight per frame, or `weights=None` for ones."
            )

    def __len__(self) -> int:
        """The number of frames (masked ones included)."""
        return int(self.t.shape[0])

    def _masked_R(self) -> Array:
        return jnp.where(self.weights > 0, self.R, -jnp.inf)

    @property
    def R_max(self) -> Float[Array, ""]:
        """The largest radius [m] over the frames with a positive weight."""
        return jnp.max(self._masked_R())

    @property
    def t_Rmax(self) -> Float[Array, ""]:
        """The time [s] of the (first) frame where `R_max` is reached."""
        return self.t[jnp.argmax(self._masked_R())]

    def shift(self, dt: float) -> "RadiusData":
        """Shift the time axis.

        **Arguments:**

        - `dt`: time offset [s] added to every frame time.

        **Returns:**

        A new `RadiusData` with times `t + dt`. For example `data.shift(-data.t_Rmax)` puts
        the maximum radius at $t = 0$.
        """
        return RadiusData(self.t + dt, self.R, self.weights, name=self.name, source=self.source)

    def window(self, t_min: float | None = None, t_max: float | None = None) -> "RadiusData":
        """Keep only the frames with `t_min <= t <= t_max` (host-side cropping).

        **Arguments:**

        - `t_min`: earliest time kept [s], inclusive; `None` for no lower bound.
        - `t_max`: latest time kept [s], inclusive; `None` for no upper bound.

        **Returns:**

        A new `RadiusData`. Not traceable: the number of frames changes, so crop before
        `jax.jit`.

        **Raises:**

        `ValueError` if a bound is not finite, if `t_min > t_max`, or if fewer than 5
        frames with a positive weight remain.
        """
        lo = _optional_finite(t_min, "t_min")
        hi = _optional_finite(t_max, "t_max")
        if lo is not None and hi is not None and lo > hi:
            raise ValueError(f"`t_min` ({lo:g} s) must not exceed `t_max` ({hi:g} s): swap them.")
        t = np.asarray(self.t, dtype=np.float64)
        keep = np.ones(t.shape, dtype=bool)
        if lo is not None:
            keep &= t >= lo
        if hi is not None:
            keep &= t <= hi
        return self._subset(keep, f"window(t_min={t_min!r}, t_max={t_max!r})")

    def _subset(self, keep: np.ndarray, what: str) -> "RadiusData":
        w = np.asarray(self.weights)[keep]
        n_valid = int(np.count_nonzero(w > 0))
        if n_valid < _MIN_VALID_FRAMES:
            raise ValueError(
                f"{what} leaves {n_valid} frame(s) with a positive weight in "
                f"{self._label()}; at least {_MIN_VALID_FRAMES} are needed: widen the "
                f"window (the record spans t = {float(self.t[0]):g} .. "
                f"{float(self.t[-1]):g} s)."
            )
        return RadiusData(
            np.asarray(self.t)[keep],
            np.asarray(self.R)[keep],
            w,
            name=self.name,
            source=self.source,
        )

    def _label(self) -> str:
        if self.name:
            return f"record {self.name!r}"
        return "the record"


def _optional_finite(value, argname: str) -> float | None:
    if value is None:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"`{argname}` must be a number of seconds or None, got {value!r}."
        ) from None
    if not math.isfinite(x):
        raise ValueError(f"`{argname}` must be finite, got {x}: pass a number or None.")
    return x


def _positive_scalar(value, argname: str, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"`{argname}` must be a positive number [{unit}], got {value!r}."
        ) from None
    if not (math.isfinite(x) and x > 0):
        raise ValueError(
            f"`{argname}` must be a finite positive number [{unit}], got {x}: pass a value > 0."
        )
    return x


def _check_choice(value, argname: str, choices: Sequence[str]) -> None:
    if value not in choices:
        raise ValueError(
            f"`{argname}` must be one of {', '.join(repr(c) for c in choices)}; got {value!r}."
        )


def _validate(
    t: np.ndarray,
    R: np.ndarray,
    weights: np.ndarray | None,
    *,
    nan: str,
    nonpositive: str,
    t_label: str,
    R_label: str,
    w_label: str,
    where: str,
    row: Callable[[int], str],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check one record on the host and apply the NaN / non-positive policies.

    Returns the cleaned `(t, R, weights)` as float64 numpy arrays.
    """
    _check_choice(nan, "nan", ("drop", "error"))
    _check_choice(nonpositive, "nonpositive", ("error", "drop"))
    if t.ndim != 1:
        raise ValueError(f"{t_label}{where} must be 1-D (one time per frame), got shape {t.shape}.")
    if R.shape != t.shape:
        raise ValueError(
            f"{R_label}{where} must have the same shape as {t_label}, got {R.shape} and "
            f"{t.shape}: pass one radius per frame time."
        )
    if weights is None:
        weights = np.ones_like(t)
    elif weights.shape != t.shape:
        raise ValueError(
            f"{w_label}{where} must have the same shape as {t_label}, got "
            f"{weights.shape} and {t.shape}: pass one weight per frame, or None for ones."
        )

    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{t_label}{where} must be finite, but {row(i)} has t = {float(t[i])}: remove the "
            "row or fill in its frame time."
        )
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(
            f"{t_label}{where} must be strictly increasing, but {row(i)} has "
            f"t = {float(t[i])!r} <= {float(t[i - 1])!r} in the row before: sort the "
            "frames by time and remove duplicates."
        )

    bad = np.flatnonzero(~np.isfinite(weights) | (weights < 0))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{w_label}{where} must be finite and non-negative, but {row(i)} has weight "
            f"{float(weights[i])}: use 0 to mask a frame."
        )

    bad = np.flatnonzero(np.isinf(R))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{R_label}{where} must be finite, but {row(i)} has R = {float(R[i])}: write NaN "
            "for a frame with no radius."
        )

    keep = np.ones(t.shape, dtype=bool)
    isnan = np.isnan(R)
    if isnan.any():
        if nan == "error":
            i = int(np.flatnonzero(isnan)[0])
            raise ValueError(
                f"{R_label}{where} has {int(isnan.sum())} NaN radius frame(s), the first "
                f"at {row(i)}, and nan='error': pass nan='drop' to drop them, or fill "
                "them in."
            )
        keep &= ~isnan

    nonpos = ~isnan & (R <= 0)
    if nonpos.any():
        if nonpositive == "error":
            i = int(np.flatnonzero(nonpos)[0])
            raise ValueError(
                f"{R_label}{where} must be positive, but {row(i)} has R = {float(R[i])!r} m "
                f"({int(nonpos.sum())} such frame(s)): check the unit and sign, write NaN "
                "for frames with no fit, or pass nonpositive='drop'."
            )
        keep &= ~nonpos

    t, R, weights = t[keep], R[keep], weights[keep]
    n_valid = int(np.count_nonzero(weights > 0))
    if n_valid < _MIN_VALID_FRAMES:
        raise ValueError(
            f"{R_label}{where} has only {n_valid} valid frame(s) (finite, positive "
            f"radius and positive weight); at least {_MIN_VALID_FRAMES} are needed: "
            "check the radius column and the NaN / weight handling."
        )
    return t, R, weights


def from_arrays(
    t: ArrayLike,
    R: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    name: str = "",
    source: str = "",
    nan: NanPolicy = "drop",
    nonpositive: NonpositivePolicy = "error",
) -> RadiusData:
    """Build a validated [`imrax.rheometry.RadiusData`][] from arrays in SI units.

    **Arguments:**

    - `t`: frame times [s], 1-D, finite, strictly increasing.
    - `R`: radius at each frame [m], same shape; `NaN` marks a frame with no radius.
    - `weights`: per-frame weights, same shape, finite and non-negative (0 masks a
        frame); `None` for ones.
    - `name`, `source`: metadata stored on the result.
    - `nan`: `"drop"` (default) removes the frames whose radius is `NaN`; `"error"`
        raises instead.
    - `nonpositive`: `"error"` (default) rejects radii `<= 0`; `"drop"` removes those
        frames.

    **Returns:**

    A `RadiusData` holding the kept frames.

    **Raises:**

    `ValueError` naming the argument (`t`, `R`, `weights`, `nan`, `nonpositive`) on any
    invalid input, or when fewer than 5 valid frames remain.
    """
    t_np = np.asarray(t, dtype=np.float64)
    R_np = np.asarray(R, dtype=np.float64)
    w_np = None if weights is None else np.asarray(weights, dtype=np.float64)
    t_np, R_np, w_np = _validate(
        t_np,
        R_np,
        w_np,
        nan=nan,
        nonpositive=nonpositive,
        t_label="`t`",
        R_label="`R`",
        w_label="`weights`",
        where="",
        row=lambda i: f"index {i}",
    )
    return RadiusData(t_np, R_np, w_np, name=name, source=source)
