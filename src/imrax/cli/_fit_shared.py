"""What the three `imrax fit` commands (single record, series, laser) share: the one
record-loading entry point, the option parsers, the JSON writer and the interval sections
(profile or posterior) of the output."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any

from ._common import check_outputs


def read_record(path, args: argparse.Namespace, name: str | None = None):
    """Read one record file as the fit command's options say: the CLI's one record-loading
    entry point (single records, series records given on the command line, laser records),
    through [`imrax.rheometry.load_record`][] (which the manifest reader uses too).

    **Arguments:**

    - `path`: the record file.
    - `args`: the parsed options (`--time-column`, `--radius-column`, `--time-unit`,
        `--radius-unit`, and the MATLAB formats' `--pixel-size`, `--frame-rate`, `--rmax`,
        `--rho`, `--p-inf`); the record's units are checked unless `--trust-units`
        (`_inputs.read_records`, which reads the several records of an ensemble).
    - `name`: the record's label (default: the file stem).

    **Returns:**

    An [`imrax.rheometry.RadiusData`][] in SI units.
    """
    from ._inputs import read_one

    return read_one(path, args, name=name)


def columns(args: argparse.Namespace) -> dict[str, str]:
    """The record-reading options of the fit command, as keyword arguments of
    [`imrax.rheometry.load_record`][] and [`imrax.rheometry.load_manifest`][]."""
    return {
        "time_column": args.time_column,
        "radius_column": args.radius_column,
        "time_unit": args.time_unit,
        "radius_unit": args.radius_unit,
    }


def parse_init(items) -> dict[str, float]:
    """`--init NAME=VALUE` items as `{canonical name: value}`."""
    from ..rheometry.transforms import canonical_name
    from ._common import parse_assignments

    return {canonical_name(k): v for k, v in parse_assignments(items, "--init", "G=1e3").items()}


def parse_window(text: str) -> float | str:
    """`--window`: an end time in s, or a named window."""
    try:
        return float(text)
    except ValueError:
        return text


def _finite(x):
    """JSON cannot hold inf/nan: write them as null."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def write_json(out: dict, path: str | None) -> None:
    """Write the command's JSON output (infinities and NaNs as null) to `path`, if given."""
    if path:
        with open(path, "w") as f:
            json.dump(_finite(out), f, indent=2)
        print(f"wrote           {path}")


def profiles(res, args: argparse.Namespace) -> dict:
    """Profile intervals of a fit (printed), `{label: Profile}`."""
    from ..rheometry.profile import format_profiles, profile_all

    if not args.quiet:
        print(
            "imrax fit: profiling every parameter (a re-fit per grid point)",
            file=sys.stderr,
            flush=True,
        )
    from ._fit_posterior import progress

    profs = profile_all(res, progress=progress(args, "profile"))
    print(format_profiles(profs))
    return profs


def intervals(res, args: argparse.Namespace) -> Any:
    """The profiles (`{label: Profile}`) or the posterior of a fit, as `--uncertainty`
    asks (printed)."""
    if args.uncertainty == "profile":
        return profiles(res, args)
    from ._fit_posterior import posterior

    return posterior(res, args)


def interval_rows(rows: list[dict], profs) -> tuple[list[dict], dict]:
    """`(rows, extra)`: parameter rows with the interval method named in each (and the
    profile or posterior interval in `lower` / `upper` when computed), and the JSON
    section of the profiles or the posterior (`{}` for Laplace)."""
    if profs is None:
        return [{**r, "interval": "laplace"} for r in rows], {}
    if not isinstance(profs, dict):  # a posterior
        from ._fit_posterior import with_posterior_intervals

        return with_posterior_intervals(rows, profs), {"posterior": profs.summary()}
    from ..rheometry.profile import with_profile_intervals

    return (
        with_profile_intervals(rows, profs),
        {"profiles": {label: p.as_dict() for label, p in profs.items()}},
    )


def with_intervals(summary: dict, profs) -> dict:
    """A fit's JSON summary with the interval method named (and the profile or posterior
    intervals in the parameter rows when computed)."""
    rows, extra = interval_rows(summary["parameters"], profs)
    method = "laplace" if profs is None else "profile" if isinstance(profs, dict) else "posterior"
    return {**summary, "interval_method": method, "parameters": rows, **extra}


def plot_intervals(profiles: dict, args: argparse.Namespace) -> None:
    """Draw the profiles or the corner plot of each model to `--uncertainty-plot`."""
    from ..rheometry.profile import plot_profiles

    for model, profs in profiles.items():
        path = args.uncertainty_plot
        if len(profiles) > 1:
            stem, ext = os.path.splitext(path)
            path = f"{stem}-{model}{ext}"
            check_outputs(args.force, path)
        if isinstance(profs, dict):
            plot_profiles(profs, path, title=f"{os.path.basename(str(args.data))}: {model}")
        else:
            profs.plot_corner(path)
        print(f"wrote           {path}")
