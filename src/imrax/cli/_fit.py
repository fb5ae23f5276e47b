"""`imrax fit DATA.csv --model qlkv|nh --out fit.json [--plot fit.png] [--force]`, and
`imrax fit MANIFEST.csv ...` (or `imrax fit A.csv B.csv ... --amplitudes P1,P2,...`) for a
histotripsy pressure series.

The options are defined here, outside `imrax.rheometry`, so that building the CLI parser does
not import the inversion stack (it is imported when the command runs). Fits a model to a
radius-vs-time record, prints a table of estimates with standard errors,
95 % intervals and correlations, and writes them as JSON. A series (a manifest with the header
`file,amplitude_Pa`, or several records with their amplitudes) is fitted jointly
([`imrax.rheometry.series.fit_series`][]): a shared table of the gel's parameters and a
per-record table of each record's R0, time offset and residual. Existing output files are only
overwritten with `--force` (checked before the fit starts).
"""

from __future__ import annotations

import json
import math
import os
import sys
from typing import Any

from .._components import GASES, GELS


def add_arguments(parser) -> None:
    """Add the `fit` subcommand's arguments to an `argparse` parser."""
    parser.add_argument(
        "data",
        nargs="+",
        metavar="DATA",
        help="CSV record with header t_s,R_m (SI units unless "
        "--time-unit / --radius-unit say otherwise); or a series manifest "
        "(header file,amplitude_Pa: each record's CSV, relative to the "
        "manifest, and its pulse amplitude in Pa; further columns are kept); "
        "or several records with --amplitudes",
    )
    parser.add_argument(
        "--amplitudes",
        metavar="P1,P2,...",
        help="series of several record files: their pulse amplitudes in Pa, "
        "comma-separated, in the files' order, e.g. --amplitudes "
        "-20e6,-24e6,-30e6",
    )
    parser.add_argument(
        "--model",
        default="qlkv",
        choices=[*GELS, "both"],
        help="gel model: qlkv (quadratic-law Kelvin-Voigt), nh (neo-Hookean), "
        "zener / nh-zener (standard linear solid: a Maxwell arm of relaxation "
        "time lambda beside the spring), newtonian, or both (fits qlkv and nh "
        "and compares them by AIC/BIC; one record only; default %(default)s)",
    )
    parser.add_argument(
        "--scene",
        default="histotripsy",
        choices=["histotripsy", "laser"],
        help="histotripsy (a nucleus driven by the pulse; default) or laser (a laser-"
        "nucleated bubble oscillating freely from its maximum radius: the fit of "
        "docs/real_data.md, window from the peak through --collapses collapses)",
    )
    parser.add_argument(
        "--protocol",
        default="imrax",
        choices=["imrax", "imr"],
        help="--scene laser: imrax (default: the peak's time and radius from the frames "
        "around it, R_eq fitted) or imr (the IMR codes' way: t = 0 and R_max at the "
        "frame of largest radius, R_eq held at the tail's median radius, their initial "
        "gas); both with vapour mass transfer unless --vapor says otherwise "
        "(docs/real_data.md)",
    )
    parser.add_argument(
        "--vapor",
        default="diffusion",
        choices=["diffusion", "saturated", "frozen", "none"],
        help="--scene laser: water vapour in the bubble: diffusion (evaporation and "
        "condensation at the rate diffusion allows, docs/mass_transfer.md; default), "
        "saturated (instant), frozen (none) or none (no vapour)",
    )
    parser.add_argument(
        "--R-eq",
        dest="R_eq",
        default=None,
        choices=["fit", "tail"],
        help="--scene laser: R_eq fitted (the imrax protocol's default) or held at the "
        "record's tail radius, the median of the last 20 %% of the frames (the imr "
        "protocol's)",
    )
    parser.add_argument(
        "--collapses",
        type=int,
        default=3,
        help="--scene laser: collapses in the window (default 3)",
    )
    parser.add_argument(
        "--method",
        default=None,
        choices=["lm", "optax"],
        help="Levenberg-Marquardt (forward-mode Jacobians) or optax L-BFGS "
        "(reverse-mode gradients) (default lm; a series: lm)",
    )
    parser.add_argument(
        "--gas",
        default="energy",
        choices=GASES,
        help="gas model of the fit (default: energy equation; reduced: "
        "Preston's reduced-order heat transfer, 2.5-2.8x faster, R(t) within "
        "4e-4 of R_max of the energy equation, docs/performance.md)",
    )
    parser.add_argument(
        "--points",
        type=int,
        default=None,
        help="grid points of the gas (energy equation or vapour diffusion; default 25, "
        "--scene laser 12)",
    )
    parser.add_argument(
        "--window",
        default=None,
        help="frames fitted: first_collapse (default), max_radius, "
        "second_collapse, all, or an end time in s on the record's clock "
        "(a series fits every frame of every record)",
    )
    parser.add_argument(
        "--init",
        action="append",
        metavar="NAME=VALUE",
        help="initial value in SI units, e.g. --init G=1e3 --init R0=0.3e-6 "
        "(names: G, alpha, mu, R0, t_offset; repeatable; in a series R0 and "
        "t_offset start every record there instead of at the start scan's "
        "values)",
    )
    parser.add_argument(
        "--multistart",
        type=int,
        default=1,
        help="number of starts (vmapped; default 1; one record only)",
    )
    parser.add_argument(
        "--max-iterations",
        type=int,
        default=None,
        help="iteration budget of the optimiser (default 40; a series: 60); "
        "the forward solves' step budget is not changed",
    )
    parser.add_argument(
        "--pad-to",
        type=int,
        default=None,
        metavar="N",
        help="a series: frames each record is padded to (default the "
        "longest record rounded up to a multiple of 64)",
    )
    parser.add_argument(
        "--rtol",
        type=float,
        default=1e-5,
        help="relative tolerance of the forward solves (default 1e-5)",
    )
    parser.add_argument("--time-column", default="t_s", help="time column (default t_s)")
    parser.add_argument("--radius-column", default="R_m", help="radius column (default R_m)")
    parser.add_argument("--time-unit", default="s", help="unit of the time column: s, ms, us")
    parser.add_argument("--radius-unit", default="m", help="unit of the radius column: m, mm, um")
    parser.add_argument(
        "--uncertainty",
        default="laplace",
        choices=["laplace", "profile", "posterior"],
        help="how the intervals are computed: laplace (the curvature at the "
        "optimum; instant), profile (the others re-fitted along a grid of "
        "each parameter and of the best-identified elastic combination: "
        "honest along curved valleys and for unidentified parameters; "
        "minutes) or posterior (NUTS or, with --sampler smc, tempered SMC, with "
        "physical priors, R-hat and ESS reported; minutes to tens of minutes). "
        "Default laplace",
    )
    parser.add_argument(
        "--uncertainty-plot",
        metavar="PNG",
        help="with --uncertainty profile or posterior: image file of the "
        "profiles, or the corner plot",
    )
    parser.add_argument(
        "--sampler",
        default="nuts",
        choices=["nuts", "smc"],
        help="--uncertainty posterior: nuts (chains started at the optimum; default) or "
        "smc (tempered sequential Monte Carlo: --chains independent runs of --draws "
        "particles, spread from a widened Laplace approximation; for a long curved "
        "valley such as QLKV's G-alpha one, where NUTS's chains stay where they start)",
    )
    parser.add_argument(
        "--chains",
        type=int,
        default=4,
        help="--uncertainty posterior: chains, or SMC runs (default 4; NUTS's chains are "
        "split over the CPU's cores, as many as divide the chains)",
    )
    parser.add_argument(
        "--draws",
        type=int,
        default=500,
        help="--uncertainty posterior: draws per chain after warm-up, or particles per "
        "SMC run (default 500)",
    )
    parser.add_argument(
        "--warmup",
        type=int,
        default=300,
        help="--uncertainty posterior: warm-up iterations (default 300)",
    )
    parser.add_argument("--out", help="JSON file to write the results to")
    parser.add_argument("--plot", help="image file (e.g. fit.png): data, fit and residuals")
    parser.add_argument("--force", action="store_true", help="overwrite --out / --plot")
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress lines on stderr (start scan, compilation, iterations)",
    )


