"""Study 3: the soft-PA record `A_E2_002` (Franck lab, data-assimilation example): does the
fitted R_eq agree with the 21.79 um of its meta file?

Record: `softpa_franck_da/A_E2_002.csv` (about 1.587 Mfps); the meta file gives
R_eq = 21.790 um and the collapse rows tloc1..6 (the window rule's collapse finder gives the
same rows). Window: from the R_max frame through the third collapse. Model: laser scene,
Keller-Miksis, energy-equation gas with 10 points, water-like medium; NH and QLKV; without
NH also with the two limits of vapour: the constant saturation pressure (instant
condensation) and frozen vapour (no condensation, compressed with the gas). R_eq is fitted
(not fixed to the meta value), so the comparison is a test of the model. G is fitted on a
linear scale (its interval may include 0); QLKV, with alpha on a linear scale as well, is
the better of a start at the NH optimum (alpha = 0) and a small grid about it.

Run: `python inference/real_softpa_franck.py`; writes `out/real_softpa_franck_*.png/json`.
"""

import argparse
import math
import time

import jax

jax.config.update("jax_enable_x64", True)


import _report  # noqa: E402

from imrax.rheometry import find_collapses, load_csv, load_meta  # noqa: E402
from imrax.rheometry.laser import fit_laser, fit_laser_qlkv  # noqa: E402
from imrax.rheometry.transforms import AffineTransform  # noqa: E402

#: G (1 kPa per unit) and alpha (0.1 per unit) on linear scales: this soft gel's G is
#: near zero, and a log scale would give an unbounded interval instead of one about 0.
TRANSFORMS = {"shear_modulus": AffineTransform(0.0, 1e3), "stiffening": AffineTransform(0.0, 0.1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument(
        "--variants",
        default="nh,qlkv,nh+vapor,nh+frozen",
        help="model[+vapor|+frozen], comma separated",
    )
    args = ap.parse_args(argv)
    real = _report.real_dir_or_exit()
    data = load_csv(real / "softpa_franck_da" / "A_E2_002.csv")
    meta = load_meta(real / "softpa_franck_da" / "A_E2_002_meta.csv")
    R_eq_meta = float(meta["Req_m"])
    # the collapse finder against the meta file's tloc (1-based rows of the CSV; 4 NaN
    # rows come first, so row r is data index r - 5)
    rows = find_collapses(data)[:6] + 5
    tloc = [meta[f"tloc{i}"] for i in range(1, 7)]
    print(f"collapse rows found {rows.tolist()}, meta tloc {tloc}")
    print(
        f"R_max {float(data.R_max) * 1e6:.2f} um; meta R_eq {R_eq_meta * 1e6:.3f} um "
        f"(R_max/R_eq = {float(data.R_max) / R_eq_meta:.2f})"
    )
    variants = []
    for v in args.variants.split(","):
        model, _, vap = v.partition("+")
        variants.append((model, {"": False, "vapor": True, "frozen": "frozen"}[vap]))
    results = {}
    for model, vapor in variants:
        t0 = time.perf_counter()
        if model == "qlkv" and "nh" in results:
            # from the NH optimum (alpha = 0) and from a small grid about it
            G = max(results["nh"].sections()["shared"]["shear_modulus"], 100.0)
            res = fit_laser_qlkv(
                data,
                nh=results["nh"],
                transforms=TRANSFORMS,
                grid_G=(G, 3 * G),
                gas="energy",
                n_points=args.points,
                vapor=vapor,
            )
        else:
            res = fit_laser(
                data,
                model,
                gas="energy",
                n_points=args.points,
                vapor=vapor,
                transforms={"shear_modulus": TRANSFORMS["shear_modulus"]},
                grid={"shear_modulus": (0.0, 300.0, 1e3, 3e3, 10e3)},
            )
        key = model + {False: "", True: "_vapor", "frozen": "_frozen"}[vapor]
        results[key] = res
        row = [r for r in res.table() if r["name"] == "R0"][0]
        dev = row["value"] / R_eq_meta - 1
        inside = row["lower"] <= R_eq_meta <= row["upper"]
        verdict = (
            ("inside" if inside else "OUTSIDE")
            if math.isfinite(row["upper"]) and row["value"] > 1e-9
            else "not comparable: R_eq is not identified (unbounded)"
        )
        title = (
            f"soft PA A_E2_002, {model.upper()}, energy gas ({args.points} pts)"
            + {False: "", True: ", constant vapour", "frozen": ", frozen vapour"}[vapor]
        )
        _report.print_table(
            title,
            res,
            extra=(
                f"fit wall time {time.perf_counter() - t0:.1f} s; residual RMS "
                f"{res.sigma * float(data.R_max) * 1e6:.2f} um\n  R_eq fitted "
                f"{row['value'] * 1e6:.3f} um vs meta {R_eq_meta * 1e6:.3f} um: "
                f"{100 * dev:+.1f} %, meta value {verdict}; the "
                f"95 % interval [{row['lower'] * 1e6:.3f}, {row['upper'] * 1e6:.3f}] um"
            ),
        )
        _report.plot_fit(res, _report.out_dir() / f"real_softpa_franck_{key}.png", title=title)
        summ = res.summary()
        summ["R_eq_meta_m"] = R_eq_meta
        summ["R_eq_relative_deviation"] = dev
        _report.save_json(f"real_softpa_franck_{key}.json", summ)
    return results


if __name__ == "__main__":
    main()
