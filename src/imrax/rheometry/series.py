r"""Histotripsy pressure series: a manifest of records, and the joint fit of a series.

A rheometry experiment films many bubbles and drives them at several pulse amplitudes: one
record does not separate $G$ from $\alpha$, or $\mu$ from the bubble's nucleus size, a series
of stretches does (`docs/design.md`). A series is listed in a **manifest**, a CSV file with
the header `file,amplitude_Pa`: one row per record, the record's CSV (read by
[`imrax.rheometry.load_csv`][]; the path relative to the manifest's folder) and its known
pulse amplitude in Pa (negative: tension). Further columns hold other known metadata and are
kept with each record.

[`imrax.rheometry.series.fit_series`][] fits the series jointly with the joint engine
([`imrax.rheometry.engine.fit_joint`][]): the gel's parameters shared ($G$, $\alpha$, $\mu$
for QLKV; $G$, $\mu$ for neo-Hookean), each record's nucleus $R_0$ and time offset $t_0$ its
own, each record with its own pulse amplitude. It starts without knowing the truth
([`imrax.rheometry.series.series_start`][]): the gel at
[`imrax.rheometry.default_initial`][], and each record's $R_0$ and $t_0$ from a batched scan
of nucleus sizes at the record's amplitude.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import pathlib
import re
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, cast

import equinox as eqx
import numpy as np

from .. import sweep
from .._bubble import Bubble
from .._extras import require_matplotlib
from .._parameters import with_parameters
from ..presets import preset
from .data import RadiusData, load_csv
from .problem import unreached_frames

if TYPE_CHECKING:
    from .result import FitResult

__all__ = [
    "R0_SCAN",
    "SeriesRecord",
    "check_amplitudes",
    "failed_records",
    "fit_series",
    "is_manifest",
    "load_manifest",
    "plot_series",
    "series_curves",
    "series_start",
]

#: The nucleus sizes $R_0$ [m] of the start scan (13 values, 20 nm to 20 um).
R0_SCAN = tuple(float(x) for x in np.geomspace(0.02e-6, 20e-6, 13))

_MODELS = ("qlkv", "nh")


def _gel_names(model) -> tuple[str, ...]:
    """The fitted parameters the model's gel declares (`AbstractGel.fitted`)."""
    from .problem import gel_class, gel_parameters

    if isinstance(model, Bubble):
        return gel_parameters(model)
    names = gel_class(model).fitted
    assert names is not None  # every gel of `GELS` declares its fitted parameters
    return names


def _base(model, **kwargs):
    """The model's template: an `imrax.Bubble` as given, or the Table I preset of a name."""
    if isinstance(model, Bubble):
        return model
    return preset(f"agarose-0.3-{model}", **kwargs)


_AMPLITUDE = "amplitude_Pa"
_AMPLITUDE_LIKE = re.compile(r"^amplitude", re.IGNORECASE)
# a number followed by a unit, e.g. "-12 MPa", "-1.2e7Pa", "-12MPa"
_WITH_UNIT = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*([a-zA-Zµ]+)\s*$")


@dataclasses.dataclass(frozen=True)
class SeriesRecord:
    """One record of a pressure series, as read from a manifest.

    **Fields:**

    - `data`: the [`imrax.rheometry.RadiusData`][] record (SI units; its `name` is `name`).
    - `amplitude`: the pulse amplitude $p_A$ [Pa] (negative: tension).
    - `name`: the record's label (the manifest's `file` entry without `.csv`).
    - `file`: the record's file (absolute path).
    - `metadata`: the manifest's further columns, `{column: value}` (numbers as `float`,
      empty fields as `None`, anything else as the text).
    """

    data: RadiusData
    amplitude: float
    name: str
    file: str
    metadata: dict = dataclasses.field(default_factory=dict)


# --------------------------------------------------------------------------------------
# The manifest


def _header(path: pathlib.Path) -> list[str]:
    with open(path, newline="", encoding="utf-8-sig") as f:
        for fields in csv.reader(f):
            if fields and any(s.strip() for s in fields):
                return [s.strip() for s in fields]
    return []