def _parse_init(items):
    from ..rheometry.transforms import canonical_name
    from ._common import parse_assignments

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
    if args.uncertainty_plot and args.uncertainty == "laplace":
        raise ValueError(
            "--uncertainty-plot draws the profiles or the posterior: add "
            "--uncertainty profile or --uncertainty posterior"
        )
    for opt in ("chains", "draws", "warmup"):
        if getattr(args, opt) < 1:
            raise ValueError(f"--{opt} must be a positive integer, got {getattr(args, opt)}")
    for path in (args.out, args.plot, args.uncertainty_plot):
        if path and os.path.exists(path) and not args.force:
            raise ValueError(f"{path} exists; pass --force to overwrite it")
    if args.plot or args.uncertainty_plot:  # before the fit, not after it
        from .._extras import require_matplotlib

        require_matplotlib("--plot" if args.plot else "--uncertainty-plot")
    if args.uncertainty == "posterior":
        from .._extras import require_sampler

        require_sampler("--uncertainty posterior")
    if args.scene == "laser":
        return _run_laser(args)
    if args.points is None:
        args.points = 25
    from ..rheometry.series import is_manifest

    files = list(args.data)
    if len(files) > 1 or args.amplitudes is not None or is_manifest(files[0]):
        return _run_series(args, files)
    args.data = files[0]
    if args.method is None:
        args.method = "lm"
    if args.window is None:
        args.window = "first_collapse"
    return _run_single(args)


