r"""Measured bubble radius-vs-time records: loading, validation and cropping.

This is the data layer of the inversion API. Every loader returns a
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

import csv
import math
import os
import pathlib
from collections.abc import Callable, Sequence
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


__all__ = [
    "RadiusData",
    "crop_free_oscillation",
    "find_collapses",
    "from_arrays",
    "load_bdt_yang_trial",
    "load_collapse_table",
    "load_csv",
    "load_meta",
    "load_nondimensional",
    "real_data_dir",
]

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

    def __init__(self, t, R, weights=None, *, name: str = "", source: str = ""):
        self.t = _as_float_array(t)
        self.R = _as_float_array(R)
        self.weights = (
            jnp.ones_like(self.R) if weights is None else _as_float_array(weights)
        )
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

    def shift(self, dt) -> "RadiusData":
        """Shift the time axis.

        **Arguments:**

        - `dt`: time offset [s] added to every frame time.

        **Returns:**

        A new `RadiusData` with times `t + dt`. For example `data.shift(-data.t_Rmax)` puts
        the maximum radius at $t = 0$.
        """
        return RadiusData(
            self.t + dt, self.R, self.weights, name=self.name, source=self.source
        )

    def window(self, t_min=None, t_max=None) -> "RadiusData":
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
            raise ValueError(
                f"`t_min` ({lo:g} s) must not exceed `t_max` ({hi:g} s): swap them."
            )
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
            f"`{argname}` must be a finite positive number [{unit}], got {x}: pass a "
            "value > 0."
        )
    return x


def _check_choice(value, argname: str, choices: Sequence[str]) -> None:
    if value not in choices:
        raise ValueError(
            f"`{argname}` must be one of {', '.join(repr(c) for c in choices)}; got "
            f"{value!r}."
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
        raise ValueError(
            f"{t_label}{where} must be 1-D (one time per frame), got shape {t.shape}."
        )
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
    t,
    R,
    *,
    weights=None,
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


# --------------------------------------------------------------------------------------
# CSV reading


def _check_file(path) -> pathlib.Path:
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"No data file at '{path}': check the path (real records live under "
            "`real_data_dir()`, or set IMRAX_REAL_DATA)."
        )
    return path


def _read_table(path: pathlib.Path) -> tuple[list[str], list[list[str]]]:
    """Read a CSV with one header line; returns `(header, rows)` of stripped strings."""
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        header = None
        rows = []
        for lineno, fields in enumerate(reader, start=1):
            if not fields or all(not s.strip() for s in fields):
                continue
            fields = [s.strip() for s in fields]
            if header is None:
                header = fields
                continue
            if len(fields) != len(header):
                raise ValueError(
                    f"file '{path}', line {lineno}: expected {len(header)} fields "
                    f"({', '.join(header)}), found {len(fields)}: fix the row or quote "
                    "fields that contain commas."
                )
            rows.append(fields)
    if header is None:
        raise ValueError(f"file '{path}' is empty: expected a header line with column names.")
    return header, rows


def _column(
    header: list[str], rows: list[list[str]], column: str, argname: str, path
) -> np.ndarray:
    if column not in header:
        raise ValueError(
            f"`{argname}`={column!r} is not a column of file '{path}'; columns found: "
            f"{header}: pass {argname}= one of them."
        )
    j = header.index(column)
    out = np.empty(len(rows), dtype=np.float64)
    for i, fields in enumerate(rows):
        text = fields[j]
        try:
            out[i] = float(text) if text else math.nan
        except ValueError:
            raise ValueError(
                f"file '{path}', column {column!r} (`{argname}`), data row {i + 1} "
                f"(line {i + 2}): cannot read {text!r} as a number; write a number or "
                "NaN."
            ) from None
    return out


def _file_row(i: int) -> str:
    return f"data row {i + 1} (line {i + 2} of the file)"


def _radius_unit_divisor(radius_unit: str, pixel_size) -> float:
    """Return `d` such that `R_SI = R_file / d` (for px, `d = 1 / pixel_size`)."""
    if radius_unit == _PIXEL_UNIT:
        if pixel_size is None:
            raise ValueError(
                "radius_unit='px' needs `pixel_size=` (the side of one pixel, in m), "
                "e.g. pixel_size=2.76e-6."
            )
        return 1.0 / _positive_scalar(pixel_size, "pixel_size", "m")
    if radius_unit not in _RADIUS_UNITS:
        raise ValueError(
            f"`radius_unit`={radius_unit!r} is not a known unit: use one of "
            f"{', '.join(repr(u) for u in (*_RADIUS_UNITS, _PIXEL_UNIT))}."
        )
    if pixel_size is not None:
        raise ValueError(
            f"`pixel_size` is only used with radius_unit='px', got radius_unit="
            f"{radius_unit!r}: drop pixel_size or set radius_unit='px'."
        )
    return _RADIUS_UNITS[radius_unit]


def _to_si_radius(R: np.ndarray, radius_unit: str, pixel_size) -> np.ndarray:
    if radius_unit == _PIXEL_UNIT:
        return R * float(pixel_size)
    return R / _RADIUS_UNITS[radius_unit]


def _time_unit_divisor(time_unit: str) -> float:
    if time_unit not in _TIME_UNITS:
        raise ValueError(
            f"`time_unit`={time_unit!r} is not a known unit: use one of "
            f"{', '.join(repr(u) for u in _TIME_UNITS)}."
        )
    return _TIME_UNITS[time_unit]


def _combine(a: np.ndarray, b: np.ndarray, combine: str) -> np.ndarray:
    if combine == "first":
        return a
    if combine == "second":
        return b
    fa, fb = np.isfinite(a), np.isfinite(b)
    count = fa.astype(np.float64) + fb
    total = np.where(fa, a, 0.0) + np.where(fb, b, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1.0), np.nan)


def _read_radius(
    header, rows, radius_column, combine, path
) -> tuple[np.ndarray, str]:
    """Read one radius column, or two combined; returns `(R, label)`."""
    _check_choice(combine, "combine", ("mean", "first", "second"))
    if isinstance(radius_column, str):
        return (
            _column(header, rows, radius_column, "radius_column", path),
            f"`radius_column`={radius_column!r}",
        )
    cols = tuple(radius_column)
    if len(cols) != 2 or not all(isinstance(c, str) for c in cols):
        raise ValueError(
            f"`radius_column` must be a column name or a tuple of two names, got "
            f"{radius_column!r}."
        )
    a = _column(header, rows, cols[0], "radius_column", path)
    b = _column(header, rows, cols[1], "radius_column", path)
    for col, arr in zip(cols, (a, b)):
        bad = np.flatnonzero(np.isinf(arr))
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"`radius_column` {col!r} in file '{path}' must be finite, but "
                f"{_file_row(i)} has {float(arr[i])}: write NaN for a frame with no radius."
            )
    return _combine(a, b, combine), f"`radius_column`={cols!r} (combine={combine!r})"


def load_csv(
    path,
    *,
    time_column: str = "t_s",
    radius_column: str | tuple[str, str] = "R_m",
    time_unit: str = "s",
    radius_unit: str = "m",
    pixel_size=None,
    combine: CombinePolicy = "mean",
    weights_column: str | None = None,
    nan: NanPolicy = "drop",
    nonpositive: NonpositivePolicy = "error",
    name: str | None = None,
) -> RadiusData:
    """Load a radius record from a CSV file with one header line.

    Empty fields and `NaN` read as missing values. The defaults read the files of
    `shared/data/real/` (`t_s`, `R_m` columns).

    **Arguments:**

    - `path`: the CSV file.
    - `time_column`: name of the time column.
    - `radius_column`: name of the radius column, or a tuple of two names (e.g.
        `("R_a_m", "R_b_m")` for the two camera views of `pa_brown_2023`) combined
        frame by frame according to `combine`.
    - `time_unit`: unit of the time column: `"s"`, `"ms"` or `"us"`.
    - `radius_unit`: unit of the radius column(s): `"m"`, `"mm"`, `"um"` or `"px"`.
    - `pixel_size`: the side of one pixel [m]; required with `radius_unit="px"` (and
        only allowed then).
    - `combine`: for two radius columns: `"mean"` (mean of the finite ones; `NaN` when
        both are missing), `"first"` or `"second"`.
    - `weights_column`: optional name of a per-frame weight column.
    - `nan`: `"drop"` (default) removes frames whose radius is `NaN`; `"error"` raises.
    - `nonpositive`: `"error"` (default) rejects radii `<= 0`; `"drop"` removes them.
    - `name`: label stored on the result; defaults to the file stem.

    **Returns:**

    A [`imrax.rheometry.RadiusData`][] in SI units with `source` set to the path.

    **Raises:**

    `FileNotFoundError` for a missing file; `ValueError` naming the argument, column and
    file (and listing the columns found) for anything else: missing column, unknown
    unit, non-finite or non-increasing times (with the first offending row), `NaN`
    radius with `nan="error"`, non-positive radius, negative weight, or fewer than 5
    valid frames.
    """
    t_div = _time_unit_divisor(time_unit)
    _radius_unit_divisor(radius_unit, pixel_size)
    path = _check_file(path)
    header, rows = _read_table(path)
    t = _column(header, rows, time_column, "time_column", path) / t_div
    R_file, R_label = _read_radius(header, rows, radius_column, combine, path)
    R = _to_si_radius(R_file, radius_unit, pixel_size)
    w = None
    w_label = "`weights_column`"
    if weights_column is not None:
        w = _column(header, rows, weights_column, "weights_column", path)
        w_label = f"`weights_column`={weights_column!r}"
    t, R, w = _validate(
        t,
        R,
        w,
        nan=nan,
        nonpositive=nonpositive,
        t_label=f"`time_column`={time_column!r}",
        R_label=R_label,
        w_label=w_label,
        where=f" in file '{path}'",
        row=_file_row,
    )
    return RadiusData(
        t, R, w, name=path.stem if name is None else name, source=str(path)
    )


def load_nondimensional(
    path,
    *,
    R_max,
    p_inf=101325.0,
    rho=998.2,
    time_column: str = "t_nondim",
    radius_column: str = "R_nondim",
    nan: NanPolicy = "drop",
    nonpositive: NonpositivePolicy = "error",
    name: str | None = None,
) -> RadiusData:
    r"""Load a nondimensional record and convert it to SI units.

    The file holds $R/R_\max$ and $(t - t_\text{peak})\sqrt{p_\infty/\rho}/R_\max$ (the
    `bdt_yang` format). The conversion back is

    $$t = t_\text{nd} \, R_\max \sqrt{\rho / p_\infty}, \qquad R = R_\text{nd} \, R_\max,$$

    so $t = 0$ is the time of the peak.

    **Arguments:**

    - `path`: the CSV file.
    - `R_max`: the maximum radius used for the scaling [m].
    - `p_inf`: far-field pressure used for the scaling [Pa].
    - `rho`: liquid density used for the scaling [kg m⁻³]. The `bdt_yang` files were made
        with 998 (see `PROVENANCE.md`); [`imrax.rheometry.load_bdt_yang_trial`][] uses that.
    - `time_column`, `radius_column`: column names.
    - `nan`, `nonpositive`, `name`: as for [`imrax.rheometry.load_csv`][].

    **Returns:**

    A [`imrax.rheometry.RadiusData`][] in SI units.

    **Raises:**

    As [`imrax.rheometry.load_csv`][]; also `ValueError` if `R_max`, `p_inf` or `rho` is
    not a finite positive number.
    """
    R_max = _positive_scalar(R_max, "R_max", "m")
    p_inf = _positive_scalar(p_inf, "p_inf", "Pa")
    rho = _positive_scalar(rho, "rho", "kg/m^3")
    path = _check_file(path)
    header, rows = _read_table(path)
    t_nd = _column(header, rows, time_column, "time_column", path)
    R_nd = _column(header, rows, radius_column, "radius_column", path)
    t, R, w = _validate(
        t_nd * (R_max * math.sqrt(rho / p_inf)),
        R_nd * R_max,
        None,
        nan=nan,
        nonpositive=nonpositive,
        t_label=f"`time_column`={time_column!r}",
        R_label=f"`radius_column`={radius_column!r}",
        w_label="`weights`",
        where=f" in file '{path}'",
        row=_file_row,
    )
    return RadiusData(t, R, w, name=path.stem if name is None else name, source=str(path))


def load_bdt_yang_trial(
    folder,
    index: int,
    *,
    p_inf=101325.0,
    rho=998.0,
    nan: NanPolicy = "drop",
    nonpositive: NonpositivePolicy = "drop",
) -> RadiusData:
    r"""Load trial `index` of a `bdt_yang` material folder, in SI units.

    Reads `trial_NN.csv` (`t_nondim`, `R_nondim`) and takes that trial's $R_\max$ from
    `trials_Rmax.csv` (`trial`, `Rmax_m`), then converts with
    [`imrax.rheometry.load_nondimensional`][]. The defaults $p_\infty = 101325$ Pa and
    $\rho = 998$ kg m⁻³ are the values the files were made with: they make the frames
    exactly 1 µs apart (`PROVENANCE.md`, section 5).

    !!! note

        The first two samples of every PAAm–alginate trial are negative (artefacts of
        the source), so `nonpositive="drop"` is the default here. `NaN` frames (3–5 at
        the start of PEG-8k trials, 45 in trial 03) are dropped by `nan="drop"`.

    **Arguments:**

    - `folder`: the material folder, e.g. `real_data_dir() / "bdt_yang" / "PEG8K_water"`.
    - `index`: the 1-based trial number (`1` reads `trial_01.csv`).
    - `p_inf`, `rho`: the scaling pressure [Pa] and density [kg m⁻³].
    - `nan`, `nonpositive`: as for [`imrax.rheometry.load_csv`][].

    **Returns:**

    A [`imrax.rheometry.RadiusData`][] with $t = 0$ at the peak, named
    `"<folder name>/trial_NN"`.

    **Raises:**

    `FileNotFoundError` if a file is missing; `ValueError` if `index` is not listed in
    `trials_Rmax.csv` (the message lists the trials found).
    """
    folder = pathlib.Path(folder)
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise ValueError(f"`index` must be an integer trial number, got {index!r}.")
    index = int(index)
    table_path = _check_file(folder / "trials_Rmax.csv")
    header, rows = _read_table(table_path)
    trials = _column(header, rows, "trial", "trial", table_path)
    rmax = _column(header, rows, "Rmax_m", "Rmax_m", table_path)
    found = [int(x) for x in trials if math.isfinite(x)]
    if index not in found:
        raise ValueError(
            f"`index`={index} is not a trial listed in '{table_path}'; trials found: "
            f"{found}: pass one of them."
        )
    R_max = float(rmax[found.index(index)])
    return load_nondimensional(
        folder / f"trial_{index:02d}.csv",
        R_max=R_max,
        p_inf=p_inf,
        rho=rho,
        nan=nan,
        nonpositive=nonpositive,
        name=f"{folder.name}/trial_{index:02d}",
    )


# --------------------------------------------------------------------------------------
# Real-data helpers


def real_data_dir() -> pathlib.Path | None:
    """Locate the real experimental records (`shared/data/real/`), without copying them.

    Looks, in order, at the environment variable `IMRAX_REAL_DATA` (a folder path), then
    for a folder `shared/data/real` beside this file or any of its parents (the repository
    lives beside `shared/`).

    **Returns:**

    The folder as a `pathlib.Path`, or `None` if it cannot be found (or if
    `IMRAX_REAL_DATA` is set but is not a folder).
    """
    env = os.environ.get("IMRAX_REAL_DATA")
    if env:
        p = pathlib.Path(env).expanduser()
        return p if p.is_dir() else None
    for parent in pathlib.Path(__file__).resolve().parents:
        candidate = parent / "shared" / "data" / "real"
        if candidate.is_dir():
            return candidate
    return None


def _parse_value(text: str):
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def load_meta(path) -> dict:
    """Read a `name,value,note` metadata file such as `softpa_franck_da/A_E2_002_meta.csv`.

    The note (third field) is free text and may contain unquoted commas; it is ignored.

    **Arguments:**

    - `path`: the metadata CSV.

    **Returns:**

    A `dict` from name to value: an `int` for integer text (e.g. `tloc1` = 60, a 1-based
    row number), a `float` for other numbers (`NaN` included; SI units as in the name,
    e.g. `Req_m`), otherwise the text.

    **Raises:**

    `FileNotFoundError` for a missing file; `ValueError` if the header does not start
    with `name,value` or a line has no value.
    """
    path = _check_file(path)
    out = {}
    with open(path, encoding="utf-8-sig") as f:
        lines = [line.strip() for line in f]
    lines = [(n, line) for n, line in enumerate(lines, start=1) if line]
    if not lines:
        raise ValueError(f"file '{path}' is empty: expected a `name,value[,note]` header.")
    header = [s.strip() for s in lines[0][1].split(",", 2)]
    if header[:2] != ["name", "value"]:
        raise ValueError(
            f"file '{path}' is not a metadata file: its header must start with "
            f"`name,value`, found {header}."
        )
    for lineno, line in lines[1:]:
        fields = [s.strip() for s in line.split(",", 2)]
        if len(fields) < 2 or not fields[0]:
            raise ValueError(
                f"file '{path}', line {lineno}: expected `name,value[,note]`, got {line!r}."
            )
        out[fields[0]] = _parse_value(fields[1])
    return out


_COLLAPSE_TABLE_COLUMNS = ("Rmax_m", "stretch_Rmax_over_Req", "t1_first_collapse_s")


def load_collapse_table(path) -> dict[str, np.ndarray]:
    r"""Read a per-experiment collapse table of `pa_pimr_zhu_2025` (no traces).

    **Arguments:**

    - `path`: e.g. `real_data_dir() / "pa_pimr_zhu_2025" / "pIMR_PA_05_Refined.csv"`.

    **Returns:**

    A `dict` of float64 numpy arrays, one entry per experiment: `"Rmax_m"` (maximum
    radius [m]), `"stretch_Rmax_over_Req"` ($R_\max / R_\text{eq}$ [-]) and
    `"t1_first_collapse_s"` (first collapse time [s]), plus any other columns of the
    file under their own names.

    **Raises:**

    `FileNotFoundError` for a missing file; `ValueError` if a required column is missing
    (listing the columns found) or a value is not a number.
    """
    path = _check_file(path)
    header, rows = _read_table(path)
    missing = [c for c in _COLLAPSE_TABLE_COLUMNS if c not in header]
    if missing:
        raise ValueError(
            f"file '{path}' lacks the column(s) {missing} of a collapse table; columns "
            f"found: {header}."
        )
    return {c: _column(header, rows, c, "column", path) for c in header}


# --------------------------------------------------------------------------------------
# Collapse finding and the free-oscillation window


def find_collapses(data: RadiusData, *, depth=0.5, prominence=0.02) -> np.ndarray:
    r"""Find the collapses (local minima of $R$) after the maximum radius.

    Host-side, on the frames with a positive weight. A frame $i$ after the frame of
    $R_\max$ is a collapse when

    1. it is a local minimum: lower than the frame before and than the next frame that
       differs from it (a flat bottom counts once, at its first frame);
    2. it is deep: $R_i <$ `depth` $\cdot R_\max$ (rejects wiggles near the peak);
    3. it is separated from the previous collapse by a rebound: between the two, $R$
       rises at least `prominence` $\cdot R_\max$ above the higher of the two minima;
       otherwise the two are one collapse, placed at the lower one (rejects a noisy
       double bottom);
    4. it is followed by a rebound of at least `prominence` $\cdot R_\max$ (rejects a
       dip cut off by the end of the record).

    On the soft-PA record `A_E2_002` this gives rows 60, 84, 97, 110, 123, 134 as the
    first six collapses, the `tloc1..6` of its metadata.

    **Arguments:**

    - `data`: the record.
    - `depth`: the largest collapse radius, as a fraction of $R_\max$.
    - `prominence`: the smallest rebound between collapses, as a fraction of $R_\max$.

    **Returns:**

    The collapse frame indices into `data` (0-based, increasing), as a numpy int array.
    """
    depth = _positive_scalar(depth, "depth", "-")
    prominence = _positive_scalar(prominence, "prominence", "-")
    frames = np.flatnonzero(np.asarray(data.weights) > 0)
    R = np.asarray(data.R, dtype=np.float64)[frames]
    n = R.size
    i_max = int(np.argmax(R))
    R_max = R[i_max]
    rise = prominence * R_max

    candidates = []
    i = i_max + 1
    while i < n - 1:
        if R[i] < R[i - 1]:
            j = i
            while j + 1 < n and R[j + 1] == R[i]:
                j += 1
            if j + 1 < n and R[j + 1] > R[i] and R[i] < depth * R_max:
                candidates.append(i)
            i = j + 1
        else:
            i += 1

    kept: list[int] = []
    for c in candidates:
        if kept:
            k = kept[-1]
            rebound = R[k : c + 1].max() - max(R[k], R[c])
            if rebound < rise:
                if R[c] < R[k]:
                    kept[-1] = c
                continue
        kept.append(c)
    if kept and R[kept[-1] :].max() - R[kept[-1]] < rise:
        kept.pop()
    return frames[np.asarray(kept, dtype=np.int64)]


def crop_free_oscillation(
    data: RadiusData,
    n_collapses: int | None = None,
    t_after_max=None,
    *,
    depth=0.5,
    prominence=0.02,
) -> RadiusData:
    r"""Crop a laser-induced cavitation record to its free oscillation.

    The window rule: a laser-induced bubble is driven (by the plasma) while it grows, and
    oscillates freely from its maximum radius on. So the window starts at the frame of
    $R_\max$ (inclusive; frames before it are removed), and ends at the last frame, or

    - at the `n_collapses`-th collapse after $R_\max$ (inclusive), the collapses being
      found by [`imrax.rheometry.find_collapses`][] (local minima deeper than
      `depth`$\cdot R_\max$ and separated by rebounds of at least
      `prominence`$\cdot R_\max$); and/or
    - at time $t_{R_\max}$ + `t_after_max`,

    whichever comes first. Times are not shifted: use `.shift(-data.t_Rmax)` for that.

    **Arguments:**

    - `data`: the record.
    - `n_collapses`: how many collapses to keep (`1` fits the first collapse only);
        `None` for no limit.
    - `t_after_max`: the longest time kept after $R_\max$ [s]; `None` for no limit.
    - `depth`, `prominence`: passed to [`imrax.rheometry.find_collapses`][].

    **Returns:**

    The cropped [`imrax.rheometry.RadiusData`][].

    **Raises:**

    `ValueError` if `n_collapses` is not a positive integer or exceeds the number of
    collapses found, if `t_after_max` is not a positive finite number, or if fewer than 5
    valid frames remain.
    """
    t = np.asarray(data.t, dtype=np.float64)
    R_masked = np.where(np.asarray(data.weights) > 0, np.asarray(data.R), -np.inf)
    i_max = int(np.argmax(R_masked))
    keep = np.zeros(t.shape, dtype=bool)
    keep[i_max:] = True
    if n_collapses is not None:
        if (
            isinstance(n_collapses, bool)
            or not isinstance(n_collapses, (int, np.integer))
            or n_collapses < 1
        ):
            raise ValueError(
                f"`n_collapses` must be a positive integer or None, got {n_collapses!r}."
            )
        collapses = find_collapses(data, depth=depth, prominence=prominence)
        if n_collapses > collapses.size:
            raise ValueError(
                f"`n_collapses`={n_collapses} but only {collapses.size} collapse(s) were "
                f"found after R_max in {data._label()}: pass n_collapses <= "
                f"{collapses.size}, or loosen `depth` / `prominence`."
            )
        keep[int(collapses[n_collapses - 1]) + 1 :] = False
    if t_after_max is not None:
        dt = _positive_scalar(t_after_max, "t_after_max", "s")
        keep &= t <= t[i_max] + dt
    return data._subset(
        keep,
        f"crop_free_oscillation(n_collapses={n_collapses!r}, t_after_max={t_after_max!r})",
    )
