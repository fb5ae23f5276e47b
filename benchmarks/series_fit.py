"""Benchmark: the inversion engine on a 10-record pressure series and on one record.

    python benchmarks/series_fit.py [--gas energy] [--preset agarose-1.0-qlkv]
        [--baseline PATH_TO_OTHER_CHECKOUT] [--json out/series_fit.json]

Each case runs in a fresh process with the program cache off (`IMRAX_NO_CACHE=1`), so its
wall time includes tracing and compiling, as a user's first fit does:

- `series`: the joint fit of `data/series/<preset>/` (10 records, 2 at each of 5 pulse
  amplitudes; G, alpha, mu shared, R0 and the time offset per record), energy-equation gas,
  from G 2x, alpha 0.5x, mu 0.7x the truth, R0 the Table I median, offset -1 us (the start
  of `inference/recover_table1_series.py`);
- `single`: `imrax.rheometry.fit_lm` of `data/agarose-0.3-qlkv.csv` (QLKV, energy gas, up
  to the first collapse, default start): the README's fit.

Prints JSON: per case the wall and CPU time, the compile time, iterations, forward solves
and forward-mode Jacobians executed (per record), convergence, estimates (and for the series
the truth and the deviation in standard errors). With `--baseline PATH`, the `single` case
runs a second time with `PATH/src` first on `sys.path` (e.g. a worktree of an earlier
commit), in the same run, and the ratio of wall times is reported.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _series(preset: str, gas: str) -> dict:
    import csv

    import imrax
    from imrax import rheometry as rh
    from imrax.rheometry import engine, problem

    folder = ROOT / "data" / "series" / preset
    rows = list(csv.DictReader(open(folder / "manifest.csv")))
    records = [rh.load_csv(folder / r["file"], name=r["file"]) for r in rows]
    base = imrax.preset(preset, gas=gas)
    models = [imrax.with_parameters(base, amplitude=float(r["amplitude_Pa"])) for r in rows]
    truth = json.load(open(ROOT / "data" / "series" / "truth.json"))["series"][preset]
    qlkv = truth["model"] == "qlkv"
    shared = ("G", "alpha", "mu") if qlkv else ("G", "mu")
    init = {"G": 2 * truth["shear_modulus"], "mu": 0.7 * truth["viscosity"]}
    if qlkv:
        init["alpha"] = 0.5 * truth["stiffening"]
    jm = problem.make_joint_misfit(
        records, models, shared=shared, local=("R0", "t_offset"), rtol=1e-5, atol=1e-7, pad_to=192
    )
    res = engine.fit_joint(
        jm, init, [{"R0": truth["R0_median"], "t_offset": -1e-6}] * len(records), max_iterations=60
    )
    est = {}
    for row in res.table():
        if row["record"] is None:
            tv = truth[row["name"]]
            est[row["name"]] = {
                "value": row["value"],
                "truth": tv,
                "rel_se": row["se"] / row["value"],
                "dev_se": (row["value"] - tv) / row["se"],
            }
    return {
        "records": len(records),
        "iterations": res.n_steps,
        "converged": res.converged,
        "message": res.message,
        "compile_time_s": res.compile_time,
        "evaluations": res.evaluations,
        "estimates": est,
    }


def _single() -> dict:
    from imrax import rheometry as rh

    data = rh.load_csv(ROOT / "data" / "agarose-0.3-qlkv.csv")
    misfit = rh.make_misfit(data, "qlkv", gas="energy", n_points=25, window="first_collapse")
    res = rh.fit_lm(misfit, rh.default_initial("qlkv"))
    return {
        "iterations": res.n_steps,
        "converged": res.converged,
        "message": res.message,
        "compile_time_s": res.compile_time,
        "evaluations": res.evaluations,
        "loss": res.loss,
        "estimates": {k: float(v) for k, v in res.params.items()},
    }


def _child(case: str, preset: str, gas: str) -> None:
    os.environ["IMRAX_NO_CACHE"] = "1"
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    import jax

    jax.config.update("jax_enable_x64", True)
    out = _series(preset, gas) if case == "series" else _single()
    out.update(
        case=case, wall_time_s=time.perf_counter() - wall0, cpu_time_s=time.process_time() - cpu0
    )
    print("RESULT " + json.dumps(out))


def _run(case: str, preset: str, gas: str, src: pathlib.Path | None = None) -> dict:
    env = dict(os.environ, IMRAX_NO_CACHE="1")
    if src is not None:
        env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, __file__, "--child", case, "--preset", preset, "--gas", gas],
        capture_output=True,
        text=True,
        env=env,
    )
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
    if p.returncode or not line:
        raise RuntimeError(f"case {case} failed:\n{p.stderr[-3000:]}")
    out = json.loads(line[-1][7:])
    out["process_wall_s"] = time.perf_counter() - t0
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="agarose-1.0-qlkv")
    ap.add_argument("--gas", default="energy")
    ap.add_argument("--cases", default="series,single")
    ap.add_argument("--baseline", help="another checkout whose src/ runs the single case too")
    ap.add_argument("--json")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _child(args.child, args.preset, args.gas)
        return
    result = {"load_average": os.getloadavg()[0], "cpus": os.cpu_count(), "cases": {}}
    for case in args.cases.split(","):
        result["cases"][case] = _run(case, args.preset, args.gas)
        print(f"{case}: {result['cases'][case]['process_wall_s']:.1f} s", file=sys.stderr)
    if args.baseline and "single" in result["cases"]:
        base = _run("single", args.preset, args.gas, pathlib.Path(args.baseline) / "src")
        result["cases"]["single_baseline"] = base
        result["single_vs_baseline"] = (
            result["cases"]["single"]["process_wall_s"] / base["process_wall_s"]
        )
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