def is_manifest(path: str | os.PathLike) -> bool:
    """Whether the CSV file at `path` is a series manifest: its header has a `file` column
    (a record has none). [`imrax.rheometry.series.load_manifest`][] then also requires the
    `amplitude_Pa` column, and says so when it is missing or in another unit."""
    try:
        header = _header(pathlib.Path(path))
    except (OSError, UnicodeDecodeError, csv.Error):
        return False
    return "file" in header


def _metadata_value(text: str):
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def check_amplitudes(amplitudes: Any, labels: Sequence[str] | None = None) -> np.ndarray:
    """Validate pulse amplitudes [Pa]: finite, nonzero, and in one unit.

    A value 10^4 or more times smaller in magnitude than the largest of the series is taken
    for a value in another unit (e.g. MPa among Pa), and so is a series whose largest
    magnitude is below 1 kPa (histotripsy amplitudes are MPa, i.e. 10^6-10^8 Pa).

    **Arguments:**

    - `amplitudes`: the amplitudes [Pa].
    - `labels`: how each value is named in an error (default `amplitudes[i]`).

    **Returns:** the amplitudes as a float64 array.

    **Raises:** `ValueError` naming the offending value.
    """
    a = np.asarray(amplitudes, dtype=np.float64).reshape(-1)
    labels = list(labels) if labels is not None else [f"`amplitudes[{i}]`" for i in range(a.size)]
    for i, v in enumerate(a):
        if not math.isfinite(v):
            raise ValueError(
                f"{labels[i]}: the amplitude {v} is not finite: give the pulse "
                "amplitude in Pa, e.g. -24e6."
            )
        if v == 0:
            raise ValueError(
                f"{labels[i]}: the amplitude is 0: give the pulse amplitude in "
                "Pa (negative: tension), e.g. -24e6."
            )
    if a.size:
        big = float(np.max(np.abs(a)))
        if big < 1e3:
            raise ValueError(
                f"{labels[int(np.argmax(np.abs(a)))]}: amplitudes of at most "
                f"{big:g} Pa look like MPa: give them in Pa (e.g. -24e6 for "
                "-24 MPa)."
            )
        for i, v in enumerate(a):
            if abs(v) * 1e4 <= big:
                raise ValueError(
                    f"{labels[i]}: the amplitude {v:g} Pa is {big / abs(v):.0e} "
                    f"times smaller than the series' largest ({big:g} Pa): "
                    "mixed units? give every amplitude in Pa."
                )
    return a


