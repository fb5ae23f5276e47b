"""Are the 95 % intervals honest? A coverage study on many noise realisations.

    python inference/coverage.py [--case agarose-1.0-nh] [--n 200] [--gas polytropic]

One noise-free record of a Table I case (5 Mfps, 256 frames, unknown offset, as in
data/generate.py) gets `--n` independent realisations of 1 % Gaussian noise; each is
fitted by Levenberg-Marquardt (started at a random point 30 % around the truth, offset
guessed) and its Laplace intervals are checked. Printed per parameter: the fraction of the
95 % intervals that contain the truth (should be near 0.95, within the binomial
+-1.96 sqrt(0.95 * 0.05 / n)), the mean reported relative standard error and the actual
spread of the estimates; and the distribution of chi2(truth) - chi2(optimum), which is
chi2 with p degrees of freedom for a linear model.

The default gas model is the cheap polytropic one with the explicit Tsit5 solver (a fit
takes a fraction of a second once compiled); `--gas energy` uses the records' own model
(slow: about 10-20 s a fit on a 2-core CPU).
"""

from __future__ import annotations

import argparse
import json
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import imrax  # noqa: E402
from imrax import rheometry as rh  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", default="agarose-1.0-nh", choices=imrax.presets.PRESETS)
    p.add_argument("--n", type=int, default=200)
    p.add_argument("--gas", default="polytropic", choices=["polytropic", "energy"])
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--json", help="write the per-realisation results here")
    args = p.parse_args()
    solver = "Tsit5" if args.gas == "polytropic" else None
    gel, model = args.case.rsplit("-", 1)
    G, alpha, mu, R0 = imrax.presets.TABLE_I[(gel, model)]
    truth = {"shear_modulus": G, "viscosity": mu, "R0": R0, "t_offset": -0.5e-6}
    if model == "qlkv":
        truth["stiffening"] = alpha
    bubble = imrax.preset(args.case, gas=args.gas)
    t = 0.2e-6 * np.arange(256)
    R = rh.simulate_record(
        bubble, t, offset=truth["t_offset"], rtol=1e-8, atol=1e-10, solver=solver
    )
    sigma = 0.01 * R.max()
    seen = R >= 4 * sigma
    rng = np.random.default_rng(args.seed)
    rows = []
    t0 = time.perf_counter()
    for _ in range(args.n):
        Rn = np.where(seen, R + sigma * rng.standard_normal(R.size), np.nan)
        data = rh.from_arrays(t, Rn)
        m = rh.make_misfit(data, model, gas=args.gas, solver=solver, pad_to=256)
        init = {
            k: v * float(np.exp(rng.uniform(-0.3, 0.3)))
            for k, v in truth.items()
            if k != "t_offset"
        }
        res = rh.fit_lm(m, init, decrement_tol=0.01, max_iterations=60)
        unc = res.uncertainty()
        z_true = res.misfit.space.to_unconstrained({k: truth[k] for k in m.space.names})
        r_true = rh.evaluate(res.misfit, z_true)["residuals"]
        dchi2 = (r_true @ r_true - res.residuals @ res.residuals) / res.sigma**2
        rows.append(
            {
                "converged": res.converged,
                "inside": {k: unc.contains(k, truth[k]) for k in unc.names},
                "z_err": {k: float(res.z[j] - z_true[j]) for j, k in enumerate(unc.names)},
                "se_z": {k: float(unc.se_z[j]) for j, k in enumerate(unc.names)},
                "dchi2": float(dchi2),
            }
        )
    dt = time.perf_counter() - t0
    names = list(rows[0]["inside"])
    ok = [r for r in rows if r["converged"]]
    n = len(ok)
    band = 1.96 * np.sqrt(0.95 * 0.05 / max(n, 1))
    print(
        f"{args.case}, {args.gas} gas: {n} of {len(rows)} fits converged ({dt:.0f} s); "
        f"95 % coverage should lie in [{0.95 - band:.3f}, {0.95 + band:.3f}]"
    )
    print(f"{'parameter':<14} {'coverage':>9} {'mean se':>9} {'sd of err':>10} {'mean err':>9}")
    for k in names:
        cov = np.mean([r["inside"][k] for r in ok])
        se = np.mean([r["se_z"][k] for r in ok])
        err = np.array([r["z_err"][k] for r in ok])
        print(f"{k:<14} {cov:9.3f} {se:9.4f} {err.std(ddof=1):10.4f} {err.mean():9.4f}")
    d = np.array([r["dchi2"] for r in ok])
    pcount = len(names)
    print(
        f"chi2(truth) - chi2(opt): mean {d.mean():.2f} (chi2_{pcount}: {pcount}), "
        f"95th percentile {np.percentile(d, 95):.2f} (chi2_{pcount}: "
        f"{ {3: 7.81, 4: 9.49, 5: 11.07, 6: 12.59}.get(pcount, float('nan')) })"
    )
    all_in = np.mean([all(r["inside"].values()) for r in ok])
    print(f"fraction of fits with every parameter inside: {all_in:.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f)


if __name__ == "__main__":
    main()
