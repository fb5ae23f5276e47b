r"""Readers for the MATLAB files of the inertial-microcavitation codes (IMR-vanilla and its
descendants), in SI units.

Three layouts are read, from MATLAB v4/v5/v7 files (through SciPy) and v7.3 files (HDF5,
through h5py); both readers are the `mat` extra (`pip install 'imrax[mat]'`):

| layout | variables | read as |
|---|---|---|
| record | `Rnew` (radius), `t` (time) | one record; radius in m and time in s unless told |
| image analysis | `Rnew` in pixels with `CircleFitPar` / `CircleXY` (circle fits), no time | one record; needs the pixel size and the frame rate |
| ensemble | `R_nondim_All`, `t_nondim_All` (cells of K records, $R/R_\max$ and $t/t_c$), `RmaxList` | K records made dimensional |

**Which variables.** The radius is the variable named by `radius_variable`, else `Rnew`,
else `R`; the time is the one named by `time_variable`, else `t`. A file with none of them
is refused with the list of its variables. A radius of exactly 0 is the image analysis'
"no circle fitted" and reads as a missing frame (`NaN`, dropped by default).

**Ensembles.** Record $k$'s scale is `RmaxList[k]` (the files of `IMR_PRIME` hold one more
value than records when an experiment has no trace; only the first K are used; an empty cell
is skipped), in `radius_unit` (m by default), or `R_max=` [m] when given. The time scale is the Rayleigh one,
$t_c = R_\max \sqrt{\rho / p_\infty}$, so that

$$R = R_\text{nd} R_\max, \qquad t = t_\text{nd} R_\max \sqrt{\rho / p_\infty};$$

the files do not store $\rho$ and $p_\infty$ (998.2 kg/m^3 and 101325 Pa unless given).
With `frame_rate=` the time scale is instead taken from the frames: $t = t_\text{nd} /
\text{median}(\Delta t_\text{nd}) / f$, which needs no $\rho$, $p_\infty$ or $R_\max$ for the
time axis.
"""

from __future__ import annotations

import math
import os
import pathlib
from collections.abc import Sequence

import numpy as np

from .readers import _check_file
from .records import NanPolicy, NonpositivePolicy, RadiusData, _positive_scalar, _validate

__all__ = ["from_columns", "is_mat_file", "load_mat", "load_mat_records", "mat_layout", "read_mat"]

#: The radius and time variables looked for, in order, when none is named.
RADIUS_VARIABLES = ("Rnew", "R")
TIME_VARIABLES = ("t",)
#: Variables of the image analysis' circle fits: their presence marks radii in pixels.
CIRCLE_FIT_VARIABLES = ("CircleFitPar", "CircleXY")
ENSEMBLE_VARIABLES = ("R_nondim_All", "t_nondim_All")

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_TIME_UNITS = {"s": 1.0, "ms": 1e3, "us": 1e6}
_RADIUS_UNITS = {"m": 1.0, "mm": 1e3, "um": 1e6}


def _header(path: pathlib.Path) -> bytes:
    with open(path, "rb") as f:
        return f.read(520)


def is_mat_file(path: str | os.PathLike) -> bool:
    """Whether `path` is a MATLAB file: a `.mat` name, or the header of a v5/v7/v7.3 file."""
    p = pathlib.Path(path)
    if p.suffix.lower() == ".mat":
        return True
    try:
        head = _header(p)
    except OSError:
        return False
    return head.startswith(b"MATLAB ") and b"MAT-file" in head[:128]


def _is_v73(head: bytes) -> bool:
    return (
        head.startswith(b"MATLAB 7.3")
        or head[512:520] == _HDF5_SIGNATURE
        or head.startswith(_HDF5_SIGNATURE)
    )


def _require(module: str, path: pathlib.Path, version: str):
    """`module` imported, or the `ImportError` of the `mat` extra naming the file."""
    import importlib

    from .._extras import require

    require(f"file '{path}' (MATLAB {version})", "mat", module.split(".")[0])
    return importlib.import_module(module)


def _numeric(value) -> np.ndarray | None:
    """A numeric array as float64 (`None` for text, structs and other objects)."""
    a = np.asarray(value)
    if a.dtype.kind in "fiub":
        return a.astype(np.float64)
    return None


def _from_scipy(value):
    if isinstance(value, np.ndarray) and value.dtype == object:  # a cell array
        return [_from_scipy(v) for v in value.reshape(-1, order="F")]
    if isinstance(value, np.ndarray) and value.dtype.names:  # a struct
        return None
    if isinstance(value, np.ndarray) and value.dtype.kind == "U":
        return "".join(value.reshape(-1).tolist())
    return _numeric(value)