def load_manifest(
    path: str | os.PathLike,
    *,
    time_column: str = "t_s",
    radius_column: str | tuple[str, str] = "R_m",
    time_unit: str = "s",
    radius_unit: str = "m",
) -> list[SeriesRecord]:
    """Read a series manifest and its records.

    The manifest is a CSV file with the header `file,amplitude_Pa` and one row per record:
    the record's CSV file (relative to the manifest's folder, or absolute) and its pulse
    amplitude in Pa. Further columns are kept as each record's `metadata`.

    **Arguments:**

    - `path`: the manifest.
    - `time_column`, `radius_column`, `time_unit`, `radius_unit`: how the records are read
      (see [`imrax.rheometry.load_csv`][]).

    **Returns:** a list of [`imrax.rheometry.series.SeriesRecord`][], in the manifest's
    order.

    **Raises:** `ValueError` with a one-line message naming the row (and its line in the
    file) and the fix, for: no `file` column, no `amplitude_Pa` column or an amplitude
    column in another unit, amplitude columns in two units, no rows, a missing, empty or
    non-numeric amplitude, a value with a unit written next to it, amplitudes in mixed
    units, a missing or repeated file, or a record that cannot be read.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"no manifest at '{path}': check the path.")
    where = f"manifest '{path}'"
    with open(path, newline="", encoding="utf-8-sig") as f:
        lines = [
            (n, [s.strip() for s in fields])
            for n, fields in enumerate(csv.reader(f), start=1)
            if fields and any(s.strip() for s in fields)
        ]
    if not lines:
        raise ValueError(
            f"{where} is empty: write the header file,amplitude_Pa and one row per record."
        )
    (_, header), rows = lines[0], lines[1:]
    if "file" not in header:
        raise ValueError(
            f"{where}: no 'file' column (header: {','.join(header)}): the header "
            "must start file,amplitude_Pa."
        )
    amp_like = [h for h in header if h != "file" and _AMPLITUDE_LIKE.match(h)]
    if _AMPLITUDE not in header:
        if amp_like:
            raise ValueError(
                f"{where}: column '{amp_like[0]}': the amplitude must be in Pa, "
                f"in a column named {_AMPLITUDE} (e.g. -12e6 for -12 MPa)."
            )
        raise ValueError(
            f"{where}: no {_AMPLITUDE} column (header: {','.join(header)}): add "
            "each record's pulse amplitude in Pa."
        )
    others = [h for h in amp_like if h != _AMPLITUDE]
    if others:
        raise ValueError(
            f"{where}: amplitude columns {_AMPLITUDE} and {others[0]}: mixed "
            f"units; give the amplitude once, in Pa, in {_AMPLITUDE}."
        )
    if not rows:
        raise ValueError(f"{where} has no rows: add one row per record (file,{_AMPLITUDE}).")
    j_file, j_amp = header.index("file"), header.index(_AMPLITUDE)
    meta_cols = [(j, h) for j, h in enumerate(header) if j not in (j_file, j_amp)]
    folder = path.parent
    seen: dict[str, int] = {}
    entries = []
    for i, (lineno, fields) in enumerate(rows, start=1):
        at = f"{where}, row {i} (line {lineno})"
        if len(fields) != len(header):
            raise ValueError(
                f"{at}: {len(fields)} fields for the header's {len(header)} "
                f"({','.join(header)}): fix the row."
            )
        file, text = fields[j_file], fields[j_amp]
        if not file:
            raise ValueError(f"{at}: the file is empty: name the record's CSV.")
        if not text:
            raise ValueError(
                f"{at} ({file}): the amplitude is empty: give the pulse "
                "amplitude in Pa, e.g. -24e6."
            )
        m = _WITH_UNIT.match(text)
        if m and m.group(3).lower() not in ("e", "nan", "inf", "infinity"):
            raise ValueError(
                f"{at} ({file}): amplitude {text!r} carries a unit: column "
                f"{_AMPLITUDE} takes plain numbers in Pa (mixed units?), e.g. "
                "-12e6."
            )
        try:
            amp = float(text)
        except ValueError:
            raise ValueError(
                f"{at} ({file}): cannot read the amplitude {text!r} as a number: "
                "give it in Pa, e.g. -24e6."
            ) from None
        full = (folder / file).resolve()
        key = os.path.normcase(str(full))
        if key in seen:
            raise ValueError(f"{at}: file '{file}' repeats row {seen[key]}: list each record once.")
        seen[key] = i
        if not full.is_file():
            raise ValueError(
                f"{at}: file '{file}' not found (looked for '{full}'): fix the "
                "path, relative to the manifest's folder."
            )
        entries.append(
            (i, lineno, file, full, amp, {h: _metadata_value(fields[j]) for j, h in meta_cols})
        )
    check_amplitudes(
        [e[4] for e in entries],
        [f"{where}, row {i} (line {n}) ({file})" for i, n, file, *_ in entries],
    )
    out = []
    for i, lineno, file, full, amp, meta in entries:
        name = file[:-4] if file.lower().endswith(".csv") else file
        try:
            data = load_csv(
                full,
                time_column=time_column,
                radius_column=radius_column,
                time_unit=time_unit,
                radius_unit=radius_unit,
                name=name,
            )
        except (ValueError, FileNotFoundError) as e:
            msg = str(e).strip().splitlines()[0]
            raise ValueError(f"{where}, row {i} (line {lineno}) ({file}): {msg}") from None
        out.append(SeriesRecord(data=data, amplitude=amp, name=name, file=str(full), metadata=meta))
    return out


# --------------------------------------------------------------------------------------
# The start


#: Manifest columns of known pulse metadata that set a record's forcing (SI units).
PULSE_COLUMNS = {"frequency_Hz": "frequency"}


def _templates(model: str, amplitudes, gas: str, n_points: int, pulses=None):
    """One template per record: the model at the record's amplitude, and at its other
    known pulse values (`pulses[k]`: `{flat name: value}`, e.g. its frequency)."""

    base = _base(model, gas=gas, n_points=n_points)
    pulses = pulses or [{}] * len(amplitudes)
    return [with_parameters(base, amplitude=float(a), **p) for a, p in zip(amplitudes, pulses)]


def _pulses(records) -> list[dict]:
    """Each record's known pulse values from its manifest metadata (`PULSE_COLUMNS`)."""
    out = []
    for r in records:
        meta = r.metadata if isinstance(r, SeriesRecord) else {}
        p = {}
        for column, name in PULSE_COLUMNS.items():
            v = meta.get(column)
            if v is None:
                continue
            if not (isinstance(v, float) and math.isfinite(v) and v > 0):
                raise ValueError(
                    f"record {r.name!r}: `{column}` must be a positive number, got {v!r}."
                )
            p[name] = v
        out.append(p)
    return out


