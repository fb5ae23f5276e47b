"""`imrax fit DATA.csv --model qlkv|nh --out fit.json [--plot fit.png] [--force]`.

The options are defined here, outside `imrax.rheometry`, so that building the CLI parser does
not import the inversion stack (it is imported when the command runs). Fits a model to a
radius-vs-time record, prints a table of estimates with standard errors,
95 % intervals and correlations, and writes them as JSON. Existing output files are only
overwritten with `--force` (checked before the fit starts).
"""

from __future__ import annotations

import json
import math
import os


def add_arguments(parser) -> None:
    """Add the `fit` subcommand's arguments to an `argparse` parser."""
    parser.add_argument("data", help="CSV record with header t_s,R_m (SI units unless "
                        "--time-unit / --radius-unit say otherwise)")
    parser.add_argument("--model", default="qlkv", choices=["qlkv", "nh", "both"],
                        help="gel model: quadratic-law Kelvin-Voigt, neo-Hookean, or both "
                        "(fits both and compares them by AIC/BIC; default %(default)s)")
    parser.add_argument("--method", default="lm", choices=["lm", "optax"],
                        help="Levenberg-Marquardt (forward-mode Jacobians) or optax L-BFGS "
                        "(reverse-mode gradients) (default %(default)s)")
    parser.add_argument("--gas", default="energy", choices=["energy", "polytropic", "isothermal"],
                        help="gas model of the fit (default: energy equation)")
    parser.add_argument("--points", type=int, default=25,
                        help="grid points of the energy equation (default 25)")
    parser.add_argument("--window", default="first_collapse",
                        help="frames fitted: first_collapse (default), max_radius, "
                        "second_collapse, all, or an end time in s on the record's clock")
    parser.add_argument("--init", action="append", metavar="NAME=VALUE",
                        help="initial value in SI units, e.g. --init G=1e3 --init R0=0.3e-6 "
                        "(names: G, alpha, mu, R0, t_offset; repeatable)")
    parser.add_argument("--multistart", type=int, default=1,
                        help="number of starts (vmapped; default 1)")
    parser.add_argument("--max-steps", type=int, default=None,
                        help="iteration budget of the optimiser")
    parser.add_argument("--rtol", type=float, default=1e-5,
                        help="relative tolerance of the forward solves (default 1e-5)")
    parser.add_argument("--time-column", default="t_s", help="time column (default t_s)")
    parser.add_argument("--radius-column", default="R_m", help="radius column (default R_m)")
    parser.add_argument("--time-unit", default="s", help="unit of the time column: s, ms, us")
    parser.add_argument("--radius-unit", default="m", help="unit of the radius column: m, mm, "
                        "um")
    parser.add_argument("--out", help="JSON file to write the results to")
    parser.add_argument("--plot", help="image file (e.g. fit.png): data, fit and residuals")
    parser.add_argument("--force", action="store_true", help="overwrite --out / --plot")


def _parse_init(items):
    from .cli import parse_assignments
    from .rheometry.transforms import canonical_name

    return {canonical_name(k): v for k, v in parse_assignments(items, "--init", "G=1e3").items()}


def _parse_window(text):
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


def run(args) -> int:
    """Run the `fit` subcommand; returns the exit status (0 when the fit converged)."""
    for path in (args.out, args.plot):
        if path and os.path.exists(path) and not args.force:
            raise ValueError(f"{path} exists; pass --force to overwrite it")
    from .rheometry import compare as _compare
    from .rheometry.data import load_csv
    from .rheometry.fit import default_initial, fit

    data = load_csv(args.data, time_column=args.time_column, radius_column=args.radius_column,
                    time_unit=args.time_unit, radius_unit=args.radius_unit)
    init_over = _parse_init(args.init)
    models = ["nh", "qlkv"] if args.model == "both" else [args.model]
    options = {"rtol": args.rtol}
    if args.max_steps is not None:
        options["max_steps"] = args.max_steps
    results = {}
    for model in models:
        init = {**default_initial(model), **{k: v for k, v in init_over.items()
                                              if not (model == "nh" and k == "stiffening")}}
        res = fit(data, model, method=args.method, init=init, window=_parse_window(args.window),
                  gas=args.gas, n_points=args.points, multistart=args.multistart, **options)
        results[model] = res
        unc = res.uncertainty()
        print(f"record          {args.data} ({len(data)} frames; {res.n_frames} fitted, "
              f"window t <= {float(res.misfit.t_window):.6g} s)")
        print(f"model           {model} (gas={args.gas}), method {res.method}")
        print(f"converged       {res.converged} ({res.message}); {res.n_steps} iterations, "
              f"{res.wall_time:.1f} s ({res.compile_time:.1f} s compiling)")
        print(f"evaluations     {res.evaluations}")
        print(f"residual        {res.sigma * float(res.misfit.R_scale) * 1e6:.3f} um rms "
              f"({100 * res.sigma:.2f} % of R_max)")
        print(unc.format())
        print()
    summary = {m: r.summary() for m, r in results.items()}
    out = summary[models[0]] if len(models) == 1 else {"fits": summary}
    if len(models) > 1:
        cmp = _compare.compare_models(results)
        print(_compare.format_comparison(cmp))
        out["comparison"] = cmp
    out["data"] = os.path.abspath(args.data)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(_finite(out), f, indent=2)
        print(f"wrote           {args.out}")
    if args.plot:
        first = results[models[0]]
        others = {m: r for m, r in results.items() if m != models[0]}
        _compare.plot_fit(first, args.plot, others=others, title=os.path.basename(args.data))
        print(f"wrote           {args.plot}")
    return 0 if all(r.converged for r in results.values()) else 1