def _run_single(args) -> int:
    """One record: the fit of `imrax.rheometry.fit` (unchanged behaviour)."""
    from ..rheometry import compare as _compare
    from ..rheometry.data import load_csv
    from ..rheometry.fit import default_initial, fit
    from ..rheometry.losses import Misfit, gel_class

    data = load_csv(
        args.data,
        time_column=args.time_column,
        radius_column=args.radius_column,
        time_unit=args.time_unit,
        radius_unit=args.radius_unit,
    )
    init_over = _parse_init(args.init)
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
            window=_parse_window(args.window),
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
            f"converged       {res.converged} ({res.message}); {res.n_steps} iterations, "
            f"{res.wall_time:.1f} s ({res.compile_time:.1f} s compiling)"
        )
        print(f"evaluations     {res.evaluations}")
        print(
            f"residual        {res.sigma * float(res.misfit.R_scale) * 1e6:.3f} um rms "
            f"({100 * res.sigma:.2f} % of R_max)"
        )
        print(unc.format())
        if args.uncertainty != "laplace":
            profiles[model] = _intervals(res, args)
        print()
    summary = {m: _with_intervals(r.summary(), profiles.get(m)) for m, r in results.items()}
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
    if args.uncertainty_plot:
        _plot_profiles(profiles, args)
    return 0 if all(r.converged for r in results.values()) else 1


def _profiles(res, args):
    """Profile intervals of a fit (printed), `{label: Profile}`."""
    from ..rheometry.profile import format_profiles, profile_all

    if not args.quiet:
        print(
            "imrax fit: profiling every parameter (a re-fit per grid point)",
            file=sys.stderr,
            flush=True,
        )
    profs = profile_all(res)
    print(format_profiles(profs))
    return profs


def _posterior(res, args):
    """The posterior of a fit (NUTS or SMC; printed), an
    `imrax.rheometry.posterior.Posterior`."""
    from ..rheometry.posterior import sample

    smc = getattr(args, "sampler", "nuts") == "smc"
    if not args.quiet:
        how = (
            f"tempered SMC, {args.chains} runs x {args.draws} particles"
            if smc
            else f"{args.chains} chains x {args.warmup} warm-up + {args.draws} draws"
        )
        print(f"imrax fit: sampling the posterior ({how})", file=sys.stderr, flush=True)
    post = sample(
        res,
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        sampler="smc" if smc else "nuts",
    )
    print(post.format())
    return post


def _with_posterior_intervals(rows, post):
    """Parameter rows with the posterior's equal-tailed interval in `lower` / `upper` (the
    Laplace one kept as `laplace_lower` / `laplace_upper`) and its diagnostics."""
    by_name = {r["name"]: r for r in post.table()}
    out = []
    for row in rows:
        p = by_name.get(row["name"])
        if p is None:
            out.append({**row, "interval": "laplace"})
            continue
        out.append(
            {
                **row,
                "interval": "posterior",
                "lower": p["lower"],
                "upper": p["upper"],
                "median": p["median"],
                "rhat": p["rhat"],
                "ess_bulk": p["ess_bulk"],
                "prior": p["prior"],
                "laplace_lower": row["lower"],
                "laplace_upper": row["upper"],
            }
        )
    return out


