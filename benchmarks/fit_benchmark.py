"""Benchmark: one QLKV fit of the 0.3 % agarose record (energy-equation gas, up to the
first collapse): Levenberg-Marquardt; optionally LM after a polytropic-gas prefit, and
optax L-BFGS.

    python benchmarks/fit_benchmark.py [--method lm|lm-prefit|optax|both|all] [--out f.json]

Prints JSON: for each method, the wall time split into compilation (tracing + XLA, from
ahead-of-time lowering) and running, the process CPU time, the iterations, the number of
forward solves, forward-mode Jacobians and reverse-mode gradients, the converged flag and
the estimates. The machine's load (1-minute load average, CPU count) is recorded too,
because on a shared CPU the wall time is the CPU time divided by the share we get.

Each method runs in a fresh process (so that its compile time is measured cold).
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
RECORD = ROOT / "data" / "agarose-0.3-qlkv.csv"


def _one(method: str, cache: str | None = None) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    import equinox as eqx

    import imrax
    from imrax import rheometry as rh

    wall0, cpu0 = time.perf_counter(), time.process_time()
    data = rh.load_csv(RECORD)
    misfit = rh.make_misfit(data, "qlkv", gas="energy", n_points=25, window="first_collapse")
    init = rh.default_initial("qlkv")
    if method == "lm":
        res = rh.fit_lm(misfit, init)
    elif method == "lm-prefit":
        # the cheap gas model first (polytropic), then the energy equation from its
        # optimum (offset included, so no second offset guess)
        pre = rh.fit_lm(
            rh.make_misfit(data, "qlkv", gas="polytropic", window="first_collapse"), init
        )
        res = rh.fit_lm(misfit, dict(pre.params))
        stages = [
            {
                "gas": g,
                "iterations": r.n_steps,
                "compile_time_s": r.compile_time,
                "fit_wall_time_s": r.wall_time,
                "evaluations": r.evaluations,
            }
            for g, r in (("polytropic", pre), ("energy", res))
        ]
        res = eqx.tree_at(
            lambda r: (r.wall_time, r.compile_time, r.n_steps, r.evaluations),
            res,
            (
                pre.wall_time + res.wall_time,
                pre.compile_time + res.compile_time,
                pre.n_steps + res.n_steps,
                {k: pre.evaluations[k] + res.evaluations[k] for k in res.evaluations},
            ),
        )
    else:
        res = rh.fit_optax(misfit, init)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    if method != "lm-prefit":
        stages = None
    unc = res.uncertainty()
    truth = json.loads((ROOT / "data" / "truth.json").read_text())["records"]["agarose-0.3-qlkv"]
    return {
        "method": method if method == "lm-prefit" else res.method,
        "record": str(RECORD.relative_to(ROOT)),
        "model": "qlkv",
        "gas": "energy (25 points)",
        "window": rh.events.window_label(misfit),
        "frames_fitted": res.n_frames,
        "wall_time_s": wall,
        "compile_time_s": res.compile_time,
        "run_time_s": wall - res.compile_time,
        "fit_wall_time_s": res.wall_time,
        "process_cpu_time_s": cpu,
        "iterations": res.n_steps,
        "forward_solves": res.evaluations["solves"],
        "jacobians_forward_mode": res.evaluations["jacobians"],
        "gradients_reverse_mode": res.evaluations["gradients"],
        "converged": res.converged,
        "gn_decrement": res.gn_decrement,
        "sigma_rel": res.sigma,
        "estimates": {
            r["label"]: {
                "value": r["value"],
                "lower": r["lower"],
                "upper": r["upper"],
                "truth": truth[r["name"]],
            }
            for r in unc.table()
        },
        "elastic_pressure_at_max": unc.elastic_pressure_at_max(),
        "best_elastic_combination": unc.best_elastic_combination(),
        "stages": stages,
        "persistent_compilation_cache": cache,
        "imrax_version": imrax.__version__,
        "jax_version": jax.__version__,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", default="lm", choices=["lm", "lm-prefit", "optax", "both", "all"])
    p.add_argument("--out", help="also write the JSON here")
    p.add_argument(
        "--jax-cache",
        help="use this JAX persistent compilation cache folder "
        "(run twice: the second run shows the time with a warm cache)",
    )
    p.add_argument("--_child", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args._child:
        print(json.dumps(_one(args._child, args.jax_cache)))
        return
    methods = {"both": ["lm", "optax"], "all": ["lm", "lm-prefit", "optax"]}.get(
        args.method, [args.method]
    )
    out = {
        "cpu_count": os.cpu_count(),
        "load_average_1min_before": os.getloadavg()[0],
        "target_s": 60.0,
        "results": [],
    }
    for m in methods:
        cmd = [sys.executable, __file__, "--_child", m]
        if args.jax_cache:
            cmd += ["--jax-cache", args.jax_cache]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            sys.stderr.write(proc.stderr)
            raise SystemExit(f"benchmark of {m} failed")
        out["results"].append(json.loads(proc.stdout.strip().splitlines()[-1]))
    out["load_average_1min_after"] = os.getloadavg()[0]
    text = json.dumps(out, indent=2)
    print(text)
    if args.out:
        pathlib.Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
