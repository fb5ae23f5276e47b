"""Joint laser fits of one material's records (shared G and mu), with vapour mass transfer
and the start held at each record's frames' peak, started from the single fits.

    python inference/real_laser_joint.py brown|peg|paam [--singles out/real_laser]
        [--json out/real_laser_joint_<group>.json]

Run `python inference/real_laser_records.py` first: its per-record fits (`imrax fit
--scene laser --model nh`, imrax protocol) are the start here: G the median of the single
fits, mu their geometric mean, each record's R_eq its own fit's. One Levenberg-Marquardt
run from there (no grid: a grid of the joint misfit would cost as many joint fits), the
same model and settings as the command (12 points per field, G on a linear scale, the
held starts' uncertainty propagated). Prints the shared G and mu with their intervals,
each record's residual, and the wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "inference"))

import _report  # noqa: E402

from imrax.rheometry import load_bdt_yang_trial, load_csv  # noqa: E402
from imrax.rheometry.laser import fit_laser  # noqa: E402
from imrax.rheometry.transforms import AffineTransform  # noqa: E402

GROUPS = {
    "brown": ("brown_PolyAcry_", "pa_brown_2023"),
    "peg": ("PEG8K_trial_", "bdt_yang/PEG8K_water"),
    "paam": ("PAAm_trial_", "bdt_yang/PAAm_alginate_0p3perc"),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("group", choices=sorted(GROUPS))
    ap.add_argument("--singles", default="out/real_laser", help="the single fits' JSON folder")
    ap.add_argument("--max-iterations", type=int, default=60)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    _report.real_dir_or_exit()
    prefix, folder = GROUPS[args.group]
    singles = sorted(pathlib.Path(args.singles).glob(f"{prefix}*_nh_imrax.json"))
    if not singles:
        raise SystemExit(f"no single fits {prefix}*_nh_imrax.json in {args.singles}: "
                         "run inference/real_laser_records.py first")  # fmt: skip
    records, G, mu, R_eq = [], [], [], []
    for p in singles:
        fit = json.loads(p.read_text())
        params = {r["name"]: r for r in fit["parameters"]}
        G.append(params["shear_modulus"]["value"])
        mu.append(params["viscosity"]["value"])
        R_eq.append(next(v["value"] for k, v in params.items() if k.startswith("R0")))
        src = pathlib.Path(fit["data"][0])
        if args.group == "brown":
            records.append(load_csv(src, radius_column="R_a_m"))
        else:
            records.append(load_bdt_yang_trial(src.parent, int(src.stem.split("_")[1])))
    init = {
        "shear_modulus": statistics.median(G),
        "viscosity": math.exp(statistics.fmean(math.log(m) for m in mu)),
    }
    print(
        f"{args.group}: {len(records)} records ({folder}); start G = "
        f"{init['shear_modulus'] / 1e3:.3g} kPa, mu = {init['viscosity']:.3g} Pa s",
        flush=True,
    )
    t0 = time.perf_counter()
    res = fit_laser(
        records,
        "nh",
        gas="energy",
        n_points=12,
        vapor="diffusion",
        start="frames",
        transforms={"shear_modulus": AffineTransform(0.0, 1e3)},
        init=init,
        R_eq_init=R_eq,
        grid=False,
        max_iterations=args.max_iterations,
    )
    wall = time.perf_counter() - t0
    unc = res.uncertainty()
    rows = {}
    for n, unit, scale in (("shear_modulus", "kPa", 1e-3), ("viscosity", "Pa s", 1.0)):
        k = unc.index(n)
        rows[n] = {
            "value": float(res.params[n]),
            "se": float(unc.se[k]),
            "lower": float(unc.lower[k]),
            "upper": float(unc.upper[k]),
        }
        r = rows[n]
        print(
            f"  {n:<14} {r['value'] * scale:10.4g} +- {r['se'] * scale:.3g} "
            f"[{r['lower'] * scale:.4g}, {r['upper'] * scale:.4g}] {unit}"
        )
    sig = [float(s) * float(res.record(k).R_scale) * 1e6 for k, s in enumerate(res.record_sigma())]
    print(
        f"  converged {res.converged} ({res.message}); {res.n_steps} iterations, {wall:.0f} s\n"
        f"  residual per record [um]: {', '.join(f'{s:.2f}' for s in sig)}"
    )
    if args.json:
        pathlib.Path(args.json).write_text(
            json.dumps(
                {
                    "group": args.group,
                    "records": [p.name for p in singles],
                    "start": init,
                    "shared": rows,
                    "converged": bool(res.converged),
                    "iterations": int(res.n_steps),
                    "wall_s": wall,
                    "residual_um": sig,
                },
                indent=2,
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