def series_start(
    records: Sequence,
    amplitudes: Any,
    model: str = "qlkv",
    *,
    gel: dict | None = None,
    R0_grid: Sequence[float] = R0_SCAN,
    rtol: float = 1e-5,
    atol: float = 1e-7,
) -> list[dict]:
    r"""Each record's starting nucleus size $R_0$ and time offset $t_0$, without the truth.

    At the gel values `gel`, the model is solved for every nucleus size of `R0_grid` at
    every distinct amplitude of the series (one batched solve, [`imrax.sweep.run`][], with
    the polytropic gas: the growth to $R_\max$ hardly depends on the gas model). For record
    $k$, $R_0$ is where the simulated $R_\max(R_0)$ reaches the record's largest radius
    (interpolated in $\log R_0$, $\log R_\max$; clamped to the grid), and $t_0$ aligns the
    simulated time of $R_\max$ (interpolated likewise) with the record's frame of its
    largest radius.

    **Arguments:**

    - `records`: the [`imrax.rheometry.RadiusData`][] records.
    - `amplitudes`: their pulse amplitudes [Pa].
    - `model`: `"qlkv"` or `"nh"`, or an [`imrax.Bubble`][] template (scanned with its
      own gas).
    - `gel`: `{name: value}` of the gel (aliases accepted); default
      [`imrax.rheometry.default_initial`][].
    - `R0_grid`: the nucleus sizes scanned [m].
    - `rtol`, `atol`: the scan's solver tolerances.

    **Returns:** one `{"R0": ..., "t_offset": ...}` per record (SI units).

    **Raises:** `ValueError` naming a record whose every scan solve failed.
    """

    from .fit import default_initial
    from .transforms import canonical_name

    records = list(records)
    amps = np.asarray(amplitudes, dtype=np.float64).reshape(-1)
    values = {k: v for k, v in default_initial(model).items() if k != "R0"}
    values.update(
        {
            canonical_name(k): float(v)
            for k, v in (gel or {}).items()
            if canonical_name(k) in _gel_names(model)
        }
    )
    base = (
        with_parameters(model, **values)
        if isinstance(model, Bubble)
        else _base(model, gas="polytropic", **values)
    )
    uniq = np.unique(amps)
    grid = np.asarray(R0_grid, dtype=np.float64)
    t_end = 1.2 * max(float(d.t[-1]) for d in records) + 10e-6
    ts = np.linspace(0.0, t_end, 1601)
    out = sweep.run(
        base,
        t_end,
        parameters={"amplitude": uniq},
        nuclei=grid,
        ts=ts,
        rtol=rtol,
        atol=atol,
        max_steps=20_000,
        save_steps=False,
        progress=False,
    )
    R_max = out.reshaped("R_max")
    t_Rmax = out.reshaped("t_Rmax")
    ok = out.reshaped("ok") & np.isfinite(R_max) & np.isfinite(t_Rmax)
    starts = []
    for k, d in enumerate(records):
        i = int(np.searchsorted(uniq, amps[k]))
        good = ok[i]
        if good.sum() == 0:
            raise ValueError(
                f"record {d.name or k!r} (amplitude {amps[k]:g} Pa): every "
                "start solve failed; check its amplitude."
            )
        lr0, lrm, tm = np.log(grid[good]), np.log(R_max[i, good]), t_Rmax[i, good]
        target = math.log(float(d.R_max))
        f = lrm - target
        x = lr0[0] if f[0] >= 0 else lr0[-1]
        for j in range(f.size - 1):
            if f[j] <= 0 < f[j + 1] or f[j] >= 0 > f[j + 1]:
                x = lr0[j] + (lr0[j + 1] - lr0[j]) * (-f[j]) / (f[j + 1] - f[j])
                break
        t_sim = float(np.interp(x, lr0, tm))
        starts.append({"R0": float(math.exp(x)), "t_offset": t_sim - float(d.t_Rmax)})
    return starts


