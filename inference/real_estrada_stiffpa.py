"""Study 1: the stiff-PA laser-cavitation record of Estrada et al. (2018), NH and QLKV.

Record: `pa_estrada_2018/PAstiff_xy002_RofT.csv` (270 kfps, 2.76 um/px; `R_m` column; the
mis-scaled `PA1_exp2` file is not used, see PROVENANCE.md). Window: from the R_max frame
through the third collapse (`imrax.rheometry.events.free_oscillation_record`). Model: the
laser scene (`imrax.scenes.laser_bubble`), Keller-Miksis wall, energy-equation gas with
10 points (no vapour; `--vapor` adds the constant saturation vapour pressure), medium
defaults (water-like, S = 0.056 N/m). Fitted: G, mu (and alpha for QLKV), R_eq, R_max and
the time offset, by Levenberg-Marquardt from the best 3 points of a coarse grid (QLKV:
the better of a start at the NH optimum, alpha = 0, and a small grid about it). G and alpha
are fitted on linear scales (their intervals may include 0), mu, R_eq and R_max through
logs.

Run: `python inference/real_estrada_stiffpa.py [--vapor] [--points N]`; prints the tables
and writes `out/real_estrada_stiffpa_{nh,qlkv}.png` and `.json`.
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import _report  # noqa: E402

from imrax.rheometry import load_csv  # noqa: E402
from imrax.rheometry.laser import fit_laser, fit_laser_qlkv  # noqa: E402
from imrax.rheometry.transforms import AffineTransform  # noqa: E402

#: G (1 kPa per unit) and alpha (0.1 per unit) on linear scales: their intervals may reach
#: 0 (no elasticity; the NH limit) and below, instead of an unbounded log interval when
#: the data do not call for them.
NH_TRANSFORMS = {"shear_modulus": AffineTransform(0.0, 1e3)}
QLKV_TRANSFORMS = {
    "shear_modulus": AffineTransform(0.0, 1e3),
    "stiffening": AffineTransform(0.0, 0.1),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vapor", action="store_true", help="constant vapour partial pressure")
    ap.add_argument("--points", type=int, default=10, help="energy-equation grid points")
    ap.add_argument("--models", default="nh,qlkv")
    args = ap.parse_args(argv)
    real = _report.real_dir_or_exit()
    data = load_csv(real / "pa_estrada_2018" / "PAstiff_xy002_RofT.csv")
    tag = "_vapor" if args.vapor else ""
    out = {}
    for model in args.models.split(","):
        t0 = time.perf_counter()
        if model == "qlkv" and "nh" in out:
            # QLKV from the NH optimum (alpha = 0) and from a small grid about it
            G = max(out["nh"].sections()["shared"]["shear_modulus"], 300.0)
            res = fit_laser_qlkv(
                data,
                nh=out["nh"],
                transforms=QLKV_TRANSFORMS,
                grid_G=(G / 3, G),
                gas="energy",
                n_points=args.points,
                vapor=args.vapor,
            )
        else:
            res = fit_laser(
                data,
                model,
                gas="energy",
                n_points=args.points,
                vapor=args.vapor,
                transforms=NH_TRANSFORMS if model == "nh" else QLKV_TRANSFORMS,
            )
        out[model] = res
        title = (
            f"Estrada 2018 stiff PA, {model.upper()}, energy gas ({args.points} pts)"
            f"{', vapour' if args.vapor else ''}"
        )
        _report.print_table(
            title,
            res,
            extra=f"study wall time {time.perf_counter() - t0:.1f} s;"
            f" residual RMS {res.sigma * float(data.R_max) * 1e6:.2f} um",
        )
        _report.plot_fit(
            res, _report.out_dir() / f"real_estrada_stiffpa_{model}{tag}.png", title=title
        )
        _report.save_json(f"real_estrada_stiffpa_{model}{tag}.json", res.summary())
    return out


if __name__ == "__main__":
    main()
