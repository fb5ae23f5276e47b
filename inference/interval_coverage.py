"""Do the intervals cover the truth at their stated rate? Laplace against profile likelihood
and the posterior (tempered SMC, or NUTS) over independent noise draws of one QLKV record.

    python inference/interval_coverage.py [--preset agarose-1.0-qlkv] [--amplitude -24e6]
        [--frame-rate 5e6] [--noise 0.01] [--gas polytropic] [--draws 100] [--seed 0]
        [--methods laplace,profile,posterior] [--first 0] [--json out/interval_coverage.json]
    python inference/interval_coverage.py --merge out/a.json out/b.json

Each draw: the record of the design (frames at t = j / frame_rate through the first
collapse, as `imrax.rheometry.design` films them) with Gaussian radius noise of `noise` x
R_max (a frame whose noisy radius is not positive is not seen: weight 0); a
Levenberg-Marquardt fit (`imrax.rheometry.fit_lm`: G, alpha, mu, R0 and the camera offset)
started at the truth; its 95 % Laplace intervals, profile-likelihood intervals
(`imrax.rheometry.profile`; G and alpha followed along their valley to `--valley-z`, the
others started also from points of it) and posterior intervals (`imrax.rheometry.posterior`:
`--sampler smc`, from the optimum and the least identified parameter's profile points; default
priors, or `--prior`) of G, alpha, mu, R0, the elastic combination G alpha^a R0^b (exponents fixed:
the best-identified combination at the truth) and the elastic pressure at the clean record's
largest radius, p_E = -J_E(R0/R_max) (`imrax.rheometry.profile.ElasticPressure`: constant along
the G-alpha valley, where the power law is not). Reported per quantity: how often each
interval holds the truth, the median width (log), and how often a profile side is not
bounded by the data. The JSON is written after every draw, so a study stopped part-way
keeps its draws (`--first` and `--merge` split one over processes or sessions).

The default scene is the Table I camera and noise (5 Mfps, 1 % of R_max) on the 1 % QLKV
gel: G and alpha are not identified there (Cramer-Rao 184 % and 215 %) and the Laplace
interval of G under-covers (0.88 over 100 draws; `--methods laplace` takes 1.5 min,
docs/rheometry.md "Where the Laplace interval under-covers"). A cheap gas model is the
default: the intervals of one model are compared, whatever its gas.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import imrax  # noqa: E402
from imrax import cache, rheometry  # noqa: E402
from imrax.rheometry import design, engine  # noqa: E402
from imrax.rheometry import posterior as post  # noqa: E402
from imrax.rheometry.profile import (  # noqa: E402
    ElasticPressure,
    profile,
    valley_points,
    valley_profile,
    valley_starts,
)

SHARED = ("shear_modulus", "stiffening", "viscosity")
# "elastic_stress" (the JSON key): the elastic pressure p_E = -J_E(R0/R_max)
SHORT = {"elastic": "local", "elastic_stress": "p_E"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="agarose-1.0-qlkv")
    ap.add_argument("--gas", default="polytropic")
    ap.add_argument("--amplitude", type=float, default=-24e6)
    ap.add_argument("--frame-rate", type=float, default=5e6)
    ap.add_argument("--noise", type=float, default=0.01)
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--rtol",
        type=float,
        default=1e-7,
        help="the fits' solver tolerance (the records are made at 1e-9)",
    )
    ap.add_argument(
        "--solver",
        default="Tsit5",
        help="the fits' ODE solver (Tsit5: explicit, accurate for the polytropic "
        "gas at rtol 1e-9; Kvaerno5 or Rodas5P for a stiff gas model)",
    )
    ap.add_argument(
        "--first",
        type=int,
        default=0,
        help="index of the first draw (split a study over processes: the same "
        "seed, --first 0 --draws 50 and --first 50 --draws 50)",
    )
    ap.add_argument(
        "--merge",
        nargs="+",
        metavar="JSON",
        help="print the table of several runs' JSON files together, and exit",
    )
    ap.add_argument(
        "--methods",
        default="laplace,profile",
        help="comma-separated intervals to compare: laplace, profile, posterior "
        "(laplace is always computed)",
    )
    ap.add_argument("--chains", type=int, default=2, help="posterior: chains per draw")
    ap.add_argument("--post-draws", type=int, default=300, help="posterior: draws per chain")
    ap.add_argument("--post-warmup", type=int, default=200, help="posterior: warm-up per chain")
    ap.add_argument("--max-tree-depth", type=int, default=5, help="posterior: NUTS depth cap")
    ap.add_argument(
        "--sampler",
        default="smc",
        choices=("smc", "nuts"),
        help="posterior: tempered SMC (--chains runs of --particles) or NUTS (--chains "
        "chains of --post-warmup + --post-draws)",
    )
    ap.add_argument("--particles", type=int, default=256, help="posterior (SMC): particles a run")
    ap.add_argument(
        "--prior",
        action="append",
        default=[],
        metavar="NAME=KIND:LO:HI",
        help="posterior: a prior instead of the default, e.g. stiffening=LogUniform:1e-4:1 "
        "(KIND Uniform, LogUniform, Normal, LogNormal; repeatable)",
    )
    ap.add_argument("--mcmc-steps", type=int, default=5, help="posterior (SMC): moves a stage")
    ap.add_argument(
        "--valley-deviance",
        type=float,
        default=30.0,
        help="posterior (SMC): the profile points (of the least identified parameter, "
        "to --valley-z) below this deviance centre the reference too",
    )
    ap.add_argument(
        "--decrement-tol",
        type=float,
        default=1e-3,
        help="the fits' stopping rule (Gauss-Newton step left, in standard errors): tight, "
        "because a fit started at the truth and stopped early stays nearer the truth than "
        "the optimum and inflates every coverage (0.05 gave 100 of 100 for mu)",
    )
    ap.add_argument("--max-iterations", type=int, default=300)
    ap.add_argument(
        "--valley-z",
        type=float,
        default=13.8,
        help="how far (in z) the profiles of G and alpha follow the valley (13.8: a factor "
        "1e6 from the optimum); their points start the other profiles' re-fits",
    )
    ap.add_argument(
        "--profile-quantities",
        help="comma-separated quantities to profile (default: all of them), e.g. "
        "elastic_stress to add one to a study whose other profiles are done",
    )
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    methods = ["laplace", *(m for m in args.methods.split(",") if m and m != "laplace")]
    args.priors = _priors(args.prior)
    for m in methods:
        if m not in ("laplace", "profile", "posterior"):
            raise SystemExit(f"--methods: unknown interval {m!r} (laplace, profile, posterior).")
    if args.merge:
        runs = [json.load(open(p)) for p in args.merge]
        merged = _merge(runs)
        report(merged)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(merged, fh, indent=2)
        return
    cache.enable()
    bubble = imrax.with_parameters(
        imrax.preset(args.preset, gas=args.gas), amplitude=args.amplitude
    )
    rep = design.cramer_rao(
        bubble,
        [args.amplitude],
        frame_rate=args.frame_rate,
        noise=args.noise,
        rtol=1e-8,
        atol=1e-10,
    )
    print(rep.table(), flush=True)
    truth = dict(zip(rep.shared, rep.values))
    R0 = float(bubble.R0)
    rec = rep.records[0]
    t = np.arange(0.0, rec.t_window * (1 + 1e-12), 1.0 / args.frame_rate)
    R = np.asarray(
        imrax.simulate(bubble, float(t[-1]), ts=t, rtol=1e-9, atol=1e-11, max_steps=50_000).R
    )
    sigma = rec.noise
    name = "record"
    r0 = "R0"
    truths = {**truth, r0: R0}
    quantities = [*SHARED, r0, "elastic", "elastic_stress"]
    noise = np.random.default_rng(args.seed).standard_normal((args.first + args.draws, R.size))
    exps = _elastic_exponents(t, R, bubble, truths, args)
    print(
        "elastic combination (fixed, from the Fisher information at the truth):", exps, flush=True
    )
    # the elastic pressure at the clean record's largest radius (fixed: the same quantity
    # in every draw)
    stress = ElasticPressure(radius=float(R.max()))
    true_q = {
        **truths,
        "elastic": math.exp(sum(e * math.log(truths[n]) for n, e in exps.items())),
        "elastic_stress": float(stress.value(truths)),
    }
    combos = {"elastic": exps, "elastic_stress": stress}
    to_profile = quantities if not args.profile_quantities else args.profile_quantities.split(",")
    for q in to_profile:
        if q not in quantities:
            raise SystemExit(f"--profile-quantities: unknown {q!r} (one of {quantities}).")
    draws = []
    out = {
        "preset": args.preset,
        "gas": args.gas,
        "amplitude": args.amplitude,
        "frame_rate": args.frame_rate,
        "noise": args.noise,
        "seed": args.seed,
        "solver": args.solver,
        "rtol": args.rtol,
        "elastic_exponents": exps,
        "stress_radius": stress.radius,
        "profiled": to_profile if "profile" in methods else [],
        "methods": methods,
        "posterior_settings": (
            {
                "sampler": args.sampler,
                "chains": args.chains,
                **(
                    {
                        "particles": args.particles,
                        "mcmc_steps": args.mcmc_steps,
                        "reference": "the optimum and the least identified parameter's "
                        f"profile points to z {args.valley_z} below deviance "
                        f"{args.valley_deviance}",
                    }
                    if args.sampler == "smc"
                    else {
                        "draws": args.post_draws,
                        "warmup": args.post_warmup,
                        "max_tree_depth": args.max_tree_depth,
                    }
                ),
                "priors": {
                    "defaults": "imrax.rheometry.posterior.default_priors",
                    **{k: v.to_dict() for k, v in args.priors.items()},
                },
            }
            if "posterior" in methods
            else None
        ),
        "quantities": quantities,
        "draws": draws,
    }
    for d in range(args.first, args.first + args.draws):
        t0 = time.perf_counter()
        res = _fit_draw(t, R + sigma * noise[d], sigma, bubble, {**truth, "R0": R0}, args, name)
        t_fit = time.perf_counter() - t0
        unc = res.uncertainty()
        row = {
            "draw": d,
            "converged": bool(res.converged),
            "iterations": int(res.n_steps),
            "fit_s": t_fit,
        }
        pr = None
        seeds = []
        if "posterior" in methods:
            tp = time.perf_counter()
            valley = None
            if args.sampler == "smc":
                # the least identified parameter's profile along its valley: it centres
                # the SMC reference and starts the profiles' re-fits
                valley = valley_profile(res, max_z=args.valley_z)
                seeds.append(valley)
            pr, moved = _posterior(res, args, seed=d, valley=valley)
            s = pr.summary()
            row["posterior_run"] = {
                "start_moved_inside_priors": moved,
                "seconds": time.perf_counter() - tp,
                "compile_s": float(pr.compile_time),
                "gradients": int(s["gradients"]),
                "evaluations": int(s.get("evaluations", 0)),
                "max_rhat": float(s["max_rhat"]),
                "min_ess_bulk": float(s["min_ess_bulk"]),
                "divergences": int(np.sum(pr.sample_stats["diverging"])),
            }
        profs = {}
        if "profile" in methods:
            # the least identified first; every later profile also starts its re-fits
            # from the earlier ones' confidence sets (`profile.valley_starts`)
            order = sorted(quantities[:4], key=lambda q: -float(unc.se_z[unc.index(q)]))
            for q in [*order, *combos]:
                if q not in to_profile:
                    continue
                wide = q in ("shear_modulus", "stiffening")
                profs[q] = profile(
                    res,
                    combos.get(q, q),
                    starts=valley_starts([*seeds, *profs.values()]),
                    # G and alpha: the valley is followed to a factor 1e6 from the optimum
                    **({"max_z": args.valley_z, "extend": 3} if wide else {}),
                )
        for q in quantities:
            truth_q = true_q[q]
            if q == "elastic_stress":
                lap = stress.laplace(res)
            elif q == "elastic":
                c = unc.combination(exps)
                lap = (c["lower"], c["upper"])
            else:
                k = unc.index(q)
                lap = (float(unc.lower[k]), float(unc.upper[k]))
            row[q] = {"truth": truth_q, "laplace": lap}
            if q in profs:
                prof = profs[q]
                row[q]["profile"] = (prof.lower, prof.upper)
                row[q]["bounded"] = [prof.lower_bounded, prof.upper_bounded]
            if pr is not None:
                if q == "elastic_stress":
                    x = np.asarray(stress.value({n: np.ravel(v) for n, v in pr.draws.items()}))
                    lo, hi = np.quantile(x, [0.025, 0.975])
                    row[q]["posterior"] = (float(lo), float(hi))
                elif q == "elastic":
                    x = np.exp(sum(e * np.log(np.ravel(pr.draws[n])) for n, e in exps.items()))
                    lo, hi = np.quantile(x, [0.025, 0.975])
                    row[q]["posterior"] = (float(lo), float(hi))
                else:
                    row[q]["posterior"] = pr.interval(q, 0.95)
        row["wall_s"] = time.perf_counter() - t0
        draws.append(row)
        print(
            f"draw {d:3d}: "
            + " ".join(
                f"{SHORT.get(q, q[:5])} "
                + "".join(
                    f"{m[:2]}{'+' if _inside(row[q], m) else '-'}" for m in methods if m in row[q]
                )
                for q in quantities
            )
            + f"  (fit {t_fit:.1f} s, {res.n_steps} iterations, all {row['wall_s']:.1f} s, converged {res.converged})",
            flush=True,
        )
        _write(out, args.json)
    report(out)
    _write(out, args.json)


def _merge(runs):
    """Several runs' draws in one study: the draws of runs split with `--first`, and the
    intervals of runs of other methods on the same draws (the same design and seed), a
    draw's entries joined."""
    keys = ("preset", "gas", "amplitude", "frame_rate", "noise", "seed", "elastic_exponents")
    for r in runs[1:]:
        if any(r.get(k) != runs[0].get(k) for k in keys):
            raise SystemExit(f"--merge: the runs differ in their design ({', '.join(keys)}).")
    if len({r["stress_radius"] for r in runs if "stress_radius" in r}) > 1:
        raise SystemExit("--merge: the runs differ in the elastic pressure's radius.")
    quantities = []
    for r in runs:
        quantities += [q for q in r["quantities"] if q not in quantities]
    methods = []
    for r in runs:
        methods += [m for m in r.get("methods", ["laplace", "profile"]) if m not in methods]
    by = {}
    for r in runs:
        for d in r["draws"]:
            row = by.setdefault(d["draw"], {})
            for k, v in d.items():
                if k in quantities and k in row:
                    row[k] = {**row[k], **v}
                elif k == "wall_s" and k in row:
                    row[k] += v
                else:
                    row[k] = v
    merged = {
        **runs[0],
        "quantities": quantities,
        "methods": methods,
        "draws": [by[k] for k in sorted(by)],
    }
    merged["stress_radius"] = next((r["stress_radius"] for r in runs if "stress_radius" in r), None)
    merged["posterior_settings"] = next(
        (r["posterior_settings"] for r in runs if r.get("posterior_settings")), None
    )
    return merged


