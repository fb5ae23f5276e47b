"""The inputs of `imrax fit`: record files of any format (CSV, MATLAB), folders and glob
patterns, the reading options of the formats beyond CSV, the unit plausibility checks made
before any solve, and the scene a record's format implies.

The options are defined here without importing the readers (argparse only); the reading
itself ([`imrax.rheometry.inputs`][]) runs when the command does.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import TYPE_CHECKING

from ._common import UserError

if TYPE_CHECKING:  # the readers are imported when the command runs
    from ..rheometry.records import RadiusData

#: How `--trust-units` is named in the plausibility messages.
_INSIST = "--trust-units"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the reading options of the formats beyond CSV, and `--trust-units`."""
    parser.add_argument(
        "--pixel-size",
        type=float,
        default=None,
        metavar="M",
        help="radii in pixels: the side of one pixel in m (e.g. 1.6e-6; the image "
        "analysis' R_data.mat files need it)",
    )
    parser.add_argument(
        "--frame-rate",
        type=float,
        default=None,
        metavar="HZ",
        help="a MATLAB record with no time variable: the camera's frame rate in Hz "
        "(e.g. 2e6); a nondimensional ensemble: its time scale from the frame spacing "
        "instead of R_max sqrt(rho/p_inf)",
    )
    parser.add_argument(
        "--rmax",
        default=None,
        metavar="R1,R2,...",
        help="a nondimensional ensemble (R_nondim_All, t_nondim_All): each record's R_max "
        "in m, or one for all (default: the file's RmaxList)",
    )
    parser.add_argument(
        "--rho",
        type=float,
        default=998.2,
        help="a nondimensional ensemble's time scale R_max sqrt(rho/p_inf): the density in "
        "kg/m^3 (default %(default)s)",
    )
    parser.add_argument(
        "--p-inf",
        dest="p_inf",
        type=float,
        default=101325.0,
        help="a nondimensional ensemble's time scale: the far-field pressure in Pa "
        "(default %(default)s)",
    )
    parser.add_argument(
        "--trust-units",
        action="store_true",
        help="fit a record whose R_max, frame spacing or duration, or an --init value, is "
        "outside what cavitation records look like (checked before any solve)",
    )


def _reading(args: argparse.Namespace) -> dict:
    from ._design import _numbers

    rmax = None if getattr(args, "rmax", None) is None else _numbers(args.rmax, "--rmax")
    return {
        "time_column": args.time_column,
        "radius_column": args.radius_column,
        "time_unit": args.time_unit,
        "radius_unit": args.radius_unit,
        "pixel_size": getattr(args, "pixel_size", None),
        "frame_rate": getattr(args, "frame_rate", None),
        "R_max": rmax,
        "p_inf": getattr(args, "p_inf", 101325.0),
        "rho": getattr(args, "rho", 998.2),
    }


def check_units(data: RadiusData, args: argparse.Namespace) -> None:
    """The unit plausibility check of one record (skipped with `--trust-units`)."""
    if getattr(args, "trust_units", False):
        return
    from ..rheometry.plausibility import check_record_units

    check_record_units(
        data,
        radius_unit=args.radius_unit,
        time_unit=args.time_unit,
        cli=True,
        insist=_INSIST,
    )


def check_init(init: dict, args: argparse.Namespace) -> None:
    """The plausibility check of the `--init` values (skipped with `--trust-units`)."""
    if getattr(args, "trust_units", False):
        return
    from ..rheometry.plausibility import check_initial_values

    check_initial_values(init, cli=True, insist=_INSIST)


def read_records(
    path: str | os.PathLike, args: argparse.Namespace, name: str | None = None
) -> list[RadiusData]:
    """The records of one input file (one, or K for an ensemble), read as the options say
    and checked for plausible units."""
    from ..rheometry.inputs import load_records

    recs = load_records(path, name=name, **_reading(args))
    for r in recs:
        check_units(r, args)
    return recs


def read_one(
    path: str | os.PathLike, args: argparse.Namespace, name: str | None = None
) -> RadiusData:
    """The one record of an input file; a `UserError` for a file of several."""
    recs = read_records(path, args, name=name)
    if len(recs) != 1:
        raise UserError(
            f"file '{path}' holds {len(recs)} records (an ensemble): fit them together with "
            "--scene laser, or list them in a series manifest with their pulse amplitudes"
        )
    return recs[0]


def prepare(args: argparse.Namespace) -> None:
    """Expand folders and glob patterns in `args.data`, and choose `--scene` when it is
    not given: laser for the IMR codes' MATLAB files (laser-nucleated bubbles filmed from
    their growth or their maximum), histotripsy otherwise."""
    from ..rheometry.inputs import expand_inputs, reader_for

    args.data = expand_inputs(list(args.data))
    if getattr(args, "scene", None) is None:
        mat = [f for f in args.data if reader_for(f).name == "mat"]
        args.scene = "laser" if mat else "histotripsy"
        if mat and not args.quiet:
            print(
                "imrax fit: --scene laser (a MATLAB record of the IMR codes: a laser-"
                "nucleated bubble; pass --scene histotripsy for a pulse-driven one)",
                file=sys.stderr,
                flush=True,
            )