# --------------------------------------------------------------------------------------
# The fit


def failed_records(result: Any) -> list[str]:
    """The names of the records whose solve failed at `result`'s optimum (a frame of the
    window left unreached: its residual is the misfit's penalty)."""
    r = np.asarray(result.residuals)
    names = []
    for k, name in enumerate(result.misfit.names):
        m = result.misfit.record(k)
        if np.any(unreached_frames(r[k], m.weights, m.penalty)) or not np.all(np.isfinite(r[k])):
            names.append(name)
    return names


def fit_series(
    records: Sequence,
    amplitudes: Any = None,
    model: str = "qlkv",
    *,
    gas: str = "energy",
    n_points: int = 25,
    init: dict | None = None,
    local_init: Sequence[dict] | None = None,
    rtol: float = 1e-5,
    atol: float = 1e-7,
    max_iterations: int = 60,
    max_steps: int = 20_000,
    pad_to: int | None = None,
    progress: Callable[[str], object] | None = None,
) -> FitResult:
    r"""Fit a histotripsy pressure series jointly, starting without the truth.

    Each record $k$ gets the template `imrax.preset("agarose-0.3-<model>", gas=gas,
    n_points=n_points)` at its own amplitude (and, for a `SeriesRecord` whose manifest row
    has a `frequency_Hz`, at its own pulse frequency: `PULSE_COLUMNS`). Shared: $G$, $\alpha$, $\mu$ (QLKV) or $G$,
    $\mu$ (neo-Hookean); per record: $R_0$ and the time offset $t_0$ (the simulation time
    of the record's $t = 0$). Every frame of every record is fitted (residuals in units of
    each record's $R_\max$). The gel starts at [`imrax.rheometry.default_initial`][]
    (overridden by `init`); each record's $R_0$ and $t_0$ start at
    [`imrax.rheometry.series.series_start`][] (overridden by `local_init`). The fit is
    [`imrax.rheometry.engine.fit_joint`][].

    **Arguments:**

    - `records`: [`imrax.rheometry.RadiusData`][] records, or
      [`imrax.rheometry.series.SeriesRecord`][]s (then `amplitudes` may be omitted). Their
      names label the per-record parameters and must differ.
    - `amplitudes`: the pulse amplitude of each record [Pa] (negative: tension).
    - `model`: `"qlkv"` or `"nh"` (the Table I template), or an [`imrax.Bubble`][]
      template (its gel's declared parameters are shared; its own gas, wall, medium and
      pulse shape; `gas` and `n_points` are then ignored).
    - `gas`, `n_points`: the gas model of the fit (see [`imrax.preset`][]).
    - `init`: starting gel values `{name: value}` (aliases `G`, `alpha`, `mu`); `R0` or
      `t_offset` here start every record there instead of at the scan's values.
    - `local_init`: per-record starts `[{"R0": ..., "t_offset": ...}, ...]` (either key
      may be left out), overriding the scan.
    - `rtol`, `atol`, `max_steps`: the forward solves' tolerances and step budget.
    - `max_iterations`: the optimiser's iteration budget.
    - `pad_to`: frames every record is padded to; default the longest record rounded up
      to a multiple of 64, so that series of similar records share one compiled program.
    - `progress`: a callable taking one line of text (e.g. printing to stderr), called at
      the start scan, at compilation and after each iteration.

    **Returns:** a [`imrax.rheometry.FitResult`][]; its `wall_time` includes the
    start scan. A record whose solve failed at the optimum is named in its `message` (and
    by [`imrax.rheometry.series.failed_records`][]); the fit is then not `converged`.

    **Raises:** `ValueError` naming the argument for inconsistent inputs, or the record
    whose start scan failed.
    """
    from .engine import fit_joint
    from .fit import default_initial
    from .problem import make_joint_misfit
    from .transforms import canonical_name

    if isinstance(records, (RadiusData, SeriesRecord)):
        records = [records]
    records = list(records)
    if not records:
        raise ValueError("`records` is empty: give at least one record.")
    if amplitudes is None:
        if not all(isinstance(r, SeriesRecord) for r in records):
            raise ValueError(
                "`amplitudes` is missing: give one pulse amplitude [Pa] per "
                "record (or pass SeriesRecords from load_manifest)."
            )
        amplitudes = [r.amplitude for r in cast("list[SeriesRecord]", records)]  # all are
    data = [r.data if isinstance(r, SeriesRecord) else r for r in records]
    for i, d in enumerate(data):
        if not isinstance(d, RadiusData):
            raise ValueError(
                f"`records[{i}]` must be a RadiusData or SeriesRecord, got {type(d).__name__}."
            )
    if np.ndim(amplitudes) == 0:
        amplitudes = [amplitudes]
    amplitudes = list(amplitudes)
    if len(amplitudes) != len(data):
        raise ValueError(
            f"`amplitudes` holds {len(amplitudes)} values for {len(data)} "
            "records: give one pulse amplitude per record."
        )
    try:
        amps = check_amplitudes(amplitudes)
    except (TypeError, ValueError) as e:
        raise ValueError(str(e) if "amplitudes" in str(e) else f"`amplitudes`: {e}") from None
    if not isinstance(model, Bubble) and model not in _MODELS:
        raise ValueError(
            f"`model` must be one of {list(_MODELS)} or an imrax.Bubble template, got {model!r}."
        )
    names = [d.name or f"record {i}" for i, d in enumerate(data)]
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise ValueError(
                f"`records[{i}]` and `records[{names.index(n)}]` share the name "
                f"{n!r}: give each record its own name (RadiusData name=)."
            )
    data = [
        d if d.name else RadiusData(d.t, d.R, d.weights, name=n, source=d.source)
        for d, n in zip(data, names)
    ]
    if local_init is not None:
        local_init = list(local_init)
        if len(local_init) != len(data):
            raise ValueError(
                f"`local_init` holds {len(local_init)} dicts for {len(data)} "
                "records: give one per record."
            )
    longest = max(len(d) for d in data)
    if pad_to is None:
        pad_to = 64 * math.ceil(longest / 64)
    elif int(pad_to) < longest:
        raise ValueError(
            f"`pad_to`={pad_to} is shorter than the longest record ({longest} frames)."
        )
    say = progress if progress is not None else (lambda line: None)

    shared = _gel_names(model)
    init = {canonical_name(k): float(v) for k, v in (init or {}).items()}
    unknown = sorted(set(init) - set(shared) - {"R0", "t_offset"})
    if unknown:
        raise ValueError(
            f"`init` names {unknown}; the fitted parameters are "
            f"{list(shared) + ['R0', 't_offset']}."
        )
    gel0 = {k: v for k, v in default_initial(model).items() if k in shared}
    gel0.update({k: v for k, v in init.items() if k in shared})

    t0 = time.perf_counter()
    need_scan = not ("R0" in init and "t_offset" in init) and not (
        local_init is not None
        and all({"R0", "t_offset"} <= {canonical_name(k) for k in d} for d in local_init)
    )
    if need_scan:
        n_amp = np.unique(amps).size
        say(
            f"start: scanning {len(R0_SCAN)} nucleus sizes at {n_amp} amplitude(s) "
            f"({len(R0_SCAN) * n_amp} polytropic solves)"
        )
        local0 = series_start(data, amps, model, gel=gel0, rtol=rtol, atol=atol)
    else:
        local0 = [{} for _ in data]
    for k in range(len(data)):
        local0[k].update({n: init[n] for n in ("R0", "t_offset") if n in init})
        if local_init is not None:
            local0[k].update({canonical_name(a): float(b) for a, b in local_init[k].items()})
    t_start = time.perf_counter() - t0
    if need_scan:
        say(
            f"start: done in {t_start:.1f} s; R0 from {min(d['R0'] for d in local0):.3g} to "
            f"{max(d['R0'] for d in local0):.3g} m"
        )

    templates = _templates(model, amps, gas, n_points, _pulses(records))
    jm = make_joint_misfit(
        data,
        templates,
        shared=shared,
        local=("R0", "t_offset"),
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        pad_to=int(pad_to),
    )
    res = fit_joint(jm, gel0, local0, max_iterations=max_iterations, progress=progress)
    message = res.message
    if t_start > 0.5:
        message += f" (start scan {t_start:.1f} s)"
    bad = failed_records(res)
    if bad:
        message += (
            f"; the solve of {len(bad)} record(s) failed before the record's end at "
            f"the optimum: {', '.join(bad)} (their frames carry the penalty "
            "residual; check their amplitudes, or drop them)"
        )
    return eqx.tree_at(lambda r: (r.wall_time, r.message), res, (res.wall_time + t_start, message))


