"""Recover Table I of Mancia et al. (2021) from the synthetic camera records in data/.

    python inference/recover_table1.py [--method lm|optax] [--compare] [--json out.json]

For each of the four records (data/<preset>.csv, made by data/generate.py: energy-equation
model, 256 frames at 5 Mfps, 1 % noise, unknown time offset), fit the record's own model
(NH or QLKV, energy equation, window up to the first collapse) from the generic start
`imrax.rheometry.default_initial`, and print, for every parameter, the truth, the
estimate, the 95 % interval and whether the truth is inside; then the elastic pressure at
the maximum radius, p_E = -J_E(R_max) (the elastic quantity such a record determines best)
and the locally best-identified power-law combinations. With --compare, fit the other model too and compare
them by AIC/BIC on the same frames.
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


def _fit(data, model, method):
    m = rh.make_misfit(data, model, pad_to=256)
    init = rh.default_initial(model)
    return rh.fit_lm(m, init) if method == "lm" else rh.fit_optax(m, init)


def _true_pe(truth, res):
    """The true elastic pressure at the record's maximum radius."""
    import jax.numpy as jnp

    import imrax

    vals = {k: truth[k] for k in ("shear_modulus", "stiffening", "R0") if k in res.params}
    b = imrax.with_parameters(res.misfit.bubble, **vals)
    return float(-b.gel.elastic_integral(jnp.asarray(float(res.misfit.R_scale)), b.R0))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", default="lm", choices=["lm", "optax"])
    p.add_argument("--compare", action="store_true", help="also fit the other model")
    p.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    p.add_argument("--json", help="write the results here")
    args = p.parse_args()
    meta = json.loads((DATA / "truth.json").read_text())["records"]
    rows, report = [], {}
    t_all = time.perf_counter()
    for case in args.cases:
        truth = meta[case]
        model = truth["model"]
        data = rh.load_csv(DATA / f"{case}.csv")
        res = _fit(data, model, args.method)
        unc = res.uncertainty()
        entry = {"fit": res.summary(), "truth": {k: truth[k] for k in unc.names}}
        print(
            f"\n== {case}: {model} fit, {res.n_frames} frames, {res.method}, "
            f"{res.n_steps} iterations, {res.wall_time:.1f} s ({res.compile_time:.1f} s "
            f"compiling), converged={res.converged}, residual {100 * res.sigma:.2f} % of "
            f"R_max, evaluations {res.evaluations}"
        )
        print(
            f"{'parameter':<10} {'truth':>12} {'estimate':>12} {'rel err':>9} "
            f"{'rel se':>8}   {'95 % interval':<27} inside"
        )
        for r in unc.table():
            tv = truth[r["name"]]
            err = (
                (r["value"] - tv) / tv
                if r["name"] != "t_offset"
                else ((r["value"] - tv) / truth["frame_interval_s"])
            )
            inside = r["lower"] <= tv <= r["upper"]
            rel_se = "" if r["rel_se"] is None else f"{100 * r['rel_se']:7.1f}%"
            unit = "frm" if r["name"] == "t_offset" else "%"
            scale = 1 if r["name"] == "t_offset" else 100
            print(
                f"{r['label']:<10} {tv:12.5g} {r['value']:12.5g} {scale * err:8.2f}{unit:<1} "
                f"{rel_se:>8}   [{r['lower']:11.4g}, {r['upper']:11.4g}]  "
                f"{'yes' if inside else 'NO'}"
            )
            rows.append((case, r["label"], tv, r["value"], r["lower"], r["upper"], inside))
        pe = unc.elastic_pressure_at_max()
        tv = _true_pe(truth, res)
        inside = pe["lower"] <= tv <= pe["upper"]
        print(
            f"{'p_E = -J_E(R_max) [Pa]':<26} truth {tv:11.5g}  estimate {pe['value']:11.5g}  "
            f"error {100 * (pe['value'] / tv - 1):6.2f} %  rel se {100 * pe['rel_se']:5.2f} %"
            f"  inside {'yes' if inside else 'NO'}"
        )
        rows.append((case, "p_E", tv, pe["value"], pe["lower"], pe["upper"], inside))
        for c in (unc.best_elastic_combination(), unc.best_viscous_combination()):
            tv = float(np.prod([truth[k] ** e for k, e in c["exponents"].items()]))
            inside = c["lower"] <= tv <= c["upper"]
            print(
                f"{c['label']:<26} truth {tv:11.5g}  estimate {c['value']:11.5g}  "
                f"error {100 * (c['value'] / tv - 1):6.2f} %  rel se {100 * c['rel_se']:5.2f} %"
                f"  inside {'yes' if inside else 'NO'}"
            )
            rows.append((case, c["label"], tv, c["value"], c["lower"], c["upper"], inside))
        if args.compare:
            other = "nh" if model == "qlkv" else "qlkv"
            res2 = _fit(data, other, args.method)
            cmp = rh.compare_models({model: res, other: res2})
            print(rh.format_comparison(cmp))
            entry["comparison"] = cmp
            entry["other_fit"] = res2.summary()
        report[case] = entry
    n_in = sum(r[-1] for r in rows)
    print(
        f"\n{n_in} of {len(rows)} true values inside their 95 % intervals; total "
        f"{time.perf_counter() - t_all:.0f} s"
    )
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(report, indent=2, default=float) + "\n")


if __name__ == "__main__":
    main()
