r"""The lab's ensemble files: many bubbles' traces concatenated in one headerless CSV.

The Michigan histotripsy and laser experiments (`shared/data/real/agarose_michigan_prime/`,
its `README.md`) are shared as one file per material: rows `time, radius` (and, in the
`wTimeError` variant, a third column: the frame time's uncertainty), no header, the traces
one after another with a row of `-1000` in every column between them. Some files start
with a row `inf,inf`; the time-shifted variants start each trace with an `R = 0` row (the
inception mark, not a measured radius); a few traces repeat a frame (the same time twice);
some have 2 frames.

[`imrax.rheometry.lab_ensembles.load_lab_ensemble`][] reads such a file as it is and
returns its traces as the records of one series
([`imrax.rheometry.series.SeriesRecord`][], SI units), with a note for everything it did:

- a row of `-1000` in every column ends a trace;
- a row with a non-finite value (`inf`, `nan`) is dropped;
- a frame whose radius is not above $10^{-6}$ of the file's largest radius (the files'
  `R = 0` inception rows; one is written `1.3e-321`) is dropped;
- a repeated frame (the same time twice in a row of one trace) is merged into one frame at
  the mean radius (and the mean time uncertainty), the trace and the radii named;
- a lone row between two separators (or before the first: the time-shifted files start
  with one) is dropped and not counted as a trace;
- a trace with fewer than `min_frames` frames left is skipped, by name;
- times that go backwards inside a trace are an error naming the line.

**The unit rule** (the files carry no header, so no unit): unless `time_unit` /
`radius_unit` are given, the time unit is `"us"` when the file's time span (largest minus
smallest frame time) is at least 1, `"s"` when it is at most $10^{-2}$ (no camera record of a
bubble lasts 10 ms), and an error asking for `time_unit` in between; the radius unit is
`"um"` when the largest radius is at least 2 (no bubble is 2 m across, and a filmed bubble
is larger than 2 um), `"m"` when it is at most $10^{-2}$, and an error asking for
`radius_unit` in between (a file of $R/R_\max$, such as `normdRTdata/`, is not a radius
record). Given
units are checked against the same bounds (a span of more than 10 ms or a radius of more
than 1 cm after conversion is refused, naming the argument). The lab's files all read as
us and um.

A trace is named `<file stem>-<k>`, $k$ its position in the file (1-based, skipped traces
counted), so a name points at the same trace whatever is skipped. Each record's
`metadata` holds `trace` ($k$), `line` (the file line of its first row) and, for the
`wTimeError` variant, `t_error_s` (the per-frame time uncertainty [s], a tuple).
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib

import numpy as np

from ._formats import _numbers
from ._formats import is_lab_ensemble as is_lab_ensemble
from .records import _MIN_VALID_FRAMES, _RADIUS_UNITS, _TIME_UNITS, from_arrays
from .series import SeriesRecord, check_amplitudes

__all__ = ["LabEnsemble", "is_lab_ensemble", "load_lab_ensemble", "SEPARATOR"]

#: The value that fills a separator row between two traces.
SEPARATOR = -1000.0

#: The pulse amplitude [Pa] given to every trace unless told otherwise: the paper's nominal
#: peak focal pressure of the histotripsy array (Mancia et al. 2021).
NOMINAL_AMPLITUDE = -24e6

# A radius at or below this fraction of the file's largest radius marks "no radius".
_ZERO_RADIUS = 1e-6
# Plausibility bounds of the unit rule, in SI after conversion.
_MAX_SPAN_S = 1e-2
_MAX_RADIUS_M = 1e-2


@dataclasses.dataclass(frozen=True)
class LabEnsemble:
    """The traces of one lab ensemble file, and what the reader did with them.

    **Fields:**

    - `records`: the kept traces, [`imrax.rheometry.series.SeriesRecord`][]s (SI units),
      in file order; each one's `amplitude` is the reader's `amplitude`.
    - `notes`: one line per thing done (rows dropped, frames merged, traces skipped, the
      units and how they were chosen).
    - `skipped`: the names of the traces skipped as too short.
    - `n_traces`: the number of traces found in the file (kept and skipped).
    - `time_unit`, `radius_unit`: the file's units (given, or found by the unit rule).
    - `source`: the file's path.
    """

    records: list[SeriesRecord]
    notes: list[str]
    skipped: list[str]
    n_traces: int
    time_unit: str
    radius_unit: str
    source: str

    def __len__(self) -> int:
        """The number of kept traces."""
        return len(self.records)


def _rows(path: pathlib.Path) -> list[tuple[int, list[str]]]:
    with open(path, encoding="utf-8-sig") as f:
        return [
            (n, [s.strip() for s in line.split(",")])
            for n, line in enumerate(f, start=1)
            if line.strip()
        ]


def _unit(given: str | None, value: float, *, kind: str, units: dict, big: str, small: str) -> str:
    """The unit of a column: `given`, or the unit rule's choice from `value` (the time
    span, or the largest radius, in the file's unit)."""
    arg = f"{kind}_unit"
    bound, lo_rule, hi_rule = (
        (_MAX_SPAN_S, 1.0, "time span")
        if kind == "time"
        else (_MAX_RADIUS_M, 2.0, "largest radius")
    )
    if given is not None:
        if given not in units:
            raise ValueError(
                f"`{arg}`={given!r} is not a known unit: use one of "
                f"{', '.join(repr(u) for u in units)}."
            )
        if value / units[given] > bound:
            raise ValueError(
                f"`{arg}`={given!r} makes the file's {hi_rule} {value / units[given]:.3g} "
                f"{small}, more than {bound:g} {small}: the file is not in {given}; "
                f"pass {arg}={big!r} (or leave it out to apply the unit rule)."
            )
        return given
    if value >= lo_rule:
        return big
    if value <= bound:
        return small
    raise ValueError(
        f"the file's {hi_rule} is {value:g}, which the unit rule reads neither as {big} "
        f"(at least {lo_rule:g}) nor as {small} (at most {bound:g}): pass `{arg}`."
    )