# --------------------------------------------------------------------------------------
# Curves and the figure


def series_curves(result: Any, n: int = 2001) -> list:
    r"""The fitted model of every record of a series fit, on the records' clocks.

    One batched solve of all records ([`imrax.sweep.run`][]: each record's template with
    the fitted gel, its $R_0$ and its amplitude), saved at `n` times of the simulation clock
    from the pulse's start to the latest record's end.

    **Arguments:**

    - `result`: the [`imrax.rheometry.FitResult`][] of
      [`imrax.rheometry.series.fit_series`][].
    - `n`: the number of save times.

    **Returns:** a list of `(t, R)` per record [s, m]: the record's clock, from shortly
    before its first frame to shortly after its last.
    """

    p = result.sections()
    K = result.misfit.n_records
    ms = [result.misfit.record(k) for k in range(K)]
    t0 = np.array([p["records"][k].get("t_offset", 0.0) for k in range(K)])
    first = np.array([float(np.asarray(m.t)[np.asarray(m.weights) > 0][0]) for m in ms])
    last = np.array([float(m.t_window) for m in ms])
    span = last - first
    t_end = float(np.max(last + 0.05 * span + t0))
    ts = np.linspace(0.0, max(t_end, 1e-9), int(n))
    values = {name: np.full(K, v) for name, v in p["shared"].items()}
    values["R0"] = np.array([p["records"][k]["R0"] for k in range(K)])
    values["amplitude"] = np.array([float(np.asarray(m.bubble.forcing.amplitude)) for m in ms])
    out = sweep.run(
        ms[0].bubble,
        t_end,
        parameters=values,
        ts=ts,
        rtol=ms[0].rtol,
        atol=ms[0].atol,
        max_steps=max(ms[0].max_steps, 50_000),
        save_steps=False,
        progress=False,
    )
    curves = []
    for k in range(K):
        tr = ts - t0[k]
        keep = (tr >= first[k] - 0.05 * span[k]) & (tr <= last[k] + 0.05 * span[k])
        curves.append((tr[keep], out.R[k][keep]))
    return curves