def _from_hdf5(h5, obj):
    cls = obj.attrs.get("MATLAB_class", b"")
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    if not hasattr(obj, "shape"):  # a group: a struct
        return None
    if obj.attrs.get("MATLAB_empty", 0):
        return np.zeros((0,), dtype=np.float64)
    if cls == "cell":
        refs = np.asarray(obj[()]).reshape(-1)  # HDF5 holds MATLAB's transpose: C order
        return [_from_hdf5(h5, h5[r]) for r in refs]
    if cls == "char":
        return "".join(chr(int(c)) for c in np.asarray(obj[()]).reshape(-1))
    return _numeric(obj[()])


def read_mat(path: str | os.PathLike) -> dict:
    """The variables of a MATLAB file.

    **Arguments:**

    - `path`: the `.mat` file (v4, v5, v7: SciPy; v7.3, HDF5: h5py).

    **Returns:**

    `{name: value}`: numeric arrays as float64 `numpy` arrays (MATLAB's shape), cell arrays
    as lists (in MATLAB's column-major order), text as `str`, structs as `None`.

    **Raises:**

    `FileNotFoundError` for a missing file; `ImportError` naming the `mat` extra when the
    reader is not installed; `ValueError` naming the file when it is not a MATLAB file.
    """
    path = _check_file(path)
    head = _header(path)
    if _is_v73(head):
        h5py = _require("h5py", path, "v7.3 (HDF5)")
        try:
            with h5py.File(path, "r") as h5:
                return {k: _from_hdf5(h5, h5[k]) for k in h5.keys() if not k.startswith("#")}
        except OSError as e:
            raise ValueError(
                f"file '{path}': not a readable MATLAB v7.3 (HDF5) file ({e}): check that it "
                "was saved completely, or save it again from MATLAB."
            ) from None
    sio = _require("scipy.io", path, "v5")
    try:
        raw = sio.loadmat(path, squeeze_me=False)
    except Exception as e:  # noqa: BLE001  SciPy raises ValueError, TypeError, ... on bad bytes
        raise ValueError(
            f"file '{path}' is not a MATLAB file SciPy can read ({type(e).__name__}: {e}): "
            "give a .mat file saved by MATLAB (or a CSV with the header t_s,R_m)."
        ) from None
    return {k: _from_scipy(v) for k, v in raw.items() if not k.startswith("__")}


def _vector(value) -> np.ndarray | None:
    """A vector (n x 1, 1 x n or n), else `None`."""
    if not isinstance(value, np.ndarray):
        return None
    if value.ndim == 1 or (value.ndim == 2 and min(value.shape) == 1):
        return value.reshape(-1)
    return None


def _describe(variables: dict) -> str:
    out = []
    for k, v in variables.items():
        if isinstance(v, np.ndarray):
            out.append(f"{k} ({'x'.join(str(n) for n in v.shape)})")
        elif isinstance(v, list):
            shapes = {x.shape for x in v if isinstance(x, np.ndarray)}
            inner = (
                f" {'x'.join(str(n) for n in shapes.pop())} arrays"
                if len(shapes) == 1 and len(v) == sum(isinstance(x, np.ndarray) for x in v)
                else ""
            )
            out.append(f"{k} (cell of {len(v)}{inner})")
        else:
            out.append(f"{k} ({'text' if isinstance(v, str) else 'struct'})")
    return ", ".join(out) if out else "none"


def mat_layout(variables: dict) -> str | None:
    """The layout of a MATLAB file's variables: `"ensemble"`, `"image"`, `"record"`, or
    `None` when none of them (see the module's table)."""
    if all(k in variables for k in ENSEMBLE_VARIABLES):
        return "ensemble"
    if any(k in variables for k in RADIUS_VARIABLES):
        if any(k in variables for k in CIRCLE_FIT_VARIABLES) and not any(
            k in variables for k in TIME_VARIABLES
        ):
            return "image"
        return "record"
    return None


def _pick(variables: dict, name: str | None, defaults: Sequence[str], what: str, option: str, path):
    """The vector of the variable `name`, or of the first of `defaults` present (`None` if
    none is and `name` is not given)."""
    if name is not None:
        if name not in variables:
            raise ValueError(
                f"file '{path}' has no variable {name!r} ({option}); its variables: "
                f"{_describe(variables)}: pass {option}= one of them (imrax fit "
                f"--{what}-column NAME)."
            )
        found = name
    else:
        found = next((k for k in defaults if k in variables), None)
        if found is None:
            return None, None
    v = _vector(variables[found])
    if v is None:
        raise ValueError(
            f"file '{path}': the {what} variable {found!r} is not a numeric vector "
            f"({_describe({found: variables[found]})}): pass {option}= the {what} vector's "
            f"name (imrax fit --{what}-column NAME)."
        )
    return v, found