def load_lab_ensemble(
    path: str | os.PathLike,
    *,
    amplitude: float = NOMINAL_AMPLITUDE,
    time_unit: str | None = None,
    radius_unit: str | None = None,
    min_frames: int = _MIN_VALID_FRAMES,
) -> LabEnsemble:
    """Read a lab ensemble file (concatenated traces) as the records of one series.

    The format, the cleaning steps and the unit rule are in this module's description.

    **Arguments:**

    - `path`: the CSV file.
    - `amplitude`: the pulse amplitude [Pa] of every trace (the files do not say it);
      default the paper's nominal -24 MPa.
    - `time_unit`: `"s"`, `"ms"` or `"us"`; default `None`: the unit rule.
    - `radius_unit`: `"m"`, `"mm"` or `"um"`; default `None`: the unit rule.
    - `min_frames`: traces with fewer frames (after cleaning) are skipped with a note; at
      least 5 (a record's minimum).

    **Returns:** a [`imrax.rheometry.lab_ensembles.LabEnsemble`][].

    **Raises:** `FileNotFoundError` for a missing file; `ValueError` naming the file and
    line for an empty file, a row that is not 2 or 3 numbers, rows of different widths,
    times going backwards inside a trace, units the rule cannot decide or given units
    that make the values implausible, or no trace long enough to keep.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No ensemble file at '{path}': check the path.")
    if not isinstance(min_frames, int) or min_frames < _MIN_VALID_FRAMES:
        raise ValueError(
            f"`min_frames` must be an integer of at least {_MIN_VALID_FRAMES} (a record's "
            f"minimum), got {min_frames!r}."
        )
    check_amplitudes(np.asarray([amplitude], dtype=np.float64), ["`amplitude`"])
    where = f"ensemble file '{path}'"
    rows = _rows(path)
    if not rows:
        raise ValueError(
            f"{where} is empty: expected rows 'time, radius' with a row of {SEPARATOR:g} "
            "between traces."
        )
    width = None
    parsed: list[tuple[int, list[float]]] = []
    for n, fields in rows:
        values = _numbers(fields)
        if values is None or len(values) not in (2, 3):
            raise ValueError(
                f"{where}, line {n}: {','.join(fields)!r} is not 2 or 3 numbers "
                "(time, radius[, time uncertainty]): a lab ensemble file has no header; "
                "for a record with a header t_s,R_m use load_csv."
            )
        if width is None:
            width = len(values)
        elif len(values) != width:
            raise ValueError(
                f"{where}, line {n}: {len(values)} columns where the file's first row has "
                f"{width}: every row must have the same columns."
            )
        parsed.append((n, values))
    assert width is not None

    notes: list[str] = []
    # Split into traces of (line, values) rows, dropping non-finite rows.
    traces: list[list[tuple[int, list[float]]]] = [[]]
    dropped_nonfinite = []
    for n, v in parsed:
        if all(x == SEPARATOR for x in v):
            traces.append([])
        elif not all(math.isfinite(x) for x in v):
            dropped_nonfinite.append(n)
        else:
            traces[-1].append((n, v))
    if dropped_nonfinite:
        notes.append(
            f"dropped {len(dropped_nonfinite)} row(s) with a non-finite value (line(s) "
            f"{_lines(dropped_nonfinite)})"
        )
    finite = [v for tr in traces for _, v in tr]
    if not finite:
        raise ValueError(f"{where} holds no finite frame: nothing to read.")
    t_all = np.array([v[0] for v in finite])
    R_all = np.array([v[1] for v in finite])
    R_big = float(np.max(R_all))
    # Drop "no radius" frames, then empty traces (e.g. a lone inception row before the
    # first separator).
    dropped_zero = []
    for tr in traces:
        keep = [(n, v) for n, v in tr if v[1] > _ZERO_RADIUS * R_big]
        dropped_zero += [n for n, v in tr if v[1] <= _ZERO_RADIUS * R_big]
        tr[:] = keep
    if dropped_zero:
        notes.append(
            f"dropped {len(dropped_zero)} frame(s) with no radius (R <= {_ZERO_RADIUS:g} of "
            f"the largest; line(s) {_lines(dropped_zero)})"
        )
    lone = [tr[0][0] for tr in traces if len(tr) == 1]
    if lone:
        notes.append(
            f"dropped {len(lone)} lone row(s) between separators, not counted as traces "
            f"(line(s) {_lines(lone)}; the time-shifted files start with one)"
        )
    traces = [tr for tr in traces if len(tr) > 1]

    kept = [v for tr in traces for _, v in tr]
    span = float(np.ptp([v[0] for v in kept])) if kept else float(np.ptp(t_all))
    R_big = float(max(v[1] for v in kept)) if kept else R_big
    how_t = "given" if time_unit is not None else "by the unit rule"
    how_R = "given" if radius_unit is not None else "by the unit rule"
    t_unit = _unit(time_unit, span, kind="time", units=_TIME_UNITS, big="us", small="s")
    R_unit = _unit(radius_unit, R_big, kind="radius", units=_RADIUS_UNITS, big="um", small="m")
    t_div, R_div = _TIME_UNITS[t_unit], _RADIUS_UNITS[R_unit]
    notes.insert(
        0,
        f"{len(traces)} trace(s); time in {t_unit} ({how_t}: span {span:g}), radius in "
        f"{R_unit} ({how_R}: largest {R_big:g})",
    )

    stem = path.stem
    digits = max(2, len(str(len(traces))))
    records: list[SeriesRecord] = []
    skipped: list[str] = []
    for k, tr in enumerate(traces, start=1):
        name = f"{stem}-{k:0{digits}d}"
        lines = [n for n, _ in tr]
        arr = np.array([v for _, v in tr], dtype=np.float64)
        t, R = arr[:, 0], arr[:, 1]
        err = arr[:, 2] if width == 3 else None
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise ValueError(
                f"{where}, line {lines[i]} (trace {name}): time {t[i]:g} {t_unit} comes "
                f"after {t[i - 1]:g} {t_unit} on line {lines[i - 1]}: times must increase "
                f"within a trace (is a separator row of {SEPARATOR:g} missing?)."
            )
        t, R, err, merged = _merge_repeats(t, R, err)
        for tm, radii, n_rep in merged:
            notes.append(
                f"{name}: merged {n_rep} frames at t = {tm:g} {t_unit} (R = "
                f"{', '.join(f'{r:g}' for r in radii)} {R_unit}) into one at their mean"
            )
        if t.size < min_frames:
            skipped.append(name)
            notes.append(
                f"{name} (line {lines[0]}): skipped, {t.size} frame(s) < min_frames = {min_frames}"
            )
            continue
        data = from_arrays(t / t_div, R / R_div, name=name, source=str(path))
        meta: dict = {"trace": k, "line": lines[0]}
        if err is not None:
            meta["t_error_s"] = tuple(float(x) for x in err / t_div)
        records.append(
            SeriesRecord(
                data=data,
                amplitude=float(amplitude),
                name=name,
                file=str(path.resolve()),
                metadata=meta,
            )
        )
    if not records:
        raise ValueError(
            f"{where}: none of its {len(traces)} trace(s) has {min_frames} frames or more "
            f"(skipped: {', '.join(skipped) or 'none'}): nothing to fit."
        )
    return LabEnsemble(
        records=records,
        notes=notes,
        skipped=skipped,
        n_traces=len(traces),
        time_unit=t_unit,
        radius_unit=R_unit,
        source=str(path),
    )


def _merge_repeats(t: np.ndarray, R: np.ndarray, err: np.ndarray | None):
    """Merge runs of equal times into one frame at the mean radius (and mean uncertainty);
    returns `(t, R, err, [(time, radii, count), ...])`."""
    starts = np.flatnonzero(np.r_[True, np.diff(t) != 0])
    if starts.size == t.size:
        return t, R, err, []
    ends = np.r_[starts[1:], t.size]
    merged = [(float(t[a]), R[a:b].tolist(), int(b - a)) for a, b in zip(starts, ends) if b - a > 1]
    R_new = np.array([R[a:b].mean() for a, b in zip(starts, ends)])
    err_new = None if err is None else np.array([err[a:b].mean() for a, b in zip(starts, ends)])
    return t[starts], R_new, err_new, merged


def _lines(numbers: list[int], most: int = 6) -> str:
    text = ", ".join(str(n) for n in numbers[:most])
    return text + (f", ... ({len(numbers)} in all)" if len(numbers) > most else "")