def _priors(specs):
    """`--prior NAME=KIND:LO:HI` -> `{name: prior}`."""
    kinds = {k: getattr(post, k) for k in ("Uniform", "LogUniform", "Normal", "LogNormal")}
    out = {}
    for spec in specs:
        try:
            name, rest = spec.split("=", 1)
            kind, a, b = rest.split(":")
            out[name] = kinds[kind](float(a), float(b))
        except (ValueError, KeyError):
            raise SystemExit(
                f"--prior {spec!r}: expected NAME=KIND:A:B with KIND one of {sorted(kinds)}, "
                "e.g. stiffening=LogUniform:1e-4:1."
            ) from None
    return out


def _write(out, path):
    """The run's JSON (written after every draw: a long study stopped part-way keeps its
    draws, which `--merge` combines with another run's)."""
    if path:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w") as fh:
            json.dump(out, fh, indent=2)


def _fit_draw(t, Rd, sigma, bubble, start, args, name="record"):
    """The Levenberg-Marquardt fit of one noisy record `Rd`, started at `start`."""
    # a frame whose noisy radius is not positive is not seen: weight 0 rather than
    # dropped, so that every draw has the same arrays and reuses the compiled code
    seen = Rd > 0
    data = rheometry.from_arrays(
        t, np.where(seen, Rd, sigma), weights=seen.astype(float), name=name
    )
    m = rheometry.make_misfit(
        data,
        bubble,
        window=float(t[-1]),
        solver=args.solver,
        rtol=args.rtol,
        atol=1e-3 * args.rtol,
    )
    return rheometry.fit_lm(
        m,
        {**start, "t_offset": 0.0},
        max_iterations=args.max_iterations,
        decrement_tol=args.decrement_tol,
    )


