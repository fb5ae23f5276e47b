"""Data-set loaders: the real records in `shared/data/real/` (read where they are, never
copied), their metadata and collapse tables, and the nondimensional trials of one lab."""

import math
import os
import pathlib
import re

import numpy as np

from ._formats import is_lab_ensemble
from .readers import _check_file, _column, _read_table, load_csv, load_nondimensional
from .records import NanPolicy, NonpositivePolicy, RadiusData

__all__ = [
    "load_bdt_yang_trial",
    "load_collapse_table",
    "load_meta",
    "load_record",
    "real_data_dir",
]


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


def load_meta(path: str | os.PathLike) -> dict:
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


def load_collapse_table(path: str | os.PathLike) -> dict[str, np.ndarray]:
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


def load_bdt_yang_trial(
    folder: str | os.PathLike,
    index: int,
    *,
    p_inf: float = 101325.0,
    rho: float = 998.0,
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


def load_record(
    path: str | os.PathLike,
    *,
    time_column: str = "t_s",
    radius_column: str = "R_m",
    time_unit: str = "s",
    radius_unit: str = "m",
    name: str | None = None,
) -> RadiusData:
    """Read one record file, whatever its format: the one entry point of `imrax fit`
    (single records, series records, laser records) and of the manifest reader.

    A nondimensional `bdt_yang` trial (`trial_NN.csv` with the columns `t_nondim,R_nondim`
    beside a `trials_Rmax.csv`) is read with [`imrax.rheometry.load_bdt_yang_trial`][]; a
    MATLAB file with [`imrax.rheometry.matfiles.load_mat_records`][] (one record: an
    ensemble's several are read with `imrax.rheometry.inputs.load_records`); a lab ensemble
    file (several traces, [`imrax.rheometry.lab_ensembles`][]) is refused, naming its
    reader; any other file is a CSV read with [`imrax.rheometry.load_csv`][].

    **Arguments:**

    - `path`: the record file.
    - `time_column`, `radius_column`, `time_unit`, `radius_unit`: as for
        [`imrax.rheometry.load_csv`][] (not used by a `bdt_yang` trial, which names its
        own columns and units).
    - `name`: the record's label (default: the file stem).

    **Returns:**

    A [`imrax.rheometry.RadiusData`][] in SI units.
    """
    p = pathlib.Path(path)
    from .matfiles import is_mat_file  # imports no reader: SciPy / h5py load when used

    if is_mat_file(p):
        from .matfiles import from_columns, load_mat_records

        recs = load_mat_records(
            p,
            **from_columns(time_column, radius_column, radius_unit),
            time_unit=time_unit,
            name=name,
        )
        if len(recs) != 1:
            raise ValueError(
                f"file '{p}' holds {len(recs)} records (an ensemble): read them with "
                "imrax.rheometry.matfiles.load_mat_records, or list them one by one."
            )
        return recs[0]
    m = re.fullmatch(r"trial_(\d+)\.csv", p.name)
    if m and (p.parent / "trials_Rmax.csv").exists():
        with open(p) as f:
            header = f.readline().strip().split(",")
        if header[:2] == ["t_nondim", "R_nondim"]:
            return load_bdt_yang_trial(p.parent, int(m.group(1)))
    if is_lab_ensemble(p):
        raise ValueError(
            f"'{path}' is a lab ensemble file (no header; traces separated by -1000 rows), "
            "not one record: fit it alone as a series (imrax fit FILE), or read its traces "
            "with imrax.rheometry.lab_ensembles.load_lab_ensemble."
        )
    return load_csv(
        path,
        time_column=time_column,
        radius_column=radius_column,
        time_unit=time_unit,
        radius_unit=radius_unit,
        name=name,
    )
