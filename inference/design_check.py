"""Does the design tool predict the scatter of real fits? Cramer-Rao standard errors of a
histotripsy series (`imrax.rheometry.design`) against the spread of joint fits of that series
over independent noise draws.

    python inference/design_check.py [--preset agarose-1.0-qlkv] [--gas polytropic]
        [--draws 30] [--seed 0] [--json out/design_check.json]

Each draw: the records of the design (frames at t = j / frame_rate up to each window's end,
as the design tool films them) with Gaussian radius noise of `noise` x R_max, frames whose
noisy radius is not positive dropped (a camera sees no bubble there); a joint
Levenberg-Marquardt fit (`imrax.rheometry.engine.fit_joint`) of G, alpha, mu shared and R0,
offset per record, started at the truth. Reported per shared parameter: the design's s.e.
(relative), the standard deviation of the fitted log-values over the draws, their ratio, and
the coverage of the fits' 95 % Laplace intervals. A cheap gas model is the default: the
comparison is between two computations of the same model, whatever its gas.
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
from imrax.rheometry import design, engine, problem  # noqa: E402

FIVE = [-12e6, -16e6, -20e6, -24e6, -30e6]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="agarose-1.0-qlkv")
    ap.add_argument("--gas", default="polytropic")
    ap.add_argument("--amplitudes", default=",".join(f"{a:g}" for a in FIVE))
    ap.add_argument("--frame-rate", type=float, default=4e6)
    ap.add_argument("--noise", type=float, default=0.015)
    ap.add_argument("--draws", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--start",
        default="truth",
        choices=["truth", "off"],
        help="start the fits at the truth, or off it (G 2x, alpha 0.5x, mu 0.7x, "
        "R0 1.3x, offset 0.2 us): the same optima show that the stop does not "
        "pull the fits toward their start",
    )
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    cache.enable()
    amps = [float(a) for a in args.amplitudes.split(",")]
    truth_bubble = imrax.preset(args.preset, gas=args.gas)
    rep = design.cramer_rao(
        truth_bubble, amps, frame_rate=args.frame_rate, noise=args.noise, rtol=1e-8, atol=1e-10
    )
    print(rep.table(), flush=True)
    names = rep.shared
    truth = dict(zip(names, rep.values))
    R0 = float(truth_bubble.R0)
    models, clean, sigmas = [], [], []
    for r in rep.records:
        b = imrax.with_parameters(truth_bubble, amplitude=r.amplitude)
        t = np.arange(0.0, r.t_window * (1 + 1e-12), 1.0 / args.frame_rate)
        R = np.asarray(
            imrax.simulate(b, float(t[-1]), ts=t, rtol=1e-9, atol=1e-11, max_steps=50_000).R
        )
        models.append(b)
        clean.append((t, R))
        sigmas.append(r.noise)
    n_pad = design._BUCKET * math.ceil(max(t.size for t, _ in clean) / design._BUCKET)
    rng = np.random.default_rng(args.seed)
    est, inside, conv, walls = [], [], [], []
    for d in range(args.draws):
        records = []
        for k, (t, R) in enumerate(clean):
            Rn = R + sigmas[k] * rng.standard_normal(R.size)
            records.append(
                rheometry.from_arrays(t, Rn, nonpositive="drop", name=f"{amps[k] / 1e6:g} MPa")
            )
        jm = problem.make_joint_misfit(
            records,
            models,
            shared=names,
            local=("R0", "t_offset"),
            noise=sigmas,
            rtol=1e-7,
            atol=1e-9,
            pad_to=n_pad,
        )
        t0 = time.perf_counter()
        if args.start == "truth":
            start, local = truth, {"R0": R0, "t_offset": 0.0}
        else:
            factor = {"shear_modulus": 2.0, "stiffening": 0.5, "viscosity": 0.7}
            start = {n: v * factor.get(n, 1.0) for n, v in truth.items()}
            local = {"R0": 1.3 * R0, "t_offset": 0.2e-6}
        res = engine.fit_joint(jm, start, [local] * len(records), max_iterations=60)
        walls.append(time.perf_counter() - t0)
        rows = {row["name"]: row for row in res.table() if row["record"] is None}
        est.append([math.log(rows[n]["value"]) for n in names])
        inside.append([rows[n]["lower"] <= truth[n] <= rows[n]["upper"] for n in names])
        conv.append(bool(res.converged))
        print(
            f"draw {d:3d}: "
            + "  ".join(f"{n} {rows[n]['value']:.4g}" for n in names)
            + f"  ({walls[-1]:.1f} s, {res.n_steps} steps, converged {res.converged})",
            flush=True,
        )
    est = np.asarray(est)
    scatter = est.std(axis=0, ddof=1)
    bias = est.mean(axis=0) - np.log([truth[n] for n in names])
    cover = np.mean(np.asarray(inside), axis=0)
    out = {
        "preset": args.preset,
        "gas": args.gas,
        "start": args.start,
        "amplitudes": amps,
        "frame_rate": args.frame_rate,
        "noise": args.noise,
        "draws": args.draws,
        "seed": args.seed,
        "converged": int(np.sum(conv)),
        "fit_wall_s_median": float(np.median(walls)),
        "parameters": [],
    }
    print(
        f"\n{args.draws} draws ({int(np.sum(conv))} converged), median fit {np.median(walls):.1f} s"
    )
    print(
        "| parameter | design s.e. | scatter of fits | scatter / design | mean log bias "
        "| 95 % coverage |"
    )
    print("|---|---|---|---|---|---|")
    for i, n in enumerate(names):
        pred = rep.rel_se(n)
        ratio = scatter[i] / pred
        # the scatter's own sampling error: sd / sqrt(2 (draws - 1))
        print(
            f"| {n} | {100 * pred:.3g} % | {100 * scatter[i]:.3g} % "
            f"(+-{100 * scatter[i] / math.sqrt(2 * (args.draws - 1)):.2g}) | {ratio:.3f} | "
            f"{bias[i]:+.4f} | {cover[i]:.2f} |"
        )
        out["parameters"].append(
            {
                "name": n,
                "design_rel_se": pred,
                "scatter_log_sd": float(scatter[i]),
                "ratio": float(ratio),
                "mean_log_bias": float(bias[i]),
                "coverage_95": float(cover[i]),
            }
        )
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