def _posterior(res, args, seed, valley=None):
    """The draw's posterior (default priors), and whether its start was moved.

    `posterior.sample` refuses a fit whose optimum lies outside a prior's support (a user
    should hear of that conflict); on a weakly identified record a noise draw can put the
    least-squares optimum there (alpha = 66 on the 5 Mfps, 1 % record), yet its posterior
    is as well defined as any other draw's. Leaving such draws out would bias the
    coverage, so their chains start inside the supports (`start="inside"`:
    `posterior.start_inside_priors`; the target density is the same)."""
    if args.sampler == "smc":
        # the SMC reference: Gaussians along the valley of the least identified
        # parameter (its profile's re-fitted points), not only at the optimum
        sampler = post.SMC(
            runs=args.chains,
            particles=args.particles,
            mcmc_steps=args.mcmc_steps,
            reference_points=valley_points(
                res, max_z=args.valley_z, max_deviance=args.valley_deviance, valley=valley
            ),
        )
    else:
        sampler = post.NUTS(
            chains=args.chains,
            draws=args.post_draws,
            warmup=args.post_warmup,
            max_tree_depth=args.max_tree_depth,
        )
    pr = post.sample(res, sampler=sampler, priors=args.priors or None, seed=seed, start="inside")
    return pr, bool(pr.settings.get("start_moved_inside_priors"))