def _intervals(res, args):
    """The profiles (`{label: Profile}`) or the posterior of a fit, as `--uncertainty`
    asks (printed)."""
    return _profiles(res, args) if args.uncertainty == "profile" else _posterior(res, args)


def _interval_rows(rows, profs):
    """`(rows, extra)`: parameter rows with the interval method named in each (and the
    profile or posterior interval in `lower` / `upper` when computed), and the JSON
    section of the profiles or the posterior (`{}` for Laplace)."""
    if profs is None:
        return [{**r, "interval": "laplace"} for r in rows], {}
    if not isinstance(profs, dict):  # a posterior
        return _with_posterior_intervals(rows, profs), {"posterior": profs.summary()}
    from ..rheometry.profile import with_profile_intervals

    return (
        with_profile_intervals(rows, profs),
        {"profiles": {label: p.as_dict() for label, p in profs.items()}},
    )


def _with_intervals(summary, profs):
    """A fit's JSON summary with the interval method named (and the profile or posterior
    intervals in the parameter rows when computed)."""
    rows, extra = _interval_rows(summary["parameters"], profs)
    method = "laplace" if profs is None else "profile" if isinstance(profs, dict) else "posterior"
    return {**summary, "interval_method": method, "parameters": rows, **extra}


def _plot_profiles(profiles, args):
    from ..rheometry.profile import plot_profiles

    for model, profs in profiles.items():
        path = args.uncertainty_plot
        if len(profiles) > 1:
            stem, ext = os.path.splitext(path)
            path = f"{stem}-{model}{ext}"
            if os.path.exists(path) and not args.force:
                raise ValueError(f"{path} exists; pass --force to overwrite it")
        if isinstance(profs, dict):
            plot_profiles(profs, path, title=f"{os.path.basename(str(args.data))}: {model}")
        else:
            profs.plot_corner(path)
        print(f"wrote           {path}")


# --------------------------------------------------------------------------------------
# A series: a manifest, or several records with --amplitudes


def _series_records(args, files):
    """The series' `SeriesRecord`s and a label of where they came from."""
    from ..rheometry.data import load_csv
    from ..rheometry.series import (
        SeriesRecord,
        check_amplitudes,
        is_manifest,
        load_manifest,
    )
    from ._common import UserError
    from ._design import _numbers

    read = {
        "time_column": args.time_column,
        "radius_column": args.radius_column,
        "time_unit": args.time_unit,
        "radius_unit": args.radius_unit,
    }
    manifests = [f for f in files if is_manifest(f)]
    if manifests:
        if len(files) > 1:
            raise UserError(
                f"{manifests[0]} is a series manifest: give one manifest, or "
                "record files with --amplitudes, not both"
            )
        if args.amplitudes is not None:
            raise UserError(
                f"--amplitudes: {files[0]} is a manifest, which lists each "
                "record's amplitude (column amplitude_Pa); drop --amplitudes"
            )
        return load_manifest(files[0], **read), files[0]
    if args.amplitudes is None:
        raise UserError(
            f"{len(files)} record files: give each one's pulse amplitude in Pa "
            "with --amplitudes P1,P2,... (or list them in a manifest with the "
            "header file,amplitude_Pa)"
        )
    amps = _numbers(args.amplitudes, "--amplitudes")
    if len(amps) != len(files):
        raise UserError(
            f"--amplitudes: {len(amps)} value(s) for {len(files)} record file(s): "
            "give one amplitude in Pa per file, in the files' order"
        )
    check_amplitudes(amps, [f"--amplitudes value {i + 1} ({f})" for i, f in enumerate(files)])
    seen = {}
    for i, f in enumerate(files):
        key = os.path.normcase(os.path.abspath(f))
        if key in seen:
            raise UserError(
                f"record file {f} is given twice (positions {seen[key] + 1} and "
                f"{i + 1}): list each record once"
            )
        seen[key] = i
    stems = [os.path.splitext(os.path.basename(f))[0] for f in files]
    names = [s if stems.count(s) == 1 else f for s, f in zip(stems, files)]
    recs = []
    for f, a, n in zip(files, amps, names):
        recs.append(
            SeriesRecord(
                data=load_csv(f, name=n, **read),
                amplitude=float(a),
                name=n,
                file=os.path.abspath(f),
            )
        )
    return recs, f"{len(files)} record files"