def plot_series(
    result: Any,
    path: str | os.PathLike | None = None,
    *,
    amplitudes: Any = None,
    title: str | None = None,
    ncols: int | None = None,
) -> Any:
    """Draw every record of a series fit: data, fitted curve and residuals, one panel each.

    **Arguments:**

    - `result`: the [`imrax.rheometry.FitResult`][] of
      [`imrax.rheometry.series.fit_series`][].
    - `path`: image file to write (e.g. `fit.png`); `None` to only return the figure.
    - `amplitudes`: the records' amplitudes [Pa] for the panel titles (default: read from
      the fitted templates).
    - `title`: the figure's title (default: the model and the shared estimates).
    - `ncols`: panels per row (default up to 5).

    **Returns:** the matplotlib figure.
    """
    matplotlib = require_matplotlib("imrax.rheometry.series.plot_series")

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.gridspec import GridSpec, GridSpecFromSubplotSpec

    K = result.misfit.n_records
    names = list(result.misfit.names)
    ms = [result.misfit.record(k) for k in range(K)]
    if amplitudes is None:
        amplitudes = [float(np.asarray(m.bubble.forcing.amplitude)) for m in ms]
    curves = series_curves(result)
    bad = set(failed_records(result))
    rms = np.asarray(result.record_sigma())
    p = result.sections()
    ncols = int(ncols or (K if K <= 5 else min(5, math.ceil(K / 2))))
    nrows = math.ceil(K / ncols)
    fig = plt.figure(figsize=(3.3 * ncols, 3.7 * nrows + 0.6))
    outer = GridSpec(nrows, ncols, figure=fig, hspace=0.32, wspace=0.28)
    for k in range(K):
        row, col = divmod(k, ncols)
        cell = GridSpecFromSubplotSpec(
            2, 1, subplot_spec=outer[row, col], height_ratios=[3, 1.1], hspace=0.06
        )
        ax = fig.add_subplot(cell[0])
        axr = fig.add_subplot(cell[1], sharex=ax)
        m = ms[k]
        w = np.asarray(m.weights) > 0
        t, R = np.asarray(m.t)[w], np.asarray(m.R)[w]
        scale = float(m.R_scale)
        ax.plot(t * 1e6, R * 1e6, "o", ms=2.5, color="k", label="data")
        tc, Rc = curves[k]
        ax.plot(tc * 1e6, Rc * 1e6, "-", lw=1.2, color="C0", label="fit")
        res_um = np.asarray(result.residuals[k])[w] * scale * 1e6
        axr.plot(t * 1e6, res_um, ".", ms=2.5, color="C0")
        sig = float(rms[k]) * scale * 1e6
        axr.axhspan(-2 * sig, 2 * sig, color="0.9", zorder=0)
        axr.axhline(0, color="k", lw=0.6)
        lim = max(4 * sig, float(np.max(np.abs(res_um))) * 1.1 if res_um.size else 1.0)
        axr.set_ylim(-lim, lim)
        label = f"{names[k]}, {amplitudes[k] / 1e6:.3g} MPa"
        ax.set_title(
            label + ("  SOLVE FAILED" if names[k] in bad else ""),
            fontsize=8.5,
            color="red" if names[k] in bad else "k",
        )
        ax.text(
            0.97,
            0.95,
            f"R0 {p['records'][k]['R0'] * 1e6:.3g} um\nrms {sig:.2g} um",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=7.5,
        )
        ax.tick_params(labelbottom=False, labelsize=7.5)
        axr.tick_params(labelsize=7.5)
        if col == 0:
            ax.set_ylabel("R [um]", fontsize=8.5)
            axr.set_ylabel("resid. [um]", fontsize=8.5)
        axr.set_xlabel("t [us] (record clock)", fontsize=8)
        if k == 0:
            ax.legend(fontsize=7.5, loc="best")
    if title is None:
        from .transforms import LABELS

        gel = ", ".join(f"{LABELS.get(n, n)} = {v:.4g}" for n, v in p["shared"].items())
        model = {"QuadraticKelvinVoigt": "QLKV", "NeoHookean": "neo-Hookean"}.get(
            type(ms[0].bubble.gel).__name__, type(ms[0].bubble.gel).__name__
        )
        title = f"{model} series fit of {K} record(s): {gel}"
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(
        left=0.07 if ncols > 2 else 0.12,
        right=0.98,
        bottom=0.1 if nrows == 1 else 0.07,
        top=0.88 if nrows == 1 else 0.92,
    )
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
