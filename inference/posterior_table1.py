"""Posterior of a Table I record: NUTS on the fit's own misfit, against its Laplace intervals.

    python inference/posterior_table1.py [--case agarose-0.3-qlkv] [--gas reduced|energy]
        [--chains 4] [--draws 500] [--warmup 300] [--max-tree-depth 5] [--devices 2]
        [--prior alpha=Uniform:0,1 ...] [--json out.json] [--plot corner.png]

Fits the record data/<case>.csv (made by data/generate.py: energy-equation model, 1 % noise,
unknown time offset) with its own model (NH or QLKV, window up to the first collapse) by
Levenberg-Marquardt from `imrax.rheometry.default_initial`, measures the cost of one value
and gradient of the log posterior, then samples the posterior
(`imrax.rheometry.posterior.sample`: default priors, noise level marginalised) and prints,
per parameter, the truth, the posterior median and 95 % interval, the Laplace interval,
R-hat and the effective sample size, then divergences and the wall time.

The QLKV records are the interesting ones: at large stretch G and alpha trade off along a
curved valley that the Laplace parabola does not follow.

`--devices N` splits the chains over N host devices (one per core; N must divide the
chains), XLA's intra-op threads off: each device runs its chains on its own core.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time


def _host_devices(argv=None) -> int:
    """`--devices N` read before jax starts: N host devices, one XLA thread each."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--devices", type=int, default=1)
    n = pre.parse_known_args(argv)[0].devices
    if n > 1:
        flags = os.environ.get("XLA_FLAGS", "")
        os.environ["XLA_FLAGS"] = (
            f"{flags} --xla_force_host_platform_device_count={n} "
            "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        ).strip()
    return n


_host_devices()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from imrax import rheometry as rh  # noqa: E402
from imrax.rheometry import posterior as post  # noqa: E402
from imrax.rheometry.posterior.density import _ProblemResiduals  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
CASES = ("agarose-0.3-nh", "agarose-0.3-qlkv", "agarose-1.0-nh", "agarose-1.0-qlkv")
PRIORS = {
    "Uniform": post.Uniform,
    "LogUniform": post.LogUniform,
    "Normal": post.Normal,
    "LogNormal": post.LogNormal,
    "Flat": post.Flat,
}


def _parse_prior(text: str):
    """`NAME=TYPE:a,b` (e.g. `alpha=Uniform:0,1`, `mu=Flat`) -> (name, prior)."""
    try:
        name, spec = text.split("=", 1)
        kind, _, args = spec.partition(":")
        values = [float(v) for v in args.split(",")] if args else []
        return name.strip(), PRIORS[kind.strip()](*values)
    except (ValueError, KeyError, TypeError) as e:
        raise SystemExit(
            f"--prior {text!r}: expected NAME=TYPE:a,b with TYPE one of {', '.join(PRIORS)} ({e})."
        ) from None


def gradient_cost(fit, priors=None, repeats: int = 5) -> dict:
    """Seconds of one value and gradient of the log posterior at the optimum (compiled;
    the median of `repeats`), and of the compile."""
    pri = post.resolve_priors(fit.names, priors)
    problem = rh.engine.as_problem(fit.misfit) if isinstance(fit.misfit, rh.Misfit) else fit.misfit
    lp = post.LogPosterior(
        residual_fn=_ProblemResiduals(problem),
        space=fit.space,
        priors=tuple(pri[n] for n in fit.names),
        n_frames=fit.n_frames,
    )
    vg = eqx.filter_jit(jax.value_and_grad(lambda z, f: f(z)))
    z = jnp.asarray(fit.z)
    t = time.perf_counter()
    jax.block_until_ready(vg(z, lp))
    compile_s = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(vg(z, lp))
        times.append(time.perf_counter() - t)
    return {"seconds": float(np.median(times)), "compile_s": compile_s}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", default="agarose-0.3-qlkv", choices=CASES)
    p.add_argument(
        "--gas",
        default="reduced",
        choices=["reduced", "energy"],
        help="gas model of the fit and the posterior (default reduced: "
        "2.5-2.8x cheaper than the energy equation)",
    )
    p.add_argument("--chains", type=int, default=4)
    p.add_argument("--draws", type=int, default=500)
    p.add_argument("--warmup", type=int, default=300)
    p.add_argument("--max-tree-depth", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--devices",
        type=int,
        default=1,
        help="host devices (cores) the chains are split over; must divide --chains",
    )
    p.add_argument(
        "--chain-method",
        choices=["vectorized", "sequential"],
        default=None,
        help="default: sequential on a CPU, vectorized on a GPU",
    )
    p.add_argument(
        "--prior",
        action="append",
        default=[],
        metavar="NAME=TYPE:a,b",
        help="override a default prior, e.g. --prior alpha=Uniform:0,1 "
        "--prior mu=Flat (repeatable)",
    )
    p.add_argument(
        "--profile",
        action="store_true",
        help="also the profile-likelihood interval of every parameter, against the "
        "posterior's (with a flat prior on an identified parameter they should agree)",
    )
    p.add_argument("--json", help="write the fit, the posterior summary and the costs here")
    p.add_argument("--plot", help="write a corner plot here (e.g. corner.png)")
    args = p.parse_args(argv)
    priors = dict(_parse_prior(s) for s in args.prior) or None
    truth = json.loads((DATA / "truth.json").read_text())["records"][args.case]
    model = truth["model"]
    data = rh.load_csv(DATA / f"{args.case}.csv")
    t_all = time.perf_counter()
    m = rh.make_misfit(data, model, gas=args.gas, pad_to=256)
    fit = rh.fit_lm(m, rh.default_initial(model))
    print(
        f"== {args.case}: {model} fit ({args.gas} gas), {fit.n_frames} frames, "
        f"{fit.n_steps} iterations, {fit.wall_time:.1f} s, converged={fit.converged}, "
        f"residual {100 * fit.sigma:.2f} % of R_max"
    )
    gas_error = None
    if args.gas != "energy":
        # the cheaper gas model's error at the optimum, against the noise: the energy
        # equation's residuals at the same parameters (one solve)
        m_e = rh.make_misfit(data, model, gas="energy", pad_to=256)
        # the same physical parameters (fit.z is in fit.misfit's coordinates, whose time
        # origin the fit set)
        z_e = m_e.space.to_unconstrained(fit.params)
        r_e = np.asarray(rh.residuals(jnp.asarray(z_e), m_e))
        r_c = np.asarray(rh.residuals(jnp.asarray(fit.z), fit.misfit))
        diff = (r_e - r_c)[np.asarray(m.weights) > 0]
        gas_error = float(np.sqrt(np.mean(diff**2)))
        print(
            f"{args.gas} gas against the energy equation at the optimum: rms difference "
            f"{100 * gas_error:.3f} % of R_max, {gas_error / fit.sigma:.2f} of the noise "
            f"({100 * fit.sigma:.2f} %)"
        )
    cost = gradient_cost(fit, priors)
    print(
        f"one value + gradient of the log posterior: {1e3 * cost['seconds']:.1f} ms "
        f"(compiled in {cost['compile_s']:.1f} s)"
    )
    res = post.sample(
        fit,
        priors=priors,
        seed=args.seed,
        sampler=post.NUTS(
            chains=args.chains,
            draws=args.draws,
            warmup=args.warmup,
            max_tree_depth=args.max_tree_depth,
            chain_method=args.chain_method,
            devices=args.devices,
        ),
    )
    print(res.format())
    print(
        f"\n{'parameter':<10} {'truth':>12} {'median':>12}   {'95 % posterior':<25} "
        f"{'inside':<7} {'95 % Laplace':<25} inside"
    )
    rows = []
    for r in res.table():
        tv = truth[r["name"]]
        ins_p = r["lower"] <= tv <= r["upper"]
        ins_l = r["laplace_lower"] <= tv <= r["laplace_upper"]
        rows.append((r["label"], ins_p, ins_l))
        print(
            f"{r['label']:<10} {tv:12.5g} {r['median']:12.5g}   [{r['lower']:10.4g}, "
            f"{r['upper']:10.4g}] {'yes' if ins_p else 'NO':<7} [{r['laplace_lower']:10.4g}, "
            f"{r['laplace_upper']:10.4g}] {'yes' if ins_l else 'NO'}"
        )
    s = res.summary()
    per_grad = res.wall_time / max(s["gradients"], 1)
    print(
        f"R-hat max {s['max_rhat']:.3f}, ESS bulk min {s['min_ess_bulk']:.0f}; "
        f"{s['gradients']} gradients, {res.wall_time:.0f} s sampling "
        f"({res.compile_time:.0f} s compiling, {1e3 * per_grad:.1f} ms per gradient "
        f"overall), total {time.perf_counter() - t_all:.0f} s"
    )
    agreement = None
    if args.profile:
        from imrax.rheometry.profile import profile

        agreement = {}
        print(
            f"\n{'parameter':<10} {'prior':<28} {'95 % profile':<25} {'95 % posterior':<25} "
            f"ends apart (of the profile width)   width ratio"
        )
        for r in res.table():
            pf = profile(fit, r["name"])
            width = pf.upper - pf.lower
            d_lo = abs(r["lower"] - pf.lower) / width
            d_hi = abs(r["upper"] - pf.upper) / width
            ratio = (r["upper"] - r["lower"]) / width
            agreement[r["name"]] = {
                "prior": str(res.priors[r["name"]]),
                "profile": [pf.lower, pf.upper],
                "profile_bounded": [bool(pf.lower_bounded), bool(pf.upper_bounded)],
                "posterior": [r["lower"], r["upper"]],
                "ends_apart_rel_width": [d_lo, d_hi],
                "width_ratio": ratio,
            }
            print(
                f"{r['label']:<10} {str(res.priors[r['name']])[:28]:<28} [{pf.lower:10.4g}, {pf.upper:10.4g}] "
                f"[{r['lower']:10.4g}, {r['upper']:10.4g}] {100 * d_lo:5.1f} % / {100 * d_hi:5.1f} %"
                f"{'':17} {ratio:.3f}"
            )
    if args.plot:
        res.plot_corner(args.plot, truth={n: truth[n] for n in res.names})
        print(f"corner plot: {args.plot}")
    if args.json:
        out = {
            "case": args.case,
            "model": model,
            "gas": args.gas,
            "fit": fit.summary(),
            "posterior": s,
            "gradient_cost": cost,
            "gas_error_rms_rel": gas_error,
            "truth": {n: truth[n] for n in res.names},
            "inside": {lb: {"posterior": bool(a), "laplace": bool(b)} for lb, a, b in rows},
            "profile_agreement": agreement,
            "total_s": time.perf_counter() - t_all,
        }
        pathlib.Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