def _rows_with_rel(rows, level):
    """`JointFitResult.table()` rows in the single fit's JSON shape (`rel_se` for the
    log-scaled parameters, i.e. all but the time offset)."""
    out = []
    for r in rows:
        rel = None if r["name"] == "t_offset" or not r["value"] else r["se"] / abs(r["value"])
        out.append(
            {
                "name": r["name"],
                "label": r["label"],
                "unit": r["unit"],
                "value": r["value"],
                "se": r["se"],
                "rel_se": rel,
                "lower": r["lower"],
                "upper": r["upper"],
                "level": level,
                "identified": r["identified"],
            }
        )
    return out


def _series_report(res, recs, level=0.95):
    """`(shared rows, per-record dicts)` of a series fit, in SI units."""
    from ..rheometry.series import failed_records

    rows = res.table(level)
    shared = _rows_with_rel([r for r in rows if r["record"] is None], level)
    bad = set(failed_records(res))
    sig = res.record_sigma()
    records = []
    for k, rec in enumerate(recs):
        name = res.misfit.names[k]
        m = res.misfit.record(k)
        scale = float(m.R_scale)
        local = _rows_with_rel([r for r in rows if r["record"] == name], level)
        records.append(
            {
                "name": name,
                "file": rec.file,
                "amplitude_Pa": rec.amplitude,
                "metadata": dict(rec.metadata),
                "n_frames": len(rec.data),
                "parameters": local,
                **{r["name"] + ("_m" if r["name"] == "R0" else "_s"): r["value"] for r in local},
                "residual_rms_m": float(sig[k]) * scale,
                "residual_rms_rel": float(sig[k]),
                "R_max_m": scale,
                "solve_failed": name in bad,
            }
        )
    return shared, records


def _format_series(res, shared, records) -> str:
    pct = "95 % Laplace interval"
    lines = [
        "shared parameters:",
        (f"  {'parameter':<14} {'value':>12} {'std err':>11} {'rel':>8}   {pct:<27} identified"),
    ]
    for r in shared:
        label = f"{r['label']} [{r['unit']}]" if r["unit"] not in ("", "-") else r["label"]
        rel = "" if r["rel_se"] is None else f"{100 * r['rel_se']:7.2f}%"
        lines.append(
            f"  {label:<14} {r['value']:12.5g} {r['se']:11.3g} {rel:>8}   "
            f"[{r['lower']:11.4g}, {r['upper']:11.4g}]  "
            f"{'yes' if r['identified'] else 'NO'}"
        )
    width = max([6] + [len(r["name"]) for r in records])
    lines += [
        "",
        "records:",
        (
            f"  {'record':<{width}} {'p_A [MPa]':>9} {'R0 [um]':>9} {'s.e.':>8} "
            f"{'t_offset [us]':>13} {'s.e. [us]':>9} {'frames':>6} {'rms [um]':>8}"
        ),
    ]
    for r in records:
        p = {row["name"]: row for row in r["parameters"]}
        R0, t0 = p.get("R0"), p.get("t_offset")
        cells = [f"  {r['name']:<{width}} {r['amplitude_Pa'] / 1e6:9.4g}"]
        cells.append(
            f"{R0['value'] * 1e6:9.4g} {100 * R0['rel_se']:7.1f}%" if R0 else f"{'':9} {'':8}"
        )
        cells.append(
            f"{t0['value'] * 1e6:13.4f} {t0['se'] * 1e6:9.3g}" if t0 else f"{'':13} {'':9}"
        )
        cells.append(f"{r['n_frames']:6d} {r['residual_rms_m'] * 1e6:8.3f}")
        lines.append(" ".join(cells) + ("   SOLVE FAILED" if r["solve_failed"] else ""))
    return "\n".join(lines)


