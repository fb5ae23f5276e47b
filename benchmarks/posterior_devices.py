"""Posterior chains on one host device against the same chains split over several.

    python benchmarks/posterior_devices.py [--devices 2] [--chains 4] [--draws 200]
        [--warmup 100]

The 1 % NH Table I record (`data/agarose-1.0-nh.csv`) is fitted with a cheap model
(polytropic gas, Tsit5, rtol 1e-6: a gradient costs ~10 ms), then its posterior is
sampled twice in this process with the same seed: all chains on device 0 (`devices=1`),
and split over `--devices` host devices (one XLA thread each,
`--xla_force_host_platform_device_count`). Prints JSON: the wall time of each (compile
included, and without it), their ratio, the gradients, each chain's leapfrog steps, and
the largest difference between the two runs' draws (the same algorithm, keys and starts;
the pooled warm-up sums are added in another order, and that rounding can make the chains
part ways over hundreds of iterations). Time it with nothing else running on the cores.

Measured on the project's 2-core CPU VM, nothing else running, 4 chains x (100 + 150),
the chains' work balanced between the devices (2844 and 2564 leapfrog steps): sampling
81.9 s on one device, 55.5 s on two (1.48x); an identical run before it gave 63.6 s
against 61.8 s (1.03x): the one-device time of the same work varied by 29 % between runs
on this machine. (A first version of this benchmark, on a synthetic record: 88.0 s against
44.4 s, 1.98x.) Compiling: 18-25 s on one device, 46-58 s on two (two segments, each
compiled for each device), which a run this short does not recover.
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

import pathlib  # noqa: E402

import numpy as np  # noqa: E402

from imrax import rheometry as rh  # noqa: E402
from imrax.rheometry import posterior as post  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main():
    data = rh.load_csv(ROOT / "data" / "agarose-1.0-nh.csv")
    m = rh.make_misfit(data, "nh", gas="polytropic", solver="Tsit5", rtol=1e-6, atol=1e-8)
    fit = rh.fit_lm(m, rh.default_initial("nh"))
    kw = dict(chains=args.chains, draws=args.draws, warmup=args.warmup)
    runs = {}
    for n in (1, args.devices):
        p = post.sample(fit, seed=1, sampler=post.NUTS(devices=n, **kw))
        runs[n] = p
    one, many = runs[1], runs[args.devices]
    out = {
        "benchmark": "posterior_devices",
        "record": "data/agarose-1.0-nh.csv, NH, polytropic gas, Tsit5 rtol 1e-6, 4 parameters",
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
        # the work of each chain (leapfrog steps of its draws): a device's share is the sum
        # of its chains', and the split run lasts as long as the busiest device's
        "chain_steps": [np.sum(p.sample_stats["n_steps"], axis=1).tolist() for p in (one, many)],
        "max_rhat": [one.summary()["max_rhat"], many.summary()["max_rhat"]],
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
