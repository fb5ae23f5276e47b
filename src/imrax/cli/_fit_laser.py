"""`imrax fit RECORD.csv --scene laser --model M`: a laser-cavitation record (or several
records of one material) fitted from its maximum radius through its collapses
([`imrax.rheometry.laser.fit_laser`][]; docs/real_data.md)."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from ._fit_shared import parse_init, write_json


def run(args: argparse.Namespace) -> int:
    from ._common import UserError

    for opt, given in (
        ("--window", args.window is not None),
        ("--amplitudes", args.amplitudes is not None),
        ("--multistart", args.multistart != 1),
        ("--uncertainty-plot", bool(args.uncertainty_plot)),
    ):
        if given:
            raise UserError(f"{opt} is not used by --scene laser")
    if args.uncertainty != "laplace":
        raise UserError(
            "--scene laser reports Laplace intervals (with the held start's uncertainty "
            "added); --uncertainty profile / posterior are for the histotripsy fits"
        )
    if args.model == "both":
        raise UserError("--scene laser fits one model at a time: --model nh or --model qlkv")
    if args.protocol == "imr" and args.vapor != "diffusion":
        raise UserError("--protocol imr runs with vapour mass transfer: leave --vapor out")
    if args.collapses < 1:
        raise UserError(f"--collapses must be a positive integer, got {args.collapses}")
    from ..rheometry.laser import fit_laser
    from ..rheometry.laser_report import first_rebound, format_laser_table, laser_rows
    from ..rheometry.transforms import AffineTransform
    from ..rheometry.transforms import canonical_name as _canon
    from ..rheometry.verdict import convergence_verdict
    from ._inputs import read_records

    records = [r for f in args.data for r in read_records(f, args)]  # an ensemble: K
    points = 12 if args.points is None else args.points
    vapor = {"diffusion": "diffusion", "saturated": True, "frozen": "frozen", "none": False}[
        args.vapor
    ]
    protocol: dict[str, str | None] = (
        {"start": "frames", "R_eq": None, "initial_gas": "imrax"}
        if args.protocol == "imrax"
        else {"start": "frame", "R_eq": "tail", "initial_gas": "imr"}
    )
    from .._components import gel_class

    # the parameters a laser fit puts on a linear scale (G, alpha: their intervals may
    # reach 0, the NH limit, instead of an unbounded log interval), as the gel declares
    transforms = {
        p.name: AffineTransform(0.0, p.linear_scale)
        for p in gel_class(args.model).parameters
        if p.linear_scale is not None
    }
    if args.R_eq is not None:
        protocol["R_eq"] = None if args.R_eq == "fit" else "tail"
        if protocol["R_eq"] is None and protocol["initial_gas"] == "imr":
            raise UserError("--protocol imr holds R_eq at the tail: leave --R-eq out")
    options = {}
    if args.max_iterations is not None:
        options["max_iterations"] = args.max_iterations
    init = parse_init(args.init) or None
    if init is not None:
        init = {_canon(k): v for k, v in init.items()}
    if not args.quiet:
        print(
            f"imrax fit: laser scene, {args.model}, protocol {args.protocol}, vapour "
            f"{args.vapor} ({points} points); coarse grid start, then Levenberg-Marquardt",
            file=sys.stderr,
            flush=True,
        )
    common: dict[str, Any] = dict(
        n_collapses=args.collapses,
        gas="energy",
        n_points=points,
        vapor=vapor,
        transforms=transforms,
        rtol=args.rtol,
        **protocol,
        **options,
    )
    if args.model == "qlkv" and init is None:
        # QLKV's coarse grid alone can miss the NH valley: start from the NH optimum
        from ..rheometry.laser import fit_laser_qlkv

        if not args.quiet:
            print(
                "imrax fit: QLKV from the NH optimum (an NH fit first, then the better of "
                "alpha = 0 and a small grid about it)",
                file=sys.stderr,
                flush=True,
            )
        res = fit_laser_qlkv(records, **common)
    else:
        res = fit_laser(records, args.model, init=init, **common)
    summary = res.summary()
    rows = laser_rows(summary)
    sigma_m = [float(s) * float(res.record(k).R_scale) for k, s in enumerate(res.record_sigma())]
    rebounds = [first_rebound(res, k) for k in range(res.n_records)]
    for rec in records:
        print(f"record          {rec.source or rec.name} {rec.name} ({len(rec)} frames)")
    print(
        f"model           {args.model}, laser scene, protocol {args.protocol} "
        f"(start: {summary['start']['rule'] if summary['start'] else 'free'}; R_eq "
        f"{summary['start']['R_eq'] if summary['start'] else 'fitted'}), vapour {args.vapor}, "
        f"{points} gas points"
    )
    print(
        f"converged       {convergence_verdict(res.converged, res.message)}; "
        f"{res.n_steps} iterations, "
        f"{res.wall_time:.1f} s ({res.compile_time:.1f} s compiling)"
    )
    for k, s in enumerate(sigma_m):
        rb = rebounds[k]
        rb_text = (
            f"; first rebound {rb['model_m'] * 1e6:.1f} um (data {rb['data_m'] * 1e6:.1f} um)"
            if rb["data_m"] is not None and rb["model_m"] is not None
            else ""
        )
        print(f"residual        {s * 1e6:.2f} um rms ({res.n_frames} frames){rb_text}")
    print(format_laser_table({**summary, "n_records": res.n_records}))
    out = {
        "scene": "laser",
        "model": args.model,
        "protocol": args.protocol,
        "vapor": args.vapor,
        "gas_points": points,
        "data": [os.path.abspath(f) for f in args.data],
        **{k: v for k, v in summary.items() if k != "parameters"},
        "interval_method": "laplace",
        "parameters": [{**r, "interval": "laplace"} for r in rows],
        "residual_rms_m": sigma_m,
        "first_rebound": rebounds,
    }
    write_json(out, args.out)
    if args.plot:
        from ..rheometry.laser_report import plot_laser_fit

        plot_laser_fit(res, args.plot, title=f"{os.path.basename(args.data[0])}: {args.model}, "
                       f"protocol {args.protocol}, vapour {args.vapor}")  # fmt: skip
        print(f"wrote           {args.plot}")
    return 0 if res.converged else 1
