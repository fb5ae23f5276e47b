"""Laplace, profile-likelihood and posterior intervals side by side, on the Table I records
and a pressure series, with the truth beside them.

    python inference/compare_intervals.py [agarose-1.0-nh ... | series:agarose-1.0-qlkv]
        [--gas reduced] [--chains 2] [--draws 300] [--warmup 200] [--devices 2]
        [--no-posterior] [--json out/compare_intervals.json]

Each case is fitted by its own model (NH or QLKV) through the inversion engine: a single
record (`data/<case>.csv`, `imrax.rheometry.fit_lm` from `default_initial`) or a series
(`series:<case>`: `data/series/<case>/manifest.csv`, `imrax.rheometry.series.fit_series`,
G, alpha, mu shared, R0 and the offset per record). Then, on that one fit: the Laplace
interval (`fit.uncertainty()`), the profile-likelihood interval of every shared parameter
and of the best-identified elastic combination (`imrax.rheometry.profile.profile_all`),
and the posterior (`imrax.rheometry.posterior.sample`, default priors, noise level
marginalised). Printed per quantity: the truth, the three 95 % intervals (a profile side the
data do not bound is marked `>`/`<`), whether each holds the truth, and the posterior's
R-hat and bulk ESS; then the wall time of each method.

`--no-posterior` skips the sampler (a series' posterior carries every record's solve in
each gradient: hours on a CPU) and prints the cost of one gradient instead.

The records are made with the energy-equation gas (1 % noise); the default fit gas is the
reduced-order model, whose R(t) lies within 4e-4 of R_max of the energy equation on these
gels (`docs/performance.md`), 25x below the noise; the script prints that difference at
the optimum.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

# (it reads --devices before jax starts: one host device per core for the chains)
import posterior_table1  # noqa: E402

gradient_cost = posterior_table1.gradient_cost

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from imrax import cache  # noqa: E402
from imrax import rheometry as rh  # noqa: E402
from imrax.rheometry import posterior as post  # noqa: E402
from imrax.rheometry import series as rs  # noqa: E402
from imrax.rheometry.profile import profile_all  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
CASES = ("agarose-1.0-nh", "agarose-1.0-qlkv", "agarose-0.3-nh", "agarose-0.3-qlkv")


def _fit(case: str, gas: str):
    """(fit, truth {name: value}, model) of a single record or a series."""
    if case.startswith("series:"):
        name = case.split(":", 1)[1]
        folder = DATA / "series" / name
        truth = json.loads((DATA / "series" / "truth.json").read_text())["series"][name]
        model = truth["model"]
        records = rs.load_manifest(folder / "manifest.csv")
        fit = rs.fit_series(records, model=model, gas=gas)
        return fit, {k: truth[k] for k in fit.shared if k in truth}, model
    truth = json.loads((DATA / "truth.json").read_text())["records"][case]
    model = truth["model"]
    data = rh.load_csv(DATA / f"{case}.csv")
    m = rh.make_misfit(data, model, gas=gas, pad_to=256)
    fit = rh.fit_lm(m, rh.default_initial(model))
    return fit, {k: truth[k] for k in fit.names if k in truth}, model


def _elastic_truth(exps: dict, truth: dict):
    if not all(n in truth for n in exps):
        return None
    return math.exp(sum(e * math.log(truth[n]) for n, e in exps.items()))


def compare(case: str, args) -> dict:
    t0 = time.perf_counter()
    fit, truth, model = _fit(case, args.gas)
    t_fit = time.perf_counter() - t0
    print(
        f"\n== {case}: {model} fit ({args.gas} gas), {fit.n_frames} frames, "
        f"{fit.n_steps} iterations, {t_fit:.1f} s, converged={fit.converged}, residual "
        f"{100 * fit.sigma:.2f} % of R_max",
        flush=True,
    )
    unc = fit.uncertainty()
    t0 = time.perf_counter()
    profs = profile_all(fit)
    t_prof = time.perf_counter() - t0
    t0 = time.perf_counter()
    pr = None
    if args.posterior:
        pr = post.sample(
            fit,
            seed=args.seed,
            sampler=post.NUTS(
                chains=args.chains, draws=args.draws, warmup=args.warmup, devices=args.devices
            ),
        )
    else:
        cost = gradient_cost(fit)
        print(
            f"posterior not sampled (--no-posterior); one value + gradient of its log "
            f"density costs {1e3 * cost['seconds']:.0f} ms",
            flush=True,
        )
    t_post = time.perf_counter() - t0
    nan = float("nan")
    rows = []
    for label, prof in profs.items():
        exps = getattr(prof, "exponents", None)
        if label in fit.names:
            k = unc.index(label)
            lap = (float(unc.lower[k]), float(unc.upper[k]))
            x = None if pr is None else np.ravel(pr.draws[label])
            tv = truth.get(label)
            rhat, ess = (nan, nan) if pr is None else pr.diagnostics[label][:2]
        else:
            c = unc.combination(exps)
            lap = (c["lower"], c["upper"])
            x = None
            if pr is not None:
                x = np.exp(sum(e * np.log(np.ravel(pr.draws[n])) for n, e in exps.items()))
            tv = _elastic_truth(exps, truth)
            rhat = ess = nan
        lo, hi = (nan, nan) if x is None else np.quantile(x, [0.025, 0.975])
        row = {
            "quantity": label,
            "truth": tv,
            "laplace": lap,
            "profile": (float(prof.lower), float(prof.upper)),
            "profile_bounded": [bool(prof.lower_bounded), bool(prof.upper_bounded)],
            "posterior": (float(lo), float(hi)),
            "rhat": float(rhat),
            "ess_bulk": float(ess),
        }
        rows.append(row)
    print(
        f"{'quantity':<26} {'truth':>10}  {'95 % Laplace':<23} {'95 % profile':<25} "
        f"{'95 % posterior':<23} {'R-hat':>6} {'ESS':>6}"
    )
    for r in rows:
        tv = r["truth"]

        def cell(iv, bounded=(True, True), tv=tv):
            if not math.isfinite(iv[0]):
                return "-"
            inside = "" if tv is None else (" " if iv[0] <= tv <= iv[1] else "!")
            return (
                f"{'<' if not bounded[0] else '['}{iv[0]:9.4g}, {iv[1]:9.4g}"
                f"{'>' if not bounded[1] else ']'}{inside}"
            )

        print(
            f"{r['quantity'][:26]:<26} {'' if tv is None else f'{tv:10.4g}':>10}  "
            f"{cell(r['laplace']):<23} {cell(r['profile'], r['profile_bounded']):<25} "
            f"{cell(r['posterior']):<23} {r['rhat']:6.3f} {r['ess_bulk']:6.0f}"
        )
    s = None if pr is None else pr.summary()
    sampled = (
        ""
        if s is None
        else f"posterior {t_post:.0f} s ({s['gradients']} gradients, {args.chains} chains x "
        f"({args.warmup} + {args.draws}), max R-hat {s['max_rhat']:.3f}, min bulk ESS "
        f"{s['min_ess_bulk']:.0f})"
    )
    print(
        f"('!': the interval misses the truth; '<', '>': a side the profile does not bound)\n"
        f"wall time: fit {t_fit:.0f} s, profiles {t_prof:.0f} s {sampled}",
        flush=True,
    )
    gas_error = None
    if args.gas != "energy" and not case.startswith("series:"):
        m_e = rh.make_misfit(rh.load_csv(DATA / f"{case}.csv"), model, gas="energy", pad_to=256)
        # the same physical parameters (fit.z is in fit.misfit's coordinates, whose time
        # origin the fit set)
        z_e = m_e.space.to_unconstrained(fit.params)
        r_e = np.asarray(rh.residuals(jnp.asarray(z_e), m_e))
        r_c = np.asarray(rh.residuals(jnp.asarray(fit.z), fit.misfit))
        diff = (r_e - r_c)[np.asarray(fit.misfit.weights) > 0]
        gas_error = float(np.sqrt(np.mean(diff**2)))
        print(
            f"{args.gas} gas against the energy equation at the optimum: rms difference "
            f"{100 * gas_error:.3f} % of R_max ({gas_error / fit.sigma:.2f} of the noise)"
        )
    return {
        "case": case,
        "model": model,
        "gas": args.gas,
        "rows": rows,
        "seconds": {"fit": t_fit, "profiles": t_prof, "posterior": t_post},
        "posterior": None
        if pr is None or s is None
        else {
            "max_rhat": s["max_rhat"],
            "min_ess_bulk": s["min_ess_bulk"],
            "gradients": s["gradients"],
            "devices": pr.settings.get("devices", 1),
            "priors": {n: str(p) for n, p in pr.priors.items()},
        },
        "gas_error_rms_rel": gas_error,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "cases",
        nargs="*",
        default=[*CASES, "series:agarose-1.0-qlkv"],
        help="Table I records (data/<case>.csv) or series:<case> (data/series/<case>/)",
    )
    ap.add_argument("--gas", default="reduced", choices=["reduced", "energy"])
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--draws", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--devices",
        type=int,
        default=1,
        help="host devices (cores) the posterior's chains are split over; must divide --chains",
    )
    ap.add_argument(
        "--no-posterior",
        dest="posterior",
        action="store_false",
        help="Laplace and profile only (the one-gradient cost of the posterior is printed)",
    )
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    cache.enable()
    out = [compare(c, args) for c in args.cases]
    if args.json:
        pathlib.Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