def _run_series(args, files) -> int:
    from ._common import UserError

    if args.model == "both":
        raise UserError(
            "--model both compares the models on one record; fit a series with "
            "--model qlkv or --model nh"
        )
    for opt, bad in (
        ("--method optax", args.method == "optax"),
        ("--window", args.window is not None),
        ("--multistart", args.multistart != 1),
    ):
        if bad:
            raise UserError(
                f"{opt} is for one record; a series is fitted by "
                "Levenberg-Marquardt over every frame of every record from its "
                "start scan"
            )
    if args.max_iterations is not None and args.max_iterations < 1:
        raise UserError(f"--max-iterations must be a positive integer, got {args.max_iterations}")
    recs, where = _series_records(args, files)
    init = _parse_init(args.init)
    from ..rheometry.series import failed_records, fit_series, plot_series

    progress = (
        None
        if args.quiet
        else (lambda line: print(f"imrax fit: {line}", file=sys.stderr, flush=True))
    )
    n_frames = sum(len(r.data) for r in recs)
    amps = [r.amplitude for r in recs]
    print(
        f"series          {where} ({len(recs)} records, {n_frames} frames; amplitudes "
        f"{min(amps) / 1e6:.4g} to {max(amps) / 1e6:.4g} MPa)"
    )
    res = fit_series(
        recs,
        model=args.model,
        gas=args.gas,
        n_points=args.points,
        init=init,
        rtol=args.rtol,
        max_iterations=60 if args.max_iterations is None else args.max_iterations,
        pad_to=args.pad_to,
        progress=progress,
    )
    shared, records = _series_report(res, recs)
    local = ", ".join(res.misfit.local) if hasattr(res.misfit, "local") else "R0, t_offset"
    print(
        f"model           {args.model} (gas={args.gas}); shared "
        f"{', '.join(r['label'] for r in shared)}; per record {local}"
    )
    print(
        f"converged       {res.converged} ({res.message}); {res.n_steps} iterations, "
        f"{res.wall_time:.1f} s ({res.compile_time:.1f} s compiling)"
    )
    print(f"residual        {100 * res.sigma:.3f} % of each record's R_max (rms, all records)")
    print(_format_series(res, shared, records))
    profs = None if args.uncertainty == "laplace" else _intervals(res, args)
    shared, extra = _interval_rows(shared, profs)
    summary = res.summary()
    out = {
        "kind": "series",
        "model": args.model,
        "gas": args.gas,
        "n_points": args.points,
        "data": [os.path.abspath(f) for f in files],
        "n_records": len(recs),
        "n_frames": int(res.n_frames),
        "parameters": shared,
        "records": records,
        "failed_records": failed_records(res),
        "loss": float(res.loss),
        "sigma_rel": float(res.sigma),
        "iterations": int(res.n_steps),
        "converged": bool(res.converged),
        "wall_time_s": float(res.wall_time),
        "compile_time_s": float(res.compile_time),
        "message": res.message,
        "correlation": summary.get("correlation"),
        "best_elastic_combination": summary.get("best_elastic_combination"),
        "interval_method": args.uncertainty,
        **extra,
    }
    if args.out:
        with open(args.out, "w") as f:
            json.dump(_finite(out), f, indent=2)
        print(f"wrote           {args.out}")
    if args.plot:
        plot_series(
            res,
            args.plot,
            amplitudes=amps,
            title=f"{os.path.basename(files[0]) if len(files) == 1 else where}: "
            f"{args.model} fit, " + ", ".join(f"{r['label']} = {r['value']:.4g}" for r in shared),
        )
        print(f"wrote           {args.plot}")
    if args.uncertainty_plot:
        args.data = where
        _plot_profiles({args.model: profs}, args)
    bad = out["failed_records"]
    if bad:
        print(
            f"imrax fit: error: the solve of record(s) {', '.join(bad)} failed at the "
            "optimum (their frames carry the penalty residual): check their amplitudes, "
            "or drop them from the series",
            file=sys.stderr,
        )
    return 0 if res.converged and not bad else 1


# --------------------------------------------------------------------------------------
# A laser-cavitation record (or several records of one material)

#: G (1 kPa per unit) and alpha (0.1 per unit) on linear scales in laser fits: their
#: intervals may reach 0 (no elasticity; the NH limit) instead of an unbounded log interval.
_LASER_LINEAR = {"shear_modulus": 1e3, "stiffening": 0.1}