def _unit_divisor(unit: str, table: dict, argname: str) -> float:
    if unit not in table:
        raise ValueError(
            f"`{argname}`={unit!r} is not a known unit: use one of "
            f"{', '.join(repr(u) for u in table)}."
        )
    return table[unit]


def _frames(n: int, frame_rate, path, why: str) -> np.ndarray:
    if frame_rate is None:
        raise ValueError(
            f"file '{path}' {why}: pass the camera's frame rate (frame_rate= in Hz; "
            "imrax fit --frame-rate, e.g. 2e6)."
        )
    return np.arange(n, dtype=np.float64) / _positive_scalar(frame_rate, "frame_rate", "Hz")


def _no_fit_as_nan(R: np.ndarray) -> np.ndarray:
    return np.where(R == 0.0, np.nan, R)


def _record(t, R, *, path, name, nan, nonpositive, t_label, R_label) -> RadiusData:
    t, R, w = _validate(
        np.asarray(t, dtype=np.float64),
        _no_fit_as_nan(np.asarray(R, dtype=np.float64)),
        None,
        nan=nan,
        nonpositive=nonpositive,
        t_label=t_label,
        R_label=R_label,
        w_label="`weights`",
        where=f" in file '{path}'",
        row=lambda i: f"frame {i + 1}",
    )
    return RadiusData(t, R, w, name=name, source=str(path))


def load_mat(
    path: str | os.PathLike,
    *,
    radius_variable: str | None = None,
    time_variable: str | None = None,
    radius_unit: str | None = None,
    time_unit: str = "s",
    pixel_size=None,
    frame_rate=None,
    nan: NanPolicy = "drop",
    nonpositive: NonpositivePolicy = "error",
    name: str | None = None,
) -> RadiusData:
    """Load one record from a MATLAB file (the record or image-analysis layout).

    **Arguments:**

    - `path`: the `.mat` file.
    - `radius_variable`, `time_variable`: the variables to read (default: the module's
        rule, `Rnew` or `R`, and `t`).
    - `radius_unit`: `"m"`, `"mm"` or `"um"` (default m; the image layout's radii are
        pixels: give `pixel_size`).
    - `time_unit`: `"s"`, `"ms"` or `"us"`.
    - `pixel_size`: the side of one pixel [m]: the radii are then pixels.
    - `frame_rate`: frames per second [Hz], for a file with no time variable (frame $i$ at
        $i / f$).
    - `nan`, `nonpositive`, `name`: as for [`imrax.rheometry.load_csv`][].

    **Returns:**

    A [`imrax.rheometry.RadiusData`][] in SI units.

    **Raises:**

    As [`imrax.rheometry.matfiles.read_mat`][]; `ValueError` naming the file, the variable
    and the fix for an ensemble file (read it with `load_mat_records`), no radius variable,
    radii in pixels without `pixel_size`, no time without `frame_rate`, and what
    [`imrax.rheometry.load_csv`][] rejects.
    """
    path = pathlib.Path(path)
    variables = read_mat(path)
    layout = mat_layout(variables)
    if layout == "ensemble" and radius_variable is None:
        raise ValueError(
            f"file '{path}' is an ensemble ({', '.join(ENSEMBLE_VARIABLES)}): read it with "
            "load_mat_records (imrax fit reads it as a series of records)."
        )
    return _load_record(
        variables,
        layout,
        path,
        radius_variable=radius_variable,
        time_variable=time_variable,
        radius_unit=radius_unit,
        time_unit=time_unit,
        pixel_size=pixel_size,
        frame_rate=frame_rate,
        nan=nan,
        nonpositive=nonpositive,
        name=path.stem if name is None else name,
    )


