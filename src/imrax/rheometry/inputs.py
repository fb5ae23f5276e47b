"""What `imrax fit` takes as input: record files of any format, folders of them and glob
patterns, each file read by the reader of its format into one or more records.

**Paths.** A folder stands for the record files in it (`.csv` and `.mat`, sorted by name),
or for its series manifest when it holds one (a CSV with a `file` column); a path that does
not exist and holds `*`, `?` or `[` is a glob pattern (its matches, sorted). A file is
read by the first reader of `READERS` that takes it:

| reader | takes | records |
|---|---|---|
| `mat` | a `.mat` name or a MATLAB header | one (record, image analysis) or K (an ensemble): [`imrax.rheometry.matfiles`][] |
| `csv` | anything else | one: [`imrax.rheometry.load_record`][] (a CSV, or a `bdt_yang` trial) |

A new format is one more `Reader` in `READERS`, before `csv`.
"""

from __future__ import annotations

import glob
import os
import pathlib
from collections.abc import Callable, Sequence
from typing import NamedTuple

from .records import RadiusData

__all__ = ["OPTIONS", "READERS", "Reader", "expand_inputs", "load_records", "reader_for"]

_RECORD_SUFFIXES = (".csv", ".mat")


class Reader(NamedTuple):
    """A record-file format: its name, whether it takes a file, and how it reads one.

    **Arguments:**

    - `name`: the format's name (in messages).
    - `takes`: `takes(path) -> bool`.
    - `read`: `read(path, options) -> list[RadiusData]`; `options` is the dict of every
        option of `OPTIONS`, as [`imrax.rheometry.inputs.load_records`][] completes it.
    """

    name: str
    takes: Callable[[pathlib.Path], bool]
    read: Callable[[pathlib.Path, dict], list[RadiusData]]


#: The reading options of `load_records` and their defaults (those of the CSV reader).
OPTIONS = {
    "time_column": "t_s",
    "radius_column": "R_m",
    "time_unit": "s",
    "radius_unit": "m",
    "pixel_size": None,
    "frame_rate": None,
    "R_max": None,
    "p_inf": 101325.0,
    "rho": 998.2,
    "name": None,
}


def _read_mat(path, o: dict) -> list[RadiusData]:
    from .matfiles import from_columns, load_mat_records

    return load_mat_records(
        path,
        **from_columns(o["time_column"], o["radius_column"], o["radius_unit"]),
        time_unit=o["time_unit"],
        pixel_size=o["pixel_size"],
        frame_rate=o["frame_rate"],
        R_max=o["R_max"],
        p_inf=o["p_inf"],
        rho=o["rho"],
        name=o["name"],
    )


def _read_csv(path, o: dict) -> list[RadiusData]:
    from .datasets import load_record
    from .readers import load_csv

    for option in ("frame_rate", "R_max"):
        if o[option] is not None:
            raise ValueError(
                f"file '{path}' is a CSV record: {option} is for MATLAB files (a CSV names "
                "its times and radii in columns); drop it."
            )
    columns = {k: o[k] for k in ("time_column", "radius_column", "time_unit", "name")}
    if o["pixel_size"] is not None:
        return [load_csv(path, radius_unit="px", pixel_size=o["pixel_size"], **columns)]
    # a CSV record, or a nondimensional bdt_yang trial: the one-record entry point
    return [load_record(path, radius_unit=o["radius_unit"], **columns)]


def _is_mat(path: pathlib.Path) -> bool:
    from .matfiles import is_mat_file

    return is_mat_file(path)


#: The readers, in the order they are tried (see the module's table).
READERS: tuple[Reader, ...] = (
    Reader("mat", _is_mat, _read_mat),
    Reader("csv", lambda path: True, _read_csv),
)


def reader_for(path: str | os.PathLike) -> Reader:
    """The first reader of `READERS` that takes the file at `path`."""
    p = pathlib.Path(path)
    return next(r for r in READERS if r.takes(p))


def load_records(path: str | os.PathLike, **options) -> list[RadiusData]:
    """Read the records of one file, with the reader of its format.

    **Arguments:**

    - `path`: the record file.
    - `options`: `time_column`, `radius_column` (for a MATLAB file: the variables, when
        not the CSV defaults `t_s`, `R_m`), `time_unit`, `radius_unit`, `pixel_size`,
        `frame_rate`, `R_max`, `p_inf`, `rho` (an ensemble's scales) and `name`.

    **Returns:**

    A list of [`imrax.rheometry.RadiusData`][] in SI units (one per record).
    """
    from .readers import _check_file

    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise TypeError(f"load_records: unknown options {unknown}; known: {sorted(OPTIONS)}")
    p = _check_file(path)
    return reader_for(p).read(p, {**OPTIONS, **options})


def _is_manifest(path: pathlib.Path) -> bool:
    from .series import is_manifest

    return path.suffix.lower() == ".csv" and is_manifest(path)


def expand_inputs(items: Sequence[str]) -> list[str]:
    """The files that input paths stand for (see the module's text).

    **Arguments:**

    - `items`: files, folders and glob patterns.

    **Returns:**

    The files, in order (a folder's and a pattern's sorted by name).

    **Raises:**

    `FileNotFoundError` naming a path that does not exist and a pattern that matches
    nothing; `ValueError` for a folder with no record file.
    """
    out: list[str] = []
    for item in items:
        p = pathlib.Path(item)
        if p.is_dir():
            files = sorted(
                q for q in p.iterdir() if q.is_file() and q.suffix.lower() in _RECORD_SUFFIXES
            )
            manifests = [q for q in files if _is_manifest(q)]
            if len(manifests) == 1:
                out.append(str(manifests[0]))
                continue
            if manifests:
                raise ValueError(
                    f"folder '{p}' holds {len(manifests)} series manifests "
                    f"({', '.join(q.name for q in manifests)}): give the one to fit."
                )
            if not files:
                raise ValueError(
                    f"folder '{p}' holds no record file (.csv or .mat): give a record file, "
                    "a folder of them, or a glob pattern such as 'records/*.mat'."
                )
            out.extend(str(q) for q in files)
        elif not p.exists() and any(c in item for c in "*?["):
            matches = sorted(m for m in glob.glob(os.path.expanduser(item)) if os.path.isfile(m))
            if not matches:
                raise FileNotFoundError(
                    f"no file matches the pattern '{item}': check the folder and the pattern "
                    "(quote it so that the shell passes it on, e.g. 'Ag0.5/*.mat')."
                )
            out.extend(matches)
        else:
            out.append(item)
    return out
