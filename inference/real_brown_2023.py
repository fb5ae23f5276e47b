"""Study 2: the five polyacrylamide traces of `pa_brown_2023`, each alone and jointly.

Records: `pa_brown_2023/PolyAcry_12_*.csv` (1 Mfps), two radius estimates per frame (two
camera views, `R_a_m`, `R_b_m`). The fitted radius is their mean; the noise of the mean is
estimated from their difference, sigma = 1.4826 MAD(R_a - R_b) / 2 over the window (MAD:
robust to the few frames where one view fails), so the residuals are in units of that
noise and the fit's sigma is sqrt(chi^2/dof) (1 if the model fitted to the measurement
noise). Window: from the R_max frame through the third collapse. Model: laser scene, NH,
Keller-Miksis, energy-equation gas with 10 points, no vapour, water-like medium. Each trace
alone (best of 3 grid starts), then all five jointly: shared G and mu, per-trace R_eq,
R_max and time offset, started from the single fits (median G, geometric-mean mu). G is
fitted on a linear scale (its interval may include 0), mu, R_eq, R_max through logs.

Run: `python inference/real_brown_2023.py [--model nh|qlkv]`; writes
`out/real_brown_2023_single.png`, `out/real_brown_2023_joint.png` and `.json`.
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import _report  # noqa: E402
import numpy as np  # noqa: E402

from imrax.rheometry import load_csv  # noqa: E402
from imrax.rheometry.events import free_oscillation_record  # noqa: E402
from imrax.rheometry.laser import fit_laser
from imrax.rheometry.transforms import AffineTransform  # noqa: E402

#: G on a linear scale (1 kPa per unit), so that its interval may include 0.
TRANSFORMS = {"shear_modulus": AffineTransform(0.0, 1e3)}

FILES = (
    "PolyAcry_12_28_04",
    "PolyAcry_12_44_24",
    "PolyAcry_12_46_08",
    "PolyAcry_12_46_59",
    "PolyAcry_12_48_08",
)


def load(real, stem):
    """Mean of the two views, and the noise of the mean (sigma, m) over the window."""
    path = real / "pa_brown_2023" / f"{stem}.csv"
    mean = load_csv(path, radius_column=("R_a_m", "R_b_m"), combine="mean")
    a = load_csv(path, radius_column="R_a_m")
    b = load_csv(path, radius_column="R_b_m")
    w = free_oscillation_record(mean, 3)
    t0 = float(mean.t_Rmax)
    lo, hi = t0 + float(w.t[0]), t0 + float(w.t[-1])
    ta, tb = np.asarray(a.t), np.asarray(b.t)
    both = np.intersect1d(ta[(ta >= lo) & (ta <= hi)], tb)
    da = np.asarray(a.R)[np.searchsorted(ta, both)] - np.asarray(b.R)[np.searchsorted(tb, both)]
    mad = np.median(np.abs(da - np.median(da)))
    sigma = 1.4826 * mad / 2.0
    return mean, sigma, float(np.median(da))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="nh")
    ap.add_argument("--points", type=int, default=10)
    args = ap.parse_args(argv)
    real = _report.real_dir_or_exit()
    recs, noise = [], []
    for stem in FILES:
        d, s, bias = load(real, stem)
        recs.append(d)
        noise.append(s)
        print(
            f"{stem}: R_max {float(d.R_max) * 1e6:.1f} um, noise of the mean "
            f"{s * 1e6:.2f} um, median(R_a - R_b) {bias * 1e6:+.2f} um"
        )
    pad = max(len(free_oscillation_record(d, 3)) for d in recs)
    singles = []
    t_all = time.perf_counter()
    for d, s in zip(recs, noise):
        t0 = time.perf_counter()
        res = fit_laser(
            d,
            args.model,
            gas="energy",
            n_points=args.points,
            noise=s,
            pad_to=pad,
            transforms=TRANSFORMS,
            grid={"shear_modulus": (0.0, 300.0, 1e3, 3e3, 10e3)},
        )
        singles.append(res)
        _report.print_table(
            f"{d.name} alone ({args.model.upper()}, energy gas)",
            res,
            extra=f"fit wall time {time.perf_counter() - t0:.1f} s; residual "
            f"sigma is sqrt(chi2/dof) w.r.t. the two-view noise",
        )
        _report.save_json(f"real_brown_2023_{d.name}.json", res.summary())
    print(f"\nsingle fits: {time.perf_counter() - t_all:.1f} s in all")
    # the five single fits in one figure
    _plot_singles(singles, noise, _report.out_dir() / "real_brown_2023_single.png")

    # joint: start from the singles
    shared = singles[0].misfit.shared
    init = {
        "shear_modulus": max(
            float(np.median([r.sections()["shared"]["shear_modulus"] for r in singles])), 0.0
        ),
        "viscosity": float(
            np.exp(np.mean([np.log(r.sections()["shared"]["viscosity"]) for r in singles]))
        ),
    }
    local = [r.sections()["records"][0] for r in singles]
    t0 = time.perf_counter()
    joint = fit_laser(
        recs,
        args.model,
        gas="energy",
        n_points=args.points,
        noise=noise,
        init=init,
        local_init=local,
        pad_to=pad,
        transforms=TRANSFORMS,
    )
    _report.print_table(
        f"all five jointly ({args.model.upper()}, energy gas)",
        joint,
        extra=f"joint fit wall time {time.perf_counter() - t0:.1f} s",
    )
    for k, name in enumerate(joint.misfit.names):
        print(
            f"  {name}: residual RMS {joint.record_sigma()[k]:.2f} noise units "
            f"({joint.record_sigma()[k] * noise[k] * 1e6:.2f} um)"
        )
    _report.plot_fit(
        joint,
        _report.out_dir() / "real_brown_2023_joint.png",
        title=f"pa_brown_2023, joint {args.model.upper()} fit (shared G, mu)",
        units_of_sigma=noise,
    )
    _report.save_json("real_brown_2023_joint.json", joint.summary())
    # consistency of the single fits with the joint one
    print("\n  shared parameter: single fits (value, 95 % interval) vs joint")
    for i in range(len(shared)):
        jr = joint.table()[i]
        vals = [r.table()[i] for r in singles]
        print(
            f"  {jr['label']}: joint {jr['value']:.4g} [{jr['lower']:.4g}, {jr['upper']:.4g}]; "
            + "; ".join(f"{v['value']:.4g} [{v['lower']:.4g}, {v['upper']:.4g}]" for v in vals)
        )
    return singles, joint


def _plot_singles(singles, noise, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    K = len(singles)
    fig, axes = plt.subplots(
        2,
        K,
        figsize=(4.0 * K, 5.6),
        squeeze=False,
        gridspec_kw={"height_ratios": [3, 1.3]},
        sharex="col",
    )
    for k, res in enumerate(singles):
        m = res.misfit.record(0)
        w = np.asarray(m.weights) > 0
        t, R = np.asarray(m.t)[w], np.asarray(m.R)[w]
        ts, Rs = res.simulated(0)
        axes[0, k].plot(t * 1e6, R * 1e6, "o", ms=3, color="k", label="mean of 2 views")
        axes[0, k].plot(ts * 1e6, Rs * 1e6, "-", color="C3", lw=1.2, label="fit alone")
        p = res.sections()["shared"]
        axes[0, k].set_title(
            f"{res.misfit.names[0]}\nG={p['shear_modulus'] / 1e3:.2f} kPa, "
            f"mu={p['viscosity']:.3f} Pa s",
            fontsize=8,
        )
        r_um = np.asarray(res.residuals[0])[w] * noise[k] * 1e6
        axes[1, k].axhline(0, color="0.6", lw=0.8)
        axes[1, k].fill_between(
            t * 1e6,
            -2 * noise[k] * 1e6,
            2 * noise[k] * 1e6,
            color="C2",
            alpha=0.2,
            label="±2 noise",
        )
        axes[1, k].plot(t * 1e6, r_um, "o-", ms=3, lw=0.6)
        axes[1, k].set_xlabel("t - t(R_max frame) [us]")
    axes[0, 0].set_ylabel("R [um]")
    axes[1, 0].set_ylabel("model - data [um]")
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