def _load_record(
    variables,
    layout,
    path,
    *,
    radius_variable,
    time_variable,
    radius_unit,
    time_unit,
    pixel_size,
    frame_rate,
    nan,
    nonpositive,
    name,
) -> RadiusData:
    R, R_name = _pick(
        variables, radius_variable, RADIUS_VARIABLES, "radius", "radius_variable", path
    )
    if R is None:
        raise ValueError(
            f"file '{path}' holds no radius record (no variable "
            f"{' or '.join(RADIUS_VARIABLES)}, and no ensemble {' and '.join(ENSEMBLE_VARIABLES)}); "
            f"its variables: {_describe(variables)}: name the radius vector with "
            "radius_variable= (imrax fit --radius-column), or export the record as a CSV "
            "with the header t_s,R_m."
        )
    t, t_name = _pick(variables, time_variable, TIME_VARIABLES, "time", "time_variable", path)
    if pixel_size is not None:
        if radius_unit not in (None, "px"):
            raise ValueError(
                f"`pixel_size` makes the radii of '{path}' pixels, but radius_unit="
                f"{radius_unit!r}: drop one of them."
            )
        R = R * _positive_scalar(pixel_size, "pixel_size", "m")
    elif layout == "image" and radius_unit in (None, "px"):
        raise ValueError(
            f"file '{path}' is image-analysis output ({R_name} in pixels, with circle fits "
            f"{', '.join(k for k in CIRCLE_FIT_VARIABLES if k in variables)}) and holds no "
            "pixel size: pass pixel_size= in m (imrax fit --pixel-size, e.g. 1.6e-6)."
        )
    else:
        R = R / _unit_divisor(radius_unit or "m", _RADIUS_UNITS, "radius_unit")
    if t is None:
        t = _frames(
            len(R), frame_rate, path, f"holds no time variable ({' or '.join(TIME_VARIABLES)})"
        )
        t_name = "frame_rate"
    else:
        if frame_rate is not None:
            raise ValueError(
                f"file '{path}' holds its frame times ({t_name}): drop frame_rate (or name "
                "another time variable)."
            )
        t = t / _unit_divisor(time_unit, _TIME_UNITS, "time_unit")
    if t.shape != R.shape:
        raise ValueError(
            f"file '{path}': the time {t_name!r} has {t.size} frames and the radius "
            f"{R_name!r} {R.size}: name a matching pair with time_variable= and "
            "radius_variable=."
        )
    return _record(
        t,
        R,
        path=path,
        name=name,
        nan=nan,
        nonpositive=nonpositive,
        t_label=f"the time {t_name!r}",
        R_label=f"the radius {R_name!r}",
    )


def _ensemble(
    variables,
    path,
    *,
    R_max,
    radius_unit,
    p_inf,
    rho,
    frame_rate,
    nan,
    nonpositive,
    name,
) -> list[RadiusData]:
    R_cells, t_cells = variables["R_nondim_All"], variables["t_nondim_All"]
    if not isinstance(R_cells, list) or not isinstance(t_cells, list):
        raise ValueError(
            f"file '{path}': R_nondim_All and t_nondim_All must be cell arrays (one record "
            "per cell), got " + _describe({k: variables[k] for k in ENSEMBLE_VARIABLES}) + "."
        )
    if len(R_cells) != len(t_cells):
        raise ValueError(
            f"file '{path}': R_nondim_All has {len(R_cells)} cells and t_nondim_All "
            f"{len(t_cells)}: the file is inconsistent; export the records one by one."
        )
    K = len(R_cells)
    if R_max is None:
        listed = _vector(variables.get("RmaxList"))
        if listed is None:
            raise ValueError(
                f"file '{path}' holds nondimensional records (R/R_max) without their scales "
                "(no RmaxList): pass each record's R_max in m (R_max=[...]; imrax fit --rmax "
                "R1,R2,...)."
            )
        if listed.size < K:
            raise ValueError(
                f"file '{path}': RmaxList has {listed.size} values for {K} records: pass "
                "each record's R_max in m (R_max=[...]; imrax fit --rmax R1,R2,...)."
            )
        scales = listed[:K] / _unit_divisor(radius_unit or "m", _RADIUS_UNITS, "radius_unit")
        scale_label = "RmaxList"
    else:
        given = np.asarray(R_max, dtype=np.float64).reshape(-1)
        if given.size not in (1, K):
            raise ValueError(
                f"file '{path}' holds {K} records (cells), but R_max has {given.size} values: "
                "give one R_max in m per record, or one for all."
            )
        scales = np.broadcast_to(given, (K,)).copy()
        scale_label = "R_max"
    time_scale = 0.0  # sqrt(rho / p_inf) [s/m], without a frame rate
    if frame_rate is None:
        time_scale = math.sqrt(
            _positive_scalar(rho, "rho", "kg/m^3") / _positive_scalar(p_inf, "p_inf", "Pa")
        )
    else:
        _positive_scalar(frame_rate, "frame_rate", "Hz")
    out = []
    for k, (R_nd, t_nd) in enumerate(zip(R_cells, t_cells)):
        R_nd, t_nd = _vector(R_nd), _vector(t_nd)
        label = f"{name}[{k + 1}]"
        if R_nd is None or t_nd is None or (R_nd.size == 0 and t_nd.size == 0):
            continue  # an empty cell: an experiment with no trace
        s = float(scales[k])
        if not (math.isfinite(s) and s > 0):
            raise ValueError(
                f"file '{path}', record {k + 1}: {scale_label}[{k + 1}] = {s:g} is not a "
                "positive radius: pass each record's R_max in m (imrax fit --rmax)."
            )
        if frame_rate is None:
            t = t_nd * s * time_scale
        else:
            steps = np.diff(t_nd[np.isfinite(t_nd)])
            t = t_nd / float(np.median(steps)) / float(frame_rate)
        out.append(
            _record(
                t,
                R_nd * s,
                path=path,
                name=label,
                nan=nan,
                nonpositive=nonpositive,
                t_label=f"t_nondim_All{{{k + 1}}}",
                R_label=f"R_nondim_All{{{k + 1}}}",
            )
        )
    if not out:
        raise ValueError(f"file '{path}': every cell of R_nondim_All is empty: no record to fit.")
    return out