def _inside(q, method):
    """Whether the interval holds the truth. A profile side the data do not bound ends
    where the profile stopped exploring (a factor 1000 from the optimum), not where the
    data say: that side is open, and it holds any value beyond it."""
    lo, hi = q[method]
    if method == "profile":
        lo_b, hi_b = q["bounded"]
        lo, hi = (lo if lo_b else -math.inf), (hi if hi_b else math.inf)
    return bool(lo <= q["truth"] <= hi)


def _elastic_exponents(t, R, bubble, truths, args):
    """The best-identified combination G alpha^a R0^b at the truth (conditional variance of
    ln G given ln alpha, ln R0 from the Fisher information J^T J of the clean record), so
    that every draw, in any process, profiles the same quantity."""
    data = rheometry.from_arrays(t, R, nonpositive="drop", name="record")
    m = rheometry.make_misfit(
        data, bubble, window=float(t[-1]), solver=args.solver, rtol=args.rtol, atol=1e-3 * args.rtol
    )
    z = m.space.to_unconstrained({**truths, "t_offset": 0.0})
    _, J = engine._jacobian(z, engine.as_problem(m))
    C = np.linalg.inv(np.asarray(J).T @ np.asarray(J))
    names = m.space.names
    t_, b = names.index("shear_modulus"), [names.index("stiffening"), names.index("R0")]
    e = -np.linalg.solve(C[np.ix_(b, b)], C[b, t_])
    return {"shear_modulus": 1.0, "stiffening": float(e[0]), "R0": float(e[1])}


