"""`imrax fit DATA.csv --model M`: one histotripsy record
([`imrax.rheometry.fit`][]; `--model both` compares QLKV and NH by AIC/BIC)."""

from __future__ import annotations

import argparse
import os

from ._fit_shared import (
    intervals,
    parse_init,
    parse_window,
    plot_intervals,
    read_record,
    with_intervals,
    write_json,
)


def run(args: argparse.Namespace) -> int:
    """One record: the fit of `imrax.rheometry.fit` (unchanged behaviour)."""
    from ..rheometry import compare as _compare
    from ..rheometry.fit import default_initial, fit
    from ..rheometry.problem import Misfit, gel_class
    from ..rheometry.verdict import convergence_verdict

    data = read_record(args.data, args)
    init_over = parse_init(args.init)
    models = ["nh", "qlkv"] if args.model == "both" else [args.model]
    options = {"rtol": args.rtol}
    if args.max_iterations is not None:
        options["max_iterations"] = args.max_iterations
    results, profiles = {}, {}
    for model in models:
        # with --model both, an --init of a parameter one of the models lacks goes to the other
        fitted = gel_class(model).fitted
        assert fitted is not None  # every gel of `GELS` declares its fitted parameters
        own = set(fitted) | {"R0", "t_offset"}
        init = {
            **default_initial(model),
            **{k: v for k, v in init_over.items() if args.model != "both" or k in own},
        }
        res = fit(
            data,
            model,
            method=args.method,
            init=init,
            window=parse_window(args.window),
            gas=args.gas,
            n_points=args.points,
            multistart=args.multistart,
            **options,
        )
        results[model] = res
        assert isinstance(res.misfit, Misfit)  # a fit of one record
        unc = res.uncertainty()
        print(
            f"record          {args.data} ({len(data)} frames; {res.n_frames} fitted, "
            f"window t <= {float(res.misfit.t_window):.6g} s)"
        )
        print(f"model           {model} (gas={args.gas}), method {res.method}")
        print(
            f"converged       {convergence_verdict(res.converged, res.message)}; "
            f"{res.n_steps} iterations, "
            f"{res.wall_time:.1f} s ({res.compile_time:.1f} s compiling)"
        )
        print(f"evaluations     {res.evaluations}")
        print(
            f"residual        {res.sigma * float(res.misfit.R_scale) * 1e6:.3f} um rms "
            f"({100 * res.sigma:.2f} % of R_max)"
        )
        print(unc.format())
        if args.uncertainty != "laplace":
            profiles[model] = intervals(res, args)
        print()
    summary = {m: with_intervals(r.summary(), profiles.get(m)) for m, r in results.items()}
    out = summary[models[0]] if len(models) == 1 else {"fits": summary}
    if len(models) > 1:
        cmp = _compare.compare_models(results)
        print(_compare.format_comparison(cmp))
        out["comparison"] = cmp
    out["data"] = os.path.abspath(args.data)
    write_json(out, args.out)
    if args.plot:
        first = results[models[0]]
        others = {m: r for m, r in results.items() if m != models[0]}
        _compare.plot_fit(first, args.plot, others=others, title=os.path.basename(args.data))
        print(f"wrote           {args.plot}")
    if args.uncertainty_plot:
        plot_intervals(profiles, args)
    return 0 if all(r.converged for r in results.values()) else 1
