"""Recover the Table I properties from the synthetic pressure series (data/series/): one
joint fit per gel of its 10 records, G, alpha, mu shared, each record's R0 and time offset
its own (`imrax.rheometry.engine.fit_joint`, each record with its own known pulse amplitude).

    python inference/recover_table1_series.py [agarose-1.0-qlkv ...] [--gas energy]
        [--json out/recover_series.json]

Starts: G 2x, alpha 0.5x, mu 0.7x the truth; R0 the Table I median; offset -1 us. Prints
truth, estimate, standard error, 95 % interval and the deviation in standard errors of every
shared parameter, the wall time (including compilation) and the steps.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import imrax  # noqa: E402
from imrax import cache, rheometry  # noqa: E402
from imrax.rheometry import engine, problem  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
SERIES = os.path.join(os.path.dirname(HERE), "data", "series")
PRESETS = ("agarose-1.0-qlkv", "agarose-1.0-nh", "agarose-0.3-nh", "agarose-0.3-qlkv")
TRUTH_KEYS = {
    "shear_modulus": "shear_modulus",
    "stiffening": "stiffening",
    "viscosity": "viscosity",
}


def recover(name: str, gas: str) -> dict:
    folder = os.path.join(SERIES, name)
    with open(os.path.join(folder, "manifest.csv")) as f:
        rows = list(csv.DictReader(f))
    records = [rheometry.load_csv(os.path.join(folder, r["file"]), name=r["file"]) for r in rows]
    base = imrax.preset(name, gas=gas)
    models = [imrax.with_parameters(base, amplitude=float(r["amplitude_Pa"])) for r in rows]
    truth = json.load(open(os.path.join(SERIES, "truth.json")))["series"][name]
    qlkv = truth["model"] == "qlkv"
    shared = ("G", "alpha", "mu") if qlkv else ("G", "mu")
    init = {"G": 2 * truth["shear_modulus"], "mu": 0.7 * truth["viscosity"]}
    if qlkv:
        init["alpha"] = 0.5 * truth["stiffening"]
    t0 = time.perf_counter()
    jm = problem.make_joint_misfit(
        records, models, shared=shared, local=("R0", "t_offset"), rtol=1e-5, atol=1e-7, pad_to=192
    )
    res = engine.fit_joint(
        jm, init, [{"R0": truth["R0_median"], "t_offset": -1e-6}] * len(records), max_iterations=60
    )
    wall = time.perf_counter() - t0
    out = {
        "preset": name,
        "gas": gas,
        "records": len(records),
        "wall_s": wall,
        "compile_s": res.compile_time,
        "steps": res.n_steps,
        "converged": res.converged,
        "message": res.message,
        "sigma_rel_Rmax": res.sigma,
        "parameters": [],
    }
    print(
        f"\n{name}: {len(records)} records, {wall:.0f} s ({res.compile_time:.0f} s "
        f"compiling), {res.n_steps} steps, {res.message}"
    )
    print(
        f"{'parameter':<14}{'truth':>10}{'estimate':>12}{'s.e.':>10}{'95 % interval':>24}"
        f"{'dev/se':>8}"
    )
    for row in res.table():
        if row["record"] is not None:
            continue
        tv = truth[TRUTH_KEYS[row["name"]]]
        dev = (row["value"] - tv) / row["se"]
        print(
            f"{row['label']:<14}{tv:>10.4g}{row['value']:>12.5g}"
            f"{100 * row['se'] / row['value']:>9.2f}%  [{row['lower']:.4g}, "
            f"{row['upper']:.4g}]{dev:>8.2f}"
        )
        out["parameters"].append(
            {
                "name": row["name"],
                "truth": tv,
                "value": row["value"],
                "se": row["se"],
                "lower": row["lower"],
                "upper": row["upper"],
                "dev_se": dev,
                "inside": bool(row["lower"] <= tv <= row["upper"]),
            }
        )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("presets", nargs="*", default=list(PRESETS))
    ap.add_argument("--gas", default="energy")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    cache.enable()
    results = [recover(n, args.gas) for n in args.presets]
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
