"""Readers: radius records from CSV files (dimensional or nondimensional), in SI units.

Every reader validates what it reads (see `imrax.rheometry.records`) and raises one
`ValueError` naming the file, the column or the row, and the fix.
"""

import csv
import math
import os
import pathlib

import numpy as np

from .records import (
    _PIXEL_UNIT,
    _RADIUS_UNITS,
    _TIME_UNITS,
    CombinePolicy,
    NanPolicy,
    NonpositivePolicy,
    RadiusData,
    _check_choice,
    _positive_scalar,
    _validate,
)

__all__ = ["load_csv", "load_nondimensional"]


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
    try:
        return _read_rows(path)
    except (UnicodeDecodeError, csv.Error) as e:
        raise ValueError(
            f"file '{path}' is not a text CSV ({e}): give a CSV with the header t_s,R_m, or a "
            "MATLAB .mat record (read by the `mat` extra: pip install 'imrax[mat]')."
        ) from None


def _read_rows(path: pathlib.Path) -> tuple[list[str], list[list[str]]]:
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


def _read_radius(header, rows, radius_column, combine, path) -> tuple[np.ndarray, str]:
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
            f"`radius_column` must be a column name or a tuple of two names, got {radius_column!r}."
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
    path: str | os.PathLike,
    *,
    time_column: str = "t_s",
    radius_column: str | tuple[str, str] = "R_m",
    time_unit: str = "s",
    radius_unit: str = "m",
    pixel_size: float | None = None,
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
    return RadiusData(t, R, w, name=path.stem if name is None else name, source=str(path))


def load_nondimensional(
    path: str | os.PathLike,
    *,
    R_max: float,
    p_inf: float = 101325.0,
    rho: float = 998.2,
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