def from_columns(time_column: str, radius_column: str, radius_unit: str) -> dict:
    """The MATLAB reader's options for the CSV reader's (`imrax fit`'s) column options: its
    defaults (`t_s`, `R_m`, radius in m) name no variable and no unit, so that the layout's
    rule chooses (the image layout's radii are pixels); other names are the variables.

    **Returns:** `{"time_variable", "radius_variable", "radius_unit"}` for
    [`imrax.rheometry.matfiles.load_mat_records`][].
    """
    return {
        "time_variable": None if time_column == "t_s" else time_column,
        "radius_variable": None if radius_column == "R_m" else radius_column,
        "radius_unit": None if radius_unit == "m" else radius_unit,
    }


def load_mat_records(
    path: str | os.PathLike,
    *,
    radius_variable: str | None = None,
    time_variable: str | None = None,
    radius_unit: str | None = None,
    time_unit: str = "s",
    pixel_size=None,
    frame_rate=None,
    R_max=None,
    p_inf=101325.0,
    rho=998.2,
    nan: NanPolicy = "drop",
    nonpositive: NonpositivePolicy = "error",
    name: str | None = None,
) -> list[RadiusData]:
    """Load every record of a MATLAB file: one for the record and image layouts, K for an
    ensemble.

    **Arguments:**

    - `path`, `radius_variable`, `time_variable`, `radius_unit`, `time_unit`,
        `pixel_size`, `frame_rate`, `nan`, `nonpositive`: as for
        [`imrax.rheometry.matfiles.load_mat`][] (an ensemble uses `frame_rate` for its
        time scale, see the module's text).
    - `R_max`: an ensemble's scales [m], one per record or one for all (default the
        file's `RmaxList`).
    - `p_inf`, `rho`: an ensemble's time scale $R_\\max\\sqrt{\\rho/p_\\infty}$ [Pa,
        kg m⁻³].
    - `name`: the label (default the file stem; an ensemble's records are `name[k]`,
        k from 1 as in MATLAB).

    **Returns:**

    A list of [`imrax.rheometry.RadiusData`][] in SI units.

    **Raises:**

    As [`imrax.rheometry.matfiles.load_mat`][]; for an ensemble, `ValueError` naming the
    missing scales (no `RmaxList` and no `R_max`, or too few values).
    """
    path = pathlib.Path(path)
    variables = read_mat(path)
    layout = mat_layout(variables)
    stem = path.stem if name is None else name
    if layout == "ensemble" and radius_variable is None:
        return _ensemble(
            variables,
            path,
            R_max=R_max,
            radius_unit=radius_unit,
            p_inf=p_inf,
            rho=rho,
            frame_rate=frame_rate,
            nan=nan,
            nonpositive=nonpositive,
            name=stem,
        )
    if R_max is not None:
        raise ValueError(
            f"file '{path}' is one dimensional record: R_max is for nondimensional "
            "ensembles; drop it."
        )
    return [
        _load_record(
            variables,
            layout,
            path,
            radius_variable=radius_variable,
            time_variable=time_variable,
            radius_unit=radius_unit,
            time_unit=time_unit,
            pixel_size=pixel_size,
            frame_rate=frame_rate,
            nan=nan,
            nonpositive=nonpositive,
            name=stem,
        )
    ]
