"""What a histotripsy series can identify, before it is filmed: Cramer-Rao standard errors of
the Table I gels for designs of 1 to 20 records (`imrax.rheometry.design`).

    python inference/design_table.py [--json out/design_table.json] [--gas energy]

Camera at 4 Mfps, radius noise 1.5 % of each record's R_max, window to the first collapse
(or, for a bubble that relaxes without collapsing, until it is back near R0), each record
with its own nucleus R0 and time offset. Prints a markdown table (docs/design.md).
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import imrax  # noqa: E402
from imrax import cache  # noqa: E402
from imrax.rheometry import design  # noqa: E402

FIVE = [-12e6, -16e6, -20e6, -24e6, -30e6]
DESIGNS = [
    ("agarose-1.0-qlkv", [-24e6], 1),
    ("agarose-1.0-qlkv", [-20e6, -24e6, -30e6], 1),
    ("agarose-1.0-qlkv", FIVE, 1),
    ("agarose-1.0-qlkv", FIVE, 2),
    ("agarose-0.3-qlkv", [-24e6], 1),
    ("agarose-0.3-qlkv", FIVE, 4),
    ("agarose-1.0-nh", FIVE, 2),
    ("agarose-0.3-nh", FIVE, 2),
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write every report here")
    ap.add_argument("--gas", default="energy", help="gas model (default energy)")
    ap.add_argument("--frame-rate", type=float, default=4e6)
    ap.add_argument("--noise", type=float, default=0.015)
    args = ap.parse_args(argv)
    cache.enable()
    rows, reports = [], []
    print(
        "| gel | records | s.e. G | s.e. alpha | s.e. mu | best elastic combination | "
        "windows | seconds |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, amps, copies in DESIGNS:
        t = time.perf_counter()
        r = design.cramer_rao(
            imrax.preset(name, gas=args.gas),
            amps,
            copies=copies,
            frame_rate=args.frame_rate,
            noise=args.noise,
        )
        wall = time.perf_counter() - t
        se = {n: r.rel_se(n) for n in r.shared}
        elastic = _best_elastic(r)
        rules = sorted({f"{x.window_rule}" for x in r.records})
        n = sum(x.copies for x in r.records)
        amp = "/".join(f"{a / 1e6:g}" for a in amps)
        rec = f"{n} ({copies} x {amp} MPa)" if copies > 1 else f"{n} ({amp} MPa)"
        row = (
            f"| {name} | {rec} | {_pct(se.get('shear_modulus'))} | "
            f"{_pct(se.get('stiffening'))} | {_pct(se.get('viscosity'))} | {elastic} | "
            f"{', '.join(rules)} | {wall:.0f} |"
        )
        print(row, flush=True)
        rows.append(row)
        reports.append(
            {"preset": name, "amplitudes": amps, "copies": copies, "wall_s": wall, **r.to_json()}
        )
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(reports, fh, indent=2)


def _best_elastic(r) -> str:
    """The best-identified product of the elastic parameters alone (G, alpha), with mu
    marginalised: the smallest-variance direction of their covariance block."""
    import numpy as np

    idx = [i for i, n in enumerate(r.shared) if n in ("shear_modulus", "stiffening")]
    if len(idx) < 2:
        return "-"
    C = r.covariance[np.ix_(idx, idx)]
    w, V = np.linalg.eigh(C)
    v = V[:, 0] / V[0, 0]
    return f"G alpha^{v[1]:.2f}: {_pct(np.sqrt(w[0]) / abs(V[0, 0]))}"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.3g} %"


if __name__ == "__main__":
    main()
