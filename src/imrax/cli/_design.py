"""`imrax design --preset agarose-1.0-qlkv --amplitudes=-20e6,-24e6,-30e6 [--copies 2] ...`.

What a planned series of camera records can identify, before it is filmed: the Cramer-Rao
standard error of every material parameter and of the best- and worst-identified
combinations ([`imrax.rheometry.design.cramer_rao`][]). Options are defined here so that
building the parser imports no jax.
"""

from __future__ import annotations

import json
import os
import sys

from .._components import GASES


def add_arguments(parser) -> None:
    from .._table1 import PRESETS

    parser.add_argument(
        "--preset",
        default="agarose-1.0-qlkv",
        choices=PRESETS,
        help="gel and model to plan for, at its Table I values "
        "(default %(default)s; change values with --set)",
    )
    parser.add_argument(
        "--amplitudes",
        required=True,
        metavar="P1,P2,...",
        help="pulse amplitudes in Pa, comma-separated, negative (tension), "
        "e.g. --amplitudes -20e6,-24e6,-30e6",
    )
    parser.add_argument(
        "--copies",
        default="1",
        metavar="N[,N...]",
        help="records per amplitude (one number, or one per amplitude; "
        "each record has its own nucleus R0 and time offset; default 1)",
    )
    parser.add_argument(
        "--frame-rate", type=float, default=4e6, help="camera frames per second (default 4e6)"
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=0.015,
        help="radius noise as a fraction of each record's R_max (default 0.015)",
    )
    parser.add_argument(
        "--window",
        default="first_collapse",
        help="frames used: first_collapse (default; a bubble that relaxes "
        "without collapsing: until it is back near R0) or an end time in s",
    )
    parser.add_argument(
        "--gas",
        default="energy",
        choices=GASES,
        help="gas model (default energy equation; 'reduced' solves ~5x faster)",
    )
    parser.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="parameter value to plan for, SI units (e.g. --set "
        "shear_modulus=5e3 --set R0=1e-6; repeatable)",
    )
    parser.add_argument("--json", dest="out", help="JSON file to write the report to")
    parser.add_argument("--force", action="store_true", help="overwrite --json if it exists")


def _numbers(text: str, option: str, kind=float) -> list:
    from ._common import UserError

    try:
        return [kind(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise UserError(f"{option}: {text!r} is not a comma-separated list of numbers") from None


def run(args) -> int:
    from ._common import UserError, check_outputs, parse_set

    check_outputs(args.force, args.out)
    amps = _numbers(args.amplitudes, "--amplitudes")
    copies = _numbers(args.copies, "--copies", int)
    if not amps:
        raise UserError("--amplitudes: give at least one amplitude in Pa")
    if len(copies) not in (1, len(amps)):
        raise UserError(
            f"--copies: give one number or one per amplitude ({len(amps)}), got {len(copies)}"
        )
    window = args.window
    if window != "first_collapse":
        try:
            window = float(window)
        except ValueError:
            raise UserError(
                f"--window: {window!r} is neither 'first_collapse' nor a time in s"
            ) from None
    print(
        f"imrax design: {len(amps)} amplitude(s); a model's first design compiles its "
        "Jacobian (30-40 s), later ones load it from the program cache",
        file=sys.stderr,
        flush=True,
    )
    from ..presets import preset
    from ..rheometry import design

    try:
        bubble = preset(args.preset, gas=args.gas, **parse_set(args.set))
        report = design.cramer_rao(
            bubble, amps, copies=copies, frame_rate=args.frame_rate, noise=args.noise, window=window
        )
    except ValueError as e:
        raise UserError(str(e)) from None
    print(f"preset: {args.preset} (truth: Table I unless --set)")
    print(report.table())
    un = report.unidentified()
    if un:
        print(f"\nnot identified by this design (s.e. > 100 %): {', '.join(un)}")
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            json.dump({"preset": args.preset, **report.to_json()}, fh, indent=2)
        print(f"wrote {args.out}")
    return 0
