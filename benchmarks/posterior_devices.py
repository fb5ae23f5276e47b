"""Posterior chains on one host device against the same chains split over several.

    python benchmarks/posterior_devices.py [--devices 2] [--chains 4] [--draws 200]
        [--warmup 100]

A cheap NH record (the tests' one: 1 % of R_max noise, polytropic gas, Tsit5, rtol 1e-6)
is fitted, then its posterior is sampled twice in this process with the same seed: all
chains on device 0 (`devices=1`), and split over `--devices` host devices (one XLA thread
each, `--xla_force_host_platform_device_count`). Prints JSON: the wall time of each
(compile included, and without it), their ratio, the gradients, and the largest
difference between the two runs' draws (the same algorithm, keys and starts; the pooled
warm-up sums are added in another order, and that rounding can make the chains part ways
over hundreds of iterations). Time it with nothing else running on the cores.

Measured on the project's 2-core CPU (nothing else running), 4 chains x (100 + 150):
sampling 88.0 s on one device, 44.4 s on two (1.98x); compiling 18 s against 57 s (two
segments, each compiled per device), so the wall time of this short run is 106 s against
102 s.
"""

from __future__ import annotations

import argparse
import json
import os

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--devices", type=int, default=2)
ap.add_argument("--chains", type=int, default=4)
ap.add_argument("--draws", type=int, default=200)
ap.add_argument("--warmup", type=int, default=100)
args = ap.parse_args()
os.environ["XLA_FLAGS"] = (
    f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={args.devices} "
    "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
).strip()
os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import imrax  # noqa: E402
from imrax import rheometry as rh  # noqa: E402
from imrax.rheometry import posterior as post  # noqa: E402


def main():
    bubble = imrax.preset("agarose-1.0-nh", gas="polytropic")
    t = 0.2e-6 * np.arange(128)
    R = rh.simulate_record(bubble, t, offset=-0.7e-6, rtol=1e-10, atol=1e-12, solver="Tsit5")
    sigma = 0.01 * R.max()
    Rn = R + sigma * np.random.default_rng(2021).standard_normal(t.size)
    keep = R > 4 * sigma
    d = rh.from_arrays(t[keep], Rn[keep], name="agarose-1.0-nh")
    m = rh.make_misfit(d, "nh", gas="polytropic", solver="Tsit5", rtol=1e-6, atol=1e-8, pad_to=128)
    init = {"shear_modulus": 1.3 * 31e3, "viscosity": 0.7 * 0.15, "R0": 1.3 * 1.3e-6}
    fit = rh.fit_lm(m, init, decrement_tol=0.01)
    kw = dict(chains=args.chains, draws=args.draws, warmup=args.warmup, seed=1)
    runs = {}
    for n in (1, args.devices):
        p = post.sample(fit, devices=n, **kw)
        runs[n] = p
    one, many = runs[1], runs[args.devices]
    out = {
        "benchmark": "posterior_devices",
        "record": "1 % NH, polytropic gas, Tsit5 rtol 1e-6, 4 parameters",
        "chains": args.chains,
        "warmup": args.warmup,
        "draws": args.draws,
        "devices": args.devices,
        "gradients": [one.gradients, many.gradients],
        "wall_s": [one.wall_time, many.wall_time],
        "sampling_s": [one.wall_time - one.compile_time, many.wall_time - many.compile_time],
        "speedup_wall": one.wall_time / many.wall_time,
        "speedup_sampling": (one.wall_time - one.compile_time)
        / (many.wall_time - many.compile_time),
        "max_draw_difference": float(np.max(np.abs(one.z - many.z))),
        "max_rhat": [one.summary()["max_rhat"], many.summary()["max_rhat"]],
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
