"""Plausibility of units: whether a record, or a fit's starting values, look like what
cavitation experiments measure, before any solve.

A radius record read in the wrong unit still reads: radii in micrometres under a column
`R_m` give 120 m bubbles, and a fit of them runs for minutes and fails. These checks compare
the numbers with what cavitation records look like and, outside, name the unit the numbers
fit instead.

| quantity | plausible range | typical |
|---|---|---|
| R_max, the largest radius | 1 um to 10 mm | 20 um to 1 mm (histotripsy, laser bubbles) |
| frame spacing (median) | 1 ns to 100 us (1 Gfps to 10 kfps) | 0.1 to 5 us |
| duration | 100 ns to 20 ms | 20 us to 1 ms |

The starting values of `--init` are checked the same way (`INITIAL_RANGES`).
"""

from __future__ import annotations

import math

import numpy as np

from .records import RadiusData

__all__ = ["INITIAL_RANGES", "RECORD_RANGES", "check_initial_values", "check_record_units"]

#: Plausible ranges of a cavitation record, in SI units (see the module's table).
RECORD_RANGES = {
    "R_max": (1e-6, 1e-2),
    "frame_spacing": (1e-9, 1e-4),
    "duration": (1e-7, 2e-2),
}

#: Plausible starting values (SI units) of the fitted parameters: `(low, high, others)`,
#: where `others` are the units a value outside may have been written in, as
#: `(name, factor to SI)`. A value of 0 is accepted for G and alpha (no elasticity, no
#: stiffening).
INITIAL_RANGES = {
    "shear_modulus": (1.0, 1e8, (("kPa", 1e3), ("MPa", 1e6))),
    "stiffening": (0.0, 1e2, ()),
    "viscosity": (1e-5, 1e2, (("mPa s", 1e-3),)),
    "R0": (1e-9, 1e-3, (("um", 1e-6), ("mm", 1e-3))),
    "R_eq": (1e-8, 1e-2, (("um", 1e-6), ("mm", 1e-3))),
    "t_offset": (-1e-3, 1e-3, (("us", 1e-6), ("ms", 1e-3))),
    "relaxation_time": (1e-12, 1.0, (("us", 1e-6), ("ms", 1e-3))),
}

_RADIUS_UNITS = (("m", 1.0, "metres"), ("mm", 1e3, "millimetres"), ("um", 1e6, "micrometres"))
_TIME_UNITS = (("s", 1.0, "seconds"), ("ms", 1e3, "milliseconds"), ("us", 1e6, "microseconds"))
_UNIT_DIVISORS = {"m": 1.0, "mm": 1e3, "um": 1e6, "s": 1.0, "ms": 1e3, "us": 1e6}


def _inside(x: float, lo: float, hi: float) -> bool:
    return lo <= x <= hi


def _si(x: float, unit: str) -> str:
    """`x` [m or s] in a readable unit."""
    scales = (("nm", 1e-9), ("um", 1e-6), ("mm", 1e-3))
    if unit == "s":
        scales = (("ns", 1e-9), ("us", 1e-6), ("ms", 1e-3))
    for name, f in scales:
        if abs(x) < 999.5 * f:
            return f"{x / f:.3g} {name}"
    return f"{x:.3g} {unit}"


def _option(name: str, value: str, cli: bool) -> str:
    return f"--{name.replace('_', '-')} {value}" if cli else f"{name}={value!r}"


def _fits(values_si: list[float], ranges, given: str, units) -> list[tuple[str, str]]:
    """The units (other than `given`) in which the numbers would be plausible."""
    d_given = _UNIT_DIVISORS[given]
    out = []
    for unit, d, word in units:
        if unit == given:
            continue
        if all(_inside(v * d_given / d, lo, hi) for v, (lo, hi) in zip(values_si, ranges)):
            out.append((unit, word))
    return out


def _advice(fits, option: str, what: str, cli: bool) -> str:
    if not fits:
        return f"check the {what}' unit"
    words = " or ".join(w for _, w in fits)
    fixes = " or ".join(_option(option, u, cli) for u, _ in fits)
    return f"the {what} look like {words}: pass {fixes}"


