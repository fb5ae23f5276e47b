"""The Table I metrics and transition distances of the four cases at a tight tolerance, as
JSON: run it on two checkouts and compare (`--compare A.json B.json`) to show a refactor
leaves the forward model's results unchanged (issue 15: within 1e-8 relative at rtol 1e-9).

    python benchmarks/forward_metrics.py --json out/metrics.json [--rtol 1e-9]
    python benchmarks/forward_metrics.py --compare out/before.json out/after.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys

CASES = [
    ("agarose-0.3", "qlkv"),
    ("agarose-0.3", "nh"),
    ("agarose-1.0", "qlkv"),
    ("agarose-1.0", "nh"),
]


def measure(rtol):
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import imrax

    try:
        from imrax import paper as reproduce
    except ImportError:  # a checkout from before imrax.paper (the baseline of --compare)
        from imrax import reproduce

    out = {}
    for gel, model in CASES:
        b = imrax.preset(f"{gel}-{model}")
        kw = dict(rtol=rtol, atol=rtol, throw=True)
        first = imrax.simulate(
            b, reproduce.T_END, ts=np.linspace(0.0, reproduce.T_END, reproduce.N_SAVE), **kw
        )
        ts = reproduce.paper_times(reproduce.T_END, float(first.first_collapse()[1]))
        tr = imrax.simulate(b, reproduce.T_END, ts=ts, **kw)
        out[f"{gel}-{model}"] = {
            **reproduce.case_summary(tr),
            "num_steps": int(tr.stats["num_steps"]),
        }
    return out


def compare(a, b):
    worst = 0.0
    for case in a:
        for k, va in a[case].items():
            vb = b[case][k]
            rel = abs(va - vb) / max(abs(va), 1e-300) if va == va else float(vb == vb)
            worst = max(worst, rel)
            if rel > 1e-8:
                print(f"{case} {k}: {va!r} vs {vb!r} (rel {rel:.2e})")
    print(json.dumps({"max_relative_difference": worst, "within_1e-8": worst <= 1e-8}))
    return 0 if worst <= 1e-8 else 1


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json")
    p.add_argument("--rtol", type=float, default=1e-9)
    p.add_argument("--compare", nargs=2)
    args = p.parse_args(argv)
    if args.compare:
        a, b = (json.load(open(f)) for f in args.compare)
        return compare(a, b)
    res = measure(args.rtol)
    text = json.dumps(res, indent=1)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