def _laser_record(path, args):
    """A laser record: a CSV in SI (or the given units), or a nondimensional `bdt_yang`
    trial (`trial_NN.csv` with columns `t_nondim,R_nondim` beside a `trials_Rmax.csv`),
    read with [`imrax.rheometry.load_bdt_yang_trial`][]."""
    import pathlib
    import re

    from ..rheometry.data import load_bdt_yang_trial, load_csv

    p = pathlib.Path(path)
    m = re.fullmatch(r"trial_(\d+)\.csv", p.name)
    if m and (p.parent / "trials_Rmax.csv").exists():
        with open(p) as f:
            header = f.readline().strip().split(",")
        if header[:2] == ["t_nondim", "R_nondim"]:
            return load_bdt_yang_trial(p.parent, int(m.group(1)))
    return load_csv(
        path,
        time_column=args.time_column,
        radius_column=args.radius_column,
        time_unit=args.time_unit,
        radius_unit=args.radius_unit,
    )


def _run_laser(args) -> int:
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
    from ..rheometry.joint import fit_laser
    from ..rheometry.laser_report import first_rebound, format_laser_table, laser_rows
    from ..rheometry.transforms import AffineTransform
    from ..rheometry.transforms import canonical_name as _canon

    records = [_laser_record(f, args) for f in args.data]
    points = 12 if args.points is None else args.points
    vapor = {"diffusion": "diffusion", "saturated": True, "frozen": "frozen", "none": False}[
        args.vapor
    ]
    protocol: dict[str, str | None] = (
        {"start": "frames", "R_eq": None, "initial_gas": "imrax"}
        if args.protocol == "imrax"
        else {"start": "frame", "R_eq": "tail", "initial_gas": "imr"}
    )
    from ..rheometry.joint import laser_template
    from ..rheometry.losses import gel_parameters

    fitted = gel_parameters(laser_template(args.model))
    transforms = {n: AffineTransform(0.0, v) for n, v in _LASER_LINEAR.items() if n in fitted}
    if args.R_eq is not None:
        protocol["R_eq"] = None if args.R_eq == "fit" else "tail"
        if protocol["R_eq"] is None and protocol["initial_gas"] == "imr":
            raise UserError("--protocol imr holds R_eq at the tail: leave --R-eq out")
    options = {}
    if args.max_iterations is not None:
        options["max_iterations"] = args.max_iterations
    init = _parse_init(args.init) or None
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
    recs = records if len(records) > 1 else records[0]
    if args.model == "qlkv" and init is None:
        # QLKV's coarse grid alone can miss the NH valley: start from the NH optimum
        from ..rheometry.joint import fit_laser_qlkv

        if not args.quiet:
            print(
                "imrax fit: QLKV from the NH optimum (an NH fit first, then the better of "
                "alpha = 0 and a small grid about it)",
                file=sys.stderr,
                flush=True,
            )
        res = fit_laser_qlkv(recs, **common)
    else:
        res = fit_laser(recs, args.model, init=init, **common)
    summary = res.summary()
    rows = laser_rows(summary)
    sigma_m = [float(s) * float(res.record(k).R_scale) for k, s in enumerate(res.record_sigma())]
    rebounds = [first_rebound(res, k) for k in range(res.n_records)]
    for k, f in enumerate(args.data):
        print(f"record          {f} ({len(records[k])} frames)")
    print(
        f"model           {args.model}, laser scene, protocol {args.protocol} "
        f"(start: {summary['start']['rule'] if summary['start'] else 'free'}; R_eq "
        f"{summary['start']['R_eq'] if summary['start'] else 'fitted'}), vapour {args.vapor}, "
        f"{points} gas points"
    )
    print(
        f"converged       {res.converged} ({res.message}); {res.n_steps} iterations, "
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
    if args.out:
        with open(args.out, "w") as f:
            json.dump(_finite(out), f, indent=2)
        print(f"wrote           {args.out}")
    if args.plot:
        from ..rheometry.laser_report import plot_laser_fit

        plot_laser_fit(res, args.plot, title=f"{os.path.basename(args.data[0])}: {args.model}, "
                       f"protocol {args.protocol}, vapour {args.vapor}")  # fmt: skip
        print(f"wrote           {args.plot}")
    return 0 if res.converged else 1