def report(out):
    """The coverage table of one run's (or several merged runs') draws."""
    draws, quantities = out["draws"], out["quantities"]
    methods = out.get("methods", ["laplace", "profile"])
    n = len(draws)
    walls = [d["wall_s"] for d in draws]
    print(
        f"\n{n} draws ({sum(d['converged'] for d in draws)} fits converged), median "
        f"{np.median(walls):.1f} s per draw ({', '.join(methods)}); binomial s.e. of a 0.95 "
        f"coverage: {math.sqrt(0.95 * 0.05 / n):.3f}"
    )
    counts = {m: sum(any(m in d.get(q, {}) for q in quantities) for d in draws) for m in methods}
    if len(set(counts.values())) > 1:
        print("draws per method: " + ", ".join(f"{m} {k}" for m, k in counts.items()))
    runs = [d["posterior_run"] for d in draws if "posterior_run" in d]
    if runs:
        print(
            f"posterior per draw: median {np.median([r['seconds'] for r in runs]):.0f} s, "
            f"{np.median([r['gradients'] for r in runs]):.0f} gradients; worst R-hat "
            f"{max(r['max_rhat'] for r in runs):.3f} (median {np.median([r['max_rhat'] for r in runs]):.3f}), "
            f"lowest bulk ESS {min(r['min_ess_bulk'] for r in runs):.0f} "
            f"(median {np.median([r['min_ess_bulk'] for r in runs]):.0f}), divergences in "
            f"{sum(r['divergences'] > 0 for r in runs)} draws"
        )
    head = " | ".join(f"{m} coverage" for m in methods)
    widths = " | ".join(f"median log-width {m}" for m in methods)
    extra = " | profile not bounded (draws)" if "profile" in methods else ""
    print(f"| quantity | {head} | {widths}{extra} |")
    print("|---" * (1 + 2 * len(methods) + bool(extra)) + "|")
    summary = []
    for q in quantities:
        have = {m: [d for d in draws if m in d.get(q, {})] for m in methods}
        cov = {
            m: float(np.mean([_inside(d[q], m) for d in have[m]])) if have[m] else math.nan
            for m in methods
        }
        width = {
            m: float(
                np.median(
                    [math.nan]
                    if not have[m]
                    else [
                        math.log(d[q][m][1] / d[q][m][0]) if d[q][m][0] > 0 else math.inf
                        for d in have[m]
                    ]
                )
            )
            for m in methods
        }
        label = {
            "elastic": "G alpha^a R0^b (local)",
            "elastic_stress": "p_E = -J_E(R_max)",
        }.get(q, q)
        row = {
            "name": label,
            "coverage": cov,
            "median_log_width": width,
            "draws": {m: len(have[m]) for m in methods},
        }
        cells = [
            f"{cov[m]:.2f}" + (f" ({len(have[m])} draws)" if len(have[m]) != n else "")
            if have[m]
            else "-"
            for m in methods
        ] + [f"{width[m]:.3g}" if have[m] else "-" for m in methods]
        if "profile" in methods:
            row["profile_unbounded"] = sum(not all(d[q]["bounded"]) for d in have["profile"])
            cells.append(str(row["profile_unbounded"]) if have["profile"] else "-")
        print(f"| {label} | " + " | ".join(cells) + " |")
        summary.append(row)
    out["summary"] = summary
    return summary


if __name__ == "__main__":
    main()
