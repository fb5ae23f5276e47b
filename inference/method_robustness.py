"""Levenberg-Marquardt vs optax L-BFGS: how often does each reach the optimum, and at what cost?

    python inference/method_robustness.py [--starts 8] [--cases agarose-0.3-nh ...] [--gas polytropic]

For each record in data/, `--starts` initial guesses are drawn log-uniformly within a
factor `--factor` (default 3) of the generic start `imrax.rheometry.default_initial` in
every parameter (the offset is guessed from the data each time). Both methods fit the
same batch (`imrax.rheometry.fit_multistart`, vmapped over the starts). A start "reaches
the optimum" when it converged and its loss equals the best loss found by either method
on that record to within 0.1 in chi2 (in units of the fitted noise variance:
(loss - best) (n - p) / best < 0.1, about 0.3 standard errors). Printed per record and
method: successes, median iterations, forward solves, Jacobians (forward mode), gradients (reverse mode), and the
wall time of the batch (compilation included).

The default gas model is the polytropic one with the explicit Tsit5 solver, so that the
study runs in minutes on a 2-core CPU; `--gas energy` uses the records' own model (slow).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from imrax import rheometry as rh  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
CASES = ("agarose-0.3-nh", "agarose-0.3-qlkv", "agarose-1.0-nh", "agarose-1.0-qlkv")


def starts(model: str, n: int, factor: float, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    base = rh.default_initial(model)
    out = []
    for _ in range(n):
        out.append(
            {
                k: v * float(np.exp(rng.uniform(-np.log(factor), np.log(factor))))
                for k, v in base.items()
            }
        )
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--starts", type=int, default=8)
    p.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    p.add_argument("--gas", default="polytropic", choices=["polytropic", "energy"])
    p.add_argument("--factor", type=float, default=3.0, help="spread of the starts")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the results here")
    args = p.parse_args()
    solver = "Tsit5" if args.gas == "polytropic" else None
    tol = dict(rtol=1e-9, atol=1e-11) if args.gas == "polytropic" else {}
    report = {}
    print(
        f"{'record':<18} {'method':<12} {'reached':>8} {'iters':>6} {'solves':>7} "
        f"{'jacobians':>9} {'gradients':>9} {'wall [s]':>9}"
    )
    for case in args.cases:
        model = case.rsplit("-", 1)[1]
        data = rh.load_csv(DATA / f"{case}.csv")
        m = rh.make_misfit(data, model, gas=args.gas, solver=solver, pad_to=256, **tol)
        inits = starts(model, args.starts, args.factor, args.seed)
        runs = {}
        for method in ("lm", "optax"):
            t0 = time.perf_counter()
            _, results = rh.fit_multistart(m, inits, method=method)
            runs[method] = (results, time.perf_counter() - t0)
        best = min(r.loss for res, _ in runs.values() for r in res if np.isfinite(r.loss))
        report[case] = {}
        for method, (results, wall) in runs.items():
            dof = results[0].n_frames - len(results[0].z)
            dchi2 = [float((r.loss - best) * dof / best) for r in results]
            ok = [bool(r.converged and d < 0.1) for r, d in zip(results, dchi2)]
            ev = results[0].evaluations  # totals over the whole batch of starts
            row = {
                "reached": int(sum(ok)),
                "starts": len(ok),
                "iterations": int(np.median([r.n_steps for r in results])),
                "evaluations": ev,
                "wall_s": wall,
                "losses": [float(r.loss) for r in results],
                "dchi2": dchi2,
                "converged": [bool(r.converged) for r in results],
                "best_loss": best,
            }
            report[case][method] = row
            print(
                f"{case:<18} {results[0].method:<12} {sum(ok):>4}/{len(ok):<3} "
                f"{row['iterations']:>6} {ev['solves']:>7} {ev['jacobians']:>9} "
                f"{ev['gradients']:>9} {wall:9.1f}   max dchi2 {max(dchi2):.3g}, "
                f"converged {sum(row['converged'])}/{len(ok)}"
            )
    print("(solves, jacobians and gradients are totals over all starts of the batch)")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