def check_record_units(
    data: RadiusData,
    *,
    radius_unit: str = "m",
    time_unit: str = "s",
    cli: bool = False,
    insist: str | None = None,
) -> None:
    """Raise when a record's R_max, frame spacing or duration is outside what cavitation
    records look like (`RECORD_RANGES`), naming the unit the numbers fit.

    **Arguments:**

    - `data`: the record, in SI units.
    - `radius_unit`, `time_unit`: the units it was read in (the suggestion is relative to
        them).
    - `cli`: word the fix as `imrax fit` options (`--radius-unit um`) instead of keyword
        arguments (`radius_unit='um'`).
    - `insist`: how the caller skips the check (named at the end of the message).

    **Raises:**

    `ValueError` with one line naming the record's source, the problem and the fix.
    """
    R_max = float(data.R_max)
    t = np.asarray(data.t, dtype=np.float64)
    spacing = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    duration = float(t[-1] - t[0]) if t.size > 1 else math.nan
    problems = []
    lo, hi = RECORD_RANGES["R_max"]
    if not _inside(R_max, lo, hi):
        fits = _fits([R_max], [RECORD_RANGES["R_max"]], radius_unit, _RADIUS_UNITS)
        problems.append(
            f"R_max = {R_max:.3g} m is not a cavitation bubble's ({_si(lo, 'm')} to "
            f"{_si(hi, 'm')}): {_advice(fits, 'radius_unit', 'radii', cli)}"
        )
    t_ranges = [RECORD_RANGES["frame_spacing"], RECORD_RANGES["duration"]]
    if not all(_inside(v, *r) for v, r in zip((spacing, duration), t_ranges)):
        fits = _fits([spacing, duration], t_ranges, time_unit, _TIME_UNITS)
        lo_s, hi_s = t_ranges[0]
        lo_d, hi_d = t_ranges[1]
        what = (
            f"frames {spacing:.3g} s apart (a cavitation record's are {_si(lo_s, 's')} to "
            f"{_si(hi_s, 's')} apart)"
            if not _inside(spacing, lo_s, hi_s)
            else f"a duration of {duration:.3g} s (a cavitation record's is {_si(lo_d, 's')} "
            f"to {_si(hi_d, 's')})"
        )
        problems.append(f"{what}: {_advice(fits, 'time_unit', 'times', cli)}")
    if problems:
        where = f"file '{data.source}'" if data.source else f"record '{data.name or 'R(t)'}'"
        tail = f" (or {insist} to fit the numbers as they are)" if insist else ""
        raise ValueError(f"{where}: " + "; ".join(problems) + tail + ".")


def check_initial_values(
    init: dict, *, cli: bool = False, insist: str | None = None, labels: dict | None = None
) -> None:
    """Raise when a starting value is outside the plausible range of its parameter
    (`INITIAL_RANGES`), naming the value in the unit it looks written in.

    **Arguments:**

    - `init`: `{flat parameter name: value in SI units}`; names not in `INITIAL_RANGES`
        are not checked.
    - `cli`: word the fix as `--init NAME=VALUE`.
    - `insist`: how the caller skips the check (named at the end of the message).
    - `labels`: short names to print (default `G`, `alpha`, `mu`, ...).

    **Raises:**

    `ValueError` with one line naming the value, its plausible range and the fix.
    """
    from .transforms import LABELS, UNITS

    labels = {**LABELS, **(labels or {})}
    for name, value in init.items():
        if name not in INITIAL_RANGES:
            continue
        value = float(value)
        lo, hi, others = INITIAL_RANGES[name]
        label = labels.get(name, name)
        unit = UNITS.get(name, "m" if name == "R_eq" else "")
        given = f"--init {label}={value:g}" if cli else f"init {label}={value:g}"
        if not math.isfinite(value):
            raise ValueError(f"{given}: not a finite number: give a value in {unit}.")
        if value == 0.0 and name in ("shear_modulus", "stiffening"):
            continue
        if _inside(value, lo, hi):
            continue
        fixes = [(word, value * f) for word, f in others if _inside(value * f, lo, hi) and f != 1.0]
        unit_text = f" {unit}" if unit not in ("", "-") else ""
        advice = (
            "; ".join(
                f"if it is in {word}, pass "
                + (f"--init {label}={v:.6g}" if cli else f"{label}={v:.6g}")
                for word, v in fixes
            )
            if fixes
            else f"give it in{unit_text or ' SI units'}"
        )
        tail = f" (or {insist} to start there anyway)" if insist else ""
        raise ValueError(
            f"{given}{unit_text} is outside the plausible range of {label} "
            f"({lo:g} to {hi:g}{unit_text}): {advice}{tail}."
        )
